"""Tests for kernels/dodgeball/respawn.py against a NumPy reference of the balls' shots."""

import mujoco
import numpy as np
import pytest
import warp as wp

from wdodge import models, robots
from wdodge.kernels import rng
from wdodge.kernels.dodgeball import respawn

_DEVICE = "cpu"
_TOL = 1e-5
_SENTINEL = -12345
# The dodge-ball layout: torso free joint, 8 hinges (15 qpos, 14 dofs), then B ball free joints.
_TORSO_QPOSADR, _TORSO_DOFADR, _BALL_QPOSADR, _BALL_DOFADR = 0, 0, 15, 14
_INT_PARAMS = ("respawn_period", "respawn_phase")
_PAIR_PARAMS = ("spawn_height", "spawn_arc")


def _assert_eq(a, b, name, tol=_TOL):
  np.testing.assert_allclose(a, b, atol=tol, rtol=tol, err_msg=f"mismatch: {name}")


def _ball_pos(b):
  return slice(15 + 7 * b, 18 + 7 * b)


def _ball_linvel(b):
  return slice(14 + 6 * b, 17 + 6 * b)


def _state(nworld: int, seed: int, num_balls: int = 1, all_due: bool = False, paper: bool = True) -> dict:
  """Random inputs; the balls' qpos and qvel slots are NaN, as the kernel must only write them.
  ``paper``: straight shots at the torso from a fixed distance at a fixed speed."""
  r = np.random.default_rng(seed)
  nq, nv = 15 + 7 * num_balls, 14 + 6 * num_balls
  qpos = r.uniform(-1.0, 1.0, (nworld, nq)).astype(np.float32)
  qpos[:, 0:2] = r.uniform(-5.0, 5.0, (nworld, 2))
  qpos[:, 2] = r.uniform(0.2, 1.0, nworld)
  qpos[:, 15:] = np.nan
  qvel = r.normal(size=(nworld, nv)).astype(np.float32)
  qvel[:, 14:] = np.nan
  period = r.choice([1, 2, 3, 5, 100], (nworld, num_balls)).astype(np.int32)
  phase = np.zeros((nworld, num_balls), np.int32) if paper else r.integers(0, 6, (nworld, num_balls)).astype(np.int32)
  step = r.integers(0, 12, nworld).astype(np.int32)
  step[r.random(nworld) < 0.25] = 0
  if all_due:
    period[:], phase[:] = 1, 0
  lo = r.uniform(0.2, 0.6, nworld)
  height = np.stack([lo, lo + r.uniform(0.0, 1.5, nworld)], axis=1).astype(np.float32)
  height[:3, 1] = height[:3, 0]  # an empty range: the height is exactly lo
  balls_spawned = r.integers(1, 10, nworld).astype(np.int32)
  balls_spawned[step == 0] = _SENTINEL  # restarts, never counts on from the old value
  arc = np.tile(np.array([0.0, 2.0 * np.pi], np.float32), (nworld, 1))
  spread = np.zeros(nworld, np.float32)
  state = {
    "respawn_period": period,
    "respawn_phase": phase,
    "spawn_distance": r.uniform(2.0, 6.0, nworld).astype(np.float32),
    "spawn_distance_spread": spread.copy(),
    "spawn_height": height,
    "spawn_arc": arc,
    "ball_speed": r.uniform(0.5, 8.0, nworld).astype(np.float32),
    "ball_speed_spread": spread.copy(),
    "lead_aim": np.zeros(nworld, bool),
    "aim_noise": spread.copy(),
    "ball_gravity": spread.copy(),
    "step_count": step,
    "qpos": qpos,
    "qvel": qvel,
    "ball_status": np.full((nworld, num_balls), _SENTINEL, dtype=np.int32),
    "ball_spawned": np.ones((nworld, num_balls), bool),
    "balls_spawned": balls_spawned,
    "hits": r.integers(0, 5, nworld).astype(np.int32),
  }
  if not paper:
    state["spawn_distance_spread"] = r.choice([0.0, 2.0], nworld).astype(np.float32)
    state["ball_speed_spread"] = r.choice([0.0, 3.0], nworld).astype(np.float32)
    start = r.uniform(-np.pi, np.pi, nworld)
    state["spawn_arc"] = np.stack([start, start + r.uniform(0.1, 2.0 * np.pi, nworld)], axis=1).astype(np.float32)
    state["lead_aim"] = r.random(nworld) < 0.5
    state["aim_noise"] = r.choice([0.0, 0.5], nworld).astype(np.float32)
    state["ball_gravity"] = r.choice([0.0, 9.81], nworld).astype(np.float32)
  return state


