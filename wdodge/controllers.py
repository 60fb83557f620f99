"""The controllers wdodge.eval rolls out: obs (N, obs_size), or the dict obs of obs_mode "depth"
-> actions (N, action_size).

Each is a small class with ``__call__(obs)`` and ``fork(env, hidden)``: an independent copy
with the same internal state (its clock, held command and random stream) that acts in
``env`` (a twin of the same task, size and config) and ignores the balls in ``hidden`` where
it reads the simulator rather than its obs (the scripted dodger and wdodge.planner). The reaction measure
(wdodge.reaction) steps such a fork with those balls' obs entries zeroed.
"""

import copy
from collections.abc import Callable

import torch

from wdodge.envs.dodgeball import BALL_OBS
from wdodge.feudal import GOAL_SIZE, FeudalPolicy, FrozenLowLevel, subgoal
from wdodge.kernels.dodgeball.respawn import IN_FLIGHT
from wdodge.sac.collect import state_part
from wdodge.sac.policy import FrozenPolicy


class Still:
  """Zero actions: the robot stands, its motors slack."""

  def __init__(self, env):
    self.env = env

  def __call__(self, obs: torch.Tensor) -> torch.Tensor:
    return torch.zeros(self.env.num_worlds, self.env.action_size, device=self.env.device)

  def fork(self, env, hidden: frozenset[int] = frozenset()) -> "Still":
    return Still(env)


class Walk:
  """The low level walking a random direction per world: drawn once (``steady``, k None) or
  anew every k steps (``random``), from a torch.Generator seeded by ``seed``."""

  def __init__(self, env, low: FrozenLowLevel, seed: int, k: int | None):
    self.env, self.low, self.k = env, low, k
    self.generator = torch.Generator().manual_seed(seed)
    self.goal = self._directions()
    self.steps = 0

  def _directions(self) -> torch.Tensor:
    draw = torch.randn(self.env.num_worlds, GOAL_SIZE, generator=self.generator)
    return self.low.walk_command(subgoal(draw.to(self.env.device)))

  def __call__(self, obs: torch.Tensor) -> torch.Tensor:
    if self.k is not None and self.steps % self.k == 0:
      self.goal = self._directions()
    self.steps += 1
    return self.low(state_part(obs, self.env.state_size), self.goal)

  def fork(self, env, hidden: frozenset[int] = frozenset()) -> "Walk":
    twin = copy.copy(self)
    twin.env, twin.goal = env, self.goal.clone()
    twin.generator = torch.Generator()
    twin.generator.set_state(self.generator.get_state())
    return twin


class Policy:
  """A trained policy: ``act`` (a FrozenPolicy or a FeudalPolicy) on the obs as ``fit`` shapes it."""

  def __init__(self, act: FrozenPolicy | FeudalPolicy, fit: Callable[[torch.Tensor], torch.Tensor]):
    self.act, self.fit = act, fit

  def __call__(self, obs: torch.Tensor) -> torch.Tensor:
    return self.act(self.fit(obs))

  def fork(self, env, hidden: frozenset[int] = frozenset()) -> "Policy":
    act = self.act
    if isinstance(act, FeudalPolicy):  # its clock and held goal; the networks are shared, frozen
      act = copy.copy(act)
      act.goal = None if self.act.goal is None else self.act.goal.clone()
    return Policy(act, self.fit)


