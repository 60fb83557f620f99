"""Evaluation of dodging: per ball flight, whether it hit, how close it came, and when the
robot reacted to it; statistics with bootstrap confidence intervals, JSON and figures.

    python -m wdodge.eval --task DodgeBallReact-v0 --low results/training/h200/low_policy.pt \
        --high results/training/h100/high_k5_policy.pt --out results/eval/cpu/react

Controllers: the built-ins ``still`` (zero actions), ``steady`` (the low level walking one
random direction per world for the whole episode), ``random`` (a new random direction
every k steps), ``dodger`` (the scripted dodger: reads the true ball states from the
simulator and walks away from the most imminent ball's line; wdodge.controllers), ``planner``
(an oracle: the dodger's threat test relative to the root's motion, its command chosen among
candidates each tried ahead in a copy of the simulator; wdodge.planner: a bound on what a high
level over --low can get), and
policies: ``feudal`` (each ``--high`` checkpoint over ``--low``) and ``flat`` (each
``--flat`` end-to-end checkpoint). Several checkpoints of one kind are training seeds. Each
runs one episode of ``num_worlds`` worlds per env seed, fully and/or partially observed.
A high level trained from pixels (train_high --env.obs-mode depth; its policy.pt holds the depth
encoder) runs on an env of obs_mode "depth" with its run's camera config (env.depth), fed the
dict obs; its balls count as seen from their shot, and its twins' cameras do not render the
ball they hide (wdodge.reaction). With --out, depth_strip.png shows world 0's depth image
beside the scene (MuJoCo's renderer: MUJOCO_GL=egl or osmesa) over the 1.5 s after its first shot.

Per flight (a ball's shot, until its next shot or the episode's end):
  hit: the ball touched the robot in this flight (``info["ball_status"]``);
  closest: the least distance (m) from the ball's centre to the root over the flight's steps;
  reaction: what the robot did because it saw the ball. At the shot, each world is forked
    into a twin that is stepped by the same controller (same clock and random stream) with
    the ball's obs entries hidden (wdodge.reaction). The reaction step is the first step,
    from the one the ball is first seen (its shot under full observation; the first step
    its obs entries are not zero under partial), at which the real and the twin roots'
    horizontal velocities differ by more than ``reaction_threshold`` (m/s), before the ball
    first touches the robot in either world and before its closest approach. Reported: the
    share of measured flights with a reaction, its time after the first seen step (s) and
    the ball's distance to the root then (m). A controller that never reads the ball never
    reacts; a flight whose world restarted its episode is not measured.
  arrival: the ball's straight time to the root from its shot (s): distance over speed. Hit
    rates are also reported per arrival band (ARRIVAL_BANDS): which balls come too fast.
  flipped: the robot was past its side when the ball was shot (its root's up axis pointing
    down, ``env.root_up`` < 0): an ant on its back cannot walk, so its hits are the low
    level's falls rather than the high level's dodging. Reported: the share of flights shot
    at a flipped robot, and the hit rates of the upright and the flipped ones apart.
A flight counts only if it lasted long enough to arrive: its steps reach past the shot's
distance over its speed, plus ``arrival_margin`` steps. Hit rates are hits over counted
flights.

Statistics: means with 95 % percentile-bootstrap intervals, resampling episodes (a world's
episode is one), and first the training seeds where a controller has several checkpoints.
"""

import collections
import dataclasses
import functools
import os
import pathlib
from collections.abc import Callable
from operator import itemgetter

import numpy as np
import torch
import tyro

import wdodge
from wdodge import reaction, robots
from wdodge.checks import SEEDS_ACCEPTED, are_seeds, check, check_bools, check_counts, creatable, is_finite, is_int
from wdodge.controllers import Dodger, Policy, Still, Walk
from wdodge.envs import partial_tasks, task_fields
from wdodge.envs.dodgeball import BALL_OBS
from wdodge.feudal import FeudalPolicy, FrozenLowLevel, check_subgoal_action_size, feudal_use
from wdodge.jsonfile import write_json
from wdodge.kernels.dodgeball.respawn import WAITING
from wdodge.machine import card_name
from wdodge.planner import Planner, check_lookahead
from wdodge.reaction import Twins
from wdodge.sac.checkpoint import blame
from wdodge.sac.pixels import FrozenPixelPolicy
from wdodge.sac.policy import FrozenPolicy

