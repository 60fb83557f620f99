"""Ball respawn: put the ball on a circle around the torso and shoot it at the torso."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _respawn_ball(
  # Model:
  torso_qposadr: int,
  ball_qposadr: int,
  ball_dofadr: int,
  # Params (per world):
  respawn_period: wp.array(dtype=int),
  spawn_distance: wp.array(dtype=float),
  spawn_height: wp.array(dtype=wp.vec2),
  ball_speed: wp.array(dtype=float),
  # In:
  step_count_in: wp.array(dtype=int),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  qpos_inout: wp.array2d(dtype=float),
  # Out:
  qvel_out: wp.array2d(dtype=float),
  ball_hit_out: wp.array(dtype=int),
  balls_spawned_out: wp.array(dtype=int),
  hits_out: wp.array(dtype=int),
):
  worldid = wp.tid()
  step = step_count_in[worldid]
  period = respawn_period[worldid]
  if period <= 0 or step % period != 0:  # a raw write of 0 must not divide by zero
    return

  rng = rng_inout[worldid]
  bearing = wp.randf(rng) * 2.0 * wp.pi
  height_range = spawn_height[worldid]
  height = height_range[0] + wp.randf(rng) * (height_range[1] - height_range[0])
  rng_inout[worldid] = rng

  torso = wp.vec3(
    qpos_inout[worldid, torso_qposadr + 0],
    qpos_inout[worldid, torso_qposadr + 1],
    qpos_inout[worldid, torso_qposadr + 2],
  )
  r = spawn_distance[worldid]
  ball = wp.vec3(torso[0] + r * wp.cos(bearing), torso[1] + r * wp.sin(bearing), height)
  velocity = ball_speed[worldid] * wp.normalize(torso - ball)

  for i in range(3):
    qpos_inout[worldid, ball_qposadr + i] = ball[i]
    qvel_out[worldid, ball_dofadr + i] = velocity[i]
    qvel_out[worldid, ball_dofadr + 3 + i] = 0.0
  qpos_inout[worldid, ball_qposadr + 3] = 1.0
  for i in range(3):
    qpos_inout[worldid, ball_qposadr + 4 + i] = 0.0

  ball_hit_out[worldid] = 0
  if step == 0:  # a new episode: its counters restart with this ball
    balls_spawned_out[worldid] = 1
    hits_out[worldid] = 0
  else:
    balls_spawned_out[worldid] = balls_spawned_out[worldid] + 1


def respawn_ball(
  torso_qposadr: int,
  ball_qposadr: int,
  ball_dofadr: int,
  respawn_period: wp.array,
  spawn_distance: wp.array,
  spawn_height: wp.array,
  ball_speed: wp.array,
  step_count: wp.array,
  rng: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  ball_hit: wp.array,
  balls_spawned: wp.array,
  hits: wp.array,
):
  """Respawns the ball in every world whose ``step_count`` is a multiple of ``respawn_period``.

  The ball goes ``spawn_distance`` from the torso in the horizontal plane at a uniform
  bearing, at a uniform height in ``spawn_height`` (lo, hi), with speed ``ball_speed``
  aimed at the torso's position now. Clears ``ball_hit`` and counts ``balls_spawned``;
  at step 0 (a new episode) ``balls_spawned`` restarts at 1 and ``hits`` at 0.
  """
  wp.launch(
    _respawn_ball,
    dim=qpos.shape[0],
    inputs=[
      torso_qposadr, ball_qposadr, ball_dofadr, respawn_period, spawn_distance, spawn_height, ball_speed, step_count,
    ],
    outputs=[rng, qpos, qvel, ball_hit, balls_spawned, hits],
    device=qpos.device,
  )
