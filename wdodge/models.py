"""The MJCF models, loaded from package data so an installed wheel finds them anywhere."""

import importlib.resources

import mujoco

_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


def _spec(filename: str) -> mujoco.MjSpec:
  with importlib.resources.as_file(importlib.resources.files("wdodge.mjcf") / filename) as path:
    return mujoco.MjSpec.from_file(str(path))


def _compile(spec: mujoco.MjSpec, cone: str) -> mujoco.MjModel:
  if cone not in _CONES:
    raise ValueError(f"cone must be one of {sorted(_CONES)}, got {cone!r}")
  spec.option.cone = _CONES[cone]
  return spec.compile()


def ant_model(cone: str = "pyramidal") -> mujoco.MjModel:
  """The Ant-v5 ant on a floor (direction task)."""
  return _compile(_spec("ant.xml"), cone)


def dodgeball_model(ball_radius: float = 0.15, cone: str = "pyramidal") -> mujoco.MjModel:
  """The ant plus one ball of ``ball_radius`` (m)."""
  if not ball_radius > 0.0:
    raise ValueError(f"ball_radius must be > 0, got {ball_radius!r}")
  spec = _spec("dodgeball.xml")
  spec.geom("ball_geom").size[0] = ball_radius
  return _compile(spec, cone)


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


def constraint_bound(mjm: mujoco.MjModel, geom_pairs, nconmax: int) -> int:
  """The most constraint rows a world can need: every contact at its pair's largest condim
  (pyramidal cones take 2 (condim - 1) rows, elliptic condim), every joint limit, equality
  and friction-loss row active at once."""
  rows_per_contact = 0
  for g1, g2 in geom_pairs:
    condim = max(mjm.geom_condim[g1], mjm.geom_condim[g2])
    pyramidal = mjm.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    rows_per_contact = max(rows_per_contact, int(2 * (condim - 1) if pyramidal and condim > 1 else condim))
  equality_rows = {mujoco.mjtEq.mjEQ_CONNECT: 3, mujoco.mjtEq.mjEQ_WELD: 6}
  rows = nconmax * rows_per_contact
  rows += int(mjm.jnt_limited.sum()) + int(mjm.tendon_limited.sum()) + int((mjm.dof_frictionloss > 0).sum())
  rows += sum(equality_rows.get(t, 1) for t in mjm.eq_type)
  return max(1, rows)