BUILT_INS = ("still", "steady", "random", "dodger", "planner")
POLICIES = ("feudal", "flat")
WALKERS = {"steady", "random", "dodger", "planner", "feudal"}  # the controllers that walk --low
_PATHS = ("high", "high_partial", "flat", "flat_partial")


@dataclasses.dataclass(frozen=True)
class EvalConfig:
  task: str = "DodgeBall-v0"
  """Task preset (wdodge.TASKS)."""
  robot: str = "ant"
  """The robot (wdodge.robots) the policies were trained on."""
  controllers: tuple[str, ...] = ("still", "steady", "random", "feudal")
  """Built-ins (still, steady, random, dodger, planner) and policies (feudal: --low, --high or --high-partial;
  flat: --flat)."""
  low: pathlib.Path | None = None
  """The pretrain_low policy.pt walked by steady, random, dodger, planner and feudal."""
  high: tuple[pathlib.Path, ...] = ()
  """Feudal high-level policy.pt files (several: training seeds)."""
  high_partial: tuple[pathlib.Path, ...] = ()
  """Feudal high levels for the partial observation variant (trained on it); empty: --high."""
  flat: tuple[pathlib.Path, ...] = ()
  """End-to-end policy.pt files (several: training seeds)."""
  flat_partial: tuple[pathlib.Path, ...] = ()
  """End-to-end policies for the partial observation variant; empty: --flat."""
  k: int = 5
  """Env steps a subgoal is held (feudal, random, dodger, planner)."""
  observations: tuple[str, ...] = ("full",)
  """Observation variants to run each controller under: full, partial."""
  num_worlds: int = 64
  """Worlds stepped together: one episode of each per env seed."""
  seeds: tuple[int, ...] = (11, 12, 13)
  """Env seeds: one episode of every world each."""
  episode_steps: int | None = None
  """Steps per episode, at most the task's max_episode_steps less the last (which resets); None: all those."""
  reaction: bool = True
  """Measure reactions against a twin that does not see the ball (doubles the stepping while balls approach)."""
  reaction_threshold: float = 0.2
  """Difference (m/s) of the real and the twin roots' horizontal velocities that is a reaction."""
  dodger_margin: float = 2.0
  """The dodger's and the planner's threat radius (m): a ball whose straight line passes farther from the root is
  none."""
  planner_bearings: int = 8
  """Compass bearings the planner tries besides the dodger's way out, its opposite, the held command and a stop."""
  planner_horizon: int = 25
  """The planner's longest lookahead (env steps); it looks to the threat's closest approach plus 3 steps."""
  arrival_margin: int = 5
  """Steps past a shot's straight arrival time its flight must last to count."""
  bootstrap: int = 2000
  """Bootstrap resamples."""
  paths: int = 3
  """Worlds per controller drawn in the top-down figure (at most num_worlds)."""
  out: pathlib.Path | None = None
  """Folder for eval.json and the figures; None: print only."""
  device: str = "cpu"
  """Warp/torch device the env and the policies run on: cpu, cuda or cuda:N."""

  def __post_init__(self):
    for name in ("controllers", "observations", "seeds", *_PATHS):  # before they are iterated
      check(isinstance(getattr(self, name), (tuple, list)), name, "a tuple", getattr(self, name))
    unknown = sorted(set(self.controllers) - set(BUILT_INS) - set(POLICIES))
    if unknown or not self.controllers:
      raise ValueError(f"controllers must be among {list(BUILT_INS + POLICIES)}, at least one, got {unknown}")
    if self.task not in partial_tasks():
      raise ValueError(f"task must be a dodge-ball preset, one of {partial_tasks()}, got {self.task!r}")
    robots.get(self.robot)
    check(self.out is None or creatable(self.out, folder=True), "out", "None or a folder (or a path to make one)",
          str(self.out))  # fmt: skip
    if set(self.observations) - {"full", "partial"} or not self.observations:
      raise ValueError(f"observations must be among ('full', 'partial'), got {self.observations}")
    check_counts(self, "k", "num_worlds", "bootstrap", "paths")
    check_lookahead(self.planner_bearings, self.planner_horizon, ("planner_bearings", "planner_horizon"))
    check_bools(self, "reaction")
    check(is_int(self.arrival_margin) and self.arrival_margin >= 0, "arrival_margin", "an int >= 0 (env steps)",
          self.arrival_margin)  # fmt: skip
    steps, last = self.episode_steps, wdodge.TASKS[self.task].config.max_episode_steps - 1
    check(steps is None or (is_int(steps) and 1 <= steps <= last), "episode_steps",
          f"None or an int in [1, {last}] (one {self.task} episode)", steps)  # fmt: skip
    for name in ("low", *_PATHS):
      paths = getattr(self, name)
      for path in (paths,) if name == "low" else paths:
        if path is not None and not (isinstance(path, (str, os.PathLike)) and pathlib.Path(path).is_file()):
          raise ValueError(f"{name} must name an existing policy.pt file, got '{path}'")
    for name, unit in (("reaction_threshold", "m/s"), ("dodger_margin", "m")):
      value = getattr(self, name)
      check(is_finite(value) and value > 0.0, name, f"a finite number > 0 ({unit})", value)
    check(are_seeds(self.seeds), "seeds", f"env seeds, {SEEDS_ACCEPTED}", list(self.seeds))
    self._check_policies()  # last: a bare command with a bad value names that value first

  def _check_policies(self):
    """Each controller has the policy files it needs, for each observation it runs under."""
    needs_low = set(self.controllers) & WALKERS
    if needs_low and self.low is None:
      raise ValueError(f"low must name a low-level policy.pt for {sorted(needs_low)}")
    for kind, name, what in (("feudal", "high", "high-level"), ("flat", "flat", "end-to-end")):
      given = [n for n in (name, f"{name}_partial") if getattr(self, n)]
      if given and kind not in self.controllers:  # else a policy the user named would silently not run
        raise ValueError(f"{' and '.join(given)} name policies that only {kind} runs: add {kind} to controllers "
                         f"(got {tuple(self.controllers)})")  # fmt: skip
      if f"{name}_partial" in given and "partial" not in self.observations:
        raise ValueError(f"{name}_partial runs under the partial observation only: add partial to observations "
                         f"(got {tuple(self.observations)})")  # fmt: skip
      if kind not in self.controllers:
        continue
      for observation in self.observations:
        if not self.checkpoints(kind, observation):
          names = f"{name}_partial or {name}" if observation == "partial" else name
          raise ValueError(f"{names} must name at least one {what} policy.pt for {kind} under the {observation} "
                           "observation")  # fmt: skip

  def checkpoints(self, kind: str, observation: str) -> tuple[pathlib.Path, ...]:
    """The policy files a policy controller (feudal, flat) runs under an observation: the
    partial variant's own where given, else the full one's."""
    full, partial = (self.high, self.high_partial) if kind == "feudal" else (self.flat, self.flat_partial)
    return (observation == "partial" and partial) or full


