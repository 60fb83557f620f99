"""The seed sweep: one process per seed on the devices in turn, a failed seed named, and the
summary over the seeds that finished (seed processes stand in for training runs here; the
scripts themselves are tested end to end in test_train_scripts)."""

import json
import math
import os
import signal
import sys
import time

import pytest
import stoppable

from wdodge.train import sweep

# A seed's run: writes summary.json (its return is its seed; hits NaN, null in JSON) and the
# device it ran on; seed 2 fails.
FAKE_RUN = """
import json, pathlib, sys
seed, device, run_dir = int(sys.argv[1]), sys.argv[2], pathlib.Path(sys.argv[3])
print("run", seed)
if seed == 2:
  sys.exit(3)
run_dir.mkdir(parents=True)
(run_dir / "summary.json").write_text(json.dumps({"return": float(seed), "hits": None, "device": device}))
"""


def test_seed_command_passes_seed_device_run_dir_and_script_args(tmp_path):
  options, extra = sweep.parse(["train_high", "gpu", "--seeds", "3", "--", "--env.partial"])
  command = sweep.seed_command(options, 3, "cuda:1", tmp_path, extra)
  assert command[1:5] == ["-m", "wdodge.train.train_high", "gpu", "--seed"]
  assert command[5:10] == ["3", "--device", "cuda:1", "--run.dir", str(tmp_path / "seed3")]
  assert command[-1] == "--env.partial"


def test_sweep_runs_every_seed_names_the_failed_one_and_summarises_the_rest(tmp_path, monkeypatch):
  def fake(options, seed, device, directory, extra):
    return [sys.executable, "-c", FAKE_RUN, str(seed), device, str(directory / f"seed{seed}")]

  monkeypatch.setattr(sweep, "seed_command", fake)
  monkeypatch.setattr(sweep.torch.cuda, "device_count", lambda: 8)  # cuda:7 exists, as far as the sweep knows
  args = ["pretrain_low", "paper", "--seeds", "0", "1", "2", "--devices", "cpu", "cuda:7", "--dir", str(tmp_path)]
  with pytest.raises(SystemExit, match=r"1 of 3 seeds failed: seed 2 \(exit 3"):
    sweep.main(args)
  result = json.loads((tmp_path / sweep.SUMMARY).read_text())
  assert sorted(result["seeds"]) == ["0", "1"]
  assert {result["seeds"][s]["device"] for s in ("0", "1")} == {"cpu", "cuda"}  # one seed a device at a time
  assert result["over_seeds"]["return"] == {"mean": 0.5, "std": math.sqrt(0.5), "min": 0.0, "max": 1.0, "n": 2}
  assert "hits" not in result["over_seeds"]  # no seed has a finite value
  # A re-run whose every seed fails keeps the logs and the summary of the run before.
  monkeypatch.setattr(sweep, "seed_command", lambda *a: [sys.executable, "-c", "print('again'); exit(4)"])
  with pytest.raises(SystemExit, match=r"3 of 3 seeds failed"):
    sweep.main(args)
  assert json.loads((tmp_path / sweep.SUMMARY).read_text()) == result
  assert (tmp_path / "seed0.log").read_text().splitlines() == ["run 0", "again"]


def test_a_seed_on_gpu_i_sees_gpu_i_alone():
  assert sweep.isolate("cuda:3")[0] == "cuda" and sweep.isolate("cuda:3")[1]["CUDA_VISIBLE_DEVICES"] == "3"
  assert sweep.isolate("cpu") == ("cpu", dict(os.environ))


def test_sweep_refuses_bad_arguments(tmp_path, capsys, monkeypatch):
  (tmp_path / "afile").write_text("")
  refused = {
    ("--seeds", "0", "0"): "--seeds must be distinct ints in [0, 2**32), at least one, got [0, 0]",
    ("--seeds", "-1"): "--seeds must be distinct ints in [0, 2**32), at least one, got [-1]",
    ("--seeds", "0", "--per-device", "0"): "--per-device must be an int >= 1, got 0",
    ("--seeds", "0", "--devices", "cpu", "tpu"): "--devices must be cpu, cuda or cuda:<index>, got ['tpu']",
    ("--seeds", "0", "--dir", str(tmp_path / "afile")): "--dir must be a folder",
  }
  for args, message in refused.items():
    with pytest.raises(SystemExit):
      sweep.parse(["train_high", "gpu", *args])
    assert message in capsys.readouterr().err
  with pytest.raises(SystemExit):
    sweep.parse(["train_high", "papr", "--seeds", "0"])
  assert "invalid choice: 'papr'" in capsys.readouterr().err
  monkeypatch.setattr(sweep.torch.cuda, "device_count", lambda: 1)
  with pytest.raises(SystemExit):
    sweep.parse(["train_high", "gpu", "--seeds", "0", "--devices", "cuda:0", "cuda:1"])
  assert "--devices must be on this machine (cpu and 1 CUDA devices), got ['cuda:1']" in capsys.readouterr().err
  with pytest.raises(SystemExit, match=r"error: pretrain_low refuses the flags after -- \(above\): --bogus 1"):
    sweep.main(["pretrain_low", "paper", "--seeds", "0", "--dir", str(tmp_path / "sweep"), "--", "--bogus", "1"])
  assert not (tmp_path / "sweep").exists()  # refused before any seed, or its folder, started
  with pytest.raises(SystemExit, match=r"error: pretrain_low refuses the flags after -- \(above\)"):
    sweep.main(["pretrain_low", "paper", "--seeds", "0", "--", "--sac.batch-size", "0"])
  assert "batch_size must be an int >= 1, got 0" in capsys.readouterr().err  # tyro's report of the config's check


def test_a_signal_is_passed_to_the_running_seeds_and_no_new_seed_starts(tmp_path, monkeypatch, capsys):
  monkeypatch.setattr(sweep, "seed_command", lambda *a: [sys.executable, "-c", stoppable.RUN])
  log = tmp_path / "seed0.log"
  stoppable.signal_when_ready(log)
  started = time.perf_counter()
  with pytest.raises(SystemExit) as stopped:
    sweep.main(["pretrain_low", "paper", "--seeds", "0", "1", "--devices", "cpu", "--dir", str(tmp_path)])
  assert stopped.value.code == 128 + signal.SIGTERM
  said = capsys.readouterr().err
  assert "interrupted: 1 of 2 seeds ran (seed 0 exit 143); the same command with --run.resume" in said
  assert time.perf_counter() - started < 30  # the seed stopped on the signal, not at its end
  assert log.read_text().splitlines() == ["ready True", "stopping"]
  assert not (tmp_path / "seed1.log").exists() and not (tmp_path / sweep.SUMMARY).exists()
