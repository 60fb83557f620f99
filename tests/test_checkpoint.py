"""Checkpoints: atomic writes, an exact round trip of the learner (weights, optimiser
states, temperature, normaliser, replay buffer, RNG position, counters) and a resume that
continues the epoch count without repeating or losing a logged epoch."""

import os
import re

import pytest
import torch
from gym_worlds import GymWorlds
from resumed_runs import straight_and_resumed

from wdodge.sac import SACConfig, UpdateSchedule, logs, rundir, trainer
from wdodge.sac import checkpoint as ckpt
from wdodge.sac.resume import load_checkpoint, save_checkpoint

CONFIG = SACConfig(hidden_sizes=(16, 16), batch_size=32, buffer_size=2_000, utd_ratio=0.5, learning_starts=40)


def pendulum_learner(seed: int) -> trainer.Learner:
  torch.manual_seed(seed)
  return trainer.flat_learner(GymWorlds("Pendulum-v1", 2, seed=seed), CONFIG)


def trained_learner() -> tuple[trainer.Learner, trainer.Counters]:
  learner = pendulum_learner(seed=0)
  learner.collector.reset(seed=0)
  counters = trainer.Counters(epoch=1)
  trainer.run_epoch(learner, UpdateSchedule(CONFIG.utd_ratio, CONFIG.learning_starts), counters, steps=60)
  return learner, counters


def assert_trees_equal(a, b, path: str = "") -> None:
  """Recursively compares nested dicts/lists of tensors and plain values."""
  if isinstance(a, dict):
    assert a.keys() == b.keys(), path
    for key in a:
      assert_trees_equal(a[key], b[key], f"{path}/{key}")
  elif isinstance(a, (list, tuple)):
    assert len(a) == len(b), path
    for i, (x, y) in enumerate(zip(a, b)):
      assert_trees_equal(x, y, f"{path}/{i}")
  elif isinstance(a, torch.Tensor):
    assert torch.equal(a, b), path
  else:
    assert a == b, path


def test_save_atomic_leaves_no_partial_file(tmp_path, monkeypatch):
  path = tmp_path / "checkpoint.pt"
  ckpt.save_atomic({"x": torch.arange(3)}, path)
  assert torch.equal(ckpt.load(path)["x"], torch.arange(3))

  def torn_save(obj, f):
    f.write(b"half a checkpoint")
    raise OSError("disk full")

  monkeypatch.setattr(torch, "save", torn_save)
  with pytest.raises(OSError):
    ckpt.save_atomic({"x": torch.zeros(3)}, path)
  assert torch.equal(ckpt.load(path)["x"], torch.arange(3))  # the old checkpoint survives


@pytest.mark.parametrize("hard_links", [True, False])
def test_save_atomic_keeps_the_previous_file(tmp_path, monkeypatch, hard_links):
  path = tmp_path / "checkpoint.pt"
  if not hard_links:

    def no_link(src, dst):
      raise OSError("no hard links on this file system")

    monkeypatch.setattr(os, "link", no_link)
  for i in range(3):
    ckpt.save_atomic({"x": torch.tensor(i)}, path, keep_previous=True)
  assert int(ckpt.load(path)["x"]) == 2 and int(ckpt.load(ckpt.previous(path))["x"]) == 1
  assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.prev.pt", "checkpoint.pt"]

  monkeypatch.setattr(torch, "save", lambda obj, f: f.write(b"torn") and 1 / 0)
  with pytest.raises(ZeroDivisionError):
    ckpt.save_atomic({"x": torch.tensor(3)}, path, keep_previous=True)
  assert int(ckpt.load(path)["x"]) == 2 and int(ckpt.load(ckpt.previous(path))["x"]) == 1  # a torn save rotates nothing


