"""Task configs. Frozen dataclasses: one instance describes an env and is never mutated.

Each value here seeds a per-world parameter array of the env (``env.params``), so a
learner can randomise any of them per world without rebuilding or recapturing the env.
"""

import dataclasses
from typing import Literal

from wdodge.checks import check, check_bools, check_counts, check_finite, check_range, is_int


@dataclasses.dataclass(frozen=True)
class SimConfig:
  """What every ant task shares."""

  frame_skip: int = 5
  """Physics steps (dt 0.01 s) per env step."""
  reset_noise_scale: float = 0.1
  """Ant-v5's start noise: qpos0 + U(-s, s), qvel = s * N(0, 1)."""
  terminate_when_unhealthy: bool = False
  """End an episode (terminated) when the torso is unhealthy: its height leaves
  healthy_z_range or its up axis tilts below healthy_min_up."""
  healthy_z_range: tuple[float, float] = (0.2, 1.0)
  """Torso heights (m) counted as healthy."""
  healthy_min_up: float = -1.0
  """Lowest z component of the torso's up axis counted as healthy: 1 upright, 0 on its side,
  -1 (any orientation, Ant-v5's rule) upside down. An ant on its back rests at z 0.27,
  inside Ant-v5's height range."""
  cone: Literal["pyramidal", "elliptic"] = "pyramidal"
  """Friction cone. Pyramidal is Ant-v5's and the cheaper; elliptic does not depend on the
  contact's tangent frame, which mujoco-warp and MuJoCo C choose differently."""
  nconmax: int | None = None
  """Contacts allocated per world (the buffer is shared by all worlds); None: the most the
  model's collision pairs can make (wdodge.models.contact_bound), so no step can overflow."""
  njmax: int | None = None
  """Constraint rows allocated per world; None: the most the model's contacts, joint limits
  and equalities can need (wdodge.models.constraint_bound)."""
  check_actions: bool = True
  """Refuse actions with NaN/inf with an error (one device-to-host sync a step on CUDA).
  Off, such a world's non-finite entries become 0 and the world is reset as bad
  (info["bad_action"]), inside the graph."""
  graph: bool = True
  """Replay the step as a captured graph (CUDA graph, or Warp's CPU graph)."""

  def __post_init__(self):
    check_counts(self, "frame_skip", int32=True)
    for name in ("nconmax", "njmax"):
      value = getattr(self, name)
      check(value is None or (is_int(value) and value >= 1), name, "an int >= 1 or None (from the model)", value)
    check_bools(self, "terminate_when_unhealthy", "check_actions", "graph")
    check_finite(self, "reset_noise_scale")
    check(self.reset_noise_scale >= 0.0, "reset_noise_scale", ">= 0", self.reset_noise_scale)
    check_range("healthy_z_range", self.healthy_z_range)
    check_finite(self, "healthy_min_up")
    check(-1.0 <= self.healthy_min_up <= 1.0, "healthy_min_up", "in [-1, 1]", self.healthy_min_up)
    check(self.cone in ("pyramidal", "elliptic"), "cone", "'pyramidal' or 'elliptic'", self.cone)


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
    check(self.spawn_distance > radius, "spawn_distance", f"> ball_radius ({radius}): the ball spawns clear of the torso",
          self.spawn_distance)  # fmt: skip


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