# ---- controllers ---------------------------------------------------------------------------

Controller = Still | Walk | Dodger | Planner | Policy  # obs (N, obs_size) -> actions; fork(env, hidden) copies it


def ball_view(obs: torch.Tensor, state_size: int, num_balls: int) -> torch.Tensor:
  """[s_o, the nearest seen ball's 6 entries] (N, state_size + 6) of a B-ball obs: what a
  policy trained on one ball is given. A ball is seen where its entries are not all zero."""
  if num_balls == 1:
    return obs
  balls = obs[:, state_size:].unflatten(1, (num_balls, BALL_OBS))
  distance = torch.linalg.norm(balls[..., :3], dim=2)
  distance = torch.where((balls != 0).any(dim=2), distance, torch.inf)
  nearest = balls[torch.arange(len(obs), device=obs.device), distance.argmin(dim=1)]
  return torch.cat([obs[:, :state_size], nearest], dim=1)


def make_controller(
  name: str, env, config: EvalConfig, seed: int, checkpoint: pathlib.Path | None, files: "PolicyFiles | None" = None
) -> Controller:
  """A fresh controller (its clock at the episode's start) for ``env``: obs (N, obs_size) -> actions.
  ``files``: the run's policies, read once (None: read here)."""
  files = files or PolicyFiles(env.device)
  if name == "still":
    return Still(env)
  if name == "flat":
    flat = files.policy(checkpoint)
    return Policy(flat, functools.partial(_fit, policy_obs_size=flat.obs_size, env=env))
  low = files.low(config.low, env.state_size)  # robot: check_policies
  if name == "feudal":
    high = files.policy(checkpoint)
    if isinstance(high, FrozenPixelPolicy):  # the depth env's dict obs, as it trained on
      return Policy(FeudalPolicy(high, low, config.k), lambda obs: obs)
    return Policy(FeudalPolicy(high, low, config.k), functools.partial(_fit, policy_obs_size=high.obs_size, env=env))
  if name == "dodger":
    return Dodger(env, low, config.k, config.dodger_margin)
  if name == "planner":
    return Planner(env, low, config.k, config.dodger_margin, config.planner_bearings, config.planner_horizon)
  return Walk(env, low, seed, config.k if name == "random" else None)


