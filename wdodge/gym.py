"""Gymnasium faces of the batched envs: a VectorEnv over all worlds and a single-world Env.

``gymnasium.make("wdodge/DodgeBall-v0")`` and ``gymnasium.make_vec("wdodge/DodgeBall-v0",
num_envs=N, vectorization_mode="vector_entry_point")`` build these (``import wdodge``
first, or name the module: ``gymnasium.make("wdodge:wdodge/DodgeBall-v0")``).

Unlike the native ``wdodge.make`` env, whose tensors alias env buffers, both faces return
outputs the caller owns: learners that keep references (replay buffers, TorchRL's
tensordicts) record what was returned, not what a later step wrote over it.
"""

import dataclasses
import sys

import gymnasium
import numpy as np
import torch
import warp as wp
from gymnasium import spaces
from gymnasium.vector.utils import batch_space

from wdodge.checks import INT32_MAX, check, check_count, is_seed, plain
from wdodge.envs import BatchedEnv, make
from wdodge.kernels import rng

# ``done`` is terminated | truncated, and clashes with the learners' own key.
_NOT_PER_WORLD = ("done",)
# Native info keys valid only where an episode ended; Gymnasium marks them with ``_key`` masks.
_ENDED_PREFIXES = ("final_", "episode_")


# Gymnasium's vector wrappers that do NumPy arithmetic on what the env returns.
_NUMPY_ONLY_WRAPPERS = ("RecordEpisodeStatistics", "NormalizeReward", "DictInfoToList")


def _refuse_numpy_only_wrappers() -> None:
  """Raises where a NumPy-only Gymnasium wrapper calls the torch VectorEnv with no
  ArrayConversion in between: its NumPy arithmetic on torch tensors fails cryptically."""
  frame = sys._getframe(2)  # the caller of the VectorEnv method that asks
  while frame is not None and isinstance(wrapper := frame.f_locals.get("self"), gymnasium.vector.VectorWrapper):
    names = {cls.__name__ for cls in type(wrapper).__mro__}
    if "ArrayConversion" in names:
      return
    if names & set(_NUMPY_ONLY_WRAPPERS):
      raise TypeError(
        f"{type(wrapper).__name__} does NumPy arithmetic, and wdodge's VectorEnv returns torch tensors: wrap the env "
        "in gymnasium's ArrayConversion first (pip install 'wdodge[gym-wrappers]'), "
        f"{type(wrapper).__name__}(ArrayConversion(envs, env_xp=torch, target_xp=numpy))"
      )
    frame = frame.f_back


def spaces_of(env: BatchedEnv) -> tuple[spaces.Space, spaces.Box]:
  """The single-world observation and action spaces of ``env``: a Box, or with obs_mode
  "depth" a Dict of "state" (s_o) and "depth" (C, H, W) in metres."""
  obs = spaces.Box(-np.inf, np.inf, shape=(env.obs_size,), dtype=np.float32)
  act = spaces.Box(-1.0, 1.0, shape=(env.action_size,), dtype=np.float32)
  if env.config.obs_mode == "depth":
    state = spaces.Box(-np.inf, np.inf, shape=(env.state_size,), dtype=np.float32)
    far, shape = env.robot.camera.far, env.depth_shape
    low = np.zeros(shape, np.float32)
    if env.config.depth.motion:
      low[-1] = -far  # the motion channel is a difference
    obs = spaces.Dict({"state": state, "depth": spaces.Box(low, np.float32(far), shape=shape, dtype=np.float32)})
  return obs, act


def _check_state_obs(env: BatchedEnv) -> None:
  """The single-world env hands out NumPy arrays of the state obs; the dict obs is the VectorEnv's."""
  check(env.config.obs_mode == "state", "obs_mode", "'state' in wdodge.gym's single-world env (obs_mode "
        "'depth' is wdodge.make's and the VectorEnv's)", env.config.obs_mode)  # fmt: skip


def _each(obs, fn):
  """``fn`` of an obs tensor, or of each tensor of a dict obs."""
  return {key: fn(value) for key, value in obs.items()} if isinstance(obs, dict) else fn(obs)


