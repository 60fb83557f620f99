"""Stable-Baselines3 over the batched envs: ``SAC("MlpPolicy", SB3VecEnv("DodgeBall-v0",
num_envs=64))`` steps 64 worlds per call. Needs ``pip install wdodge[sb3]``."""

import numpy as np
import torch

from wdodge.envs import make
from wdodge.gym import as_action, spaces_of
from wdodge.learners import ended_metrics, require

_vec_env = require("stable_baselines3.common.vec_env", "sb3")


class SB3VecEnv(_vec_env.VecEnv):
  """All worlds of a wdodge task as a Stable-Baselines3 ``VecEnv``, NumPy in and out.

  Where a world's episode ended, its ``infos[i]`` holds ``terminal_observation`` (the last
  obs, which SB3's off-policy buffers bootstrap from), ``TimeLimit.truncated`` and
  ``episode`` (``r``, ``l``, and the task's episode metrics) for SB3's episode logs, as a
  ``Monitor`` gives it (``env_is_wrapped(Monitor)`` is True: ``evaluate_policy`` reads it).
  Actions (N, action_size) float32 are stepped as given: SB3 clips them to the space.

  Attributes:
    env: the native batched env.
  """

  def __init__(self, task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0, **config):
    self.env = make(task, num_worlds=num_envs, device=device, seed=seed, **config)
    super().__init__(num_envs, *spaces_of(self.env))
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
    return obs, reward, dones, self._infos(dones, truncated & ~terminated, info)

  def _infos(self, dones: np.ndarray, time_outs: torch.Tensor, info: dict) -> list[dict]:
    infos = [{} for _ in range(self.num_envs)]
    ended = np.flatnonzero(dones)
    if ended.size == 0:
      return infos
    index = torch.as_tensor(ended, device=self.env.device)
    final_obs = info["final_obs"][index].cpu().numpy()
    time_outs = time_outs[index].cpu().numpy()
    episode = {k: v.cpu().numpy() for k, v in ended_metrics(info, index).items()}
    for j, i in enumerate(ended):
      stats = {k: v[j].item() for k, v in episode.items()}
      infos[i] = {"terminal_observation": final_obs[j], "TimeLimit.truncated": bool(time_outs[j]),
                  "episode": {"r": stats.pop("return"), "l": stats.pop("length"), **stats}}  # fmt: skip
    return infos

  def close(self):
    pass

  def get_attr(self, attr_name: str, indices=None) -> list:
    worlds = list(self._get_indices(indices))
    if attr_name == "render_mode":  # frames come from wdodge.render, not through SB3
      return [None] * len(worlds)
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
    return [wrapper_class is monitor] * len(list(self._get_indices(indices)))
