"""Collection and updates overlapped (sac.overlap_updates, wdodge.sac.overlap): the phase
order against hand-computed schedules, the replay window a collection step cannot be writing,
the acting snapshot one update phase old, and (CUDA) the same updates and env samples as the
sequential loop with no host sync in a phase. On the CPU the phases run in order on one stream."""

import copy
import dataclasses

import pytest
import torch
from gym_worlds import GymWorlds
from resumed_runs import straight_and_resumed

from wdodge.sac import SAC, ReplayBuffer, SACConfig, distributed, trainer
from wdodge.sac.agent import UpdateSchedule, check_device
from wdodge.sac.collect import FlatCollector
from wdodge.sac.overlap import ActingCopy, Overlap, Phase, phases
from wdodge.sac.pixels import check_pixel_config

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
CONFIG = SACConfig(hidden_sizes=(16,), batch_size=8, buffer_size=200, utd_ratio=0.5, learning_starts=8)


def sequential_owed(utd_ratio: float, learning_starts: int, worlds: int, steps: int) -> list[int]:
  schedule = UpdateSchedule(utd_ratio, learning_starts)
  return [schedule.owed((t + 1) * worlds) for t in range(steps)]


def test_phases_pair_each_collection_with_the_updates_of_the_step_before_then_flush():
  assert list(phases([0, 2, 0, 1])) == [
    Phase(0, None, 0), Phase(1, 0, 0), Phase(2, 1, 2), Phase(3, 2, 0), Phase(None, 3, 1),
  ]  # fmt: skip
  assert list(phases([])) == []


def test_phases_make_the_sequential_schedules_updates_never_before_their_step_is_collected():
  # 4 worlds, 0.25 updates per sample past 8: after steps 0..5 (4..24 samples) 0, 0, 1, 2, 3, 4 are due.
  owed = sequential_owed(0.25, 8, worlds=4, steps=6)
  assert owed == [0, 0, 1, 1, 1, 1]
  order = list(phases(owed))
  assert sum(p.updates for p in order) == 4 == sum(owed)
  collected_at = {p.collect: i for i, p in enumerate(order) if p.collect is not None}
  for i, phase in enumerate(order):
    if phase.update_step is not None:
      assert collected_at[phase.update_step] < i and phase.updates == owed[phase.update_step]


def filled(capacity: int, rows: int) -> ReplayBuffer:
  """A buffer of 1-wide obs after ``rows`` writes of obs = the write's number (0, 1, ...)."""
  replay = ReplayBuffer(capacity, 1, 1, "cpu")
  for first in range(0, rows, capacity):
    add(replay, first, min(capacity, rows - first))
  return replay


def add(replay: ReplayBuffer, first: int, count: int) -> None:
  obs = torch.arange(first, first + count, dtype=torch.float32)[:, None]
  replay.add(obs, torch.zeros(count, 1), torch.zeros(count), obs, torch.ones(count))


def sampled_obs(replay: ReplayBuffer) -> set[int]:
  torch.manual_seed(0)
  return set(replay.sample(20_000).obs[:, 0].long().tolist())


def test_a_full_ring_never_samples_the_window_the_next_step_writes_and_reaches_every_other_row():
  replay = filled(10, 13)  # rows hold writes 10, 11, 12, 3, ..., 9; the next write goes to row 3
  replay.hold_out(4)
  replay.freeze()
  add(replay, 13, 4)  # the collection step beside the updates: writes 13..16 into rows 3..6
  assert sampled_obs(replay) == {7, 8, 9, 10, 11, 12}  # rows 7..9 and 0..2: all but the window


def test_a_filling_ring_samples_below_its_fill_level_at_the_phase_start():
  replay = filled(10, 5)
  replay.hold_out(3)
  replay.freeze()
  add(replay, 5, 3)
  assert sampled_obs(replay) == {0, 1, 2, 3, 4}
  replay = filled(10, 8)  # the next 4 writes wrap onto rows 0 and 1
  replay.hold_out(4)
  replay.freeze()
  add(replay, 8, 4)
  assert sampled_obs(replay) == {2, 3, 4, 5, 6, 7}


