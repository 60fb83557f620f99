"""The run directory: a run never truncates another, a resume takes only the config changes
it is told to (and applies them), one process at a time holds the directory, and an
unreadable latest checkpoint falls back to the previous one."""

import dataclasses
import json
import re
import socket
import subprocess
import sys

import pytest
import torch
from gym_worlds import GymWorlds

import wdodge
from wdodge.sac import SACConfig, logs, rundir, trainer
from wdodge.sac import checkpoint as ckpt

SAC = SACConfig(hidden_sizes=(16, 16), batch_size=32, buffer_size=2_000, utd_ratio=0.5, learning_starts=40)
RUN = trainer.RunConfig(epochs=2, samples_per_epoch=100, checkpoint_every=1, progress=False)


def pendulum_run(directory, run=RUN, sac=SAC) -> trainer.Learner:
  """Trains (or resumes) a 2-world Pendulum learner in directory; returns the learner."""
  torch.manual_seed(0)
  learner = trainer.flat_learner(GymWorlds("Pendulum-v1", 2, seed=0), sac)
  config = {"seed": 0, "sac": dataclasses.asdict(sac), "run": dataclasses.asdict(run)}
  trainer.train(learner, run, directory, seed=0, config=config, title="t")
  return learner


def epochs_logged(directory) -> list[int]:
  return [int(r["epoch"]) for r in logs.read_csv(directory / logs.CSV_NAME)]


def run_files(directory) -> dict[str, bytes]:
  return {p.name: p.read_bytes() for p in directory.iterdir() if p.is_file() and p.name != rundir.LOCK}


def test_a_fresh_run_in_a_run_directory_is_refused_and_truncates_nothing(tmp_path):
  pendulum_run(tmp_path)
  before = run_files(tmp_path)
  with pytest.raises(rundir.RunDirError, match=r"is not empty \(checkpoint.prev.pt, checkpoint.pt.*--run.resume"):
    pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=1))
  assert run_files(tmp_path) == before
  assert epochs_logged(tmp_path) == [0, 1]


def test_resume_needs_a_checkpoint_in_a_directory_that_is_not_empty(tmp_path, capsys):
  (tmp_path / "notes.txt").write_text("mine")
  with pytest.raises(rundir.RunDirError, match=r"--run.resume: .* holds no checkpoint .* \(notes.txt\)"):
    pendulum_run(tmp_path, dataclasses.replace(RUN, resume=True))
  assert sorted(run_files(tmp_path)) == ["notes.txt"]

  pendulum_run(tmp_path / "new", dataclasses.replace(RUN, resume=True))  # missing: a fresh run, said so
  assert "holds no run yet; starting a fresh run" in capsys.readouterr().err
  assert epochs_logged(tmp_path / "new") == [0, 1]


def test_resume_restarts_a_run_that_stopped_before_its_first_checkpoint(tmp_path, capsys):
  """A requeued job repeats its command: --run.resume over a run that died in its first
  epochs starts it afresh; a directory that once held a checkpoint is never cleared unasked."""
  pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=1))
  for name in ("checkpoint.pt", "checkpoint.prev.pt", "policy.pt", "policy.prev.pt", "summary.json", "return.png"):
    (tmp_path / name).unlink(missing_ok=True)
  (tmp_path / "checkpoint.pt.tmp").write_bytes(b"cut short")
  pendulum_run(tmp_path, dataclasses.replace(RUN, resume=True))
  assert "--run.resume: no checkpoint to continue yet, starting afresh; deleted" in capsys.readouterr().err
  assert epochs_logged(tmp_path) == [0, 1] and not (tmp_path / "checkpoint.pt.tmp").exists()

  for name in ("checkpoint.pt", "checkpoint.prev.pt"):  # a policy.pt is left: it held a checkpoint once
    (tmp_path / name).unlink()
  before = run_files(tmp_path)
  with pytest.raises(rundir.RunDirError, match=r"--run.resume: .* holds no checkpoint"):
    pendulum_run(tmp_path, dataclasses.replace(RUN, resume=True))
  assert run_files(tmp_path) == before


def test_overwrite_deletes_the_run_files_names_them_and_keeps_the_rest(tmp_path, capsys):
  pendulum_run(tmp_path)
  (tmp_path / "notes.txt").write_text("mine")
  capsys.readouterr()
  pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=1, overwrite=True))
  err = capsys.readouterr().err
  assert "--run.overwrite: deleted checkpoint.prev.pt, checkpoint.pt, config.json" in err and "kept notes.txt" in err
  assert epochs_logged(tmp_path) == [0]
  assert ckpt.load(tmp_path / rundir.CHECKPOINT)["counters"]["epoch"] == 1
  assert not (tmp_path / "checkpoint.prev.pt").exists()  # the old run's previous checkpoint went too
  assert (tmp_path / "notes.txt").read_text() == "mine"
  with pytest.raises(ValueError, match="overwrite must be False when resume is True"):
    trainer.RunConfig(resume=True, overwrite=True)


