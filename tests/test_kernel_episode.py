"""Tests for kernels/episode.py: overflow flags, the end-of-step bookkeeping, episode starts."""

import numpy as np
import pytest
import warp as wp
from references import up_z

from wdodge.envs.base import struct as _struct
from wdodge.kernels import episode, rng

_DEVICE = "cpu"
_SENTINEL = -12345
_NQ, _NV = 22, 20  # the dodge-ball layout
_ANT_NQ, _ANT_NV = 15, 14
_TORSO_Z_ADR = 2
_BAD_RESETS0 = 5
_FAULTS0 = np.array([3, 1, 4, 1, 5, 9], np.int32)
_LEFT_SCENE = ("out_of_scene", "bad_quaternion", "too_fast")  # flags set before finish_step, as overflow is


def _i(x) -> wp.array:
  return wp.array(x, dtype=int, device=_DEVICE)


def _f(x) -> wp.array:
  return wp.array(x, dtype=float, device=_DEVICE)


def _b(x) -> wp.array:
  return wp.array(x, dtype=wp.bool, device=_DEVICE)


# ---- check_overflow ------------------------------------------------------------------------


@pytest.mark.parametrize("shared", ["none", "contacts", "pairs"])
def test_check_overflow_matches_reference(shared):
  nworld, naconmax, njmax = 17, 40, 12
  r = np.random.default_rng(len(shared))
  # The buffer not overflowing is exactly full: nacon == naconmax still holds every contact.
  nacon = naconmax + (1 if shared == "contacts" else 0)
  ncollision = naconmax + (3 if shared == "pairs" else 0)
  nefc = r.integers(0, 2 * njmax, nworld).astype(np.int32)
  nefc[:2] = njmax, njmax + 1  # on the limit: fits; one past it: overflows
  prior = r.random(nworld) < 0.2  # flags of an earlier substep are kept
  overflow = _b(prior)
  episode.check_overflow(naconmax, njmax, _i([nacon]), _i([ncollision]), _i(nefc), overflow)
  expected = prior | (nefc > njmax) | (shared != "none")
  np.testing.assert_array_equal(overflow.numpy(), expected)
  assert shared != "none" or (expected != prior).any()


# ---- finish_step ---------------------------------------------------------------------------


def _step_inputs(nworld: int, seed: int) -> dict:
  r = np.random.default_rng(seed)
  qpos = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  _unit_quaternions(qpos)
  qvel = r.normal(size=(nworld, _NV)).astype(np.float32)
  z_range = np.stack([r.uniform(0.1, 0.4, nworld), r.uniform(0.8, 1.2, nworld)], axis=1).astype(np.float32)
  qpos[:, _TORSO_Z_ADR] = r.uniform(0.0, 1.4, nworld)
  qpos[8, _TORSO_Z_ADR], qpos[9, _TORSO_Z_ADR] = z_range[8]  # on the bounds: healthy
  # One non-finite value in each of worlds 0..6: first, last and torso-z entries of each array.
  for worldid, (name, index, value) in enumerate(
    [("qpos", 0, np.nan), ("qpos", _NQ - 1, np.inf), ("qpos", _TORSO_Z_ADR, np.nan), ("qvel", 0, -np.inf),
     ("qvel", _NV - 1, np.nan), ("qpos", 9, -np.inf), ("qvel", 13, np.inf)]
  ):  # fmt: skip
    (qpos if name == "qpos" else qvel)[worldid, index] = value
  max_steps = r.integers(5, 20, nworld).astype(np.int32)
  step = (r.random(nworld) * max_steps).astype(np.int32)
  near = r.random(nworld) < 0.3
  step[near] = max_steps[near] - 1
  step[8:10] = 0
  step[10:13] = max_steps[10:13] - 1  # reach the limit this step
  step[13] = max_steps[13] + 3  # already past it
  reward = r.normal(size=nworld).astype(np.float32)
  reward[18], reward[19] = np.nan, -np.inf  # a NaN weight's reward is caught like NaN physics
  terminate = r.random(nworld) < 0.5
  terminate[8:12] = True
  qpos[10, _TORSO_Z_ADR] = 5.0  # unhealthy at the limit: terminated, not truncated
  qpos[[11, 13], _TORSO_Z_ADR] = z_range[[11, 13]].mean(axis=1)
  min_up = r.uniform(-1.0, 0.5, nworld).astype(np.float32)
  min_up[[8, 9, 10, 11, 13]] = -3.0  # below any up value of the random quaternions: z alone decides
  qpos[14, _TORSO_Z_ADR], min_up[14], terminate[14] = z_range[14].mean(), 0.9, True  # tilted only
  qpos[9, _TORSO_Z_ADR + 1 : _TORSO_Z_ADR + 5], min_up[9] = (1.0, 0.0, 0.0, 0.0), 1.0  # upright, on the up bound
  overflow = r.random(nworld) < 0.15
  bad_action = r.random(nworld) < 0.15
  overflow[8:15] = bad_action[8:15] = False
  overflow[15], bad_action[16] = True, True
  overflow[17] = bad_action[17] = True
  left = r.random((len(_LEFT_SCENE), nworld)) < 0.05  # out_of_scene, bad_quaternion, too_fast
  left[:, 8:15] = False
  left[[0, 1, 2], [20, 21, 22]] = True
  return {
    **dict(zip(_LEFT_SCENE, left)),
    "qpos": qpos,
    "qvel": qvel,
    "max_episode_steps": max_steps,
    "healthy_z_range": z_range,
    "healthy_min_up": min_up,
    "terminate_when_unhealthy": terminate,
    "overflow": overflow,
    "bad_action": bad_action,
    "reward": reward,
    "step_count": step,
    "episode_return": r.normal(scale=10.0, size=nworld).astype(np.float32),
  }


