"""Batched ant env over mujoco-warp worlds: the step loop every task shares.

One env step is: action -> ctrl, ``frame_skip`` x (``mujoco_warp.step`` + the task's
per-substep kernel), episode bookkeeping, auto-reset of the worlds that ended, the task's
periodic events and the observation. All of it is Warp launches on the env's device; it
is captured once as a graph (CUDA graph on GPU, Warp's CPU graph on CPU) and replayed, so
a step never waits on the host. Tensors handed out are ``wp.to_torch`` views.
"""

import contextlib
import dataclasses
import os
import warnings
from collections.abc import Callable, Mapping
from types import MappingProxyType

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from wdodge import models, robots
from wdodge.checks import check, check_count, is_seed, plain
from wdodge.envs import params as rules
from wdodge.envs import physics
from wdodge.envs.config import SimConfig
from wdodge.gc_pause import gc_paused
from wdodge.kernels import action as action_kernels
from wdodge.kernels import episode, rng

# info flags of a bad world, in fault_counts order
FAULTS = ("nan_physics", "overflow", "bad_action", "out_of_scene", "bad_quaternion", "too_fast")
# mujoco-warp Data fields a step reads that the next step does not rewrite first.
PHYSICS_STATE = ("qpos", "qvel", "act", "ctrl", "time", "qacc_warmstart")
# Config fields that do not change what a state means: a state moves between obs modes too.
_RUNTIME_FIELDS = ("check_actions", "graph", "obs_mode", "depth")
_NO_IDENTITY = object()


def resolve_device(device: str | torch.device) -> wp.Device:
  """The Warp device for ``device`` ("cpu", "cuda", "cuda:N" or a torch.device)."""
  name = "cpu" if str(device) == "cpu:0" else str(device)  # torch's name of the one CPU device
  names = [d.alias for d in wp.get_devices()]
  # Checked against Warp's list first: asking Warp for a CUDA device on a machine without a
  # driver prints CUDA errors before it refuses.
  if name in names or (name == "cuda" and any(n.startswith("cuda") for n in names)):
    return wp.get_device(name)
  raise ValueError(f"device must be one of {names}, got {device!r}")


@contextlib.contextmanager
def warp_log(verbose: bool):
  """Warp's init and module-load lines only when ``verbose``; Warp's own level is restored."""
  level = wp.config.log_level
  if not verbose:
    wp.config.log_level = max(level, wp.LOG_WARNING)
  try:
    yield
  finally:
    wp.config.log_level = level


def _array_bytes(obj) -> int:
  """Bytes of every Warp array in a (nested) mujoco-warp dataclass."""
  total = 0
  for value in vars(obj).values():
    if isinstance(value, wp.array):
      total += value.capacity
    elif dataclasses.is_dataclass(value):
      total += _array_bytes(value)
  return total


def check_memory(mjm: mujoco.MjModel, num_worlds: int, nconmax: int, njmax: int, device: wp.Device) -> None:
  """Refuses, before any large allocation, a world count whose mujoco-warp data cannot fit."""
  with wp.ScopedDevice("cpu"):
    per_world_bytes = _array_bytes(mjw.make_data(mjm, nworld=1, nconmax=nconmax, njmax=njmax))
  need = per_world_bytes * num_worlds
  free = device.free_memory if device.is_cuda else os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
  gib = 2.0**30
  check(
    need <= free,
    "num_worlds",
    f"at most {free // per_world_bytes:,} on {device} ({per_world_bytes / 1024:.0f} KiB of physics data a world, "
    f"{free / gib:.1f} GiB free; need {need / gib:.1f} GiB)",
    num_worlds,
  )


def task_config(config_type: type, config, fields: dict):
  """A task's config from ``config`` (an instance of ``config_type``, or None for its
  defaults) with ``fields`` (keywords of its fields) replacing what they name."""
  if config is None:
    return config_type(**fields)
  if not isinstance(config, config_type):
    raise TypeError(f"config must be a {config_type.__name__}, got {type(config).__name__}")
  return dataclasses.replace(config, **fields) if fields else config  # checked (and warned of) once, when built


def check_seed(seed) -> None:
  check(is_seed(seed), "seed", "an int in [0, 2**32)", seed)