def test_resume_refuses_a_changed_config_with_a_field_by_field_diff(tmp_path):
  pendulum_run(tmp_path)
  before = run_files(tmp_path)
  changed = dataclasses.replace(SAC, actor_lr=1e-3, discount=0.9)
  longer = dataclasses.replace(RUN, epochs=3, resume=True)  # run.epochs and run.resume change freely
  with pytest.raises(rundir.RunDirError) as error:
    pendulum_run(tmp_path, longer, changed)
  lines = str(error.value).splitlines()
  assert lines[1:4] == [
    "  sac.actor_lr: 0.0003 -> 0.001",
    "  sac.discount: 0.99 -> 0.9",
    "pass --run.allow-change sac.actor_lr sac.discount to apply these to the resumed run, "
    "or resume with the checkpoint's values",
  ]
  # Fields fixed by the run are refused even when named, with the reason.
  resized = dataclasses.replace(SAC, buffer_size=3_000, normalize_obs=False)
  allowed = dataclasses.replace(longer, allow_change=("sac.buffer_size", "sac.normalize-obs"))
  with pytest.raises(rundir.RunDirError) as error:
    pendulum_run(tmp_path, allowed, resized)
  assert "  sac.buffer_size: 2000 -> 3000 (the replay buffer's capacity)" in str(error.value).splitlines()
  assert "  sac.normalize_obs: True -> False (the obs normaliser's statistics" in str(error.value)
  with pytest.raises(rundir.RunDirError, match="--run.allow-change names sac.actr_lr, which is no field"):
    pendulum_run(tmp_path, dataclasses.replace(longer, allow_change=("sac.actr_lr",)), changed)
  assert run_files(tmp_path) == before


def test_allowed_changes_are_applied_after_the_checkpoint_is_loaded(tmp_path, capsys):
  pendulum_run(tmp_path)
  changed = dataclasses.replace(SAC, actor_lr=1e-3)
  resumed = dataclasses.replace(RUN, epochs=3, resume=True, allow_change=("sac.actor_lr",))
  capsys.readouterr()
  learner = pendulum_run(tmp_path, resumed, changed)
  said = f"--run.resume: {tmp_path} goes on from epoch 2 (checkpoint.pt); run.epochs: 2 -> 3; sac.actor_lr: 0.0003 -> "
  assert f"{said}0.001\n" in capsys.readouterr().err  # the console hears where the run goes on from
  assert [g["lr"] for g in learner.agent.actor_opt.param_groups] == [1e-3]  # not the restored 3e-4
  assert [g["lr"] for g in learner.agent.critic_opt.param_groups] == [3e-4]
  saved = ckpt.load(tmp_path / rundir.CHECKPOINT)
  assert saved["agent"]["actor_opt"]["param_groups"][0]["lr"] == 1e-3
  assert saved["config"]["sac"]["actor_lr"] == 1e-3
  assert json.loads((tmp_path / "config.json").read_text())["sac"]["actor_lr"] == 1e-3
  (record,) = [json.loads(line) for line in (tmp_path / "resumes.jsonl").read_text().splitlines()]
  assert record["epoch"] == 2 and record["checkpoint"] == "checkpoint.pt"
  assert record["changes"]["sac.actor_lr"] == [3e-4, 1e-3] and record["changes"]["run.epochs"] == [2, 3]
  assert epochs_logged(tmp_path) == [0, 1, 2]


def test_an_allowed_env_parameter_is_written_over_the_restored_snapshot(tmp_path):
  """env.params come back from the env's snapshot on load; the new value must win."""
  sac = SACConfig(batch_size=32, buffer_size=2_000, learning_starts=64, hidden_sizes=(16, 16))

  def direction_run(env_config, run):
    torch.manual_seed(0)
    env = wdodge.make("Direction-v0", 4, seed=0, **dataclasses.asdict(env_config))
    learner = trainer.flat_learner(env, sac)
    config = {"seed": 0, "env": dataclasses.asdict(env_config), "run": dataclasses.asdict(run)}
    trainer.train(learner, run, tmp_path, seed=0, config=config, title="t")
    return env

  base = wdodge.DirectionConfig(max_episode_steps=30)
  run = trainer.RunConfig(epochs=1, samples_per_epoch=40, checkpoint_every=1, progress=False)
  direction_run(base, run)
  resumed = dataclasses.replace(run, epochs=2, resume=True, allow_change=("env.ctrl_cost_weight", "env.frame_skip"))
  with pytest.raises(rundir.RunDirError, match=r"env.frame_skip: None -> 4 \(it is built into the model"):
    direction_run(dataclasses.replace(base, ctrl_cost_weight=0.5, frame_skip=4), resumed)
  env = direction_run(dataclasses.replace(base, ctrl_cost_weight=0.5), resumed)
  assert env.params["ctrl_cost_weight"].tolist() == [0.5] * 4
  snapshot = ckpt.load(tmp_path / rundir.CHECKPOINT)["collector"]["env"]
  assert snapshot["ctrl_cost_weight"].tolist() == [0.5] * 4
  assert ckpt.load(tmp_path / "checkpoint.prev.pt")["collector"]["env"]["ctrl_cost_weight"].tolist() == [0.0] * 4


