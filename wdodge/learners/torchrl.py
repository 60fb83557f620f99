"""TorchRL over the batched envs: ``make_env("DodgeBall-v0", num_envs=4096, device="cuda")``
is TorchRL's own ``GymWrapper`` (``WdodgeWrapper``, a subclass) over ``wdodge.gym.VectorEnv``
under TorchRL's ``VecGymEnvTransform``; it passes ``torchrl.envs.utils.check_env_specs``,
and ``("next", "observation")`` is each step's last obs, the next episode's first obs being
the root ``observation`` of the next step. Needs ``pip install wdodge[torchrl]``."""

from wdodge.gym import VectorEnv
from wdodge.learners import bad_as_terminated, require

_gym = require("torchrl.envs.libs.gym", "torchrl")
_gym_like = require("torchrl.envs.gym_like", "torchrl")
_data = require("torchrl.data", "torchrl")

FINAL = "final"  # the sub-tensordict VecGymEnvTransform swaps in where an episode ended


class _InfoReader(_gym_like.BaseInfoDictReader):
  """Every per-world info entry as a key of the step, and ``final_obs`` as
  ``("final", "observation")``: one tensor write each, where TorchRL's own reader of
  vectorized envs loops over worlds and keys. Only the observation is swapped in where an
  episode ended: the step's info entries (``episode_*``, the fault flags) are already the
  ended episode's."""

  def __init__(self, vector: VectorEnv, observation_spec):
    info = {k: v for k, v in vector.env.info.items() if k not in ("done", "final_obs")}
    batch, device = (vector.num_envs,), vector.device
    spec = {k: _data.Unbounded(v.shape, dtype=v.dtype, device=device) for k, v in info.items()}
    self._info_spec = _data.Composite(spec, shape=batch, device=device)
    self._info_spec[FINAL] = _data.Composite(observation=observation_spec["observation"].clone(), shape=batch)

  @property
  def info_spec(self):
    return self._info_spec

  def __call__(self, info: dict, tensordict):
    for key, spec in self._info_spec.items():
      if key != FINAL:  # reset's info is empty: zeros, as TorchRL's reader fills them
        tensordict.set(key, info[key] if key in info else spec.zero())
    final_obs = info.get("final_obs")
    final_obs = self._info_spec[FINAL, "observation"].zero() if final_obs is None else final_obs
    tensordict.set((FINAL, "observation"), final_obs)
    return tensordict

  def reset(self):
    pass


class WdodgeWrapper(_gym.GymWrapper):
  """TorchRL's ``GymWrapper`` over a ``wdodge.gym.VectorEnv``, with its rewards shaped as the
  reward spec, (N, 1) (``RewardSum`` and the other reward transforms add per world), and a
  bad world (``bad_reset``: NaN physics, overflow, a non-finite action) ``("next",
  "terminated")`` rather than truncated, so that no TorchRL loss bootstraps from its all-zero
  last obs. Its flags (``bad_reset``, ``nan_physics``, ``overflow``, ``bad_action``) are keys of
  ``"next"``.

  Attributes:
    vector_env: the ``wdodge.gym.VectorEnv`` it steps: per-world ``set_attr`` and ``call``,
      and its native env as ``vector_env.env`` (``set_params``, ``get_state``).
  """

  @property
  def vector_env(self) -> VectorEnv:
    return self._env

  def auto_register_info_dict(self, ignore_private: bool = True, *, info_dict_reader=None):
    # GymWrapper registers TorchRL's reader of vectorized envs here: ours reads the same keys at once.
    return super().auto_register_info_dict(
      ignore_private, info_dict_reader=_InfoReader(self._env, self.observation_spec)
    )

  def read_obs(self, observations):
    # The VectorEnv's obs is the spec's already (float32, (N, obs_size), on the device): no encode.
    return {"observation": observations}

  def read_reward(self, reward):
    return reward.view(self.reward_spec.shape)

  def _output_transform(self, step_outputs):
    obs, reward, terminated, truncated, info = step_outputs
    terminated, truncated = bad_as_terminated(terminated, truncated, info)
    return obs, reward, terminated, truncated, terminated | truncated, info


def make_env(task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0, **config):
  """A TorchRL env of batch size (num_envs,) over all worlds of ``task``: a ``WdodgeWrapper``
  under TorchRL's ``VecGymEnvTransform`` (``env.vector_env`` reaches the VectorEnv)."""
  return WdodgeWrapper(VectorEnv(task, num_envs=num_envs, device=device, seed=seed, **config), device=device)
