"""Task configs. Frozen dataclasses: one instance describes an env and is never mutated.

Each value here seeds a per-world parameter array of the env (``env.params``), so a
learner can randomise any of them per world without rebuilding or recapturing the env.
The robot is apart from the task: ``robot`` names it, and fields left None take its values.
"""

import dataclasses
import math
from typing import Literal

from wdodge.checks import (
  INT32_MAX,
  check,
  check_bools,
  check_counts,
  check_finite,
  check_range,
  is_finite,
  is_int,
  plain_fields,
  warn_user,
)
from wdodge.envs.depth import OBS_MODES, DepthConfig, as_depth
from wdodge.envs.physics import PhysicsConfig, as_physics

MIN_BALL_RADIUS = 1e-3  # below ~1e-5 m the ball's mass and inertia fall under mjMINVAL and MuJoCo refuses the model
MAX_FRAME_SKIP = 1000  # physics steps an env step: 10 s of the ant's; beyond, one step never seems to end
MAX_BALLS = 64  # balls a world: each is a body of the model, compiled in seconds up to here (1,000 take minutes)
# Contacts and constraint rows a world: far above any model's bound here (the ant's 39 and 164), and
# small enough that the memory check's one-world allocation stays under a GiB.
MAX_BUFFER_ROWS = 2**20
# Lengths (m), speeds (m/s) and the ball's gravity (m/s^2) of a shot, and reward weights: bounds far
# past any task's, inside which positions, their squares and an episode's return stay finite in
# float32 (a shot from 1e30 m gives inf obs).
MAX_LENGTH = 1e4
MAX_SPEED = 1e4
MAX_ACCELERATION = 1e4
MAX_REWARD = 1e6
MAX_SCENE = 1e6  # scene bounds (m, m/s): float32 keeps positions to 0.1 m out there
MAX_RESET_NOISE = 10.0  # the start noise's scale (rad, m; qvel per s): 1e12 made every world NaN at once


@dataclasses.dataclass(frozen=True)
class SimConfig:
  """What every task shares. Fields left None take the robot's value (wdodge.robots)."""

  robot: str = "ant"
  """The robot the task carries: a name of wdodge.robots ("ant", "go1", one registered or
  named by an entry point), or a wdodge.robots.Robot, registered and kept by its name."""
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
  scene_half_width: float = 1000.0
  """Largest |x| or |y| (m) of the robot's root: a world whose robot goes further (flung
  away by an unlimited actuator, say) is reset as bad (info["out_of_scene"])."""
  scene_z_range: tuple[float, float] = (-10.0, 1000.0)
  """Heights (m) the robot's root may take: below (through or off the floor) or above, its
  world is reset as bad (info["out_of_scene"])."""
  max_qvel: float = 1000.0
  """Largest |qvel| entry of the robot (m/s, rad/s): a world past it is reset as bad
  (info["too_fast"]), before its speeds overflow. A robot's fastest joints move at a few
  tens of rad/s; a ball may fly faster."""
  check_actions: bool = True
  """Refuse actions with NaN/inf with an error (one device-to-host sync a step on CUDA).
  Off, such a world's non-finite entries become 0 and the world is reset as bad
  (info["bad_action"]), inside the graph."""
  graph: bool = True
  """Replay the step as a captured graph (CUDA graph, or Warp's CPU graph)."""
  obs_mode: Literal["state", "depth"] = "state"
  """"state": the task's obs tensor. "depth": a dict of "state" (s_o, the robot's own state)
  and "depth" (N, C, H, W), the robot's head camera (wdodge.envs.camera; ball tasks only)."""
  depth: DepthConfig = DepthConfig()
  """The depth image's options (wdodge.envs.depth), read where obs_mode is "depth"."""

  def __post_init__(self):
    from wdodge import robots  # noqa: PLC0415  (robots import the kernels; configs stay light to import)

    plain_fields(self)
    if isinstance(self.robot, robots.Robot):
      robots.register(self.robot)
      object.__setattr__(self, "robot", self.robot.name)
    robots.get(self.robot)
    skip = self.frame_skip
    check(skip is None or (is_int(skip) and 1 <= skip <= MAX_FRAME_SKIP), "frame_skip",
          f"an int in [1, {MAX_FRAME_SKIP}] or None (the robot's)", skip)  # fmt: skip
    for name in ("nconmax", "njmax"):
      value = getattr(self, name)
      ok = value is None or (is_int(value) and 1 <= value <= MAX_BUFFER_ROWS)
      check(ok, name, f"an int in [1, {MAX_BUFFER_ROWS:,}] or None (from the model)", value)
    check_bools(self, "terminate_when_unhealthy", "check_actions", "graph")
    if self.reset_noise_scale is not None:
      check_finite(self, "reset_noise_scale")
      check(0.0 <= self.reset_noise_scale <= MAX_RESET_NOISE, "reset_noise_scale", f"in [0, {MAX_RESET_NOISE}]",
            self.reset_noise_scale)  # fmt: skip
    if self.healthy_z_range is not None:
      check_range("healthy_z_range", self.healthy_z_range)
    check_finite(self, "healthy_min_up")
    for name in ("scene_half_width", "max_qvel"):
      value = getattr(self, name)
      check(is_finite(value) and 0.0 < value <= MAX_SCENE, name, f"a number in (0, {MAX_SCENE:g}]", value)
    check_range("scene_z_range", self.scene_z_range)
    check(max(map(abs, self.scene_z_range)) <= MAX_SCENE, "scene_z_range", f"within [-{MAX_SCENE:g}, {MAX_SCENE:g}]",
          self.scene_z_range)  # fmt: skip
    check(-1.0 <= self.healthy_min_up <= 1.0, "healthy_min_up", "in [-1, 1]", self.healthy_min_up)
    object.__setattr__(self, "physics", as_physics(self.physics))
    check(self.obs_mode in OBS_MODES, "obs_mode", f"one of {list(OBS_MODES)}", self.obs_mode)
    object.__setattr__(self, "depth", as_depth(self.depth))
    cone = self.cone
    check(cone in ("pyramidal", "elliptic", None), "cone", "'pyramidal', 'elliptic' or None (the asset's)", cone)


