"""Each training script end to end on a tiny CPU budget (CleanRL-style), its --help, its
config checks, its run-directory flags, a resume after the run was killed with SIGKILL, and
its stop on SIGTERM."""

import dataclasses
import importlib.resources
import json
import os
import shutil
import signal
import subprocess
import sys
import warnings

import pytest
import torch

import wdodge
from wdodge import robots, signals
from wdodge.feudal import FeudalConfig, FeudalPolicy, FrozenLowLevel
from wdodge.sac import SACConfig, logs, rundir, trainer
from wdodge.sac import checkpoint as ckpt
from wdodge.sac.policy import FrozenPolicy
from wdodge.train import common, pretrain_low, train_e2e, train_high


def tiny_args(run_dir, epochs: int = 2) -> list[str]:
  """4 worlds, 30-step episodes, 120 env samples (30 steps) per epoch, small networks."""
  return [
    "paper", "--num-worlds", "4", "--run.epochs", str(epochs), "--run.samples-per-epoch", "120",
    "--run.checkpoint-every", "1", "--run.dir", str(run_dir), "--run.no-progress",
    "--sac.learning-starts", "60", "--sac.batch-size", "32", "--sac.hidden-sizes", "32", "32",
    "--sac.buffer-size", "10000", "--env.max-episode-steps", "30",
  ]  # fmt: skip


def check_run_dir(run_dir, epochs: int) -> list[dict]:
  rows = logs.read_csv(run_dir / logs.CSV_NAME)
  assert [int(r["epoch"]) for r in rows] == list(range(epochs))
  assert all(float(r["episodes"]) == 4 for r in rows)  # one 30-step episode per world per epoch
  for name in (rundir.CHECKPOINT, rundir.POLICY, "return.png", "summary.json", "config.json"):
    assert (run_dir / name).stat().st_size > 0, name
  assert any((run_dir / "tb").iterdir())
  assert not list(run_dir.glob("*.tmp"))
  assert ckpt.load(run_dir / rundir.POLICY)["counters"]["epoch"] == epochs  # the epoch whose actor it holds
  return rows


@pytest.fixture(scope="module")
def low_run(tmp_path_factory):
  run_dir = tmp_path_factory.mktemp("low")
  summary = pretrain_low.main(tiny_args(run_dir))
  return run_dir, summary


def test_pretrain_low_end_to_end(low_run):
  run_dir, summary = low_run
  rows = check_run_dir(run_dir, epochs=2)
  assert int(rows[-1]["updates"]) == (240 - 60) // 10  # utd 0.1 after the warm-up
  assert summary["episodes"] == 8 and summary["return"] == summary["return"]  # finite


def test_train_high_end_to_end_and_resumed(low_run, tmp_path, capsys):
  low_dir, _ = low_run
  low = str(low_dir / rundir.POLICY)
  feudal = ["--feudal.low-checkpoint", low, "--feudal.k", "4", "--env.respawn-period", "10"]
  train_high.main(tiny_args(tmp_path, epochs=1) + feudal)
  summary = train_high.main(tiny_args(tmp_path, epochs=2) + feudal + ["--run.resume"])
  check_run_dir(tmp_path, epochs=2)
  assert summary["balls"] == 3  # spawns at steps 0, 10, 20 of each 30-step episode
  assert "per episode: hits " in capsys.readouterr().out and "dodged" in summary  # the metrics the env declares
  config = json.loads((tmp_path / "config.json").read_text())
  assert config["feudal"]["k"] == 4 and config["env"]["partial"] is False
  kept = {name: (tmp_path / name).read_bytes() for name in ("config.json", "resumes.jsonl", rundir.CHECKPOINT)}
  train_high.main(tiny_args(tmp_path, epochs=1) + feudal + ["--run.resume"])  # fewer epochs than it has: said so
  assert "has 2 epochs, --run.epochs 1 asks no more; nothing to train" in capsys.readouterr().err
  check_run_dir(tmp_path, epochs=2)
  assert kept == {name: (tmp_path / name).read_bytes() for name in kept}  # no resume recorded, config kept


