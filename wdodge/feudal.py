"""Feudal agent: a high-level SAC picks a walking command, a frozen low level walks it.

The low level is a SAC policy pretrained on Direction-v0 or Velocity-v0 (obs [s_o, c (2)] ->
motor commands: 27 and 8 for the ant). Its command c takes one of two forms:
  "direction" (Direction-v0, the paper's): a unit direction g in the world frame;
  "velocity" (Velocity-v0, the agile walker): a velocity (m/s) in the world frame, its length the
    speed, from 0 (stand) to the low level's max_speed.
The high level is a SAC policy on DodgeBall-v0 whose action a is turned into the subgoal c, held
for k env steps: g = a / |a| for the paper's 2-D action ("vector"), g = (cos pi a, sin pi a) for a
1-D one ("angle"), c = max_speed a / max(1, |a|) for a velocity low level ("velocity").

High-level transitions are per world and asynchronous: a window opens with a decision,
collects the sum of the env rewards, and closes after k env steps or at the episode's
end, whichever comes first. A closed window is one high-level transition
(obs at the decision, a, reward sum, obs after the window, bootstrap), discounted by the
high level's gamma once per transition whatever its length. Windows closed by a
termination do not bootstrap; windows closed by a truncation or by k do. Windows of a
world reset as bad (info["bad_reset"]) are dropped. With sac.n_step > 1, n closed windows
of a world make one transition (wdodge.sac.nstep).
"""

import dataclasses
import hashlib
import os
import pathlib
from typing import TYPE_CHECKING, Literal

import torch

from wdodge.checks import check, check_bools, check_count, check_counts
from wdodge.sac import SAC, ReplayBuffer, SACConfig
from wdodge.sac.capture import CollectStep
from wdodge.sac.collect import (
  BatchedEnv,
  EpisodeStats,
  clone_obs,
  copy_obs,
  env_state,
  final_next_obs,
  map_obs,
  restore_env,
  rows_where,
  state_part,
  uniform_actions,
  valid_rows,
)
from wdodge.sac.learner import Learner, obs_mode
from wdodge.sac.nstep import NStepWriter
from wdodge.sac.overlap import ActingCopy
from wdodge.sac.pixels import PixelConfig, pixel_agent
from wdodge.sac.policy import FrozenPolicy

if TYPE_CHECKING:
  from wdodge.robots import Robot

GOAL_SIZE = 2
MIN_ACTION_NORM = 1e-6
# The high level's action size by subgoal form. "angle" drops the vector's length, which the
# subgoal ignores: SAC would otherwise spend entropy and critic capacity on a dimension with no effect.
SUBGOAL_ACTION_SIZES = {"vector": 2, "angle": 1, "velocity": 2}
# The low level's command form each subgoal form drives.
SUBGOAL_COMMANDS = {"vector": "direction", "angle": "direction", "velocity": "velocity"}


def check_subgoal_action_size(size: int) -> None:
  ok = size in SUBGOAL_ACTION_SIZES.values()
  check(ok, "the high level's action size (the subgoal's)", "2 (a vector) or 1 (an angle / pi)", size)


def subgoal(action: torch.Tensor) -> torch.Tensor:
  """Unit direction g (B, 2) from high-level actions: (B, 2) vectors or (B, 1) angles / pi.

  A vector shorter than MIN_ACTION_NORM has no direction; it maps to the default
  direction (1, 0), +x in the world frame, so g is always a unit vector as in the low
  level's training. An angle a in [-1, 1] is the direction pi a from +x, counterclockwise.
  """
  check_subgoal_action_size(action.shape[-1])
  if action.shape[-1] == 1:
    angle = torch.pi * action
    return torch.cat([torch.cos(angle), torch.sin(angle)], dim=-1)
  norm = action.norm(dim=-1, keepdim=True)
  default = torch.zeros_like(action)
  default[..., 0] = 1.0  # built on the device: no host-to-device copy per step
  return torch.where(norm > MIN_ACTION_NORM, action / norm.clamp(min=MIN_ACTION_NORM), default)


