"""wdodge.experiments and its statistics: intervals over seeds, time to dodge, and which runs
a re-run continues."""

import csv
import dataclasses
import json
import math
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import stoppable
import torch

from wdodge import machine
from wdodge.experiments import experiment, plot_runs, run_stats
from wdodge.feudal import low_sha256
from wdodge.train import pretrain_low

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_ddp  # noqa: E402

FIELDS = ("epoch", "env_samples", "updates", "episodes", "return", "hits", "dodged", "balls", "wall_s")


def write_progress(path: pathlib.Path, rows: list[dict]) -> None:
  path.parent.mkdir(parents=True, exist_ok=True)
  with open(path, "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=FIELDS)
    writer.writeheader()
    writer.writerows(rows)


def synthetic_rows() -> list[dict]:
  """14 epochs; an episode ends in every even epoch (10 balls each); the first epoch takes 5 s, the others 1 s."""
  dodged = {0: 5, 2: 8, 4: 9, 6: 9, 8: 10, 10: 10, 12: 10}
  rows = []
  for epoch in range(14):
    ended = epoch in dodged
    rows.append({
      "epoch": epoch, "env_samples": 100 * (epoch + 1), "updates": 10 * epoch, "episodes": 1.0 if ended else 0.0,
      "return": -5.0 * (10 - dodged[epoch]) if ended else math.nan, "dodged": dodged.get(epoch, math.nan),
      "hits": 10 - dodged[epoch] if ended else math.nan,
      "balls": 10.0 if ended else math.nan, "wall_s": 5.0 if epoch == 0 else 1.0,
    })  # fmt: skip
  return rows


def test_t_interval_by_hand():
  stats = run_stats.mean_ci([1.0, 2.0, 3.0])  # sd 1, t(0.975, 2) = 4.303
  assert stats["mean"] == 2.0 and stats["n"] == 3
  assert stats["hi"] - 2.0 == pytest.approx(4.303 / math.sqrt(3)) and stats["lo"] == pytest.approx(2.0 - 4.303 / 3**0.5)
  lone = run_stats.mean_ci([4.0, math.nan])
  assert lone["mean"] == 4.0 and lone["n"] == 1 and math.isnan(lone["lo"])
  assert run_stats.t975(40) == pytest.approx(2.021, abs=1e-3)  # past the table
  with pytest.raises(ValueError, match="df must be an int >= 1"):
    run_stats.t975(0)
  # Cut to what the values can be: [9, 10, 10] balls of 10 dodged, half width 4.303 / sqrt(3) / sqrt(3).
  cut = run_stats.mean_ci([9.0, 10.0, 10.0], (0.0, 10.0))
  assert cut["hi"] == 10.0 and cut["lo"] == pytest.approx(29 / 3 - 4.303 / 3) and cut["mean"] == pytest.approx(29 / 3)


def test_agent_intervals_stay_within_what_the_metric_can_be():
  common = {
    "balls": 10.0,
    "hit_reward": -5.0,
    "seed": 0,
    "finished": True,
    "epochs": 3,
    "time_to_dodge": {rate: {"train_s": None, "with_pretraining_s": None} for rate in ("0.9", "0.95")},
  }
  runs = [{"return": r, "dodged": d, "hits": h, **common} for r, d, h in ((0.0, 10, 0), (-10.0, 8, 2), (0.0, 10, 0))]
  stats = experiment.agent_summary(runs)
  assert stats["return"]["hi"] == 0.0 and stats["dodged"]["hi"] == 10.0 and stats["hits"]["lo"] == 0.0
  assert stats["return"]["lo"] == pytest.approx(-10 / 3 - 4.303 * math.sqrt(100 / 3) / math.sqrt(3))
  spread = [{"return": r, "dodged": 10 - h, "hits": h, **common} for r, h in ((0.0, 0), (-45.0, 9), (0.0, 0))]
  stats = experiment.agent_summary(spread)  # t-intervals of +-12.9 hits about 3: cut at 10 hits, a return of -50
  assert stats["hits"]["hi"] == 10.0 and stats["return"]["lo"] == -50.0 and stats["dodged"]["lo"] == 0.0
  # A positive reward for a hit (a config's choice) leaves the return unbounded above.
  assert experiment.metric_bounds([{**runs[0], "hit_reward": 1.0}])["return"] == (-math.inf, math.inf)


def test_band_over_seeds_by_hand():
  # Two seeds on the same x: mean (1, 3), sd sqrt(2) at both points, half width t(0.975, 1) sqrt(2) / sqrt(2).
  x = np.array([0.0, 1.0])
  stats = run_stats.band([(x, np.array([0.0, 2.0])), (x, np.array([2.0, 4.0]))], points=3)
  np.testing.assert_allclose(stats["x"], [0.0, 0.5, 1.0])
  np.testing.assert_allclose(stats["mean"], [1.0, 2.0, 3.0])
  np.testing.assert_allclose(stats["hi"] - stats["mean"], 12.706)
  cut = run_stats.band([(x, np.array([0.0, 2.0])), (x, np.array([2.0, 4.0]))], points=3, bounds=(0.0, 10.0))
  np.testing.assert_allclose(cut["lo"], 0.0)
  np.testing.assert_allclose(cut["hi"], [10.0, 10.0, 10.0])
  # Seeds on other x ranges meet on the range both cover, NaN points left out.
  stats = run_stats.band([(np.array([0.0, 2.0, 4.0]), np.array([0.0, math.nan, 4.0])),
                          (np.array([1.0, 3.0]), np.array([1.0, 3.0]))], points=3)  # fmt: skip
  np.testing.assert_allclose(stats["x"], [1.0, 2.0, 3.0])
  np.testing.assert_allclose(stats["mean"], [1.0, 2.0, 3.0])


def test_window_means_weigh_episodes():
  rows = [{"episodes": 1, "dodged": 4.0}, {"episodes": 0, "dodged": math.nan}, {"episodes": 3, "dodged": 8.0}]
  np.testing.assert_allclose(run_stats.window_means(rows, "dodged", 2), [4.0, 4.0, 8.0])
  np.testing.assert_allclose(run_stats.window_means(rows, "dodged", 3), [4.0, 4.0, 7.0])  # (4 + 3 * 8) / 4
  assert np.isnan(run_stats.window_means(rows, "dodged", 3, full=True)[:2]).all()


def test_time_to_dodge_on_a_synthetic_progress_csv(tmp_path):
  write_progress(tmp_path / "progress.csv", synthetic_rows())
  rows = experiment.logs.read_csv(tmp_path / "progress.csv")
  # Full 10-epoch windows from epoch 9: ending at 9, 41 of 50 dodged; at 10, 46 of 50 (0.92);
  # at 12, 48 of 50 (0.96). Epoch 8 alone dodged all 10, but its window is not full.
  assert run_stats.time_to_rate(rows, 0.9) == 15.0  # 5 s + 10 epochs of 1 s
  assert run_stats.time_to_rate(rows, 0.95) == 17.0
  assert run_stats.time_to_rate(rows, 0.95, offset_s=100.0) == 117.0
  assert run_stats.time_to_rate(rows, 0.99) is None
  assert run_stats.time_to_rate(rows, 0.9, window=1) == 9.0  # epoch 4 alone: 9 of 10, after 5 + 4 s
  assert run_stats.median_range([17.0, None, 30.0, 20.0]) == {
    "median": 20.0, "min": 17.0, "max": 30.0, "n": 3, "values": [17.0, None, 30.0, 20.0]
  }  # fmt: skip


def test_scaling_table_reads_both_times_to_90(tmp_path, capsys, monkeypatch):
  rows = [dict(r, env_sps=1000.0 * (1 + r["epoch"]), ups=2.0) for r in synthetic_rows()]
  path = tmp_path / "run" / "progress.csv"
  path.parent.mkdir()
  with open(path, "w", newline="") as f:
    writer = csv.DictWriter(f, fieldnames=(*FIELDS, "env_sps", "ups"))
    writer.writeheader()
    writer.writerows(rows)
  runs = ["bench_ddp.py", "--runs", f"plain:1:{path.parent}"]
  monkeypatch.setattr(sys, "argv", [*runs, "--out", str(tmp_path / "t.jsonl")])
  bench_ddp.main()
  row = json.loads((tmp_path / "t.jsonl").read_text())
  # Epoch 4 alone dodged 9 of 10 after 9 s; the first full 10-epoch window at 90 % ends at epoch 10, after 15 s.
  assert (row["minutes_to_90"], row["samples_to_90"]) == (pytest.approx(9 / 60), 500)
  assert (row["minutes_to_90_window"], row["samples_to_90_window"], row["window"]) == (pytest.approx(15 / 60), 1100, 10)
  assert row["env_sps"] == 8000.0  # the median of epochs 1-13, the first left out
  assert "| plain | 1 | 8,000 | 2 | 0.1 | 500 | 0.2 | 1,100 |" in capsys.readouterr().out
  monkeypatch.setattr(sys, "argv", [*runs, "--window", "0"])
  with pytest.raises(SystemExit):
    bench_ddp.main()
  assert "--window must be >= 1, got 0" in capsys.readouterr().err


class RecordingLauncher:
  def __init__(self):
    self.jobs = []

  def run_all(self, jobs):
    self.jobs = jobs
    return {name: 0 for name, _ in jobs}


def test_a_rerun_skips_finished_runs_and_continues_unfinished_ones(tmp_path):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full", "feudal_full"), seeds=(0, 1), epochs=3)
  rows = synthetic_rows()
  write_progress(tmp_path / "e2e_full-seed0" / "progress.csv", rows[:3])  # finished
  (tmp_path / "e2e_full-seed0" / "summary.json").write_text("{}")
  write_progress(tmp_path / "e2e_full-seed1" / "progress.csv", rows[:1])  # a checkpoint at epoch 1
  (tmp_path / "e2e_full-seed1" / "checkpoint.pt").write_bytes(b"")
  write_progress(tmp_path / "feudal_full-seed1" / "progress.csv", rows[:1])  # ended before its first checkpoint
  launcher = RecordingLauncher()
  experiment.train(config, launcher)
  commands = dict(launcher.jobs)
  assert sorted(commands) == ["e2e_full-seed1", "feudal_full-seed0", "feudal_full-seed1"]
  assert "--run.resume" in commands["e2e_full-seed1"] and "--run.resume" in commands["feudal_full-seed0"]
  assert "--run.overwrite" in commands["feudal_full-seed1"] and "--run.resume" not in commands["feudal_full-seed1"]
  assert commands["feudal_full-seed0"][2] == "wdodge.train.train_high" and "--feudal.low-checkpoint" in commands[
    "feudal_full-seed0"]  # fmt: skip
  assert commands["e2e_full-seed1"][commands["e2e_full-seed1"].index("--run.epochs") + 1] == "3"
  # More epochs asked: the finished run is unfinished again.
  experiment.train(experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=4), launcher)
  assert [name for name, _ in launcher.jobs] == ["e2e_full-seed0"]