def _dtype(name: str, value: np.ndarray):
  return wp.vec2 if name in _PAIR_PARAMS else wp.bool if value.dtype == bool else wp.dtype_from_numpy(value.dtype)


def _run(state: dict, states: wp.array, launch_dt: float = 0.01) -> dict:
  """Runs respawn_balls on copies of ``state``, advancing ``states`` (the worlds' rng)."""
  arrays = {name: wp.array(value, dtype=_dtype(name, value), device=_DEVICE) for name, value in state.items()}
  respawn.respawn_balls(
    _TORSO_QPOSADR, _TORSO_DOFADR, _BALL_QPOSADR, _BALL_DOFADR, launch_dt,
    respawn.make_shots(arrays), arrays["step_count"], states, arrays["qpos"],
    arrays["qvel"], arrays["ball_status"], arrays["ball_spawned"], arrays["balls_spawned"], arrays["hits"],
  )  # fmt: skip
  return {name: array.numpy() for name, array in arrays.items()}


def _seeded(seed: int, nworld: int) -> wp.array:
  states = wp.zeros(nworld, dtype=wp.uint32, device=_DEVICE)
  rng.seed_worlds(states, seed)
  return states


def lead_time(offset, velocity, speed):
  """NumPy lead_time, float64: the smallest t > 0 with |offset + velocity t| = speed t, or -1."""
  a = velocity @ velocity - speed**2
  b = 2.0 * offset @ velocity
  c = offset @ offset
  roots = np.roots([a, b, c]) if abs(a) > 1e-6 * speed**2 else np.array([-c / b]) if b != 0 else np.array([])
  positive = [t.real for t in np.atleast_1d(roots) if abs(t.imag) < 1e-9 and t.real > 0]
  return min(positive) if positive else -1.0


