"""The direction reward: the root's velocity along g, plus Ant-v5's optional healthy and control terms."""

import warp as wp

from wdodge.kernels.episode import EpisodeRule, is_healthy
from wdodge.kernels.robot import RobotLayout, root_xy

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _save_torso_xy(robot: RobotLayout, qpos_in: wp.array2d(dtype=float), torso_xy_out: wp.array(dtype=wp.vec2)):
  worldid = wp.tid()
  torso_xy_out[worldid] = root_xy(robot, qpos_in, worldid)


def save_torso_xy(robot: RobotLayout, qpos: wp.array, torso_xy: wp.array):
  """Keeps the robot root's x, y before the physics steps, for the progress reward."""
  wp.launch(_save_torso_xy, dim=qpos.shape[0], inputs=[robot, qpos], outputs=[torso_xy], device=qpos.device)


@wp.func
def _alive_less_ctrl_cost(
  robot: RobotLayout, nu: int, healthy_reward: float, ctrl_cost_weight: float, rule: EpisodeRule,
  qpos_in: wp.array2d(dtype=float), ctrl_in: wp.array2d(dtype=float), worldid: int,
) -> float:  # fmt: skip
  """Ant-v5's optional terms: the healthy reward (none on an unhealthy step, the one that ends
  the episode included) less the control cost."""
  ctrl_sq = float(0.0)
  for i in range(nu):
    ctrl_sq += ctrl_in[worldid, i] * ctrl_in[worldid, i]
  alive = float(0.0)
  if is_healthy(rule, qpos_in, robot.root_qposadr + 2, worldid):
    alive = healthy_reward
  return alive - ctrl_cost_weight * ctrl_sq


@wp.kernel
def _direction_reward(
  # Model:
  robot: RobotLayout,
  nu: int,
  # Params (per world):
  dt: wp.array(dtype=float),
  progress_weight: wp.array(dtype=float),
  healthy_reward: wp.array(dtype=float),
  ctrl_cost_weight: wp.array(dtype=float),
  rule: EpisodeRule,
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  ctrl_in: wp.array2d(dtype=float),
  # In:
  torso_xy_in: wp.array(dtype=wp.vec2),
  goal_in: wp.array(dtype=wp.vec2),
  # Out:
  reward_out: wp.array(dtype=float),
):
  worldid = wp.tid()
  moved = root_xy(robot, qpos_in, worldid) - torso_xy_in[worldid]
  velocity_along_goal = wp.dot(moved, goal_in[worldid]) / dt[worldid]
  rest = _alive_less_ctrl_cost(robot, nu, healthy_reward[worldid], ctrl_cost_weight[worldid], rule, qpos_in, ctrl_in,
                               worldid)  # fmt: skip
  reward_out[worldid] = progress_weight[worldid] * velocity_along_goal + rest


def direction_reward(
  robot: RobotLayout,
  nu: int,
  dt: wp.array,
  progress_weight: wp.array,
  healthy_reward: wp.array,
  ctrl_cost_weight: wp.array,
  rule: EpisodeRule,
  qpos: wp.array,
  ctrl: wp.array,
  torso_xy: wp.array,
  goal: wp.array,
  reward: wp.array,
):
  """reward = w * (torso displacement along g) / dt + healthy_reward - c * |ctrl|^2, the
  healthy reward only where the torso is healthy by rule (episode.is_healthy)."""
  wp.launch(
    _direction_reward,
    dim=qpos.shape[0],
    inputs=[robot, nu, dt, progress_weight, healthy_reward, ctrl_cost_weight, rule, qpos, ctrl, torso_xy, goal],
    outputs=[reward],
    device=qpos.device,
  )


@wp.kernel
def _velocity_reward(
  # Model:
  robot: RobotLayout,
  nu: int,
  # Params (per world):
  dt: wp.array(dtype=float),
  tracking_weight: wp.array(dtype=float),
  healthy_reward: wp.array(dtype=float),
  ctrl_cost_weight: wp.array(dtype=float),
  rule: EpisodeRule,
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  ctrl_in: wp.array2d(dtype=float),
  # In:
  torso_xy_in: wp.array(dtype=wp.vec2),
  command_in: wp.array(dtype=wp.vec2),
  # In/out (the step's hit rewards are in already):
  reward_inout: wp.array(dtype=float),
):
  worldid = wp.tid()
  velocity = (root_xy(robot, qpos_in, worldid) - torso_xy_in[worldid]) / dt[worldid]
  command = command_in[worldid]
  # |c| - |v - c|: below the commanded speed along c it is the direction task's speed along g;
  # past it, and sideways, it falls: no term rewards overshoot, and 0 m/s asks to stand.
  tracking = wp.length(command) - wp.length(velocity - command)
  rest = _alive_less_ctrl_cost(robot, nu, healthy_reward[worldid], ctrl_cost_weight[worldid], rule, qpos_in, ctrl_in,
                               worldid)  # fmt: skip
  reward_inout[worldid] += tracking_weight[worldid] * tracking + rest


def velocity_reward(
  robot: RobotLayout,
  nu: int,
  dt: wp.array,
  params: dict,
  rule: EpisodeRule,
  qpos: wp.array,
  ctrl: wp.array,
  torso_xy: wp.array,
  command: wp.array,
  reward: wp.array,
):
  """reward += w (|c| - |v - c|) + healthy_reward - c_ctrl |ctrl|^2, with v the root's horizontal
  velocity over the env step (displacement / dt) and c the velocity command; the healthy
  reward only where the root is healthy by rule."""
  weights = [params[name] for name in ("tracking_weight", "healthy_reward", "ctrl_cost_weight")]
  wp.launch(
    _velocity_reward,
    dim=qpos.shape[0],
    inputs=[robot, nu, dt, *weights, rule, qpos, ctrl, torso_xy, command],
    outputs=[reward],
    device=qpos.device,
  )