def test_a_restart_is_recorded_from_epoch_0(tmp_path):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=2)
  progress = tmp_path / "e2e_full-seed0" / "progress.csv"
  write_progress(progress, synthetic_rows()[:5])  # an earlier run's rows, no checkpoint
  # Stands in for the training script: --run.overwrite replaces the rows with its own two.
  rewrite = f"import shutil; shutil.copy({str(tmp_path / 'two.csv')!r}, {str(progress)!r})"
  write_progress(tmp_path / "two.csv", synthetic_rows()[:2])
  cmd = [sys.executable, "-c", rewrite, "--run.overwrite"]
  assert experiment.Launcher(config).launch("e2e_full-seed0", cmd, 0.0) == 0
  record = json.loads((tmp_path / "launches.jsonl").read_text())
  assert (record["epochs_before"], record["epochs_after"]) == (0, 2)
  head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True)
  commit = record["commit"].removesuffix("-dirty")
  assert commit == (head.stdout.strip() if head.returncode == 0 else "unknown")
  assert len(commit) == 40 or commit == "unknown"


def test_a_resume_is_recorded_from_its_checkpoint_epoch(tmp_path):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=6)
  run_dir = tmp_path / "e2e_full-seed0"
  write_progress(run_dir / "progress.csv", synthetic_rows()[:5])  # killed after epoch 5, its checkpoint at 4
  write_progress(tmp_path / "six.csv", synthetic_rows()[:6])
  # Stands in for the training script: resumes from epoch 4 (resumes.jsonl) and trains to 6.
  script = (f"import shutil; open({str(run_dir / 'resumes.jsonl')!r}, 'a').write('{{\"epoch\": 4}}\\n'); "
            f"shutil.copy({str(tmp_path / 'six.csv')!r}, {str(run_dir / 'progress.csv')!r})")  # fmt: skip
  assert experiment.Launcher(config).launch("e2e_full-seed0", [sys.executable, "-c", script, "--run.resume"], 0.0) == 0
  record = json.loads((tmp_path / "launches.jsonl").read_text())
  assert (record["epochs_before"], record["epochs_after"]) == (4, 6)