def test_unreadable_checkpoints_are_named_in_a_clear_error(tmp_path):
  path = tmp_path / "checkpoint.pt"
  ckpt.save_atomic({"x": torch.arange(1000)}, path)
  data = path.read_bytes()
  for torn in (data[: len(data) // 2], data[:-10], b"not a checkpoint"):
    path.write_bytes(torn)
    message = re.escape(f"checkpoint {path} ({len(torn):,} bytes) is truncated or corrupt")
    with pytest.raises(ckpt.CheckpointError, match=message) as error:
      ckpt.load(path)
    assert error.value.__suppress_context__  # no torch traceback behind it
  path.write_bytes(b"")
  with pytest.raises(ckpt.CheckpointError, match=r"checkpoint .*checkpoint.pt is empty \(0 bytes\)"):
    ckpt.load(path)


def test_a_file_or_folder_that_is_no_policy_is_named_in_a_clear_error(tmp_path):
  from wdodge.sac import FrozenPolicy

  with pytest.raises(
    ckpt.CheckpointError, match=re.escape(f"checkpoint {tmp_path} is a directory: name its policy.pt")
  ):
    FrozenPolicy.from_checkpoint(tmp_path, "cpu")
  for other in ({"weights": torch.zeros(3)}, {"agent": {"obs_size": 4}}):
    ckpt.save_atomic(other, tmp_path / "other.pt")
    with pytest.raises(ckpt.CheckpointError, match=r"other.pt is not a wdodge policy .*: it holds no actor"):
      FrozenPolicy.from_checkpoint(tmp_path / "other.pt", "cpu")
  torch.save([torch.zeros(3)], tmp_path / "other.pt")
  with pytest.raises(ckpt.CheckpointError, match=r"other.pt is no wdodge checkpoint: it holds a list, not a dict"):
    FrozenPolicy.from_checkpoint(tmp_path / "other.pt", "cpu")


def test_round_trip_restores_everything(tmp_path):
  learner, counters = trained_learner()
  assert counters.updates > 0
  save_checkpoint(tmp_path / "ckpt.pt", learner, counters, config={"note": "test"})
  saved_rng = torch.get_rng_state()
  torch.rand(10)  # move the RNG on: loading must bring it back

  restored = pendulum_learner(seed=1)
  restored_counters, episodes_restored = load_checkpoint(tmp_path / "ckpt.pt", restored)
  assert restored_counters == counters
  assert not episodes_restored  # Gymnasium's Pendulum has no snapshot: episodes restart
  assert_trees_equal(restored.agent.state_dict(), learner.agent.state_dict())
  assert_trees_equal(restored.replay.state_dict(), learner.replay.state_dict())
  assert torch.equal(torch.get_rng_state(), saved_rng)
  assert restored.agent.actor_opt.state_dict()["state"][0]["step"] > 0


def test_restored_learner_continues_identically(tmp_path):
  learner, counters = trained_learner()
  save_checkpoint(tmp_path / "ckpt.pt", learner, counters, config={})
  for _ in range(3):
    learner.agent.update(learner.replay.sample(CONFIG.batch_size))

  restored = pendulum_learner(seed=1)
  load_checkpoint(tmp_path / "ckpt.pt", restored)  # also rewinds the RNG
  for _ in range(3):
    restored.agent.update(restored.replay.sample(CONFIG.batch_size))
  assert_trees_equal(restored.agent.state_dict(), learner.agent.state_dict())


def test_resume_continues_epochs_and_logs(tmp_path):
  run = trainer.RunConfig(epochs=2, samples_per_epoch=100, checkpoint_every=1, progress=False)
  trainer.train(pendulum_learner(0), run, tmp_path, seed=0, config={}, title="t")
  first = ckpt.load(tmp_path / rundir.CHECKPOINT)
  assert first["counters"] == {"epoch": 2, "env_samples": 200, "updates": 80}

  longer = trainer.RunConfig(epochs=4, samples_per_epoch=100, checkpoint_every=1, progress=False, resume=True)
  trainer.train(pendulum_learner(1), longer, tmp_path, seed=0, config={}, title="t")
  last = ckpt.load(tmp_path / rundir.CHECKPOINT)
  assert last["counters"] == {"epoch": 4, "env_samples": 400, "updates": 180}
  assert int(last["replay"]["size"]) == 400
  rows = logs.read_csv(tmp_path / logs.CSV_NAME)
  assert [int(r["epoch"]) for r in rows] == [0, 1, 2, 3]
  assert [int(r["env_samples"]) for r in rows] == [100, 200, 300, 400]
  assert (tmp_path / "return.png").stat().st_size > 0


def test_replay_checkpoint_holds_only_filled_rows(tmp_path):
  learner, counters = trained_learner()
  filled = len(learner.replay)
  assert 0 < filled < CONFIG.buffer_size
  save_checkpoint(tmp_path / "ckpt.pt", learner, counters, config={})
  saved = torch.load(tmp_path / "ckpt.pt", weights_only=True)["replay"]["obs"]
  assert saved.shape[0] == filled and saved.untyped_storage().nbytes() == saved.numel() * 4


@pytest.mark.parametrize("n_step", [1, 3])
def test_resumed_run_of_a_wdodge_task_matches_the_uninterrupted_one(tmp_path, n_step):
  """The open episodes (and the pending n-step transitions) come back with the checkpoint:
  epochs 2-3 of a run resumed after epoch 2 are those of the run that never stopped."""
  import wdodge  # noqa: PLC0415

  config = SACConfig(batch_size=32, buffer_size=2_000, learning_starts=64, hidden_sizes=(32, 32), n_step=n_step)

  def learner():
    torch.manual_seed(0)
    return trainer.flat_learner(wdodge.make("Direction-v0", num_worlds=4, seed=0, max_episode_steps=30), config)

  straight, resumed = straight_and_resumed(learner, tmp_path)
  compared = ("episodes", "return", "length", "critic_loss", "actor_loss", "alpha")
  assert [[r[k] for k in compared] for r in resumed] == [[r[k] for k in compared] for r in straight]
  assert any(float(r["episodes"]) > 0 for r in straight[2:])  # episodes ended after the resume