class Dodger:
  """The scripted dodger: reads the true ball states from the simulator and walks away from
  the most imminent threat's line of flight.

  Every k steps (as the feudal agent decides) it takes, per world, the balls in flight
  (``info["ball_status"]`` 0, not in ``hidden``) that approach the root and whose straight
  line passes within ``margin`` (m) of it horizontally, and of those the one of least time
  to its closest approach; it commands the low level to walk perpendicular to that ball's
  horizontal velocity, on the side of the line the root is on (the left of the flight where
  the root is on it). With no threat it keeps walking its last direction at the low level's top
  speed (+x before any), over either command form: a lead-aimed ball is led at a walker, who
  dodges it by any change of velocity, while a robot at rest is aimed at exactly and must first
  start (over the agile ant, standing between threats was hit by 79 % of DodgeBallReact-v0's
  balls, walking on by 44 %). It is an upper baseline: a learned high level sees only its obs.
  """

  relative_motion = False
  """Read each flight relative to the root's own velocity (the planner does), rather than
  against the root where it stands (the dodger's rule, whose committed numbers stand)."""

  def __init__(self, env, low: FrozenLowLevel, k: int, margin: float, hidden: frozenset[int] = frozenset()):
    self.env, self.low, self.k, self.margin = env, low, k, margin
    self.hidden = frozenset(hidden)
    self.direction = torch.zeros(env.num_worlds, GOAL_SIZE, device=env.device)
    self.direction[:, 0] = 1.0
    self.goal = self.low.walk_command(self.direction)
    self.steps = 0

  def away(self) -> tuple[torch.Tensor, torch.Tensor]:
    """Per world: the unit direction (N, 2) away from the most imminent threat's line, and
    whether there is one (N,) bool."""
    unit, threat, _ = self.imminent()
    return unit, threat

  def imminent(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``away()`` and the most imminent threat's time to its closest approach (N,) s, inf where none."""
    env = self.env
    rel = (env.ball_pos - env.root_pos[:, None])[..., :2]  # ball from root (N, B, 2)
    vel = env.ball_vel[..., :2]
    if self.relative_motion:  # the flight as the walking root sees it: a lead-aimed ball heads at it
      vel = vel - env.root_vel[:, None, :2]
    speed2 = (vel * vel).sum(-1).clamp(min=1e-12)
    time_to_closest = -(rel * vel).sum(-1) / speed2  # > 0: approaching
    miss = rel + time_to_closest[..., None] * vel  # closest point of the line from the root
    threat = (env.info["ball_status"] == IN_FLIGHT) & self.shown() & (time_to_closest > 0)
    threat &= miss.norm(dim=-1) < self.margin
    time = torch.where(threat, time_to_closest, torch.inf)
    imminent = time.argmin(dim=1)
    rows = torch.arange(env.num_worlds, device=env.device)
    off, v = -miss[rows, imminent], vel[rows, imminent]  # root from the line; the flight
    left = torch.stack([-v[:, 1], v[:, 0]], dim=1)
    off = torch.where(off.norm(dim=1, keepdim=True) > 1e-6, off, left)
    return off / off.norm(dim=1, keepdim=True).clamp(min=1e-12), threat.any(dim=1), time[rows, imminent]

  def shown(self) -> torch.Tensor:
    """(B,) bool: the balls it reads, those not in ``hidden``."""
    shown = torch.ones(self.env.num_balls, dtype=torch.bool, device=self.env.device)
    shown[list(self.hidden)] = False
    return shown

  def __call__(self, obs: torch.Tensor) -> torch.Tensor:
    if self.steps % self.k == 0:
      self.decide()
    self.steps += 1
    return self.low(state_part(obs, self.env.state_size), self.goal)

  def decide(self) -> None:
    """Sets the command held for the next k steps: away from the most imminent threat, else on."""
    unit, threat = self.away()
    self.direction = torch.where(threat[:, None], unit, self.direction)
    self.goal = self.low.walk_command(self.direction)

  def fork(self, env, hidden: frozenset[int] = frozenset()) -> "Dodger":
    twin = copy.copy(self)
    twin.env, twin.hidden = env, self.hidden | frozenset(hidden)
    twin.direction, twin.goal = self.direction.clone(), self.goal.clone()
    return twin


def hide(obs: torch.Tensor | dict, state_size: int, balls: frozenset[int]) -> torch.Tensor | dict:
  """A copy of ``obs`` with the 6 entries of each ball in ``balls`` zeroed: unseen. The dict obs
  of obs_mode "depth" holds no ball entries: it is returned as it is (its env's camera hides the
  balls, DodgeBallEnv.hide_from_camera)."""
  if isinstance(obs, dict):
    return obs
  hidden = obs.clone()
  for b in balls:
    hidden[:, state_size + BALL_OBS * b : state_size + BALL_OBS * (b + 1)] = 0.0
  return hidden