def _finish(inputs: dict, bool_fill: bool) -> dict:
  """Runs finish_step on fresh copies; flags start at ``bool_fill``, final_* at NaN/sentinel."""
  nworld = len(inputs["reward"])
  arrays = {
    "reward": _f(inputs["reward"]),
    "step_count": _i(inputs["step_count"]),
    "episode_return": _f(inputs["episode_return"]),
    **{name: _b(np.full(nworld, bool_fill)) for name in ("terminated", "truncated", "nan_physics", "bad", "done")},
    "any_done": _i([0]),
    "bad_resets": _i([_BAD_RESETS0]),
    "fault_counts": _i(_FAULTS0),
    "final_return": _f(np.full(nworld, np.nan, np.float32)),
    "final_length": _i(np.full(nworld, _SENTINEL, np.int32)),
  }
  rule = _struct(
    episode.EpisodeRule, max_episode_steps=_i(inputs["max_episode_steps"]),
    healthy_z_range=wp.array(inputs["healthy_z_range"], dtype=wp.vec2, device=_DEVICE),
    healthy_min_up=_f(inputs["healthy_min_up"]), terminate_when_unhealthy=_b(inputs["terminate_when_unhealthy"]),
  )  # fmt: skip
  names = ("step_count", "episode_return", "terminated", "truncated", "done", "final_return", "final_length")
  ep = _struct(episode.Episode, any_done=arrays["any_done"], **{name: arrays[name] for name in names})
  faults = _struct(
    episode.Faults, overflow=_b(inputs["overflow"]), bad_action=_b(inputs["bad_action"]),
    **{name: _b(inputs[name]) for name in _LEFT_SCENE}, nan_physics=arrays["nan_physics"], bad=arrays["bad"],
    bad_resets=arrays["bad_resets"], counts=arrays["fault_counts"],
  )  # fmt: skip
  qpos, qvel = _f(inputs["qpos"]), _f(inputs["qvel"])
  episode.finish_step(_NQ, _NV, _TORSO_Z_ADR, rule, qpos, qvel, arrays["reward"], ep, faults)
  return {name: array.numpy() for name, array in arrays.items()}


def _healthy(inputs: dict) -> np.ndarray:
  z, z_range = inputs["qpos"][:, _TORSO_Z_ADR], inputs["healthy_z_range"]
  quat = inputs["qpos"][:, _TORSO_Z_ADR + 1 : _TORSO_Z_ADR + 5].astype(np.float64)
  with np.errstate(invalid="ignore"):
    return (z >= z_range[:, 0]) & (z <= z_range[:, 1]) & (up_z(quat) >= inputs["healthy_min_up"])