def _fit(obs: torch.Tensor, policy_obs_size: int, env) -> torch.Tensor:
  """The obs a policy of ``policy_obs_size`` takes: as is; the nearest seen ball for a
  one-ball policy; padded with unseen balls for a policy of more balls."""
  if policy_obs_size == obs.shape[1]:
    return obs
  if policy_obs_size == env.state_size + BALL_OBS:
    return ball_view(obs, env.state_size, env.num_balls)
  extra = policy_obs_size - obs.shape[1]
  if extra > 0 and extra % BALL_OBS == 0:  # a policy of more balls: the missing ones are unseen (zeros)
    return torch.cat([obs, obs.new_zeros(len(obs), extra)], dim=1)
  given = f"{obs.shape[1]} ({env.num_balls} ball{'s' if env.num_balls > 1 else ''})"
  raise ValueError(f"the policy takes obs of size {policy_obs_size}; the env gives {given}")


def check_policies(config: EvalConfig, env, files: "PolicyFiles | None" = None) -> None:
  """Loads every checkpoint the runs use (into ``files``, the run's; None: a fresh one) and
  checks it fits ``env`` before any rollout, so that a wrong file fails at once and names its
  argument, not after the runs before it."""
  files = files or PolicyFiles(env.device)
  if set(config.controllers) & WALKERS:
    with blame("low", CheckpointMismatch):
      files.low(config.low, env.state_size, env.robot)
  partial_runs = collections.defaultdict(set)  # checkpoint: under which observations it runs
  for _, _, observation, path in runs(config):
    partial_runs[path].add(observation == "partial")
  # As the run that wrote it trained it: a k, low level or observation of another run would
  # evaluate a policy that never acted so, and say nothing.
  high_use = feudal_use(config.k, config.low) if "feudal" in config.controllers else {}
  for name in _PATHS:
    kind = "feudal" if name.startswith("high") else "flat"
    if kind not in config.controllers:
      continue
    used = {**(high_use if kind == "feudal" else {}), **task_fields(config.task)}  # a run of another task: warned
    for path in getattr(config, name):
      with blame(f"{name} '{path}'", CheckpointMismatch):
        policy = files.policy(path)
        policy.warn_if_trained_on_another(env.robot, path)
        for partial in sorted(partial_runs[path]):
          policy.warn_if_used_otherwise(path, {**used, "env.partial": partial})
        if isinstance(policy, FrozenPixelPolicy):
          check_pixel_policy(policy, kind, env)
        if kind == "feudal":
          check_subgoal_action_size(policy.action_size)
        elif policy.action_size != env.action_size:
          raise ValueError(f"the policy outputs {policy.action_size} actions; flat needs the {config.robot}'s "
                           f"({env.action_size})")  # fmt: skip
        if not isinstance(policy, FrozenPixelPolicy):
          _fit(torch.zeros(1, env.obs_size, device=env.device), policy.obs_size, env)


def check_pixel_policy(policy: FrozenPixelPolicy, kind: str, env) -> None:
  """A high level from pixels fits the robot's state and the depth obs its run's config gives."""
  if kind != "feudal":
    raise ValueError("a policy from pixels (obs_mode 'depth') is a feudal high level: evaluate it with --high")
  if policy.state_size != env.state_size:
    raise ValueError(f"the policy reads a state of size {policy.state_size}; the robot's is {env.state_size}")
  depth = policy.depth_config
  width, height = depth.resolution or env.robot.camera.resolution
  if (depth.channels, height, width) != policy.depth_shape:
    raise ValueError(f"the policy reads depth of shape {policy.depth_shape}; its run's env.depth gives "
                     f"{(depth.channels, height, width)}")  # fmt: skip


def env_fields(policy: FrozenPolicy | None) -> dict:
  """The env options a run's policy needs beyond the task's: obs_mode "depth" and the camera
  config its run trained on (a high level from pixels), else none (also for no policy)."""
  return {"obs_mode": "depth", "depth": policy.depth_config} if isinstance(policy, FrozenPixelPolicy) else {}


