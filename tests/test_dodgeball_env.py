"""Task invariants of DodgeBall-v0, measured through the env on Warp's CPU device."""

import numpy as np
import pytest
import torch

import wdodge
from wdodge.envs.base import FAULTS

NWORLD = 4
BALL = slice(15, 18)  # ball position in qpos; its linear velocity is qvel[14:17]


@pytest.fixture(scope="module")
def still_episode():
  """One full episode of a motionless policy, recorded step by step."""
  env = wdodge.make("DodgeBall-v0", num_worlds=NWORLD, seed=3)
  obs0 = env.reset().clone()
  action = torch.zeros(NWORLD, env.action_size)
  record = {key: [] for key in ("qpos", "qvel", "reward", "truncated", "terminated", "balls", "hits", "obs")}
  record["start_qpos"] = env.state["qpos"].clone()
  record["start_qvel"] = env.state["qvel"].clone()
  for _ in range(env.max_episode_steps + 1):
    obs, reward, terminated, truncated, info = env.step(action)
    record["qpos"].append(env.state["qpos"].clone())
    record["qvel"].append(env.state["qvel"].clone())
    record["reward"].append(reward.clone())
    record["terminated"].append(terminated.clone())
    record["truncated"].append(truncated.clone())
    record["balls"].append(info["balls_spawned"].clone())
    record["hits"].append(info["hits"].clone())
    record["obs"].append(obs.clone())
    if truncated.any():
      record["final"] = {k: v.clone() for k, v in info.items()}
  record = {k: torch.stack(v) if isinstance(v, list) else v for k, v in record.items()}
  record["obs0"] = obs0
  return env, record


def _ball_offset(qpos):
  return qpos[..., BALL] - qpos[..., 0:3]


def test_first_ball_spawns_at_distance_and_speed(still_episode):
  env, rec = still_episode
  offset = _ball_offset(rec["start_qpos"])
  np.testing.assert_allclose(torch.linalg.norm(offset[:, :2], dim=1), 5.0, rtol=1e-5)
  speed = torch.linalg.norm(rec["start_qvel"][:, 14:17], dim=1)
  np.testing.assert_allclose(speed, 2.0, rtol=1e-5)
  heights = rec["start_qpos"][:, 17]
  assert ((heights >= 0.3) & (heights <= 0.9)).all()
  # Aimed at the torso: the velocity is anti-parallel to the torso-to-ball offset.
  direction = rec["start_qvel"][:, 14:17] / speed[:, None]
  np.testing.assert_allclose(direction, -offset / torch.linalg.norm(offset, dim=1, keepdim=True), atol=1e-5)


def test_ball_respawns_every_100_steps(still_episode):
  env, rec = still_episode
  balls = rec["balls"][: env.max_episode_steps]  # step t of the record is after env step t + 1
  steps = torch.arange(1, env.max_episode_steps + 1)
  expected = 1 + steps // 100
  expected[-1] = 1  # the 1,000th step ended the episode: the next one's first ball
  np.testing.assert_array_equal(balls, expected[:, None].expand_as(balls))
  for t in (100, 500, 900):
    offset = _ball_offset(rec["qpos"][t - 1])
    np.testing.assert_allclose(torch.linalg.norm(offset[:, :2], dim=1), 5.0, rtol=1e-5)


def test_ball_flies_straight_at_constant_speed_until_contact(still_episode):
  env, rec = still_episode
  speed = torch.linalg.norm(rec["qvel"][:20, :, 14:17], dim=2)  # 1 m flown, far from the ant
  np.testing.assert_allclose(speed, 2.0, rtol=1e-4)
  heights = rec["qpos"][:20, :, 17]
  velocity_z = rec["start_qvel"][:, 16]
  np.testing.assert_allclose(heights[-1] - rec["start_qpos"][:, 17], velocity_z * 20 * 0.05, atol=1e-4)


def test_still_ant_is_hit_by_most_balls_and_each_ball_once(still_episode):
  env, rec = still_episode
  final = rec["final"]
  assert (final["episode_balls"] == 10).all()
  assert (final["episode_hits"] >= 8).all(), final["episode_hits"]
  rewards = rec["reward"][: env.max_episode_steps]
  assert set(rewards.unique().tolist()) <= {0.0, -5.0}
  # One hit per ball at most: between two spawns a world scores -5 at most once.
  per_ball = rewards.reshape(10, 100, NWORLD).sum(dim=1)
  assert (per_ball >= -5.0).all()
  np.testing.assert_allclose(final["episode_return"], rewards.sum(dim=0))
  np.testing.assert_allclose(final["episode_return"], -5.0 * final["episode_hits"].float())
  assert ((final["episode_return"] >= -50.0) & (final["episode_return"] <= 0.0)).all()


