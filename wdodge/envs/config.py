"""Task configs. Frozen dataclasses: one instance describes an env and is never mutated.

Each value here seeds a per-world parameter array of the env (``env.params``), so a
learner can randomise any of them per world without rebuilding or recapturing the env.
The robot is apart from the task: ``robot`` names it, and fields left None take its values.
"""

import dataclasses
from typing import Literal

from wdodge.checks import check, check_bools, check_counts, check_finite, check_range, is_int
from wdodge.envs.physics import PhysicsConfig, as_physics


@dataclasses.dataclass(frozen=True)
class SimConfig:
  """What every task shares. Fields left None take the robot's value (wdodge.robots)."""

  robot: str = "ant"
  """The robot the task carries: one of wdodge.robots.ROBOTS ("ant", "go1")."""
  frame_skip: int | None = None
  """Physics steps per env step; None: the robot's (an env step of 0.05 s: 5 for the ant's
  dt of 0.01 s, 10 for the Go1's 0.005 s)."""
  reset_noise_scale: float | None = None
  """Start noise s: qpos0 + U(-s, s) on the robot's noised coordinates, qvel = s * N(0, 1);
  None: the robot's (the ant's 0.1 is Ant-v5's)."""
  terminate_when_unhealthy: bool = False
  """End an episode (terminated) when the robot is unhealthy: its root's height leaves
  healthy_z_range or its up axis tilts below healthy_min_up."""
  healthy_z_range: tuple[float, float] | None = None
  """Root heights (m) counted as healthy; None: the robot's (the ant's (0.2, 1.0) is Ant-v5's)."""
  healthy_min_up: float = -1.0
  """Lowest z component of the root's up axis counted as healthy: 1 upright, 0 on its side,
  -1 (any orientation, Ant-v5's rule) upside down. An ant on its back rests at z 0.27,
  inside Ant-v5's height range."""
  cone: Literal["pyramidal", "elliptic"] | None = None
  """Friction cone; None: the asset's (the ant's pyramidal, Ant-v5's and the cheaper; the
  Go1's elliptic, which its impratio of 100 needs to stay finite). Elliptic does not depend
  on the contact's tangent frame, which mujoco-warp and MuJoCo C choose differently."""
  nconmax: int | None = None
  """Contacts allocated per world (the buffer is shared by all worlds); None: the most the
  model's collision pairs can make (wdodge.models.contact_bound), so no step can overflow."""
  njmax: int | None = None
  """Constraint rows allocated per world; None: the most the model's contacts, joint limits
  and equalities can need (wdodge.models.constraint_bound)."""
  physics: PhysicsConfig = PhysicsConfig()
  """Solver and collision options (wdodge.envs.physics): a preset ("paper", the asset's own,
  or "fast") and the options that override it; a preset's name or a dict of the fields is
  taken for the PhysicsConfig they make."""
  check_actions: bool = True
  """Refuse actions with NaN/inf with an error (one device-to-host sync a step on CUDA).
  Off, such a world's non-finite entries become 0 and the world is reset as bad
  (info["bad_action"]), inside the graph."""
  graph: bool = True
  """Replay the step as a captured graph (CUDA graph, or Warp's CPU graph)."""

  def __post_init__(self):
    from wdodge import robots  # noqa: PLC0415  (robots import the kernels; configs stay light to import)

    robots.get(self.robot)
    if self.frame_skip is not None:
      check_counts(self, "frame_skip", int32=True)
    for name in ("nconmax", "njmax"):
      value = getattr(self, name)
      check(value is None or (is_int(value) and value >= 1), name, "an int >= 1 or None (from the model)", value)
    check_bools(self, "terminate_when_unhealthy", "check_actions", "graph")
    if self.reset_noise_scale is not None:
      check_finite(self, "reset_noise_scale")
      check(self.reset_noise_scale >= 0.0, "reset_noise_scale", ">= 0", self.reset_noise_scale)
    if self.healthy_z_range is not None:
      check_range("healthy_z_range", self.healthy_z_range)
    check_finite(self, "healthy_min_up")
    check(-1.0 <= self.healthy_min_up <= 1.0, "healthy_min_up", "in [-1, 1]", self.healthy_min_up)
    object.__setattr__(self, "physics", as_physics(self.physics))
    cone = self.cone
    check(cone in ("pyramidal", "elliptic", None), "cone", "'pyramidal', 'elliptic' or None (the asset's)", cone)


@dataclasses.dataclass(frozen=True)
class DodgeBallConfig(SimConfig):
  """The dodge-ball task of the paper."""

  max_episode_steps: int = 1000
  """Env steps per episode (then truncated)."""
  respawn_period: int = 100
  """A new ball every this many env steps, the first at the episode's start."""
  ball_radius: float = 0.15
  """Ball radius (m); baked into the model."""
  ball_speed: float = 2.0
  """Ball speed (m/s) at spawn."""
  spawn_distance: float = 5.0
  """Horizontal distance (m) from the torso at which the ball spawns."""
  spawn_height: tuple[float, float] = (0.3, 0.9)
  """Range (m) of the ball's spawn height; it is aimed at the torso from there."""
  hit_reward: float = -5.0
  """Reward for each ball that touches the ant (once per ball)."""
  partial: bool = False
  """Partially observed: the ball is seen only within visibility_radius of the torso."""
  visibility_radius: float = 4.0
  """Distance (m) within which the ball is seen when partial."""

  def __post_init__(self):
    super().__post_init__()
    check_counts(self, "max_episode_steps", "respawn_period", int32=True)
    check_bools(self, "partial")
    check_finite(self, "ball_radius", "ball_speed", "spawn_distance", "visibility_radius", positive=True)
    check_finite(self, "hit_reward")
    check_range("spawn_height", self.spawn_height)
    radius = self.ball_radius
    accepted = f"> ball_radius ({radius}): the ball spawns clear of the torso"
    check(self.spawn_distance > radius, "spawn_distance", accepted, self.spawn_distance)


@dataclasses.dataclass(frozen=True)
class DirectionConfig(SimConfig):
  """The direction task: walk along a commanded 2-D direction (low-level pretraining)."""

  max_episode_steps: int = 300
  """Env steps per episode (then truncated)."""
  terminate_when_unhealthy: bool = True
  """End the episode when the torso is unhealthy (see healthy_min_up): the walker learns to
  stay upright instead of flipping over and rolling."""
  healthy_min_up: float = 0.0
  """Lowest z component of the torso's up axis counted as healthy: past its side, the ant
  has flipped."""
  goal_period: int = 100
  """A new goal direction every this many env steps, the first at the episode's start."""
  progress_weight: float = 1.0
  """Weight of the torso's velocity along the goal direction."""
  healthy_reward: float = 0.0
  """Reward per step for being alive (Ant-v5 uses 1.0)."""
  ctrl_cost_weight: float = 0.0
  """Weight of the squared control cost (Ant-v5 uses 0.5)."""

  def __post_init__(self):
    super().__post_init__()
    check_counts(self, "max_episode_steps", "goal_period", int32=True)
    check_finite(self, "progress_weight", "healthy_reward", "ctrl_cost_weight")
