"""Collection steps/s with the collector's torch work eager against captured as CUDA graphs
(sac.cuda_graph_collect, wdodge.sac.capture), at a list of world counts.

    python bench/collect_speed.py --device cpu --num-worlds 16 --steps 5    # a smoke run: eager only
    python bench/collect_speed.py --device cuda --num-worlds 4096 16384 65536 --out-dir results/collect/h100

For each world count and learner ("feudal": the DodgeBall-v0 high level over a low level, as
train_high gpu; "flat": SAC on Direction-v0, as pretrain_low gpu), three loops share one env:
  env: env.step alone, zero actions (the floor the collector's work adds to);
  eager: collector.step with the policies acting, its torch work launched from Python;
  captured: the same replayed as two CUDA graphs around the env's own graph (CUDA only).
The networks are untrained (the speed is the same) and no update runs between steps. Each loop
is timed over --steps steps closed by a device synchronize (bench_env's _timed, in its form of
a fixed count), in interleaved rounds; the median is kept. Every row goes to
--out-dir/collect_speed.jsonl as it is measured (a row that fails, out of memory say, says why
and the others go on); collect_speed.md holds the table.
"""

import dataclasses
import pathlib
import statistics

import torch
import tyro
import warp as wp
from bench_env import _timed, record_rows

import wdodge
from wdodge.feudal import FeudalCollector, FrozenLowLevel
from wdodge.machine import card_name, git_commit
from wdodge.sac import SAC, ReplayBuffer, SACConfig
from wdodge.sac.collect import FlatCollector
from wdodge.sac.networks import Actor

TASKS = {"feudal": "DodgeBall-v0", "flat": "Direction-v0"}


@dataclasses.dataclass(frozen=True)
class BenchConfig:
  device: str = "cuda"
  """torch/Warp device; on "cpu" only the env and eager loops run."""
  num_worlds: tuple[int, ...] = (4096, 16384, 65536)
  """World counts to measure."""
  learners: tuple[str, ...] = ("feudal", "flat")
  """Collectors to measure: "feudal" (train_high's) and "flat" (pretrain_low's)."""
  steps: int = 200
  """Env steps per timed loop."""
  rounds: int = 3
  """Interleaved rounds of every loop; the median is kept."""
  warmup: int = 12
  """Untimed steps of each loop first: compiles, and the captured loop's warm-up and captures."""
  hidden_sizes: tuple[int, ...] = (256, 256)
  """Actor widths of the acting policies (the training scripts')."""
  k: int = 5
  """Env steps each high-level decision is held (feudal)."""
  n_step: int = 1
  """Transitions summed into one before the replay buffer (sac.n_step)."""
  out_dir: pathlib.Path = pathlib.Path("results/collect")
  """Where collect_speed.jsonl (appended) and collect_speed.md (rewritten) go."""

  def __post_init__(self):
    unknown = sorted(set(self.learners) - set(TASKS))
    if unknown:
      raise ValueError(f"learners must be among {sorted(TASKS)}, got {unknown}")
    for name in ("steps", "rounds"):
      if getattr(self, name) < 1:
        raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")


def collector(config: BenchConfig, learner: str, env, graphs: bool):
  """A collector over ``env`` whose policies act (no random decisions)."""
  sac = SACConfig(hidden_sizes=config.hidden_sizes, n_step=config.n_step, cuda_graph_collect=graphs)
  capacity = max(1 << 20, 2 * env.num_worlds)
  if learner == "flat":
    agent = SAC(env.obs_size, env.action_size, sac, env.device)
    return FlatCollector(env, agent, ReplayBuffer(capacity, env.obs_size, env.action_size, env.device))
  low = FrozenLowLevel(Actor(env.state_size + 2, env.action_size, config.hidden_sizes), None).to(env.device)
  high = SAC(env.obs_size, 2, sac, env.device)
  return FeudalCollector(env, high, low, ReplayBuffer(capacity, env.obs_size, 2, env.device), config.k)