def test_episode_truncates_at_1000_steps_and_resets(still_episode):
  env, rec = still_episode
  truncated = rec["truncated"]
  assert not truncated[: env.max_episode_steps - 1].any()
  assert truncated[env.max_episode_steps - 1].all()
  assert not rec["terminated"].any()
  assert (rec["final"]["episode_length"] == 1000).all()
  # The obs returned with the truncation is the next episode's first: the ball is 5 m away again.
  obs = rec["obs"][env.max_episode_steps - 1]
  np.testing.assert_allclose(torch.linalg.norm(obs[:, 27:29], dim=1), 5.0, rtol=1e-5)
  # final_obs is the ended episode's last obs, before the reset.
  ended = rec["final"]["final_obs"]
  assert not torch.allclose(ended, obs)
  assert (rec["hits"][env.max_episode_steps - 1] == 0).all()


def test_observation_layout(still_episode):
  env, rec = still_episode
  qpos, qvel, obs = rec["qpos"][10], rec["qvel"][10], rec["obs"][10]
  np.testing.assert_allclose(obs[:, :13], qpos[:, 2:15])
  np.testing.assert_allclose(obs[:, 13:27], qvel[:, :14])
  np.testing.assert_allclose(obs[:, 27:30], _ball_offset(qpos), atol=1e-6)
  np.testing.assert_allclose(obs[:, 30:33], qvel[:, 14:17])


def test_partial_observation_hides_far_ball():
  env = wdodge.make("DodgeBall-v0", num_worlds=NWORLD, seed=5, partial=True)
  env.reset()
  action = torch.zeros(NWORLD, env.action_size)
  seen = hidden = 0
  for _ in range(60):
    obs, *_ = env.step(action)
    distance = torch.linalg.norm(_ball_offset(env.state["qpos"]), dim=1)
    visible = distance <= 4.0
    np.testing.assert_allclose(obs[visible, 27:30], _ball_offset(env.state["qpos"])[visible], atol=1e-6)
    assert (obs[~visible, 27:] == 0.0).all()
    seen += int(visible.sum())
    hidden += int((~visible).sum())
  assert seen > 0 and hidden > 0
  env.params["visibility_radius"].fill_(float("inf"))
  obs, *_ = env.step(action)
  assert (obs[:, 27:30] != 0.0).all()


def test_same_seed_same_run_and_graph_matches_eager():
  def run(seed, graph):
    env = wdodge.make("DodgeBall-v0", num_worlds=2, seed=seed, graph=graph)
    env.reset()
    generator = torch.Generator().manual_seed(0)
    trajectory = []
    for _ in range(30):
      action = torch.rand(2, env.action_size, generator=generator) * 2 - 1
      obs, reward, *_ = env.step(action)
      trajectory.append(torch.cat([obs, reward[:, None]], dim=1).clone())
    return torch.stack(trajectory)

  first = run(11, graph=True)
  np.testing.assert_array_equal(first, run(11, graph=True))
  np.testing.assert_array_equal(first, run(11, graph=False))
  assert not torch.equal(first, run(12, graph=True))


def test_a_worlds_run_depends_on_its_seed_and_index_alone():
  """World 0 steps the same alone as beside other worlds doing other things (its random
  stream is keyed by the seed and its index), balls and hits included."""

  def world0(num_worlds, others):
    env = wdodge.make("DodgeBall-v0", num_worlds=num_worlds, seed=5, respawn_period=10, spawn_distance=1.0)
    env.reset()
    generator = torch.Generator().manual_seed(0)
    trajectory = []
    for _ in range(40):
      action = torch.full((num_worlds, env.action_size), others)
      action[0] = torch.rand(env.action_size, generator=generator) * 2 - 1
      obs, reward, *_ = env.step(action)
      trajectory.append(torch.cat([obs[0], reward[:1], env.info["hits"][:1].float()]).clone())
    return torch.stack(trajectory)

  alone = world0(1, 0.0)
  assert alone[:, -1].max() > 0  # a ball hit it: the respawn and hit streams are in the comparison
  np.testing.assert_array_equal(alone, world0(3, 1.0))
  np.testing.assert_array_equal(alone, world0(3, -1.0))


def test_reset_with_seed_reproduces_and_without_continues():
  env = wdodge.make("DodgeBall-v0", num_worlds=3, seed=0)
  first = env.reset(seed=7).clone()
  np.testing.assert_array_equal(first, env.reset(seed=7))
  assert not torch.equal(first, env.reset())


