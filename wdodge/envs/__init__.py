"""Batched tasks over mujoco-warp worlds, and the registry of their ids."""

import dataclasses
from typing import Literal

from wdodge.checks import check
from wdodge.envs.base import BatchedEnv as BatchedEnv
from wdodge.envs.config import DirectionConfig as DirectionConfig
from wdodge.envs.config import DodgeBallConfig as DodgeBallConfig
from wdodge.envs.config import SimConfig as SimConfig
from wdodge.envs.config import VelocityConfig as VelocityConfig
from wdodge.envs.direction import DirectionEnv as DirectionEnv
from wdodge.envs.dodgeball import DodgeBallEnv as DodgeBallEnv
from wdodge.envs.velocity import VelocityEnv as VelocityEnv


@dataclasses.dataclass(frozen=True)
class Task:
  """A registered task id: the env class and the config it is built with by default."""

  env: type[BatchedEnv]
  config: SimConfig


# Each id is an env class with its default config, as Playground's registry; a preset of a
# task is another entry with another config. Tested over every entry (tests/test_registry.py).
TASKS: dict[str, Task] = {
  "DodgeBall-v0": Task(DodgeBallEnv, DodgeBallConfig()),
  # Balls that demand a reaction: three, each shot every 100 steps (staggered by 33), from
  # 3-5 m at 5-7 m/s, led at where the torso will be if it keeps walking. A motionless
  # robot and a steady walk are both hit by most of them (docs/results.md), so only
  # changing course in time dodges them.
  "DodgeBallReact-v0": Task(
    DodgeBallEnv,
    DodgeBallConfig(num_balls=3, respawn_period=100, ball_speed=(5.0, 7.0), spawn_distance=(3.0, 5.0), lead_aim=True),
  ),
  "Direction-v0": Task(DirectionEnv, DirectionConfig()),
  # The agile low level's task: a velocity command switched at random down to the high level's
  # k, balls knocking at the robot, the healthy reward kept (wdodge.envs.velocity).
  "Velocity-v0": Task(VelocityEnv, VelocityConfig()),
}
# The registered ids as a type: the command lines' --task choices follow the registry.
TaskId = Literal[tuple(TASKS)]


def partial_tasks() -> list[str]:
  """The registered tasks with a partial observation (``env.partial_observation``): the
  dodge-ball presets, whose obs shows the balls. Velocity-v0 shoots balls it does not show."""
  return sorted(name for name, entry in TASKS.items() if entry.env.partial_observation)


def observation_fields(task: str, partial: bool) -> dict:
  """make()'s fields for the full or partial observation of ``task``: {"partial": partial} on a
  task with a partial observation, none on another (where ``partial`` is refused)."""
  has_partial = task in partial_tasks()
  check(not partial or has_partial, "partial", f"False on {task} (no partial observation)", partial)
  return {"partial": partial} if has_partial else {}


def preset_fields(task: str) -> dict[str, object]:
  """What sets ``task`` apart from the other presets of its config type: each config field that
  some such preset sets off the type's default, with ``task``'s value."""
  config_type = type(TASKS[task].config)
  default = dataclasses.asdict(config_type())
  presets = [dataclasses.asdict(entry.config) for entry in TASKS.values() if type(entry.config) is config_type]
  names = sorted({name for preset in presets for name, value in preset.items() if value != default[name]})
  config = dataclasses.asdict(TASKS[task].config)
  return {name: config[name] for name in names}


def task_fields(task: str) -> dict[str, object]:
  """preset_fields as a run's dotted config fields, ``env.<name>``: a policy trained on another
  preset differs there."""
  return {f"env.{name}": value for name, value in preset_fields(task).items()}


def with_task(config: SimConfig, task: str) -> SimConfig:
  """``config`` with ``task``'s preset_fields, its other fields (the robot, the obs) kept: a
  preset of a script on another registered task of the same config type."""
  accepted = f"a {type(TASKS[task].config).__name__} for {task}"
  check(type(config) is type(TASKS[task].config), "config", accepted, type(config).__name__)
  return dataclasses.replace(config, **preset_fields(task))


def task_of(config: SimConfig) -> str | None:
  """The registered task whose preset ``config`` is: of its config type, with that task's
  preset_fields values (the fields a run may set otherwise, such as the robot, aside); None for
  a config that is no preset's."""
  for task, entry in TASKS.items():
    fields = preset_fields(task).items()
    if type(entry.config) is type(config) and all(getattr(config, name) == value for name, value in fields):
      return task
  return None


def task_label(config: SimConfig, script_task: str) -> str:
  """The registered task ``config`` is, or "``script_task``, fields of its own" for a config that
  is no preset's (a script's env of its own balls): how runs and results name their task."""
  return task_of(config) or f"{script_task}, fields of its own"


def make(
  task: str, num_worlds: int = 1, device: str = "cpu", seed: int = 0, config: SimConfig | None = None, **fields
) -> BatchedEnv:
  """Builds ``num_worlds`` worlds of ``task`` on ``device``.

  ``config`` (the task's config type) replaces the registered default; keyword ``fields``
  then replace single fields of it (see DodgeBallConfig and DirectionConfig), e.g.
  ``make("DodgeBall-v0", 8, robot="go1", partial=True)``. ``verbose=True`` shows Warp's
  module-load lines while the env compiles and captures its step.
  """
  if task not in TASKS:
    raise ValueError(f"task must be one of {sorted(TASKS)}, got {task!r}")
  entry = TASKS[task]
  return entry.env(num_worlds=num_worlds, device=device, seed=seed, config=config or entry.config, **fields)
