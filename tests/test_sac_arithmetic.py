"""The learner's arithmetic options: the fused twin critic against two separate critics
(values, gradients, updates, checkpoints both ways), bf16 autocast against float32, and
TF32 refused off CUDA."""

import copy

import pytest
import torch

from wdodge.sac import SAC, ReplayBuffer, SACConfig, TwinQ, UpdateStep
from wdodge.sac.networks import FusedTwinQ

OBS, ACT, HIDDEN = 7, 3, (16, 16)


def test_fused_critic_gives_the_two_critics_values_and_gradients():
  twin = TwinQ(OBS, ACT, HIDDEN)
  fused = FusedTwinQ(OBS, ACT, HIDDEN)
  fused.load_state_dict(twin.state_dict())  # an independent init, copied over
  obs, action = torch.randn(33, OBS, requires_grad=True), torch.randn(33, ACT)
  for got, want in zip(fused(obs, action), twin(obs, action)):
    assert got.shape == (33,)
    torch.testing.assert_close(got, want, rtol=1e-6, atol=1e-6)
  (g_fused,) = torch.autograd.grad(sum(q.square().sum() for q in fused(obs, action)), obs)
  (g_twin,) = torch.autograd.grad(sum(q.square().sum() for q in twin(obs, action)), obs)
  torch.testing.assert_close(g_fused, g_twin, rtol=1e-5, atol=1e-6)
  assert list(fused.state_dict()) == list(twin.state_dict())  # the two-critic layout, in TwinQ's order
  for name, value in twin.state_dict().items():
    torch.testing.assert_close(fused.state_dict()[name], value, rtol=0, atol=0, msg=name)
  with pytest.raises(RuntimeError, match="Missing key"):
    fused.load_state_dict({k: v for k, v in twin.state_dict().items() if k != "q2.4.bias"})


def _train(updates: int, load_at: int | None = None, state=None, **fields) -> tuple[SAC, list[dict]]:
  torch.manual_seed(0)
  agent = SAC(OBS, ACT, SACConfig(hidden_sizes=HIDDEN, batch_size=32, **fields), "cpu")
  replay = ReplayBuffer(256, OBS, ACT, "cpu")
  g = torch.Generator().manual_seed(1)
  replay.add(torch.randn(256, OBS, generator=g), torch.rand(256, ACT, generator=g) * 2 - 1,
             torch.randn(256, generator=g), torch.randn(256, OBS, generator=g), torch.ones(256))  # fmt: skip
  step, metrics = UpdateStep(agent, replay), []
  for i in range(updates):
    if i == load_at:
      agent.load_state_dict(copy.deepcopy(state))  # Adam adopts a state's tensors: keep the original intact
    metrics.append({name: value.clone() for name, value in step().items()})
  return agent, metrics


def _assert_same(a: SAC, b: SAC, metrics_a, metrics_b, tol: float = 1e-5):
  for name, value in a.state_dict()["critic"].items():
    torch.testing.assert_close(b.state_dict()["critic"][name], value, rtol=tol, atol=tol, msg=name)
  for i, (ma, mb) in enumerate(zip(metrics_a, metrics_b)):
    for name in ma:
      torch.testing.assert_close(mb[name], ma[name], rtol=tol, atol=tol, msg=f"update {i}: {name}")


def test_fused_critic_updates_as_two_critics_and_checkpoints_cross_load():
  twin, twin_metrics = _train(5)
  fused, fused_metrics = _train(5, fused_critic=True)
  _assert_same(twin, fused, twin_metrics, fused_metrics)
  # Adam's moments travel in the two-critic layout: a fused agent resumes a two-critic checkpoint and back.
  saved = _train(4)[0].state_dict()  # loaded after 3 updates: a step ahead of the run it joins
  assert len(fused.state_dict()["critic_opt"]["state"]) == len(saved["critic_opt"]["state"]) == 12
  resumed_twin, m_twin = _train(6, load_at=3, state=saved)
  resumed_fused, m_fused = _train(6, load_at=3, state=saved, fused_critic=True)
  _assert_same(resumed_twin, resumed_fused, m_twin, m_fused)
  back, m_back = _train(6, load_at=3, state=_train(4, fused_critic=True)[0].state_dict())
  _assert_same(resumed_twin, back, m_twin, m_back)
  torch.testing.assert_close(m_fused[-1]["critic_loss"], m_twin[-1]["critic_loss"])
  assert not torch.equal(m_twin[3]["critic_loss"], twin_metrics[3]["critic_loss"])  # the load did change the run


def test_bf16_autocast_is_close_to_float32_but_not_equal():
  agent = SAC(OBS, ACT, SACConfig(hidden_sizes=HIDDEN, precision="bf16"), "cpu")
  obs, action = torch.randn(64, OBS), torch.rand(64, ACT) * 2 - 1
  full = agent.critic(obs, action)
  with agent._autocast():
    low = agent.critic(obs, action)
    mean, _ = agent.actor.distribution(obs)
  assert mean.dtype == torch.float32 and all(q.dtype == torch.float32 for q in low)  # float32 out of the networks
  for got, want in zip(low, full):
    assert not torch.equal(got, want)  # the matmuls did run in bfloat16
    torch.testing.assert_close(got, want, rtol=0.05, atol=0.02)
  _, metrics = _train(3, precision="bf16", fused_critic=True)
  _, reference = _train(3)
  assert all(torch.isfinite(value).all() for value in metrics[-1].values())
  torch.testing.assert_close(metrics[-1]["critic_loss"], reference[-1]["critic_loss"], rtol=0.05, atol=0.01)


def test_arithmetic_options_refused_where_they_cannot_run():
  with pytest.raises(ValueError, match="sac.precision='tf32' needs a CUDA device .*got device 'cpu'"):
    SAC(OBS, ACT, SACConfig(precision="tf32"), "cpu")
  with pytest.raises(ValueError, match="precision must be 'float32', 'tf32' or 'bf16', got 'fp16'"):
    SACConfig(precision="fp16")
  with pytest.raises(ValueError, match="fused_critic must be True or False, got 1"):
    SACConfig(fused_critic=1)
