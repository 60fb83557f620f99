"""Gymnasium vector envs behind the wdodge batched-env API, to check the learner on
standard tasks (e.g. Pendulum-v1) without the simulator."""

import gymnasium as gym
import numpy as np
import torch


class GymWorlds:
  """num_worlds copies of a Gymnasium Box-action task, stepped synchronously on the CPU.

  Actions come in [-1, 1] and are rescaled to the task's bounds. Same-step autoreset:
  ended worlds return their next episode's first obs and info["final_obs"] holds the last.
  """

  def __init__(self, task: str, num_worlds: int, seed: int = 0):
    self.envs = gym.vector.SyncVectorEnv(
      [lambda: gym.make(task) for _ in range(num_worlds)],
      autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )
    space = self.envs.single_action_space
    self.low, self.high = space.low.astype(np.float32), space.high.astype(np.float32)
    self.num_worlds = num_worlds
    self.obs_size = self.envs.single_observation_space.shape[0]
    self.action_size = space.shape[0]
    self.device = torch.device("cpu")
    self.max_episode_steps = self.envs.envs[0].spec.max_episode_steps
    self.seed = seed
    self._returns = np.zeros(num_worlds, dtype=np.float32)
    self._lengths = np.zeros(num_worlds, dtype=np.int64)

  def reset(self, seed: int | None = None) -> torch.Tensor:
    obs, _ = self.envs.reset(seed=self.seed if seed is None else seed)
    self._returns[:] = 0.0
    self._lengths[:] = 0
    return torch.as_tensor(obs, dtype=torch.float32)

  def step(self, action: torch.Tensor):
    scaled = self.low + (action.numpy() + 1.0) * 0.5 * (self.high - self.low)
    obs, reward, terminated, truncated, info = self.envs.step(scaled)
    done = terminated | truncated
    self._returns += reward
    self._lengths += 1
    final_obs = obs.copy()
    for i in np.flatnonzero(done):
      final_obs[i] = info["final_obs"][i]
    out_info = {
      "final_obs": torch.as_tensor(final_obs, dtype=torch.float32),
      "episode_return": torch.as_tensor(self._returns.copy()),
      "episode_length": torch.as_tensor(self._lengths.copy()),
      "bad_reset": torch.zeros(self.num_worlds, dtype=torch.bool),
    }
    self._returns[done] = 0.0
    self._lengths[done] = 0
    return (
      torch.as_tensor(obs, dtype=torch.float32),
      torch.as_tensor(reward, dtype=torch.float32),
      torch.as_tensor(terminated),
      torch.as_tensor(truncated),
      out_info,
    )
