"""The vendored Unitree Go1 (mjcf/go1/): loads from package data, stands on its home keyframe
under mujoco-warp, agrees with MuJoCo C, and is hit by the ball the dodge-ball task adds."""

import importlib.resources

import mujoco
import mujoco_warp as mjw
import numpy as np
import pytest

from wdodge import models, robots

_PRIMITIVES = [mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER,
               mujoco.mjtGeom.mjGEOM_BOX]  # fmt: skip


def _model(filename: str) -> mujoco.MjModel:
  # The folder, not the file: the XML finds its meshes (assets/) beside it.
  with importlib.resources.as_file(importlib.resources.files("wdodge.mjcf") / "go1") as folder:
    return mujoco.MjModel.from_xml_path(str(folder / filename))


@pytest.fixture(scope="module")
def go1() -> mujoco.MjModel:
  return _model("go1.xml")


def _home_data(mjm: mujoco.MjModel, ctrl: np.ndarray) -> list[mujoco.MjData]:
  """One MjData a row of ``ctrl`` (nworld, nu), each at the home keyframe."""
  datas = []
  for row in ctrl:
    d = mujoco.MjData(mjm)
    mujoco.mj_resetDataKeyframe(mjm, d, mjm.key("home").id)
    d.ctrl[:] = row
    mujoco.mj_forward(mjm, d)
    datas.append(d)
  return datas


def _warp_data(mjm: mujoco.MjModel, datas: list[mujoco.MjData], nconmax: int = 32, njmax: int = 128) -> mjw.Data:
  d = mjw.put_data(mjm, datas[0], nworld=len(datas), nconmax=nconmax, njmax=njmax)
  for field in ("qpos", "qvel", "ctrl"):
    getattr(d, field).assign(np.stack([getattr(x, field) for x in datas]).astype(np.float32))
  return d


def test_collision_is_primitive_and_actuators_are_menagerie_position_servos(go1):
  floor = go1.geom("floor").id
  colliding = [g for g in range(go1.ngeom) if go1.geom_contype[g] or go1.geom_conaffinity[g]]
  robot = [g for g in colliding if g != floor]
  assert go1.geom_conaffinity[floor] == 1
  assert np.isin(go1.geom_type[robot], _PRIMITIVES).all()
  assert (go1.geom_contype[robot] == 1).all() and (go1.geom_conaffinity[robot] == 0).all()  # no self-collision
  meshes = go1.geom_type == mujoco.mjtGeom.mjGEOM_MESH
  assert meshes.sum() == 13 and not go1.geom_contype[meshes].any() and not go1.geom_conaffinity[meshes].any()
  assert (go1.nq, go1.nv, go1.nu) == (19, 18, 12)
  joints = go1.actuator_trnid[:, 0]
  np.testing.assert_array_equal(go1.actuator_ctrlrange, go1.jnt_range[joints])
  np.testing.assert_array_equal(go1.actuator_gainprm[:, 0], 100.0)  # kp
  np.testing.assert_array_equal(go1.actuator_biasprm[:, :3], [[0.0, -100.0, 0.0]] * go1.nu)
  knee = np.array(["calf" in go1.actuator(i).name for i in range(go1.nu)])
  np.testing.assert_array_equal(go1.actuator_forcerange[:, 1], np.where(knee, 35.55, 23.7))


def test_mujoco_warp_holds_the_home_pose_upright(go1):
  """Two worlds, 1.5 s of ctrl = the keyframe's joint positions: the trunk settles and stays level."""
  key = go1.key("home")
  m = mjw.put_model(go1)
  d = _warp_data(go1, _home_data(go1, np.stack([key.ctrl] * 2)))
  trunk = go1.body("trunk").id
  heights, up_z = [], []
  for _ in range(int(1.5 / go1.opt.timestep)):
    mjw.step(m, d)
    heights.append(d.xpos.numpy()[:, trunk, 2])
    up_z.append(d.xmat.numpy()[:, trunk, 2, 2])  # world z of the trunk's z axis
  heights, up_z = np.array(heights), np.array(up_z)
  assert np.isfinite(heights).all()
  assert ((heights > 0.24) & (heights < 0.28)).all(), (heights.min(), heights.max())
  assert (up_z > 0.999).all(), up_z.min()
  last_half_second = heights[-int(0.5 / go1.opt.timestep) :]
  assert np.ptp(last_half_second, axis=0).max() < 1e-3  # settled: under a millimetre


def test_mujoco_warp_matches_mujoco_c_through_foot_contacts(go1):
  """Three worlds, 0.25 s of joint targets off the home pose, feet on the floor throughout."""
  rng = np.random.default_rng(0)
  low, high = go1.actuator_ctrlrange.T
  ctrl = np.clip(go1.key("home").ctrl + rng.uniform(-0.3, 0.3, (3, go1.nu)), low, high)
  datas = _home_data(go1, ctrl)
  m = mjw.put_model(go1)
  d = _warp_data(go1, datas)
  fewest_contacts = go1.ngeom
  for _ in range(50):
    mjw.step(m, d)
    for x in datas:
      mujoco.mj_step(go1, x)
      fewest_contacts = min(fewest_contacts, x.ncon)
  assert fewest_contacts >= 2  # the comparison runs through foot contacts at every step
  qpos = d.qpos.numpy()
  for w, x in enumerate(datas):
    np.testing.assert_allclose(qpos[w], x.qpos, atol=1e-4)  # measured: 8e-6


def test_a_ball_shot_at_the_trunk_touches_its_collision_geoms():
  mjm = models.scene(robots.get("go1"), ball_radius=0.15)
  trunk = mjm.body("trunk").id
  (data,) = _home_data(mjm, mjm.key("home").ctrl[None])
  ball = mjm.jnt_qposadr[mjm.joint("ball_root").id]
  data.qpos[ball : ball + 3] = [0.0, -1.0, 0.27]  # level with the trunk, 1 m to its right
  data.qvel[mjm.jnt_dofadr[mjm.joint("ball_root").id] + 1] = 5.0  # m/s towards it
  m = mjw.put_model(mjm)
  d = _warp_data(mjm, [data])
  ball_geom = mjm.geom("ball_geom").id
  hit_bodies = set()
  for _ in range(int(0.4 / mjm.opt.timestep)):
    mjw.step(m, d)
    geoms = d.contact.geom.numpy()[: d.nacon.numpy()[0]]
    for pair in geoms[(geoms == ball_geom).any(axis=1)]:
      hit_bodies.add(mjm.geom_bodyid[pair[pair != ball_geom][0]])
  assert trunk in hit_bodies  # the trunk's own collision geoms, not only a hip's
  assert all(mjm.body_rootid[b] == trunk for b in hit_bodies)  # and nothing else: it flies 0.12 m above the floor
