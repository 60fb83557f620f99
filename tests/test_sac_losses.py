"""The learner's maths on tiny tensors, checked against values computed by hand:
the SAC losses (Haarnoja et al. 2018b, arXiv:1812.05905), the tanh-squashed log density,
the running normaliser, the replay buffer's circular masked insert, the update schedule
and config validation."""

import math

import numpy as np
import pytest
import torch

from wdodge.sac import Actor, ReplayBuffer, RunningNormalizer, SACConfig, UpdateSchedule, losses
from wdodge.sac.networks import gaussian_log_prob, tanh_log_det_jacobian


def t(*values: float) -> torch.Tensor:
  return torch.tensor(values, dtype=torch.float32)


def test_soft_q_target_matches_hand_computation():
  # V(s') = min(Q1, Q2) - alpha log pi = [min(3, 4) - 0.2 * 0.5, min(5, 1) - 0.2 * (-1)] = [2.9, 1.2]
  # y = r + gamma * bootstrap * V = [1 + 0.9 * 2.9, 2 + 0] (the second s' is terminal)
  target = losses.soft_q_target(
    reward=t(1.0, 2.0), bootstrap=t(1.0, 0.0), next_q1=t(3.0, 5.0), next_q2=t(4.0, 1.0),
    next_log_prob=t(0.5, -1.0), alpha=torch.tensor(0.2), discount=0.9,
  )  # fmt: skip
  torch.testing.assert_close(target, t(3.61, 2.0))
  assert not target.requires_grad


def test_soft_q_target_is_detached():
  next_q1 = t(3.0).requires_grad_()
  target = losses.soft_q_target(t(0.0), t(1.0), next_q1, t(4.0), t(0.0), torch.tensor(0.1), 0.99)
  assert not target.requires_grad


def test_critic_loss_is_half_mean_square_per_critic():
  # 0.5 * (mean([0, 1]^2) + mean([1, 3]^2)) = 0.5 * (0.5 + 5) = 2.75
  q1, q2 = t(1.0, 2.0).requires_grad_(), t(0.0, 4.0).requires_grad_()
  loss = losses.critic_loss(q1, q2, t(1.0, 1.0))
  torch.testing.assert_close(loss, torch.tensor(2.75))
  loss.backward()
  torch.testing.assert_close(q1.grad, t(0.0, 0.5))  # (q - y) / B
  torch.testing.assert_close(q2.grad, t(-0.5, 1.5))


def test_actor_loss_uses_min_q_and_constant_alpha():
  # mean(alpha log pi - min(Q1, Q2)) = mean(0.5 * 1 - 1, 0.5 * (-1) - 0) = -0.5
  log_prob = t(1.0, -1.0).requires_grad_()
  alpha = torch.tensor(0.5, requires_grad=True)
  loss = losses.actor_loss(log_prob, t(2.0, 0.0), t(1.0, 3.0), alpha)
  torch.testing.assert_close(loss, torch.tensor(-0.5))
  loss.backward()
  torch.testing.assert_close(log_prob.grad, t(0.25, 0.25))  # alpha / B
  assert alpha.grad is None


def test_alpha_loss_eq18_and_its_gradient():
  # J(alpha) = -alpha * mean(log pi + H) with alpha = 2, log pi = [1, 2], H = -2: -2 * mean([-1, 0]) = 1
  log_alpha = torch.tensor(math.log(2.0), requires_grad=True)
  log_prob = t(1.0, 2.0).requires_grad_()
  loss = losses.alpha_loss(log_alpha, log_prob, target_entropy=-2.0)
  torch.testing.assert_close(loss, torch.tensor(1.0))
  loss.backward()
  torch.testing.assert_close(log_alpha.grad, torch.tensor(1.0))  # d/dlog(alpha) = the loss itself
  assert log_prob.grad is None
  # Entropy above target (log pi + H < 0) -> positive gradient -> gradient descent lowers alpha.


def test_tanh_gaussian_log_prob_matches_naive_float64():
  # log pi(a) = log N(u; mean, std) - sum log(1 - tanh(u)^2), a = tanh(u) (Appendix C); the
  # naive form is exact enough in float64 away from saturation.
  torch.manual_seed(0)
  mean, log_std = torch.randn(64, 3), torch.randn(64, 3).clamp(-2, 1)
  pre_tanh = (mean + log_std.exp() * torch.randn(64, 3) * 3.0).clamp(-8, 8)
  ours = gaussian_log_prob(pre_tanh, mean, log_std) - tanh_log_det_jacobian(pre_tanh)
  u = pre_tanh.double()
  base = torch.distributions.Normal(mean.double(), log_std.exp().double())
  reference = (base.log_prob(u) - torch.log(1.0 - torch.tanh(u) ** 2)).sum(-1)
  torch.testing.assert_close(ours.double(), reference, rtol=1e-5, atol=1e-4)


def test_actor_sample_and_mode_are_bounded_and_consistent():
  torch.manual_seed(0)
  actor = Actor(5, 3, (16,))
  obs = torch.randn(32, 5) * 10
  action, log_prob = actor.sample(obs)
  assert action.shape == (32, 3) and log_prob.shape == (32,)
  assert action.abs().max() <= 1.0 and torch.isfinite(log_prob).all()
  mean, _ = actor.distribution(obs)
  torch.testing.assert_close(actor.mode(obs), torch.tanh(mean))