def test_nan_world_is_reset_and_counted():
  env = wdodge.make("DodgeBall-v0", num_worlds=3, seed=0)
  env.reset()
  action = torch.zeros(3, env.action_size)
  for _ in range(5):
    env.step(action)
  env.state["qvel"][1, 3] = float("nan")
  obs, reward, terminated, truncated, info = env.step(action)
  assert info["bad_reset"].tolist() == [False, True, False]
  assert info["nan_physics"].tolist() == [False, True, False] and not (info["overflow"] | info["bad_action"]).any()
  assert truncated.tolist() == [False, True, False]
  assert not terminated.any()
  assert reward[1] == 0.0
  assert int(env.counters["bad_resets"][0]) == 1 and env.faults() == {**dict.fromkeys(FAULTS, 0), "nan_physics": 1}
  assert torch.isfinite(obs).all() and torch.isfinite(env.state["qpos"]).all()
  # No successor obs to bootstrap from: zeros, not the NaN state's (docs/learners.md's recipe reads it).
  assert (info["final_obs"][1] == 0).all() and torch.equal(info["final_obs"][[0, 2]], obs[[0, 2]])
  obs, *_ = env.step(action)
  assert torch.isfinite(obs).all() and not info["bad_reset"].any()


def test_terminates_when_unhealthy_if_enabled():
  env = wdodge.make("DodgeBall-v0", num_worlds=2, seed=0, terminate_when_unhealthy=True, healthy_z_range=(0.6, 1.0))
  env.reset()
  action = torch.zeros(2, env.action_size)
  ended = torch.zeros(2, dtype=torch.bool)
  for step in range(1, 40):
    _, _, terminated, truncated, info = env.step(action)
    assert not truncated.any()
    first = terminated & ~ended
    assert (info["episode_length"][first] == step).all()
    assert (env.state["qpos"][first, 2] >= 0.6).all()  # already reset to a standing start
    ended |= terminated
  assert ended.all()  # the motionless ant sinks below 0.6 m


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_set_state_replays_the_steps_that_followed_get_state(task):
  def actions():
    generator = torch.Generator().manual_seed(1)
    return [torch.rand(3, 8, generator=generator) * 2 - 1 for _ in range(40)]

  env = wdodge.make(task, num_worlds=3, seed=6, max_episode_steps=25)
  env.reset()
  for action in actions()[:15]:
    env.step(action)
  saved = env.get_state()
  first = [torch.cat([o.clone(), r[:, None].clone()], 1) for o, r, *_ in (env.step(a) for a in actions())]
  other = wdodge.make(task, num_worlds=3, seed=99, max_episode_steps=25)
  other.reset()
  np.testing.assert_array_equal(other.set_state(saved), saved["obs"])
  again = [torch.cat([o.clone(), r[:, None].clone()], 1) for o, r, *_ in (other.step(a) for a in actions())]
  np.testing.assert_array_equal(torch.stack(first), torch.stack(again))  # through an episode end too
  with pytest.raises(ValueError, match=r"state must hold every field of get_state\(\); missing \['qpos'\]"):
    other.set_state({k: v for k, v in saved.items() if k != "qpos"})


def test_info_is_a_new_dict_each_step_of_the_same_tensors():
  env = wdodge.make("DodgeBall-v0", 2)
  env.reset(seed=0)
  *_, first = env.step(torch.zeros(2, 8))
  first.pop("final_obs"), first.pop("done")
  first["mine"] = 1
  *_, second = env.step(torch.zeros(2, 8))
  assert first is not second and "mine" not in second and {"final_obs", "done"} <= set(second)
  assert all(second[k] is v for k, v in env.info.items())


def test_final_obs_is_every_worlds_successor_obs():
  # Shots at the end of step 10: worlds that go on show them in obs and in final_obs alike;
  # worlds that ended at 10 show their last episode's ball in final_obs.
  env = wdodge.make("DodgeBall-v0", 4, respawn_period=10, max_episode_steps=30)
  env.reset(seed=3)
  env.set_params(torch.tensor([0, 1]), max_episode_steps=10)
  for _ in range(10):
    obs, _, _, _, info = env.step(torch.zeros(4, 8))
  assert info["ball_spawned"][:, 0].all() and info["done"].tolist() == [True, True, False, False]
  torch.testing.assert_close(info["final_obs"][2:], obs[2:], rtol=0, atol=0)
  assert (info["final_obs"][:2, 27:] != obs[:2, 27:]).any(1).all()


def test_final_obs_is_the_ended_episodes_last_step():
  # Two envs alike but for the step limit: where one truncates, its final_obs is the other's obs.
  ends, runs_on = (wdodge.make("DodgeBall-v0", 2, max_episode_steps=limit) for limit in (6, 30))
  ends.reset(seed=5), runs_on.reset(seed=5)
  actions = torch.rand(6, 2, 8, generator=torch.Generator().manual_seed(0)) * 2 - 1
  for action in actions:
    _, _, _, truncated, info = ends.step(action)
    obs, *_ = runs_on.step(action)
  assert truncated.all()
  torch.testing.assert_close(info["final_obs"], obs, rtol=0, atol=0)
