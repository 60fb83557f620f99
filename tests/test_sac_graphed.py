"""The update step replayed as a CUDA graph matches the eager update (CUDA only), and the
option is refused off CUDA."""

import pytest
import torch

from wdodge.sac import SAC, ReplayBuffer, SACConfig, UpdateStep

OBS, ACT, BATCH = 11, 3, 64
cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def test_cuda_graph_is_refused_off_cuda():
  with pytest.raises(ValueError, match="sac.cuda_graph needs a CUDA device .*got device 'cpu'"):
    SAC(OBS, ACT, SACConfig(cuda_graph=True), "cpu")


def add_rows(replay: ReplayBuffer, agent: SAC, rows: int, seed: int) -> None:
  """Appends the same pseudo-random transitions for a given seed; also moves the normaliser."""
  g = torch.Generator().manual_seed(seed)
  obs, next_obs = torch.randn(rows, OBS, generator=g) * 2 + 1, torch.randn(rows, OBS, generator=g)
  action, reward = torch.rand(rows, ACT, generator=g) * 2 - 1, torch.randn(rows, generator=g)
  bootstrap = (torch.rand(rows, generator=g) > 0.1).float()
  to = replay.device
  replay.add(obs.to(to), action.to(to), reward.to(to), next_obs.to(to), bootstrap.to(to))
  agent.observe(obs.to(to))


def train(cuda_graph: bool, updates: int, load_at: int | None = None, **fields) -> tuple[SAC, list[dict]]:
  """Interleaves inserts, normaliser updates and gradient steps, as a training epoch does."""
  torch.manual_seed(0)
  config = SACConfig(hidden_sizes=(32, 32), batch_size=BATCH, cuda_graph=cuda_graph, **fields)
  agent = SAC(OBS, ACT, config, "cuda")
  replay = ReplayBuffer(1000, OBS, ACT, "cuda")
  step = UpdateStep(agent, replay)
  metrics = []
  for i in range(updates):
    add_rows(replay, agent, 16, seed=i)  # the fill level and statistics move between replays
    if i == load_at:
      agent.load_state_dict(agent.state_dict())  # replaces the optimiser state: recapture
    metrics.append({name: value.clone() for name, value in step().items()})
  return agent, metrics


@cuda
@pytest.mark.parametrize(
  "load_at, fields",
  [
    (None, {}),
    (6, {}),
    (6, {"fused_critic": True, "precision": "tf32"}),
    (6, {"fused_critic": True, "precision": "bf16"}),
  ],
)
def test_graphed_update_matches_eager(load_at, fields):
  eager, eager_metrics = train(cuda_graph=False, updates=10, load_at=load_at, **fields)
  graphed, graphed_metrics = train(cuda_graph=True, updates=10, load_at=load_at, **fields)
  for name, value in eager.actor.state_dict().items():
    torch.testing.assert_close(graphed.actor.state_dict()[name], value, rtol=1e-4, atol=1e-5, msg=name)
  for name, value in eager.critic.state_dict().items():
    torch.testing.assert_close(graphed.critic.state_dict()[name], value, rtol=1e-4, atol=1e-5, msg=name)
  torch.testing.assert_close(graphed.log_alpha, eager.log_alpha, rtol=1e-5, atol=1e-6)
  for i, (e, g) in enumerate(zip(eager_metrics, graphed_metrics)):
    for name in e:
      torch.testing.assert_close(g[name], e[name], rtol=1e-4, atol=1e-5, msg=f"update {i}: {name}")
