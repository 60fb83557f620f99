"""Shared test setup: quiet Warp, and a NumPy copy of Warp's random streams."""

import numpy as np
import pytest
import warp as wp

# Warp 1.19 replaced ``config.quiet`` with ``config.log_level``: keep the init and module-load lines out.
wp.config.log_level = wp.LOG_WARNING


class WarpRng:
  """NumPy copy of Warp's per-thread RNG (warp/native/rand.h): one uint32 PCG state per world.

  ``randf(mask)`` advances the states where ``mask`` is set (all if None), as a kernel that
  draws only in some worlds does, and returns the float32 draws (stale where not drawn).
  """

  def __init__(self, state):
    self.state = np.array(state, dtype=np.uint32).reshape(-1)

  @staticmethod
  def pcg(state):
    state = np.atleast_1d(np.asarray(state, dtype=np.uint32))
    b = state * np.uint32(747796405) + np.uint32(2891336453)
    c = ((b >> ((b >> np.uint32(28)) + np.uint32(4))) ^ b) * np.uint32(277803737)
    return (c >> np.uint32(22)) ^ c

  @classmethod
  def seeded(cls, seed: int, nworld: int) -> "WarpRng":
    """wp.rand_init(seed, worldid) for every world."""
    offset = cls.pcg(np.arange(nworld, dtype=np.int64).astype(np.uint32))
    return cls(cls.pcg(np.array(seed, dtype=np.int64).astype(np.uint32) + offset))

  def randf(self, mask=None) -> np.ndarray:
    if mask is None:
      mask = np.ones(self.state.shape, dtype=bool)
    self.state = np.where(mask, self.pcg(self.state), self.state)
    return (self.state >> np.uint32(8)).astype(np.float32) * np.float32(1.0 / 16777216.0)


@pytest.fixture
def warp_rng():
  """The WarpRng class, for references that replay a kernel's draws."""
  return WarpRng


@pytest.fixture
def robot_layout():
  """Factory of kernels.robot.RobotLayout values: make_layout with the ant's (first in the
  model, 15 qpos, 14 dofs) as defaults."""
  from wdodge.kernels.robot import make_layout  # noqa: PLC0415  (conftest imports no wdodge at collection)

  return lambda root_qposadr=0, root_dofadr=0, nq=15, nv=14, noise_root=True: make_layout(
    root_qposadr, root_dofadr, nq, nv, noise_root
  )