def _unit_quaternions(qpos: np.ndarray) -> None:
  """Normalises the torso quaternions in place (MuJoCo keeps them unit); leaves NaN rows alone."""
  quat = qpos[:, _TORSO_Z_ADR + 1 : _TORSO_Z_ADR + 5]
  with np.errstate(invalid="ignore"):
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)


def _finish_reference(inputs: dict) -> dict:
  finite = np.isfinite(inputs["qpos"]).all(axis=1) & np.isfinite(inputs["qvel"]).all(axis=1)
  finite &= np.isfinite(inputs["reward"])
  left = [inputs[name] for name in _LEFT_SCENE]
  bad = ~finite | inputs["overflow"] | inputs["bad_action"] | np.any(left, axis=0)
  reward = np.where(bad, np.float32(0.0), inputs["reward"])
  step = inputs["step_count"] + 1
  ret = inputs["episode_return"] + reward
  terminated = ~bad & inputs["terminate_when_unhealthy"] & ~_healthy(inputs)
  truncated = ~terminated & (bad | (step >= inputs["max_episode_steps"]))
  done = terminated | truncated
  return {
    "reward": reward,
    "step_count": step,
    "episode_return": ret,
    "terminated": terminated,
    "truncated": truncated,
    "nan_physics": ~finite,
    "bad": bad,
    "done": done,
    "any_done": np.array([int(done.any())]),
    "bad_resets": np.array([_BAD_RESETS0 + bad.sum()]),
    "fault_counts": _FAULTS0
    + np.array([(~finite).sum(), inputs["overflow"].sum(), inputs["bad_action"].sum(), *(f.sum() for f in left)]),
    "final_return": np.where(done, ret, np.float32(np.nan)),
    "final_length": np.where(done, step, _SENTINEL),
  }


@pytest.mark.parametrize("seed", [3, 4])
def test_finish_step_matches_reference(seed):
  nworld = 64
  inputs = _step_inputs(nworld, seed=seed)
  ref = _finish_reference(inputs)

  # Every case occurs: non-finite, terminated, truncated by time, unhealthy without termination.
  unhealthy = ~_healthy(inputs)
  z, z_range = inputs["qpos"][:, _TORSO_Z_ADR], inputs["healthy_z_range"]
  z_in_range = (z >= z_range[:, 0]) & (z <= z_range[:, 1])
  assert ref["terminated"][14] and (ref["terminated"] & z_in_range).sum() >= 2  # ended by the tilt alone
  assert ref["bad"][:7].all() and ref["terminated"].any() and (ref["truncated"] & ~ref["bad"]).any()
  assert (unhealthy & ~inputs["terminate_when_unhealthy"] & ~ref["done"]).any() and (~ref["done"]).any()
  assert ref["terminated"][10] and not ref["truncated"][10] and ref["truncated"][11] and ref["truncated"][13]
  assert not ref["done"][8] and not ref["done"][9]
  assert ref["bad"][15:20].all() and not ref["nan_physics"][15:18].any() and ref["nan_physics"][18:20].all()
  assert (ref["reward"][ref["bad"]] == 0.0).all()

  for bool_fill in (False, True):
    out = _finish(inputs, bool_fill)
    for name, expected in ref.items():
      np.testing.assert_array_equal(out[name], expected, err_msg=f"mismatch: {name} (flags prefilled {bool_fill})")


