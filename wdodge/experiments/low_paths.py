"""How well a low level walks the commanded directions: torso paths and speeds.

    python -m wdodge.experiments.low_paths --checkpoint runs/pretrain_low-seed0/policy.pt --out runs/low_paths.png

Steps Direction-v0 worlds with the frozen low level (its mean action) for one episode and
plots each world's torso path, coloured by the goal segment; prints the mean torso speed
along the goal and across it, and the share of steps spent flipped (torso up axis pointing
down).
"""

import dataclasses
import json
import pathlib

import numpy as np
import torch
import tyro
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

import wdodge
from wdodge.feudal import FrozenLowLevel


@dataclasses.dataclass(frozen=True)
class PathsConfig:
  checkpoint: pathlib.Path
  """policy.pt (or checkpoint.pt) of a pretrain_low run."""
  out: pathlib.Path
  """PNG to write (the speeds go beside it as .json)."""
  num_worlds: int = 16
  """Worlds to step (paths plotted: the first 8)."""
  seed: int = 1
  """Env seed (another than the training run's 0)."""
  robot: str = "ant"
  """The robot the low level was trained on (wdodge.robots)."""


def up_z(qpos: torch.Tensor) -> torch.Tensor:
  """z of the torso's up axis from the free joint's unit quaternion (w, x, y, z) at qpos[3:7]."""
  return 1.0 - 2.0 * (qpos[:, 4] ** 2 + qpos[:, 5] ** 2)


def record(config: PathsConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
  """Torso xy (T + 1, N, 2), the goal of each step (T, N, 2), the torso's up-axis z
  (T + 1, N), its height (T, N) and the env step in seconds, T one step short of the episode: the last step
  resets the worlds (same-step autoreset)."""
  # No termination: a flipped ant stays in the record (and in flipped_share) instead of resetting.
  env = wdodge.make(
    "Direction-v0", config.num_worlds, seed=config.seed, terminate_when_unhealthy=False, robot=config.robot
  )
  low = FrozenLowLevel.from_checkpoint(config.checkpoint, env.device, state_size=env.state_size)
  so = env.state_size
  obs = env.reset()
  xy, goals, up, z = [env.state["qpos"][:, :2].clone()], [], [up_z(env.state["qpos"])], []
  for _ in range(env.config.max_episode_steps - 1):
    goals.append(obs[:, so:].clone())
    obs, *_ = env.step(low(obs[:, :so], obs[:, so:]))
    xy.append(env.state["qpos"][:, :2].clone())
    up.append(up_z(env.state["qpos"]))
    z.append(env.state["qpos"][:, 2].clone())
  dt = env.frame_skip * env.mjm.opt.timestep
  return torch.stack(xy).numpy(), torch.stack(goals).numpy(), torch.stack(up).numpy(), torch.stack(z).numpy(), dt


def main(config: PathsConfig) -> None:
  xy, goals, up, z, dt = record(config)
  velocity = np.diff(xy, axis=0) / dt
  along = (velocity * goals).sum(-1)
  across = np.abs(velocity[..., 0] * goals[..., 1] - velocity[..., 1] * goals[..., 0])
  speeds = {"along_goal_m_s": float(along.mean()), "across_goal_m_s": float(across.mean()),
            "flipped_share": float((up < 0).mean()), "torso_z_mean_m": float(z.mean()),
            "torso_z_min_m": float(z.min()), "worlds": config.num_worlds, "robot": config.robot}  # fmt: skip
  print(json.dumps(speeds))
  fig = Figure(figsize=(5, 5))
  FigureCanvasAgg(fig)
  ax = fig.add_subplot()
  period = wdodge.DirectionConfig().goal_period
  for world in range(min(8, config.num_worlds)):
    for start in range(0, len(goals), period):
      segment = xy[start : start + period + 1, world]
      ax.plot(segment[:, 0], segment[:, 1], color=f"C{start // period}", lw=1)
      ax.arrow(*segment[0], *(0.5 * goals[start, world]), color=f"C{start // period}", width=0.02, alpha=0.5)
  ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal",
         title=f"torso paths, arrows: goals ({period} steps each)\nalong {speeds['along_goal_m_s']:.2f} m/s, "
               f"across {speeds['across_goal_m_s']:.2f} m/s, flipped {speeds['flipped_share']:.0%}")  # fmt: skip
  ax.grid(alpha=0.3)
  fig.tight_layout()
  config.out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(config.out, dpi=100)
  config.out.with_suffix(".json").write_text(json.dumps(speeds, indent=2))


if __name__ == "__main__":
  main(tyro.cli(PathsConfig))
