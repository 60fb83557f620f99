"""The committed low level (results/training/cpu/low_policy.pt) still walks the commanded
direction: a change to the direction task's obs, actions or physics that breaks trained
policies fails here."""

import pathlib

import torch

import wdodge
from wdodge.feudal import FrozenLowLevel

SO_SIZE = 27  # the ant's s_o: qpos without the torso's x, y (13), then qvel (14)

POLICY = pathlib.Path(__file__).parents[1] / "results" / "training" / "cpu" / "low_policy.pt"


def test_pretrained_low_level_walks_along_the_goal():
  env = wdodge.make("Direction-v0", num_worlds=4, seed=3, max_episode_steps=100)
  low = FrozenLowLevel.from_checkpoint(POLICY, env.device)
  obs = env.reset()
  progress = torch.zeros(env.num_worlds)
  for _ in range(99):  # one goal, no truncation
    obs, reward, *_ = env.step(low(obs[:, :SO_SIZE], obs[:, SO_SIZE:]))
    progress += reward  # the reward is the torso's velocity along the goal (m/s)
  speed = progress / 99
  assert speed.mean() > 1.0 and speed.min() > 0.5, speed  # 1.3 to 2.0 m/s when committed
