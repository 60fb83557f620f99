"""SAC is tested by learning (as Brax's sac train_test): Gymnasium's Pendulum-v1, four
copies behind the batched-env API, must be swung up and balanced within 8,000 env
samples. A random policy scores about -1,200 per episode, a solved one about -150."""

import pytest
import torch
from gym_worlds import GymWorlds

from wdodge.sac import SAC, SACConfig, UpdateSchedule, trainer

PENDULUM_SOLVED = -400.0


@pytest.fixture
def one_torch_thread():
  threads = torch.get_num_threads()
  torch.set_num_threads(1)  # small nets: threads cost more than they give on a 2-core machine
  yield
  torch.set_num_threads(threads)


def evaluate(agent: SAC, num_worlds: int = 10, seed: int = 1000) -> float:
  """Mean return of one deterministic episode in each of num_worlds fresh worlds."""
  env = GymWorlds("Pendulum-v1", num_worlds, seed=seed)
  obs, total = env.reset(), torch.zeros(num_worlds)
  for _ in range(env.max_episode_steps):
    obs, reward, _, _, _ = env.step(agent.act(obs, deterministic=True))
    total += reward
  return float(total.mean())


def train_pendulum(seed: int = 0, samples: int = 8_000, num_worlds: int = 4) -> SAC:
  torch.manual_seed(seed)
  env = GymWorlds("Pendulum-v1", num_worlds, seed=seed)
  config = SACConfig(
    hidden_sizes=(64, 64), actor_lr=1e-3, critic_lr=1e-3, alpha_lr=1e-3,
    batch_size=256, buffer_size=50_000, utd_ratio=1.0, learning_starts=1_000,
  )  # fmt: skip
  learner = trainer.flat_learner(env, config)
  learner.collector.reset(seed)
  schedule = UpdateSchedule(config.utd_ratio, config.learning_starts)
  counters = trainer.Counters()
  trainer.run_epoch(learner, schedule, counters, steps=samples // num_worlds)
  assert counters.updates == samples - config.learning_starts
  return learner.agent


def test_sac_solves_pendulum(one_torch_thread):
  agent = train_pendulum()
  score = evaluate(agent)
  assert score > PENDULUM_SOLVED, f"deterministic return {score:.0f} <= {PENDULUM_SOLVED}"
  assert float(agent.alpha) < 0.5  # the temperature came down from 1 as the policy sharpened