def test_finish_step_without_ends():
  """No world ends: any_done stays 0, bad_resets and the final_* arrays are untouched."""
  nworld = 16
  r = np.random.default_rng(4)
  qpos = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  _unit_quaternions(qpos)
  inputs = {
    "qpos": qpos,
    "qvel": r.normal(size=(nworld, _NV)).astype(np.float32),
    "max_episode_steps": np.full(nworld, 1000, np.int32),
    "healthy_z_range": np.tile(np.float32([-2.0, 2.0]), (nworld, 1)),
    "healthy_min_up": np.full(nworld, -1.0, np.float32),
    "terminate_when_unhealthy": np.ones(nworld, bool),
    "overflow": np.zeros(nworld, bool),
    "bad_action": np.zeros(nworld, bool),
    **{name: np.zeros(nworld, bool) for name in _LEFT_SCENE},
    "reward": r.normal(size=nworld).astype(np.float32),
    "step_count": r.integers(0, 900, nworld).astype(np.int32),
    "episode_return": r.normal(size=nworld).astype(np.float32),
  }
  out = _finish(inputs, bool_fill=True)
  assert out["any_done"][0] == 0 and out["bad_resets"][0] == _BAD_RESETS0
  np.testing.assert_array_equal(out["fault_counts"], _FAULTS0)
  assert not (out["done"] | out["terminated"] | out["truncated"] | out["bad"] | out["nan_physics"]).any()
  assert np.isnan(out["final_return"]).all() and (out["final_length"] == _SENTINEL).all()
  np.testing.assert_array_equal(out["step_count"], inputs["step_count"] + 1)
  np.testing.assert_array_equal(out["episode_return"], inputs["episode_return"] + inputs["reward"])


# ---- begin_episode -------------------------------------------------------------------------


def test_begin_episode(warp_rng, robot_layout):
  nworld, seed = 2048, 6
  r = np.random.default_rng(5)
  reset = r.random(nworld) < 0.5
  scale = r.choice([0.1, 0.5, 1.0], nworld).astype(np.float32)
  scale[:4] = 0.0
  reset[:2] = True
  qpos0 = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  qvel0 = r.normal(size=(nworld, _NV)).astype(np.float32)
  qvel0[:, :_ANT_NV] = np.nan  # written, never read, by a reset
  step0 = r.integers(1, 1000, nworld).astype(np.int32)
  return0 = r.normal(size=nworld).astype(np.float32)

  states = wp.zeros(nworld, dtype=wp.uint32, device=_DEVICE)
  rng.seed_worlds(states, seed)
  qpos, qvel, step_count, episode_return = _f(qpos0), _f(qvel0), _i(step0), _f(return0)
  home = r.uniform(-1.0, 1.0, _NQ).astype(np.float32)
  home[_ANT_NQ:] = np.nan  # the ball's part of home is never read
  ep = _struct(episode.Episode, step_count=step_count, episode_return=episode_return)
  episode.begin_episode(robot_layout(), _f(home), _f(scale), _b(reset), states, qpos, qvel, ep)
  qpos, qvel, step_count, episode_return = qpos.numpy(), qvel.numpy(), step_count.numpy(), episode_return.numpy()
  # A reset world's robot starts from home; the rest of its qpos is left as reset_data set it.
  start = qpos0.copy()
  start[reset, :_ANT_NQ] = home[:_ANT_NQ]

  # Worlds not reset keep everything; reset worlds keep the ball's coordinates.
  for name, out, old in [("qpos", qpos, qpos0), ("qvel", qvel, qvel0)]:
    np.testing.assert_array_equal(out[~reset], old[~reset], err_msg=f"{name} changed in a world not reset")
  np.testing.assert_array_equal(qpos[:, _ANT_NQ:], qpos0[:, _ANT_NQ:], err_msg="ball qpos changed")
  np.testing.assert_array_equal(qvel[:, _ANT_NV:], qvel0[:, _ANT_NV:], err_msg="ball qvel changed")
  np.testing.assert_array_equal(step_count, np.where(reset, 0, step0))
  np.testing.assert_array_equal(episode_return, np.where(reset, np.float32(0.0), return0))

  # qpos noise replays the stream: scale * U(-1, 1) per coordinate, in order.
  ref_rng = warp_rng.seeded(seed, nworld)
  expected_qpos = start.copy()
  for i in range(_ANT_NQ):
    expected_qpos[:, i] += np.where(reset, scale * (np.float32(2.0) * ref_rng.randf(reset) - np.float32(1.0)), 0.0)
  np.testing.assert_allclose(qpos, expected_qpos, rtol=1e-6, atol=1e-6, err_msg="mismatch: qpos")
  # Then two uniform draws per normal (Box-Muller), none in worlds not reset.
  for _ in range(2 * _ANT_NV):
    ref_rng.randf(reset)
  np.testing.assert_array_equal(states.numpy(), ref_rng.state, err_msg="rng draws")

  # Noise statistics over the reset worlds of nonzero scale.
  noisy = reset & (scale > 0.0)
  np.testing.assert_array_equal(qpos[reset & (scale == 0.0), :_ANT_NQ], start[reset & (scale == 0.0), :_ANT_NQ])
  np.testing.assert_array_equal(qvel[reset & (scale == 0.0), :_ANT_NV], 0.0)
  u = ((qpos - start)[noisy, :_ANT_NQ] / scale[noisy, None]).astype(np.float64)
  assert np.abs(u).max() <= 1.0 + 1e-5
  assert abs(u.mean()) < 0.03 and abs(u.var() - 1.0 / 3.0) < 0.02
  n = (qvel[noisy, :_ANT_NV] / scale[noisy, None]).astype(np.float64)
  assert np.isfinite(n).all()
  assert abs(n.mean()) < 0.05 and abs(n.std() - 1.0) < 0.05
  assert abs((np.abs(n) < 1.0).mean() - 0.6827) < 0.02 and abs((np.abs(n) < 2.0).mean() - 0.9545) < 0.01
  # Coordinates are drawn independently of each other.
  assert abs(np.corrcoef(n[:, 0], n[:, 1])[0, 1]) < 0.1 and abs(np.corrcoef(u[:, 0], n[:, 0])[0, 1]) < 0.1