def _where_ended(ended: torch.Tensor, value: torch.Tensor) -> torch.Tensor:
  # zeros where no episode ended, as SyncVectorEnv fills an entry its env did not give:
  # the native env's last values there would enter an unmasked mean
  return torch.where(ended.view(-1, *(1,) * (value.ndim - 1)), value, torch.zeros_like(value))


def _env_fps(env: BatchedEnv) -> int:
  """Env steps per simulated second: frames at this rate play in real time."""
  return round(1.0 / (env.mjm.opt.timestep * env.frame_skip))


def _metadata(render_fps: int = 20) -> dict:
  autoreset = gymnasium.vector.AutoresetMode.SAME_STEP
  return {"autoreset_mode": autoreset, "render_modes": ["rgb_array"], "render_fps": render_fps}


def check_options(options, known: tuple[str, ...]) -> None:
  """reset's options: a key it does not know is refused, not ignored (a typo would reset all)."""
  ok = options is None or isinstance(options, dict) and set(options) <= set(known)
  check(ok, "options", f"None or a dict of the keys {list(known)}", options)


def as_action(actions, device: torch.device) -> torch.Tensor:
  """NumPy actions as a float32 tensor on ``device`` (a NumPy float64 is NumPy's default, as
  the single-world env takes it); a tensor as it is, for the native checks to judge."""
  if isinstance(actions, np.ndarray):
    if not np.issubdtype(actions.dtype, np.floating):
      raise TypeError(f"actions must be a float NumPy array (float32, float64) or a float32 torch.Tensor, "
                       f"got a NumPy array of dtype {actions.dtype}")  # fmt: skip
    # contiguous: torch.from_numpy refuses negative strides (a reversed view, arr[::-1])
    return torch.from_numpy(np.ascontiguousarray(actions, dtype=np.float32)).to(device)
  if not isinstance(actions, torch.Tensor):
    raise TypeError(f"actions must be a torch.Tensor or a NumPy array, got {type(actions).__name__}")
  return actions


