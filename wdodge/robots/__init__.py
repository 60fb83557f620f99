"""Robots, apart from the tasks that carry them.

A robot is data: its asset and what a task needs to know of it (which body is its root,
how actions become controls, its health rule and reset noise). Every address (qpos and
qvel slots, geoms, actuators) is read from the compiled model, so a task works with any
robot here: ``wdodge.make("DodgeBall-v0", robot="go1")``. Adding a robot is one module
beside these and its MJCF under ``mjcf/``, registered in ``ROBOTS``.
"""

from wdodge.robots.ant import ANT
from wdodge.robots.base import Robot as Robot
from wdodge.robots.go1 import GO1

ROBOTS: dict[str, Robot] = {robot.name: robot for robot in (ANT, GO1)}


def get(name: str) -> Robot:
  if name not in ROBOTS:
    raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {name!r}")
  return ROBOTS[name]
