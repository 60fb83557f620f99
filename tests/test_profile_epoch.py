"""bench/profile_epoch.py: the phase accounting by hand, and one tiny CPU profile's row."""

import itertools
import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import profile_epoch  # noqa: E402

LOW = pathlib.Path(__file__).resolve().parents[1] / "results/training-healthy/h200/low_policy.pt"


def test_leaves_split_each_parent_into_its_children_and_a_remainder():
  totals = {"epoch": 10.0, "collect": 6.0, "update": 3.0, "env_step": 2.5, "act": 1.0, "replay_write": 0.5}
  got = profile_epoch.leaves(totals)
  assert got == pytest.approx({"env_step": 2.5, "act": 1.0, "replay_write": 0.5, "bookkeeping": 2.0, "update": 3.0,
                               "loop": 1.0})  # fmt: skip
  assert sum(got.values()) == pytest.approx(totals["epoch"])


def test_shares_sum_to_one():
  got = profile_epoch.shares({"a": 1.0, "b": 3.0, "c": 4.0})
  assert got == pytest.approx({"a": 0.125, "b": 0.375, "c": 0.5})
  assert sum(got.values()) == pytest.approx(1.0)


def test_a_fake_clock_gives_the_hand_computed_phase_times():
  ticks = itertools.count()  # each read of the clock is one second later
  calls = iter(range(100))
  recorder = profile_epoch.PhaseRecorder(clock=lambda: float(next(ticks)), probes={"ops": lambda: next(calls)})
  slot = profile_epoch.Slot()
  slot.recorder = recorder
  step = slot.wrap("env_step", lambda: None)
  with recorder.phase("epoch"):  # clock 0, probe 0
    with recorder.phase("collect"):  # clock 1, probe 1
      step()  # clock 2 -> 3 (1 s), probe 2 -> 3 (1)
      step()  # clock 4 -> 5 (1 s), probe 4 -> 5 (1)
    # collect: clock 6 (5 s), probe 6 (5)
    with recorder.phase("update"):  # clock 7 -> 8 (1 s), probe 7 -> 8
      pass
  # epoch: clock 9 (9 s), probe 9
  assert dict(recorder.wall) == {"env_step": 2.0, "collect": 5.0, "update": 1.0, "epoch": 9.0}
  assert profile_epoch.leaves(recorder.wall) == {"env_step": 2.0, "bookkeeping": 3.0, "update": 1.0, "loop": 3.0}
  assert dict(recorder.calls) == {"env_step": 2, "collect": 1, "update": 1, "epoch": 1}
  assert dict(recorder.counts["ops"]) == {"env_step": 2, "collect": 5, "update": 1, "epoch": 9}
  assert recorder.device_s() is None  # no CUDA events off CUDA


def test_bad_sizes_are_refused_by_name():
  with pytest.raises(ValueError, match="steps must be an int >= 1 or None, got 0"):
    profile_epoch.ProfileConfig(steps=0)
  with pytest.raises(ValueError, match="count_steps must be an int >= 1"):
    profile_epoch.ProfileConfig(count_steps=0)


def test_a_tiny_cpu_profile_fills_its_row(tmp_path):
  config = profile_epoch.ProfileConfig(scripts=("train_high",), preset="paper", device="cpu", num_worlds=2, steps=3,
                                       warmup_steps=2, count_steps=5, buffer_size=1000, low_checkpoint=str(LOW),
                                       out_dir=tmp_path)  # fmt: skip
  (row,) = profile_epoch.main(config)
  assert (row["script"], row["task"], row["num_worlds"], row["steps"]) == ("train_high", "DodgeBall-v0", 2, 3)
  phases = row["phases"]
  assert set(phases) == {"env_step", "high_act", "low_act", "replay_write", "obs_norm", "episode_stats",
                         "bookkeeping", "update", "loop"}  # fmt: skip
  assert sum(p["share"] for p in phases.values()) == pytest.approx(1.0)
  assert sum(p["wall_ms_per_step"] for p in phases.values()) * 3 / 1e3 == pytest.approx(row["epoch_wall_s"])
  # The paper preset: 0.1 update per env sample, 2 worlds: the 10th sample past warm-up's 4 owes
  # the timed pass's one update, the 20th the counting pass's.
  assert row["updates"] == 1 and row["updates_per_step"] == pytest.approx(1 / 3)
  assert row["torch_ops_per_update"] > 100  # an eager update: the networks' forward, backward and Adam
  assert row["warp_launches_per_step"]["env_step"] > 100  # the physics' kernels, replayed eagerly
  assert row["warp_launches_per_step"]["high_act"] == 0 and row["torch_ops_per_step"]["low_act"] > 0
  assert row["env_graph_launches_per_step"] == 1
  assert row["host_syncs"] is None and row["python_ms_per_step"] is None and "not separable" in row["python_note"]
  assert all(p["device_ms_per_step"] is None for p in phases.values())
  assert (tmp_path / "results.jsonl").read_text().count("\n") == 1
  assert "| high_act |" in (tmp_path / "profile.md").read_text()