class PolicyFiles:
  """The policy files of one evaluation or film, each read from disk once onto ``device``: the
  checks before the runs, the env's fields and every run's controller share what its first read
  gave. Frozen policies keep no state between calls (a FeudalPolicy's clock is its own), so one
  copy serves every run; a fresh instance per run keeps a file rewritten between runs from being
  served stale."""

  def __init__(self, device: torch.device | str):
    self.device = device
    self._read: dict[tuple[type, pathlib.Path], FrozenPolicy] = {}

  def policy(self, path: str | os.PathLike) -> FrozenPolicy:
    """A high level or a flat policy (a FrozenPixelPolicy where it was trained from pixels)."""
    return self._once(FrozenPolicy, path)

  def low(
    self, path: str | os.PathLike, state_size: int | None = None, robot: robots.Robot | None = None
  ) -> FrozenLowLevel:
    """A low level, checked against ``state_size`` and ``robot`` where given (FrozenLowLevel.check_fits)."""
    low = self._once(FrozenLowLevel, path)
    low.check_fits(path, state_size, robot)
    return low

  def _once(self, kind: type[FrozenPolicy], path: str | os.PathLike) -> FrozenPolicy:
    key = (kind, pathlib.Path(path))
    if key not in self._read:
      self._read[key] = kind.from_checkpoint(path, self.device)
    return self._read[key]


class CheckpointMismatch(ValueError):
  """A checkpoint argument names a file that is no policy, or one for another task, robot or level."""


# ---- rollouts ------------------------------------------------------------------------------


def rollout(env, controller: Controller, steps: int, seed: int | None = None, twins: Twins | None = None) -> dict:
  """One episode of every world from a reset (with ``seed``, if given). Returns frames 0
  (after the reset) .. steps: root_pos, root_vel (T+1, N, 3), ball_pos, ball_vel (T+1, N, B,
  3), root_up (T+1, N), spawned, hit, seen (T+1, N, B) bool, and dt (s per env step); with
  ``twins`` (wdodge.reaction, forked at each shot) also their twin_vel, twin_hit, twin_in_step."""
  obs = env.reset(seed)
  frames = collections.defaultdict(list)  # the keys record() writes

  def record(obs):
    for key, value in (("root_pos", env.root_pos), ("root_vel", env.root_vel), ("root_up", env.root_up),
                       ("ball_pos", env.ball_pos), ("ball_vel", env.ball_vel), ("spawned", env.info["ball_spawned"]),
                       ("hit", env.info["ball_status"] == 1), ("seen", _seen(env, obs))):  # fmt: skip
      frames[key].append(value.detach().to("cpu", copy=True))
    if isinstance(obs, dict):  # world 0's scene and image, for the frame strip
      frames["strip_qpos"].append(env.state["qpos"][0].to("cpu", copy=True))
      frames["strip_depth"].append(obs["depth"][0, 0].to("cpu", copy=True))

  record(obs)
  with torch.no_grad():
    for t in range(1, steps + 1):
      if twins is not None:
        twins.fork(t - 1, controller)  # before the controller acts on frame t - 1: the twin's copy acts alike
      obs, *_ = env.step(controller(obs))
      if twins is not None:
        twins.step(t)
      record(obs)
  out = {k: torch.stack(v).numpy() for k, v in frames.items()}
  out["dt"] = np.float64(env.frame_skip * env.mjm.opt.timestep)
  if twins is not None:
    out.update(twins.close())
  return out


def _seen(env, obs) -> torch.Tensor:
  """(N, B) bool: the balls the controller is shown: those whose obs entries are not zero; with
  the dict obs of obs_mode "depth" (no ball entries), every ball shot (the camera shows it where
  it is in view: counted as seen from its shot, as under full observation)."""
  if isinstance(obs, dict):
    return env.info["ball_status"] != WAITING
  balls = obs[:, env.state_size :].unflatten(1, (env.num_balls, BALL_OBS))
  return (balls != 0).any(dim=2)


def flights(frames: dict[str, np.ndarray], config: EvalConfig) -> list[list[dict]]:
  """The flights of each world (N lists): per flight ball, start, hit, closest, counted,
  flipped, measured (its reaction: frames of its twin in step), reaction_time and
  reaction_distance (NaN without a reaction)."""
  spawned, dt = frames["spawned"], float(frames["dt"])
  steps, nworld, num_balls = spawned.shape
  out = []
  for w in range(nworld):
    world = []
    for b in range(num_balls):
      starts = np.flatnonzero(spawned[:, w, b])
      for start, stop in zip(starts, list(starts[1:]) + [steps]):
        world.append(_flight(frames, w, b, start, stop, dt, config))
    out.append(world)
  return out