def test_a_runs_launches_count_from_its_last_start_at_epoch_0(tmp_path):
  def launch(run, started, card, before, after):
    return {"run": run, "started": started, "wall_s": 10.0, "rc": 0, "card": card,
            "epochs_before": before, "epochs_after": after}  # fmt: skip

  records = [  # out of order, as two runs at once finish
    launch("a", "2026-01-02T00:00:00+00:00", "new", 0, 5),
    launch("a", "2026-01-01T00:00:00+00:00", "old", 0, 3),
    launch("b", "2026-01-01T00:00:00+00:00", "old", 0, 2),
    launch("a", "2026-01-01T01:00:00+00:00", "old", 3, 4),
    launch("a", "2026-01-03T00:00:00+00:00", "new", 5, 6),
    launch("b", "2026-01-02T00:00:00+00:00", "new", 2, 4),
  ]
  (tmp_path / "launches.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
  by_run = experiment.launches(tmp_path)
  assert [(r["card"], r["epochs_before"]) for r in by_run["a"]] == [("new", 0), ("new", 5)]
  assert [(r["card"], r["epochs_before"]) for r in by_run["b"]] == [("old", 0), ("new", 2)]


def test_a_cpu_is_named_by_its_model_and_cores(monkeypatch):
  cpuinfo = "processor\t: 0\nmodel name\t: Some CPU 9\n\nprocessor\t: 1\nmodel name\t: Some CPU 9\n"
  monkeypatch.setattr(machine.pathlib.Path, "read_text", lambda self: cpuinfo)
  assert machine.card_name("cpu") == machine.card_name(None) == "Some CPU 9 (2 cores)"


def test_the_console_hears_of_the_running_runs(tmp_path, capsys):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=3, progress_s=0.2)
  progress = tmp_path / "e2e_full-seed0" / "progress.csv"
  rows = [{"epoch": e, "env_samples": 1000 * (e + 1), "env_sps": 1000.0, "wall_s": 1.0} for e in range(2)]
  script = f"import csv, time; f = open({str(progress)!r}, 'w', newline=''); w = csv.DictWriter(f, {list(rows[0])!r}); "
  script += f"w.writeheader(); w.writerows({rows!r}); f.close(); time.sleep(1.5)"
  progress.parent.mkdir()
  codes = experiment.Launcher(config).run_all([("e2e_full-seed0", [sys.executable, "-c", script])])
  assert codes == {"e2e_full-seed0": 0}
  lines = capsys.readouterr().out.splitlines()
  assert any(line.startswith("e2e_full-seed0 epoch 2/3, 1,000 env samples/s, ") for line in lines), lines
  assert lines[-1].startswith("e2e_full-seed0: rc 0, epochs 0 -> 2")  # no progress line once it has ended


