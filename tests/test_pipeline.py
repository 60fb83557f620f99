"""wdodge.train.pipeline end to end on its tiny cpu preset: the thresholds it reports against the
evaluations it logged, those against a rollout of the saved policy, a training untouched by its
evaluations, a resume after a kill between the stages, and its bad values named."""

import json
import shutil
import signal
import subprocess
import sys

import pytest

import wdodge
from wdodge import eval as ev
from wdodge import machine
from wdodge.feudal import FeudalPolicy, FrozenLowLevel
from wdodge.sac import logs, rundir
from wdodge.sac.policy import FrozenPolicy
from wdodge.train import pipeline
from wdodge.train.launches import over_launches, read_launches
from wdodge.train.time_to_policy import RESULT, read_evals, thresholds_reached

THRESHOLDS = ["0.1", "0.3", "0.5", "0.7", "0.9"]


def run_pipeline(directory, *more) -> dict:
  return pipeline.main(["cpu", "--dir", str(directory), "--thresholds", *THRESHOLDS, *more])


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
  directory = tmp_path_factory.mktemp("pipeline")
  return directory, run_pipeline(directory, "--no-stop-at-last")


def first_reaching(evals: list[dict], threshold: float) -> dict | None:
  return next((e for e in evals if e["dodged"]["mean"] >= threshold), None)


def test_the_thresholds_are_the_first_evaluations_that_reach_them(tiny):
  directory, result = tiny
  assert json.loads((directory / RESULT).read_text()) == json.loads(json.dumps(result))  # the file it returned
  evals = read_evals(directory)
  assert [e["epoch"] for e in evals] == [1, 2] and [e["env_samples"] for e in evals] == [200, 400]
  for entry, threshold in zip(result["thresholds"], THRESHOLDS, strict=True):
    first = first_reaching(evals, float(threshold))
    assert entry["dodged"] == float(threshold) and entry["reached"] == (first is not None)
    if first is not None:
      assert (entry["seconds"], entry["epoch"], entry["env_samples"]) == (
        first["seconds"], first["epoch"], first["env_samples"])  # fmt: skip
      assert entry["eval"]["lo"] <= entry["eval"]["mean"] <= entry["eval"]["hi"]
      hit, dodged = entry["hit_rate"], entry["eval"]
      expected = (1 - dodged["mean"], 1 - dodged["hi"], 1 - dodged["lo"], dodged["flights"])
      assert (hit["mean"], hit["lo"], hit["hi"], hit["n"]) == pytest.approx(expected)
      assert (entry["total_seconds"], entry["launches"]) == (entry["seconds"], 1)  # one launch: its own time
  seconds = [e["seconds"] for e in evals]
  assert 0 < seconds[0] < seconds[1] < result["total_s"]  # counted from the process's start
  assert result["stages"]["low"]["ended_s"] < seconds[0]
  assert result["eval_seeds"] == [1_000_003, 1_000_004] and result["preset"] == "cpu"
  assert result["card"] == machine.card_name("cpu") and result["commit"] == machine.git_commit()
  for stage in ("low", "high"):
    assert pipeline.finished(directory / stage) == "completed"


def test_each_threshold_is_the_first_evaluation_past_it():
  """Hand-made evaluations: none at epoch 1 (no flight counted), 0.9 first reached at epoch 2 (not the
  later 0.91), 0.95 at 4, 0.99 never."""
  means = ((1, None), (2, 0.92), (3, 0.91), (4, 0.96))  # None: no flight counted (NaN in the file's strict JSON)
  evals = [{"epoch": e, "seconds": 10.0 * e, "env_samples": 100 * e, "updates": e, "started": "t",
            "dodged": {"mean": m}, "hit_rate": {"mean": m and 1 - m}} for e, m in means]  # fmt: skip
  reached = thresholds_reached(evals, (0.9, 0.95, 0.99))
  assert [(t["reached"], t["epoch"], t["seconds"], t["env_samples"]) for t in reached] == [
    (True, 2, 20.0, 200), (True, 4, 40.0, 400), (False, None, None, None)]  # fmt: skip
  assert reached[0]["eval"] == {"mean": 0.92} and reached[2]["eval"] is None


