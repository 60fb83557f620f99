"""The feudal agent: subgoals, the frozen low level, and the high level's k-step windows.

Windows are checked on a scripted env whose rewards, episode ends and NaN resets are known
in advance; the frozen low level is checked on the real DodgeBall-v0 through high-level
updates."""

import math
import re

import pytest
import torch

import wdodge
from wdodge.feudal import FeudalCollector, FeudalPolicy, FrozenLowLevel, subgoal
from wdodge.sac import SAC, FrozenPolicy, ReplayBuffer, SACConfig
from wdodge.sac import checkpoint as ckpt

SO_SIZE = 27  # the ant's s_o: qpos without the torso's x, y (13), then qvel (14)

OBS_SIZE = SO_SIZE + 6


def test_subgoal_is_a_unit_direction():
  action = torch.tensor([[0.3, -0.4], [-1.0, 0.0], [1e-3, 1e-3], [3.0, 4.0]])  # shorter and longer than 1
  goal = subgoal(action)
  torch.testing.assert_close(goal.norm(dim=-1), torch.ones(4))
  torch.testing.assert_close(goal[0], torch.tensor([0.6, -0.8]))
  torch.testing.assert_close(goal[2], torch.tensor([math.sqrt(0.5)] * 2))
  torch.testing.assert_close(goal[3], torch.tensor([0.6, 0.8]))


def test_zero_subgoal_maps_to_default_direction():
  goal = subgoal(torch.tensor([[0.0, 0.0], [1e-8, -1e-8]]))
  torch.testing.assert_close(goal, torch.tensor([[1.0, 0.0], [1.0, 0.0]]))


def test_angle_subgoal_by_hand():
  # a = angle / pi, counterclockwise from +x: 0, 90, -90, 180 and 45 degrees.
  goal = subgoal(torch.tensor([[0.0], [0.5], [-0.5], [1.0], [0.25]]))
  r = math.sqrt(0.5)
  expected = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [r, r]])
  torch.testing.assert_close(goal, expected, atol=1e-6, rtol=0)


def test_subgoal_rejects_other_action_sizes():
  message = r"action size \(the subgoal.s\) must be 2 \(a vector\) or 1 \(an angle / pi\), got 3"
  with pytest.raises(ValueError, match=message):
    subgoal(torch.zeros(4, 3))


def low_level_checkpoint(path, normalize: bool = True, seed: int = 0) -> SAC:
  """Writes a checkpoint of an (untrained) low-level SAC with moved normaliser statistics."""
  torch.manual_seed(seed)
  agent = SAC(SO_SIZE + 2, 8, SACConfig(hidden_sizes=(32, 32), normalize_obs=normalize), "cpu")
  agent.observe(torch.randn(100, SO_SIZE + 2) * 3 + 1)
  ckpt.save_atomic({"agent": agent.state_dict()}, path)
  return agent


def test_frozen_low_level_loads_weights_and_normaliser(tmp_path):
  agent = low_level_checkpoint(tmp_path / "low.pt")
  low = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu")
  s_o, goal = torch.randn(7, SO_SIZE), subgoal(torch.randn(7, 2))
  expected = agent.act(torch.cat([s_o, goal], dim=-1), deterministic=True)
  torch.testing.assert_close(low(s_o, goal), expected)
  assert all(not p.requires_grad for p in low.parameters())
  low.train()
  assert not low.training and not low.actor.training
  assert low.action_size == 8


def test_policy_file_drives_the_same_low_level(tmp_path):
  agent = low_level_checkpoint(tmp_path / "low.pt")
  ckpt.save_atomic({"agent": agent.policy_state_dict()}, tmp_path / "policy.pt")
  assert "critic" not in ckpt.load(tmp_path / "policy.pt")["agent"]
  assert (tmp_path / "policy.pt").stat().st_size < (tmp_path / "low.pt").stat().st_size / 2
  full = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu")
  slim = FrozenLowLevel.from_checkpoint(tmp_path / "policy.pt", "cpu")
  s_o, goal = torch.randn(7, SO_SIZE), subgoal(torch.randn(7, 2))
  torch.testing.assert_close(slim(s_o, goal), full(s_o, goal), rtol=0, atol=0)