def velocity_subgoal(action: torch.Tensor, max_speed: float) -> torch.Tensor:
  """Velocity command c (B, 2), m/s: the action (B, 2) with its length clipped to 1, times
  ``max_speed``; the action box's corners run no faster than its edges' middles."""
  norm = action.norm(dim=-1, keepdim=True)
  return action * (max_speed / norm.clamp(min=1.0))


def check_subgoal_form(form: str, low: "FrozenLowLevel", low_name: str = "the low level") -> None:
  """Refuses a high level whose subgoal form commands another form than ``low`` takes."""
  if form not in SUBGOAL_COMMANDS:
    raise ValueError(f"subgoal must be one of {sorted(SUBGOAL_COMMANDS)}, got {form!r}")
  if SUBGOAL_COMMANDS[form] != low.command_form:
    fits = " or ".join(repr(f) for f, c in SUBGOAL_COMMANDS.items() if c == low.command_form)
    raise ValueError(f"a high level of subgoal {form!r} commands a {SUBGOAL_COMMANDS[form]}; {low_name} takes a "
                     f"{low.command_form} command (pretrained on {low.task}): use subgoal {fits} or a low level "
                     "of the other form")  # fmt: skip


def low_sha256(path: str | os.PathLike) -> str:
  """The fingerprint of a low level's file that a train_high run records (its low_sha256)."""
  return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def feudal_use(k: int, low_checkpoint: str | os.PathLike) -> dict[str, object]:
  """How a high level acts here, as the dotted fields its training run recorded: what
  FrozenPolicy.warn_if_used_otherwise compares (the caller adds env.partial)."""
  return {"feudal.k": k, "low_sha256": low_sha256(low_checkpoint)}