def test_the_last_evaluation_is_the_saved_policys_rollout(tiny):
  """The high level's policy.pt is the actor of the last evaluation (epoch 2): rolled out from
  the file on a fresh env, it dodges the flights the evaluation logged."""
  directory, _ = tiny
  config = pipeline.PRESETS["cpu"][1]
  env = wdodge.make("DodgeBall-v0", 8, "cpu", config=config.high.env)
  low = FrozenLowLevel.from_checkpoint(directory / "low" / rundir.POLICY, "cpu", state_size=env.state_size)
  high = FrozenPolicy.from_checkpoint(directory / "high" / rundir.POLICY, "cpu")
  schedule = config.evaluation
  episodes = []
  for seed in schedule.seeds:
    frames = ev.rollout(env, FeudalPolicy(high, low, config.high.feudal.k, "vector"), env.max_episode_steps - 1, seed)
    episodes += ev.flights(frames, ev.EvalConfig(controllers=("still",)))
  counted = [f["hit"] for episode in episodes for f in episode if f["counted"]]
  last = read_evals(directory)[-1]["dodged"]
  assert (len(counted), 1.0 - sum(counted) / len(counted)) == (last["flights"], last["mean"])


def test_the_evaluations_leave_the_training_as_it_was(tiny, tmp_path):
  """The high level trained without evaluations (every 10th epoch of 2) logs what it logged with them."""
  directory, _ = tiny
  shutil.copytree(directory / "low", tmp_path / "low")
  result = run_pipeline(tmp_path, "--evaluation.every", "10")
  assert result["stages"]["low"]["skipped"] and not read_evals(tmp_path)
  varying = {"env_sps", "ups", "wall_s"}
  rows = [[{k: v for k, v in r.items() if k not in varying} for r in logs.read_csv(d / "high" / logs.CSV_NAME)]
          for d in (directory, tmp_path)]  # fmt: skip
  assert rows[0] == rows[1] and len(rows[0]) == 2


def test_the_high_level_stops_once_the_last_threshold_is_reached(tiny, tmp_path):
  """A threshold the first evaluation reaches (the same run, deterministic on the CPU) ends the
  training there, with its checkpoint: one epoch of the two, ended "out of time"."""
  directory, _ = tiny
  shutil.copytree(directory / "low", tmp_path / "low")
  first = read_evals(directory)[0]["dodged"]["mean"]
  assert first > 0  # the tiny preset's aim noise lets some balls miss a walker that never learned to dodge
  result = pipeline.main(["cpu", "--dir", str(tmp_path), "--thresholds", str(first)])
  assert [t["epoch"] for t in result["thresholds"]] == [1] and len(read_evals(tmp_path)) == 1
  assert len(logs.read_csv(tmp_path / "high" / logs.CSV_NAME)) == 1
  assert pipeline.finished(tmp_path / "high") == "out of time"


KILL_BEFORE_THE_HIGH_LEVEL = """
import os, signal, sys
from wdodge.train import pipeline, train_high
train_high.run = lambda *args: os.kill(os.getpid(), signal.SIGKILL)
pipeline.main(sys.argv[1:])
"""


def test_a_pipeline_killed_between_its_stages_resumes_with_the_high_level(tmp_path, capsys):
  args = ["cpu", "--dir", str(tmp_path), "--thresholds", *THRESHOLDS]
  killed = subprocess.run([sys.executable, "-c", KILL_BEFORE_THE_HIGH_LEVEL, *args], capture_output=True, text=True)
  assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
  assert pipeline.finished(tmp_path / "low") == "completed" and not (tmp_path / "high").exists()
  low_log = (tmp_path / "low" / logs.CSV_NAME).read_bytes()
  result = pipeline.main(args)
  assert result["stages"]["low"]["skipped"] and not result["stages"]["high"]["skipped"]
  assert "low level: " in capsys.readouterr().out
  assert (tmp_path / "low" / logs.CSV_NAME).read_bytes() == low_log  # not retrained
  assert pipeline.finished(tmp_path / "high") == "completed" and len(read_evals(tmp_path)) >= 1
  killed_launch = read_launches(tmp_path)[0]  # its last heartbeat: the low level's end
  assert not killed_launch["ended"] and killed_launch["seconds"] > 0
  for entry in filter(lambda t: t["reached"], result["thresholds"]):  # all in the second launch
    assert (entry["total_seconds"], entry["launches"]) == (killed_launch["seconds"] + entry["seconds"], 2)
  again = pipeline.main(args)  # both done: nothing trains, the thresholds stand
  assert again["stages"]["high"]["skipped"] and again["thresholds"] == result["thresholds"]
  assert again["launches"] == 3


def test_a_time_over_launches_adds_the_launches_before_it():
  launches = [{"started": "a", "seconds": 100.0}, {"started": "b", "seconds": 40.0}, {"started": "c", "seconds": 9.0}]
  assert over_launches("a", 30.0, launches) == {"total_seconds": 30.0, "launches": 1}
  assert over_launches("c", 5.0, launches) == {"total_seconds": 145.0, "launches": 3}  # 100 + 40 + 5
  assert (
    over_launches("x", 5.0, launches)
    == over_launches(None, None, launches)
    == {"total_seconds": None, "launches": None}
  )