class VectorEnv(gymnasium.vector.VectorEnv):
  """All worlds of a wdodge task as a Gymnasium VectorEnv, with torch tensors in and out.

  Autoreset is same-step: where an episode ended, the returned obs is the next episode's
  first and ``info["final_obs"]`` (masked by ``info["_final_obs"]``) is the last one.
  Every info value is per world, (num_envs, ...): the native info less ``done``, with a
  ``_key`` mask (the worlds whose episode ended) for ``final_obs`` and the ``episode_*``
  keys, which hold zeros outside their mask. ``info["final_info"]`` (masked by
  ``_final_info``) holds those ``episode_*`` entries again, as SyncVectorEnv's ended envs'
  last info. Counters over all worlds
  (``bad_resets``) are ``counters``. All outputs are copies.

  With ``obs_mode="depth"`` the obs (and ``final_obs``) is a dict of "state" and "depth"
  tensors, as ``wdodge.make`` gives it (docs/depth.md), under a ``Dict`` space.

  Actions: (num_envs, action_size), a float32 torch tensor on ``device`` or a NumPy array
  of floats (cast to float32); anything else gets the native env's error.

  Attributes:
    env: the native batched env (zero-copy API).
    device: torch device of every tensor in and out.
    max_episode_steps: env steps per episode (the longest world's, as set_attr or set_params
      leave it); truncation happens inside the env.
  """

  metadata = _metadata()
  _spec = None

  def __init__(
    self, task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0,
    render_mode: str | None = None, **config,
  ):  # fmt: skip
    check(render_mode in (None, "rgb_array"), "render_mode", "None or 'rgb_array'", render_mode)
    num_envs = plain(num_envs)  # a NumPy int, as make takes it
    check_count("num_envs", num_envs)  # before make, whose error would name num_worlds
    self.env = make(task, num_worlds=num_envs, device=device, seed=seed, **config)
    self.num_envs = num_envs
    self.device = self.env.device
    self.render_mode = render_mode
    self.metadata = _metadata(_env_fps(self.env))
    self._renderer = None
    self.single_observation_space, self.single_action_space = spaces_of(self.env)
    self.observation_space = batch_space(self.single_observation_space, num_envs)
    self.action_space = batch_space(self.single_action_space, num_envs)
    self._was_reset = False

  @property
  def max_episode_steps(self) -> int:
    return self.env.max_episode_steps

  @property
  def autoreset_mode(self) -> gymnasium.vector.AutoresetMode:
    return self.metadata["autoreset_mode"]

  @property
  def spec(self) -> gymnasium.envs.registration.EnvSpec | None:
    # gymnasium.make_vec copies the registered spec; the episode length is the env's, now.
    spec = self._spec
    return spec if spec is None else dataclasses.replace(spec, max_episode_steps=self.max_episode_steps)

  @spec.setter
  def spec(self, value):
    self._spec = value

  @property
  def counters(self) -> dict[str, int]:
    """Counts over all worlds since the last reset: ``bad_resets`` and each fault's."""
    return {"bad_resets": int(self.env.counters["bad_resets"][0]), **self.env.faults()}

  @property
  def step_count(self) -> torch.Tensor:
    """(num_envs,) int32, env steps taken in each world's current episode (a copy)."""
    return self.env.step_count.clone()

  def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
    """Resets the worlds; returns (obs (num_envs, obs_size), {}).

    ``seed``: an int (or np.integer) seeds every world's stream from it, as ``wdodge.make``
    does; a list gives world i the stream of ``seed[i]`` (None: it continues).
    ``options={"reset_mask": m}``: only the worlds where ``m`` (num_envs,) bool is set
    restart; the others keep their state and obs (``counters`` restart from 0).
    """
    _refuse_numpy_only_wrappers()
    seeds = self._check_seed(seed)
    mask = self._check_reset_mask(options)
    kept = self.env.get_state() if mask is not None else None
    if isinstance(seeds, list):
      self._seed_each(seeds)
      obs = self.env.reset()
    else:
      obs = self.env.reset(seed=seeds)
    if mask is not None:
      obs = self._restore_unmasked(kept, mask)
    self._was_reset = True
    self._seed_np_random(seeds)
    return _each(obs, torch.clone), {}

  def step(self, actions):
    _refuse_numpy_only_wrappers()
    obs, reward, terminated, truncated, info = self.env.step(as_action(actions, self.device))
    return _each(obs, torch.clone), reward.clone(), terminated.clone(), truncated.clone(), self._per_world_info(info)

  def _per_world_info(self, info: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    ended = info["done"].clone()
    out = {}
    for key, value in info.items():
      if key in _NOT_PER_WORLD:
        continue
      if key.startswith(_ENDED_PREFIXES):
        out[key], out[f"_{key}"] = _each(value, lambda v: _where_ended(ended, v)), ended
      else:
        out[key] = _each(value, torch.clone)
    # SyncVectorEnv's same-step autoreset also gives each ended env's last info: here its
    # episode's entries, the same (copied) tensors, for code written against it.
    final = {key: value for key, value in out.items() if key.lstrip("_").startswith("episode_")}
    out["final_info"], out["_final_info"] = final, ended
    return out

  # ---- reset arguments ---------------------------------------------------------------------

  def _check_seed(self, seed) -> int | list[int | None] | None:
    if seed is None or isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
      return None if seed is None else int(seed)
    ok = isinstance(seed, (list, tuple, np.ndarray)) and len(seed) == self.num_envs
    ok = ok and all(s is None or isinstance(s, (int, np.integer)) and not isinstance(s, bool) for s in seed)
    ok = ok and all(s is None or is_seed(int(s)) for s in seed)  # checked before any world is touched
    check(ok, "seed", f"None, an int in [0, 2**32) or a list of {self.num_envs} such ints or None", seed)
    return [None if s is None else int(s) for s in seed]

  def _check_reset_mask(self, options: dict | None) -> torch.Tensor | None:
    check_options(options, ("reset_mask",))
    mask = (options or {}).get("reset_mask")
    if mask is None:
      return None
    ok = isinstance(mask, (np.ndarray, torch.Tensor)) and mask.dtype in (np.bool_, torch.bool)
    ok = ok and tuple(mask.shape) == (self.num_envs,)
    check(ok, 'options["reset_mask"]', f"a bool array of shape ({self.num_envs},)", mask)
    check(self._was_reset or bool(mask.all()), 'options["reset_mask"]', "all True before the first reset", mask)
    mask = torch.as_tensor(mask, device=self.device)
    return None if bool(mask.all()) else mask

  def _seed_each(self, seeds: list[int | None]):
    """Puts world i's random stream where ``make(seed=seeds[i])`` starts it."""
    if not self._was_reset:
      self.env.reset()
      # That reset drew from the streams: a world left None starts as a plain first reset
      # would, from the construction seed's stream.
      seeds = [self.env.seed if s is None else s for s in seeds]
    state = self.env.get_state()
    streams = wp.zeros(self.num_envs, dtype=wp.uint32, device=str(self.device))
    for seed in sorted({s for s in seeds if s is not None}):
      rng.seed_worlds(streams, seed)
      worlds = torch.tensor([s == seed for s in seeds], device=self.device)
      state["rng"] = torch.where(worlds, wp.to_torch(streams), state["rng"])
    self.env.set_state(state)

  def _restore_unmasked(self, kept: dict[str, torch.Tensor], mask: torch.Tensor) -> torch.Tensor:
    state = self.env.get_state()
    for key, value in state.items():
      if isinstance(value, torch.Tensor):  # not the state's identity, which both share
        state[key] = torch.where(mask.view(-1, *[1] * (value.dim() - 1)), value, kept[key])
    return self.env.set_state(state)

  def _seed_np_random(self, seeds):
    if isinstance(seeds, int):
      self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seeds)
    elif isinstance(seeds, list) and None not in seeds:
      self._np_random, self._np_random_seed = np.random.default_rng(seeds), -1

  # ---- gymnasium's introspection -----------------------------------------------------------

  def render(self) -> tuple[np.ndarray, ...] | None:
    """One RGB frame (height, width, 3) per world where ``render_mode="rgb_array"``, else None."""
    return None if self.render_mode is None else tuple(_render_worlds(self))

  def close_extras(self, **kwargs) -> None:
    _close_renderer(self)

  def call(self, name: str, *args, **kwargs) -> tuple:
    """``name`` of this env (or else of the native one), called with the arguments if
    callable, once per world; a task parameter gives its value in each world, and
    ``render`` its tuple of frames."""
    if name in self.env.params:
      return tuple(self.env.params[name].tolist())
    value = getattr(self, name) if hasattr(self, name) else getattr(self.env, name)
    result = value(*args, **kwargs) if callable(value) else value
    return result if name == "render" else (result,) * self.num_envs

  def get_attr(self, name: str) -> tuple:
    """Per-world values of ``name``: a task parameter's value in each world, else the
    attribute shared by all worlds, once per world."""
    return self.call(name)

  def set_attr(self, name: str, values):
    """Writes a task parameter (``env.params``) through ``env.set_params``, checked, which
    the captured step reads from then on. As in Gymnasium, a list or tuple holds one value
    per world (a world's scalar covers its balls, or its (lo, hi)); anything else is one
    value for every world (a pair as an array: ``np.array([0.3, 0.9])``)."""
    check(name in self.env.params, "name", f"one of the task parameters {sorted(self.env.params)}", name)
    if isinstance(values, (list, tuple)):
      check(len(values) == self.num_envs, "values", f"one value, or a list of {self.num_envs} (one per world)", values)
      values = np.asarray(values)
      # A world's row: (N,) -> (N, 1) so that it broadcasts over the world's balls, never across worlds.
      values = values.reshape(values.shape + (1,) * (self.env.params[name].ndim - values.ndim))
    self.env.set_params(**{name: values})


