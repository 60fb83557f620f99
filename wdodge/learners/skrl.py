"""skrl over the batched envs: ``SkrlEnv("DodgeBall-v0", num_envs=64)`` is an skrl env
wrapper with torch in and out (no NumPy round trip); ``with_final_obs(SAC)`` is an skrl
agent class whose transitions bootstrap from the episode's last obs where it ended.
Needs ``pip install wdodge[skrl]``."""

import torch

from wdodge.gym import VectorEnv, spaces_of
from wdodge.learners import FAULT_FLAGS, bad_as_terminated, ended_metrics, require

_base = require("skrl.envs.wrappers.torch.base", "skrl")


class SkrlEnv(_base.Wrapper):
  """All worlds of a wdodge task as an skrl env (``skrl.envs.wrappers.torch.base.Wrapper``).

  ``step`` returns obs (N, obs_size), reward, terminated and truncated (N, 1), and the
  Gymnasium face's per-world info (``final_obs``, ``_final_obs``, ``episode_*``, the fault
  flags ``bad_reset``...), all copies, with ``info["episode"]``: each episode metric's mean
  over the worlds that ended (``Episode / return``, ``Episode / hits``...; ``{}`` when none
  did), which skrl's trainers log. A bad world (``bad_reset``) is terminated rather than
  truncated: its last obs is all zeros, and no skrl agent bootstraps from it.
  skrl's trainers step on from the returned obs, so an agent that ignores
  ``final_obs`` stores the next episode's first obs as a truncated transition's next
  obs: wrap its class in ``with_final_obs``.

  Attributes:
    env: the native batched env.
  """

  def __init__(self, task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0, **config):
    self.vector = VectorEnv(task, num_envs=num_envs, device=device, seed=seed, **config)
    self.env = self.vector.env
    super().__init__(self.vector)
    self._single_spaces = spaces_of(self.env)
    self._obs = None

  @property
  def observation_space(self):
    return self._single_spaces[0]

  @property
  def action_space(self):
    return self._single_spaces[1]

  def reset(self) -> tuple[torch.Tensor, dict]:
    """Resets every world the first time; later calls return the current obs (the worlds
    reset themselves), as skrl's wrappers of vectorized envs do."""
    if self._obs is None:
      self._obs, _ = self.vector.reset()
    return self._obs, {}

  def step(self, actions: torch.Tensor):
    obs, reward, terminated, truncated, info = self.vector.step(actions)
    self._obs = obs
    terminated, truncated = bad_as_terminated(terminated, truncated, info)
    info["episode"] = {f"Episode / {k}": v.float().mean() for k, v in _ended(info).items()}
    return obs, reward.view(-1, 1), terminated.view(-1, 1), truncated.view(-1, 1), info

  def state(self) -> None:
    return None

  def render(self, *args, **kwargs):
    return self.vector.render()

  def close(self):
    self.vector.close()


def _ended(info: dict) -> dict:
  """The VectorEnv's episode entries and fault flags at the worlds that ended."""
  ended = info["_final_obs"]
  if not bool(ended.any()):
    return {}
  return {**ended_metrics(info, ended), **{flag: info[flag][ended] for flag in FAULT_FLAGS}}


def with_final_obs(agent_class: type) -> type:
  """A subclass of the skrl agent ``agent_class`` that records, where an episode ended,
  ``info["final_obs"]`` as the transition's next obs rather than the next episode's first."""

  def record_transition(self, *, next_observations, infos, **kwargs):
    if "final_obs" in infos:
      ended = infos["_final_obs"].view(-1, 1)
      next_observations = torch.where(ended, infos["final_obs"], next_observations)
    agent_class.record_transition(self, next_observations=next_observations, infos=infos, **kwargs)

  namespace = {"record_transition": record_transition, "__doc__": agent_class.__doc__}
  return type(agent_class.__name__, (agent_class,), namespace)
