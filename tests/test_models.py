"""Tests for wdodge.models and wdodge.robots: scenes built from a robot's asset, and what
tasks read from them."""

import dataclasses
import importlib.resources
import pathlib
import warnings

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
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    robot.check_asset()  # the shipped robots keep the rules a robot of one's own is held to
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
  with pytest.raises(
    ValueError, match=r"robot must be one of \['ant', 'go1'\] \(wdodge.robots.register adds one\), got 'spot'"
  ):
    robots.get("spot")


def _servo_ant(asset) -> robots.Robot:
  """The ant's asset under other rules: joints-only noise, a servo-like action scale, its own health range."""
  return robots.Robot(
    name="ant_servo", asset=asset, root_body="torso", frame_skip=5, healthy_z_range=(0.3, 0.9),
    reset_noise_scale=0.05, noise_root=False, action_scale=0.5,
  )  # fmt: skip


@pytest.fixture
def own_ant(tmp_path, monkeypatch) -> pathlib.Path:
  """The ant's MJCF copied outside the package (a robot of one's own), and a registry that
  forgets what a test adds."""
  monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
  path = tmp_path / "my_ant.xml"
  path.write_bytes((importlib.resources.files("wdodge.mjcf") / "ant.xml").read_bytes())
  return path


def test_a_robot_of_ones_own_is_one_registration(own_ant):
  """A new robot needs a Robot and register(), nothing in any task or learner."""
  import torch  # noqa: PLC0415

  import wdodge  # noqa: PLC0415

  robots.register(_servo_ant(own_ant))  # a pathlib.Path outside wdodge.mjcf
  for task in ("Direction-v0", "DodgeBall-v0"):
    env = wdodge.make(task, num_worlds=2, robot="ant_servo")
    obs = env.reset()
    assert env.params["healthy_z_range"][0].tolist() == pytest.approx([0.3, 0.9])
    np.testing.assert_array_equal(env.state["qpos"][:, 3:7].numpy(), [[1, 0, 0, 0]] * 2)  # the root is not noised
    obs, reward, *_ = env.step(torch.ones(2, 8))
    np.testing.assert_allclose(env.state["ctrl"].numpy(), 0.5)  # 0 + 0.5 x 1: the robot's action map
    assert torch.isfinite(obs).all() and torch.isfinite(reward).all()


def test_unlimited_actuators_take_the_action_as_mujoco_does(own_ant):
  """Motors without ctrllimited (MuJoCo's default ctrlrange is (0, 0)) are not clamped, as
  MuJoCo clamps limited actuators alone; clamping them would leave the robot motionless."""
  import torch  # noqa: PLC0415

  import wdodge  # noqa: PLC0415

  own_ant.write_text(own_ant.read_text().replace('ctrllimited="true" ctrlrange="-1.0 1.0" ', ""))
  robot = dataclasses.replace(robots.get("ant"), name="ant_unlimited", asset=own_ant)
  assert not robot.check_asset().actuator_ctrllimited.any()
  robots.register(robot)
  env = wdodge.make("Direction-v0", num_worlds=2, robot=robot.name, reset_noise_scale=0.0)
  env.reset()
  action = torch.full((2, 8), 0.7)
  action[1] = -3.0  # past [-1, 1]: no range to clamp it to
  env.step(action)
  np.testing.assert_allclose(env.state["ctrl"].numpy(), action.numpy())
  assert (env.state["qvel"][:, 6:].abs() > 0.1).any(dim=1).all()  # the joints move


def test_register_refuses_what_no_task_could_carry(own_ant):
  robot = _servo_ant(own_ant)
  cases = {
    "name 'go1' is taken": dataclasses.replace(robot, name="go1"),
    "asset must be a file in wdodge.mjcf or an absolute path, got 'my'": dataclasses.replace(robot, asset="my"),
    "asset must be an existing file, got '/no/a'": dataclasses.replace(robot, asset="/no/a"),
    "home_key 'home' is not in the asset": dataclasses.replace(robot, home_key="home"),
    "root body 'aux_1' must carry a free joint": dataclasses.replace(robot, root_body="aux_1"),
    "root_body 'trunk' is not in the asset": dataclasses.replace(robot, root_body="trunk"),
  }  # fmt: skip
  bad_xml = own_ant.with_name("bad.xml")
  bad_xml.write_text("<mujoco><worldbody><geom type='sphere'/></worldbody></mujoco>")  # a sphere without a size
  cases["bad.xml' does not load"] = dataclasses.replace(robot, asset=bad_xml)
  clash = own_ant.with_name("clash.xml")
  clash.write_text(own_ant.read_text().replace('name="aux_1"', 'name="ball0"'))
  cases["body name 'ball0' is taken by the dodge-ball task's balls"] = dataclasses.replace(robot, asset=clash)
  sinks = own_ant.with_name("sinks.xml")  # every geom, the floor's too, defaults to contype 0
  sinks.write_text(own_ant.read_text().replace('<geom conaffinity="0"', '<geom conaffinity="0" contype="0"'))
  cases["no robot geom collides with a floor geom"] = dataclasses.replace(robot, asset=sinks)
  for message, bad in cases.items():
    with pytest.raises(ValueError, match=message):
      robots.register(bad)
  with pytest.raises(TypeError, match="robot must be a wdodge.robots.Robot, got str"):
    robots.register("ant")
  assert sorted(robots.ROBOTS) == ["ant", "go1"]  # nothing half-registered
  ball_joint = own_ant.with_name("ball_joint.xml")  # MuJoCo's names clash within a kind alone
  ball_joint.write_text(
    own_ant.read_text().replace('name="hip_1"', 'name="ball"').replace('joint="hip_1"', 'joint="ball"')
  )
  robots.register(dataclasses.replace(robot, name="ball_joint", asset=ball_joint))
  robots.register(robot)
  robots.register(robot)  # the same robot again is no change
  edited = dataclasses.replace(robot, reset_noise_scale=0.2)
  with pytest.raises(ValueError, match=r"'ant_servo' is taken \(register\(robot, replace=True\) replaces it\)"):
    robots.register(edited)
  robots.register(edited, replace=True)
  assert robots.get("ant_servo") is edited