def _reference(state: dict, ref_rng, launch_dt: float = 0.01) -> dict:
  """NumPy respawn, replaying the kernel's draws world by world, ball by ball."""
  out = {name: value.copy() for name, value in state.items()}
  nworld, num_balls = state["respawn_period"].shape
  for w in range(nworld):
    world_rng = ref_rng(state["rng"][w : w + 1])
    draw = lambda world_rng=world_rng: float(world_rng.randf()[0])
    step = state["step_count"][w]
    if step == 0:
      out["balls_spawned"][w] = 0
      out["hits"][w] = 0
    torso = state["qpos"][w, 0:3].astype(np.float64)
    torso_velocity = np.array([state["qvel"][w, 0], state["qvel"][w, 1], 0.0])
    for b in range(num_balls):
      period, phase = state["respawn_period"][w, b], state["respawn_phase"][w, b]
      due = period > 0 and step >= phase and (step - phase) % period == 0
      out["ball_spawned"][w, b] = due
      if not due:
        if step == 0:
          out["ball_status"][w, b] = respawn.WAITING
          out["qpos"][w, _ball_pos(b)] = [torso[0], torso[1], respawn.PARK_HEIGHT + 2.0 * b]
          out["qvel"][w, 14 + 6 * b : 20 + 6 * b] = 0.0
        continue
      arc = state["spawn_arc"][w]
      bearing = arc[0] + np.float32(draw()) * (arc[1] - arc[0])
      lo, hi = state["spawn_height"][w]
      height = lo + np.float32(draw()) * (hi - lo)
      r, speed = state["spawn_distance"][w], state["ball_speed"][w]
      if state["spawn_distance_spread"][w] > 0:
        r = r + draw() * state["spawn_distance_spread"][w]
      if state["ball_speed_spread"][w] > 0:
        speed = speed + draw() * state["ball_speed_spread"][w]
      start = np.array([torso[0] + r * np.cos(bearing), torso[1] + r * np.sin(bearing), height])
      aim = torso.copy()
      if state["lead_aim"][w]:
        t = lead_time(torso - start, torso_velocity, speed)
        if t > 0:
          aim = torso + t * torso_velocity
      if state["aim_noise"][w] > 0:
        radius = state["aim_noise"][w] * np.sqrt(draw())
        angle = draw() * 2.0 * np.pi
        aim = aim + [radius * np.cos(angle), radius * np.sin(angle), 0.0]
      distance = np.linalg.norm(aim - start)
      velocity = speed * (aim - start) / distance
      velocity[2] += 0.5 * state["ball_gravity"][w] * (distance / speed + launch_dt)
      out["qpos"][w, _ball_pos(b)] = start
      out["qpos"][w, 18 + 7 * b : 22 + 7 * b] = [1.0, 0.0, 0.0, 0.0]
      out["qvel"][w, _ball_linvel(b)] = velocity
      out["qvel"][w, 17 + 6 * b : 20 + 6 * b] = 0.0
      out["ball_status"][w, b] = respawn.IN_FLIGHT
      out["balls_spawned"][w] += 1
    out["rng"][w] = world_rng.state[0]
  return out


def _check_against_reference(state, seed, warp_rng, tol=_TOL):
  nworld = len(state["step_count"])
  states = _seeded(seed, nworld)
  out = _run(state, states)
  ref = _reference({**state, "rng": warp_rng.seeded(seed, nworld).state}, warp_rng)
  due = ref["ball_spawned"]
  touched = due | ((state["step_count"] == 0)[:, None])  # shot, or parked at an episode's start
  num_balls = due.shape[1]
  for b in range(num_balls):
    for name, width, first in (("qpos", 7, 15), ("qvel", 6, 14)):
      cols = slice(first + width * b, first + width * (b + 1))
      np.testing.assert_array_equal(out[name][~touched[:, b], cols], state[name][~touched[:, b], cols],
                                    err_msg=f"{name} of ball {b} changed in a world where it is not due")  # fmt: skip
      assert np.isfinite(out[name][due[:, b], cols][:, :3]).all(), f"{name} of ball {b} not written where due"
  np.testing.assert_array_equal(out["qpos"][:, :15], state["qpos"][:, :15], err_msg="ant qpos changed")
  np.testing.assert_array_equal(out["qvel"][:, :14], state["qvel"][:, :14], err_msg="ant qvel changed")
  finite = np.isfinite(ref["qpos"])
  np.testing.assert_array_equal(np.isfinite(out["qpos"]), finite)
  _assert_eq(out["qpos"][finite], ref["qpos"][finite], "qpos", tol)
  finite = np.isfinite(ref["qvel"])
  _assert_eq(out["qvel"][finite], ref["qvel"][finite], "qvel", tol)
  for name in ("ball_status", "ball_spawned", "balls_spawned", "hits"):
    np.testing.assert_array_equal(out[name], ref[name], err_msg=f"mismatch: {name}")
  np.testing.assert_array_equal(states.numpy(), ref["rng"], err_msg="draws differ")
  return out, ref


def test_respawn_matches_reference(warp_rng):
  """One ball shot the paper's way: two draws per shot (bearing, height), none elsewhere."""
  state = _state(48, seed=1)
  due = state["step_count"] % state["respawn_period"][:, 0] == 0
  assert due.any() and not due.all() and (due & (state["step_count"] > 0)).any()
  _, ref = _check_against_reference(state, 7, warp_rng)
  draws = warp_rng.seeded(7, 48)
  draws.randf(due), draws.randf(due)
  np.testing.assert_array_equal(ref["rng"], draws.state)