def test_a_resume_over_another_low_level_at_the_same_path_is_refused(low_run, tmp_path):
  """The low level is held by its contents: another policy copied over the file is refused,
  the same policy moved to another path is taken when the path is named."""
  low_dir, _ = low_run
  low = tmp_path / "low.pt"
  shutil.copy(low_dir / rundir.POLICY, low)
  feudal = ["--feudal.low-checkpoint", str(low), "--feudal.k", "4", "--env.respawn-period", "10"]
  train_high.main(tiny_args(tmp_path / "run", epochs=1) + feudal)
  shutil.copy(low_dir / "policy.prev.pt", low)  # the low level one epoch earlier
  with pytest.raises(rundir.RunDirError, match="low_sha256: .*another policy than the one the high level"):
    train_high.main(tiny_args(tmp_path / "run", epochs=2) + feudal + ["--run.resume"])
  moved = tmp_path / "moved.pt"
  shutil.copy(low_dir / rundir.POLICY, moved)
  feudal[1] = str(moved)
  with pytest.raises(rundir.RunDirError, match="--run.allow-change feudal.low_checkpoint"):
    train_high.main(tiny_args(tmp_path / "run", epochs=2) + feudal + ["--run.resume"])
  allow = ["--run.resume", "--run.allow-change", "feudal.low_checkpoint"]
  train_high.main(tiny_args(tmp_path / "run", epochs=2) + feudal + allow)
  assert ckpt.load(tmp_path / "run" / rundir.CHECKPOINT)["counters"]["epoch"] == 2


def test_train_high_with_the_angle_subgoal_plays_through_the_feudal_policy(low_run, tmp_path):
  low_dir, _ = low_run
  low_path = low_dir / rundir.POLICY
  feudal = ["--feudal.low-checkpoint", str(low_path), "--feudal.k", "4", "--feudal.subgoal", "angle"]
  train_high.main(tiny_args(tmp_path, epochs=1) + feudal)
  high = FrozenPolicy.from_checkpoint(tmp_path / rundir.POLICY, "cpu")
  assert high.action_size == 1
  low = FrozenLowLevel.from_checkpoint(low_path, "cpu")
  policy = FeudalPolicy(high, low, k=4)
  policy(torch.randn(5, high.obs_size))
  torch.testing.assert_close(policy.goal.norm(dim=-1), torch.ones(5))


def test_train_e2e_partial_end_to_end(tmp_path):
  summary = train_e2e.main(tiny_args(tmp_path) + ["--env.partial"])
  check_run_dir(tmp_path, epochs=2)
  assert json.loads((tmp_path / "config.json").read_text())["env"]["partial"] is True
  assert 0 <= summary["dodged"] <= summary["balls"]


@pytest.mark.parametrize("script", [pretrain_low, train_high, train_e2e])
def test_a_second_run_into_a_run_directory_is_refused_before_the_env_is_built(script, low_run, monkeypatch):
  run_dir, _ = low_run
  before = (run_dir / logs.CSV_NAME).read_bytes()

  def no_env(*args, **kwargs):
    raise AssertionError("the env was built before the run directory was checked")

  monkeypatch.setattr(wdodge, "make", no_env)
  with pytest.raises(rundir.RunDirError, match="is not empty .* pass --run.resume to continue its run"):
    script.main(tiny_args(run_dir))
  assert (run_dir / logs.CSV_NAME).read_bytes() == before


def test_the_command_line_gets_the_refusal_without_a_traceback(low_run):
  run_dir, _ = low_run
  script = [sys.executable, "-m", "wdodge.train.pretrain_low", *tiny_args(run_dir)]
  refused = subprocess.run(script, capture_output=True, text=True, timeout=300)
  assert refused.returncode == 1
  assert refused.stderr.startswith(f"error: run directory {run_dir} is not empty (")
  assert "Traceback" not in refused.stderr


def test_a_missing_low_level_is_named_before_the_env_is_built_and_without_a_traceback(tmp_path, monkeypatch):
  def no_env(*args, **kwargs):
    raise AssertionError("the env was built before the low level was checked")

  monkeypatch.setattr(wdodge, "make", no_env)
  missing = tmp_path / "low" / "policy.pt"
  args = tiny_args(tmp_path / "run") + ["--feudal.low-checkpoint", str(missing)]
  with pytest.raises(SystemExit) as exit_info:
    trainer.cli(lambda: train_high.main(args))
  assert exit_info.value.code == f"error: feudal.low_checkpoint must be an existing file, a pretrain_low run's " \
    f"policy.pt (python -m wdodge.train.pretrain_low paper), got '{missing}'"  # fmt: skip


