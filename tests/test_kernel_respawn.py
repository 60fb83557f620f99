"""Tests for kernels/respawn.py against a NumPy reference of the ball's spawn."""

import numpy as np
import pytest
import warp as wp

from wdodge.kernels import rng
from wdodge.kernels.dodgeball import respawn

_DEVICE = "cpu"
_TOL = 1e-5
_SENTINEL = -12345
# The dodge-ball layout: torso free joint, 8 hinges, ball free joint; ant 14 dofs, ball 6.
_TORSO_QPOSADR, _BALL_QPOSADR, _BALL_DOFADR = 0, 15, 14
_NQ, _NV = 22, 20
_BALL_POS, _BALL_QUAT = slice(15, 18), slice(18, 22)
_BALL_LINVEL, _BALL_ANGVEL = slice(14, 17), slice(17, 20)


def _assert_eq(a, b, name, tol=_TOL):
  np.testing.assert_allclose(a, b, atol=tol, rtol=tol, err_msg=f"mismatch: {name}")


def _state(nworld: int, seed: int, all_due: bool = False) -> dict:
  """Random inputs; the ball's qpos and qvel slots are NaN, as the kernel must only write them."""
  r = np.random.default_rng(seed)
  qpos = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  qpos[:, 0:2] = r.uniform(-5.0, 5.0, (nworld, 2))
  qpos[:, 2] = r.uniform(0.2, 1.0, nworld)
  qpos[:, 15:22] = np.nan
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  qvel[:, 14:20] = np.nan
  period = r.choice([1, 2, 3, 5, 100], nworld).astype(np.int32)
  step = r.integers(0, 12, nworld).astype(np.int32)
  step[r.random(nworld) < 0.25] = 0
  if all_due:
    period[:] = 1
  lo = r.uniform(0.2, 0.6, nworld)
  height = np.stack([lo, lo + r.uniform(0.0, 1.5, nworld)], axis=1).astype(np.float32)
  height[:3, 1] = height[:3, 0]  # an empty range: the height is exactly lo
  balls_spawned = r.integers(1, 10, nworld).astype(np.int32)
  balls_spawned[step == 0] = _SENTINEL  # restarts at 1, never counts on from the old value
  return {
    "respawn_period": period,
    "spawn_distance": r.uniform(2.0, 6.0, nworld).astype(np.float32),
    "spawn_height": height,
    "ball_speed": r.uniform(0.5, 8.0, nworld).astype(np.float32),
    "step_count": step,
    "qpos": qpos,
    "qvel": qvel,
    "ball_hit": np.full(nworld, _SENTINEL, dtype=np.int32),
    "balls_spawned": balls_spawned,
    "hits": r.integers(0, 5, nworld).astype(np.int32),
  }


def _run(state: dict, states: wp.array) -> dict:
  """Runs respawn_ball on copies of ``state``, advancing ``states`` (the worlds' rng)."""
  arrays = {
    name: wp.array(value, dtype=wp.vec2 if name == "spawn_height" else wp.dtype_from_numpy(value.dtype), device=_DEVICE)
    for name, value in state.items()
  }
  respawn.respawn_ball(
    _TORSO_QPOSADR, _BALL_QPOSADR, _BALL_DOFADR,
    arrays["respawn_period"], arrays["spawn_distance"], arrays["spawn_height"], arrays["ball_speed"],
    arrays["step_count"], states, arrays["qpos"], arrays["qvel"],
    arrays["ball_hit"], arrays["balls_spawned"], arrays["hits"],
  )  # fmt: skip
  return {name: array.numpy() for name, array in arrays.items()}


def _seeded(seed: int, nworld: int) -> wp.array:
  states = wp.zeros(nworld, dtype=wp.uint32, device=_DEVICE)
  rng.seed_worlds(states, seed)
  return states


def _reference(state: dict, ref_rng) -> dict:
  """NumPy respawn, replaying the kernel's two draws (bearing, height) per due world."""
  out = {name: value.copy() for name, value in state.items()}
  due = state["step_count"] % state["respawn_period"] == 0
  bearing = ref_rng.randf(due) * np.float32(2.0) * np.float32(np.pi)
  lo, hi = state["spawn_height"][:, 0], state["spawn_height"][:, 1]
  height = lo + ref_rng.randf(due) * (hi - lo)

  torso = state["qpos"][:, 0:3].astype(np.float64)
  r = state["spawn_distance"]
  ball = np.stack([torso[:, 0] + r * np.cos(bearing), torso[:, 1] + r * np.sin(bearing), height], axis=1)
  aim = torso - ball
  velocity = state["ball_speed"][:, None] * aim / np.linalg.norm(aim, axis=1, keepdims=True)

  out["qpos"][due, _BALL_POS] = ball[due]
  out["qpos"][due, _BALL_QUAT] = [1.0, 0.0, 0.0, 0.0]
  out["qvel"][due, _BALL_LINVEL] = velocity[due]
  out["qvel"][due, _BALL_ANGVEL] = 0.0
  out["ball_hit"][due] = 0
  new_episode = due & (state["step_count"] == 0)
  out["balls_spawned"][due] += 1
  out["balls_spawned"][new_episode] = 1
  out["hits"][new_episode] = 0
  return out


