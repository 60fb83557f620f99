"""A task added from outside the package: a config with its parameter table, a BatchedEnv
subclass with its hooks and kernels, and a registry entry, run through wdodge.make, the
Gymnasium VectorEnv and the single-world Env with no edit to generic code.

Hover-v0 (a toy): reward -height_weight |z - target_height| (z the root's height), the
target last in the obs, and an episode count of the steps the root ends above the target.
"""

import dataclasses
from types import MappingProxyType
from typing import ClassVar

import numpy as np
import pytest
import torch
import warp as wp

import wdodge
from wdodge import models, robots
from wdodge.envs import TASKS, BatchedEnv, SimConfig, Task
from wdodge.envs import params as rules
from wdodge.envs.config import EPISODE_STEPS, HEALTH_PARAMS
from wdodge.gym import SingleWorldEnv, VectorEnv
from wdodge.kernels.robot import RobotLayout, state_size, write_robot_state

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _hover_reward(
  root_qposadr: int,
  target_height: wp.array(dtype=float),
  height_weight: wp.array(dtype=float),
  qpos_in: wp.array2d(dtype=float),
  reward_out: wp.array(dtype=float),
  above_out: wp.array(dtype=int),
):
  worldid = wp.tid()
  z = qpos_in[worldid, root_qposadr + 2]
  reward_out[worldid] = -height_weight[worldid] * wp.abs(z - target_height[worldid])
  if z > target_height[worldid]:
    above_out[worldid] += 1


@wp.kernel
def _record_episode(
  done_in: wp.array(dtype=wp.bool), above_inout: wp.array(dtype=int), episode_out: wp.array(dtype=int)
):
  worldid = wp.tid()
  if done_in[worldid]:
    episode_out[worldid] = above_inout[worldid]
    above_inout[worldid] = 0


@wp.kernel
def _observe_hover(
  robot: RobotLayout,
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  target_height: wp.array(dtype=float),
  obs_out: wp.array2d(dtype=float),
):
  worldid = wp.tid()
  write_robot_state(worldid, robot, qpos_in, qvel_in, obs_out)
  obs_out[worldid, state_size(robot)] = target_height[worldid]


@dataclasses.dataclass(frozen=True)
class HoverConfig(SimConfig):
  max_episode_steps: int = 4
  target_height: float = 0.6
  height_weight: float = 2.0

  params: ClassVar = (
    EPISODE_STEPS,
    *HEALTH_PARAMS,
    rules.Param("target_height", "float32", (), rules.at_most(rules.NON_NEGATIVE, 10.0)),
    rules.Param("height_weight", "float32", (), rules.FINITE),
  )


class HoverEnv(BatchedEnv):
  task_id = "Hover-v0"
  config_type = HoverConfig
  task_obs_size = 1
  episode_metrics = ("return", "length", "above")
  episode_counts = MappingProxyType({"above": "episode_above"})

  def _model(self, config):
    return models.scene(robots.get(config.robot), config.cone)

  def _allocate_task(self):
    self._above = wp.zeros(self.num_worlds, dtype=int)
    self._episode_above = wp.zeros(self.num_worlds, dtype=int)

  def _task_info(self):
    return {"above": wp.to_torch(self._above), "episode_above": wp.to_torch(self._episode_above)}

  def _task_state(self):
    return {"above": self._above}

  def _task_reward(self):
    p, n = self._params, self.num_worlds
    inputs = [self._root_qposadr, p["target_height"], p["height_weight"], self.data.qpos]
    wp.launch(_hover_reward, dim=n, inputs=inputs, outputs=[self._reward, self._above])

  def _on_episode_end(self):
    wp.launch(_record_episode, dim=self.num_worlds, inputs=[self._done, self._above, self._episode_above])

  def _observe(self, obs):
    d = self.data
    wp.launch(_observe_hover, dim=self.num_worlds, inputs=[self._layout, d.qpos, d.qvel, self._params["target_height"]],
              outputs=[obs])  # fmt: skip


@pytest.fixture
def registered(monkeypatch):
  monkeypatch.setitem(TASKS, "Hover-v0", Task(HoverEnv, HoverConfig()))


def _heights(step_out) -> torch.Tensor:
  """The root's height at the end of a step: s_o's first entry, of the last obs where an episode ended."""
  return step_out[4]["final_obs"][:, 0]


def test_the_new_task_is_made_by_its_id_and_follows_its_parameters(registered):
  env = wdodge.make("Hover-v0", num_worlds=3, max_episode_steps=50)
  env.reset()
  env.set_params(target_height=torch.tensor([0.0, 0.6, 5.0]))  # always above, either, never above
  above = torch.zeros(3, dtype=torch.int32)
  for _ in range(6):
    out = env.step(torch.rand(3, env.action_size) * 2 - 1)
    z = _heights(out)
    np.testing.assert_allclose(out[1], -2.0 * (z - env.params["target_height"]).abs(), rtol=1e-6)
    above += (z > env.params["target_height"]).int()
  np.testing.assert_array_equal(out[0][:, -1], np.float32([0.0, 0.6, 5.0]))  # the target, last in the obs
  np.testing.assert_array_equal(env.info["above"], above)
  assert above[0] == 6 and above[2] == 0
  with pytest.raises(ValueError, match=r"params\['target_height'\] must be a finite number >= 0, at most 10"):
    env.set_params(target_height=-1.0)
  with pytest.raises(ValueError, match=r"target_height must be a finite number >= 0, at most 10 in magnitude"):
    wdodge.make("Hover-v0", target_height=20.0)  # the config check, from the same table


def test_the_vector_env_reports_the_tasks_episode_count(registered):
  envs = VectorEnv("Hover-v0", num_envs=2, target_height=0.0)
  envs.reset(seed=1)
  for _ in range(4):  # max_episode_steps: the episode ends at the fourth
    info = envs.step(torch.zeros(2, envs.env.action_size))[4]
  np.testing.assert_array_equal(info["_episode_above"], [True, True])
  np.testing.assert_array_equal(info["episode_above"], [4, 4])  # the root is above 0 m at every step
  np.testing.assert_array_equal(info["above"], [0, 0])  # the next episode's, begun inside the step


def test_the_single_world_env_shows_the_ended_episodes_count_at_its_last_step(registered):
  env = SingleWorldEnv("Hover-v0", seed=0, target_height=0.0)
  env.reset()
  for step in range(1, 5):
    info = env.step(np.zeros(env.env.action_size))[4]
    assert info["above"] == step  # the episode so far, its last step too (not the next one's 0)
  assert info["episode_above"] == 4
