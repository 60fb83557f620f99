"""Tests for kernels/direction/: goal sampling, progress reward, observation."""

import numpy as np
import warp as wp
from references import up_z

from wdodge.kernels import episode, rng
from wdodge.kernels.direction import goals, observe
from wdodge.kernels.direction import reward as reward_kernels

_DEVICE = "cpu"
_NQ, _NV, _NU = 15, 14, 8  # the ant alone


def _f(x) -> wp.array:
  return wp.array(x, dtype=float, device=_DEVICE)


def _i(x) -> wp.array:
  return wp.array(x, dtype=int, device=_DEVICE)


def _v(x) -> wp.array:
  return wp.array(x, dtype=wp.vec2, device=_DEVICE)


def _seeded(seed: int, nworld: int) -> wp.array:
  states = wp.zeros(nworld, dtype=wp.uint32, device=_DEVICE)
  rng.seed_worlds(states, seed)
  return states


def _sample(period, step, states, goal0):
  goal = _v(goal0)
  goals.sample_goals(_i(period), _i(step), states, goal)
  return goal.numpy()


def test_sample_goals_matches_reference(warp_rng):
  nworld, seed = 50, 4
  r = np.random.default_rng(0)
  period = r.choice([1, 2, 4, 7, 1000], nworld).astype(np.int32)
  step = r.integers(0, 30, nworld).astype(np.int32)
  step[:5] = 0
  due = step % period == 0
  assert due.any() and not due.all()
  # Due worlds start NaN (they must be written), the others hold old goals (they must stay).
  goal0 = r.normal(size=(nworld, 2)).astype(np.float32)
  goal0[due] = np.nan

  states = _seeded(seed, nworld)
  goal = _sample(period, step, states, goal0)

  ref_rng = warp_rng.seeded(seed, nworld)
  angle = ref_rng.randf(due) * np.float32(2.0) * np.float32(np.pi)
  expected = np.where(due[:, None], np.stack([np.cos(angle), np.sin(angle)], axis=1), goal0)
  np.testing.assert_array_equal(goal[~due], goal0[~due], err_msg="goal changed in a world not due")
  np.testing.assert_allclose(goal, expected, rtol=1e-5, atol=1e-5, err_msg="mismatch: goal")
  np.testing.assert_allclose(np.linalg.norm(goal[due], axis=1), 1.0, rtol=1e-6)
  np.testing.assert_array_equal(states.numpy(), ref_rng.state, err_msg="one draw per due world, none elsewhere")


def test_sample_goals_uniform_and_reproducible():
  nworld, nbin = 4096, 16
  period = np.ones(nworld, dtype=np.int32)
  step = np.zeros(nworld, dtype=np.int32)
  goal0 = np.full((nworld, 2), np.nan, dtype=np.float32)
  goal = _sample(period, step, _seeded(9, nworld), goal0)
  angle = np.arctan2(goal[:, 1], goal[:, 0])
  assert abs(goal[:, 0].mean()) < 0.05 and abs(goal[:, 1].mean()) < 0.05
  counts, _ = np.histogram(angle, bins=nbin, range=(-np.pi, np.pi))
  expected = nworld / nbin
  chi2 = ((counts - expected) ** 2 / expected).sum()
  assert chi2 < 50.0, f"goal angle histogram {counts}, chi2 {chi2:.1f} (15 dof)"

  np.testing.assert_array_equal(_sample(period, step, _seeded(9, nworld), goal0), goal)
  assert (_sample(period, step, _seeded(10, nworld), goal0) != goal).any(axis=1).all()


def _health_rule(z_range: np.ndarray, min_up: np.ndarray):
  rule = episode.EpisodeRule()
  nworld = len(min_up)
  rule.max_episode_steps = _i(np.full(nworld, 1000, np.int32))
  rule.healthy_z_range = _v(z_range)
  rule.healthy_min_up = _f(min_up)
  rule.terminate_when_unhealthy = wp.array(np.ones(nworld, bool), dtype=wp.bool, device=_DEVICE)
  return rule