def test_respawn_ball_matches_reference(warp_rng):
  nworld, seed = 48, 7
  state = _state(nworld, seed=1)
  due = state["step_count"] % state["respawn_period"] == 0
  assert due.any() and not due.all() and (due & (state["step_count"] > 0)).any()

  states = _seeded(seed, nworld)
  out = _run(state, states)
  ref_rng = warp_rng.seeded(seed, nworld)
  ref = _reference(state, ref_rng)

  for name in ("qpos", "qvel"):
    assert np.isfinite(out[name][due]).all(), f"{name} not written in a due world"
    # Worlds not due keep every value, NaN ball slots included; due worlds keep the ant's.
    np.testing.assert_array_equal(out[name][~due], state[name][~due], err_msg=f"{name} changed in a world not due")
  np.testing.assert_array_equal(out["qpos"][:, :15], state["qpos"][:, :15], err_msg="ant qpos changed")
  np.testing.assert_array_equal(out["qvel"][:, :14], state["qvel"][:, :14], err_msg="ant qvel changed")
  _assert_eq(out["qpos"][due], ref["qpos"][due], "qpos")
  _assert_eq(out["qvel"][due], ref["qvel"][due], "qvel")
  np.testing.assert_array_equal(out["qpos"][due, _BALL_QUAT], np.tile([1.0, 0.0, 0.0, 0.0], (due.sum(), 1)))
  np.testing.assert_array_equal(out["qvel"][due, _BALL_ANGVEL], 0.0)
  for name in ("ball_hit", "balls_spawned", "hits"):
    np.testing.assert_array_equal(out[name], ref[name], err_msg=f"mismatch: {name}")
  # Two draws per due world, none elsewhere.
  np.testing.assert_array_equal(states.numpy(), ref_rng.state)


def test_respawn_geometry():
  """The spawn's invariants, independent of the random stream."""
  nworld = 64
  state = _state(nworld, seed=2, all_due=True)
  out = _run(state, _seeded(11, nworld))

  torso = state["qpos"][:, 0:3].astype(np.float64)
  ball = out["qpos"][:, _BALL_POS].astype(np.float64)
  velocity = out["qvel"][:, _BALL_LINVEL].astype(np.float64)
  _assert_eq(np.linalg.norm(ball[:, :2] - torso[:, :2], axis=1), state["spawn_distance"], "horizontal distance")
  lo, hi = state["spawn_height"][:, 0], state["spawn_height"][:, 1]
  assert ((ball[:, 2] >= lo) & (ball[:, 2] <= hi)).all(), "height outside spawn_height"
  np.testing.assert_array_equal(ball[:3, 2], lo[:3], err_msg="height of an empty range")
  speed = np.linalg.norm(velocity, axis=1)
  _assert_eq(speed, state["ball_speed"], "speed")
  aim = torso - ball
  _assert_eq(velocity / speed[:, None], aim / np.linalg.norm(aim, axis=1, keepdims=True), "direction")


def test_counters():
  nworld = 12
  state = _state(nworld, seed=3)
  state["respawn_period"][:] = 4
  state["step_count"][:] = [0, 4, 8, 1, 2, 3, 0, 12, 5, 0, 7, 400]
  state["balls_spawned"][:] = [_SENTINEL, 2, 3, 1, 1, 1, _SENTINEL, 4, 2, _SENTINEL, 2, 100]
  state["hits"][:] = [3, 2, 1, 1, 1, 1, 9, 4, 2, 5, 2, 50]
  state["ball_hit"][:] = [1, 1, 0, 1, 0, 1, 1, 0, 1, 1, 0, 1]
  out = _run(state, _seeded(0, nworld))
  np.testing.assert_array_equal(out["ball_hit"], [0, 0, 0, 1, 0, 1, 0, 0, 1, 0, 0, 0])
  np.testing.assert_array_equal(out["balls_spawned"], [1, 3, 4, 1, 1, 1, 1, 5, 2, 1, 2, 101])
  np.testing.assert_array_equal(out["hits"], [0, 2, 1, 1, 1, 1, 0, 4, 2, 0, 2, 50])


def test_bearings_and_heights_uniform():
  nworld, nbin = 4096, 16
  state = _state(nworld, seed=4, all_due=True)
  state["spawn_height"][:] = [0.3, 0.9]
  out = _run(state, _seeded(5, nworld))

  offset = out["qpos"][:, 15:17].astype(np.float64) - state["qpos"][:, 0:2]
  bearing = np.arctan2(offset[:, 1], offset[:, 0])
  # The standard error of each mean is sqrt(0.5 / 4096) ~ 0.011.
  assert abs(np.cos(bearing).mean()) < 0.05 and abs(np.sin(bearing).mean()) < 0.05
  expected = nworld / nbin
  counts, _ = np.histogram(bearing, bins=nbin, range=(-np.pi, np.pi))
  chi2 = ((counts - expected) ** 2 / expected).sum()
  assert chi2 < 50.0, f"bearing histogram {counts}, chi2 {chi2:.1f} (15 dof)"
  counts, _ = np.histogram(out["qpos"][:, 17], bins=nbin, range=(0.3, 0.9))
  chi2 = ((counts - expected) ** 2 / expected).sum()
  assert counts.sum() == nworld and chi2 < 50.0, f"height histogram {counts}, chi2 {chi2:.1f} (15 dof)"


@pytest.mark.parametrize("nworld", [7, 33])
def test_seed_reproduces(nworld):
  state = _state(nworld, seed=5, all_due=True)
  first = _run(state, _seeded(21, nworld))
  second = _run(state, _seeded(21, nworld))
  other = _run(state, _seeded(22, nworld))
  for name in first:
    np.testing.assert_array_equal(first[name], second[name], err_msg=f"{name} differs under the same seed")
  assert (first["qpos"][:, _BALL_POS] != other["qpos"][:, _BALL_POS]).any(axis=1).all()

  # A second respawn from the advanced streams draws new balls.
  states = _seeded(21, nworld)
  _run(state, states)
  again = _run(state, states)
  assert (again["qpos"][:, _BALL_POS] != first["qpos"][:, _BALL_POS]).any(axis=1).all()