# The killed launch's clock reads 1,000 s throughout and its evaluation sees every ball hit, so
# that the lowest threshold falls to the resumed launch's evaluation.
KILL_IN_THE_HIGH_LEVELS_SECOND_EPOCH = """
import os, signal, sys
from wdodge.sac import trainer
from wdodge.train import pipeline, time_to_policy
pipeline.clock = lambda: 1000.0
time_to_policy.Evaluator.evaluate = lambda self, learner: {"mean": 1.0, "lo": 1.0, "hi": 1.0, "n": 8}
run_epoch = trainer.run_epoch
def run_epoch_then_die(learner, schedule, counters, steps):
  if counters.epoch == 1 and learner.collector.__class__.__name__ == "FeudalCollector":
    os.kill(os.getpid(), signal.SIGKILL)  # the high level's epoch 0 is evaluated and checkpointed
  return run_epoch(learner, schedule, counters, steps)
trainer.run_epoch = run_epoch_then_die
pipeline.main(sys.argv[1:])
"""


def test_a_pipeline_killed_in_its_high_level_resumes_it_and_keeps_its_evaluations(tmp_path, monkeypatch):
  """The resumed launch (its clock at 7 s) reports a threshold it reached at 7 s of its own and
  1,007 s over both launches: the killed one's last heartbeat (1,000 s) plus its own."""
  args = ["cpu", "--dir", str(tmp_path), "--thresholds", "1e-6", *THRESHOLDS, "--no-stop-at-last"]
  code = KILL_IN_THE_HIGH_LEVELS_SECOND_EPOCH
  killed = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
  assert killed.returncode == -signal.SIGKILL, killed.stderr[-2000:]
  assert [e["epoch"] for e in read_evals(tmp_path)] == [1]
  assert [(launch["seconds"], launch["ended"]) for launch in read_launches(tmp_path)] == [(1000.0, False)]
  monkeypatch.setattr(pipeline, "clock", lambda: 7.0)
  result = pipeline.main(args)
  evals = read_evals(tmp_path)
  assert [e["epoch"] for e in evals] == [1, 2] and evals[0]["started"] != evals[1]["started"]  # two launches
  assert [int(r["epoch"]) for r in logs.read_csv(tmp_path / "high" / logs.CSV_NAME)] == [0, 1]
  for entry in result["thresholds"]:  # over both launches' evaluations
    first = first_reaching(evals, entry["dodged"])
    assert entry["epoch"] == (first and first["epoch"]) and entry["started"] == (first and first["started"])
  lowest = result["thresholds"][0]
  assert (lowest["epoch"], lowest["seconds"], lowest["total_seconds"], lowest["launches"]) == (2, 7.0, 1007.0, 2)
  launches = read_launches(tmp_path)
  assert [(launch["seconds"], launch["ended"]) for launch in launches] == [(1000.0, False), (7.0, True)]
  assert launches[1]["started"] == evals[1]["started"]
  assert (result["launches"], result["total_over_launches_s"]) == (2, 1007.0)
  assert json.loads((tmp_path / RESULT).read_text())["thresholds"][0]["total_seconds"] == 1007.0


@pytest.mark.parametrize(
  "args, message",
  [
    (["--low-minutes", "-1"], "low_minutes must be a number > 0 (minutes) or None, got -1"),
    (["--high-minutes", "0"], "high_minutes must be a number > 0 (minutes) or None, got 0"),
    (["--thresholds", "0.9", "1.5"], "thresholds must be dodged rates in (0, 1]"),
    (["--thresholds", "0", "0.5"], "thresholds must be dodged rates in (0, 1]"),
    (["--thresholds", "0.95", "0.9"], "in increasing order"),
    (["--evaluation.every", "0"], "every must be an int >= 1"),
    (["--evaluation.seeds", "0"], "evaluation.seeds must be seeds other than the training's (0)"),
  ],
)
def test_bad_values_are_refused_by_name(args, message, capsys):
  with pytest.raises(SystemExit) as exit_info:
    pipeline.main(["cpu", *args])
  assert exit_info.value.code == 2
  captured = capsys.readouterr()
  assert message in " ".join((captured.out + captured.err).split())


def test_the_go1_react_preset_trains_both_levels_on_the_go1_and_the_high_one_on_react(tiny):
  directory, _ = tiny  # the cpu preset's balls are no registered preset's: the result says so
  assert json.loads((directory / RESULT).read_text())["eval"]["task"] == "DodgeBall-v0, fields of its own"
  config = pipeline.PRESETS["go1-react"][1]
  assert config.low.env.robot == config.high.env.robot == "go1"
  assert wdodge.envs.task_of(config.high.env) == "DodgeBallReact-v0" and config.high.feudal.k == 2
  assert wdodge.envs.task_of(pipeline.PRESETS["gpu"][1].high.env) == "DodgeBall-v0"
