"""Ball respawn: each ball's schedule, its spawn point around the robot, its aim and its launch.

One thread per world loops over the world's balls in order, so that they draw from the
world's random stream one after another (ball 0 first): with one ball aimed at the
robot's position, the draws are the paper's (a bearing, then a height).
"""

import warp as wp

wp.set_module_options({"enable_backward": False})

IN_FLIGHT, HIT, WAITING = 0, 1, 2  # ball_status: shot and not yet hit, hit this flight, not yet shot this episode
PARK_HEIGHT = 100.0  # m: a waiting ball floats this high (plus 2 m per ball), out of every robot's way


@wp.struct
class Shots:
  """When and how each world shoots its balls: views of the env's per-world parameters
  (``env.params``, written by ``set_params``), periods and phases (N, B), heights and arcs
  (N,) of vec2 pairs, the rest (N,)."""

  respawn_period: wp.array2d(dtype=int)
  respawn_phase: wp.array2d(dtype=int)
  spawn_distance: wp.array(dtype=float)
  spawn_distance_spread: wp.array(dtype=float)
  spawn_height: wp.array(dtype=wp.vec2)
  spawn_arc: wp.array(dtype=wp.vec2)
  ball_speed: wp.array(dtype=float)
  ball_speed_spread: wp.array(dtype=float)
  lead_aim: wp.array(dtype=wp.bool)
  aim_noise: wp.array(dtype=float)
  ball_gravity: wp.array(dtype=float)


def make_shots(params: dict[str, wp.array]) -> Shots:
  """The Shots of ``params``, which holds (at least) an array of each of its fields' names."""
  shots = Shots()
  for name in Shots.vars:
    setattr(shots, name, params[name])
  return shots


@wp.func
def lead_time(offset: wp.vec3, velocity: wp.vec3, speed: float) -> float:
  """Smallest t > 0 with |offset + velocity t| = speed t: when a ball flying straight at
  ``speed`` from the origin meets a target at ``offset`` moving at constant ``velocity``;
  -1 where it never does."""
  a = wp.dot(velocity, velocity) - speed * speed
  b = 2.0 * wp.dot(offset, velocity)
  c = wp.dot(offset, offset)
  if wp.abs(a) <= 1.0e-6 * speed * speed:  # as fast as the ball: one root, b t + c = 0
    if b < 0.0:
      return -c / b
    return -1.0
  disc = b * b - 4.0 * a * c
  if disc < 0.0:
    return -1.0
  root = wp.sqrt(disc)
  t0 = (-b - root) / (2.0 * a)
  t1 = (-b + root) / (2.0 * a)
  first = wp.min(t0, t1)
  if first > 0.0:
    return first
  last = wp.max(t0, t1)
  if last > 0.0:
    return last
  return -1.0


@wp.func
def _uniform(rng: wp.uint32, lo: float, spread: float):
  """lo + U(0, 1) spread, drawing only where spread > 0 (the paper's fixed values draw nothing)."""
  if spread > 0.0:
    return lo + wp.randf(rng) * spread, rng
  return lo, rng


@wp.kernel
def _respawn_balls(
  # Model:
  root_qposadr: int,
  root_dofadr: int,
  ball_qposadr: int,
  ball_dofadr: int,
  num_balls: int,
  launch_dt: float,
  # Params (per world):
  shots: Shots,
  # In:
  step_count_in: wp.array(dtype=int),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  qpos_inout: wp.array2d(dtype=float),
  qvel_inout: wp.array2d(dtype=float),
  # Out:
  ball_status_out: wp.array2d(dtype=int),
  ball_spawned_out: wp.array2d(dtype=wp.bool),
  balls_spawned_out: wp.array(dtype=int),
  hits_out: wp.array(dtype=int),
):
  worldid = wp.tid()
  step = step_count_in[worldid]
  if step == 0:  # a new episode: its counters restart
    balls_spawned_out[worldid] = 0
    hits_out[worldid] = 0
  rng = rng_inout[worldid]
  torso = wp.vec3(
    qpos_inout[worldid, root_qposadr + 0], qpos_inout[worldid, root_qposadr + 1], qpos_inout[worldid, root_qposadr + 2]
  )
  torso_velocity = wp.vec3(qvel_inout[worldid, root_dofadr + 0], qvel_inout[worldid, root_dofadr + 1], 0.0)

  for ball in range(num_balls):
    qposadr = ball_qposadr + 7 * ball
    dofadr = ball_dofadr + 6 * ball
    period = shots.respawn_period[worldid, ball]
    phase = shots.respawn_phase[worldid, ball]
    due = bool(False)
    if period > 0 and step >= phase:  # a raw write of a period <= 0 must not divide by zero: never shot
      due = (step - phase) % period == 0
    ball_spawned_out[worldid, ball] = due
    if not due:
      if step == 0:  # not yet shot this episode: parked high above, at rest
        ball_status_out[worldid, ball] = WAITING
        park = wp.vec3(torso[0], torso[1], PARK_HEIGHT + 2.0 * float(ball))
        for i in range(3):
          qpos_inout[worldid, qposadr + i] = park[i]
          qvel_inout[worldid, dofadr + i] = 0.0
          qvel_inout[worldid, dofadr + 3 + i] = 0.0
      continue

    arc = shots.spawn_arc[worldid]
    bearing = arc[0] + wp.randf(rng) * (arc[1] - arc[0])
    height_range = shots.spawn_height[worldid]
    height = height_range[0] + wp.randf(rng) * (height_range[1] - height_range[0])
    r, rng = _uniform(rng, shots.spawn_distance[worldid], shots.spawn_distance_spread[worldid])
    speed, rng = _uniform(rng, shots.ball_speed[worldid], shots.ball_speed_spread[worldid])
    start = wp.vec3(torso[0] + r * wp.cos(bearing), torso[1] + r * wp.sin(bearing), height)

    aim = torso
    if shots.lead_aim[worldid]:
      t = lead_time(torso - start, torso_velocity, speed)
      if t > 0.0:
        aim = torso + t * torso_velocity
    noise = shots.aim_noise[worldid]
    if noise > 0.0:  # uniform over a horizontal disc of radius aim_noise
      radius = noise * wp.sqrt(wp.randf(rng))
      angle = wp.randf(rng) * 2.0 * wp.pi
      aim = aim + wp.vec3(radius * wp.cos(angle), radius * wp.sin(angle), 0.0)

    velocity = speed * wp.normalize(aim - start)
    # Ballistic: the flight takes T = |aim - start| / speed as in a straight flight; lifting
    # v_z by g (T + dt) / 2 lands semi-implicit Euler (dt = launch_dt, 0 for RK4) on the aim
    # point after T. g = 0 adds an exact 0: the straight shot.
    flight_time = wp.length(aim - start) / speed
    velocity = velocity + wp.vec3(0.0, 0.0, 0.5 * shots.ball_gravity[worldid] * (flight_time + launch_dt))

    for i in range(3):
      qpos_inout[worldid, qposadr + i] = start[i]
      qvel_inout[worldid, dofadr + i] = velocity[i]
      qvel_inout[worldid, dofadr + 3 + i] = 0.0
    qpos_inout[worldid, qposadr + 3] = 1.0
    for i in range(3):
      qpos_inout[worldid, qposadr + 4 + i] = 0.0
    ball_status_out[worldid, ball] = IN_FLIGHT
    balls_spawned_out[worldid] = balls_spawned_out[worldid] + 1
  rng_inout[worldid] = rng


