"""The direction task (low-level pretraining), measured through the env on Warp's CPU device."""

import numpy as np
import pytest
import torch
from references import up_z

import wdodge


def test_reward_is_velocity_along_goal_and_goal_resamples():
  # Random actions flip an ant now and then: no termination, so every episode runs 300 steps.
  config = dict(healthy_reward=0.5, ctrl_cost_weight=0.1, terminate_when_unhealthy=False)
  env = wdodge.make("Direction-v0", num_worlds=4, seed=1, **config)
  obs = env.reset()
  generator = torch.Generator().manual_seed(0)
  goals = [obs[:, 27:29].clone()]
  unhealthy_steps = 0
  for step in range(1, 301):
    xy = env.state["qpos"][:, :2].clone()
    action = torch.rand(4, 8, generator=generator) * 2 - 1
    obs, reward, terminated, truncated, info = env.step(action)
    goal = goals[-1]
    if step < 300:
      qpos = env.state["qpos"]
      velocity = (qpos[:, :2] - xy) / 0.05
      healthy = (qpos[:, 2] >= 0.2) & (qpos[:, 2] <= 1.0) & (up_z(qpos[:, 3:7].double()) >= 0.0)  # the ant's rule
      unhealthy_steps += int((~healthy).sum())
      expected = (velocity * goal).sum(dim=1) + 0.5 * healthy - 0.1 * (action**2).sum(dim=1)
      np.testing.assert_allclose(reward, expected, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(torch.linalg.norm(obs[:, 27:29], dim=1), 1.0, rtol=1e-5)
    np.testing.assert_array_equal(obs[:, 27:29], info["goal"])
    changed = not torch.equal(obs[:, 27:29], goal)
    assert changed == (step % 100 == 0), step  # a new goal at 100, 200 and the new episode at 300
    goals.append(obs[:, 27:29].clone())
    assert truncated.all() == (step == 300) and not terminated.any()
  assert (info["episode_length"] == 300).all()
  assert unhealthy_steps > 0  # the healthy reward was withheld on some steps
  with pytest.raises(ValueError, match=r"set_params: name must be one of .*got 'dt'"):
    env.set_params(dt=0.1)  # the physics steps frame_skip x timestep: a set dt would rescale the reward alone


@pytest.mark.parametrize("min_up", [0.0, -1.0])
def test_a_flipped_ant_ends_its_episode(min_up):
  env = wdodge.make("Direction-v0", num_worlds=3, seed=0, healthy_min_up=min_up)
  env.reset()
  qpos = env.state["qpos"]
  qpos[0, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])  # upside down: up axis (0, 0, -1)
  qpos[1, 3:7] = torch.tensor([0.8660254, 0.5, 0.0, 0.0])  # tilted by 60 degrees: up axis z = 0.5
  _, _, terminated, truncated, info = env.step(torch.zeros(3, env.action_size))
  assert terminated.tolist() == [min_up == 0.0, False, False] and not truncated.any()
  if min_up == 0.0:
    assert info["episode_length"][0] == 1 and env.state["qpos"][0, 3] > 0.9  # reset upright


def test_goal_directions_cover_the_circle():
  env = wdodge.make("Direction-v0", num_worlds=512, seed=2)
  goal = env.reset()[:, 27:29]
  angle = torch.atan2(goal[:, 1], goal[:, 0])
  counts = torch.histc(angle, bins=8, min=-np.pi, max=np.pi)
  assert (counts > 512 / 8 * 0.6).all(), counts


def test_a_reward_weight_whose_episode_return_overflows_float32_is_refused():
  """3e38 a step is a finite float32, yet its return is inf after 2 steps."""
  with pytest.raises(ValueError, match=r"healthy_reward must be a finite number, at most 1e\+06 .*, got 3e\+38"):
    wdodge.DirectionConfig(healthy_reward=3e38)
