"""Worlds that leave the scene are faults: a root past the scene box, a non-finite or
degenerate quaternion, a velocity past max_qvel, each counted and reset inside the captured
step like NaN physics; so is a world driven by a huge action to an unlimited actuator."""

import dataclasses
import importlib.resources

import numpy as np
import pytest
import torch
import warp as wp

import wdodge
from wdodge import robots
from wdodge.envs.base import FAULTS
from wdodge.kernels import episode
from wdodge.kernels.robot import make_layout
from wdodge.sac.collect import EpisodeStats

# World -> what set_state puts there (qpos entries of the root (0-6) and the ball (15-21)).
CASES = {
  1: ("out_of_scene", "qpos", 0, 2_000.0),  # 2 km away
  2: ("out_of_scene", "qpos", 1, -2_000.0),
  3: ("out_of_scene", "qpos", 2, 2_000.0),  # up in the sky
  4: ("bad_quaternion", "qpos", slice(3, 7), 0.0),  # a zero root quaternion, which MuJoCo makes unit
  5: ("too_fast", "qvel", 0, 1_500.0),  # flung at 1.5 km/s
}
NAN_BALL_QUATERNION = 6  # written into the live state: set_state refuses NaN


def test_each_world_that_leaves_the_scene_is_flagged_counted_and_reset():
  env = wdodge.make("DodgeBall-v0", num_worlds=7, seed=0)
  assert env._graphs is not None  # the captured step (Warp's CPU graph) does the checks
  env.reset()
  state = env.get_state()
  for world, (_, field, entry, value) in CASES.items():
    state[field][world, entry] = value
  env.set_state(state)
  env.state["qpos"][NAN_BALL_QUATERNION, 18] = float("nan")
  _, reward, terminated, truncated, info = env.step(torch.zeros(7, 8))

  expected = {name: np.zeros(7, bool) for name in FAULTS}
  for world, (fault, *_) in CASES.items():
    expected[fault][world] = True
  expected["bad_quaternion"][NAN_BALL_QUATERNION] = True
  for name in FAULTS:
    np.testing.assert_array_equal(info[name].numpy(), expected[name], err_msg=name)
  bad = np.arange(7) > 0
  np.testing.assert_array_equal(info["bad_reset"].numpy(), bad)
  np.testing.assert_array_equal(truncated.numpy(), bad)
  assert not terminated.any() and (reward[1:] == 0).all()
  assert env.faults() == {**dict.fromkeys(FAULTS, 0), "out_of_scene": 3, "bad_quaternion": 2, "too_fast": 1}
  assert int(env.counters["bad_resets"]) == 6
  stats = EpisodeStats.for_env(env)  # the learner's logs count them too
  stats.add(info, terminated | truncated)
  row = stats.read()
  assert (row["bad_resets"], row["out_of_scene"], row["bad_quaternions"], row["too_fast"]) == (6, 3, 2, 1)
  # Reset where they ended: at home, the step count at 0, every quaternion unit again.
  qpos = env.state["qpos"]
  assert (env.step_count[1:] == 0).all() and (qpos[:, :2].abs() < 1.0).all() and torch.isfinite(qpos).all()
  assert (env.state["qvel"].abs() < 100.0).all()
  _, _, _, _, info = env.step(torch.zeros(7, 8))
  assert not info["bad_reset"].any()


def test_check_scene_and_check_quaternions_match_numpy():
  r = np.random.default_rng(5)
  nworld, nv = 64, 14  # the robot's: a ball's 6 dofs follow, its qpos at 15
  qpos = r.uniform(-3.0, 3.0, (nworld, 22)).astype(np.float32)
  qvel = r.normal(scale=4.0, size=(nworld, nv + 6)).astype(np.float32)
  qpos[::7, 2] = np.nan
  qvel[::9, 3] = np.inf
  qpos[:, 15:18] = qvel[:, nv:] = 1e4  # a ball far and fast is no fault
  half_width, z_range, max_qvel = 2.0, (-1.0, 2.5), 9.0
  out_of_scene, too_fast = wp.full(nworld, True, dtype=wp.bool), wp.full(nworld, True, dtype=wp.bool)
  robot = make_layout(root_qposadr=0, root_dofadr=0, nq=15, nv=nv)
  episode.check_scene(robot, half_width, z_range, max_qvel, wp.array(qpos), wp.array(qvel), out_of_scene, too_fast)
  with np.errstate(invalid="ignore"):
    x, y, z = qpos[:, 0], qpos[:, 1], qpos[:, 2]
    expected = (np.abs(x) > half_width) | (np.abs(y) > half_width) | (z < z_range[0]) | (z > z_range[1])
  np.testing.assert_array_equal(out_of_scene.numpy(), expected)
  np.testing.assert_array_equal(too_fast.numpy(), (np.abs(qvel[:, :nv]) > max_qvel).any(axis=1))
  assert 0 < expected.sum() < nworld and (z < z_range[0]).any()

  quat_adr = [3, 8]
  qpos[:, 8:12] = 0.0
  qpos[:, 8] = r.uniform(0.0, 2.0, nworld)
  qpos[::4, 8] = 1.0
  qpos[:, 3:7] /= np.linalg.norm(qpos[:, 3:7], axis=1, keepdims=True)
  qpos[1::6, 3:7] = 0.0  # no rotation at all
  for adr in quat_adr:
    qpos[::5, adr + 1] = np.nan
  for bounds in (episode.QUATERNION_NORM2_BEFORE, episode.QUATERNION_NORM2_AFTER):
    bad = wp.zeros(nworld, dtype=wp.bool)
    episode.check_quaternions(wp.array(quat_adr, dtype=int), bounds, wp.array(qpos), bad)
    norm2 = np.stack([(qpos[:, a : a + 4].astype(np.float64) ** 2).sum(1) for a in quat_adr], axis=1)
    with np.errstate(invalid="ignore"):
      expected = ~((norm2 >= bounds[0]) & (norm2 <= bounds[1])).all(axis=1)
    np.testing.assert_array_equal(bad.numpy(), expected)
    assert expected[::5].all() and not expected.all()


