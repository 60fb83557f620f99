"""The robot's own state s_o, for any robot: where it sits in qpos and qvel is data."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.struct
class RobotLayout:
  """Where the robot sits in the model's qpos and qvel (read from the compiled model).

  The robot's coordinates are contiguous and its root's free joint comes first:
  qpos[root_qposadr : root_qposadr + nq] = x, y, z, quaternion (w, x, y, z), joints;
  qvel[root_dofadr : root_dofadr + nv] = linear, angular velocity, joints.
  """

  root_qposadr: int
  root_dofadr: int
  nq: int
  nv: int
  noise_qposadr: int  # reset noise goes on qpos[noise_qposadr : noise_qposadr + noise_nq]
  noise_nq: int  # (and on every qvel of the robot)


def make_layout(root_qposadr: int, root_dofadr: int, nq: int, nv: int, noise_root: bool = True) -> RobotLayout:
  """A RobotLayout; ``noise_root`` False leaves the free joint's 7 qpos out of the reset noise."""
  layout = RobotLayout()
  layout.root_qposadr, layout.root_dofadr, layout.nq, layout.nv = root_qposadr, root_dofadr, nq, nv
  layout.noise_qposadr = root_qposadr if noise_root else root_qposadr + 7
  layout.noise_nq = nq if noise_root else nq - 7
  return layout


@wp.func
def state_size(robot: RobotLayout) -> int:
  """Width of s_o: qpos without the root's x, y, then qvel."""
  return robot.nq - 2 + robot.nv


@wp.func
def write_robot_state(
  worldid: int,
  robot: RobotLayout,
  qpos: wp.array2d(dtype=float),
  qvel: wp.array2d(dtype=float),
  obs_out: wp.array2d(dtype=float),
):
  """obs[:, :state_size] = s_o (qpos without the root's x, y, then qvel)."""
  for i in range(robot.nq - 2):
    obs_out[worldid, i] = qpos[worldid, robot.root_qposadr + 2 + i]
  for i in range(robot.nv):
    obs_out[worldid, robot.nq - 2 + i] = qvel[worldid, robot.root_dofadr + i]


@wp.func
def root_xy(robot: RobotLayout, qpos: wp.array2d(dtype=float), worldid: int) -> wp.vec2:
  return wp.vec2(qpos[worldid, robot.root_qposadr], qpos[worldid, robot.root_qposadr + 1])


@wp.func
def root_pos(robot: RobotLayout, qpos: wp.array2d(dtype=float), worldid: int) -> wp.vec3:
  adr = robot.root_qposadr
  return wp.vec3(qpos[worldid, adr], qpos[worldid, adr + 1], qpos[worldid, adr + 2])