class SingleWorldEnv(gymnasium.Env):
  """One world of a wdodge task as a plain Gymnasium Env with NumPy in and out.

  When an episode ends, the returned obs is its last one; call ``reset()`` next, as with
  any Gymnasium Env. Built by ``gymnasium.make``, episodes end at its TimeLimit, which the
  env never sees: info's ``hits`` and ``balls_spawned`` count the episode so far (at its last
  step too), and the ``episode_*`` entries are there only at the step of an end the env itself
  made (under gymnasium.make, a termination; RecordEpisodeStatistics counts TimeLimit's
  episodes). The env runs on past that limit, so a ball shot at the end of the last step
  (step 1,000 of DodgeBall-v0) is counted in ``balls_spawned`` and shown in the last obs, as
  it would be without a limit; it has not flown, so balls dodged are ``balls_spawned - hits -
  ball_spawned.sum()``. At a step that ends an episode ``ball_status`` (and Direction-v0's
  ``goal``) are the next episode's, which the native env began inside the step, and
  ``ball_spawned`` is all False.

  Unseeded, the first ``reset()`` draws the env's seed from entropy, as Gymnasium envs do.
  """

  # gymnasium.make reads the class's render_modes; each instance has its env's frame rate.
  metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

  def __init__(
    self, task: str = "DodgeBall-v0", device: str = "cpu", seed: int | None = None, render_mode: str | None = None,
    **config,
  ):  # fmt: skip
    check(render_mode in (None, "rgb_array"), "render_mode", "None or 'rgb_array'", render_mode)
    if "num_worlds" in config:
      raise ValueError("num_worlds: a gymnasium.make env is one world; gymnasium.make_vec(..., num_envs=N) steps N")
    self._spec = None
    self._seeded = seed is not None
    self.env = make(task, num_worlds=1, device=device, seed=0 if seed is None else seed, **config)
    _check_state_obs(self.env)
    self.render_mode = render_mode
    self.metadata = {"render_modes": ["rgb_array"], "render_fps": _env_fps(self.env)}
    self._renderer = None
    self.observation_space, self.action_space = spaces_of(self.env)

  @property
  def spec(self) -> gymnasium.envs.registration.EnvSpec | None:
    return self._spec

  @spec.setter
  def spec(self, value) -> None:
    # gymnasium.make sets the spec once the env is built, then ends episodes with its own
    # TimeLimit: the registered length, the caller's max_episode_steps, or none at -1. That
    # number never reaches the env, so the env's own limit is lifted: TimeLimit's rules alone.
    self._spec = value
    if value is not None:
      self.env.set_params(max_episode_steps=INT32_MAX)

  def reset(self, *, seed: int | None = None, options: dict | None = None):
    check_options(options, ())
    super().reset(seed=seed)
    if seed is None and not self._seeded:
      # Gymnasium's rule: an env never seeded draws its seed from entropy (np_random), so the
      # sub-envs of a SyncVectorEnv reset unseeded are not copies of one world.
      seed = int(self.np_random.integers(2**32))
    self._seeded = True
    return self.env.reset(seed=None if seed is None else int(seed))[0].cpu().numpy().copy(), {}

  def step(self, action):
    if np.shape(action) != (self.env.action_size,):  # never reshaped: a (2, 4) action is refused, not read as 8
      raise ValueError(f"action must have shape ({self.env.action_size},), got {np.shape(action)}")
    action = np.asarray(action, dtype=np.float32).reshape(1, -1)
    obs, reward, terminated, truncated, info = self.env.step(torch.from_numpy(action).to(self.env.device))
    ended = bool(info["done"][0])
    if ended:
      obs = info["final_obs"]
    # episode_* describe an episode that ended at this step: absent otherwise, as Gymnasium
    # envs give per-episode entries only at its end (and the obs returned is final_obs).
    kept = [
      k for k in info if k not in _NOT_PER_WORLD and k != "final_obs" and (ended or not k.startswith(_ENDED_PREFIXES))
    ]
    step_info = {k: info[k][0].cpu().numpy().copy() for k in kept}
    if ended:  # the native env began the next episode inside this step: count the ended one
      for count, total in self.env.episode_counts.items():
        step_info[count] = step_info[total].copy()
      for name in self.env.next_episode_events:  # events at the end of this step are the next episode's
        step_info[name] = np.zeros_like(step_info[name])
    return (
      obs[0].cpu().numpy().copy(),
      float(reward[0]),
      bool(terminated[0]),
      bool(truncated[0]),
      step_info,
    )

  def render(self) -> np.ndarray | None:
    return None if self.render_mode is None else _render_worlds(self)[0]

  def close(self) -> None:
    _close_renderer(self)


def _render_worlds(face: VectorEnv | SingleWorldEnv) -> list[np.ndarray]:
  """Every world's frame, through the one renderer ``face`` keeps until its close()."""
  if face._renderer is None:
    from wdodge.render import FrameRenderer  # noqa: PLC0415  (needs an OpenGL context)

    face._renderer = FrameRenderer(face.env.mjm)
  return face._renderer(face.env.state["qpos"].cpu().numpy())


def _close_renderer(face: VectorEnv | SingleWorldEnv) -> None:
  renderer, face._renderer = face._renderer, None
  if renderer is not None:
    renderer.close()
