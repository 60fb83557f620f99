"""What a task needs to know of a robot, and the addresses it reads from the compiled model."""

import dataclasses
import hashlib
import importlib.resources
import json
import math
import os
import re

import mujoco
import numpy as np

from wdodge.checks import check, check_count, check_range, is_finite, warn_user
from wdodge.kernels.robot import RobotLayout, make_layout
from wdodge.robots.camera import DepthCamera

ENV_STEP_S = 0.05
"""The tasks' env step (s): their shot period (100 steps, 5 s) and episodes (1000 steps) count in it."""


@dataclasses.dataclass(frozen=True)
class Robot:
  """A robot: its asset and its task-independent rules."""

  name: str
  """Registry name, as ``make(..., robot=name)`` takes it."""
  asset: str
  """The robot on a floor, nothing of any task: an MJCF path inside ``wdodge.mjcf``, or an
  absolute path (a robot of one's own; a ``pathlib.Path`` is taken too)."""
  root_body: str
  """The body of the robot's free joint: its position is the robot's, the ball aims at it."""
  frame_skip: int
  """Physics steps per env step: every robot's env step lasts ENV_STEP_S (register warns otherwise)."""
  healthy_z_range: tuple[float, float]
  """Root heights (m) counted as healthy, the tasks' default."""
  reset_noise_scale: float
  """Start noise s: qpos + U(-s, s) on the noised coordinates, qvel = s * N(0, 1)."""
  noise_root: bool
  """Noise the root's pose too (Ant-v5 does), or the joints alone."""
  action_scale: float | None = None
  """None: actuators take the action as their control (torque motors, ctrl = a). A float:
  position servos, ctrl = home + action_scale * a (rad), clamped to the control range."""
  home_key: str | None = None
  """Keyframe whose qpos episodes start from (and position servos centre on); None: qpos0.
  A task adding bodies keeps it valid: MuJoCo fills their part of a keyframe from qpos0."""
  camera: DepthCamera | None = None
  """The head-mounted depth camera of ``obs_mode="depth"``; None: the robot has none."""

  def __post_init__(self):
    check(isinstance(self.asset, (str, os.PathLike)), "asset", "a str or os.PathLike path", self.asset)
    object.__setattr__(self, "asset", os.fspath(self.asset))
    for name in ("name", "root_body"):
      value = getattr(self, name)
      check(isinstance(value, str) and value.strip() == value != "", name, "a non-empty str", value)
    check_count("frame_skip", self.frame_skip, int32=True)
    check_range("healthy_z_range", self.healthy_z_range)
    noise = self.reset_noise_scale
    check(is_finite(noise) and noise >= 0.0, "reset_noise_scale", "a finite number >= 0", noise)
    check(isinstance(self.noise_root, bool), "noise_root", "True or False", self.noise_root)
    scale = self.action_scale
    check(scale is None or (is_finite(scale) and scale > 0.0), "action_scale", "a finite number > 0 or None", scale)
    check(self.home_key is None or isinstance(self.home_key, str), "home_key", "a keyframe name or None", self.home_key)
    camera = self.camera
    check(camera is None or isinstance(camera, DepthCamera), "camera", "a wdodge.robots.DepthCamera or None", camera)

  def check_asset(self) -> mujoco.MjModel:
    """The asset compiled, once its root, joints, actuators, home pose and names read as a
    task needs them: a wrong file fails here, naming the robot, rather than in a task's build."""
    packaged = importlib.resources.files("wdodge.mjcf").joinpath(self.asset).is_file()
    if not packaged:
      where = "a file in wdodge.mjcf or an absolute path"
      check(os.path.isabs(self.asset), f"{self.name}: asset", where, self.asset)
      check(os.path.isfile(self.asset), f"{self.name}: asset", "an existing file", self.asset)
    try:
      mjm = self.spec().compile()
    except ValueError as error:  # MuJoCo's parse and compile errors
      raise ValueError(f"{self.name}: asset {self.asset!r} does not load: {error}") from error
    for field, read in (("home_key", self.home), ("root_body", self.layout)):
      try:
        read(mjm)
      except KeyError as error:
        raise ValueError(f"{self.name}: {field} {getattr(self, field)!r} is not in the asset: {error}") from error
    check(mjm.nu >= 1, f"{self.name}: asset", "a model with actuators", self.asset)
    _check_free_of_task_names(self.name, mjm)
    _check_meets_the_floor(self.name, mjm, self.geoms(mjm))
    step = self.frame_skip * mjm.opt.timestep
    if not math.isclose(step, ENV_STEP_S, rel_tol=1e-6):
      warn_user(f"{self.name}: an env step of {step:g} s (frame_skip x timestep), not the tasks' {ENV_STEP_S} s: "
                "the shot period and episode length are counted in env steps")  # fmt: skip
    return mjm

  def fingerprint(self) -> str:
    """sha256 of the asset file's bytes and the other fields: a run records it so that a
    resume over an edited robot is refused (files the asset includes are not read)."""
    # The camera is left out: it changes what a depth obs shows, not the robot a run trained.
    fields = {name: value for name, value in dataclasses.asdict(self).items() if name not in ("asset", "camera")}
    digest = hashlib.sha256(json.dumps(fields, sort_keys=True).encode())
    with importlib.resources.as_file(importlib.resources.files("wdodge.mjcf")) as folder:
      digest.update((folder / self.asset).read_bytes())  # as spec() reads it: an absolute path stays one
    return digest.hexdigest()

  def spec(self) -> mujoco.MjSpec:
    # The whole folder, not the file: an asset finds its meshes beside it, also from a zipped install.
    with importlib.resources.as_file(importlib.resources.files("wdodge.mjcf")) as folder:
      return mujoco.MjSpec.from_file(str(folder / self.asset))

  def root(self, mjm: mujoco.MjModel) -> tuple[int, int]:
    """(qpos address, dof address) of the root's free joint."""
    body = mjm.body(self.root_body)
    if body.jntnum[0] < 1 or mjm.jnt_type[body.jntadr[0]] != mujoco.mjtJoint.mjJNT_FREE:
      raise ValueError(f"{self.name}: root body {self.root_body!r} must carry a free joint")
    joint = body.jntadr[0]
    return int(mjm.jnt_qposadr[joint]), int(mjm.jnt_dofadr[joint])

  def bodies(self, mjm: mujoco.MjModel) -> np.ndarray:
    """Mask (nbody,) of the robot's bodies: the root's subtree."""
    return mjm.body_rootid == mjm.body(self.root_body).id

  def layout(self, mjm: mujoco.MjModel) -> RobotLayout:
    """The robot's slots in qpos and qvel, as the kernels take them."""
    qposadr, dofadr = self.root(mjm)
    joints = np.flatnonzero(self.bodies(mjm)[mjm.jnt_bodyid])
    nq = sum(_joint_width(mjm.jnt_type[j], qpos=True) for j in joints)
    nv = sum(_joint_width(mjm.jnt_type[j], qpos=False) for j in joints)
    if not (joints == np.arange(joints[0], joints[0] + len(joints))).all() or mjm.jnt_qposadr[joints[0]] != qposadr:
      raise ValueError(f"{self.name}: the robot's joints must be contiguous in qpos, root first")
    return make_layout(qposadr, dofadr, nq, nv, self.noise_root)

  def state_size(self, mjm: mujoco.MjModel) -> int:
    """Width of s_o, the robot's own state in every task's obs: qpos without the root's x, y, then qvel."""
    layout = self.layout(mjm)
    return layout.nq - 2 + layout.nv

  def geoms(self, mjm: mujoco.MjModel) -> np.ndarray:
    """Mask (ngeom,) of the robot's geoms."""
    return self.bodies(mjm)[mjm.geom_bodyid]

  def home(self, mjm: mujoco.MjModel) -> np.ndarray:
    """qpos (nq,) the episodes start from: the home keyframe's, else qpos0. (qpos0 itself
    must stay: MuJoCo measures hinge angles from it.)"""
    return (mjm.key(self.home_key).qpos if self.home_key is not None else mjm.qpos0).astype(np.float32)

  def action_map(self, mjm: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(offset, scale), each (nu,): ctrl = clamp(offset + scale * action, ctrlrange)."""
    if self.action_scale is None:
      return np.zeros(mjm.nu, np.float32), np.ones(mjm.nu, np.float32)
    joints = mjm.actuator_trnid[:, 0]
    offset = self.home(mjm)[mjm.jnt_qposadr[joints]]
    return offset.astype(np.float32), np.full(mjm.nu, self.action_scale, np.float32)


_TASK_NAMES = (("body", "nbody", r"ball\d*"), ("joint", "njnt", r"ball\d*_root"), ("geom", "ngeom", r"ball\d*_geom"))
"""(kind, its count in MjModel, the names the dodge-ball task gives its balls' elements of it):
models.ball_names, which imports this module."""


def _check_free_of_task_names(robot: str, mjm: mujoco.MjModel) -> None:
  """A robot element named as the dodge-ball task names its balls' would clash in its build."""
  for kind, count, pattern in _TASK_NAMES:
    for i in range(getattr(mjm, count)):
      name = getattr(mjm, kind)(i).name
      if re.fullmatch(pattern, name):
        raise ValueError(f"{robot}: {kind} name {name!r} is taken by the dodge-ball task's balls; rename it")


def _check_meets_the_floor(robot: str, mjm: mujoco.MjModel, robot_geoms: np.ndarray) -> None:
  """Some robot geom collides with a geom of the world body (its floor), by MuJoCo's
  contype/conaffinity rule: else the robot falls through, and no ball ever reaches it."""
  world = mjm.geom_bodyid == 0
  contype, conaffinity = mjm.geom_contype, mjm.geom_conaffinity
  meets = (contype[robot_geoms][:, None] & conaffinity[world]) | (conaffinity[robot_geoms][:, None] & contype[world])
  if not meets.any():
    raise ValueError(f"{robot}: no robot geom collides with a floor geom (a geom of the world body, by their "
                     "contype and conaffinity bits): the robot would fall through")  # fmt: skip


def _joint_width(joint_type: int, qpos: bool) -> int:
  free, ball = mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL
  if joint_type == free:
    return 7 if qpos else 6
  if joint_type == ball:
    return 4 if qpos else 3
  return 1