def test_a_failed_run_tells_the_console_why(tmp_path, capsys):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=3)
  script = "import sys; print('loading'); sys.exit('error: low must name a low-level policy.pt')"
  codes = experiment.Launcher(config).run_all([("e2e_full-seed0", [sys.executable, "-c", script])])
  assert codes == {"e2e_full-seed0": 1}
  last = capsys.readouterr().out.splitlines()[-1]
  assert last.endswith("; its log ends: error: low must name a low-level policy.pt"), last


TINY = (
  "--run.samples-per-epoch 8 --sac.learning-starts 4 --sac.batch-size 4 --sac.hidden-sizes 8 8 "
  "--sac.buffer-size 64 --env.max-episode-steps 4"
)


def test_experiment_resumes_an_unfinished_run_and_summarises(tmp_path):
  from wdodge.train import train_e2e

  run_dir = tmp_path / "e2e_full-seed0"
  args = ["paper", "--num-worlds", "2", "--run.dir", str(run_dir), "--run.no-progress", *TINY.split()]
  train_e2e.main([*args, "--run.epochs", "1"])  # an unfinished run of the experiment below, in this process

  def go():
    config = experiment.ExperimentConfig(
      out=tmp_path, agents=("e2e_full",), seeds=(0,), epochs=2, device="cpu", num_worlds=2, extra=TINY,
      evaluate=False, window=1,
    )  # fmt: skip
    return experiment.run(config)

  summary = go()  # resumes it from its checkpoint at epoch 1
  assert summary["failed_launches"] == {}
  go()  # finished: not launched again
  launches = [json.loads(line) for line in (tmp_path / "launches.jsonl").read_text().splitlines()]
  assert [(r["epochs_before"], r["epochs_after"], r["rc"]) for r in launches] == [(1, 2, 0)]
  assert "--run.resume" in launches[0]["cmd"]
  assert len((run_dir / "resumes.jsonl").read_text().splitlines()) == 1
  agent = summary["agents"]["e2e_full"]
  assert agent["finished"] and agent["epochs"] == [2] and agent["runs"][0]["num_worlds"] == 2
  assert agent["runs"][0]["device"] == "cpu" and agent["runs"][0]["launches"] == 1
  assert all((tmp_path / f"fig3_{x}.png").exists() for x in ("epoch", "env_samples", "wall_s"))


def test_experiment_refuses_bad_input(tmp_path):
  with pytest.raises(ValueError, match="agents must be among"):
    experiment.ExperimentConfig(agents=("feudal",))
  with pytest.raises(ValueError, match="parallel must be an int >= 1"):
    experiment.ExperimentConfig(parallel=0)
  with pytest.raises(ValueError, match="seeds must be distinct"):
    experiment.ExperimentConfig(seeds=(1, 1))


