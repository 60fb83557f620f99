"""Roll out a fixed policy in a batched task and report what happened.

python -m wdodge.rollout                       # random actions, DodgeBall-v0, CPU
python -m wdodge.rollout --policy still --partial --device cuda:0 --num-worlds 8192
"""

import dataclasses
import time
from typing import Literal

import torch
import tqdm
import tyro
import warp as wp

from wdodge.checks import check, check_counts
from wdodge.envs import TaskId, make, observation_fields


@dataclasses.dataclass(frozen=True)
class RolloutConfig:
  task: TaskId = "DodgeBall-v0"
  """Which task to roll out."""
  num_worlds: int = 64
  """Worlds stepped together."""
  steps: int = 1_000
  """Env steps (one DodgeBall episode is 1,000, a Direction one 300); the totals count the
  episodes that end within them."""
  device: str = "cpu"
  """Warp/torch device: cpu, cuda or cuda:N."""
  seed: int = 0
  """Seed of the per-world random streams and of the random policy."""
  policy: Literal["random", "still"] = "random"
  """random: uniform actions in [-1, 1]; still: zero torques."""
  partial: bool = False
  """DodgeBall only: see the ball only within 4 m."""

  def __post_init__(self):
    check_counts(self, "num_worlds", "steps")
    check(self.policy in ("random", "still"), "policy", "'random' or 'still'", self.policy)
    observation_fields(self.task, self.partial)


def rollout(config: RolloutConfig) -> dict[str, float]:
  """Runs the rollout and returns totals over the episodes that ended."""
  fields = observation_fields(config.task, config.partial)
  env = make(config.task, num_worlds=config.num_worlds, device=config.device, seed=config.seed, **fields)
  generator = torch.Generator(device=env.device).manual_seed(config.seed)
  env.reset()
  shape = (env.num_worlds, env.action_size)
  still = torch.zeros(shape, device=env.device)
  totals = torch.zeros(4, device=env.device)  # episodes, return, balls, hits
  start = time.perf_counter()
  bar = tqdm.trange(config.steps, unit="step", desc=config.task, mininterval=1.0)
  for step in bar:
    if config.policy == "random":
      action = torch.rand(shape, device=env.device, generator=generator) * 2.0 - 1.0
    else:
      action = still
    _, _, _, _, info = env.step(action)
    done = info["done"]
    totals += torch.stack([
      done.sum(),
      info["episode_return"][done].sum(),
      info.get("episode_balls", torch.zeros_like(done))[done].sum(),
      info.get("episode_hits", torch.zeros_like(done))[done].sum(),
    ]).float()  # fmt: skip
    if step % 50 == 49:
      rate = (step + 1) * env.num_worlds / (time.perf_counter() - start)
      bar.set_postfix(env_steps_per_s=f"{rate:,.0f}", refresh=False)
  if env.device.type == "cuda":
    torch.cuda.synchronize(env.device)
  elapsed = time.perf_counter() - start
  episodes, ret, balls, hit = totals.tolist()
  return {
    "episodes": episodes,
    "mean_return": ret / episodes if episodes else float("nan"),  # no episode ended: no mean
    "balls_spawned": balls,
    "balls_hit": hit,
    "balls_dodged": balls - hit,
    "bad_resets": float(env.counters["bad_resets"][0]),
    "env_steps_per_s": config.steps * env.num_worlds / elapsed,
  }


def main():
  wp.config.log_level = wp.LOG_WARNING
  config = tyro.cli(RolloutConfig)
  try:
    result = rollout(config)
  except ValueError as error:  # a wrong argument (the device, the seed), not a bug: its message, no traceback
    raise SystemExit(f"wdodge.rollout: error: {error}") from None
  print(f"{config.task}, {config.num_worlds} worlds x {config.steps} steps, {config.policy} policy:")
  for key, value in result.items():
    print(f"  {key:>16}: {value:,.1f}")
  if not result["episodes"]:
    print(f"  no episode ended in {config.steps} steps: the totals count ended episodes only")


if __name__ == "__main__":
  main()