@pytest.mark.parametrize("num_balls", [2, 5])
def test_multi_ball_schedule_and_shots_match_reference(warp_rng, num_balls):
  """Per-ball periods and phases, ranges, arcs, lead aim, aim noise and gravity mixed over worlds."""
  state = _state(40, seed=2 + num_balls, num_balls=num_balls, paper=False)
  out, ref = _check_against_reference(state, 3, warp_rng, tol=2e-4)
  due = ref["ball_spawned"]
  assert due.any(axis=1).any() and (due.sum(axis=1) >= 2).any() and (~due).any(), "schedule not exercised"
  assert (ref["ball_status"] == respawn.WAITING).any() and state["lead_aim"][due.any(axis=1)].any()


def test_schedule():
  """Ball b of a world is shot at step phase + k period (k >= 0) and waits, unseen, before its first shot."""
  nworld, num_balls, steps = 3, 3, 40
  state = _state(nworld, seed=4, num_balls=num_balls)
  state["respawn_period"][:] = [[10, 7, 25], [1, 3, 100], [4, 4, 4]]
  state["respawn_phase"][:] = [[0, 3, 30], [0, 5, 0], [1, 2, 3]]
  states = _seeded(0, nworld)
  shots = []
  for step in range(steps):
    state["step_count"][:] = step
    out = _run(state, states)
    shots.append(out["ball_spawned"])
    if step == 0:
      np.testing.assert_array_equal(out["ball_status"], [[0, 2, 2], [0, 2, 0], [2, 2, 2]])
    state.update(qpos=out["qpos"], qvel=out["qvel"], ball_status=out["ball_status"], balls_spawned=out["balls_spawned"])
  shots = np.array(shots)  # (steps, N, B)
  t = np.arange(steps)[:, None, None]
  period, phase = state["respawn_period"][None], state["respawn_phase"][None]
  np.testing.assert_array_equal(shots, (t >= phase) & ((t - phase) % period == 0))
  np.testing.assert_array_equal(out["balls_spawned"], shots.sum(axis=(0, 2)))


def test_waiting_balls_are_parked_at_rest():
  state = _state(6, seed=5, num_balls=2)
  state["step_count"][:] = 0
  state["respawn_phase"][:, 1] = 10
  out = _run(state, _seeded(1, 6))
  np.testing.assert_array_equal(out["ball_status"][:, 1], respawn.WAITING)
  np.testing.assert_allclose(out["qpos"][:, 22:24], state["qpos"][:, 0:2])
  np.testing.assert_allclose(out["qpos"][:, 24], respawn.PARK_HEIGHT + 2.0)
  np.testing.assert_array_equal(out["qvel"][:, 20:26], 0.0)


def test_respawn_geometry():
  """The paper's shot, independent of the random stream."""
  nworld = 64
  state = _state(nworld, seed=2, all_due=True)
  out = _run(state, _seeded(11, nworld))

  torso = state["qpos"][:, 0:3].astype(np.float64)
  ball = out["qpos"][:, _ball_pos(0)].astype(np.float64)
  velocity = out["qvel"][:, _ball_linvel(0)].astype(np.float64)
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
  state["ball_status"][:, 0] = [1, 1, 0, 1, 0, 1, 1, 0, 1, 1, 0, 1]
  out = _run(state, _seeded(0, nworld))
  np.testing.assert_array_equal(out["ball_status"][:, 0], [0, 0, 0, 1, 0, 1, 0, 0, 1, 0, 0, 0])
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