def _diff(got, want) -> str:
  """The fields where a state's identity differs from the env's."""
  if not isinstance(got, dict):
    return f"it has no identity (got {type(got).__name__}); take it with get_state()"
  flat_got = {**{k: v for k, v in got.items() if k != "config"}, **got.get("config", {})}
  flat_want = {**{k: v for k, v in want.items() if k != "config"}, **want["config"]}
  keys = sorted(set(flat_got) | set(flat_want))
  return ", ".join(f"{k}: {flat_got.get(k)!r} in the state, {flat_want.get(k)!r} here" for k in keys
                   if flat_got.get(k) != flat_want.get(k))  # fmt: skip


def struct(struct_type, **arrays):
  """A Warp struct value of ``struct_type`` holding ``arrays`` (the env's own buffers)."""
  value = struct_type()
  for name, array in arrays.items():
    setattr(value, name, array)
  return value


_NUMPY_DTYPES = {"float32": np.float32, "int32": np.int32, "bool": np.bool_}
_WARP_DTYPES = {"float32": float, "int32": int, "bool": wp.bool}


def per_world(value, num_worlds: int, param: rules.Param) -> wp.array:
  """A parameter's array, every world holding ``value``: (N,), (N, B), or (N,) wp.vec2 for a pair."""
  array = np.asarray(value, dtype=_NUMPY_DTYPES[param.dtype])
  tiled = np.ascontiguousarray(np.broadcast_to(array, (num_worlds, *array.shape)))
  return wp.array(tiled, dtype=wp.vec2 if param.shape == (2,) else _WARP_DTYPES[param.dtype])


def param_arrays(config: SimConfig, num_worlds: int) -> dict[str, wp.array]:
  """Every per-world parameter of ``config``'s table, seeded from its fields."""
  return {
    name: per_world(value, num_worlds, param) for param in config.params for name, value in param.seeds(config).items()
  }