def test_resume_applies_the_changes_allowed_on_the_command_line(low_run, tmp_path):
  shutil.copytree(low_run[0], tmp_path, dirs_exist_ok=True)
  args = tiny_args(tmp_path, epochs=3) + ["--run.resume", "--sac.actor-lr", "0.001", "--env.ctrl-cost-weight", "0.5"]
  with pytest.raises(rundir.RunDirError) as error:
    pretrain_low.main(args + ["--sac.no-normalize-obs"])
  assert "pass --run.allow-change env.ctrl_cost_weight sac.actor_lr to apply" in str(error.value)
  assert "sac.normalize_obs: True -> False (the obs normaliser's statistics are part of" in str(error.value)
  pretrain_low.main(args + ["--run.allow-change", "sac.actor-lr", "env.ctrl_cost_weight"])
  state = ckpt.load(tmp_path / rundir.CHECKPOINT)
  assert state["counters"]["epoch"] == 3
  assert state["agent"]["actor_opt"]["param_groups"][0]["lr"] == 0.001
  assert state["collector"]["env"]["ctrl_cost_weight"].tolist() == [0.5] * 4
  ran = json.loads((tmp_path / "config.json").read_text())
  assert ran["sac"]["actor_lr"] == 0.001 and ran["run"]["allow_change"] == ["sac.actor-lr", "env.ctrl_cost_weight"]


def test_a_resume_drops_a_row_cut_short_in_progress_csv(low_run, tmp_path):
  """progress.csv is appended to: a write cut short (a full disk, a crash) leaves a fragment
  that the resume drops, rather than rewriting it as an epoch of blanks."""
  run_dir = tmp_path / "run"
  shutil.copytree(low_run[0], run_dir)
  with open(run_dir / logs.CSV_NAME, "a") as f:
    f.write("1,12")
  with pytest.warns(UserWarning, match=r"progress.csv: dropped 1 incomplete row"):
    summary = pretrain_low.main(tiny_args(run_dir, epochs=3) + ["--run.resume"])
  check_run_dir(run_dir, epochs=3)
  assert summary["episodes"] == 12  # 4 worlds' episodes in each of the 3 epochs summarised


def test_resume_over_an_edited_robot_is_refused(low_run, tmp_path, monkeypatch):
  """An asset edited since the run started keeps the robot's name; its fingerprint differs."""
  shutil.copytree(low_run[0], tmp_path / "run")
  ant = robots.get("ant")
  shipped, edited = (importlib.resources.files("wdodge.mjcf") / ant.asset).read_text(), tmp_path / "ant.xml"
  edited.write_text(shipped.replace('gear="150"', 'gear="100"'))
  monkeypatch.setattr(robots, "ROBOTS", {**robots.ROBOTS, "ant": dataclasses.replace(ant, asset=edited)})
  with pytest.raises(rundir.RunDirError) as error:
    pretrain_low.main(tiny_args(tmp_path / "run", epochs=3) + ["--run.resume", "--run.allow-change", "robot_sha256"])
  assert "robot_sha256: " in str(error.value) and "the robot's asset or fields were edited" in str(error.value)
  assert ckpt.load(tmp_path / "run" / rundir.CHECKPOINT)["counters"]["epoch"] == 2
  # A high level over that low level hears of it (train_high, eval and render load it so).
  low = low_run[0] / rundir.POLICY
  with pytest.warns(UserWarning, match=r"trained on another version of robot 'ant'"):
    FrozenLowLevel.from_checkpoint(low, "cpu", robot=robots.get("ant"))
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    FrozenLowLevel.from_checkpoint(low, "cpu", robot=ant)  # the robot it learned: silent
  # The other fields count; where the file lies does not (a moved run directory's robot).
  assert dataclasses.replace(ant, frame_skip=4).fingerprint() != ant.fingerprint()
  edited.write_text(shipped)
  assert dataclasses.replace(ant, asset=edited).fingerprint() == ant.fingerprint()