def test_feudal_policy_holds_each_subgoal_for_k_steps(tmp_path):
  low_agent = low_level_checkpoint(tmp_path / "low.pt")
  high_agent = SAC(OBS_SIZE, 2, SACConfig(hidden_sizes=(16,)), "cpu")
  ckpt.save_atomic({"agent": high_agent.policy_state_dict()}, tmp_path / "high.pt")
  high = FrozenPolicy.from_checkpoint(tmp_path / "high.pt", "cpu")
  policy = FeudalPolicy(high, FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu"), k=3)
  goals = []
  for t in range(7):
    obs = torch.randn(4, OBS_SIZE)
    motor = policy(obs)
    if t % 3 == 0:
      decided = subgoal(high_agent.act(obs, deterministic=True))
    goals.append(policy.goal.clone())
    expected = low_agent.act(torch.cat([obs[:, :SO_SIZE], decided], dim=-1), deterministic=True)
    torch.testing.assert_close(motor, expected)
  assert torch.equal(goals[0], goals[2]) and not torch.equal(goals[2], goals[3])
  assert torch.equal(goals[3], goals[5]) and not torch.equal(goals[5], goals[6])


def test_frozen_low_level_samples_when_asked(tmp_path):
  low_level_checkpoint(tmp_path / "low.pt", normalize=False)
  low = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu", deterministic=False)
  s_o, goal = torch.randn(5, SO_SIZE), subgoal(torch.randn(5, 2))
  assert low.obs_norm is None
  assert not torch.equal(low(s_o, goal), low(s_o, goal))


def test_frozen_low_level_rejects_a_non_low_level_checkpoint(tmp_path):
  agent = SAC(OBS_SIZE, 8, SACConfig(hidden_sizes=(8,)), "cpu")
  ckpt.save_atomic({"agent": agent.state_dict()}, tmp_path / "e2e.pt")
  with pytest.raises(ValueError, match="obs of size 29"):
    FrozenLowLevel.from_checkpoint(tmp_path / "e2e.pt", "cpu", state_size=SO_SIZE)


class ScriptedEnv:
  """Three worlds with known rewards and episode ends (steps t = 1, 2, ...).

  obs[:, 0] = t, obs[:, 1] = steps into the episode, obs[:, 2] = world; reward 10 * world + t.
  World 1 terminates at t = 2, world 2 is truncated at t = 4, world 0 has a NaN reset at t = 5.
  """

  num_worlds, obs_size, action_size = 3, OBS_SIZE, 8
  device = torch.device("cpu")

  def __init__(self):
    self.t = 0
    self.episode_step = torch.zeros(3)
    self.motor: list[torch.Tensor] = []

  def _obs(self) -> torch.Tensor:
    obs = torch.zeros(3, self.obs_size)
    obs[:, 0], obs[:, 1], obs[:, 2] = float(self.t), self.episode_step, torch.arange(3.0)
    return obs

  def reset(self, seed: int | None = None) -> torch.Tensor:
    self.t = 0
    self.episode_step.zero_()
    return self._obs()

  def step(self, action: torch.Tensor):
    self.motor.append(action.clone())
    self.t += 1
    self.episode_step += 1
    reward = 10.0 * torch.arange(3.0) + self.t
    terminated = torch.tensor([False, self.t == 2, False])
    truncated = torch.tensor([False, False, self.t == 4])
    bad_reset = torch.tensor([self.t == 5, False, False])
    final_obs = self._obs()
    done = terminated | truncated | bad_reset
    self.episode_step[done] = 0
    info = {"final_obs": final_obs, "bad_reset": bad_reset, "episode_return": reward, "episode_length": final_obs[:, 1]}
    return self._obs(), reward, terminated, truncated | bad_reset, info


def run_scripted(tmp_path, n_step: int = 1, action_size: int = 2):
  """Six steps of the scripted env with k = 3: the collector, the env and per-step records."""
  torch.manual_seed(0)
  low_level_checkpoint(tmp_path / "low.pt")
  low = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu")
  env = ScriptedEnv()
  high = SAC(OBS_SIZE, action_size, SACConfig(hidden_sizes=(16,), n_step=n_step), "cpu")
  replay = ReplayBuffer(100, OBS_SIZE, action_size, "cpu")
  collector = FeudalCollector(env, high, low, replay, k=3)
  collector.reset(seed=0)
  actions, goals, obs_seen = [], [], []
  for step in range(6):
    obs_seen.append(collector.obs.clone())
    collector.step(random_actions=step % 2 == 0)  # random and policy decisions alike
    actions.append(collector.action.clone())
    goals.append(collector.goal.clone())
  return collector, env, replay, low, actions, goals, obs_seen


@pytest.fixture(params=[2, 1], ids=["vector", "angle"])
def scripted_run(tmp_path, request):
  return run_scripted(tmp_path, action_size=request.param)


def assert_rows(replay: ReplayBuffer, actions: list[torch.Tensor], expected: list[tuple]) -> None:
  """The buffer holds exactly ``expected``, in order: (world, a step t of the window's action,
  decision obs (t, episode step), next obs, reward sum, bootstrap)."""
  assert len(replay) == len(expected)
  s = replay.storage
  for row, (world, t, obs, next_obs, reward_sum, bootstrap) in enumerate(expected):
    assert s["obs"][row, 2] == world
    assert tuple(s["obs"][row, :2].tolist()) == obs
    assert tuple(s["next_obs"][row, :2].tolist()) == next_obs
    assert s["reward"][row].item() == pytest.approx(reward_sum)
    assert s["bootstrap"][row].item() == pytest.approx(bootstrap)
    torch.testing.assert_close(s["action"][row], actions[t - 1][world])


def test_windows_close_after_k_steps_or_at_episode_end(scripted_run):
  collector, _, replay, _, actions, _, _ = scripted_run
  # Closed windows, in insertion order: (world, closing step t, decision obs (t, episode step),
  # next obs, reward sum, bootstrap). World 0's window of t = 4..5 ends in a NaN reset: dropped.
  expected = [
    (1, 2, (0, 0), (2, 2), 11 + 12, 0.0),  # terminated inside the window: final obs, no bootstrap
    (0, 3, (0, 0), (3, 3), 1 + 2 + 3, 1.0),  # k steps
    (2, 3, (0, 0), (3, 3), 21 + 22 + 23, 1.0),
    (2, 4, (3, 3), (4, 4), 24, 1.0),  # truncated after 1 step: final obs, bootstrap
    (1, 5, (2, 0), (5, 3), 13 + 14 + 15, 1.0),  # opened on the reset obs of t = 2
  ]
  assert_rows(replay, actions, expected)
  # The normaliser folds in the decision obs of the stored windows alone, not the dropped one.
  assert collector.high.obs_norm.count.item() == len(expected)


def test_two_window_returns_by_hand(tmp_path):
  """n_step = 2: world 2's first window waits for its second (truncated at t = 4), then both
  are written; world 1's terminated window is written alone; world 0's pending window goes
  with its NaN reset; world 1's window closed at t = 5 is still pending."""
  _, _, replay, _, actions, _, _ = run_scripted(tmp_path, n_step=2)
  gamma = SACConfig().discount
  # (world, decision step, decision obs, next obs, reward sum, bootstrap)
  expected = [
    (1, 1, (0, 0), (2, 2), 11 + 12, 0.0),
    (2, 1, (0, 0), (4, 4), 21 + 22 + 23 + gamma * 24, gamma),
    (2, 4, (3, 3), (4, 4), 24, 1.0),
  ]
  assert_rows(replay, actions, expected)


def test_subgoal_is_held_for_the_window_and_drives_the_low_level(scripted_run):
  collector, env, _, low, actions, goals, obs_seen = scripted_run
  for t in range(6):
    torch.testing.assert_close(goals[t], subgoal(actions[t]))
    torch.testing.assert_close(env.motor[t], low(obs_seen[t][:, :SO_SIZE], goals[t]))
  # World 0 decides before t = 1, 4 and 6 (after the NaN reset): held in between.
  world0 = [a[0] for a in actions]
  assert torch.equal(world0[0], world0[1]) and torch.equal(world0[1], world0[2])
  assert not torch.equal(world0[2], world0[3]) and torch.equal(world0[3], world0[4])
  assert not torch.equal(world0[4], world0[5])
  assert collector.steps.tolist() == [1, 1, 2]  # open windows at the end


@pytest.mark.parametrize("k", [0, -3, 2.5, True, "5"])
def test_collector_and_policy_reject_bad_k(tmp_path, k):
  low_level_checkpoint(tmp_path / "low.pt")
  low = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu")
  high = SAC(OBS_SIZE, 2, SACConfig(hidden_sizes=(8,)), "cpu")
  with pytest.raises(ValueError, match=re.escape(f"k must be an int >= 1, got {k!r}")):
    FeudalCollector(ScriptedEnv(), high, low, ReplayBuffer(10, OBS_SIZE, 2, "cpu"), k=k)
  with pytest.raises(ValueError, match=re.escape(f"k must be an int >= 1, got {k!r}")):
    FeudalPolicy(FrozenPolicy(high.actor, high.obs_norm), low, k=k)


def test_low_level_stays_frozen_through_high_level_updates(tmp_path):
  low_level_checkpoint(tmp_path / "low.pt")
  low = FrozenLowLevel.from_checkpoint(tmp_path / "low.pt", "cpu")
  before = {name: value.clone() for name, value in low.state_dict().items()}
  env = wdodge.make("DodgeBall-v0", num_worlds=4, device="cpu", seed=0)
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(16, 16), batch_size=16), "cpu")
  high_before = [p.clone() for p in high.actor.parameters()]
  replay = ReplayBuffer(1000, env.obs_size, 2, "cpu")
  collector = FeudalCollector(env, high, low, replay, k=2)
  collector.reset(seed=0)
  for step in range(20):
    collector.step(random_actions=step < 10)
    if step >= 4:
      high.update(replay.sample(16))
  assert len(replay) >= 30
  for name, value in low.state_dict().items():
    assert torch.equal(value, before[name]), name
  assert all(p.grad is None and not p.requires_grad for p in low.parameters())
  assert any(not torch.equal(a, b) for a, b in zip(high.actor.parameters(), high_before))
