"""bench/gpu_session.sh and bench/gpu_agile.sh (over bench/gpu_common.sh), every stage, run
with a fake python, torchrun, nvidia-smi and sleep on PATH that log their arguments: the
commands each stage runs, and the links it makes into wdodge/, are those of
tests/data/gpu_scripts_commands.txt. A change to a stage's commands shows there (rewrite it
with `python tests/test_gpu_scripts.py`)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = ROOT / "tests" / "data" / "gpu_scripts_commands.txt"

# Logs its name and arguments (each in brackets: a space inside one shows), one line a call in
# one write (runs in parallel would interleave the pieces of several). The fake python fails the
# import of wdodge.kernels, so that the scripts link the tree's folders.
FAKE = """#!/bin/sh
line=$(basename "$0")
for arg in "$@"; do line="$line [$arg]"; done
printf '%s\\n' "$line" >>"$COMMAND_LOG"
case "$(basename "$0") $*" in
  "python -c import wdodge.kernels, wdodge.train") exit 1 ;;
  nvidia-smi*) echo "GPU 0: Fake Card" ;;
esac
"""

SESSION_STAGES = (
  "check low dodge react eval balls experiment compile speed arith go1_low go1_high ddp scaling sweep profile bench"
)
CALLS = [
  *(("gpu_session.sh", (stage,), {}) for stage in SESSION_STAGES.split()),
  ("gpu_session.sh", ("balls", "react", "eval"), {"MINUTES": "3"}),
  ("gpu_session.sh", ("nope",), {}),
  ("gpu_session.sh", ("low",), {"EXTRA": "--device cpu --run.epochs 2"}),
  ("gpu_session.sh", ("dodge",), {"K_SWEEP": "1", "LOW": "my/low.pt", "RUNS": "high_k5 e2e_partial high_k20"}),
  ("gpu_session.sh", ("arith",), {"VARIANTS": "tf32_w16k bf16"}),
  ("gpu_session.sh", ("scaling",), {"GPUS": "1 2"}),
  ("gpu_session.sh", ("eval",), {"EVAL_TASKS": "DodgeBallReact-v0", "EVAL_SEEDS": "11 12"}),
  ("gpu_session.sh", ("experiment",), {"LOW": "runs/low/policy.pt", "EVALUATE": "0", "EXTRA": "--sac.no-cuda-graph"}),
  *(("gpu_agile.sh", (stage,), {"RUNS": "runs"}) for stage in ("low", "react", "dodge", "agility")),
  ("gpu_agile.sh", ("nope",), {}),
  ("gpu_agile.sh", ("react",), {"ROBOTS": "go1", "SEEDS": "0 1", "K": "2", "LOW_go1": "go1/low.pt"}),
  ("gpu_agile.sh", ("react",), {"ROBOTS": "go1", "EVALUATE": "0"}),
  ("gpu_agile.sh", ("react",), {"ROBOTS": "ant", "VARIANT": "lr1e3", "EXTRA": "--sac.actor-lr 1e-3"}),
  ("gpu_agile.sh", ("low",), {"LOW_FLAGS": "--env.command-period 5 40", "MINUTES": "5.5"}),
  ("gpu_agile.sh", ("agility",), {"PACK": "1", "LOW_ant": "ant/low.pt"}),
]


def run_script(tree: Path, script: str, args: tuple[str, ...], env: dict[str, str]) -> list[str]:
  """One call of a script in tree: a header, its commands (sorted: runs in parallel log in any
  order), a refusal's message, its exit status and the links it left in wdodge/."""
  log = tree / "commands.log"
  log.write_text("")
  for link in (tree / "wdodge").iterdir():
    link.unlink()
  shell_env = {"PATH": f"{tree / 'bin'}:/usr/bin:/bin", "HOME": str(tree), "COMMAND_LOG": str(log), "OUT": "out",
               "COMMIT": "c0ffee", **env}  # fmt: skip
  done = subprocess.run(["bash", f"bench/{script}", *args], cwd=tree, env=shell_env, capture_output=True, text=True)
  links = [f"{p.name} -> {os.readlink(p).replace(str(tree), '<tree>')}" for p in sorted((tree / "wdodge").iterdir())]
  call = " ".join([*(f"{k}={v!r}" for k, v in env.items()), "bash", f"bench/{script}", *args])
  refused = done.stderr.splitlines() if done.returncode else []  # a refusal's message
  return [f"## {call}", *sorted(log.read_text().splitlines()), *refused,
          f"exit {done.returncode}; links: {', '.join(links) or 'none'}"]  # fmt: skip


def commands(tree: Path) -> list[str]:
  """Every call's lines, in a bare tree at tree: the bench scripts, an empty wdodge/ and the fakes."""
  shutil.copytree(ROOT / "bench", tree / "bench", ignore=shutil.ignore_patterns("*.py", "__pycache__"))
  (tree / "wdodge").mkdir()
  (tree / "bin").mkdir()
  for name in ("python", "torchrun", "nvidia-smi", "sleep"):
    (tree / "bin" / name).write_text(FAKE)
    (tree / "bin" / name).chmod(0o755)
  lines = []
  for script, args, env in CALLS:
    lines += run_script(tree, script, args, env)
  return lines


def test_every_stage_runs_the_commands_it_ran(tmp_path):
  assert commands(tmp_path) == EXPECTED.read_text().splitlines()


if __name__ == "__main__":
  import tempfile

  with tempfile.TemporaryDirectory() as tree:
    EXPECTED.write_text("\n".join(commands(Path(tree))) + "\n")
  print(f"wrote {EXPECTED}", file=sys.stderr)