def _flight(frames, w, b, start, stop, dt, config: EvalConfig) -> dict:
  ball, root = frames["ball_pos"][start:stop, w, b], frames["root_pos"][start:stop, w]
  distance = np.linalg.norm(ball - root, axis=1)
  closest = int(np.argmin(distance))
  speed = float(np.linalg.norm(frames["ball_vel"][start, w, b]))
  window = reaction.arrival_window(distance[0], speed, dt, config.arrival_margin)
  hit = frames["hit"][start:stop, w, b]
  record = {
    "ball": b, "start": int(start), "hit": bool(hit.any()),
    "closest": float(distance.min()), "counted": bool(stop - start - 1 >= window),
    "arrival": float(distance[0] / speed) if speed > 0 else float("inf"),
    "flipped": bool(frames["root_up"][start, w] < 0.0), "measured": False,
    "reaction_time": float("nan"), "reaction_distance": float("nan"),
  }  # fmt: skip
  seen = np.flatnonzero(frames["seen"][start:stop, w, b])
  if "twin_vel" not in frames or len(seen) == 0:
    return record
  touched = np.flatnonzero(hit | frames["twin_hit"][start:stop, w, b])
  end = min(closest, int(touched[0])) if len(touched) else closest
  t, record["measured"] = reaction.reaction_step(
    frames["root_vel"][start:stop, w, :2], frames["twin_vel"][start:stop, w, b],
    frames["twin_in_step"][start:stop, w, b], int(seen[0]), end, config.reaction_threshold,
  )  # fmt: skip
  if t >= 0:
    record["reaction_time"] = (t - int(seen[0])) * dt
    record["reaction_distance"] = float(distance[t])
  return record


# ---- statistics ----------------------------------------------------------------------------


def bootstrap(groups: list[list[np.ndarray]], resamples: int, seed: int = 0) -> dict[str, float]:
  """Mean of the pooled values and its 95 % percentile interval. ``groups`` are training
  seeds, each a list of episodes' value arrays: resampled seeds first (where several), then
  episodes within each; NaNs are left out."""
  r = np.random.default_rng(seed)
  pooled = np.concatenate([np.concatenate(g) if g else np.zeros(0) for g in groups])
  pooled = pooled[~np.isnan(pooled)]
  if len(pooled) == 0:
    return {"mean": float("nan"), "lo": float("nan"), "hi": float("nan"), "n": 0}
  means = np.empty(resamples)
  for i in range(resamples):
    chosen = r.integers(0, len(groups), len(groups)) if len(groups) > 1 else [0]
    values = []
    for g in chosen:
      episodes = groups[g]
      values += [episodes[e] for e in r.integers(0, len(episodes), len(episodes))]
    values = np.concatenate(values)
    values = values[~np.isnan(values)]
    means[i] = values.mean() if len(values) else np.nan
  lo, hi = np.nanpercentile(means, [2.5, 97.5])
  return {"mean": float(pooled.mean()), "lo": float(lo), "hi": float(hi), "n": int(len(pooled))}


def summarise(episodes: list[list[list[dict]]], resamples: int) -> dict:
  """Statistics of one controller: ``episodes`` per training seed, per episode, its flights."""

  def values(of: Callable[[dict], float]):
    """Per training seed, per episode: ``of`` each counted flight (NaN: left out of the statistic)."""
    return [[np.array([of(f) for f in ep if f["counted"]], dtype=float) for ep in g] for g in episodes]

  def hit_if(flipped: bool):  # hits of the flights shot at an upright (flipped) robot; the others NaN, left out
    return values(lambda f: float(f["hit"]) if f["flipped"] == flipped else np.nan)

  flights_total = sum(len([f for f in ep if f["counted"]]) for g in episodes for ep in g)
  return {
    "episodes": sum(len(g) for g in episodes),
    "flights": flights_total,
    "hit_rate": bootstrap(values(itemgetter("hit")), resamples),
    "closest": bootstrap(values(itemgetter("closest")), resamples),
    "measured": bootstrap(values(itemgetter("measured")), resamples),
    "reacted": bootstrap(values(lambda f: not np.isnan(f["reaction_time"]) if f["measured"] else np.nan), resamples),
    "flipped": bootstrap(values(itemgetter("flipped")), resamples),
    "hit_rate_upright": bootstrap(hit_if(False), resamples),
    "hit_rate_flipped": bootstrap(hit_if(True), resamples),
    "reaction_time": bootstrap(values(itemgetter("reaction_time")), resamples),
    "reaction_distance": bootstrap(values(itemgetter("reaction_distance")), resamples),
    "hit_rate_by_arrival": by_arrival(values, resamples),
  }


