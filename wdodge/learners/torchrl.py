"""TorchRL over the batched envs: ``make_env("DodgeBall-v0", num_envs=4096, device="cuda")``
is TorchRL's own ``GymWrapper`` over ``wdodge.gym.VectorEnv``; it passes
``torchrl.envs.utils.check_env_specs``, and ``("next", "observation")`` is each step's last
obs, the next episode's first obs being the root ``observation`` of the next step.
Needs ``pip install wdodge[torchrl]``."""

from wdodge.gym import VectorEnv
from wdodge.learners import require

_gym = require("torchrl.envs.libs.gym", "torchrl")


def make_env(task: str = "DodgeBall-v0", num_envs: int = 1, device: str = "cpu", seed: int = 0, **config):
  """A TorchRL env of batch size (num_envs,) over all worlds of ``task``."""
  return _gym.GymWrapper(VectorEnv(task, num_envs=num_envs, device=device, seed=seed, **config), device=device)
