"""The dodge-ball observation: the robot's own state s_o and each ball's state, masked by distance."""

import warp as wp

from wdodge.kernels.dodgeball.respawn import WAITING
from wdodge.kernels.robot import RobotLayout, root_pos, state_size, write_robot_state

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _observe_dodgeball(
  # Model:
  robot: RobotLayout,
  ball_qposadr: int,
  ball_dofadr: int,
  num_balls: int,
  # Params (per world):
  visibility_radius: wp.array(dtype=float),
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  ball_status_in: wp.array2d(dtype=int),
  # Out:
  obs_out: wp.array2d(dtype=float),
):
  worldid = wp.tid()
  write_robot_state(worldid, robot, qpos_in, qvel_in, obs_out)
  root = root_pos(robot, qpos_in, worldid)
  for ball in range(num_balls):
    qposadr = ball_qposadr + 7 * ball
    dofadr = ball_dofadr + 6 * ball
    first = state_size(robot) + 6 * ball
    position = wp.vec3(qpos_in[worldid, qposadr + 0], qpos_in[worldid, qposadr + 1], qpos_in[worldid, qposadr + 2])
    offset = position - root
    visible = wp.length(offset) <= visibility_radius[worldid] and ball_status_in[worldid, ball] != WAITING
    for i in range(3):
      pos = float(0.0)
      vel = float(0.0)
      if visible:
        pos = offset[i]
        vel = qvel_in[worldid, dofadr + i]
      obs_out[worldid, first + i] = pos
      obs_out[worldid, first + 3 + i] = vel


def observe_dodgeball(
  robot: RobotLayout,
  ball_qposadr: int,
  ball_dofadr: int,
  visibility_radius: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  ball_status: wp.array,
  obs: wp.array,
):
  """Writes [s_o, then per ball b: its offset from the robot's root (3), its velocity (3)]
  into ``obs`` (nworld, state_size + 6 B); balls are contiguous in qpos (7 each from
  ``ball_qposadr``) and qvel (6 each from ``ball_dofadr``), ``ball_status`` is (nworld, B).

  A ball's 6 values are zeros where it is farther than ``visibility_radius`` from the
  root (3-D distance; ``inf`` makes the world fully observed) or is still WAITING for its
  first shot of the episode.
  """
  wp.launch(
    _observe_dodgeball,
    dim=qpos.shape[0],
    inputs=[robot, ball_qposadr, ball_dofadr, ball_status.shape[1], visibility_radius, qpos, qvel, ball_status],
    outputs=[obs],
    device=qpos.device,
  )