def test_runs_of_another_config_are_refused_before_any_launch(tmp_path):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0, 1), epochs=3)
  finished = tmp_path / "e2e_full-seed0"
  write_progress(finished / "progress.csv", synthetic_rows()[:3])
  (finished / "summary.json").write_text("{}")
  cmd = experiment.run_command(config, "e2e_full", 0, "finished")
  saved = dataclasses.asdict(experiment.script_config("e2e_full-seed0", cmd))
  saved["sac"]["batch_size"], saved["run"]["epochs"] = 128, 99  # run.epochs: a budget, free to change
  (finished / "config.json").write_text(json.dumps(saved))
  launcher = RecordingLauncher()
  with pytest.raises(ValueError, match=r"e2e_full-seed0 \(finished\): sac.batch_size: 128 -> 256") as refused:
    experiment.train(config, launcher)
  assert "run.epochs" not in str(refused.value) and launcher.jobs == []
  assert str(refused.value).endswith("a finished run is summarised as it ran: only another --out runs it with these "
                                     "flags") and "allow-change" not in str(refused.value)  # fmt: skip
  saved["sac"]["batch_size"] = 256  # the same config: skipped, and the other seed launched
  (finished / "config.json").write_text(json.dumps(saved))
  experiment.train(config, launcher)
  assert [name for name, _ in launcher.jobs] == ["e2e_full-seed1"]
  with pytest.raises(SystemExit, match="train_e2e refuses the run's flags"):
    experiment.train(dataclasses.replace(config, extra="--sac.no-such-flag 1"), RecordingLauncher())
  (finished / "config.json").write_text(json.dumps({**saved, "feudal": {"k": 5}}))  # train_high's run
  sections = r"the sections \['env', 'feudal', 'run', 'sac'\], this script's \['env', 'run', 'sac'\]"
  with pytest.raises(ValueError, match=rf"e2e_full-seed0 \(finished\): the run's config has {sections}"):
    experiment.train(config, RecordingLauncher())


def test_a_summary_refuses_runs_of_another_task_or_low_level(tmp_path, capsys):
  low, other_low = tmp_path / "low.pt", tmp_path / "other_low.pt"
  low.write_bytes(b"one policy")
  other_low.write_bytes(b"another policy")
  react = experiment.PRESETS["react"][1]
  made = dataclasses.replace(react, out=tmp_path, agents=("feudal_full",), seeds=(0,), low=low, device="cpu")
  cmd = experiment.run_command(made, "feudal_full", 0, "finished")
  saved = dataclasses.asdict(experiment.parsed_flags("feudal_full-seed0", cmd))
  saved["low_sha256"] = low_sha256(low)
  run = tmp_path / "feudal_full-seed0"
  write_progress(run / "progress.csv", synthetic_rows())
  (run / "config.json").write_text(json.dumps(saved))
  summary = dataclasses.replace(made, train=False, evaluate=False)
  experiment.preflight(summary)  # as the runs were made; a CPU summary of the gpu preset's runs
  plain = dataclasses.replace(summary, task="DodgeBall-v0", env_args="")
  with pytest.raises(ValueError, match=r"feudal_full-seed0: env.num_balls: 3 -> 1") as refused:
    experiment.preflight(plain)
  assert "env.lead_aim: True -> False" in str(refused.value) and "--task, --extra and --low" in str(refused.value)
  with pytest.raises(ValueError, match=r"task DodgeBall-v0 and the runs' env flags disagree: .*env.num_balls: 1 in "
                     r"DodgeBall-v0, 3 in the runs' flags"):  # fmt: skip
    experiment.preflight(dataclasses.replace(summary, task="DodgeBall-v0"))  # react's fields, another label
  with pytest.raises(ValueError, match=r"task must be a dodge-ball preset, one of \['DodgeBall-v0', 'DodgeBallReact"):
    dataclasses.replace(summary, task="Foo-v0")
  with pytest.raises(ValueError, match=r"feudal_full-seed0: low_sha256: its low level is another policy"):
    experiment.preflight(dataclasses.replace(summary, low=other_low))
  moved = tmp_path / "moved" / "low.pt"  # the same policy under another path: read alike
  moved.parent.mkdir()
  moved.write_bytes(low.read_bytes())
  experiment.preflight(dataclasses.replace(summary, low=moved))
  capsys.readouterr()
  gone = tmp_path / "gone.pt"
  experiment.preflight(dataclasses.replace(summary, low=gone))
  assert f"--low {gone} is no file: the feudal runs' low level is not checked" in capsys.readouterr().err
  (run / "config.json").unlink()
  experiment.preflight(plain)  # nothing to check it against: said so
  assert "feudal_full-seed0: no config.json, so their flags are not checked" in capsys.readouterr().err


def test_a_device_the_runs_cannot_use_is_refused_before_any_launch(tmp_path):
  import torch  # noqa: PLC0415

  gpu = experiment.ExperimentConfig(preset="gpu", out=tmp_path, agents=("e2e_full",), seeds=(0,), device="cuda")
  if not torch.cuda.is_available():
    with pytest.raises(ValueError, match=r"e2e_full-seed0: device 'cuda' needs CUDA, which this machine lacks"):
      experiment.train(gpu, RecordingLauncher())
  cpu = dataclasses.replace(gpu, device="cpu")  # the gpu preset's graphed TF32 updates
  with pytest.raises(ValueError, match=r"e2e_full-seed0: sac.cuda_graph needs a CUDA device .*got device 'cpu'"):
    experiment.train(cpu, RecordingLauncher())
  with pytest.raises(ValueError, match=r"e2e_full-seed0: sac.precision='tf32' needs a CUDA device"):
    experiment.train(dataclasses.replace(cpu, extra="--sac.no-cuda-graph"), RecordingLauncher())
  launcher = RecordingLauncher()
  experiment.train(dataclasses.replace(cpu, extra="--sac.no-cuda-graph --sac.precision float32"), launcher)
  assert [name for name, _ in launcher.jobs] == ["e2e_full-seed0"]