class BatchedEnv:
  """Shared machinery of the batched tasks, for any robot; subclasses add the task's kernels.

  Attributes:
    num_worlds: number of worlds N stepped together.
    robot: the robot (wdodge.robots.Robot) the task carries.
    obs_size: observation width: state_size + the task's own entries.
    state_size: width of s_o, the robot's own state, first in the obs.
    action_size: number of actuators (8 for the ant, 12 for the Go1).
    device: torch device of every tensor in and out.
    max_episode_steps: env steps per episode, the longest of the worlds' (each world's is
      params["max_episode_steps"], which set_params changes).
    params: per-world task parameters, name -> torch view (N, ...), as the config's table
      declares them (``config_type.params``, wdodge.envs.params.Param); the captured graph
      reads them every step; ``set_params`` writes them, checked, to randomise a task per world.
    step_count: view (N,) int32 of the env steps taken in each world's current episode
      (0 right after a reset); read-only for callers.
    fault_counts: view (6,) int32 of the bad worlds reset since the last reset(), by fault
      (FAULTS order: NaN physics, contact/constraint overflow, non-finite action, root out of
      the scene box, non-finite or non-unit quaternion, qvel past max_qvel).
    counters: the views that count over all worlds (``bad_resets`` (1,), ``fault_counts``
      (6,)); ``info`` holds per-world values only, shaped (N, ...).
    physics: the solver and collision options the simulator runs (wdodge.envs.physics.describe).
    depth_shape: (C, H, W) of a world's depth obs with obs_mode "depth" (the robot's head
      camera, wdodge.envs.camera), else None.

  A new task is a subclass and a registry entry (wdodge.envs.TASKS); generic code (the
  Gymnasium faces, the learners' logs) reads only what it declares. It declares:
    task_id: its registry id.
    config_type: its config, a SimConfig subclass; the config's ``params`` table declares
      each per-world parameter once (wdodge.envs.params.Param), and ``relations`` the rules
      between them.
    task_obs_size: the obs entries after s_o (or set by ``_model``).
    episode_metrics, derived_metrics: what an ended episode reports (``return`` and
      ``length``, and the task's info["episode_<name>"]) and metrics of their means.
    episode_counts: info's counts of the episode so far -> the key of the ended episode's
      total (DodgeBall's ``hits`` -> ``episode_hits``).
    next_episode_events: info's per-world events that, on a step that ends an episode,
      belong to the next one (DodgeBall's ``ball_spawned``).
    partial_observation: whether the config's ``partial`` hides part of the obs.
  And implements these hooks (each runs on the env's device, inside the captured step where
  it is part of the step; all but the two required do nothing by default):
    _model(config) -> mujoco.MjModel: required; its scene, and what the task reads of it.
    _observe(obs): required; writes [s_o, the task's entries] into obs (N, obs_size).
    _allocate_task(): the task's buffers, once ``self._params`` exist.
    _task_info() -> dict: the task's per-world views (N, ...) for ``info``.
    _task_state() -> dict: the task's arrays that get_state and set_state carry.
    _before_physics(): once a step, before the physics substeps.
    _after_substep(): after each physics substep (contacts, hits).
    _task_reward(): adds the task's reward into ``self._reward``, after the substeps.
    _on_episode_end(): where ``self._done``, before those worlds reset (episode totals).
    _begin_segments(): periodic events due where step_count % period == 0 (a ball's shot, a
      new goal), after the resets.
    _ball_geoms() -> np.ndarray: (ngeom,) bool, the task's balls' geoms, which the depth camera
      must see (none by default: such a task is refused obs_mode "depth"); on the host.
  """

  task_id: str
  config_type: type[SimConfig]
  task_obs_size: int
  episode_metrics: tuple[str, ...] = ("return", "length")
  derived_metrics: Mapping[str, Callable[[dict], float]] = MappingProxyType({})  # read-only: shared by the class
  episode_counts: Mapping[str, str] = MappingProxyType({})
  next_episode_events: tuple[str, ...] = ()
  partial_observation: bool = False

  def __init__(
    self,
    num_worlds: int = 1,
    device: str | torch.device = "cpu",
    seed: int = 0,
    verbose: bool = False,
    config: SimConfig | None = None,
    **fields,
  ):
    """``config`` (of the task's ``config_type``, its defaults if None) with ``fields``
    replacing what they name; ``verbose`` shows Warp's module-load lines while the env
    compiles and captures its step."""
    num_worlds, seed = plain(num_worlds), plain(seed)
    check_count("num_worlds", num_worlds)
    check_seed(seed)
    check(isinstance(verbose, (bool, np.bool_)), "verbose", "True or False", verbose)
    config = task_config(self.config_type, config, fields)
    mjm = self._model(config)
    self.config = config
    self.num_worlds = num_worlds
    self.robot = robots.get(config.robot)
    self.frame_skip = config.frame_skip or self.robot.frame_skip
    self.state_size = self.robot.state_size(mjm)
    self.obs_size = self.state_size + self.task_obs_size
    self.action_size = mjm.nu
    self.seed = seed
    with warp_log(verbose):  # the first Warp call prints Warp's init lines
      self._wp_device = resolve_device(device)
    self.device = torch.device(str(wp.device_to_torch(self._wp_device)))
    self._layout = self.robot.layout(mjm)
    self._root_qposadr = self._layout.root_qposadr
    self._graphs = None
    self._streams = {}
    self._parity = 0
    self._needs_reset = True
    with warp_log(verbose), wp.ScopedDevice(self._wp_device):
      self.mjm = mjm
      physics.apply_to_model(mjm, config.physics, self.robot.geoms(mjm))
      self.model = mjw.put_model(mjm)
      physics.apply_to_warp(self.model, config.physics)
      self.physics = physics.describe(self.model)
      pairs = self.model.nxn_geom_pair_filtered.numpy()
      self.nconmax = config.nconmax or models.contact_bound(mjm, pairs)
      self.njmax = config.njmax or models.constraint_bound(mjm, pairs)
      check_memory(mjm, num_worlds, self.nconmax, self.njmax, self._wp_device)
      self.data = mjw.make_data(mjm, nworld=num_worlds, nconmax=self.nconmax, njmax=self.njmax)
      self._allocate()
      self._warm_up_and_capture()

  # ---- allocation --------------------------------------------------------------------

  def _allocate(self):
    n, robot = self.num_worlds, self.robot
    self._params = param_arrays(self.config, n)
    self._home_qpos = wp.array(robot.home(self.mjm), dtype=float)
    offset, scale = robot.action_map(self.mjm)
    self._action_offset, self._action_scale = wp.array(offset, dtype=float), wp.array(scale, dtype=float)
    self._action = wp.zeros((n, self.action_size), dtype=float)
    # The env step's length, per world as the reward kernels read it; not a parameter: the physics
    # steps frame_skip x timestep whatever it says, so a set value would rescale a reward alone.
    self._dt = wp.full(n, self.mjm.opt.timestep * self.frame_skip, dtype=float)
    self._rng = wp.zeros(n, dtype=wp.uint32)
    self._reward = wp.zeros(n, dtype=float)
    self._terminated = wp.zeros(n, dtype=wp.bool)
    self._truncated = wp.zeros(n, dtype=wp.bool)
    self._bad = wp.zeros(n, dtype=wp.bool)
    self._nan_physics = wp.zeros(n, dtype=wp.bool)
    self._overflow = wp.zeros(n, dtype=wp.bool)
    self._bad_action = wp.zeros(n, dtype=wp.bool)
    self._out_of_scene = wp.zeros(n, dtype=wp.bool)
    self._bad_quaternion = wp.zeros(n, dtype=wp.bool)
    self._too_fast = wp.zeros(n, dtype=wp.bool)
    self._quat_adr = wp.array(models.quaternion_addresses(self.mjm), dtype=int)
    self._done = wp.zeros(n, dtype=wp.bool)
    self._any_done = wp.zeros(1, dtype=int)
    self._bad_resets = wp.zeros(1, dtype=int)
    self._fault_counts = wp.zeros(episode.NUM_FAULTS, dtype=int)
    self._step_count = wp.zeros(n, dtype=int)
    self._episode_return = wp.zeros(n, dtype=float)
    self._final_return = wp.zeros(n, dtype=float)
    self._final_length = wp.zeros(n, dtype=int)
    self._rule = struct(episode.EpisodeRule, **{name: self._params[name] for name in episode.EpisodeRule.vars})
    self._episode = struct(
      episode.Episode, step_count=self._step_count, episode_return=self._episode_return,
      terminated=self._terminated, truncated=self._truncated, done=self._done,
      final_return=self._final_return, final_length=self._final_length, any_done=self._any_done,
    )  # fmt: skip
    self._faults = struct(
      episode.Faults, overflow=self._overflow, bad_action=self._bad_action, out_of_scene=self._out_of_scene,
      bad_quaternion=self._bad_quaternion, too_fast=self._too_fast, nan_physics=self._nan_physics,
      bad=self._bad, bad_resets=self._bad_resets, counts=self._fault_counts,
    )  # fmt: skip
    # Two obs buffers, written in turn, so the obs a learner holds survives the next step.
    self._obs = [wp.zeros((n, self.obs_size), dtype=float) for _ in range(2)]
    self._final_obs = wp.zeros((n, self.obs_size), dtype=float)
    self._allocate_task()
    self._camera = self._make_camera() if self.config.obs_mode == "depth" else None

    t = wp.to_torch
    self.params = {name: t(array) for name, array in self._params.items()}
    self._action_t = t(self._action)
    self.step_count = t(self._step_count)
    self.fault_counts = t(self._fault_counts)
    self.counters = {"bad_resets": t(self._bad_resets), "fault_counts": self.fault_counts}
    self._obs_t = [t(o) for o in self._obs]
    self._obs_out = [self._obs_view(self._obs_t[parity], parity) for parity in (0, 1)]
    self._reward_t = t(self._reward)
    self._terminated_t = t(self._terminated)
    self._truncated_t = t(self._truncated)
    self.info = {
      "final_obs": self._obs_view(t(self._final_obs), None),
      "done": t(self._done),
      "episode_return": t(self._final_return),
      "episode_length": t(self._final_length),
      "bad_reset": t(self._bad),
      "nan_physics": t(self._nan_physics),
      "overflow": t(self._overflow),
      "bad_action": t(self._bad_action),
      "out_of_scene": t(self._out_of_scene),
      "bad_quaternion": t(self._bad_quaternion),
      "too_fast": t(self._too_fast),
      **self._task_info(),
    }

  def _make_camera(self):
    from wdodge.envs.camera import DepthRenderer  # noqa: PLC0415  (the renderer's compile only where asked)

    return DepthRenderer(self.mjm, self.model, self.data, self.robot, self.config.depth, self._ball_geoms())

  @property
  def depth_shape(self) -> tuple[int, int, int] | None:
    """(C, H, W) of a world's depth obs; None where obs_mode is "state"."""
    return None if self._camera is None else self._camera.shape

  def _obs_view(self, obs: torch.Tensor, parity: int | None):
    """What step() hands out for ``obs`` (N, obs_size): itself, or with obs_mode "depth" the dict
    of its s_o and the camera's obs ``parity`` (None: the final one)."""
    if self._camera is None:
      return obs
    depth = self._camera.final if parity is None else self._camera.depth[parity]
    return {"state": obs[:, : self.state_size], "depth": depth}

  # ---- task hooks (the class's docstring lists what each does) -------------------------

  def _model(self, config: SimConfig) -> mujoco.MjModel:
    raise NotImplementedError

  def _allocate_task(self):
    pass

  def _task_info(self) -> dict[str, torch.Tensor]:
    return {}

  def _task_state(self) -> dict[str, wp.array]:
    return {}

  def _before_physics(self):
    pass

  def _after_substep(self):
    pass

  def _task_reward(self):
    pass

  def _on_episode_end(self):
    pass

  def _begin_segments(self):
    pass

  def _ball_geoms(self) -> np.ndarray:
    return np.zeros(self.mjm.ngeom, bool)

  def _observe(self, obs: wp.array):
    raise NotImplementedError

  # ---- the step ------------------------------------------------------------------------

  def _step_body(self, parity: int):
    m, d = self.model, self.data
    self._reward.zero_()
    self._any_done.zero_()
    self._overflow.zero_()
    self._bad_action.zero_()
    self._bad_quaternion.zero_()
    episode.check_quaternions(self._quat_adr, episode.QUATERNION_NORM2_BEFORE, d.qpos, self._bad_quaternion)
    action_kernels.apply_action(
      m.actuator_ctrllimited, m.actuator_ctrlrange, self._action_offset, self._action_scale, self._action, d.ctrl,
      self._bad_action,
    )  # fmt: skip
    self._before_physics()
    for _ in range(self.frame_skip):
      mjw.step(m, d)
      # Every substep: an overflow in an early one is gone from nacon by the last.
      episode.check_overflow(d.naconmax, d.njmax, d.nacon, d.ncollision, d.nefc, self._overflow)
      self._after_substep()
    self._task_reward()
    c = self.config
    episode.check_quaternions(self._quat_adr, episode.QUATERNION_NORM2_AFTER, d.qpos, self._bad_quaternion)
    episode.check_scene(self._layout, c.scene_half_width, c.scene_z_range, c.max_qvel, d.qpos, d.qvel,
                        self._out_of_scene, self._too_fast)  # fmt: skip
    episode.finish_step(
      m.nq, m.nv, self._root_qposadr + 2, self._rule, d.qpos, d.qvel, self._reward, self._episode, self._faults
    )
    wp.capture_if(self._any_done, on_true=lambda: self._end_episodes(parity))
    self._begin_segments()
    self._observe(self._obs[parity])
    # Where no episode ended, the successor obs is the one returned: one copy rather than a
    # second observation of every world on each step.
    episode.carry_obs(self._done, self._bad, self._obs[parity], self._final_obs)
    if self._camera is not None:
      self._camera.observe(parity, self._rng, self._done)
      self._camera.carry(parity, self._done, self._bad)

  def _end_episodes(self, parity: int):
    self._observe(self._final_obs)  # the ended episodes' last obs, before their reset
    if self._camera is not None:
      self._camera.observe_final(parity, self._rng)
    self._reset_done()

  def _reset_done(self):
    self._on_episode_end()
    mjw.reset_data(self.model, self.data, self._done)
    d = self.data
    episode.begin_episode(
      self._layout, self._home_qpos, self._params["reset_noise_scale"], self._done,
      self._rng, d.qpos, d.qvel, self._episode,
    )  # fmt: skip

  def _stream(self) -> wp.Stream | None:
    """torch's current stream as a Warp stream (None on CPU), so that Warp work is ordered
    with the torch ops that write actions and read observations."""
    if not self._wp_device.is_cuda:
      return None
    torch_stream = torch.cuda.current_stream(self.device)
    if torch_stream.cuda_stream not in self._streams:
      self._streams[torch_stream.cuda_stream] = wp.stream_from_torch(torch_stream)
    return self._streams[torch_stream.cuda_stream]

  def _warm_up_and_capture(self):
    """Compiles every kernel with one eager step, then captures one graph per obs buffer."""
    with wp.ScopedDevice(self._wp_device), wp.ScopedStream(self._stream()):
      rng.seed_worlds(self._rng, self.seed)
      self._reset_all()
      self._step_body(1)
    if not self.config.graph:
      return
    if self._wp_device.is_cuda:
      wp.synchronize_device(self._wp_device)
    # Captured on Warp's own stream of the device (PyTorch's default stream cannot be
    # captured), which is also the stream mujoco-warp allocates its scratch arrays on.
    self._graphs = []
    with wp.ScopedDevice(self._wp_device), gc_paused(self._wp_device.is_cuda):
      for parity in (0, 1):
        with wp.ScopedCapture() as capture:
          self._step_body(parity)
        self._graphs.append(capture.graph)

  def _reset_all(self):
    self._done.fill_(True)
    self._bad_resets.zero_()
    self._fault_counts.zero_()
    self._reset_done()
    self._begin_segments()
    self._observe(self._obs[0])
    if self._camera is not None:
      self._camera.observe(0, self._rng, self._done, reset=True)
    self._parity = 0

  # ---- public API ----------------------------------------------------------------------

  def reset(self, seed: int | None = None) -> torch.Tensor:
    """Resets every world; ``seed`` restarts the per-world random streams.

    Without a seed, the first reset uses the env's construction seed and later ones
    continue the streams. Returns obs (N, obs_size), or with obs_mode "depth" the dict of
    "state" (N, state_size) and "depth" (N, C, H, W) (docs/depth.md).
    """
    if seed is not None:
      seed = plain(seed)
      check_seed(seed)
      self.seed = seed
    with wp.ScopedDevice(self._wp_device), wp.ScopedStream(self._stream()):
      if seed is not None or self._needs_reset:
        rng.seed_worlds(self._rng, self.seed)
      self._reset_all()
    self._needs_reset = False
    return self._obs_out[0]

  def step(self, action: torch.Tensor):
    """Steps every world once with ``action`` (N, action_size) float32 on ``device``.

    Returns (obs, reward, terminated, truncated, info); obs (and final_obs) is a dict with
    obs_mode "depth", as reset() returns it. Worlds whose episode ended are
    reset inside the step: their ``obs`` is the next episode's first, and
    ``info["final_obs"]`` their ended episode's last (zeros in a ``bad_reset`` world, which
    has none); elsewhere ``final_obs`` equals ``obs``, so it is every world's successor obs
    (to bootstrap from). Where an episode ended,
    ``info["episode_<m>"]`` for each m of ``episode_metrics`` holds its total (``return``
    float32, ``length`` int32 env steps; the task's counts); ``done``, ``bad_reset`` and
    the faults (FAULTS: ``nan_physics``, ``overflow``, ``bad_action``, ``out_of_scene``,
    ``bad_quaternion``, ``too_fast``) are (N,) bools. A world is terminated
    or truncated, never both: a world unhealthy on the last step is terminated. The tensors
    alias env buffers, read-only (some of ``info`` is the task's state): ``obs`` stays valid
    until the step after next, the rest until the next step. ``info`` is a new dict each
    step (the caller may add or pop keys), of the same tensors as ``env.info``.
    """
    if self._needs_reset:
      raise RuntimeError("call reset() before the first step()")
    self._check_action(action)
    with torch.no_grad():  # an action that requires grad must not chain the env's buffer into its graph
      self._action_t.copy_(action)
    self._parity ^= 1
    if self._graphs is None:
      with wp.ScopedDevice(self._wp_device), wp.ScopedStream(self._stream()):
        self._step_body(self._parity)
    else:
      wp.capture_launch(self._graphs[self._parity], stream=self._stream())
    return self._obs_out[self._parity], self._reward_t, self._terminated_t, self._truncated_t, dict(self.info)

  def _check_action(self, action):
    shape = (self.num_worlds, self.action_size)
    if not isinstance(action, torch.Tensor):
      raise TypeError(f"action must be a torch.Tensor of shape {shape}, got {type(action).__name__}")
    if tuple(action.shape) != shape:
      raise ValueError(f"action must have shape {shape} (num_worlds, action_size), got {tuple(action.shape)}")
    if action.dtype != torch.float32:
      raise TypeError(f"action must have dtype torch.float32, got {action.dtype}")
    if action.device != self.device:
      raise ValueError(f"action must be on the env's device {self.device}, got {action.device}")
    if self.config.check_actions and not bool(torch.isfinite(action).all()):
      worlds = torch.nonzero(~torch.isfinite(action).all(dim=1)).flatten()[:8].tolist()
      raise ValueError(f"action must be finite (values past [-1, 1] are clamped), got NaN or inf in worlds {worlds}")

  def _state_arrays(self) -> dict[str, wp.array]:
    """Everything a step reads that the next step does not rewrite first."""
    return {
      **{name: getattr(self.data, name) for name in PHYSICS_STATE},
      "rng": self._rng,
      **{name: getattr(self._episode, name) for name in episode.EPISODE_STATE},
      **self._params,
      **self._task_state(),
    }

  def _identity(self, config: SimConfig | None = None) -> dict:
    """What a state must match to mean the same in this env (or one of ``config``): the task
    and every config field that is not a per-world parameter (those travel in the state)."""
    fields = dataclasses.asdict(self.config if config is None else config)
    kept = {k: v for k, v in fields.items() if k not in self._params and k not in _RUNTIME_FIELDS}
    return {"task": self.task_id, "num_worlds": self.num_worlds, "config": kept}

  def _with_added_fields(self, identity):
    """A state's identity with the config fields added to the code since it was taken (the
    scene bounds, say) at their defaults, as a resume takes a run's config (rundir)."""
    if not isinstance(identity, dict) or not isinstance(identity.get("config"), dict):
      return identity
    defaults = self._identity(self.config_type())["config"]
    added = {name: value for name, value in defaults.items() if name not in identity["config"]}
    return {**identity, "config": {**added, **identity["config"]}}

  def __reduce_ex__(self, protocol):
    # pickle and copy.deepcopy would otherwise fail deep inside Warp's ctypes handles.
    raise TypeError(f"a {type(self).__name__} holds device buffers and captured graphs and cannot be pickled or "
                    "copied: build another with wdodge.make(task, num_worlds, config=env.config) and move the "
                    "state across with env.get_state() / set_state()")  # fmt: skip

  def get_state(self) -> dict:
    """A copy of the env's state (physics, per-world counters and random streams, task
    parameters and the current obs), on the env's device; ``set_state`` restores it.
    Besides the tensors it holds ``"identity"``: the task and config it belongs to."""
    if self._needs_reset:
      raise RuntimeError("call reset() before get_state()")
    state = {name: wp.to_torch(array).clone() for name, array in self._state_arrays().items()}
    state["obs"] = self._obs_t[self._parity].clone()
    state["identity"] = self._identity()
    return state

  def _check_state(self, state: dict) -> dict[str, torch.Tensor]:
    """Every field of ``state`` checked (nothing written); returns the tensors to copy."""
    if not isinstance(state, dict):
      raise TypeError(f"state must be a dict from get_state(), got {type(state).__name__}")
    identity = state.get("identity", _NO_IDENTITY)
    if identity is _NO_IDENTITY:
      warnings.warn(
        "set_state: this state has no identity (written before states carried one): its task and config "
        "are not checked, only its fields", stacklevel=3,
      )  # fmt: skip
    elif self._with_added_fields(identity) != self._identity():
      differences = _diff(self._with_added_fields(identity), self._identity())
      raise ValueError(f"state must come from an env of the same task, size and config: {differences}")
    views = {name: wp.to_torch(array) for name, array in self._state_arrays().items()}
    views["obs"] = self._obs_t[0]
    missing = sorted(set(views) - set(state))
    if missing:
      raise ValueError(f"state must hold every field of get_state(); missing {missing}")
    unknown = sorted(set(state) - set(views) - {"identity"}, key=str)
    if unknown:  # a field of another task or version, or a typo: none of it would be restored
      raise ValueError(f"state must hold only the fields of get_state() ({sorted(views)}); got unknown {unknown}")
    staged = {}
    for name, view in views.items():
      value = state[name]
      if not isinstance(value, torch.Tensor) or value.dtype != view.dtype or tuple(value.shape) != tuple(view.shape):
        got = f"{value.dtype} {tuple(value.shape)}" if isinstance(value, torch.Tensor) else type(value).__name__
        raise ValueError(f"state[{name!r}] must be a {view.dtype} tensor of shape {tuple(view.shape)}, got {got}")
      if name in self._params:
        value = rules.stage(f"state[{name!r}]", self._param_rules()[name], view, None, value.to(view.device))
      elif view.dtype.is_floating_point and not bool(torch.isfinite(value).all()):
        raise ValueError(f"state[{name!r}] must be finite, got NaN or inf")
      staged[name] = value
    return staged

  def set_state(self, state: dict) -> torch.Tensor:
    """Restores a ``get_state`` copy (from this env or one of the same task, size and
    config, on any device): the steps that follow are those that followed the copy.
    Every field is checked before any is written. Returns the obs."""
    staged = self._check_state(state)
    obs = staged.pop("obs")
    for name, array in self._state_arrays().items():
      wp.to_torch(array).copy_(staged[name])
    self._parity = 0
    self._obs_t[0].copy_(obs)
    self._needs_reset = False
    if self._camera is not None:  # the restored state's frame, its history restarted
      with wp.ScopedDevice(self._wp_device), wp.ScopedStream(self._stream()):
        self._camera.observe(0, self._rng, wp.full(self.num_worlds, True, dtype=wp.bool), reset=True)
    return self._obs_out[0]

  @property
  def max_episode_steps(self) -> int:
    """The longest episode of any world, in env steps (one host read)."""
    return int(self.params["max_episode_steps"].max())

  def set_params(self, worlds=None, **values) -> None:
    """Checks and writes per-world parameters: ``set_params(visibility_radius=2.0)`` for
    every world, ``set_params(torch.arange(8), ball_speed=speeds)`` for some (an index
    tensor, bool mask or slice). A value is a scalar or a tensor that broadcasts to the
    selected worlds' (W, ...) slice of ``params[name]``: a (B,) tensor is per ball for the
    (N, B) ``respawn_*``, a (W, 1) one per world, and a config's (lo, hi) range is two
    parameters here (``ball_speed`` lo and ``ball_speed_spread`` hi - lo). Nothing is written
    unless every value passes its rule."""
    if worlds is not None:
      worlds = self._check_worlds(worlds)
    param_rules = self._param_rules()
    after = {}  # name: every world's value once written
    for name, value in values.items():
      if name not in self.params:
        raise ValueError(f"set_params: name must be one of {sorted(self.params)}, got {name!r}")
      view = self.params[name]
      staged = rules.stage(f"params[{name!r}]", param_rules[name], view, worlds, value)
      if worlds is None:
        after[name] = staged
      else:
        after[name] = view.clone()
        after[name][worlds] = staged
    rules.check_relations(self.config.relations, {**self.params, **after}, set(after))
    for name, value in after.items():
      self.params[name].copy_(value)

  def _param_rules(self) -> dict[str, rules.Rule]:
    """What each name of ``params`` accepts, from the config's table."""
    return {name: rule for param in self.config.params for name, rule in param.rules(self.config).items()}

  def _check_worlds(self, worlds):
    """``worlds`` as an index of the env's worlds, or a ValueError that says what indexes them."""
    n = self.num_worlds
    accepted = f"distinct world indices in [0, {n}), a bool mask of shape ({n},) or a slice"
    if isinstance(worlds, slice):
      return worlds
    index = torch.as_tensor(worlds if isinstance(worlds, torch.Tensor) else np.asarray(worlds))
    if index.dtype == torch.bool:
      check(index.shape == (n,), "worlds", accepted, worlds)
    else:
      ok = not index.dtype.is_floating_point and not index.dtype.is_complex and index.ndim <= 1
      # A repeated index would take one of its values and drop the others without a word.
      ok = ok and bool(((index >= 0) & (index < n)).all()) and len(index.unique()) == index.numel()
      check(ok, "worlds", accepted, worlds)
    return index.to(self.device)

  def faults(self) -> dict[str, int]:
    """Bad worlds reset since the last reset(), by fault (one host sync)."""
    return dict(zip(FAULTS, self.fault_counts.tolist()))

  @property
  def state(self) -> dict[str, torch.Tensor]:
    """Views of the physics state: qpos (N, nq), qvel (N, nv), ctrl (N, nu)."""
    d = self.data
    return {"qpos": wp.to_torch(d.qpos), "qvel": wp.to_torch(d.qvel), "ctrl": wp.to_torch(d.ctrl)}

  def __repr__(self) -> str:
    fields = ", ".join(f"{f.name}={getattr(self.config, f.name)!r}" for f in dataclasses.fields(self.config))
    return f"{type(self).__name__}(num_worlds={self.num_worlds}, device={self.device}, {fields})"
