"""The MJCF scenes: a robot's asset from package data, plus what a task adds to it.

Assets load through ``importlib.resources``, so an installed wheel finds them anywhere.
"""

import mujoco

from wdodge.robots import Robot

_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}
BALL_MASS = 0.5  # kg


def add_ball(spec: mujoco.MjSpec, radius: float) -> None:
  """The dodge-ball's ball: a sphere on an undamped free joint whose gravity is compensated
  (``gravcomp``), so between contacts it flies in a straight line at constant speed. It has
  both collision bits, so it collides with every robot geom (contype 1) and the floor."""
  if not radius > 0.0:
    raise ValueError(f"ball_radius must be > 0, got {radius!r}")
  body = spec.worldbody.add_body(name="ball", pos=[0.0, -5.0, 0.75], gravcomp=1.0)
  body.add_freejoint(name="ball_root")
  body.add_geom(
    name="ball_geom", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0.0, 0.0], mass=BALL_MASS,
    contype=1, conaffinity=1, condim=3, margin=0.0, rgba=[0.9, 0.1, 0.1, 1.0],
  )  # fmt: skip


def scene(robot: Robot, cone: str | None = None, ball_radius: float | None = None) -> mujoco.MjModel:
  """``robot`` on its floor, with the ball where ``ball_radius`` is given, compiled.
  ``cone`` None keeps the asset's friction cone."""
  spec = robot.spec()
  if ball_radius is not None:
    add_ball(spec, ball_radius)
  if cone is not None:
    if cone not in _CONES:
      raise ValueError(f"cone must be one of {sorted(_CONES)} or None, got {cone!r}")
    spec.option.cone = _CONES[cone]
  return spec.compile()


# The most contacts mujoco-warp's narrow phase writes for one geom pair (its
# collision_primitive.py, 3.17): spheres touch in one point, capsule pairs in two, a plane
# under a cylinder or mesh in four and under a box in eight (all corners, when buried); a
# box pair clips to eight. Other pairs go through the general convex path, bounded by
# MuJoCo's mjMAXCONPAIR.
_G = mujoco.mjtGeom
_PAIR_CONTACTS = {
  frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE]): 2,
  frozenset([_G.mjGEOM_CAPSULE]): 2,
  frozenset([_G.mjGEOM_CAPSULE, _G.mjGEOM_BOX]): 2,
  frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_ELLIPSOID]): 1,
  frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_CYLINDER]): 4,
  frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_MESH]): 4,
  frozenset([_G.mjGEOM_PLANE, _G.mjGEOM_BOX]): 8,
  frozenset([_G.mjGEOM_BOX]): 8,
}


def pair_contacts(type1: int, type2: int) -> int:
  """The most contacts one pair of geoms of these types can make in a physics step."""
  if _G.mjGEOM_SPHERE in (type1, type2):
    return 1
  return _PAIR_CONTACTS.get(frozenset([type1, type2]), mujoco.mjMAXCONPAIR)


def contact_bound(mjm: mujoco.MjModel, geom_pairs) -> int:
  """The most contacts a world can hold: the sum over the pairs that may collide
  (``geom_pairs`` (npair, 2), mujoco-warp's ``nxn_geom_pair_filtered``) of each pair's most."""
  return max(1, sum(pair_contacts(mjm.geom_type[g1], mjm.geom_type[g2]) for g1, g2 in geom_pairs))


def constraint_bound(mjm: mujoco.MjModel, geom_pairs) -> int:
  """The most constraint rows a world can need: every pair at its most contacts, each with
  its condim's rows (pyramidal cones take 2 (condim - 1), elliptic condim), and every joint
  limit, tendon limit, friction-loss and equality row active at once."""
  pyramidal = mjm.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
  rows = 0
  for g1, g2 in geom_pairs:
    condim = int(max(mjm.geom_condim[g1], mjm.geom_condim[g2]))
    per_contact = 2 * (condim - 1) if pyramidal and condim > 1 else condim
    rows += pair_contacts(mjm.geom_type[g1], mjm.geom_type[g2]) * per_contact
  equality_rows = {mujoco.mjtEq.mjEQ_CONNECT: 3, mujoco.mjtEq.mjEQ_WELD: 6}
  rows += int(mjm.jnt_limited.sum()) + int(mjm.tendon_limited.sum()) + int((mjm.dof_frictionloss > 0).sum())
  rows += sum(equality_rows.get(t, 1) for t in mjm.eq_type)
  return max(1, rows)
