"""Stable-Baselines3 over the batched envs: ``SAC("MlpPolicy", SB3VecEnv("DodgeBall-v0",
num_envs=64))`` steps 64 worlds per call. Needs ``pip install wdodge[sb3]``."""

import sys

import numpy as np
import torch

from wdodge.checks import check
from wdodge.envs import make
from wdodge.gym import _close_renderer, _env_fps, _render_worlds, as_action, spaces_of
from wdodge.learners import FAULT_FLAGS, ended_metrics, require

_vec_env = require("stable_baselines3.common.vec_env", "sb3")


class SB3VecEnv(_vec_env.VecEnv):
  """All worlds of a wdodge task as a Stable-Baselines3 ``VecEnv``, NumPy in and out.

  Where a world's episode ended, its ``infos[i]`` holds ``terminal_observation`` (the last
  obs, which SB3's off-policy buffers bootstrap from), ``TimeLimit.truncated``,
  ``episode`` (``r``, ``l``, and the task's episode metrics) for SB3's episode logs, as a
  ``Monitor`` gives it (``env_is_wrapped(Monitor)`` is True: ``evaluate_policy`` reads it),
  and the fault flags of ``FAULT_FLAGS`` (``bad_reset``...). A bad world's end is not a
  ``TimeLimit.truncated``: its terminal obs is all zeros, and SB3 bootstraps from none.
  Actions (N, action_size) float32 are stepped as given: SB3 clips them to the space.
  With ``render_mode="rgb_array"``, ``get_images()`` gives one frame per world (SB3's
  ``render()`` tiles them; ``VecVideoRecorder`` records them).

  Attributes:
    env: the native batched env.
  """

  def __init__(self, task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0,
               render_mode: str | None = None, **config):  # fmt: skip
    check(render_mode in (None, "rgb_array"), "render_mode", "None or 'rgb_array'", render_mode)
    self.env = make(task, num_worlds=num_envs, device=device, seed=seed, **config)
    self._render_mode, self._renderer = render_mode, None
    super().__init__(num_envs, *spaces_of(self.env))
    self.metadata["render_fps"] = _env_fps(self.env)  # VecVideoRecorder's frame rate
    self._actions = None

  def reset(self) -> np.ndarray:
    seed = self._seeds[0] if self._seeds and self._seeds[0] is not None else None
    obs = self.env.reset(seed=seed).cpu().numpy().copy()
    self._reset_seeds()
    self._reset_options()
    return obs

  def step_async(self, actions: np.ndarray):
    self._actions = actions

  def step_wait(self):
    obs, reward, terminated, truncated, info = self.env.step(as_action(self._actions, self.env.device))
    obs, reward = obs.cpu().numpy().copy(), reward.cpu().numpy().copy()
    dones = (terminated | truncated).cpu().numpy()
    return obs, reward, dones, self._infos(dones, truncated & ~info["bad_reset"], info)

  def _infos(self, dones: np.ndarray, time_outs: torch.Tensor, info: dict) -> list[dict]:
    infos = [{} for _ in range(self.num_envs)]
    ended = np.flatnonzero(dones)
    if ended.size == 0:
      return infos
    index = torch.as_tensor(ended, device=self.env.device)
    final_obs = info["final_obs"][index].cpu().numpy()
    time_outs = time_outs[index].cpu().numpy()
    episode = {k: v.cpu().numpy() for k, v in ended_metrics(info, index).items()}
    faults = {flag: info[flag][index].cpu().numpy() for flag in FAULT_FLAGS}
    for j, i in enumerate(ended):
      stats = {k: v[j].item() for k, v in episode.items()}
      infos[i] = {"terminal_observation": final_obs[j], "TimeLimit.truncated": bool(time_outs[j]),
                  "episode": {"r": stats.pop("return"), "l": stats.pop("length"), **stats},
                  **{flag: bool(v[j]) for flag, v in faults.items()}}  # fmt: skip
    return infos

  def get_images(self) -> list[np.ndarray | None]:
    """One RGB frame (height, width, 3) per world with ``render_mode="rgb_array"``, else Nones."""
    return _render_worlds(self) if self._render_mode == "rgb_array" else [None] * self.num_envs

  def close(self):
    _close_renderer(self)

  def get_attr(self, attr_name: str, indices=None) -> list:
    worlds = list(self._get_indices(indices))
    if attr_name == "render_mode":
      return [self._render_mode] * len(worlds)
    if attr_name in self.env.params:
      return [self.env.params[attr_name][i].tolist() for i in worlds]
    return [getattr(self.env, attr_name)] * len(worlds)

  def set_attr(self, attr_name: str, value, indices=None):
    """Writes a task parameter (``env.params``) in the worlds ``indices``, checked by
    ``env.set_params``: one value for each of them, as in SB3."""
    if attr_name not in self.env.params:
      raise ValueError(f"attr_name must be one of the task parameters {sorted(self.env.params)}, got {attr_name!r}")
    worlds = torch.as_tensor(list(self._get_indices(indices)), device=self.env.device)
    self.env.set_params(worlds, **{attr_name: value})

  def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
    """Calls the native env's method once (it acts on every world); one result per index."""
    result = getattr(self.env, method_name)(*method_args, **method_kwargs)
    return [result] * len(list(self._get_indices(indices)))

  def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
    # Every ended world's info carries Monitor's "episode" entry of the env's own reward: SB3's
    # evaluate_policy asks for a Monitor to read it, rather than sum rewards a VecNormalize scaled.
    monitor = require("stable_baselines3.common.monitor", "sb3").Monitor
    wrapped = wrapper_class is monitor and not _asked_by_vec_monitor()
    return [wrapped] * len(list(self._get_indices(indices)))


def _asked_by_vec_monitor() -> bool:
  """Whether a VecMonitor's constructor asks (through any wrappers between).

  Stable-Baselines3 asks ``env_is_wrapped(Monitor)`` in two places, with the same arguments,
  wanting opposite answers. ``evaluate_policy`` asks only where no VecMonitor wraps the env
  (``is_vecenv_wrapped(env, VecMonitor) or env.env_is_wrapped(Monitor)[0]``); on True it reads
  the returns from ``info["episode"]`` instead of summing the rewards a VecNormalize may have
  scaled, on False it warns. ``VecMonitor.__init__`` asks before it links itself to its
  ``venv``, only to warn that its ``episode`` entries (r, l, t; the task's metrics dropped)
  replace Monitor's, which here hold the same returns and lengths. Neither the call, the env's
  state nor the wrapper chain tells the two apart, so the asking frame does: the first above
  the ``env_is_wrapped`` ones. Should a later SB3 ask from elsewhere, it is not found: the
  warning comes back and evaluate_policy's answer is unchanged."""
  frame = sys._getframe(2)
  while frame is not None and frame.f_code.co_name == "env_is_wrapped":
    frame = frame.f_back
  asker = frame.f_locals.get("self") if frame is not None else None
  return frame is not None and frame.f_code.co_name == "__init__" and isinstance(asker, _vec_env.VecMonitor)