def loops(config: BenchConfig, learner: str, env) -> dict:
  """name -> a function of one step."""
  action = torch.zeros(env.num_worlds, env.action_size, device=env.device)
  out = {"env": lambda: env.step(action)}
  modes = {"eager": False, "captured": True} if env.device.type == "cuda" else {"eager": False}
  for name, graphs in modes.items():
    c = collector(config, learner, env, graphs)
    c.reset(seed=0)
    out[name] = lambda c=c: c.step(random_actions=False)
  return out


def measure(config: BenchConfig, learner: str, num_worlds: int) -> list[dict]:
  env = wdodge.make(TASKS[learner], num_worlds, device=config.device, check_actions=False)
  env.reset(seed=0)
  steps = loops(config, learner, env)
  for step in steps.values():
    for _ in range(config.warmup):
      step()
  seconds = {name: [] for name in steps}
  for _ in range(config.rounds):  # interleaved: a machine's drift hits every loop alike
    for name, step in steps.items():
      seconds[name].append(1 / _timed(step, env.device, calls=config.steps))  # seconds per step
  base = {"learner": learner, "task": TASKS[learner], "num_worlds": num_worlds, "device": config.device,
          "card": card_name(config.device), "commit": git_commit(), "steps": config.steps, "rounds": config.rounds,
          "hidden_sizes": list(config.hidden_sizes), "n_step": config.n_step}  # fmt: skip
  env_s = statistics.median(seconds["env"])
  rows = []
  for name, values in seconds.items():
    s = statistics.median(values)
    rows.append({**base, "loop": name, "ms_per_step": 1e3 * s, "env_steps_per_s": num_worlds / s,
                 "over_env_ms": 1e3 * (s - env_s)})  # fmt: skip
  return rows


def markdown(rows: list[dict]) -> str:
  """One line per learner and world count: ms per step of each loop and what the collector adds."""
  lines = ["| card | commit | learner | worlds | env ms | eager ms | captured ms | eager adds ms | captured adds ms "
           "| captured env steps/s |", "|" + " --- |" * 10]  # fmt: skip
  keyed = {(r["learner"], r["num_worlds"], r["loop"]): r for r in rows if "ms_per_step" in r}
  for learner, n in dict.fromkeys((r["learner"], r["num_worlds"]) for r in rows if "ms_per_step" in r):
    env, eager, captured = (keyed.get((learner, n, loop)) for loop in ("env", "eager", "captured"))

    def cell(row, key, form="{:.2f}"):
      return form.format(row[key]) if row is not None else "-"

    lines.append(f"| {env['card']} | {env['commit'][:10]} | {learner} | {n:,} | {cell(env, 'ms_per_step')} | "
                 f"{cell(eager, 'ms_per_step')} | {cell(captured, 'ms_per_step')} | {cell(eager, 'over_env_ms')} | "
                 f"{cell(captured, 'over_env_ms')} | {cell(captured, 'env_steps_per_s', '{:,.0f}')} |")  # fmt: skip
  failed = [r for r in rows if "error" in r]
  lines += [f"\nfailed: {r['learner']} at {r['num_worlds']:,} worlds: {r['error']}" for r in failed]
  return "\n".join(lines) + "\n"


def main():
  wp.config.log_level = wp.LOG_WARNING
  config = tyro.cli(BenchConfig)
  config.out_dir.mkdir(parents=True, exist_ok=True)
  rows = []
  for num_worlds in config.num_worlds:
    for learner in config.learners:
      failed = {"learner": learner, "num_worlds": num_worlds, "device": config.device}
      record_rows(rows, lambda: measure(config, learner, num_worlds), failed, config.device,  # noqa: B023 (called at once)
                  config.out_dir / "collect_speed.jsonl", markdown)  # fmt: skip
  print(markdown(rows))


if __name__ == "__main__":
  main()
