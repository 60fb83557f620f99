"""The direction observation: [s_o, g]."""

import warp as wp

from wdodge.kernels.robot import RobotLayout, state_size, write_robot_state

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _observe_direction(
  robot: RobotLayout,
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  goal_in: wp.array(dtype=wp.vec2),
  obs_out: wp.array2d(dtype=float),
):
  worldid = wp.tid()
  write_robot_state(worldid, robot, qpos_in, qvel_in, obs_out)
  so = state_size(robot)
  goal = goal_in[worldid]
  obs_out[worldid, so + 0] = goal[0]
  obs_out[worldid, so + 1] = goal[1]


def observe_direction(robot: RobotLayout, qpos: wp.array, qvel: wp.array, goal: wp.array, obs: wp.array):
  """Writes [s_o, g (2)] into ``obs`` (nworld, state_size + 2)."""
  wp.launch(_observe_direction, dim=qpos.shape[0], inputs=[robot, qpos, qvel, goal], outputs=[obs], device=qpos.device)