def test_normalizer_matches_numpy_over_masked_batches():
  rng = np.random.default_rng(0)
  norm = RunningNormalizer(3)
  kept = []
  for size in (5, 1, 17, 8):
    x = rng.normal(2.0, 3.0, size=(size, 3)).astype(np.float32)
    mask = rng.random(size) < 0.7
    norm.update(torch.from_numpy(x), torch.from_numpy(mask))
    kept.append(x[mask])
  norm.update(torch.zeros(4, 3), torch.zeros(4, dtype=torch.bool))  # nothing kept: no change
  rows = np.concatenate(kept)
  np.testing.assert_allclose(norm.mean.numpy(), rows.mean(0), rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(norm.var.numpy(), rows.var(0), rtol=1e-4, atol=1e-5)
  assert float(norm.count) == len(rows)
  expected = (rows[:2] - rows.mean(0)) / np.sqrt(rows.var(0) + 1e-8)
  np.testing.assert_allclose(norm(torch.from_numpy(rows[:2])).numpy(), expected, rtol=1e-4, atol=1e-4)


def add_rows(buffer: ReplayBuffer, values: list[float], mask: list[bool] | None = None) -> None:
  v = torch.tensor(values)
  m = None if mask is None else torch.tensor(mask)
  buffer.add(v[:, None], v[:, None] + 0.5, v, v[:, None] + 100, torch.ones_like(v), mask=m)


def test_replay_wraps_around_and_skips_masked_rows():
  buffer = ReplayBuffer(capacity=5, obs_size=1, action_size=1, device="cpu")
  add_rows(buffer, [0.0, 1.0, 2.0])
  add_rows(buffer, [3.0, -1.0, 4.0, 5.0], mask=[True, False, True, True])  # 5 overwrites 0
  assert len(buffer) == 5 and int(buffer.ptr) == 1
  torch.testing.assert_close(buffer.storage["obs"][:5, 0], t(5.0, 1.0, 2.0, 3.0, 4.0))
  torch.testing.assert_close(buffer.storage["next_obs"][:5, 0], t(105.0, 101.0, 102.0, 103.0, 104.0))
  torch.testing.assert_close(buffer.storage["action"][:5, 0], t(5.5, 1.5, 2.5, 3.5, 4.5))


def test_replay_samples_only_filled_rows_and_keeps_transitions_whole():
  torch.manual_seed(0)
  buffer = ReplayBuffer(capacity=100, obs_size=1, action_size=1, device="cpu")
  add_rows(buffer, [10.0, 20.0, 30.0])
  batch = buffer.sample(3000)
  assert set(batch.reward.tolist()) == {10.0, 20.0, 30.0}
  torch.testing.assert_close(batch.obs[:, 0], batch.reward)
  torch.testing.assert_close(batch.next_obs[:, 0], batch.reward + 100)
  counts = torch.bincount((batch.reward / 10).long())[1:]
  assert counts.min() > 850  # uniform: ~1000 each


def test_replay_rejects_a_batch_larger_than_capacity():
  buffer = ReplayBuffer(capacity=2, obs_size=1, action_size=1, device="cpu")
  with pytest.raises(ValueError, match="capacity"):
    add_rows(buffer, [1.0, 2.0, 3.0])


def test_replay_larger_than_the_machine_is_refused_before_allocating(monkeypatch):
  """Not torch's allocator error with a traceback: the bound, per transition, on this device."""
  monkeypatch.setattr("os.sysconf", lambda name: {"SC_PHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}[name])
  # 4,096,000 bytes at 4 * (2 * 3 + 2 + 2) = 40 bytes a transition: 102,400 rows, one of them scratch.
  with pytest.raises(ValueError, match=r"capacity must be at most 102,399 transitions on cpu \(40 bytes each"):
    ReplayBuffer(capacity=102_400, obs_size=3, action_size=2, device="cpu")
  assert ReplayBuffer(capacity=102_399, obs_size=3, action_size=2, device="cpu").capacity == 102_399


def test_update_schedule_paper_protocol():
  # 2,000 samples from 8 worlds at 0.1 updates per sample after a 400-sample warm-up.
  schedule = UpdateSchedule(utd_ratio=0.1, learning_starts=400)
  owed = [schedule.owed(samples) for samples in range(8, 2001, 8)]
  assert sum(owed[:50]) == 0  # up to 400 samples
  assert sum(owed) == 160 and max(owed) == 1


def test_update_schedule_large_batch():
  schedule = UpdateSchedule(utd_ratio=1 / 1024, learning_starts=0)
  assert [schedule.owed(4096 * i) for i in range(1, 4)] == [4, 4, 4]


@pytest.mark.parametrize(
  "field, value, message",
  [
    ("batch_size", 0, "batch_size must be an int >= 1"),
    ("actor_lr", -1e-3, "actor_lr must be a finite float > 0"),
    ("critic_lr", 0.0, "critic_lr must be a finite float > 0"),
    ("discount", 1.5, r"discount must be in \[0, 1\]"),
    ("tau", 0.0, r"tau must be in \(0, 1\]"),
    ("buffer_size", 0, "buffer_size must be an int >= 1"),
    ("utd_ratio", -0.1, "utd_ratio must be a finite float > 0"),
    ("hidden_sizes", (), "hidden_sizes must be a non-empty tuple"),
    ("learning_starts", -1, "learning_starts must be an int >= 0"),
  ],
)
def test_bad_sac_config_names_field_and_range(field, value, message):
  with pytest.raises(ValueError, match=message):
    SACConfig(**{field: value})