# Straight arrival times (s) that part the flights for hit_rate_by_arrival: DodgeBallReact-v0's
# balls arrive in 0.4-1.0 s, DodgeBall-v0's in about 2.5 s.
ARRIVAL_BANDS = (0.0, 0.5, 0.6, 0.7, 0.8, 1.0, 2.0, 4.0, float("inf"))


def by_arrival(values: Callable, resamples: int) -> dict[str, dict]:
  """The hit rate of the counted flights of each arrival band that holds any: "lo-hi s"
  -> its bootstrap statistic (``values`` as in summarise)."""
  out = {}
  for lo, hi in zip(ARRIVAL_BANDS[:-1], ARRIVAL_BANDS[1:]):
    stat = bootstrap(values(lambda f, lo=lo, hi=hi: float(f["hit"]) if lo <= f["arrival"] < hi else np.nan), resamples)
    if stat["n"]:
      out[f"{lo:g}-{hi:g} s"] = stat
  return out


# ---- the evaluation ------------------------------------------------------------------------


def runs(config: EvalConfig) -> list[tuple[str, str, str | None, pathlib.Path | None]]:
  """(label, controller, observation, checkpoint) of every run. The built-ins never read
  the balls' entries of the obs: they run under the first observation variant only."""
  out = []
  for observation in config.observations:
    for name in config.controllers:
      if name in BUILT_INS and observation != config.observations[0]:
        continue
      checkpoints = (None,) if name in BUILT_INS else config.checkpoints(name, observation)
      label = name if observation == "full" or name in BUILT_INS else f"{name}/partial"
      out += [(label, name, observation, ckpt) for ckpt in checkpoints]
  return out


def evaluate(config: EvalConfig, log: Callable[[str], None] = print) -> dict:
  """Runs every controller under every observation variant and env seed; returns the
  statistics per label (``still``, ``feudal``, ``feudal/partial``, ..) and keeps each
  label's flights and first seed's frames (for figures) under ``_flights``/``_frames``."""
  files = PolicyFiles(config.device)
  check_policies(config, wdodge.make(config.task, 1, config.device, robot=config.robot), files)
  # One env per observation, reseeded per run: a reset with a seed restarts every world's
  # streams as a fresh make with that seed does, without a build and a graph capture each.
  envs, twin_pools = {}, collections.defaultdict(list)  # per observation: the env, idle twin envs
  results, kept_flights, kept_frames = {}, {}, {}
  planned = runs(config)
  checkpoints = collections.Counter(label for label, *_ in planned)
  for label, name, observation, checkpoint in planned:
    per_seed = []
    fields = env_fields(files.policy(checkpoint) if name == "feudal" else None)
    for seed in config.seeds:
      partial = observation == "partial"
      key = (partial, fields.get("depth"))  # a high level from pixels steps a depth env of its run's camera
      if key not in envs:
        envs[key] = wdodge.make(config.task, config.num_worlds, config.device, partial=partial, robot=config.robot,
                                **fields)  # fmt: skip
      env = envs[key]
      steps = config.episode_steps or env.max_episode_steps - 1
      twins = Twins(env, steps, config.arrival_margin, twin_pools[key]) if config.reaction else None
      frames = rollout(env, make_controller(name, env, config, seed, checkpoint, files), steps, seed, twins)
      per_seed.append(flights(frames, config))
      if "strip_qpos" in frames and config.out is not None and label not in kept_frames:
        frames["strip_scene"] = _strip_scenes(env, frames, log)
      kept_frames.setdefault(label, frames)
    kept_flights.setdefault(label, []).append([ep for seed_flights in per_seed for ep in seed_flights])
    stats = summarise(kept_flights[label], config.bootstrap)
    results[label] = stats
    done, total = len(kept_flights[label]), checkpoints[label]
    so_far = f" (checkpoints so far: {done} of {total})" if total > 1 else ""
    if not stats["flights"]:  # every statistic is empty: say why rather than print NaN
      log(f"{label:>16}{so_far}: no flight counted in {steps} steps: one counts from its shot to its straight "
          f"arrival plus arrival_margin ({config.arrival_margin}) steps; give a longer episode_steps")  # fmt: skip
      continue
    log(f"{label:>16}{so_far}: hit rate {_fmt(stats['hit_rate'])} of {stats['flights']} flights, reacted "
        f"{_fmt(stats['reacted'], count=True)}, at {_fmt(stats['reaction_distance'])} m, "
        f"{_fmt(stats['reaction_time'])} s; shot at a flipped robot "
        f"{_fmt(stats['flipped'])}, hit rate upright {_fmt(stats['hit_rate_upright'], count=True)}, "
        f"flipped {_fmt(stats['hit_rate_flipped'], count=True)}")  # fmt: skip
  summary = {
    "task": config.task,
    "machine": card_name(config.device),  # CPU rollouts part between CPU models after ~999 steps
    "config": {
      k: (str(v) if isinstance(v, pathlib.Path) else [str(x) for x in v] if k in _PATHS else v)
      for k, v in dataclasses.asdict(config).items()
    },  # fmt: skip
    "results": results,
  }
  if config.out is not None:
    write(summary, kept_flights, kept_frames, config)
  summary["_flights"], summary["_frames"] = kept_flights, kept_frames
  return summary


