"""An epoch of train_high gpu's and pretrain_low gpu's learners with collection and updates in
sequence against overlapped on two CUDA streams (sac.overlap_updates, wdodge.sac.overlap).

    python bench/overlap_speed.py --out-dir results/overlap/h100
    python bench/overlap_speed.py --device cpu --num-worlds 4 --steps 3 --rounds 1 --batch-size 16 \\
        --buffer-size 4096 --learning-starts 0 --utd-ratio 0.5 --hidden-sizes 16 --out-dir /tmp/overlap  # smoke

Each learner ("feudal": the DodgeBall-v0 high level over a low level, as train_high gpu builds
it; "flat": SAC on Direction-v0, as pretrain_low gpu) is built twice from its script's gpu
preset, off and on, in one process, with untrained networks (the speed is the same). Each is
warmed up by --warmup-epochs untimed epochs (past learning_starts, the update's graph captured),
then timed over --rounds interleaved rounds of one epoch each (trainer.run_epoch: its steps, the
updates owed, its closing host sync); the median epoch is kept. Both make the same updates per
env sample. On the CPU the "on" learner runs the same phases in order on one stream (it cannot
overlap): a smoke run of the code path. Rows go to --out-dir/overlap_speed.jsonl (appended) as
they are measured, with the card and commit; overlap_speed.md holds the table.
"""

import dataclasses
import pathlib
import statistics

import torch
import tyro
import warp as wp
from bench_env import record_rows

import wdodge
from wdodge.feudal import FeudalCollector, FrozenLowLevel
from wdodge.machine import card_name, git_commit
from wdodge.sac import SAC, ReplayBuffer, SACConfig, trainer
from wdodge.sac.agent import UpdateSchedule
from wdodge.sac.collect import FlatCollector
from wdodge.sac.networks import Actor
from wdodge.sac.overlap import ActingCopy
from wdodge.train import pretrain_low, train_high

PRESETS = {
  "feudal": ("DodgeBall-v0", train_high.PRESETS["gpu"][1]),
  "flat": ("Direction-v0", pretrain_low.PRESETS["gpu"][1]),
}


@dataclasses.dataclass(frozen=True)
class BenchConfig:
  device: str = "cuda"
  """torch/Warp device; on "cpu" the "on" learner runs its phases in order (no overlap)."""
  learners: tuple[str, ...] = ("feudal", "flat")
  """Learners to measure: "feudal" (train_high gpu's) and "flat" (pretrain_low gpu's)."""
  num_worlds: int | None = None
  """Worlds; None: the preset's (16,384 feudal, 4,096 flat)."""
  steps: int | None = None
  """Env steps an epoch; None: the preset's epoch (250 feudal, 300 flat)."""
  rounds: int = 3
  """Interleaved timed epochs of each mode; the median is kept."""
  warmup_epochs: int = 1
  """Untimed epochs of each mode first (learning_starts, compiles, the update graph's capture)."""
  batch_size: int | None = None
  """Override of the preset's sac.batch_size (a smoke run's)."""
  buffer_size: int | None = None
  """Override of the preset's sac.buffer_size."""
  learning_starts: int | None = None
  """Override of the preset's sac.learning_starts."""
  utd_ratio: float | None = None
  """Override of the preset's sac.utd_ratio."""
  hidden_sizes: tuple[int, ...] | None = None
  """Override of the preset's sac.hidden_sizes (the low level's too, feudal)."""
  out_dir: pathlib.Path = pathlib.Path("results/overlap")
  """Where overlap_speed.jsonl (appended) and overlap_speed.md (rewritten) go."""

  def __post_init__(self):
    unknown = sorted(set(self.learners) - set(PRESETS))
    if unknown:
      raise ValueError(f"learners must be among {sorted(PRESETS)}, got {unknown}")
    for name in ("rounds", "warmup_epochs", "num_worlds", "steps"):
      value = getattr(self, name)
      if value is not None and value < (0 if name == "warmup_epochs" else 1):
        raise ValueError(f"{name} must be >= {0 if name == 'warmup_epochs' else 1}, got {value}")


def sac_config(config: BenchConfig, preset: SACConfig, overlap: bool) -> SACConfig:
  """The preset's learner with the run's overrides; on the CPU without its CUDA-only options."""
  names = ("batch_size", "buffer_size", "learning_starts", "utd_ratio", "hidden_sizes")
  overrides = {name: getattr(config, name) for name in names if getattr(config, name) is not None}
  cuda = config.device.startswith("cuda")
  sac = dataclasses.replace(preset, **overrides, overlap_updates=overlap and cuda)
  return sac if cuda else dataclasses.replace(sac, cuda_graph=False, precision="float32")