def test_experiment_refuses_what_would_fail_after_training(tmp_path):
  with pytest.raises(ValueError, match="low must be an existing pretrain_low policy.pt"):
    experiment.preflight(experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full",), low=tmp_path / "no.pt"))
  with pytest.raises(ValueError, match="low_summary must be None or an existing"):
    experiment.preflight(experiment.ExperimentConfig(out=tmp_path, low_summary=tmp_path / "no.json"))
  with pytest.raises(ValueError, match="out must be a folder that holds runs"):
    experiment.preflight(experiment.ExperimentConfig(out=tmp_path / "typo", train=False, evaluate=False))
  with pytest.raises(ValueError, match="task must be a dodge-ball preset"):
    experiment.preflight(experiment.ExperimentConfig(out=tmp_path, task="Direction-v0"))
  with pytest.raises(ValueError, match="at_epoch must be None when the evaluation"):
    experiment.ExperimentConfig(at_epoch=5)
  with pytest.raises(ValueError, match="eval_seeds must be distinct"):
    experiment.ExperimentConfig(eval_seeds=(11, 11))
  (tmp_path / "afile").write_text("")
  for out in (tmp_path / "afile", tmp_path / "afile" / "runs"):
    with pytest.raises(ValueError, match="out must be a folder"):
      experiment.ExperimentConfig(out=out)
  for name, value in (("progress_s", math.inf), ("stagger_s", math.nan), ("stagger_s", -1.0)):
    with pytest.raises(ValueError, match=rf"{name} must be a finite number >= 0 \(seconds\), got {value}"):
      experiment.ExperimentConfig(**{name: value})


def test_the_evaluation_holds_the_subgoal_for_the_runs_k(tmp_path):
  """--extra="--feudal.k 3" trains at k = 3 over --k's 5: the evaluation walks the runs' own k."""
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full", "feudal_partial"), seeds=(0,), k=5)
  assert experiment.held_k(config) == 5  # no run yet: --k
  for agent in experiment.FEUDAL:
    (tmp_path / f"{agent}-seed0").mkdir()
    (tmp_path / f"{agent}-seed0" / "policy.pt").write_bytes(b"")
    (tmp_path / f"{agent}-seed0" / "config.json").write_text(json.dumps({"feudal": {"k": 3}}))
  assert experiment.held_k(config) == 3
  (tmp_path / "feudal_partial-seed0" / "config.json").write_text(json.dumps({"feudal": {"k": 10}}))
  with pytest.raises(ValueError, match=r"extra must be one --feudal.k for every feudal run .*, got \[3, 10\]"):
    experiment.held_k(config)


def test_the_low_levels_pretraining_time_and_card_are_found_beside_it(tmp_path):
  run = tmp_path / "low"  # a pretrain_low run directory
  run.mkdir()
  (run / "summary.json").write_text(json.dumps({"wall_s": 12.5}))
  config = experiment.ExperimentConfig(out=tmp_path, low=run / "policy.pt")
  assert experiment.pretrain_seconds(config) == 12.5 and experiment.low_card(config) == "not recorded"
  committed = tmp_path / "committed"  # results/training*/<card>/: low_summary.json, card.txt from nvidia-smi
  committed.mkdir()
  (committed / "low_summary.json").write_text(json.dumps({"wall_s": 348.1}))
  (committed / "card.txt").write_text("name, driver_version, memory.total [MiB]\nNVIDIA H100 80GB HBM3, 580, 81559\n")
  config = experiment.ExperimentConfig(out=tmp_path, low=committed / "low_policy.pt")
  assert experiment.pretrain_seconds(config) == 348.1 and experiment.low_card(config) == "NVIDIA H100 80GB HBM3"
  assert experiment.low_card(dataclasses.replace(config, low_card="AMD EPYC")) == "AMD EPYC"


def test_per_seed_reaction_by_hand():
  """Seed means over the counted flights, then the t-interval over the seeds."""
  nan = math.nan

  def flight(hit, flipped, time=nan, counted=True):
    return {"hit": hit, "flipped": flipped, "reaction_time": time, "reaction_distance": nan, "counted": counted}

  seed_a = [[flight(True, True), flight(False, False, 0.1)], [flight(True, False, counted=False)]]
  seed_b = [[flight(False, False, 0.3), flight(False, False, 0.5), flight(True, True), flight(False, True)]]
  out = experiment.per_seed_reaction([seed_a, seed_b])
  assert out["hit"]["values"] == [0.5, 0.25] and out["flipped"]["values"] == [0.5, 0.5]
  assert out["flipped"]["lo"] == out["flipped"]["hi"] == 0.5  # no spread over seeds
  assert out["reaction_time"]["values"] == pytest.approx([0.1, 0.4])
  assert math.isnan(out["reaction_distance"]["mean"]) and out["reaction_distance"]["n"] == 0
  half = 12.706 * math.sqrt(((0.5 - 0.375) ** 2 + (0.25 - 0.375) ** 2) / 1) / math.sqrt(2)  # t(0.975, 1 dof)
  assert out["hit"]["lo"] == 0.0 and out["hit"]["hi"] == pytest.approx(min(0.375 + half, 1.0), abs=1e-3)


def test_frames_tile_in_rows_padded_white():
  frames = [np.full((2, 3, 3), i, dtype=np.uint8) for i in range(3)]
  grid = experiment.tile(frames, 2)
  assert grid.shape == (4, 6, 3)
  assert (grid[:2, :3] == 0).all() and (grid[:2, 3:] == 1).all() and (grid[2:, :3] == 2).all()
  assert (grid[2:, 3:] == 255).all()


def test_summary_at_an_epoch_by_hand(tmp_path):
  write_progress(tmp_path / "feudal_full-seed3" / "progress.csv", synthetic_rows())
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full",), seeds=(3,), epochs=14, at_epoch=12,
                                       low_summary=tmp_path / "low_summary.json", evaluate=False)  # fmt: skip
  (tmp_path / "low_summary.json").write_text(json.dumps({"wall_s": 100.0}))
  agent = experiment.summarize(config)["agents"]["feudal_full"]
  # The last 10 of the first 12 epochs: episodes at epochs 2 to 10, dodged 8, 9, 9, 10, 10.
  assert agent["epochs"] == [12] and agent["dodged"]["mean"] == pytest.approx(9.2)
  assert agent["return"]["mean"] == pytest.approx(-4.0) and agent["runs"][0]["env_samples"] == 1200
  assert agent["time_to_dodge"]["0.9"]["train_s"]["median"] == 15.0
  assert agent["time_to_dodge"]["0.9"]["with_pretraining_s"]["median"] == 115.0
  assert agent["time_to_dodge"]["0.95"]["train_s"]["median"] is None  # 0.96 comes at epoch 12, the 13th
  # An experiment of 12 epochs reads a run trained further as far as its own 12.
  fewer = experiment.summarize(dataclasses.replace(config, epochs=12, at_epoch=None))["agents"]["feudal_full"]
  assert fewer["epochs"] == [12] and fewer["dodged"] == agent["dodged"]


