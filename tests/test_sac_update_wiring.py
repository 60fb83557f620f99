"""The wiring of one SAC update and of the flat collector, against references rebuilt from
wdodge.sac.losses: which networks and observations each loss reads, the Polyak rate of the
targets, and the bootstrap and successor obs the collector stores at episode ends. Each
would otherwise only show as a slower Pendulum learning curve."""

import copy
from types import SimpleNamespace

import torch

from wdodge.sac import SAC, Batch, ReplayBuffer, SACConfig, TwinQ, losses
from wdodge.sac.collect import FlatCollector

OBS, ACT, HIDDEN, B = 5, 2, (16, 16), 32
SEED = 7  # the update's action draws


def make_agent(**fields) -> tuple[SAC, Batch]:
  """An agent whose target critics differ from its online ones (a fresh init would copy
  them) and whose normaliser has moved, with a batch where next_obs is unlike obs."""
  torch.manual_seed(0)
  config = SACConfig(hidden_sizes=HIDDEN, batch_size=B, init_alpha=0.5, discount=0.9, **fields)
  agent = SAC(OBS, ACT, config, "cpu")
  agent.critic_target.load_state_dict(TwinQ(OBS, ACT, HIDDEN).state_dict())
  agent.observe(torch.randn(200, OBS) * 2 + 1)
  g = torch.Generator().manual_seed(1)
  batch = Batch(
    obs=torch.randn(B, OBS, generator=g),
    action=torch.rand(B, ACT, generator=g) * 2 - 1,
    reward=torch.randn(B, generator=g),
    next_obs=torch.randn(B, OBS, generator=g) * 3 + 2,
    bootstrap=(torch.rand(B, generator=g) < 0.8).float(),
  )
  return agent, batch


def adam_step(module: torch.nn.Module, loss: torch.Tensor, lr: float) -> None:
  params = list(module.parameters())
  for param, grad in zip(params, torch.autograd.grad(loss, params)):
    param.grad = grad
  torch.optim.Adam(params, lr=lr).step()


def reference_update(agent: SAC, batch: Batch) -> SimpleNamespace:
  """Algorithm 1's critic then actor step on copies of the agent's networks, the actions
  drawn from the same seed in the same order as SAC.update."""
  actor, critic, target = (copy.deepcopy(m) for m in (agent.actor, agent.critic, agent.critic_target))
  alpha, config = agent.alpha, agent.config
  obs, next_obs = agent.normalize(batch.obs), agent.normalize(batch.next_obs)
  torch.manual_seed(SEED)
  with torch.no_grad():
    next_action, next_log_prob = actor.sample(next_obs)
    next_q1, next_q2 = target(next_obs, next_action)
    y = losses.soft_q_target(batch.reward, batch.bootstrap, next_q1, next_q2, next_log_prob, alpha, config.discount)
  critic_loss = losses.critic_loss(*critic(obs, batch.action), y)
  adam_step(critic, critic_loss, config.critic_lr)
  action, log_prob = actor.sample(obs)
  actor_loss = losses.actor_loss(log_prob, *critic(obs, action), alpha)
  adam_step(actor, actor_loss, config.actor_lr)
  return SimpleNamespace(actor=actor, critic=critic, critic_loss=critic_loss, actor_loss=actor_loss, log_prob=log_prob)


def seeded_update(agent: SAC, batch: Batch) -> dict[str, torch.Tensor]:
  torch.manual_seed(SEED)
  return agent.update(batch)


def assert_same_params(got: torch.nn.Module, want: torch.nn.Module) -> None:
  for (name, value), expected in zip(got.named_parameters(), want.parameters()):
    torch.testing.assert_close(value, expected, msg=name)


def test_polyak_update_moves_the_targets_tau_of_the_way_to_the_online_critics():
  tau = 0.25  # 1 - tau would move them three quarters of the way
  agent, batch = make_agent(tau=tau)
  old = [p.clone() for p in agent.critic_target.parameters()]
  assert any(not torch.equal(a, b) for a, b in zip(old, agent.critic.parameters()))
  agent.update(batch)
  for target, before, online in zip(agent.critic_target.parameters(), old, agent.critic.parameters()):
    torch.testing.assert_close(target, (1 - tau) * before + tau * online)


def test_critic_step_regresses_on_the_target_critics_soft_value():
  agent, batch = make_agent()
  want = reference_update(agent, batch)
  got = seeded_update(agent, batch)
  torch.testing.assert_close(got["critic_loss"], want.critic_loss.detach())
  assert_same_params(agent.critic, want.critic)


def test_actor_step_is_taken_on_the_batch_obs():
  agent, batch = make_agent()
  want = reference_update(agent, batch)
  got = seeded_update(agent, batch)
  torch.testing.assert_close(got["actor_loss"], want.actor_loss.detach())
  torch.testing.assert_close(got["entropy"], -want.log_prob.detach().mean())
  assert_same_params(agent.actor, want.actor)


class EndingEnv:
  """Three worlds for one step: world 0 runs on, world 1 terminates, world 2 is truncated
  (a time limit), both autoreset. obs = (world, steps into the episode): an ended world's
  final obs has step 1, its reset obs step 0."""

  num_worlds, obs_size, action_size = 3, 2, 1
  device = torch.device("cpu")

  def __init__(self):
    self.episode_step = torch.zeros(3)

  def _obs(self) -> torch.Tensor:
    return torch.stack([torch.arange(3.0), self.episode_step], dim=1)

  def reset(self, seed: int | None = None) -> torch.Tensor:
    self.episode_step.zero_()
    return self._obs()

  def step(self, action: torch.Tensor):
    self.episode_step += 1
    terminated, truncated = torch.tensor([False, True, False]), torch.tensor([False, False, True])
    final_obs = self._obs()
    self.episode_step[terminated | truncated] = 0
    return self._obs(), torch.tensor([1.0, 2.0, 3.0]), terminated, truncated, {"final_obs": final_obs}


def collect_one_step() -> dict[str, torch.Tensor]:
  """The replay rows (one per world, in world order) of one flat-collector step."""
  torch.manual_seed(0)
  env = EndingEnv()
  replay = ReplayBuffer(8, env.obs_size, env.action_size, "cpu")
  agent = SAC(env.obs_size, env.action_size, SACConfig(hidden_sizes=(8,)), "cpu")
  collector = FlatCollector(env, agent, replay)
  collector.reset(seed=0)
  collector.step(random_actions=False)
  assert len(replay) == 3
  return {name: value[:3] for name, value in replay.storage.items()}


def test_flat_collector_bootstraps_through_truncation_but_not_termination():
  rows = collect_one_step()
  torch.testing.assert_close(rows["bootstrap"], torch.tensor([1.0, 0.0, 1.0]))  # running, terminated, truncated
  torch.testing.assert_close(rows["reward"], torch.tensor([1.0, 2.0, 3.0]))


def test_flat_collector_stores_the_final_obs_of_ended_episodes_not_their_reset_obs():
  rows = collect_one_step()
  torch.testing.assert_close(rows["obs"], torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))
  torch.testing.assert_close(rows["next_obs"], torch.tensor([[0.0, 1.0], [1.0, 1.0], [2.0, 1.0]]))
