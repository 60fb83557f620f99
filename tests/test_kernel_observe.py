"""Tests for kernels/observe.py: the dodge-ball observation and its visibility mask."""

import numpy as np
import warp as wp

from wdodge.kernels.dodgeball import observe
from wdodge.kernels.robot import make_layout

_DEVICE = "cpu"
_BALL_QPOSADR, _BALL_DOFADR = 15, 14
_NQ, _NV = 22, 20
_OBS_SIZE = 33


def _reference(qpos, qvel, radius):
  offset = qpos[:, 15:18] - qpos[:, 0:3]
  visible = np.linalg.norm(offset.astype(np.float64), axis=1) <= radius
  ball = np.concatenate([offset, qvel[:, 14:17]], axis=1) * visible[:, None]
  return np.concatenate([qpos[:, 2:15], qvel[:, 0:14], ball], axis=1), visible


def _ant():
  return make_layout(0, 0, 15, 14)


def _observe(qpos, qvel, radius, robot=None, ball=(_BALL_QPOSADR, _BALL_DOFADR), status=None):
  status = np.zeros((len(qpos), 1), np.int32) if status is None else status
  size = 27 + 6 * status.shape[1]
  obs = wp.array(np.full((len(qpos), size), np.nan, dtype=np.float32), dtype=float, device=_DEVICE)
  observe.observe_dodgeball(
    robot or _ant(), *ball, wp.array(radius, dtype=float, device=_DEVICE),
    wp.array(qpos, dtype=float, device=_DEVICE), wp.array(qvel, dtype=float, device=_DEVICE),
    wp.array(status, dtype=int, device=_DEVICE), obs,
  )  # fmt: skip
  return obs.numpy()


def test_observe_dodgeball_matches_reference():
  nworld = 40
  r = np.random.default_rng(0)
  qpos = r.uniform(-2.0, 2.0, (nworld, _NQ)).astype(np.float32)
  direction = r.normal(size=(nworld, 3))
  direction /= np.linalg.norm(direction, axis=1, keepdims=True)
  qpos[:, 15:18] = qpos[:, 0:3] + r.uniform(0.5, 10.0, (nworld, 1)) * direction
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  distance = np.linalg.norm((qpos[:, 15:18] - qpos[:, 0:3]).astype(np.float64), axis=1)

  radius = r.uniform(0.0, 12.0, nworld)
  radius[0:4] = np.inf
  radius[4:8] = 0.0
  radius[8:16] = distance[8:16] * (1.0 + 1e-4)  # just visible
  radius[16:24] = distance[16:24] * (1.0 - 1e-4)  # just hidden
  # A distance that float32 holds exactly: offset (3, 4, 12) is 13 away, so radius 13 sees it.
  qpos[24, 0:3] = [1.0, -2.0, 0.5]
  qpos[24, 15:18] = [4.0, 2.0, 12.5]
  radius[24] = 13.0
  radius = radius.astype(np.float32)

  obs = _observe(qpos, qvel, radius)
  expected, visible = _reference(qpos, qvel, radius)
  assert visible[:4].all() and visible[8:16].all() and visible[24] and not visible[4:8].any()
  assert not visible[16:24].any() and visible[25:].any() and not visible[25:].all()

  np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-6, err_msg="mismatch: obs")
  # The ant's state is copied bit for bit, and hidden balls are exact zeros.
  np.testing.assert_array_equal(obs[:, :27], expected[:, :27])
  np.testing.assert_array_equal(obs[~visible, 27:], 0.0)
  assert (obs[visible, 27:] != 0.0).all()
  np.testing.assert_array_equal(obs[24, 27:30], [3.0, 4.0, 12.0])


def test_observe_reads_only_its_inputs():
  """The angular velocity, the ball's quaternion and the torso's x, y stay out of the obs."""
  nworld = 9
  r = np.random.default_rng(1)
  qpos = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  radius = np.full(nworld, np.inf, dtype=np.float32)
  base = _observe(qpos, qvel, radius)
  qpos[:, 18:22] = np.nan
  qvel[:, 17:20] = np.nan
  qpos[:, 0:2] += 3.0
  qpos[:, 15:17] += 3.0
  np.testing.assert_allclose(_observe(qpos, qvel, radius), base, rtol=1e-5, atol=1e-5)


def test_observe_follows_the_robot_layout():
  """A robot placed after the ball in qpos and qvel (root at qpos 7, dof 6): the same obs as
  the ant first in the model, with every slot read through the layout."""
  nworld = 12
  r = np.random.default_rng(2)
  qpos = r.uniform(-2.0, 2.0, (nworld, _NQ)).astype(np.float32)
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  radius = r.uniform(0.0, 6.0, nworld).astype(np.float32)
  expected = _observe(qpos, qvel, radius)
  # Move the ball's 7 qpos and 6 dofs in front of the robot's.
  shifted_qpos = np.concatenate([qpos[:, 15:22], qpos[:, 0:15]], axis=1)
  shifted_qvel = np.concatenate([qvel[:, 14:20], qvel[:, 0:14]], axis=1)
  robot = _ant()
  robot.root_qposadr, robot.root_dofadr = 7, 6
  np.testing.assert_array_equal(_observe(shifted_qpos, shifted_qvel, radius, robot, ball=(0, 0)), expected)


def test_observe_several_balls_masked_per_ball():
  """Ball b's 6 entries at 27 + 6 b: each ball shown or zeroed by its own distance, and
  zeroed while it waits for its first shot."""
  nworld, num_balls = 30, 4
  r = np.random.default_rng(3)
  qpos = r.uniform(-2.0, 2.0, (nworld, 15 + 7 * num_balls)).astype(np.float32)
  qvel = r.normal(size=(nworld, 14 + 6 * num_balls)).astype(np.float32)
  radius = r.uniform(1.0, 6.0, nworld).astype(np.float32)
  radius[:3] = np.inf
  status = r.choice([0, 1, 2], (nworld, num_balls), p=[0.5, 0.3, 0.2]).astype(np.int32)
  obs = _observe(qpos, qvel, radius, status=status)
  np.testing.assert_array_equal(obs[:, :27], np.concatenate([qpos[:, 2:15], qvel[:, 0:14]], axis=1))
  shown = np.zeros((nworld, num_balls), bool)
  for b in range(num_balls):
    offset = qpos[:, 15 + 7 * b : 18 + 7 * b] - qpos[:, 0:3]
    shown[:, b] = (np.linalg.norm(offset.astype(np.float64), axis=1) <= radius) & (status[:, b] != 2)
    expected = np.concatenate([offset, qvel[:, 14 + 6 * b : 17 + 6 * b]], axis=1) * shown[:, b : b + 1]
    np.testing.assert_allclose(obs[:, 27 + 6 * b : 33 + 6 * b], expected, rtol=1e-6, atol=1e-6, err_msg=f"ball {b}")
  assert shown.any() and (~shown).any() and (shown.any(axis=1) & ~shown.all(axis=1)).any()
  assert (~shown[status == 2]).all()