def test_begin_episode_noises_the_joints_alone_when_asked(warp_rng, robot_layout):
  """A robot whose noise skips its root (the Go1): the root's pose is home's exactly,
  the joints get the stream's first draws, every qvel a normal."""
  nworld, seed = 64, 2
  r = np.random.default_rng(7)
  qpos0 = r.uniform(-1.0, 1.0, (nworld, _NQ)).astype(np.float32)
  reset = np.ones(nworld, bool)
  states = wp.zeros(nworld, dtype=wp.uint32, device=_DEVICE)
  rng.seed_worlds(states, seed)
  qpos, qvel = _f(qpos0), _f(np.full((nworld, _NV), np.nan, np.float32))
  layout = robot_layout(noise_root=False)
  ep = _struct(episode.Episode, step_count=_i(np.ones(nworld, np.int32)), episode_return=_f(np.ones(nworld)))
  scale = _f(np.full(nworld, 0.5, np.float32))
  episode.begin_episode(layout, _f(np.zeros(_NQ)), scale, _b(reset), states, qpos, qvel, ep)
  qpos = qpos.numpy()
  np.testing.assert_array_equal(qpos[:, :7], 0.0)  # home's root pose, exactly
  ref_rng = warp_rng.seeded(seed, nworld)
  expected = np.stack(
    [np.float32(0.5) * (np.float32(2.0) * ref_rng.randf() - np.float32(1.0)) for _ in range(_ANT_NQ - 7)], axis=1
  )
  np.testing.assert_allclose(qpos[:, 7:_ANT_NQ], expected, rtol=1e-6, atol=1e-6)
  assert np.isfinite(qvel.numpy()[:, :_ANT_NV]).all() and np.isnan(qvel.numpy()[:, _ANT_NV:]).all()


# ---- carry_obs -------------------------------------------------------------------------------


def test_carry_obs_matches_reference():
  r = np.random.default_rng(3)
  done = r.random(13) < 0.6
  bad = done & (r.random(13) < 0.5)  # a bad world is always done: reset
  obs, final_obs = r.normal(size=(2, 13, 33)).astype(np.float32)
  final_obs[bad] = np.nan  # observed from a broken state
  out = _f(final_obs)
  episode.carry_obs(_b(done), _b(bad), _f(obs), out)
  assert bad.any() and (done & ~bad).any() and (~done).any()
  np.testing.assert_array_equal(out.numpy(), np.where(bad[:, None], 0.0, np.where(done[:, None], final_obs, obs)))
