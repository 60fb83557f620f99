"""Tests for wdodge.models and wdodge.robots: scenes built from a robot's asset, and what
tasks read from them."""

import importlib.resources

import mujoco
import numpy as np
import pytest

from wdodge import models, robots

# The dodge-ball scene as it was written by hand before the robot was apart from the task.
_HAND_WRITTEN = """
<mujoco model="dodgeball">
  <include file="ant.xml"/>
  <worldbody>
    <body name="ball" pos="0 -5 0.75" gravcomp="1">
      <freejoint name="ball_root"/>
      <geom name="ball_geom" type="sphere" size="0.15" mass="0.5" contype="1" conaffinity="1"
            margin="0" rgba="0.9 0.1 0.1 1"/>
    </body>
  </worldbody>
</mujoco>
"""


def test_ant_scene_is_the_hand_written_one():
  """Adding the ball to any robot's spec gives, for the ant, the model of the old XML: every
  physics array equal (names aside), so the ant's behaviour is unchanged."""
  ant_xml = (importlib.resources.files("wdodge.mjcf") / "ant.xml").read_bytes()
  old = mujoco.MjModel.from_xml_string(_HAND_WRITTEN, assets={"ant.xml": ant_xml})
  new = models.scene(robots.get("ant"), "pyramidal", ball_radius=0.15)
  compared = 0
  for name in dir(old):
    value = getattr(old, name)
    if name.startswith(("_", "name_")) or not isinstance(value, np.ndarray):
      continue
    np.testing.assert_array_equal(getattr(new, name), value, err_msg=name)
    compared += 1
  assert compared > 100


@pytest.mark.parametrize("name", sorted(robots.ROBOTS))
def test_robot_layout_is_read_from_the_model(name):
  robot = robots.get(name)
  mjm = models.scene(robot, ball_radius=0.15)
  layout = robot.layout(mjm)
  ball = mjm.body("ball")
  assert layout.root_qposadr == 0 and layout.nq + 7 == mjm.nq and layout.nv + 6 == mjm.nv
  assert mjm.jnt_qposadr[ball.jntadr[0]] == layout.nq  # the ball comes after the robot
  geoms = robot.geoms(mjm)
  assert not geoms[mjm.geom("ball_geom").id] and not geoms[mjm.geom_bodyid == 0].any() and geoms.sum() >= 9
  offset, scale = robot.action_map(mjm)
  assert offset.shape == scale.shape == (mjm.nu,)


def test_go1_servos_centre_on_the_home_pose():
  robot = robots.get("go1")
  mjm = models.scene(robot, ball_radius=0.15)
  np.testing.assert_array_equal(robot.home(mjm)[:19], mjm.key("home").qpos[:19].astype(np.float32))
  assert not np.array_equal(mjm.qpos0[7:19], robot.home(mjm)[7:19])  # qpos0 keeps MuJoCo's joint reference
  offset, scale = robot.action_map(mjm)
  np.testing.assert_allclose(offset, mjm.key("home").qpos[7:19], rtol=1e-6)
  assert (scale == robot.action_scale).all()


def test_unknown_robot_is_refused():
  with pytest.raises(ValueError, match=r"robot must be one of \['ant', 'go1'\], got 'spot'"):
    robots.get("spot")


def test_a_third_robot_is_one_registration(monkeypatch):
  """A new robot needs its module's Robot and an entry in ROBOTS, nothing in any task or
  learner: here the ant's asset under other rules (joints-only noise, servo-like action
  scale, its own health range) runs both tasks."""
  import torch  # noqa: PLC0415

  import wdodge  # noqa: PLC0415

  third = robots.Robot(
    name="ant_servo", asset="ant.xml", root_body="torso", frame_skip=5, healthy_z_range=(0.3, 0.9),
    reset_noise_scale=0.05, noise_root=False, action_scale=0.5,
  )  # fmt: skip
  monkeypatch.setitem(robots.ROBOTS, third.name, third)
  for task in ("Direction-v0", "DodgeBall-v0"):
    env = wdodge.make(task, num_worlds=2, robot="ant_servo")
    obs = env.reset()
    assert env.params["healthy_z_range"][0].tolist() == pytest.approx([0.3, 0.9])
    np.testing.assert_array_equal(env.state["qpos"][:, 3:7].numpy(), [[1, 0, 0, 0]] * 2)  # the root is not noised
    obs, reward, *_ = env.step(torch.ones(2, 8))
    np.testing.assert_allclose(env.state["ctrl"].numpy(), 0.5)  # 0 + 0.5 x 1: the robot's action map
    assert torch.isfinite(obs).all() and torch.isfinite(reward).all()
