"""Direction-v0: walk along a commanded 2-D direction (the low level's pretraining task)."""

import mujoco
import warp as wp

from wdodge import models, robots
from wdodge.envs.base import BatchedEnv
from wdodge.envs.config import DirectionConfig
from wdodge.kernels.direction import goals, observe, reward


class DirectionEnv(BatchedEnv):
  """N worlds of the direction task.

  Obs (N, state_size + 2): s_o as in DodgeBall (27 for the ant), then the goal direction g
  (2), a unit vector in the world frame, resampled every ``goal_period`` steps. Reward:
  ``progress_weight`` x the root's velocity along g (displacement over the env step / dt),
  plus the optional Ant-v5 healthy and control terms.

  Extra info: ``goal`` (N, 2), the current direction.
  """

  task_id = "Direction-v0"
  task_obs_size = 2

  config_type = DirectionConfig

  def _model(self, config: DirectionConfig) -> mujoco.MjModel:
    return models.scene(robots.get(config.robot), config.cone)

  def _allocate_task(self):
    self._goal = wp.zeros(self.num_worlds, dtype=wp.vec2)
    self._torso_xy = wp.zeros(self.num_worlds, dtype=wp.vec2)

  def _task_info(self):
    return {"goal": wp.to_torch(self._goal)}

  def _task_state(self):
    return {"goal": self._goal}

  def _before_physics(self):
    reward.save_torso_xy(self._layout, self.data.qpos, self._torso_xy)

  def _task_reward(self):
    p, d = self._params, self.data
    reward.direction_reward(
      self._layout, self.mjm.nu, self._dt, p["progress_weight"], p["healthy_reward"], p["ctrl_cost_weight"],
      self._rule, d.qpos, d.ctrl, self._torso_xy, self._goal, self._reward,
    )  # fmt: skip

  def _begin_segments(self):
    goals.sample_goals(self._params["goal_period"], self._step_count, self._rng, self._goal)

  def _observe(self, obs):
    observe.observe_direction(self._layout, self.data.qpos, self.data.qvel, self._goal, obs)
