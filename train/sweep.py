"""Train independent seeds of one training script, several at once, one or more per device,
and summarise them together.

  python -m wdodge.train.sweep train_high gpu --seeds 0 1 2 3 --per-device 1 --dir runs/sweep-high \\
      -- --feudal.low-checkpoint results/training-healthy/h200/low_policy.pt
Each seed is its own process (`python -m wdodge.train.<script> <preset> --seed S --device D
--run.dir <dir>/seed<S> ...`, the arguments after -- appended; on cuda:i it sees GPU i alone),
its output in <dir>/seed<S>.log; devices take seeds in turn, per_device at a time each. Once all have ended,
<dir>/sweep_summary.json holds every seed's summary.json and, per metric, the mean, standard
deviation, min and max over the seeds that finished. A seed whose run failed is named (with its
log) and the sweep exits 1. --run.resume among the script arguments resumes every seed's run.
Ctrl-C, SIGTERM or SIGHUP is passed on to the running seeds, which stop after their epoch with
a checkpoint (another, a second or more later, stops them at once); no further seed starts and
the sweep exits with 128 + the signal (wdodge.signals).
"""

import argparse
import importlib
import json
import math
import os
import re
import shlex
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import torch
import tyro

from wdodge import signals
from wdodge.checks import SEEDS_ACCEPTED, are_seeds
from wdodge.jsonfile import write_json

SCRIPTS = ("pretrain_low", "train_high", "train_e2e")
PRESETS = ("paper", "gpu")
SUMMARY = "sweep_summary.json"


def parse(args: Sequence[str] | None) -> tuple[argparse.Namespace, list[str]]:
  args = list(sys.argv[1:] if args is None else args)
  split = args.index("--") if "--" in args else len(args)
  parser = argparse.ArgumentParser(
    prog="python -m wdodge.train.sweep", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
    usage="%(prog)s SCRIPT PRESET --seeds S [S ...] [options] [-- SCRIPT ARGS...]",
  )  # fmt: skip
  parser.add_argument("script", choices=SCRIPTS, help="the training script of every seed")
  parser.add_argument("preset", choices=PRESETS, help="its preset")
  parser.add_argument("--seeds", type=int, nargs="+", required=True, help="the seeds, one run each")
  parser.add_argument("--devices", nargs="+", default=None,
                      help="devices the seeds take in turn (default: every CUDA device, else cpu)")  # fmt: skip
  parser.add_argument("--per-device", type=int, default=1, help="seeds trained at once on each device (>= 1)")
  parser.add_argument("--dir", default=None, help="the sweep's directory (default: runs/sweep-<script>)")
  options = parser.parse_args(args[:split])
  if options.per_device < 1:
    parser.error(f"--per-device must be an int >= 1, got {options.per_device}")
  if not are_seeds(options.seeds):
    parser.error(f"--seeds must be {SEEDS_ACCEPTED}, got {options.seeds}")
  bad = [d for d in options.devices or () if not re.fullmatch(r"cpu|cuda(:\d+)?", d)]
  if bad:
    parser.error(f"--devices must be cpu, cuda or cuda:<index>, got {bad}")
  count = torch.cuda.device_count()  # a device this machine lacks would fail in every seed's log
  absent = [d for d in options.devices or () if d != "cpu" and int(d.partition(":")[2] or 0) >= count]
  if absent:
    parser.error(f"--devices must be on this machine (cpu and {count} CUDA devices), got {absent}")
  if options.dir is not None and Path(options.dir).is_file():
    parser.error(f"--dir must be a folder (or a path to make one), got the file {options.dir}")
  return options, args[split + 1 :]


def check_script_args(options: argparse.Namespace, extra: list[str]) -> None:
  """The script's own parse of the flags after --, once here rather than failing in every seed's log."""
  module = importlib.import_module(f"wdodge.train.{options.script}")
  prog = f"python -m wdodge.train.{options.script}"
  try:
    tyro.extras.overridable_config_cli(module.PRESETS, prog=prog, args=[options.preset, "--device", "cpu", *extra])
  except SystemExit:  # tyro has printed why
    raise SystemExit(f"error: {options.script} refuses the flags after -- (above): {shlex.join(extra)}") from None


def default_devices() -> list[str]:
  return [f"cuda:{i}" for i in range(torch.cuda.device_count())] or ["cpu"]