def test_an_env_step_other_than_the_tasks_warns(own_ant):
  with pytest.warns(
    UserWarning, match=r"ant_servo: an env step of 0.03 s \(frame_skip x timestep\), not the tasks' 0.05"
  ):
    robots.register(dataclasses.replace(_servo_ant(own_ant), frame_skip=3))


def test_make_takes_a_robot_object(own_ant):
  """A Robot passed to make is registered on the way; the config keeps its name (config.json stays JSON)."""
  import wdodge  # noqa: PLC0415

  env = wdodge.make("Direction-v0", num_worlds=1, robot=_servo_ant(own_ant))
  assert env.config.robot == "ant_servo" and env.robot == robots.get("ant_servo")


@pytest.mark.parametrize(
  ("field", "value", "accepted"),
  [
    ("name", "", "a non-empty str"),
    ("root_body", 3, "a non-empty str"),
    ("asset", None, "a str or os.PathLike path"),
    ("frame_skip", 0, "an int >= 1"),
    ("healthy_z_range", (0.9, 0.3), "a pair"),
    ("reset_noise_scale", -0.1, "a finite number >= 0"),
    ("noise_root", 1, "True or False"),
    ("action_scale", 0.0, "a finite number > 0 or None"),
    ("home_key", 3, "a keyframe name or None"),
  ],
)
def test_robot_fields_are_checked(field, value, accepted):
  with pytest.raises(ValueError, match=f"{field} must be {accepted}"):
    dataclasses.replace(_servo_ant("ant.xml"), **{field: value})


def test_entry_point_robot_loads_on_first_use(own_ant, tmp_path, monkeypatch):
  """An installed package naming a Robot in the wdodge.robots entry-point group: get(), the
  task configs and so the training scripts' --env.robot find it by name, with no import."""
  from wdodge.envs.config import DodgeBallConfig  # noqa: PLC0415

  (tmp_path / "my_robots.py").write_text(
    "from wdodge.robots import Robot\n"
    f"MINE = Robot(name='mine', asset={str(own_ant)!r}, root_body='torso', frame_skip=5,"
    " healthy_z_range=(0.2, 1.0), reset_noise_scale=0.1, noise_root=True)\n"
    "WRONG = Robot(name='other', asset='ant.xml', root_body='torso', frame_skip=5,"
    " healthy_z_range=(0.2, 1.0), reset_noise_scale=0.1, noise_root=True)\n"
  )
  entries = "mine = my_robots:MINE\nwrong = my_robots:WRONG\nmissing = my_robots:NOT_THERE\n"
  dist = tmp_path / "my_robots-0.1.dist-info"
  dist.mkdir()
  (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-robots\nVersion: 0.1\n")
  (dist / "entry_points.txt").write_text(f"[wdodge.robots]\n{entries}")
  monkeypatch.syspath_prepend(str(tmp_path))
  assert "mine" not in robots.ROBOTS and robots.available() == ["ant", "go1", "mine", "missing", "wrong"]
  assert DodgeBallConfig(robot="mine").robot == "mine"
  assert robots.get("mine").asset == str(own_ant) and "mine" in robots.ROBOTS
  with pytest.raises(
    ValueError, match="entry point wrong = 'my_robots:WRONG' of 'wdodge.robots' must be a Robot named"
  ):
    robots.get("wrong")
  with pytest.raises(ValueError, match="entry point missing = 'my_robots:NOT_THERE' .* does not load: .*NOT_THERE"):
    robots.get("missing")
  with pytest.raises(ValueError, match=r"robot must be one of \['ant', 'go1', 'mine', 'missing', 'wrong'\]"):
    robots.get("spot")