def test_hold_out_refuses_a_window_the_ring_cannot_spare():
  with pytest.raises(ValueError, match=r"rows must be in \[1, capacity \(10\)\), got 10"):
    ReplayBuffer(10, 1, 1, "cpu").hold_out(10)


def overlapped_learner(seed: int = 0) -> trainer.Learner:
  """A Pendulum learner whose collector acts through an ActingCopy (overlapped phases, in order
  on the CPU: sac.overlap_updates itself is CUDA only)."""
  torch.manual_seed(seed)
  env = GymWorlds("Pendulum-v1", 2, seed=seed)
  agent = SAC(env.obs_size, env.action_size, CONFIG, "cpu")
  replay = ReplayBuffer(CONFIG.buffer_size, env.obs_size, env.action_size, "cpu")
  acting = ActingCopy(agent)
  return trainer.Learner(agent, replay, FlatCollector(env, acting, replay), env.num_worlds, acting)


def run_epochs(learner: trainer.Learner, epochs: int, steps: int) -> tuple[trainer.Counters, list[dict]]:
  counters, schedule = trainer.Counters(), UpdateSchedule(CONFIG.utd_ratio, CONFIG.learning_starts)
  learner.collector.reset(seed=0)
  rows = [trainer.run_epoch(learner, schedule, counters, steps) for _ in range(epochs)]
  counters.epoch = epochs
  return counters, rows


def test_acting_uses_the_weights_of_two_update_phases_back_and_updates_read_the_statistics_so_far():
  learner = overlapped_learner()
  acting, agent = learner.acting, learner.agent
  acts, normaliser_counts = [], []

  def recording_act(obs, deterministic=False):
    weights = copy.deepcopy(agent.actor.state_dict())  # after U(t - 1): on the CPU the updates run first
    seen = dict(obs=obs.clone(), rng=torch.get_rng_state(), norm=copy.deepcopy(acting.obs_norm), live=weights)
    seen["action"] = ActingCopy.act(acting, obs, deterministic)
    acts.append(seen)
    return seen["action"]

  update = learner.update
  learner.update = lambda: normaliser_counts.append(agent.obs_norm.count.item()) or update()
  acting.act = recording_act
  counters, _ = run_epochs(learner, epochs=1, steps=12)
  owed = sequential_owed(0.5, 8, worlds=2, steps=12)
  assert counters.updates == sum(owed) == 8
  # U(s), the updates owed after step s, read the statistics of steps 0..s: 2 (s + 1) rows, not C(s + 1)'s.
  assert normaliser_counts == [2.0 * (s + 1) for s, k in enumerate(owed) for _ in range(k)]
  reference = copy.deepcopy(agent.actor)

  def action_with(weights: dict, seen: dict) -> torch.Tensor:
    """The action of an actor holding ``weights`` on what the collector saw, on the same draws."""
    reference.load_state_dict(weights)
    torch.set_rng_state(seen["rng"])
    return reference.sample(seen["norm"](seen["obs"]))[0]

  changed = 0
  for t in range(5, 12):  # steps 0..3 act at random (learning_starts) and U(3) makes no update
    now, before = acts[t - 4], acts[t - 5]
    # U(t - 2)'s weights are what step t - 1 saw live.
    torch.testing.assert_close(action_with(before["live"], now), now["action"], rtol=0, atol=0)
    changed += not torch.equal(action_with(now["live"], now), now["action"])
  assert changed >= 4  # the live weights had moved on in most phases: the test can tell them apart


def test_overlapped_epochs_make_the_sequential_runs_updates_and_env_samples():
  counters, rows = run_epochs(overlapped_learner(), epochs=3, steps=5)
  torch.manual_seed(0)
  env = GymWorlds("Pendulum-v1", 2, seed=0)
  sequential = trainer.flat_learner(env, CONFIG)
  want, want_rows = run_epochs(sequential, epochs=3, steps=5)
  assert dataclasses.astuple(counters) == dataclasses.astuple(want) == (3, 30, 11)
  assert [r["ups"] > 0 for r in rows] == [r["ups"] > 0 for r in want_rows] == [True] * 3
  assert all(torch.isfinite(torch.tensor(r["critic_loss"])) for r in rows)


