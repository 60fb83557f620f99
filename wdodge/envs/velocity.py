"""Velocity-v0: track a commanded 2-D velocity while balls knock at the robot (the agile low level's task)."""

import warp as wp

from wdodge.envs.config import VelocityConfig
from wdodge.envs.dodgeball import DodgeBallEnv
from wdodge.kernels.direction import goals, observe, reward

COMMAND_SIZE = 2


class VelocityEnv(DodgeBallEnv):
  """N worlds of the velocity task: DodgeBall's balls and physics, Direction's observation.

  Obs (N, state_size + 2): s_o, then the velocity command c (2, m/s, world frame): a uniform
  bearing at a speed drawn from ``command_speed`` (0 for a share ``stop_probability``), held
  for ``command_period`` steps (drawn per command from its range), a new one at every episode
  start. The balls fly and hit as in DodgeBall-v0 but are not observed. Reward:
  ``tracking_weight`` (|c| - |v - c|) with v the root's horizontal velocity over the step,
  plus ``healthy_reward`` while healthy, less the control cost, plus ``hit_reward`` per hit.

  Extra info: ``goal`` (N, 2), the current command; DodgeBall's ball counts.
  """

  task_id = "Velocity-v0"
  config_type = VelocityConfig
  partial_observation = False  # the obs holds no ball to hide

  def _model(self, config: VelocityConfig):
    mjm = super()._model(config)
    self.task_obs_size = COMMAND_SIZE
    return mjm

  def _allocate_task(self):
    super()._allocate_task()
    n = self.num_worlds
    self._goal = wp.zeros(n, dtype=wp.vec2)
    self._next_command = wp.zeros(n, dtype=int)
    self._torso_xy = wp.zeros(n, dtype=wp.vec2)

  def _task_info(self):
    return {**super()._task_info(), "goal": wp.to_torch(self._goal)}

  def _task_state(self):
    return {**super()._task_state(), "goal": self._goal, "next_command": self._next_command}

  def _before_physics(self):
    super()._before_physics()
    reward.save_torso_xy(self._layout, self.data.qpos, self._torso_xy)

  def _task_reward(self):
    d = self.data
    reward.velocity_reward(
      self._layout, self.mjm.nu, self._dt, self._params, self._rule, d.qpos, d.ctrl, self._torso_xy, self._goal,
      self._reward,
    )  # fmt: skip

  def _begin_segments(self):
    super()._begin_segments()
    goals.sample_commands(self._params, self._step_count, self._rng, self._next_command, self._goal)

  def _observe(self, obs):
    observe.observe_direction(self._layout, self.data.qpos, self.data.qvel, self._goal, obs)