class FrozenLowLevel(FrozenPolicy):
  """A pretrained low-level policy that never trains: eval mode, no gradients.

  Maps (s_o (B, state_size), g (B, 2)) to motor commands (B, action_size) through the saved
  observation normaliser; the mean action by default, a sample when deterministic is False.
  """

  @classmethod
  def from_checkpoint(
    cls,
    path: str | os.PathLike,
    device: torch.device | str,
    deterministic: bool = True,
    state_size: int | None = None,
    robot: "Robot | None" = None,
  ) -> "FrozenLowLevel":
    """Loads the actor (and normaliser) of a pretrain_low policy.pt or checkpoint.pt onto
    device; ``state_size`` (the robot's s_o width) is checked against it when given, and a
    warning tells of a low level pretrained on another version of ``robot`` (its run's
    robot_sha256: the asset or fields edited since; files of older runs hold none)."""
    low = super().from_checkpoint(path, device, deterministic)
    low.check_fits(path, state_size, robot)
    return low

  def check_fits(self, path: str | os.PathLike, state_size: int | None = None, robot: "Robot | None" = None) -> None:
    """Raises where it does not take ``state_size`` (when given) plus a goal; warns where it
    was pretrained on another version of ``robot`` (when given). ``path``: its file, for the message."""
    if state_size is not None and self.obs_size != state_size + GOAL_SIZE:
      raise ValueError(
        f"a low level for this robot takes obs of size {state_size + GOAL_SIZE} (s_o, g); {path} has {self.obs_size}"
      )
    if robot is not None:
      self.warn_if_trained_on_another(robot, path)

  @property
  def state_size(self) -> int:
    return self.obs_size - GOAL_SIZE

  @property
  def env_config(self) -> dict:
    """The env config of the run that trained it ({} where its file records none)."""
    env = self.trained_config.get("env")
    return env if isinstance(env, dict) else {}

  @property
  def command_form(self) -> str:
    """ "velocity" for a low level pretrained on Velocity-v0 (its env config has command_speed),
    "direction" for one of Direction-v0 and for files that record no config."""
    return "velocity" if "command_speed" in self.env_config else "direction"

  @property
  def task(self) -> str:
    return "Velocity-v0" if self.command_form == "velocity" else "Direction-v0"

  @property
  def max_speed(self) -> float | None:
    """The fastest command (m/s) a velocity low level was pretrained on; None for a direction one."""
    if self.command_form != "velocity":
      return None
    speed = self.env_config["command_speed"]
    return float(max(speed) if isinstance(speed, (list, tuple)) else speed)

  def subgoal(self, action: torch.Tensor, form: str) -> torch.Tensor:
    """The command (B, 2) a high level's actions of subgoal ``form`` give this low level."""
    if form == "velocity":
      return velocity_subgoal(action, self.max_speed)
    return subgoal(action)

  def walk_command(self, direction: torch.Tensor) -> torch.Tensor:
    """The command (B, 2) that walks along unit ``direction`` (B, 2) as fast as this low level was
    taught: the direction itself, or max_speed along it."""
    return direction if self.max_speed is None else direction * self.max_speed

  def stop_command(self, n: int) -> torch.Tensor | None:
    """The command (n, 2) that stands still (zeros), or None: a direction low level always walks."""
    return None if self.max_speed is None else torch.zeros(n, GOAL_SIZE, device=self.actor.trunk[0].weight.device)

  def forward(self, s_o: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    return super().forward(torch.cat([s_o, goal], dim=-1))


def recorded_subgoal(high: FrozenPolicy, low: FrozenLowLevel) -> str:
  """The subgoal form a high level was trained with: its run's feudal.subgoal where recorded,
  else "angle" for a 1-D action and the form that fits ``low`` for a 2-D one."""
  feudal = high.trained_config.get("feudal")
  if isinstance(feudal, dict) and feudal.get("subgoal") in SUBGOAL_COMMANDS:
    return feudal["subgoal"]
  return implied_subgoal(high.action_size, low)


def implied_subgoal(action_size: int, low: FrozenLowLevel) -> str:
  """ "angle" for a 1-D action; for a 2-D one, the form that fits ``low``'s command."""
  if action_size == 1:
    return "angle"
  return "velocity" if low.command_form == "velocity" else "vector"


class FeudalPolicy:
  """The trained hierarchy for rollouts: the high level's mean subgoal, held for k steps,
  walked by the low level. Every world decides on the same steps (all start together)."""

  def __init__(self, high: FrozenPolicy, low: FrozenLowLevel, k: int, form: str | None = None):
    """``form``: the high level's subgoal form; None: the one its training run recorded
    (feudal.subgoal), else the one its action size and the low level's command imply."""
    check_count("k", k)
    check_subgoal_action_size(high.action_size)
    self.form = form or recorded_subgoal(high, low)
    check_subgoal_form(self.form, low)
    self.high, self.low, self.k = high, low, k
    self.steps = 0
    self.goal: torch.Tensor | None = None

  def __call__(self, obs: torch.Tensor | dict[str, torch.Tensor]) -> torch.Tensor:
    """Actions for obs (N, obs_size), or the dict {state, depth} of obs_mode "depth" (a high level
    from pixels, wdodge.sac.pixels.FrozenPixelPolicy)."""
    if self.steps % self.k == 0:
      self.goal = self.low.subgoal(self.high(obs), self.form)
    self.steps += 1
    return self.low(state_part(obs, self.low.state_size), self.goal)


class FeudalCollector:
  """Steps DodgeBall worlds with high-level decisions every k steps and the frozen low
  level every step; stores one high-level transition per closed window.

  Per-world window state (N = num_worlds):
    obs: current env obs (N, obs_size), or with obs_mode "depth" the dict {state, depth}, which
      the high level reads whole and the low level by its state
    window_obs: obs at the window's decision, as obs
    action: the high-level action of the window (N, 2 or 1), in [-1, 1]
    goal: its command to the low level (N, 2): a unit direction or a velocity
    reward_sum: env reward summed over the window so far (N,)
    steps: env steps taken in the window so far (N,) int64; 0 means a decision is due
  """

  def __init__(
    self, env: BatchedEnv, high: SAC, low: FrozenLowLevel, replay: ReplayBuffer, k: int, form: str | None = None
  ):
    """``form``: the high level's subgoal form; None: the one its action size and the low level imply."""
    check_count("k", k)
    check_subgoal_action_size(high.action_size)
    form = form or implied_subgoal(high.action_size, low)
    check(SUBGOAL_ACTION_SIZES.get(form) == high.action_size, "the high level's action size",
          f"{SUBGOAL_ACTION_SIZES.get(form)} for subgoal {form!r}", high.action_size)  # fmt: skip
    check_subgoal_form(form, low)
    self.form = form
    state_size = getattr(env, "state_size", low.state_size)
    if low.state_size != state_size or low.action_size != env.action_size:
      raise ValueError(
        f"the low level maps s_o ({low.state_size}) to {low.action_size} actions; the env's robot has s_o of "
        f"{state_size} and {env.action_size} actuators"
      )
    self.env, self.high, self.low, self.replay, self.k = env, high, low, replay, k
    self.writer = NStepWriter(replay, high.config.n_step, high.config.discount, env.num_worlds)
    self.stats = EpisodeStats.for_env(env)
    n, device = env.num_worlds, env.device
    self.window_obs = None  # as obs: set by reset or load_state_dict, a dict for obs_mode "depth"
    self.action = torch.zeros(n, high.action_size, device=device)
    self.goal = torch.zeros(n, GOAL_SIZE, device=device)
    self.reward_sum = torch.zeros(n, device=device)
    self.steps = torch.zeros(n, dtype=torch.long, device=device)
    self.obs: torch.Tensor | None = None
    self._step = CollectStep(self._act, env, self._absorb, high.config.cuda_graph_collect, key=lambda: high.generation)

  def reset(self, seed: int) -> None:
    self.obs = copy_obs(self.obs, self.env.reset(seed=seed))
    self.window_obs = copy_obs(self.window_obs, map_obs(torch.zeros_like, self.obs))  # a dict for obs_mode "depth"
    self.reward_sum.zero_()
    self.steps.zero_()
    self.writer.clear()
    self._step.clear()

  _WINDOW = ("window_obs", "action", "goal", "reward_sum", "steps")

  def state_dict(self) -> dict | None:
    """The open episodes and windows and the pending n-step transitions, so that a resumed
    run goes on with them."""
    env = env_state(self.env)
    if env is None:
      return None
    windows = {name: clone_obs(getattr(self, name)) for name in self._WINDOW}
    return {"env": env, **windows, "n_step": self.writer.state_dict()}

  def load_state_dict(self, state: dict) -> None:
    self.obs = copy_obs(self.obs, restore_env(self.env, state["env"]))
    for name in self._WINDOW:
      setattr(self, name, copy_obs(getattr(self, name), map_obs(lambda t: t.to(self.env.device), state[name])))
    if "n_step" in state:
      self.writer.load_state_dict(state["n_step"])
    self._step.clear()

  def step(self, random_actions: bool) -> None:
    """One env step of every world; random_actions draws decisions U(-1, 1) in each action dimension."""
    self._step(random_actions)

  def _act(self, random_actions: bool) -> torch.Tensor:
    """The low level's motor commands (N, action_size) for the windows' goals, once every
    world whose window closed has opened one."""
    self._decide(random_actions)
    return self.low(state_part(self.obs, self.low.state_size), self.goal)

  def _decide(self, random_actions: bool) -> None:
    """Opens a window in every world whose previous one closed."""
    due = (self.steps == 0)[:, None]
    n = self.env.num_worlds
    new = uniform_actions(n, self.high.action_size, self.env.device) if random_actions else self.high.act(self.obs)
    # Window state changes in place: a captured step (wdodge.sac.capture) reads these tensors.
    self.action.copy_(torch.where(due, new, self.action))
    self.goal.copy_(torch.where(due, self.low.subgoal(new, self.form), self.goal))
    self.window_obs = copy_obs(self.window_obs, rows_where(due[:, 0], self.obs, self.window_obs))

  def _absorb(self, motor, next_obs, reward, terminated, truncated, info) -> None:
    """Closes the windows that ended with this step into the writer; the obs moves on (in place)."""
    done = terminated | truncated
    self.reward_sum += reward
    self.steps += 1
    keep = valid_rows(info, reward)
    close = done | (self.steps >= self.k) | ~keep
    store = close & keep
    bootstrap = (~terminated).float()
    next_window_obs = final_next_obs(next_obs, done, info)
    window = (self.window_obs, self.action, self.reward_sum, next_window_obs, bootstrap)
    self.writer.add(*window, store, done & keep, ~keep)
    self.high.observe(self.window_obs, store)
    self.stats.add(info, done)
    self.reward_sum.masked_fill_(close, 0.0)
    self.steps.masked_fill_(close, 0)
    self.obs = copy_obs(self.obs, next_obs)


@dataclasses.dataclass(frozen=True)
class FeudalConfig:
  """How the high level drives the frozen low level."""

  low_checkpoint: str = "runs/pretrain_low-seed0/policy.pt"
  """policy.pt (or checkpoint.pt) of a pretrain_low run: the frozen low level."""
  k: int = 5
  """Env steps each subgoal is held (0.25 s at the env's 0.05 s step; a ball flies ~50 steps).
  Of 5, 10 and 20, 5 dodged best (docs/results.md)."""
  low_deterministic: bool = True
  """Drive the low level with its mean action (False: sample from it)."""
  subgoal: Literal["vector", "angle", "velocity"] | None = None
  """The high level's action: "vector" (2-D, normalised to the direction; the paper's) or "angle"
  (1-D, the direction's angle / pi) for a direction low level (Direction-v0); "velocity" (2-D, its
  length clipped to 1 times the low level's top speed) for a velocity one (Velocity-v0). None: the
  2-D form of the low level's command ("vector" or "velocity")."""

  def __post_init__(self):
    check_counts(self, "k")
    check_bools(self, "low_deterministic")
    forms = " or ".join(map(repr, SUBGOAL_ACTION_SIZES))
    check(self.subgoal is None or self.subgoal in SUBGOAL_ACTION_SIZES, "subgoal", f"None, {forms}", self.subgoal)


def check_low_checkpoint(path: str | os.PathLike) -> None:
  """Refuses a low level's path that names no file, saying where one comes from."""
  accepted = "an existing file, a pretrain_low run's policy.pt (python -m wdodge.train.pretrain_low paper)"
  check(os.path.isfile(path), "feudal.low_checkpoint", accepted, path)


def high_level_learner(
  env: BatchedEnv, feudal: FeudalConfig, sac_config: SACConfig, pixels: PixelConfig | None = None
) -> Learner:
  """The feudal high level over the frozen low level of feudal.low_checkpoint on a wdodge env
  (the low level is checked against its robot), for wdodge.sac.trainer.train. On an env of
  obs_mode "depth" the high level learns from pixels (wdodge.sac.pixels; ``pixels`` None: PixelConfig())."""
  check_low_checkpoint(feudal.low_checkpoint)
  depth = obs_mode(env) == "depth"
  low = FrozenLowLevel.from_checkpoint(
    feudal.low_checkpoint, env.device, feudal.low_deterministic, state_size=env.state_size, robot=env.robot
  )
  form = feudal.subgoal or implied_subgoal(2, low)
  check_subgoal_form(form, low, f"feudal.low_checkpoint {feudal.low_checkpoint}")
  action_size = SUBGOAL_ACTION_SIZES[form]
  if depth:
    high, replay = pixel_agent(env, action_size, sac_config, pixels or PixelConfig())
  else:
    high = SAC(env.obs_size, action_size, sac_config, env.device)
    replay = ReplayBuffer(sac_config.buffer_size, env.obs_size, action_size, env.device)
  acting = ActingCopy(high) if sac_config.overlap_updates else None
  collector = FeudalCollector(env, acting or high, low, replay, feudal.k, form)
  return Learner(high, replay, collector, env.num_worlds, acting)