def test_arc_and_ranges_bound_the_shots():
  nworld = 512
  state = _state(nworld, seed=6, all_due=True)
  state["spawn_arc"][:] = [np.pi / 2, np.pi]
  state["spawn_distance"][:], state["spawn_distance_spread"][:] = 3.0, 2.0
  state["ball_speed"][:], state["ball_speed_spread"][:] = 4.0, 2.0
  out = _run(state, _seeded(2, nworld))
  offset = out["qpos"][:, 15:17].astype(np.float64) - state["qpos"][:, 0:2]
  bearing = np.arctan2(offset[:, 1], offset[:, 0])
  distance = np.linalg.norm(offset, axis=1)
  speed = np.linalg.norm(out["qvel"][:, 14:17], axis=1)
  for name, value, lo, hi in (("bearing", bearing, np.pi / 2, np.pi), ("distance", distance, 3.0, 5.0),
                              ("speed", speed, 4.0, 6.0)):  # fmt: skip
    assert value.min() >= lo - 1e-4 and value.max() <= hi + 1e-4, name
    assert value.min() < lo + 0.1 * (hi - lo) and value.max() > hi - 0.1 * (hi - lo), f"{name} does not fill its range"


@pytest.mark.parametrize("nworld", [7, 33])
def test_seed_reproduces(nworld):
  state = _state(nworld, seed=5, all_due=True)
  first = _run(state, _seeded(21, nworld))
  second = _run(state, _seeded(21, nworld))
  other = _run(state, _seeded(22, nworld))
  for name in first:
    np.testing.assert_array_equal(first[name], second[name], err_msg=f"{name} differs under the same seed")
  assert (first["qpos"][:, _ball_pos(0)] != other["qpos"][:, _ball_pos(0)]).any(axis=1).all()

  # A second respawn from the advanced streams draws new balls.
  states = _seeded(21, nworld)
  _run(state, states)
  again = _run(state, states)
  assert (again["qpos"][:, _ball_pos(0)] != first["qpos"][:, _ball_pos(0)]).any(axis=1).all()


def test_lead_time_meets_the_target():
  """lead_time against the quadratic's closed form, including targets the ball cannot catch."""
  cases = [  # offset, velocity, speed
    ((5.0, 0.0, 0.0), (0.0, 1.0, 0.0), 2.0),  # crossing: one positive root
    ((5.0, 0.0, 0.0), (-1.0, 0.0, 0.0), 2.0),  # coming closer
    ((5.0, 0.0, 0.0), (1.0, 0.0, 0.0), 2.0),  # running away, slower than the ball
    ((5.0, 0.0, 0.0), (3.0, 0.0, 0.0), 2.0),  # running away faster: none
    ((5.0, 0.0, 0.0), (-3.0, 0.5, 0.0), 2.0),  # faster, but coming closer: two roots, the first
    ((5.0, 0.0, 0.0), (0.0, 2.5, 0.0), 2.0),  # faster, crossing: none
    ((5.0, 0.0, 0.0), (2.0, 0.0, 0.0), 2.0),  # as fast, running away: none
    ((5.0, 0.0, 0.0), (-2.0, 0.0, 0.0), 2.0),  # as fast, coming closer: the linear root
    ((3.0, -4.0, -0.4), (0.3, 0.2, 0.0), 6.0),
  ]
  offset = wp.array([c[0] for c in cases], dtype=wp.vec3, device=_DEVICE)
  velocity = wp.array([c[1] for c in cases], dtype=wp.vec3, device=_DEVICE)
  speed = wp.array([c[2] for c in cases], dtype=float, device=_DEVICE)
  t = wp.zeros(len(cases), dtype=float, device=_DEVICE)
  wp.launch(_lead_time_kernel, dim=len(cases), inputs=[offset, velocity, speed], outputs=[t], device=_DEVICE)
  expected = [lead_time(np.array(o), np.array(v), s) for o, v, s in cases]
  _assert_eq(t.numpy(), expected, "lead time", tol=1e-4)
  assert [e > 0 for e in expected] == [True, True, True, False, True, False, False, True, True]
  np.testing.assert_allclose(expected[:2], [np.sqrt(25.0 / 3.0), 5.0 / 3.0], rtol=1e-9)
  for (o, v, s), time in zip(cases, expected):  # where it meets, the ball and the target are one
    if time > 0:
      np.testing.assert_allclose(np.linalg.norm(np.add(o, np.multiply(v, time))), s * time, rtol=1e-6)