def test_overlap_updates_is_refused_where_it_cannot_run(monkeypatch):
  with pytest.raises(ValueError, match=r"sac.overlap_updates needs a CUDA device .*got device 'cpu'"):
    check_device(SACConfig(overlap_updates=True), "cpu")
  with pytest.raises(ValueError, match=r"cuda_graph_collect must be False with overlap_updates"):
    SACConfig(overlap_updates=True, cuda_graph_collect=True)
  with pytest.raises(ValueError, match=r"sac.overlap_updates must be False with obs_mode 'depth'"):
    check_pixel_config(SACConfig(overlap_updates=True))
  learner = overlapped_learner()
  with pytest.raises(ValueError, match=r"sac.buffer_size must be > sac.n_step x num_worlds \(200\)"):
    dataclasses.replace(learner, num_worlds=200)  # a capacity of 200
  monkeypatch.setattr(distributed, "active", lambda: True)
  with pytest.raises(ValueError, match=r"sac.overlap_updates must be False in a data-parallel run"):
    Overlap(learner)


def cuda_learners(graph: bool) -> tuple[trainer.Learner, trainer.Learner]:
  import wdodge  # noqa: PLC0415  (the CUDA tests alone build a simulator)

  config = dataclasses.replace(CONFIG, hidden_sizes=(32, 32), batch_size=64, buffer_size=4096, cuda_graph=graph)
  learners = []
  for overlap in (False, True):
    torch.manual_seed(0)
    env = wdodge.make("Direction-v0", 16, device="cuda", check_actions=False)
    learners.append(trainer.flat_learner(env, dataclasses.replace(config, overlap_updates=overlap)))
  return learners[0], learners[1]


@cuda
@pytest.mark.parametrize("graph", [False, True], ids=["eager-update", "graphed-update"])
def test_overlapped_cuda_epochs_match_the_sequential_counts_and_never_synchronise(graph):
  sequential, overlapped = cuda_learners(graph)
  want, _ = run_epochs(sequential, epochs=3, steps=6)
  got, rows = run_epochs(overlapped, epochs=3, steps=6)
  assert dataclasses.astuple(got) == dataclasses.astuple(want)
  assert len(overlapped.replay) == len(sequential.replay)
  assert all(torch.isfinite(torch.tensor(row["critic_loss"])) for row in rows[1:])
  schedule = UpdateSchedule(CONFIG.utd_ratio, CONFIG.learning_starts, got.updates)
  torch.cuda.synchronize()
  torch.cuda.set_sync_debug_mode("error")
  try:  # warmed up and captured: phases of launches alone
    made = overlapped.overlap.run(4, schedule, got, lambda metrics: None)
  finally:
    torch.cuda.set_sync_debug_mode("default")
  assert made == 4 * 16 * CONFIG.utd_ratio


def test_an_overlapped_run_resumed_from_its_checkpoint_matches_the_uninterrupted_one(tmp_path):
  """Checkpoints fall between epochs, both streams joined: the resumed learner's acting copy
  takes the restored weights and statistics, and its epochs are those of the run that never stopped."""
  import wdodge  # noqa: PLC0415

  config = dataclasses.replace(CONFIG, buffer_size=2_000, learning_starts=64, hidden_sizes=(32, 32), batch_size=32)

  def learner():
    torch.manual_seed(0)
    env = wdodge.make("Direction-v0", num_worlds=4, seed=0, max_episode_steps=30)
    agent = SAC(env.obs_size, env.action_size, config, "cpu")
    replay = ReplayBuffer(config.buffer_size, env.obs_size, env.action_size, "cpu")
    acting = ActingCopy(agent)
    return trainer.Learner(agent, replay, FlatCollector(env, acting, replay), env.num_worlds, acting)

  straight, resumed = straight_and_resumed(learner, tmp_path)
  compared = ("episodes", "return", "critic_loss", "actor_loss", "alpha", "updates")
  assert [[r[k] for k in compared] for r in resumed] == [[r[k] for k in compared] for r in straight]
  assert [int(r["updates"]) for r in straight] == [8, 48, 88, 128]  # 0.5 per sample past 64 of 80 an epoch