def _random_robot(r: np.random.Generator, nworld: int):
  """qpos with torso heights about Ant-v5's healthy range and unit quaternions of every tilt, a
  health rule's z range and min_up, and controls."""
  qpos = r.uniform(-3.0, 3.0, (nworld, _NQ)).astype(np.float32)
  qpos[:, 2] = r.uniform(0.0, 1.2, nworld)
  quat = r.normal(size=(nworld, 4))
  qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
  z_range = np.tile(np.float32([0.2, 1.0]), (nworld, 1))
  min_up = r.choice([-1.0, 0.0, 0.5], nworld).astype(np.float32)
  return qpos, z_range, min_up, r.uniform(-1.0, 1.0, (nworld, _NU)).astype(np.float32)


def test_direction_reward_matches_reference(robot_layout):
  nworld = 64
  r = np.random.default_rng(1)
  qpos, z_range, min_up, ctrl = _random_robot(r, nworld)
  torso_xy = (qpos[:, 0:2] - r.normal(scale=0.05, size=(nworld, 2))).astype(np.float32)
  angle = r.uniform(0.0, 2.0 * np.pi, nworld)
  goal = np.stack([np.cos(angle), np.sin(angle)], axis=1).astype(np.float32)
  dt = r.choice([0.01, 0.05, 0.1], nworld).astype(np.float32)
  progress_weight = r.uniform(0.5, 2.0, nworld).astype(np.float32)
  healthy_reward = r.choice([0.0, 1.0], nworld).astype(np.float32)
  ctrl_cost_weight = r.choice([0.0, 0.5], nworld).astype(np.float32)

  reward = wp.array(np.full(nworld, np.nan, dtype=np.float32), dtype=float, device=_DEVICE)
  reward_kernels.direction_reward(
    robot_layout(), _NU, _f(dt), _f(progress_weight), _f(healthy_reward), _f(ctrl_cost_weight),
    _health_rule(z_range, min_up), _f(qpos), _f(ctrl), _v(torso_xy), _v(goal), reward,
  )  # fmt: skip

  up = up_z(qpos[:, 3:7].astype(np.float64))
  healthy = (qpos[:, 2] >= z_range[:, 0]) & (qpos[:, 2] <= z_range[:, 1]) & (up >= min_up)
  assert (healthy & (healthy_reward > 0)).sum() >= 5 and (~healthy & (healthy_reward > 0)).sum() >= 5
  moved = qpos[:, 0:2].astype(np.float64) - torso_xy
  ctrl_sq = (ctrl.astype(np.float64) ** 2).sum(axis=1)
  expected = progress_weight * (moved * goal).sum(axis=1) / dt + healthy * healthy_reward - ctrl_cost_weight * ctrl_sq
  np.testing.assert_allclose(reward.numpy(), expected, rtol=1e-4, atol=1e-4, err_msg="mismatch: reward")


def test_observe_direction_matches_reference(robot_layout):
  nworld = 13
  r = np.random.default_rng(2)
  qpos = r.normal(size=(nworld, _NQ)).astype(np.float32)
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  goal = r.normal(size=(nworld, 2)).astype(np.float32)
  obs = wp.array(np.full((nworld, 29), np.nan, dtype=np.float32), dtype=float, device=_DEVICE)
  observe.observe_direction(robot_layout(), _f(qpos), _f(qvel), _v(goal), obs)
  np.testing.assert_array_equal(obs.numpy(), np.concatenate([qpos[:, 2:15], qvel, goal], axis=1))


def test_save_torso_xy(robot_layout):
  nworld = 11
  qpos = np.random.default_rng(3).normal(size=(nworld, _NQ + 7)).astype(np.float32)
  for root in (0, 7):  # the robot first, or after another free body
    torso_xy = wp.array(np.full((nworld, 2), np.nan, dtype=np.float32), dtype=wp.vec2, device=_DEVICE)
    reward_kernels.save_torso_xy(robot_layout(root_qposadr=root), _f(qpos), torso_xy)
    np.testing.assert_array_equal(torso_xy.numpy(), qpos[:, root : root + 2])


def _sample_commands(params, step, states, next0, command0):
  next_command, command = _i(next0), _v(command0)
  goals.sample_commands({k: (_i(v) if v.dtype == np.int32 else _f(v)) for k, v in params.items()}, _i(step), states,
                        next_command, command)  # fmt: skip
  return next_command.numpy(), command.numpy()