KILL_AT_EPOCH_3 = """
import os, signal, sys
from wdodge.sac import trainer
from wdodge.train import pretrain_low
run_epoch = trainer.run_epoch
def run_epoch_then_die(learner, schedule, counters, steps):
  if counters.epoch == 3:  # epochs 0-2 are logged and checkpointed; die inside epoch 3
    os.kill(os.getpid(), signal.SIGKILL)
  return run_epoch(learner, schedule, counters, steps)
trainer.run_epoch = run_epoch_then_die
pretrain_low.main(sys.argv[1:])
"""


def test_resume_after_sigkill(tmp_path):
  args = tiny_args(tmp_path, epochs=5) + ["--run.checkpoint-every", "2"]
  killed = subprocess.run([sys.executable, "-c", KILL_AT_EPOCH_3, *args], capture_output=True, text=True)
  assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
  logged = logs.read_csv(tmp_path / logs.CSV_NAME)
  assert [int(r["epoch"]) for r in logged] == [0, 1, 2]  # epoch 2 logged, not checkpointed

  pretrain_low.main(args + ["--run.resume"])
  rows = check_run_dir(tmp_path, epochs=5)
  assert [int(r["env_samples"]) for r in rows] == [120 * (e + 1) for e in range(5)]
  assert int(rows[-1]["updates"]) == (600 - 60) // 10


@pytest.mark.parametrize("script", [pretrain_low, train_high, train_e2e])
def test_the_gpu_presets_description_is_its_config(script):
  """--help's line for the gpu preset states its worlds, batch, updates and steps per epoch."""
  doc, config = script.PRESETS["gpu"]
  updates = config.sac.utd_ratio * config.num_worlds
  steps = config.run.samples_per_epoch // config.num_worlds
  tf32 = " TF32" if config.sac.precision == "tf32" else ""
  assert config.sac.precision in ("float32", "tf32") and config.sac.cuda_graph
  expected = f"{config.num_worlds:,} worlds, batch {config.sac.batch_size:,}, {updates:g} CUDA-graphed{tf32} updates"
  assert expected in doc and f"{steps:,} env steps per epoch" in doc


@pytest.mark.parametrize("script", [pretrain_low, train_high, train_e2e])
def test_help_lists_every_knob(script, capsys):
  with pytest.raises(SystemExit) as exit_info:
    script.main(["paper", "--help"])
  assert exit_info.value.code == 0
  text = capsys.readouterr().out
  for flag in flags(script.Config):
    assert flag in text, flag


def flags(config_type, prefix: str = "") -> list[str]:
  """Every CLI flag of a nested config dataclass (booleans show as --name / --no-name)."""
  out = []
  for field in dataclasses.fields(config_type):
    name = prefix + field.name.replace("_", "-")
    if dataclasses.is_dataclass(field.type):
      out += flags(field.type, name + ".")
    else:
      out.append("--" + name)
  return out


@pytest.mark.parametrize(
  "args, message",
  [
    (["--sac.batch-size", "0"], "batch_size must be an int >= 1"),
    (["--sac.actor-lr", "-0.001"], "actor_lr must be a finite float > 0"),
    (["--num-worlds", "0"], "num_worlds must be an int >= 1"),
    (["--run.epochs", "0"], "epochs must be an int >= 1"),
    (["--feudal.k", "0"], "k must be an int >= 1"),
  ],
)
def test_bad_values_are_rejected_with_the_field_and_range(args, message, capsys):
  with pytest.raises(SystemExit) as exit_info:
    train_high.main(["paper", *args])
  assert exit_info.value.code == 2
  captured = capsys.readouterr()
  assert message in " ".join((captured.out + captured.err).split())


def test_bad_values_raise_value_error_in_code():
  with pytest.raises(ValueError, match="k must be an int >= 1, got 0"):
    FeudalConfig(k=0)
  with pytest.raises(ValueError, match="subgoal must be None, 'vector' or 'angle' or 'velocity', got 'polar'"):
    FeudalConfig(subgoal="polar")
  with pytest.raises(ValueError, match=r"sac.buffer_size must be >= num_worlds \(8\)"):
    train_e2e.Config(num_worlds=8, sac=dataclasses.replace(common.GPU_SAC, buffer_size=4, batch_size=4))