@dataclasses.dataclass(frozen=True)
class DodgeBallConfig(SimConfig):
  """The dodge-ball task. The defaults are the paper's: one ball every 100 steps, shot from
  5 m at 2 m/s at where the torso is, flying straight."""

  max_episode_steps: int = 1000
  """Env steps per episode (then truncated)."""
  num_balls: int = 1
  """Balls per world B, each with its own schedule, hit and 6 obs entries; baked into the model."""
  respawn_period: int | tuple[int, ...] = 100
  """Env steps between two shots of a ball: one for every ball, or one per ball (B)."""
  respawn_phase: int | tuple[int, ...] | None = None
  """Env step of each ball's first shot in an episode (then one every respawn_period): one
  for every ball, one per ball, or None: staggered over the first ball's period, ball b
  at b * period // B (0 for one ball). Until then a ball waits, unseen, far above."""
  ball_radius: float = 0.15
  """Ball radius (m), at least 1 mm; baked into the model."""
  ball_speed: float | tuple[float, float] = 2.0
  """Ball speed (m/s) at its shot, or a range (lo, hi) drawn from uniformly per shot. Under
  ball_gravity: the aim point's distance over the flight time."""
  spawn_distance: float | tuple[float, float] = 5.0
  """Horizontal distance (m) from the torso at which a ball is shot, or a range (lo, hi)."""
  spawn_height: tuple[float, float] = (0.3, 0.9)
  """Range (m) of a ball's height at its shot."""
  spawn_arc: tuple[float, float] = (0.0, 2.0 * math.pi)
  """Range (lo, hi) of the shot's bearing from the torso (rad, world frame, from +x), lo <
  hi <= lo + 2 pi: the full circle by default."""
  lead_aim: bool = False
  """Aim where the torso will be if it keeps its horizontal velocity (the intercept of a
  straight flight; where there is none, at the torso's position); False: at the torso's
  position at the shot (the paper)."""
  aim_noise: float = 0.0
  """Radius (m) of a horizontal disc around the aim point from which the aim is drawn uniformly."""
  ball_gravity: float = 0.0
  """Gravity (m/s^2) on the balls: 0 flies them straight (the paper), 9.81 lobs them on the
  ballistic arc that reaches the aim point."""
  ball_collisions: bool = False
  """Balls collide with each other; baked into the model."""
  hit_reward: float = -5.0
  """Reward for each ball that touches the robot (once per shot)."""
  partial: bool = False
  """Partially observed: a ball is seen only within visibility_radius of the torso."""
  visibility_radius: float = 4.0
  """Distance (m) within which a ball is seen when partial."""

  def __post_init__(self):
    super().__post_init__()
    check_counts(self, "max_episode_steps", int32=True)
    check(is_int(self.num_balls) and 1 <= self.num_balls <= MAX_BALLS, "num_balls", f"an int in [1, {MAX_BALLS}]",
          self.num_balls)  # fmt: skip
    check_bools(self, "partial", "lead_aim", "ball_collisions")
    check_finite(self, "ball_radius", "visibility_radius", positive=True)
    if not self.partial and self.visibility_radius != DodgeBallConfig.visibility_radius:
      # A warning, not an error: one config toggled between partial and full is a common use.
      warn_user(f"visibility_radius={self.visibility_radius} has no effect without partial=True: the full "
                "observation sees every ball")  # fmt: skip
    check(self.ball_radius >= MIN_BALL_RADIUS, "ball_radius",
          f"a radius >= {MIN_BALL_RADIUS} m: MuJoCo refuses a smaller ball's mass and inertia",
          self.ball_radius)  # fmt: skip
    check_finite(self, "hit_reward", "aim_noise", "ball_gravity")
    check_at_most(self, MAX_REWARD, "hit_reward")
    check(0.0 <= self.aim_noise <= MAX_LENGTH, "aim_noise", f"a finite number in [0, {MAX_LENGTH:g}] (m)",
          self.aim_noise)  # fmt: skip
    check(0.0 <= self.ball_gravity <= MAX_ACCELERATION, "ball_gravity",
          f"a finite number in [0, {MAX_ACCELERATION:g}] (m/s^2)", self.ball_gravity)  # fmt: skip
    check_range("spawn_height", self.spawn_height)
    check_at_most(self, MAX_LENGTH, "spawn_height")
    check(self.spawn_height[0] >= self.ball_radius, "spawn_height",
          f"a pair (lo, hi) with lo >= ball_radius ({self.ball_radius}): the ball starts above the floor "
          "(or a smaller ball_radius)",
          self.spawn_height)  # fmt: skip
    check_per_ball(self, "respawn_period", lowest=1)
    if self.respawn_phase is not None:
      check_per_ball(self, "respawn_phase", lowest=0)
    phases = self.per_ball("respawn_phase")  # None: the default stagger, checked as well
    check(max(phases) < self.max_episode_steps, "respawn_phase",
          f"< max_episode_steps ({self.max_episode_steps}) for every ball: a later first shot never comes",
          phases if self.respawn_phase is None else self.respawn_phase)  # fmt: skip
    check_number_or_range(self, "ball_speed", positive=True)
    check_number_or_range(self, "spawn_distance", positive=True)
    check_at_most(self, MAX_SPEED, "ball_speed")
    check_at_most(self, MAX_LENGTH, "spawn_distance")
    radius = self.ball_radius
    check(span(self.spawn_distance)[0] > radius, "spawn_distance",
          f"> ball_radius ({radius}): the ball spawns clear of the torso", self.spawn_distance)  # fmt: skip
    arc = self.spawn_arc
    check_range("spawn_arc", arc)
    check(arc[0] < arc[1] <= arc[0] + 2.0 * math.pi, "spawn_arc", "a pair (lo, hi) with lo < hi <= lo + 2 pi", arc)

  def per_ball(self, name: str) -> tuple[int, ...]:
    """``respawn_period`` or ``respawn_phase`` as one int per ball (B)."""
    value = getattr(self, name)
    if name == "respawn_phase" and value is None:
      first = self.per_ball("respawn_period")[0]
      return tuple(b * first // self.num_balls for b in range(self.num_balls))
    return tuple(value) if isinstance(value, (tuple, list)) else (value,) * self.num_balls


def span(value) -> tuple[float, float]:
  """A number or a range as (lo, hi)."""
  return tuple(value) if isinstance(value, (tuple, list)) else (value, value)


def check_at_most(config, bound: float, *names: str) -> None:
  """Each named field (a number, or each end of a range) is at most ``bound`` in magnitude."""
  for name in names:
    value = getattr(config, name)
    ends = value if isinstance(value, (tuple, list)) else (value,)
    check(all(abs(v) <= bound for v in ends), name, f"at most {bound:g} in magnitude", value)


def check_number_or_range(config, name: str, positive: bool = False) -> None:
  """The field is a finite number (> 0 if ``positive``) or a range (lo, hi) of them with lo <= hi."""
  value = getattr(config, name)
  if isinstance(value, (tuple, list)):
    check_range(name, value)
    check(not positive or value[0] > 0.0, name, "a pair (lo, hi) with 0 < lo <= hi", value)
  else:
    check_finite(config, name, positive=positive)


def check_per_ball(config, name: str, lowest: int) -> None:
  """The field is an int >= ``lowest`` (<= INT32_MAX), or a tuple of num_balls of them."""
  value = getattr(config, name)
  accepted = f"an int >= {lowest} and <= {INT32_MAX}, or a tuple of num_balls ({config.num_balls}) of them"
  values = value if isinstance(value, (tuple, list)) else (value,)
  ok = all(is_int(v) and lowest <= v <= INT32_MAX for v in values)
  check(ok and (values is not value or len(values) == config.num_balls), name, accepted, value)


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
  """Reward per step while the torso is healthy by the rule above: none on an unhealthy step,
  the one that ends the episode included, as in Ant-v5 (which uses 1.0; the paper's walker,
  0; pretrain_low's gpu preset, 1.0)."""
  ctrl_cost_weight: float = 0.0
  """Weight of the squared control cost (Ant-v5 uses 0.5)."""

  def __post_init__(self):
    super().__post_init__()
    check_counts(self, "max_episode_steps", "goal_period", int32=True)
    check_finite(self, "progress_weight", "healthy_reward", "ctrl_cost_weight")
    check_at_most(self, MAX_REWARD, "progress_weight", "healthy_reward", "ctrl_cost_weight")


@dataclasses.dataclass(frozen=True)
class VelocityConfig(DodgeBallConfig):
  """The agile walker's task: track a commanded 2-D velocity (speed 0 to stand) that switches
  at random intervals down to the high level's decision period, while balls are shot at the
  robot to knock it over (the obs holds no ball: impacts are to be met with balance). The ball
  fields are DodgeBallConfig's; the defaults shoot one ball every 50 steps at 2-7 m/s from
  3-5 m, led at the walking root, and cost nothing when they hit (hit_reward 0)."""

  max_episode_steps: int = 500
  """Env steps per episode (then truncated)."""
  terminate_when_unhealthy: bool = True
  """End the episode when the root is unhealthy: a walker knocked over loses the healthy
  rewards to come, so it learns to keep its feet."""
  healthy_min_up: float = 0.0
  """Lowest z component of the root's up axis counted as healthy: past its side it has flipped."""
  respawn_period: int | tuple[int, ...] = 50
  respawn_phase: int | tuple[int, ...] | None = 25
  ball_speed: float | tuple[float, float] = (2.0, 7.0)
  spawn_distance: float | tuple[float, float] = (3.0, 5.0)
  lead_aim: bool = True
  hit_reward: float = 0.0
  command_period: int | tuple[int, int] = (5, 100)
  """Env steps a command is held, or a range (lo, hi) drawn from uniformly per command; a new
  one at every episode start. The lo of 5 is the feudal high level's k."""
  command_speed: float | tuple[float, float] = (0.0, 3.0)
  """Commanded speed (m/s), or a range (lo, hi) drawn from uniformly per command; its hi is the
  low level's top speed, which the high level's subgoal scales to."""
  stop_probability: float = 0.1
  """Share of commands that ask to stand (speed 0)."""
  tracking_weight: float = 1.0
  """Weight of the tracking term |c| - |v - c| (v the root's horizontal velocity, c the command)."""
  healthy_reward: float = 1.0
  """Reward per step while the root is healthy (none on the step that ends the episode)."""
  ctrl_cost_weight: float = 0.0
  """Weight of the squared control cost."""

  def __post_init__(self):
    super().__post_init__()
    check(not self.partial, "partial", "False on Velocity-v0 (its obs holds no ball to hide)", self.partial)
    period = self.command_period
    ends = period if isinstance(period, (tuple, list)) else (period,)
    ok = all(is_int(v) and 1 <= v <= INT32_MAX for v in ends) and (ends is not period or len(ends) == 2)
    check(ok and ends[0] <= ends[-1], "command_period", f"an int in [1, {INT32_MAX}] or a pair (lo, hi) of them "
          "with lo <= hi", period)  # fmt: skip
    check_number_or_range(self, "command_speed")
    check(span(self.command_speed)[0] >= 0.0, "command_speed", "a speed >= 0 (m/s) or a range of them",
          self.command_speed)  # fmt: skip
    check_at_most(self, MAX_SPEED, "command_speed")
    check_finite(self, "stop_probability", "tracking_weight", "healthy_reward", "ctrl_cost_weight")
    check(0.0 <= self.stop_probability <= 1.0, "stop_probability", "in [0, 1]", self.stop_probability)
    check_at_most(self, MAX_REWARD, "tracking_weight", "healthy_reward", "ctrl_cost_weight")