def test_a_seed_without_a_run_is_named_missing_not_summarised(tmp_path, capsys):
  write_progress(tmp_path / "feudal_full-seed3" / "progress.csv", synthetic_rows())
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full", "feudal_partial"), seeds=(3, 4),
                                       epochs=14, evaluate=False)  # fmt: skip
  summary = experiment.summarize(config)
  ran, none = summary["agents"]["feudal_full"], summary["agents"]["feudal_partial"]
  assert ran["seeds"] == [3] and ran["missing_seeds"] == [4] and ran["dodged"]["n"] == 1
  assert ran["epochs"] == [14] and not ran["finished"]  # seed 4 is still to run
  assert none["seeds"] == [] and none["missing_seeds"] == [3, 4] and none["dodged"]["n"] == 0
  assert none["time_to_dodge"]["0.9"]["train_s"]["n"] == 0
  report = experiment.report(summary)
  assert "seeds [3] (no run of seeds [4])" in report and "feudal_partial: no runs (of seeds [3, 4])" in report
  assert "dodged" in report and "(one seed: no interval)" in report and "nan" not in report
  assert experiment.interval({"mean": math.nan, "lo": math.nan, "hi": math.nan}) == "- (no episode ended)"


def test_a_summary_past_the_runs_epochs_says_so(tmp_path, capsys):
  write_progress(tmp_path / "feudal_full-seed3" / "progress.csv", synthetic_rows())
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full",), seeds=(3,), epochs=14, at_epoch=100,
                                       evaluate=False)  # fmt: skip
  summary = experiment.summarize(config)
  assert summary["agents"]["feudal_full"]["epochs"] == [14] and summary["summarised_epochs"] == 100
  assert "feudal_full: fewer epochs than the 100 summarised in seed 3 (14)" in capsys.readouterr().err


