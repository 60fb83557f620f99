"""The dodge-ball observation: the robot's own state s_o and the ball's state s_h, masked by distance."""

import warp as wp

from wdodge.kernels.robot import RobotLayout, root_pos, state_size, write_robot_state

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _observe_dodgeball(
  # Model:
  robot: RobotLayout,
  ball_qposadr: int,
  ball_dofadr: int,
  # Params (per world):
  visibility_radius: wp.array(dtype=float),
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  # Out:
  obs_out: wp.array2d(dtype=float),
):
  worldid = wp.tid()
  write_robot_state(worldid, robot, qpos_in, qvel_in, obs_out)
  so = state_size(robot)

  ball = wp.vec3(
    qpos_in[worldid, ball_qposadr + 0], qpos_in[worldid, ball_qposadr + 1], qpos_in[worldid, ball_qposadr + 2]
  )
  offset = ball - root_pos(robot, qpos_in, worldid)
  visible = wp.length(offset) <= visibility_radius[worldid]
  for i in range(3):
    pos = float(0.0)
    vel = float(0.0)
    if visible:
      pos = offset[i]
      vel = qvel_in[worldid, ball_dofadr + i]
    obs_out[worldid, so + i] = pos
    obs_out[worldid, so + 3 + i] = vel


def observe_dodgeball(
  robot: RobotLayout,
  ball_qposadr: int,
  ball_dofadr: int,
  visibility_radius: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  obs: wp.array,
):
  """Writes [s_o, ball offset from the robot's root (3), ball velocity (3)] into ``obs``
  (nworld, state_size + 6).

  The ball's 6 values are zeros where it is farther than ``visibility_radius`` from the
  root (3-D distance); ``inf`` makes the world fully observed.
  """
  wp.launch(
    _observe_dodgeball,
    dim=qpos.shape[0],
    inputs=[robot, ball_qposadr, ball_dofadr, visibility_radius, qpos, qvel],
    outputs=[obs],
    device=qpos.device,
  )
