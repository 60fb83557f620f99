"""The direction task: walk along a commanded 2-D direction g (low-level pretraining)."""

import warp as wp

from .observe import AGENT_STATE_SIZE, write_agent_state

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _sample_goals(
  # Params (per world):
  goal_period: wp.array(dtype=int),
  # In:
  step_count_in: wp.array(dtype=int),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  # Out:
  goal_out: wp.array(dtype=wp.vec2),
):
  worldid = wp.tid()
  period = goal_period[worldid]
  if period <= 0 or step_count_in[worldid] % period != 0:  # a raw write of 0 must not divide by zero
    return
  rng = rng_inout[worldid]
  angle = wp.randf(rng) * 2.0 * wp.pi
  rng_inout[worldid] = rng
  goal_out[worldid] = wp.vec2(wp.cos(angle), wp.sin(angle))


def sample_goals(goal_period: wp.array, step_count: wp.array, rng: wp.array, goal: wp.array):
  """Draws a uniform unit direction where ``step_count`` is a multiple of ``goal_period``
  (so at every episode start, whose step count is 0)."""
  wp.launch(
    _sample_goals, dim=goal.shape[0], inputs=[goal_period, step_count], outputs=[rng, goal], device=goal.device
  )


@wp.kernel
def _save_torso_xy(qpos_in: wp.array2d(dtype=float), torso_xy_out: wp.array(dtype=wp.vec2)):
  worldid = wp.tid()
  torso_xy_out[worldid] = wp.vec2(qpos_in[worldid, 0], qpos_in[worldid, 1])


def save_torso_xy(qpos: wp.array, torso_xy: wp.array):
  """Keeps the torso's x, y before the physics steps, for the progress reward."""
  wp.launch(_save_torso_xy, dim=qpos.shape[0], inputs=[qpos], outputs=[torso_xy], device=qpos.device)


@wp.kernel
def _direction_reward(
  # Model:
  nu: int,
  # Params (per world):
  dt: wp.array(dtype=float),
  progress_weight: wp.array(dtype=float),
  healthy_reward: wp.array(dtype=float),
  ctrl_cost_weight: wp.array(dtype=float),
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
  moved = wp.vec2(qpos_in[worldid, 0], qpos_in[worldid, 1]) - torso_xy_in[worldid]
  ctrl_sq = float(0.0)
  for i in range(nu):
    ctrl_sq += ctrl_in[worldid, i] * ctrl_in[worldid, i]
  velocity_along_goal = wp.dot(moved, goal_in[worldid]) / dt[worldid]
  reward_out[worldid] = (
    progress_weight[worldid] * velocity_along_goal + healthy_reward[worldid] - ctrl_cost_weight[worldid] * ctrl_sq
  )


def direction_reward(
  nu: int,
  dt: wp.array,
  progress_weight: wp.array,
  healthy_reward: wp.array,
  ctrl_cost_weight: wp.array,
  qpos: wp.array,
  ctrl: wp.array,
  torso_xy: wp.array,
  goal: wp.array,
  reward: wp.array,
):
  """reward = w * (torso displacement along g) / dt + healthy_reward - c * |ctrl|^2."""
  wp.launch(
    _direction_reward,
    dim=qpos.shape[0],
    inputs=[nu, dt, progress_weight, healthy_reward, ctrl_cost_weight, qpos, ctrl, torso_xy, goal],
    outputs=[reward],
    device=qpos.device,
  )


@wp.kernel
def _observe_direction(
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  goal_in: wp.array(dtype=wp.vec2),
  obs_out: wp.array2d(dtype=float),
):
  worldid = wp.tid()
  write_agent_state(worldid, qpos_in, qvel_in, obs_out)
  goal = goal_in[worldid]
  obs_out[worldid, AGENT_STATE_SIZE + 0] = goal[0]
  obs_out[worldid, AGENT_STATE_SIZE + 1] = goal[1]


def observe_direction(qpos: wp.array, qvel: wp.array, goal: wp.array, obs: wp.array):
  """Writes [s_o (27), g (2)] into ``obs`` (nworld, 29)."""
  wp.launch(_observe_direction, dim=qpos.shape[0], inputs=[qpos, qvel, goal], outputs=[obs], device=qpos.device)