HOLD_THE_LOCK = """
import sys
from pathlib import Path
from wdodge.sac import rundir
with rundir.RunLock(Path(sys.argv[1])):
  print("locked", flush=True)
  sys.stdin.read()  # until the test closes stdin
"""


def test_a_second_process_is_refused_the_run_directory_naming_the_holder(tmp_path):
  holder = subprocess.Popen([sys.executable, "-c", HOLD_THE_LOCK, str(tmp_path)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
  try:
    assert holder.stdout.readline() == "locked\n"
    holder_text = re.escape(f"in use by pid {holder.pid} on host {socket.gethostname()}, ")
    with pytest.raises(rundir.RunDirError, match=holder_text):
      pendulum_run(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [rundir.LOCK]  # nothing written
  finally:
    holder.stdin.close()
    holder.wait(timeout=60)
  assert holder.returncode == 0
  pendulum_run(tmp_path)  # released when its holder exits
  assert epochs_logged(tmp_path) == [0, 1]


def test_checkpoints_rotate_and_a_truncated_latest_falls_back_to_the_previous(tmp_path, capsys):
  pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=3))
  latest, prev = tmp_path / rundir.CHECKPOINT, tmp_path / "checkpoint.prev.pt"
  assert ckpt.load(latest)["counters"]["epoch"] == 3 and ckpt.load(prev)["counters"]["epoch"] == 2
  policies = [ckpt.load(tmp_path / name)["agent"]["actor"] for name in ("policy.prev.pt", "policy.pt")]
  assert any(not torch.equal(policies[0][key], policies[1][key]) for key in policies[1])  # epochs 2 and 3

  data = latest.read_bytes()
  latest.write_bytes(data[: len(data) // 2])
  corrupt = re.escape(f"checkpoint {latest} (") + r".* bytes\) is truncated or corrupt"
  with pytest.raises(ckpt.CheckpointError, match=corrupt) as error:
    ckpt.load(latest)
  assert "PytorchStreamReader" not in str(error.value) and error.value.__cause__ is None

  pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=4, resume=True))
  err = capsys.readouterr().err
  assert f"resuming from the previous checkpoint, {prev} (epoch 2)" in err
  assert "checkpoint.pt moved to checkpoint.pt.bad" in err and (tmp_path / "checkpoint.pt.bad").stat().st_size > 0
  assert epochs_logged(tmp_path) == [0, 1, 2, 3]  # epoch 2 is run again from the previous checkpoint
  assert ckpt.load(latest)["counters"]["epoch"] == 4 and ckpt.load(prev)["counters"]["epoch"] == 3


def test_resume_is_refused_clearly_when_both_checkpoints_are_bad(tmp_path):
  pendulum_run(tmp_path)
  (tmp_path / rundir.CHECKPOINT).write_bytes(b"")
  prev = tmp_path / "checkpoint.prev.pt"
  prev.write_bytes(prev.read_bytes()[:100])
  with pytest.raises(ckpt.CheckpointError, match=r"cannot resume: checkpoint .*checkpoint.pt is empty \(0 bytes\), "
                     r"and checkpoint .*checkpoint.prev.pt \(100 bytes\) is truncated or corrupt"):  # fmt: skip
    pendulum_run(tmp_path, dataclasses.replace(RUN, epochs=3, resume=True))


def test_fields_the_checkpoint_lacks_are_no_change():
  """A field added to the code after a checkpoint was written (its default keeps the old
  run's behaviour) is not a change; a field both hold and that differs still is."""
  saved = {"env": {"partial": False}, "sac": {"actor_lr": 3e-4}}
  new = {"env": {"partial": False, "robot": "ant", "physics": {"preset": "paper"}}, "sac": {"actor_lr": 3e-4}}
  assert rundir.config_changes(saved, new, (), set()) == {}
  with pytest.raises(rundir.RunDirError, match=r"sac.actor_lr: 0.0003 -> 0.001"):
    rundir.config_changes(saved, {**new, "sac": {"actor_lr": 1e-3}}, (), set())
  # A whole section is another script's (train_high's feudal), not a field added since.
  with pytest.raises(rundir.RunDirError, match=r"sections \['env', 'feudal', 'sac'\], this script's \['env', 'sac'\]"
                     r": the directory holds another training script's run"):  # fmt: skip
    rundir.config_changes({**saved, "feudal": {"k": 5}}, new, (), set())