@pytest.mark.parametrize(
  "make, message",
  [
    (lambda: SACConfig(hidden_sizes=(3.0,)), r"hidden_sizes must be a non-empty tuple of ints in \[1, 65,536\]"),
    (lambda: SACConfig(hidden_sizes=256), r"hidden_sizes must be a non-empty tuple of ints"),
    (lambda: SACConfig(actor_lr="a"), r"actor_lr must be a finite float > 0, got 'a'"),
    (lambda: SACConfig(init_alpha=True), r"init_alpha must be a finite float > 0, got True"),
    (lambda: SACConfig(actor_lr=1e39), r"actor_lr must be at most 3.403e\+38 in magnitude"),
    (lambda: SACConfig(utd_ratio=1e12), r"utd_ratio must be a finite float in \(0, 100.0\]"),  # not 1e13 updates
    (lambda: SACConfig(batch_size=2**31), r"batch_size must be an int >= 1 and <= 2147483647"),
    (lambda: SACConfig(batch_size=1000, buffer_size=8), r"batch_size must be <= buffer_size \(8\)"),
    (lambda: SACConfig(n_step=2**31 - 1), r"n_step must be an int in \[1, 1000\]"),
    (lambda: SACConfig(learning_starts=2.5), r"learning_starts must be an int >= 0, got 2.5"),
    (lambda: SACConfig(compile="no"), r"compile must be True or False, got 'no'"),  # not truthy: on
    (lambda: SACConfig(discount=None), r"discount must be in \[0, 1\], got None"),
    (lambda: trainer.RunConfig(resume="no"), r"resume must be True or False, got 'no'"),
    (lambda: trainer.RunConfig(torch_threads=2.5), r"torch_threads must be an int >= 1 or None, got 2.5"),
    (lambda: trainer.RunConfig(max_minutes=True), r"max_minutes must be a float > 0 or None, got True"),
    (lambda: FeudalConfig(low_deterministic=0), r"low_deterministic must be True or False, got 0"),
    (lambda: train_e2e.Config(device=None), r"device must be a torch device string"),
  ],
)
def test_nonsense_config_values_are_refused_by_name(make, message):
  with pytest.raises(ValueError, match=message):
    make()


def signal_during_epoch(monkeypatch, at_epoch: int, times: int) -> None:
  """trainer.run_epoch sends this process SIGTERM times at the start of epoch at_epoch."""
  run_epoch = trainer.run_epoch

  def run_epoch_signalled(learner, schedule, counters, steps):
    if counters.epoch == at_epoch:
      for _ in range(times):
        os.kill(os.getpid(), signal.SIGTERM)
    return run_epoch(learner, schedule, counters, steps)

  monkeypatch.setattr(trainer, "run_epoch", run_epoch_signalled)


# Twice at once: a cluster's time limit signals every process, and torchrun passes it on too.
@pytest.mark.parametrize("times", [1, 2])
def test_a_signal_stops_the_run_after_its_epoch_with_a_checkpoint(times, tmp_path, monkeypatch, capsys):
  args = tiny_args(tmp_path, epochs=4) + ["--run.checkpoint-every", "5"]
  signal_during_epoch(monkeypatch, at_epoch=1, times=times)
  with pytest.raises(signals.Stopped) as stopped:  # a KeyboardInterrupt to a caller in Python
    pretrain_low.main(args)
  assert stopped.value.signum == signal.SIGTERM
  assert "stopped at epoch 2 of 4 with a checkpoint" in capsys.readouterr().err
  assert ckpt.load(tmp_path / rundir.CHECKPOINT)["counters"]["epoch"] == 2  # epoch 1 finished, then saved
  assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 8
  assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are the caller's again

  monkeypatch.undo()
  pretrain_low.main(args + ["--run.resume"])
  rows = check_run_dir(tmp_path, epochs=4)
  assert [int(r["env_samples"]) for r in rows] == [120 * (e + 1) for e in range(4)]


def test_a_signal_in_the_last_epoch_lets_the_run_finish(tmp_path, monkeypatch, capsys):
  signal_during_epoch(monkeypatch, at_epoch=1, times=1)
  summary = pretrain_low.main(tiny_args(tmp_path, epochs=2))  # returns: done, so no 128 + SIGTERM
  assert "finished all 2 epochs as the signal came; nothing is left to resume" in capsys.readouterr().err
  assert summary["episodes"] == 8
  check_run_dir(tmp_path, epochs=2)