def test_seeds_ending_at_different_epochs_are_pointed_to_one_cut(tmp_path, capsys):
  write_progress(tmp_path / "feudal_full-seed3" / "progress.csv", synthetic_rows())
  write_progress(tmp_path / "feudal_full-seed4" / "progress.csv", synthetic_rows()[:11])
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full",), seeds=(3, 4), epochs=100,
                                       evaluate=False)  # fmt: skip
  runs = experiment.summarize(config)["agents"]["feudal_full"]["runs"]
  # The last 10 epochs: seed 3's 4-13 (episodes of 9, 9, 10, 10, 10 dodged), seed 4's 1-10 (8, 9, 9, 10, 10).
  assert [r["dodged"] for r in runs] == [pytest.approx(9.6), pytest.approx(9.2)]
  assert "the seeds ended at different epochs: --at-epoch 11 compares them at one" in capsys.readouterr().err
  cut = dataclasses.replace(config, at_epoch=11)
  assert [r["dodged"] for r in experiment.summarize(cut)["agents"]["feudal_full"]["runs"]] == [pytest.approx(9.2)] * 2
  assert "different epochs" not in capsys.readouterr().err


def test_a_resummary_keeps_the_last_evaluation(tmp_path):
  write_progress(tmp_path / "feudal_full-seed3" / "progress.csv", synthetic_rows())
  config = experiment.ExperimentConfig(out=tmp_path, agents=("feudal_full",), seeds=(3,), epochs=14, train=False,
                                       evaluate=False, window=1)  # fmt: skip
  reaction = {"feudal_full": {"hit": {"mean": 0.25}}}
  (tmp_path / "summary.json").write_text(json.dumps({"reaction": reaction, "frames": ["strip.png"], "agents": {}}))
  summary = experiment.run(config)
  written = json.loads((tmp_path / "summary.json").read_text())
  assert summary["reaction"] == written["reaction"] == reaction and written["frames"] == ["strip.png"]
  assert written["agents"]["feudal_full"]["seeds"] == [3]  # the agents themselves are summarised anew


def test_a_signal_is_passed_to_the_running_runs_and_no_new_run_starts(tmp_path):
  config = experiment.ExperimentConfig(out=tmp_path, agents=("e2e_full",), seeds=(0, 1), epochs=3, progress_s=0)
  stoppable.signal_when_ready(tmp_path / "e2e_full-seed0.log")
  jobs = [("e2e_full-seed0", [sys.executable, "-c", stoppable.RUN]), ("e2e_full-seed1", [sys.executable, "-c", "pass"])]
  started = time.perf_counter()
  with pytest.raises(KeyboardInterrupt):
    experiment.Launcher(config).run_all(jobs)
  assert time.perf_counter() - started < 30  # the run stopped on the signal, not at its end
  assert (tmp_path / "e2e_full-seed0.log").read_text().splitlines() == ["ready True", "stopping"]
  assert [(r["run"], r["rc"]) for r in experiment.read_jsonl(tmp_path / "launches.jsonl")] == [("e2e_full-seed0", 143)]
  assert not (tmp_path / "e2e_full-seed1.log").exists()
  assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_the_default_low_level_is_what_pretrain_low_gpu_makes_today():
  """experiment.py's and gpu_session.sh's default --low: one file, with its pretraining time beside
  it, trained with the env fields of today's `pretrain_low gpu` (a preset edited without
  retraining the shipped walker fails here)."""
  default = experiment.ExperimentConfig.low
  low = ROOT / default
  assert f"FROZEN_LOW=${{LOW:-{default}}}" in (ROOT / "bench" / "gpu_session.sh").read_text()
  assert json.loads((low.parent / "low_summary.json").read_text())["wall_s"] > 0
  trained = torch.load(low, map_location="cpu", weights_only=False)["config"]["env"]
  preset = dataclasses.asdict(pretrain_low.PRESETS["gpu"][1].env)
  reward = ("healthy_reward", "progress_weight", "ctrl_cost_weight")
  episode = ("max_episode_steps", "goal_period", "terminate_when_unhealthy", "healthy_min_up")
  for field in reward + episode:
    assert trained[field] == preset[field], field


def test_plot_runs_refuses_bad_input_before_reading_and_draws_seeds(tmp_path):
  csv_path = tmp_path / "progress.csv"
  write_progress(csv_path, synthetic_rows())
  for fields, message in (
    (dict(runs=()), r"runs must be at least one LABEL=PATH pair, got \[\]"),
    (dict(window=0), "window must be an int >= 1, got 0"),
    (dict(out=tmp_path / "fig.pdf"), "out must be a .png path in a folder that is or can be made"),
  ):
    with pytest.raises(ValueError, match=message):
      plot_runs.PlotConfig(**{"runs": (f"a={csv_path}",), "out": tmp_path / "fig.png", **fields})
  config = plot_runs.PlotConfig(runs=(f"a={tmp_path / 'config.json'}",), out=tmp_path / "fig.png")
  with pytest.raises(ValueError, match="runs: no progress.csv at"):
    plot_runs.main(config)
  plot_runs.main(dataclasses.replace(config, runs=(f"a={csv_path}", f"a={csv_path}"), window=2))
  assert (tmp_path / "fig.png").stat().st_size > 0
