"""TorchRL's standard transforms over wdodge (``pytest -m learners``): each one's output in a
rollout of staggered episodes against what a native stepping with the same actions gives."""

import pytest
import torch
from test_learners import EPISODE, NUM_ENVS, reference_steps

import wdodge

pytestmark = [pytest.mark.learners, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

STEPS = 2 * EPISODE + 3


def staggered_rollout(*transforms, task: str = "Direction-v0"):
  """A rollout of ``STEPS`` steps of the TorchRL env under ``transforms``, world i's first
  episode 2i steps in, and the native reference stepping of the same actions."""
  from wdodge.learners.torchrl import make_env

  env = make_env(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  for transform in transforms:
    env.append_transform(transform)
  start = env.reset()
  native = env.vector_env.env
  state = native.get_state()
  state["step_count"] = torch.arange(NUM_ENVS, dtype=torch.int32) * 2  # the obs stays as it was
  native.set_state(state)
  rollout = env.rollout(STEPS, auto_reset=False, tensordict=start, break_when_any_done=False)  # (N, T)
  _, ref = reference_steps(task, rollout["action"].transpose(0, 1), state=state)
  return rollout, ref


def running(values: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
  """(T, N) running sums of ``values`` over each world's episode, restarting after an end."""
  out, total = torch.zeros_like(values), torch.zeros_like(values[0])
  for t in range(len(values)):
    total = total + values[t]
    out[t] = total
    total = torch.where(ends[t], torch.zeros_like(total), total)
  return out


def test_reward_sum_is_each_worlds_own_return():
  from torchrl.envs import RewardSum

  rollout, ref = staggered_rollout(RewardSum())
  rewards = torch.stack([step["reward"] for step in ref])
  ends = torch.stack([step["terminated"] | step["truncated"] for step in ref])
  assert rollout["next", "reward"].shape == (NUM_ENVS, STEPS, 1)
  expected = running(rewards, ends).T  # (N, T)
  torch.testing.assert_close(rollout["next", "episode_reward"][..., 0], expected, rtol=1e-5, atol=1e-5)
  assert ends.sum() >= 2 * NUM_ENVS


def test_step_counter_counts_each_worlds_episode():
  from torchrl.envs import StepCounter

  rollout, ref = staggered_rollout(StepCounter())
  ends = torch.stack([step["terminated"] | step["truncated"] for step in ref])
  ones = torch.ones(STEPS, NUM_ENVS, dtype=torch.int64)
  # The counter starts at 0 at the rollout's start, whatever the world's own step count.
  assert torch.equal(rollout["next", "step_count"][..., 0], running(ones, ends).T)


def test_observation_norm_normalizes_every_obs_it_hands_on():
  from torchrl.envs import ObservationNorm

  size = wdodge.make("Direction-v0").obs_size
  loc, scale = torch.linspace(-1.0, 1.0, size), torch.linspace(0.5, 2.0, size)
  rollout, ref = staggered_rollout(ObservationNorm(loc=loc, scale=scale, in_keys=["observation"], standard_normal=True))
  final_obs = torch.stack([step["final_obs"] for step in ref]).transpose(0, 1)  # (N, T, obs)
  torch.testing.assert_close(rollout["next", "observation"], (final_obs - loc) / scale)
  next_first = torch.stack([step["obs"] for step in ref[:-1]]).transpose(0, 1)
  torch.testing.assert_close(rollout["observation"][:, 1:], (next_first - loc) / scale)


@pytest.mark.filterwarnings("ignore:Support of VecNormV2 for containers with non-empty batch-size:UserWarning")
def test_vec_norm_keeps_each_worlds_reward_statistics():
  from torchrl.envs import VecNormV2

  norm = VecNormV2(in_keys=["reward"], out_keys=["reward_norm"], decay=1.0)
  rollout, ref = staggered_rollout(norm)
  rewards = torch.stack([step["reward"] for step in ref])  # (T, N)
  # VecNorm keeps one statistic per batch element: a world's over its own rewards.
  torch.testing.assert_close(norm.loc["reward"], rewards.mean(0).view(NUM_ENVS, 1), rtol=1e-4, atol=1e-5)
  assert rollout["next", "reward_norm"].shape == (NUM_ENVS, STEPS, 1)


def test_vector_env_is_reachable_for_per_world_parameters():
  from wdodge.learners.torchrl import make_env

  env = make_env("DodgeBall-v0", num_envs=NUM_ENVS)
  env.vector_env.set_attr("ball_speed", [1.0, 2.0, 3.0, 4.0])
  assert env.vector_env.get_attr("ball_speed") == (1.0, 2.0, 3.0, 4.0)
  assert env.vector_env.env.params["ball_speed"].tolist() == [1.0, 2.0, 3.0, 4.0]