@wp.kernel
def _lead_time_kernel(
  offset: wp.array(dtype=wp.vec3), velocity: wp.array(dtype=wp.vec3), speed: wp.array(dtype=float),
  t_out: wp.array(dtype=float),
):  # fmt: skip
  i = wp.tid()
  t_out[i] = respawn.lead_time(offset[i], velocity[i], speed[i])


def test_lead_aim_hits_a_target_walking_straight():
  """A shot led at a torso walking at constant velocity passes through it (up to float32)."""
  nworld = 32
  state = _state(nworld, seed=8, all_due=True)
  state["lead_aim"][:] = True
  r = np.random.default_rng(0)
  state["qvel"][:, 0:2] = r.uniform(-1.5, 1.5, (nworld, 2))
  state["ball_speed"][:] = r.uniform(2.0, 8.0, nworld)
  out = _run(state, _seeded(3, nworld))
  torso, v = state["qpos"][:, 0:3].astype(np.float64), np.c_[state["qvel"][:, 0:2], np.zeros(nworld)]
  ball, u = out["qpos"][:, 15:18].astype(np.float64), out["qvel"][:, 14:17].astype(np.float64)
  times = np.linspace(0.0, 20.0, 200_001)
  gap = np.linalg.norm((ball - torso)[:, None] + (u - v)[:, None] * times[None, :, None], axis=2)
  assert gap.min(axis=1).max() < 2e-3, gap.min(axis=1)


