"""Robots, apart from the tasks that carry them.

A robot is data: its asset and what a task needs to know of it (which body is its root,
how actions become controls, its health rule and reset noise). Every address (qpos and
qvel slots, geoms, actuators) is read from the compiled model, so a task works with any
robot here: ``wdodge.make("DodgeBall-v0", robot="go1")``.

A robot of one's own is a ``Robot`` whose ``asset`` is an absolute path, added with
``register(robot)`` (then ``make(..., robot=robot.name)``), or named by a package's
``wdodge.robots`` entry point (``mine = "mypkg.robots:MINE"`` in its pyproject), which
``get`` loads on first use of that name, so the training scripts' ``--env.robot mine``
finds it too. A robot shipped here is one module beside these, its MJCF under ``mjcf/``.
"""

import importlib.metadata

from wdodge.robots.ant import ANT
from wdodge.robots.base import Robot as Robot
from wdodge.robots.camera import DepthCamera as DepthCamera
from wdodge.robots.go1 import GO1

ROBOTS: dict[str, Robot] = {robot.name: robot for robot in (ANT, GO1)}
ENTRY_POINTS = "wdodge.robots"
"""The entry-point group of robots from other packages: each entry names a Robot by its name."""


def register(robot: Robot, replace: bool = False) -> None:
  """Adds ``robot`` under ``robot.name``, once its asset compiles and its root and joints
  read as a task needs them; a name taken by another robot is refused unless ``replace``
  (a robot edited in a notebook; envs built before keep the robot they had)."""
  if not isinstance(robot, Robot):
    raise TypeError(f"robot must be a wdodge.robots.Robot, got {type(robot).__name__}")
  if not replace and ROBOTS.get(robot.name, robot) != robot:
    raise ValueError(f"robot name {robot.name!r} is taken (register(robot, replace=True) replaces it); "
                     f"registered robots: {sorted(ROBOTS)}")  # fmt: skip
  robot.check_asset()
  ROBOTS[robot.name] = robot


def get(name: str) -> Robot:
  if name not in ROBOTS:
    _load_entry_point(name)
  if name not in ROBOTS:
    raise ValueError(f"robot must be one of {available()} (wdodge.robots.register adds one), got {name!r}")
  return ROBOTS[name]


def available() -> list[str]:
  """The robots registered and those other packages' entry points name, not yet loaded."""
  return sorted(set(ROBOTS) | {entry.name for entry in importlib.metadata.entry_points(group=ENTRY_POINTS)})


def _load_entry_point(name: str) -> None:
  for entry in importlib.metadata.entry_points(group=ENTRY_POINTS, name=name):
    where = f"entry point {name} = {entry.value!r} of {ENTRY_POINTS!r}"
    try:
      robot = entry.load()
    except (ImportError, AttributeError) as error:
      raise ValueError(f"{where} does not load: {error}") from error
    if not isinstance(robot, Robot) or robot.name != name:
      raise ValueError(f"{where} must be a Robot named {name!r}, got {robot!r}")
    register(robot)
