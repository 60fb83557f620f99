"""How far a captured collection step (sac.cuda_graph_collect) drifts from the eager one, against
how far two eager runs of the same seed drift from each other, step by step (CUDA only).

    python bench/capture_divergence.py --out results/capture-check/<card>/divergence.json

For the flat collector (Direction-v0, as pretrain_low) and the feudal one (DodgeBall-v0, as
train_high), three collectors of the same seed run one after the other: eager A, eager B and
captured C. Per step it records max |obs_A - obs_B| and max |obs_A - obs_C| (obs after the
step). Where the GPU's physics is
not bitwise repeatable (atomic sums in another order), A and B drift apart too; a capture
that is right drifts no faster than that, one that is wrong differs from its first replays.
"""

import dataclasses
import json
import pathlib

import torch
import tyro

import wdodge
from wdodge.feudal import FeudalCollector, FrozenLowLevel
from wdodge.machine import card_name, git_commit
from wdodge.sac import SAC, ReplayBuffer, SACConfig
from wdodge.sac.collect import FlatCollector
from wdodge.sac.networks import Actor
from wdodge.sac.normalizer import RunningNormalizer


@dataclasses.dataclass(frozen=True)
class DivergenceConfig:
  device: str = "cuda"
  num_worlds: int = 32
  steps: int = 24
  """Env steps of each run."""
  random_steps: int = 6
  """The first steps act with uniform random actions (as a run's learning-starts)."""
  out: pathlib.Path | None = None


def flat(device: str, num_worlds: int, graphs: bool) -> FlatCollector:
  torch.manual_seed(0)
  env = wdodge.make("Direction-v0", num_worlds, device=device, check_actions=False)
  agent = SAC(env.obs_size, env.action_size, SACConfig(hidden_sizes=(32, 32), cuda_graph_collect=graphs), device)
  return FlatCollector(env, agent, ReplayBuffer(4096, env.obs_size, env.action_size, device))


def feudal(device: str, num_worlds: int, graphs: bool) -> FeudalCollector:
  torch.manual_seed(0)
  env = wdodge.make("DodgeBall-v0", num_worlds, device=device, check_actions=False)
  low = FrozenLowLevel(Actor(env.state_size + 2, env.action_size, (32, 32)), RunningNormalizer(env.state_size + 2))
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(32, 32), cuda_graph_collect=graphs), device)
  return FeudalCollector(env, high, low.to(device), ReplayBuffer(4096, env.obs_size, 2, device), k=3)


def trace(build, config: DivergenceConfig, graphs: bool) -> list[torch.Tensor]:
  """The obs after each step of one collector (its own run from the seed: collectors draw
  from torch's default generator, so runs side by side would draw different numbers)."""
  collector = build(config.device, config.num_worlds, graphs)
  collector.reset(seed=0)
  obs = []
  for step in range(config.steps):
    collector.step(random_actions=step < config.random_steps)
    obs.append(collector.obs.clone())
  return obs


def gap(x: torch.Tensor, y: torch.Tensor) -> float:
  return (x - y).abs().max().item()


def divergence(build, config: DivergenceConfig) -> list[dict]:
  captured = config.device.startswith("cuda")  # on the CPU (a dry run of the script) C is eager too
  a, b, c = (trace(build, config, graphs) for graphs in (False, False, captured))
  rows = []
  for t in range(config.steps):
    rows.append({"step": t + 1, "eager_vs_eager": gap(a[t], b[t]), "eager_vs_captured": gap(a[t], c[t])})
  return rows


def main(config: DivergenceConfig) -> dict:
  report = {"card": card_name(config.device), "commit": git_commit(), **dataclasses.asdict(config)}
  report["out"] = str(config.out)
  for name, build in (("flat", flat), ("feudal", feudal)):
    report[name] = divergence(build, config)
    for row in report[name]:
      print(f"{name:6s} step {row['step']:2d}  eager-eager {row['eager_vs_eager']:.3g}  "
            f"eager-captured {row['eager_vs_captured']:.3g}")  # fmt: skip
  if config.out is not None:
    config.out.parent.mkdir(parents=True, exist_ok=True)
    config.out.write_text(json.dumps(report, indent=1) + "\n")
  return report


if __name__ == "__main__":
  main(tyro.cli(DivergenceConfig))