def test_the_scene_bounds_are_configurable_and_checked():
  env = wdodge.make("Direction-v0", num_worlds=3, seed=0, scene_half_width=0.5, scene_z_range=(-10.0, 5.0),
                    max_qvel=50.0)  # fmt: skip
  env.reset()
  state = env.get_state()
  state["qpos"][0, 0] = 0.6  # past a half width of 0.5 m
  state["qvel"][1, 2] = 60.0  # thrown up at 60 m/s, past 50: 3 m up after the step, in the box
  state["qpos"][2, 2] = 6.0  # above 5 m
  env.set_state(state)
  _, _, _, _, info = env.step(torch.zeros(3, 8))
  assert info["out_of_scene"].tolist() == [True, False, True] and info["too_fast"].tolist() == [False, True, False]
  for field, value, accepted in (
    ("scene_half_width", 0.0, r"a number in \(0, 1e\+06\]"),
    ("max_qvel", True, r"a number in \(0, 1e\+06\]"),
    ("max_qvel", float("inf"), r"a number in \(0, 1e\+06\]"),
    ("scene_z_range", (1.0, 0.0), "a pair"),
    ("scene_z_range", (-1e7, 1.0), r"within \[-1e\+06, 1e\+06\]"),
  ):
    with pytest.raises(ValueError, match=f"{field} must be {accepted}"):
      wdodge.DirectionConfig(**{field: value})


@pytest.fixture
def unlimited_ant(tmp_path, monkeypatch) -> str:
  """The ant with its motors' ctrlrange removed: MuJoCo takes any command."""
  monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
  path = tmp_path / "unlimited_ant.xml"
  xml = (importlib.resources.files("wdodge.mjcf") / "ant.xml").read_text()
  path.write_text(xml.replace('ctrllimited="true" ctrlrange="-1.0 1.0" ', ""))
  robots.register(dataclasses.replace(robots.get("ant"), name="ant_unlimited", asset=path))
  return "ant_unlimited"


@pytest.mark.parametrize("magnitude", [1e6, 1e12, 1e30])
def test_huge_actions_to_an_unlimited_actuator_reset_the_world_as_bad(unlimited_ant, magnitude):
  env = wdodge.make("Direction-v0", num_worlds=2, seed=0, robot=unlimited_ant, check_actions=False)
  env.reset()
  action = torch.zeros(2, 8)
  action[1] = magnitude
  _, reward, _, truncated, info = env.step(action)
  assert info["bad_reset"].tolist() == [False, True] and truncated.tolist() == [False, True]
  assert bool(info["too_fast"][1] | info["nan_physics"][1]) and float(reward[1]) == 0.0
  assert torch.isfinite(env.state["qpos"]).all() and int(env.step_count[1]) == 0


def test_a_state_taken_before_the_scene_bounds_existed_restores_at_their_defaults():
  env = wdodge.make("Direction-v0", num_worlds=2, seed=0)
  env.reset()
  state = env.get_state()
  older = {**state["identity"]["config"]}
  for name in ("scene_half_width", "scene_z_range", "max_qvel"):
    del older[name]
  env.set_state({**state, "identity": {**state["identity"], "config": older}})
  other = {**older, "max_qvel": 5.0}  # a value the state did record is still compared
  with pytest.raises(ValueError, match=r"max_qvel: 5.0 in the state, 1000.0 here"):
    env.set_state({**state, "identity": {**state["identity"], "config": other}})