@pytest.mark.parametrize("robot", ["ant", "go1"])
def test_ballistic_launch_reaches_the_aim_point_in_mujoco(robot):
  """Lobbed shots, integrated by MuJoCo C with the ball's weight applied as the env applies
  it, pass through the aim point after the straight flight's time (within one substep's travel)."""
  mjm = models.scene(robots.get(robot), ball_radius=0.15, num_balls=2)
  ball_body, ball_qposadr = mjm.body("ball0").id, mjm.jnt_qposadr[mjm.body("ball0").jntadr[0]]
  ball_dofadr = mjm.jnt_dofadr[mjm.body("ball0").jntadr[0]]
  nworld, dt = 6, float(mjm.opt.timestep)
  mjm.geom_contype[:], mjm.geom_conaffinity[:] = 0, 0  # the flight alone: nothing to hit
  r = np.random.default_rng(9)
  qpos = np.tile(mjm.qpos0, (nworld, 1)).astype(np.float32)
  qpos[:, 0:2] = r.uniform(-2.0, 2.0, (nworld, 2))
  qvel = np.zeros((nworld, mjm.nv), np.float32)
  qvel[:, 0:2] = r.uniform(-1.0, 1.0, (nworld, 2))
  arrays = {
    "respawn_period": np.ones((nworld, 2), np.int32), "respawn_phase": np.zeros((nworld, 2), np.int32),
    "spawn_distance": np.full(nworld, 5.0, np.float32), "spawn_distance_spread": np.zeros(nworld, np.float32),
    "spawn_height": np.tile(np.float32([0.3, 0.9]), (nworld, 1)), "spawn_arc": np.tile(np.float32([0, 6]), (nworld, 1)),
    "ball_speed": np.float32([2, 3, 4, 5, 6, 8]), "ball_speed_spread": np.zeros(nworld, np.float32),
    "lead_aim": np.array([False, True] * 3), "aim_noise": np.zeros(nworld, np.float32),
    "ball_gravity": np.float32([9.81, 9.81, 9.81, 3.0, 9.81, 20.0]),
  }  # fmt: skip
  params = {k: wp.array(v, dtype=_dtype(k, v), device=_DEVICE) for k, v in arrays.items()}
  qpos_wp, qvel_wp = wp.array(qpos, dtype=float, device=_DEVICE), wp.array(qvel, dtype=float, device=_DEVICE)
  status = wp.zeros((nworld, 2), dtype=int, device=_DEVICE)
  respawn.respawn_balls(
    *robots.get(robot).root(mjm), ball_qposadr, ball_dofadr, dt, respawn.make_shots(params),
    wp.zeros(nworld, dtype=int, device=_DEVICE),
    _seeded(4, nworld), qpos_wp, qvel_wp, status, wp.zeros((nworld, 2), dtype=wp.bool, device=_DEVICE),
    wp.zeros(nworld, dtype=int, device=_DEVICE), wp.zeros(nworld, dtype=int, device=_DEVICE),
  )  # fmt: skip
  xfrc = wp.zeros((nworld, mjm.nbody), dtype=wp.spatial_vector, device=_DEVICE)
  respawn.apply_ball_gravity(ball_body, float(mjm.body_mass[ball_body]), params["ball_gravity"], status, xfrc)
  qpos, qvel, xfrc = qpos_wp.numpy(), qvel_wp.numpy(), xfrc.numpy()

  root_qposadr, _ = robots.get(robot).root(mjm)
  data = mujoco.MjData(mjm)
  for w in range(nworld):
    for b in range(2):
      adr = ball_qposadr + 7 * b
      dofadr = ball_dofadr + 6 * b
      start, velocity = qpos[w, adr : adr + 3].astype(np.float64), qvel[w, dofadr : dofadr + 3]
      torso, torso_velocity = qpos[w, root_qposadr : root_qposadr + 3], np.r_[qvel[w, 0:2], 0.0]
      t = lead_time(torso - start, torso_velocity, arrays["ball_speed"][w]) if arrays["lead_aim"][w] else -1.0
      aim = torso + max(t, 0.0) * torso_velocity
      flight = np.linalg.norm(aim - start) / arrays["ball_speed"][w]
      mujoco.mj_resetData(mjm, data)
      data.qpos[:], data.qvel[:] = qpos[w], 0.0
      data.qvel[ball_dofadr + 6 * b : ball_dofadr + 6 * b + 3] = velocity
      data.xfrc_applied[:] = xfrc[w]
      path = []
      for _ in range(int(np.ceil(flight / dt)) + 2):
        mujoco.mj_step(mjm, data)
        path.append(data.qpos[adr : adr + 3].copy())
      path = np.array(path)
      assert path[:, 2].max() > max(start[2], aim[2]) + 0.1, "not lobbed"
      miss = np.linalg.norm(path - aim, axis=1)
      step_travel = np.linalg.norm(velocity) * dt + arrays["ball_gravity"][w] * flight * dt
      assert miss.min() < step_travel, (w, b, miss.min(), step_travel)
      assert abs(np.argmin(miss) + 1 - flight / dt) <= 1.0, "reached the aim point at another time"


def test_balls_in_flight_and_hit_fall_and_waiting_ones_float():
  """A ball that hit keeps its flight's weight (its world's ball_gravity); only a waiting ball is weightless."""
  status = np.array(
    [[respawn.IN_FLIGHT, respawn.HIT, respawn.WAITING], [respawn.HIT, respawn.WAITING, respawn.IN_FLIGHT]]
  )
  gravity, mass, first_ball, nbody = np.float32([9.81, 3.0]), 0.25, 2, 6
  xfrc = wp.array(np.full((2, nbody, 6), 7.0, np.float32), dtype=wp.spatial_vector, device=_DEVICE)
  respawn.apply_ball_gravity(
    first_ball, mass, wp.array(gravity, dtype=float, device=_DEVICE), wp.array(status, dtype=int, device=_DEVICE), xfrc
  )
  expected = np.full((2, nbody, 6), 7.0, np.float32)  # other bodies' forces untouched
  balls = slice(first_ball, first_ball + status.shape[1])
  expected[:, balls] = 0.0
  expected[:, balls, 2] = np.where(status == respawn.WAITING, 0.0, -mass * gravity[:, None])
  np.testing.assert_allclose(xfrc.numpy(), expected, rtol=1e-6)