STRIP_FRAMES = 6  # frames of the depth strip
STRIP_SPAN = 30  # env steps it spans from the first shot (1.5 s)


def strip_steps(spawned: np.ndarray, steps: int) -> np.ndarray:
  """The frames of the strip: STRIP_FRAMES over STRIP_SPAN steps from world 0's first shot
  (``spawned`` (T+1, N, B)), or from the start where none was shot."""
  shots = np.flatnonzero(spawned[:, 0].any(axis=1))
  start = int(shots[0]) if len(shots) else 0
  return np.unique(np.linspace(start, min(start + STRIP_SPAN, steps), STRIP_FRAMES).round().astype(int))


def _strip_scenes(env, frames: dict, log: Callable[[str], None]) -> np.ndarray | None:
  """World 0's scene (F, H, W, 3) at the strip's frames, rendered by MuJoCo (wdodge.render);
  None, said so, where this machine has no OpenGL context."""
  from wdodge import gl, render  # noqa: PLC0415  (MuJoCo's renderer only for a strip)

  qpos = frames["strip_qpos"]
  try:
    return np.stack(render.render(env.mjm, qpos[strip_steps(frames["spawned"], len(qpos) - 1)], 240, 320))
  except gl.NoOpenGL as error:
    log(f"no depth strip: {error}")
    return None


def _fmt(stat: dict, count: bool = False) -> str:
  """mean [lo, hi]; with count, the flights it rests on (a rate of a few flights has a narrow-looking interval)."""
  if stat["mean"] is None or not np.isfinite(stat["mean"]):  # no counted flight has a value (none reacted, say)
    return "-" + (f" of {stat['n']}" if count else "")
  return f"{stat['mean']:.3f} [{stat['lo']:.3f}, {stat['hi']:.3f}]" + (f" of {stat['n']}" if count else "")


def write(summary: dict, flights_by_label: dict, frames_by_label: dict, config: EvalConfig) -> None:
  """eval.json (strict JSON: a statistic without values is null) and the figures under config.out."""
  from wdodge import eval_plots  # noqa: PLC0415  (matplotlib only where figures are asked for)

  out = config.out
  out.mkdir(parents=True, exist_ok=True)
  write_json(summary, out / "eval.json")
  title = f"{summary['task']}, {config.robot}"
  eval_plots.hit_rates(summary["results"], out / "hit_rate.png", title)
  eval_plots.reactions(flights_by_label, out / "reaction.png", title)
  eval_plots.hit_by_arrival(summary["results"], out / "hit_by_arrival.png", title)
  eval_plots.paths(frames_by_label, out / "paths.png", min(config.paths, config.num_worlds), title)
  for label, frames in frames_by_label.items():
    if frames.get("strip_scene") is not None:  # a high level from pixels: its image beside the scene
      name = "depth_strip.png" if label == "feudal" else f"depth_strip_{label.replace('/', '_')}.png"
      eval_plots.depth_strip(frames, strip_steps(frames["spawned"], len(frames["strip_depth"]) - 1), out / name, title)


def main(config: EvalConfig) -> None:
  try:
    evaluate(config)
  except ValueError as error:  # a wrong argument (a checkpoint, the device), not a bug: its message, no traceback
    raise SystemExit(f"wdodge.eval: error: {error}") from None


if __name__ == "__main__":
  main(tyro.cli(EvalConfig))