def respawn_balls(
  root_qposadr: int,
  root_dofadr: int,
  ball_qposadr: int,
  ball_dofadr: int,
  launch_dt: float,
  shots: Shots,
  step_count: wp.array,
  rng: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  ball_status: wp.array,
  ball_spawned: wp.array,
  balls_spawned: wp.array,
  hits: wp.array,
):
  """Shoots every ball b of every world whose ``step_count`` is ``respawn_phase[w, b]`` +
  k ``respawn_period[w, b]`` (k >= 0). Balls are contiguous in qpos and qvel from
  ``ball_qposadr`` (7 each) and ``ball_dofadr`` (6 each); ``shots`` holds the per-world
  parameters of the shots (``make_shots``).

  A ball is placed at a distance U(spawn_distance, + spread) from the robot's root in the
  horizontal plane, at a bearing U(spawn_arc) (rad, world frame), at a height
  U(spawn_height); its speed is U(ball_speed, + spread), aimed at the root's position now
  or, with ``lead_aim``, at its intercept (``lead_time``) if the root keeps its horizontal
  velocity, plus an offset uniform in a horizontal disc of radius ``aim_noise``. Under
  ``ball_gravity`` g it is launched on the arc that reaches the aim point after the
  straight flight's time. Draws per shot: bearing, height, then distance, speed (where
  their spread > 0) and the aim noise (2, where > 0).

  Writes ``ball_spawned`` (N, B) (shot this call), sets ``ball_status`` (N, B) to
  IN_FLIGHT where shot and, at step 0, to WAITING (the ball parked at rest above the root)
  where not; counts ``balls_spawned``. At step 0 ``balls_spawned`` and ``hits`` restart at 0.
  """
  nworld, num_balls = ball_status.shape
  wp.launch(
    _respawn_balls,
    dim=nworld,
    inputs=[root_qposadr, root_dofadr, ball_qposadr, ball_dofadr, num_balls, launch_dt, shots, step_count],
    outputs=[rng, qpos, qvel, ball_status, ball_spawned, balls_spawned, hits],
    device=qpos.device,
  )


@wp.kernel
def _ball_gravity(
  # Model:
  ball_body: int,
  ball_mass: float,
  # Params (per world):
  ball_gravity: wp.array(dtype=float),
  # In:
  ball_status_in: wp.array2d(dtype=int),
  # Out:
  xfrc_applied_out: wp.array2d(dtype=wp.spatial_vector),
):
  worldid, ball = wp.tid()
  weight = float(0.0)
  if ball_status_in[worldid, ball] != WAITING:
    weight = ball_mass * ball_gravity[worldid]
  xfrc_applied_out[worldid, ball_body + ball] = wp.spatial_vector(0.0, 0.0, -weight, 0.0, 0.0, 0.0)


def apply_ball_gravity(
  ball_body: int, ball_mass: float, ball_gravity: wp.array, ball_status: wp.array, xfrc_applied: wp.array
):
  """Writes each ball's weight under its world's ``ball_gravity`` (m/s^2) as an applied
  force: the balls' own gravity is compensated in the model, so one model and one graph
  serve straight and lobbed balls alike. Waiting balls stay weightless. Ball bodies are
  contiguous from ``ball_body``."""
  wp.launch(
    _ball_gravity,
    dim=ball_status.shape,
    inputs=[ball_body, ball_mass, ball_gravity, ball_status],
    outputs=[xfrc_applied],
    device=ball_status.device,
  )