def test_sample_commands_matches_reference(warp_rng):
  nworld, seed = 64, 5
  r = np.random.default_rng(4)
  params = {
    "command_period": r.choice([1, 5, 20], nworld).astype(np.int32),
    "command_period_spread": r.choice([0, 3, 95], nworld).astype(np.int32),
    "command_speed": r.choice([0.0, 0.5], nworld).astype(np.float32),
    "command_speed_spread": r.choice([0.0, 2.5], nworld).astype(np.float32),
    "stop_probability": r.choice([0.0, 0.3, 1.0], nworld).astype(np.float32),
  }
  step = r.integers(0, 40, nworld).astype(np.int32)
  step[:8] = 0  # episode starts draw whatever their hold
  next0 = r.integers(0, 60, nworld).astype(np.int32)
  due = (step == 0) | (step >= next0)
  assert due.sum() >= 10 and (~due).sum() >= 10
  command0 = r.normal(size=(nworld, 2)).astype(np.float32)
  command0[due] = np.nan

  next_command, command = _sample_commands(params, step, _seeded(seed, nworld), next0, command0)

  ref = warp_rng.seeded(seed, nworld)
  angle = ref.randf(due) * np.float32(2.0 * np.pi)
  speed = params["command_speed"] + ref.randf(due) * params["command_speed_spread"]
  speed = np.where(ref.randf(due) < params["stop_probability"], 0.0, speed)
  spread = params["command_period_spread"]
  hold = params["command_period"] + np.minimum((ref.randf(due) * (spread + 1)).astype(np.int32), spread)
  expected = speed[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
  np.testing.assert_array_equal(command[~due], command0[~due], err_msg="command changed in a world not due")
  np.testing.assert_array_equal(next_command[~due], next0[~due], err_msg="hold changed in a world not due")
  np.testing.assert_allclose(command[due], expected[due], rtol=1e-5, atol=1e-5, err_msg="mismatch: command")
  np.testing.assert_array_equal(next_command[due], (step + hold)[due], err_msg="mismatch: next command step")
  lo, hi = params["command_period"], params["command_period"] + spread
  assert ((hold[due] >= lo[due]) & (hold[due] <= hi[due])).all()
  stops = due & (params["stop_probability"] == 1.0)
  assert stops.any() and (command[stops] == 0.0).all(), "stop_probability 1 must always stand"


def test_velocity_reward_matches_reference(robot_layout):
  nworld = 64
  r = np.random.default_rng(5)
  qpos, z_range, min_up, ctrl = _random_robot(r, nworld)
  torso_xy = (qpos[:, 0:2] - r.normal(scale=0.1, size=(nworld, 2))).astype(np.float32)
  command = (r.normal(size=(nworld, 2)) * r.choice([0.0, 1.0, 3.0], (nworld, 1))).astype(np.float32)
  dt = r.choice([0.01, 0.05], nworld).astype(np.float32)
  params = {
    "tracking_weight": r.uniform(0.5, 2.0, nworld).astype(np.float32),
    "healthy_reward": r.choice([0.0, 1.0], nworld).astype(np.float32),
    "ctrl_cost_weight": r.choice([0.0, 0.5], nworld).astype(np.float32),
  }
  hit_reward = r.choice([0.0, -5.0], nworld).astype(np.float32)  # already in: the kernel adds to it

  reward = _f(hit_reward.copy())
  reward_kernels.velocity_reward(
    robot_layout(), _NU, _f(dt), {k: _f(v) for k, v in params.items()}, _health_rule(z_range, min_up), _f(qpos),
    _f(ctrl), _v(torso_xy), _v(command), reward,
  )  # fmt: skip

  up = up_z(qpos[:, 3:7].astype(np.float64))
  healthy = (qpos[:, 2] >= z_range[:, 0]) & (qpos[:, 2] <= z_range[:, 1]) & (up >= min_up)
  velocity = (qpos[:, 0:2].astype(np.float64) - torso_xy) / dt[:, None]
  tracking = np.linalg.norm(command, axis=1) - np.linalg.norm(velocity - command, axis=1)
  ctrl_sq = (ctrl.astype(np.float64) ** 2).sum(axis=1)
  expected = (hit_reward + params["tracking_weight"] * tracking + healthy * params["healthy_reward"]
              - params["ctrl_cost_weight"] * ctrl_sq)  # fmt: skip
  np.testing.assert_allclose(reward.numpy(), expected, rtol=1e-4, atol=1e-3, err_msg="mismatch: reward")
