"""The committed feudal agent (the H100-trained high level over the H200 low level) still
dodges on the CPU, and better than its low level walking one steady direction (which
already dodges most balls: they fly at where the ant was). A change to the dodge-ball obs,
the hit detection, the subgoal or the low level's input that breaks trained policies fails
here; it also loads checkpoints written on CUDA onto the CPU."""

import pathlib

import torch

import wdodge
from wdodge.feudal import FeudalPolicy, FrozenLowLevel, subgoal
from wdodge.sac.policy import FrozenPolicy

SO_SIZE = 27  # the ant's s_o: qpos without the torso's x, y (13), then qvel (14)

RESULTS = pathlib.Path(__file__).parents[1] / "results"
STEPS = 400  # four balls per world


def hits_in_one_episode(policy) -> tuple[int, int]:
  env = wdodge.make("DodgeBall-v0", num_worlds=16, seed=5, max_episode_steps=STEPS)
  obs = env.reset()
  for _ in range(STEPS - 1):  # the last step would end the episode and reset the counts
    obs, *_ = env.step(policy(obs))
  return env.info["hits"].sum().item(), env.info["balls_spawned"].sum().item()


def test_trained_feudal_agent_dodges_better_than_a_steady_walk():
  low = FrozenLowLevel.from_checkpoint(RESULTS / "training" / "h200" / "low_policy.pt", torch.device("cpu"))
  high = FrozenPolicy.from_checkpoint(RESULTS / "training" / "h100" / "high_k5_policy.pt", torch.device("cpu"))
  feudal_hits, balls = hits_in_one_episode(FeudalPolicy(high, low, k=5))
  steady = subgoal(torch.randn(16, 2, generator=torch.Generator().manual_seed(0)))
  steady_hits, _ = hits_in_one_episode(lambda obs: low(obs[:, :SO_SIZE], steady))
  assert balls == 4 * 16, balls
  # When committed: feudal 0 of 64, the steady walk 7, a motionless ant 62.
  assert feudal_hits <= 0.1 * balls and feudal_hits <= steady_hits / 2, (feudal_hits, steady_hits)
