"""wdodge as the simulation backend of other learners: one small module per library.

Each module imports its library when it is imported itself, never from ``import wdodge``;
the library is an optional extra (``pip install wdodge[rsl_rl]``, ``[sb3]``, ``[torchrl]``,
``[skrl]``, or ``[learners]`` for all of them):

- ``wdodge.learners.rsl_rl.RslRlVecEnv``: an ``rsl_rl.env.VecEnv``.
- ``wdodge.learners.sb3.SB3VecEnv``: a Stable-Baselines3 ``VecEnv`` stepping all worlds at once.
- ``wdodge.learners.torchrl.make_env``: TorchRL's ``GymWrapper`` over ``wdodge.gym.VectorEnv``.
- ``wdodge.learners.skrl.SkrlEnv``: an skrl env wrapper with torch in and out, and
  ``with_final_obs`` for agents that would bootstrap truncations from the next episode.

Every adapter returns tensors or arrays the caller owns, and actions reach the native
env's checks unchanged, so bad ones get its errors.
"""

import importlib

from wdodge.envs.base import FAULTS, warp_log

# Per-world info flags of a world reset as bad: their union, then why (NaN physics, overflow, action).
FAULT_FLAGS = ("bad_reset", *FAULTS)


def bad_as_terminated(terminated, truncated, info: dict):
  """(terminated, truncated) with a bad world's end a termination, never a time-out: its last obs
  is all zeros, so a library that bootstraps time-outs must not bootstrap from it."""
  bad = info["bad_reset"]
  return terminated | bad, truncated & ~bad


def require(module: str, extra: str):
  """Imports ``module``, or raises an ImportError that names the extra which installs it.
  Warp's init lines stay silent: skrl inits Warp at import."""
  try:
    with warp_log(verbose=False):
      return importlib.import_module(module)
  except ImportError as error:
    raise ImportError(f"{module} is not installed: pip install 'wdodge[{extra}]'") from error


def ended_metrics(info: dict, ended) -> dict:
  """The ``episode_*`` values of the worlds whose episode ended, 1-D each, keyed by name
  less the prefix: ``{"return": ..., "length": ..., "hits": ...}``."""
  return {k.removeprefix("episode_"): v[ended] for k, v in info.items() if k.startswith("episode_")}