def build(config: BenchConfig, learner: str, overlap: bool) -> trainer.Learner:
  """The learner of ``learner``'s gpu preset, its collector acting through an ActingCopy where
  ``overlap`` (as flat_learner and high_level_learner build it)."""
  task, preset = PRESETS[learner]
  sac = sac_config(config, preset.sac, overlap)
  num_worlds = config.num_worlds or preset.num_worlds
  env = wdodge.make(task, num_worlds, config.device, config=preset.env)
  action_size = 2 if learner == "feudal" else env.action_size
  agent = SAC(env.obs_size, action_size, sac, env.device)
  replay = ReplayBuffer(sac.buffer_size, env.obs_size, action_size, env.device)
  acting = ActingCopy(agent) if overlap else None
  if learner == "flat":
    collector = FlatCollector(env, acting or agent, replay)
  else:
    low = FrozenLowLevel(Actor(env.state_size + 2, env.action_size, sac.hidden_sizes), None).to(env.device)
    collector = FeudalCollector(env, acting or agent, low, replay, preset.feudal.k)
  return trainer.Learner(agent, replay, collector, num_worlds, acting)


def measure(config: BenchConfig, learner: str) -> list[dict]:
  task, preset = PRESETS[learner]
  steps = config.steps or preset.run.steps_per_epoch(preset.num_worlds)
  modes = {}
  for name, overlap in (("off", False), ("on", True)):
    torch.manual_seed(0)
    built = build(config, learner, overlap)
    sac = built.agent.config
    built.collector.reset(seed=0)
    modes[name] = (built, UpdateSchedule(sac.utd_ratio, sac.learning_starts), trainer.Counters())
  epochs = {name: [] for name in modes}
  for round_ in range(config.warmup_epochs + config.rounds):
    for name, (built, schedule, counters) in modes.items():  # interleaved: drift hits both alike
      before = counters.updates
      row = trainer.run_epoch(built, schedule, counters, steps)
      row["updates"] = counters.updates - before
      if round_ >= config.warmup_epochs:
        epochs[name].append(row)
  sac = modes["off"][0].agent.config
  base = {"learner": learner, "task": task, "num_worlds": modes["off"][0].num_worlds, "steps": steps,
          "device": config.device, "card": card_name(config.device), "commit": git_commit(), "rounds": config.rounds,
          "batch_size": sac.batch_size, "utd_ratio": sac.utd_ratio, "cuda_graph": sac.cuda_graph,
          "precision": sac.precision, "overlapped": config.device.startswith("cuda")}  # fmt: skip
  rows = []
  for name, timed in epochs.items():
    wall = statistics.median(row["wall_s"] for row in timed)
    median = min(timed, key=lambda row: abs(row["wall_s"] - wall))
    rows.append({**base, "mode": name, "wall_s": median["wall_s"], "env_sps": median["env_sps"],
                 "ups": median["ups"], "updates_per_epoch": median["updates"],
                 "critic_loss": median["critic_loss"]})  # fmt: skip
  rows[1]["speedup"] = rows[0]["wall_s"] / rows[1]["wall_s"]
  return rows


def markdown(rows: list[dict]) -> str:
  lines = ["| card | commit | learner | worlds | steps | off s | on s | speed-up | off env samples/s "
           "| on env samples/s | off updates/s | on updates/s |", "|" + " --- |" * 12]  # fmt: skip
  keyed = {(r["learner"], r["mode"]): r for r in rows if "mode" in r}
  for learner in dict.fromkeys(r["learner"] for r in rows if "mode" in r):
    off, on = keyed[(learner, "off")], keyed[(learner, "on")]
    lines.append(f"| {off['card']} | {off['commit'][:10]} | {learner} | {off['num_worlds']:,} | {off['steps']} | "
                 f"{off['wall_s']:.2f} | {on['wall_s']:.2f} | {on['speedup']:.2f}x | {off['env_sps']:,.0f} | "
                 f"{on['env_sps']:,.0f} | {off['ups']:.1f} | {on['ups']:.1f} |")  # fmt: skip
  lines += [f"\nfailed: {r['learner']}: {r['error']}" for r in rows if "error" in r]
  return "\n".join(lines) + "\n"


def main():
  wp.config.log_level = wp.LOG_WARNING
  config = tyro.cli(BenchConfig)
  config.out_dir.mkdir(parents=True, exist_ok=True)
  rows = []
  for learner in config.learners:
    failed = {"learner": learner, "device": config.device}
    record_rows(rows, lambda: measure(config, learner), failed, config.device,  # noqa: B023 (called at once)
                config.out_dir / "overlap_speed.jsonl", markdown)  # fmt: skip
  print(markdown(rows))


if __name__ == "__main__":
  main()
