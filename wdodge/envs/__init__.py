"""Batched tasks over mujoco-warp worlds."""

from wdodge.envs.base import BatchedEnv as BatchedEnv
from wdodge.envs.config import DirectionConfig as DirectionConfig
from wdodge.envs.config import DodgeBallConfig as DodgeBallConfig
from wdodge.envs.direction import DirectionEnv as DirectionEnv
from wdodge.envs.dodgeball import DodgeBallEnv as DodgeBallEnv
from wdodge.envs.dodgeball import DodgeBallReactEnv as DodgeBallReactEnv

# Task names -> env classes; a preset (DodgeBallReact-v0) is a class whose ``preset`` sets config defaults.
TASKS = {"DodgeBall-v0": DodgeBallEnv, "DodgeBallReact-v0": DodgeBallReactEnv, "Direction-v0": DirectionEnv}


def make(task: str, num_worlds: int = 1, device: str = "cpu", seed: int = 0, **config) -> BatchedEnv:
  """Builds ``num_worlds`` worlds of ``task`` on ``device``; ``config`` sets the task's
  config fields (see DodgeBallConfig and DirectionConfig), and ``verbose=True`` shows
  Warp's module-load lines while the env compiles and captures its step."""
  if task not in TASKS:
    raise ValueError(f"task must be one of {sorted(TASKS)}, got {task!r}")
  return TASKS[task](num_worlds=num_worlds, device=device, seed=seed, **config)
