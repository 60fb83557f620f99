"""The benches' shared timer (bench_env._timed) in both its forms, and collect_speed's rows from it,
on a clock that moves only when read or stepped (not speed)."""

import pathlib
import sys
import types

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import bench_env  # noqa: E402
import collect_speed as cs  # noqa: E402


class Clock:
  """perf_counter of a clock that a step moves by ``tick`` seconds and a read by ``per_read``."""

  def __init__(self, tick: float = 0.0, per_read: float = 0.0):
    self.now, self.tick, self.per_read, self.steps = 0.0, tick, per_read, 0

  def perf_counter(self) -> float:
    self.now += self.per_read
    return self.now

  def step(self) -> None:
    self.steps += 1
    self.now += self.tick


@pytest.fixture
def clock(monkeypatch) -> Clock:
  clock = Clock()
  monkeypatch.setattr(bench_env, "time", types.SimpleNamespace(perf_counter=clock.perf_counter))
  return clock


def test_a_fixed_count_is_timed_as_given_and_nothing_more(clock):
  clock.tick = 0.25
  assert bench_env._timed(clock.step, "cpu", calls=4) == pytest.approx(4.0)  # 4 calls in 1 s
  assert clock.steps == 4  # no warm-up or probe: the caller's


def test_a_target_of_seconds_is_filled_after_a_warm_up_and_a_probe(clock):
  clock.tick = 0.01
  assert bench_env._timed(clock.step, "cpu", seconds=0.1) == pytest.approx(100.0)
  assert clock.steps == 1 + 1 + 10  # the warm-up, the probe (0.01 s), then 0.1 s of 0.01 s calls


def test_collect_speed_rows_are_seconds_per_step_over_its_steps(clock):
  clock.per_read = 1.0  # every timed loop spans 1 s between its two reads, whatever the step does
  config = cs.BenchConfig(device="cpu", num_worlds=(2,), learners=("flat",), steps=5, rounds=1, warmup=1,
                          hidden_sizes=(8,))  # fmt: skip
  rows = cs.measure(config, "flat", 2)
  assert [row["loop"] for row in rows] == ["env", "eager"]  # no captured loop on the CPU
  for row in rows:
    assert row["ms_per_step"] == pytest.approx(1e3 / 5) and row["env_steps_per_s"] == pytest.approx(2 * 5)
    assert row["over_env_ms"] == pytest.approx(0.0) and row["steps"] == 5
