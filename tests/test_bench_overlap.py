"""bench/overlap_speed.py's CPU smoke run times both modes of a learner, which make the same
updates an epoch (on the CPU the overlapped phases run in order)."""

import pathlib
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import overlap_speed  # noqa: E402


@pytest.mark.parametrize("learner", ["feudal", "flat"])
def test_a_smoke_run_times_both_modes_at_the_sequential_updates_per_epoch(learner):
  config = overlap_speed.BenchConfig(device="cpu", learners=(learner,), num_worlds=4, steps=3, rounds=1,
                                     batch_size=16, buffer_size=4096, learning_starts=0, utd_ratio=0.5,
                                     hidden_sizes=(16,))  # fmt: skip
  off, on = overlap_speed.measure(config, learner)
  assert (off["mode"], on["mode"]) == ("off", "on") and not on["overlapped"]
  assert off["updates_per_epoch"] == on["updates_per_epoch"] == 6  # 4 worlds x 3 steps x 0.5
  assert off["env_sps"] > 0 and on["ups"] > 0 and on["speedup"] == off["wall_s"] / on["wall_s"]
  assert f"| {learner} | 4 | 3 |" in overlap_speed.markdown([off, on])