def test_a_later_second_signal_stops_the_run_at_once(tmp_path, monkeypatch, capsys):
  signal_during_epoch(monkeypatch, at_epoch=1, times=2)
  monkeypatch.setattr(signals, "REPEAT_S", 0.0)  # the second comes "later"
  with pytest.raises(SystemExit) as stopped:
    trainer.cli(lambda: pretrain_low.main(tiny_args(tmp_path, epochs=4)))
  assert stopped.value.code == 128 + signal.SIGTERM
  assert "interrupted (SIGTERM): --run.resume continues from the last checkpoint" in capsys.readouterr().err
  assert ckpt.load(tmp_path / rundir.CHECKPOINT)["counters"]["epoch"] == 1  # the last one saved
  assert len(logs.read_csv(tmp_path / logs.CSV_NAME)) == 1


def test_a_signal_before_the_epochs_stops_the_run_at_once(capsys):
  # Under nohup SIGHUP is ignored, and an ignored signal stays so (the next test): not this one.
  previous = signal.signal(signal.SIGHUP, signal.SIG_DFL)
  try:
    with pytest.raises(SystemExit) as stopped:
      trainer.cli(lambda: os.kill(os.getpid(), signal.SIGHUP))
  finally:
    signal.signal(signal.SIGHUP, previous)
  assert stopped.value.code == 128 + signal.SIGHUP
  assert "interrupted (SIGHUP)" in capsys.readouterr().err


def test_an_ignored_signal_stays_ignored():
  previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)  # nohup, a script's background job
  try:
    with signals.handled(signals.interrupt):
      os.kill(os.getpid(), signal.SIGTERM)
      assert signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
  finally:
    signal.signal(signal.SIGTERM, previous)


def test_a_run_whose_launcher_is_gone_stops_after_its_epoch(tmp_path, monkeypatch, capsys):
  monkeypatch.setenv(signals.LAUNCHER_PID, str(os.getppid() + 1))  # not this process's parent
  with pytest.raises(SystemExit) as stopped:  # the shell's status, through the scripts' entry
    trainer.cli(lambda: pretrain_low.main(tiny_args(tmp_path, epochs=3) + ["--run.checkpoint-every", "5"]))
  assert stopped.value.code == 128 + signal.SIGHUP
  said = capsys.readouterr().err
  assert f"the launcher (pid {os.getppid() + 1}) is gone" in said and "stopped at epoch 1 of 3" in said
  assert "interrupted" not in said
  assert ckpt.load(tmp_path / rundir.CHECKPOINT)["counters"]["epoch"] == 1
  monkeypatch.setenv(signals.LAUNCHER_PID, str(os.getppid()))  # launched by its parent: it runs on
  pretrain_low.main(tiny_args(tmp_path, epochs=3) + ["--run.resume"])
  assert len(logs.read_csv(tmp_path / logs.CSV_NAME)) == 3


def test_a_run_that_would_make_no_update_says_so():
  """learning_starts past the run's env samples is taken (random actions can be the point) but said."""
  sac = SACConfig(learning_starts=100)
  message = r"sac.learning_starts \(100\) >= the run's 96 env samples: it will make no update"
  with pytest.warns(UserWarning, match=message):
    train_e2e.Config(num_worlds=4, sac=sac, run=trainer.RunConfig(epochs=3, samples_per_epoch=30))  # 8 steps of 4
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    train_e2e.Config(num_worlds=4, sac=sac, run=trainer.RunConfig(epochs=4, samples_per_epoch=30))


def test_the_react_preset_is_the_gpu_preset_on_react_balls_at_k_2_with_3_step_returns():
  gpu, react = train_high.PRESETS["gpu"][1], train_high.PRESETS["react"][1]
  assert wdodge.envs.task_of(react.env) == "DodgeBallReact-v0" and wdodge.envs.task_of(gpu.env) == "DodgeBall-v0"
  assert (react.feudal.k, react.sac.n_step) == (2, 3)
  as_gpu = dataclasses.replace(react, env=gpu.env, feudal=gpu.feudal, sac=dataclasses.replace(react.sac, n_step=1))
  assert as_gpu == gpu  # worlds, batch, updates per sample, epochs: the gpu preset's
  assert "DodgeBallReact-v0" in train_high.PRESETS["react"][0]
