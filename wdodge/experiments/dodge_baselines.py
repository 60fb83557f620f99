"""What the high level adds: hits per dodge-ball episode of a trained feudal agent against
simpler controllers over the same frozen low level.

    python -m wdodge.experiments.dodge_baselines --high results/training/h100/high_k5_policy.pt \
        --low results/training/h200/low_policy.pt --out results/training/h100/baselines.json

Controllers, each for one 1,000-step episode of the same worlds and seed:
  feudal: the high level's mean subgoal every k steps, walked by the low level;
  fixed: one random direction per world for the whole episode, walked by the low level;
  random-k: a new random direction every k steps (the high level's warm-up);
  still: zero torques.
"""

import dataclasses
import json
import pathlib
import time
from collections.abc import Callable

import torch
import tyro

import wdodge
from wdodge.feudal import FeudalPolicy, FrozenLowLevel, subgoal
from wdodge.sac.policy import FrozenPolicy

SO_SIZE = 27  # the ant's s_o: qpos without the torso's x, y (13), then qvel (14)


@dataclasses.dataclass(frozen=True)
class BaselinesConfig:
  high: pathlib.Path
  """policy.pt of a train_high run."""
  low: pathlib.Path
  """policy.pt of the pretrain_low run it was trained over."""
  out: pathlib.Path
  """JSON to write: hits and balls per controller."""
  k: int = 5
  """Env steps a subgoal is held (as in the high level's training)."""
  partial: bool = False
  """The partially observed ball (as the high level was trained)."""
  num_worlds: int = 64
  seed: int = 11
  """Env seed (another than the training run's 0)."""
  device: str = "cpu"


def random_goals(n: int, device: torch.device, every: int | None, seed: int) -> Callable[[int], torch.Tensor]:
  """Unit directions (n, 2): drawn once, or anew every `every` steps."""
  gen = torch.Generator(device=device).manual_seed(seed)
  state = {}

  def goal(step: int) -> torch.Tensor:
    if not state or (every is not None and step % every == 0):
      state["g"] = subgoal(torch.randn(n, 2, generator=gen, device=device))
    return state["g"]

  return goal


def controller(name: str, config: BaselinesConfig, env) -> Callable[[torch.Tensor, int], torch.Tensor]:
  """The action (N, 8) from the obs and the env step, of controller `name`."""
  n = env.num_worlds
  if name == "still":
    return lambda obs, step: torch.zeros(n, env.action_size, device=env.device)
  low = FrozenLowLevel.from_checkpoint(config.low, env.device)
  if name == "feudal":
    feudal = FeudalPolicy(FrozenPolicy.from_checkpoint(config.high, env.device), low, config.k)
    return lambda obs, step: feudal(obs)
  goal = random_goals(n, env.device, None if name == "fixed" else config.k, config.seed)
  return lambda obs, step: low(obs[:, :SO_SIZE], goal(step))


def episode_hits(env, act) -> tuple[float, float]:
  obs = env.reset()
  for step in range(env.config.max_episode_steps - 1):  # the last step would reset the counts
    obs, *_ = env.step(act(obs, step))
  return env.info["hits"].float().mean().item(), env.info["balls_spawned"].float().mean().item()


def main(config: BaselinesConfig) -> None:
  results = {}
  for name in ("feudal", "fixed", f"random-k{config.k}", "still"):
    env = wdodge.make("DodgeBall-v0", config.num_worlds, config.device, config.seed, partial=config.partial)
    start = time.perf_counter()
    hits, balls = episode_hits(env, controller(name, config, env))
    results[name] = {"hits": hits, "balls": balls}
    seconds = time.perf_counter() - start
    print(f"{name:>10}: {hits:.2f} hits of {balls:.0f} balls per episode ({seconds:.0f} s)", flush=True)
  config.out.parent.mkdir(parents=True, exist_ok=True)
  config.out.write_text(json.dumps({"num_worlds": config.num_worlds, "seed": config.seed, **results}, indent=1) + "\n")


if __name__ == "__main__":
  main(tyro.cli(BaselinesConfig))