def seed_command(options: argparse.Namespace, seed: int, device: str, directory: Path, extra: list[str]) -> list[str]:
  return [
    sys.executable, "-m", f"wdodge.train.{options.script}", options.preset, "--seed", str(seed), "--device", device,
    "--run.dir", str(directory / f"seed{seed}"), "--run.no-progress", *extra,
  ]  # fmt: skip


def isolate(slot: str) -> tuple[str, dict[str, str]]:
  """The --device and environment of a seed's process on slot: a CUDA device cuda:i is the
  only GPU the process sees (CUDA_VISIBLE_DEVICES=i, --device cuda), so that nothing of it
  lands on another seed's GPU."""
  kind, _, index = slot.partition(":")
  if kind != "cuda" or not index.isdigit():
    return slot, dict(os.environ)
  return "cuda", {**os.environ, "CUDA_VISIBLE_DEVICES": index}


def run_seeds(
  options: argparse.Namespace, directory: Path, extra: list[str], forward: signals.Forwarder
) -> dict[int, int]:
  """Runs every seed, at most per_device at once on each device, until forward has passed on a
  signal; returns the exit status of each seed that ran."""
  slots = [device for device in (options.devices or default_devices()) for _ in range(options.per_device)]
  pending, running, status = list(options.seeds), {}, {}
  while (pending and forward.signum is None) or running:
    for seed, (process, slot, log) in list(running.items()):
      if process.poll() is not None:
        status[seed] = process.returncode
        log.close()
        slots.append(slot)
        forward.discard(process)
        del running[seed]
    while pending and slots and forward.signum is None:
      seed, slot = pending.pop(0), slots.pop(0)
      # Appended: a re-run (--run.resume) keeps the log of the launch before.
      log = open(directory / f"seed{seed}.log", "a")  # noqa: SIM115  (closed when the seed ends)
      device, env = isolate(slot)
      command = seed_command(options, seed, device, directory, extra)
      running[seed] = (forward.start(command, env, stdout=log, stderr=subprocess.STDOUT), slot, log)
      print(f"seed {seed} on {slot}: {' '.join(command[1:])}", flush=True)
    time.sleep(0.5)
  return status


def summarize(summaries: dict[int, dict[str, float]]) -> dict:
  """Per metric of the seeds' summaries (null, a NaN in summary.json, left out): mean, std
  (n - 1; NaN for one seed), min, max and n."""
  metrics = sorted({name for summary in summaries.values() for name in summary})
  over = {}
  for name in metrics:
    values = [s[name] for s in summaries.values() if isinstance(s.get(name), int | float) and math.isfinite(s[name])]
    if not values:
      continue
    mean = sum(values) / len(values)
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1)) if len(values) > 1 else math.nan
    over[name] = {"mean": mean, "std": std, "min": min(values), "max": max(values), "n": len(values)}
  return {"seeds": {str(seed): summary for seed, summary in summaries.items()}, "over_seeds": over}


def main(args: Sequence[str] | None = None) -> dict:
  """Runs the sweep; returns what sweep_summary.json holds."""
  options, extra = parse(args)
  check_script_args(options, extra)
  directory = Path(options.dir or f"runs/sweep-{options.script}")
  directory.mkdir(parents=True, exist_ok=True)
  forward = signals.Forwarder()
  with signals.handled(forward):
    status = run_seeds(options, directory, extra, forward)
  if forward.signum is not None:
    ended = ", ".join(f"seed {seed} exit {code}" for seed, code in status.items())
    print(f"interrupted: {len(status)} of {len(options.seeds)} seeds ran ({ended}); the same command with "
          "--run.resume (after --) continues them from their checkpoints", file=sys.stderr)  # fmt: skip
    raise SystemExit(signals.exit_status(forward.signum))
  failed = sorted(seed for seed, code in status.items() if code != 0)
  summaries = {seed: json.loads((directory / f"seed{seed}" / "summary.json").read_text()) for seed in options.seeds
               if seed not in failed}  # fmt: skip
  result = summarize(summaries)
  if summaries:  # a re-run whose every seed failed keeps the summary of the runs before
    write_json(result, directory / SUMMARY)
  for name, stats in result["over_seeds"].items():
    print(f"{name}: {stats['mean']:.4g} +- {stats['std']:.3g} over {stats['n']} seeds", flush=True)
  if failed:
    logs_named = ", ".join(f"seed {seed} (exit {status[seed]}, {directory / f'seed{seed}.log'})" for seed in failed)
    raise SystemExit(f"error: {len(failed)} of {len(status)} seeds failed: {logs_named}")
  return result


if __name__ == "__main__":
  main()
