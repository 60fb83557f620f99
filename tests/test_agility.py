"""bench/agility.py: its metrics on hand-computed velocity traces, and end to end on a committed
low level, a motionless stand-in of it, and a stand-in of the velocity form."""

import json
import math
import pathlib
import sys

import numpy as np
import pytest
import torch

from wdodge.feudal import FrozenLowLevel

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import agility  # noqa: E402

DT = 0.05
ANT_LOW = ROOT / "results/training-healthy/h200/low_policy.pt"


def test_first_held_needs_the_whole_run_inside_the_trace():
  condition = np.array([[0, 1, 0], [1, 1, 0], [0, 1, 0], [1, 1, 0], [1, 1, 1]], bool)  # (T 5, N 3)
  assert agility.first_held(condition, 1).tolist() == [1, 0, 4]
  assert agility.first_held(condition, 2).tolist() == [3, 0, -1]
  assert agility.first_held(condition, 6).tolist() == [-1, -1, -1]


def test_reach_time_of_a_ramp_and_of_a_stride_peak():
  ramp = np.array([0.0, 0.5, 1.0, 1.5, 1.9, 2.0, 2.0])  # 90 % of 2 m/s (1.8) first at step 4
  peak = np.array([0.0, 1.9, 0.5, 1.9, 1.9, 1.9, 1.9])  # one stride's peak at step 1, held from step 3
  still = np.zeros(7)
  speed = np.stack([ramp, peak, still], axis=1)
  np.testing.assert_allclose(agility.reach_time(speed, 2.0, 0.9, 1, DT), [4 * DT, 1 * DT, np.nan])
  np.testing.assert_allclose(agility.reach_time(speed, 2.0, 0.9, 3, DT), [4 * DT, 3 * DT, np.nan])
  per_world = agility.reach_time(speed, np.array([1.0, 3.0, 1.0]), 0.9, 1, DT)  # 0.9, 2.7 and 0.9 m/s
  np.testing.assert_allclose(per_world, [2 * DT, np.nan, np.nan])


def test_a_reset_step_breaks_a_held_speed():
  speed = np.array([[2.0], [np.nan], [2.0], [2.0]])
  np.testing.assert_allclose(agility.reach_time(speed, 2.0, 0.9, 2, DT), [2 * DT])


def test_along_projects_on_the_command_direction():
  velocity = np.array([[[1.0, 1.0], [3.0, -4.0]]])  # (T 1, N 2, 2)
  command = np.array([[0.0, 2.0], [3.0, -4.0]])  # a velocity command's length does not count
  np.testing.assert_allclose(agility.along(velocity, command), [[1.0, 5.0]])


def test_stopping_time_and_distance():
  # World 0 slides 2 then 1 m/s along x, then rests from step 2: 2 steps, (2 + 1) dt m.
  # World 1 goes 1 m/s along y then along x: at rest from step 2, sqrt(2) dt m from its start.
  # World 2 never slows below 0.1 m/s.
  velocity = np.zeros((5, 3, 2))
  velocity[:, 0] = [[2.0, 0.0], [1.0, 0.0], [0.05, 0.0], [0.0, 0.0], [0.0, 0.0]]
  velocity[:2, 1] = [[0.0, 1.0], [1.0, 0.0]]
  velocity[:, 2] = [[0.0, 0.5]] * 5
  seconds, metres = agility.stopping(velocity, 0.1, 2, DT)
  np.testing.assert_allclose(seconds, [2 * DT, 2 * DT, np.nan])
  np.testing.assert_allclose(metres, [3 * DT, math.sqrt(2) * DT, np.nan])
  at_rest = agility.stopping(np.zeros((3, 1, 2)), 0.1, 2, DT)
  assert at_rest[0].tolist() == [0.0] and at_rest[1].tolist() == [0.0]


def test_spread_leaves_the_never_out_of_the_quartiles():
  stats = agility.spread(np.array([1.0, 2.0, 3.0, np.nan]))
  assert stats == {"median": 2.0, "q25": 1.5, "q75": 2.5, "mean": 2.0, "never": 0.25, "n": 4}
  assert math.isnan(agility.spread(np.full(3, np.nan))["median"])


def test_unhealthy_by_up_axis_or_height():
  up = np.array([[1.0, -0.1, 1.0, 1.0]])
  height = np.array([[0.5, 0.5, 0.1, 1.2]])
  assert agility.unhealthy(up, height, 0.0, (0.2, 1.0)).tolist() == [[False, True, True, True]]


def test_rotate_turns_counterclockwise():
  turned = agility.rotate(torch.tensor([[1.0, 0.0], [0.0, 2.0]]), torch.tensor([math.pi / 2, -math.pi / 2]))
  np.testing.assert_allclose(turned.numpy(), [[0.0, 1.0], [2.0, 0.0]], atol=1e-6)


class Still(FrozenLowLevel):
  """A low level that never moves: zero actions, whatever the command."""

  def forward(self, s_o, goal):
    return torch.zeros(len(s_o), self.action_size)


def as_velocity(low: FrozenLowLevel, max_speed: float) -> FrozenLowLevel:
  """``low`` read as a velocity low level of top speed ``max_speed`` (as Velocity-v0's run records it)."""
  low.trained_config = {**low.trained_config, "env": {**low.trained_config["env"], "command_speed": max_speed}}
  return low


def test_command_phases_of_both_forms():
  direction = agility.command_phases(FrozenLowLevel.from_checkpoint(ANT_LOW, "cpu"), 64, seed=3)
  assert list(direction) == ["walk", "turn 90", "turn 180"]
  walk, turned, back = direction.values()
  np.testing.assert_allclose(torch.linalg.norm(walk, dim=1), 1.0, rtol=1e-6)
  np.testing.assert_allclose((walk * turned).sum(1), 0.0, atol=1e-6)
  np.testing.assert_allclose(back, -turned)
  cross = walk[:, 0] * turned[:, 1] - walk[:, 1] * turned[:, 0]
  assert 0 < int((cross > 0).sum()) < 64  # left and right turns both drawn
  velocity = agility.command_phases(as_velocity(FrozenLowLevel.from_checkpoint(ANT_LOW, "cpu"), 1.5), 8, seed=3)
  assert list(velocity) == ["walk", "turn 90", "turn 180", "stop", "start"]
  np.testing.assert_allclose(torch.linalg.norm(velocity["walk"], dim=1), 1.5, rtol=1e-6)
  assert velocity["stop"].abs().max() == 0.0
  np.testing.assert_allclose(velocity["walk"], 1.5 * direction["walk"][:8], rtol=1e-6)  # same draws, same seed


SMALL = {"num_worlds": 2, "phase_steps": 8, "steady_steps": 4, "hold_steps": 2, "impact_steps": 10}


def test_end_to_end_on_the_committed_ant(tmp_path):
  out = tmp_path / "ant.json"
  agility.main(agility.AgilityConfig(low=ANT_LOW, out=out, **SMALL))
  result = json.loads(out.read_text())
  assert result["low"]["sha256"] == agility.low_sha256(ANT_LOW)
  assert (result["low"]["robot"], result["low"]["command_form"], result["dt"]) == ("ant", "direction", 0.05)
  assert result["card"] and result["commit"]
  m = result["measures"]
  stats = {"median", "q25", "q75", "mean", "never", "n"}
  assert set(m["reach_turn_90"]) == stats | {"fallen_at_switch", "steady_speed_after"}
  assert set(m["reach_turn_180"]["steady_speed_after"]) == stats
  assert m["reach_target"]["speed"] == m["top_speed"]["median"]  # one target: the low level's own speed
  assert m["reach_turn_90"]["n"] == 2
  assert m["top_speed"]["median"] > 0.5  # a walking ant, past its start in 8 steps
  for skipped in ("reach_start", "stop_time", "stop_distance"):
    assert m[skipped] == agility.DIRECTION_ONLY
  assert 0 <= m["impacts"]["with_balls"]["fallen_share"] <= 1 and m["impacts"]["with_balls"]["balls"] > 0
  table = out.with_suffix(".md").read_text()
  assert result["commit"] in table and result["low"]["sha256"][:12] in table and "| top speed" in table


def test_a_motionless_low_level_never_reaches_and_rests_at_once():
  config = agility.AgilityConfig(low=ANT_LOW, **SMALL)
  still = agility.measure(config, Still.from_checkpoint(ANT_LOW, "cpu"), log=lambda line: None)["measures"]
  assert still["reach_turn_90"]["never"] == 1.0 and still["reach_turn_180"]["never"] == 1.0
  assert abs(still["top_speed"]["median"]) < 0.3  # no walk: the start's noise and the legs settling
  assert still["reach_target"]["speed"] == config.min_speed
  standing = agility.measure(config, as_velocity(Still.from_checkpoint(ANT_LOW, "cpu"), 1.5), log=lambda line: None)
  m = standing["measures"]
  assert m["reach_start"]["never"] == 1.0 and m["reach_turn_90"]["never"] == 1.0
  assert m["stop_time"]["median"] == 0.0 and m["stop_distance"]["median"] == 0.0
  assert m["reach_target"] == {"speed": 1.5, "is": "the commanded speed"}


@pytest.mark.parametrize(
  ("field", "value", "message"),
  [
    ("num_worlds", 0, "num_worlds must be an int >= 1"),
    ("reach_fraction", 1.5, r"reach_fraction must be a number in \(0, 1\]"),
    ("steady_steps", 100, r"steady_steps must be at most phase_steps \(60\)"),
    ("rest_speed", -1.0, "rest_speed must be a finite number > 0"),
    ("impact_task", "Direction-v0", "impact_task must be a ball task"),
    ("impact_steps", 5000, r"impact_steps must be an int in \[1, 999\]"),
    ("out", pathlib.Path("agility.md"), "out must be None or a path to a .json file"),
    ("low", pathlib.Path("nope.pt"), "low must be an existing policy.pt file"),
  ],
)
def test_bad_config_is_refused(field, value, message):
  fields = {"low": ANT_LOW, field: value}
  with pytest.raises(ValueError, match=message):
    agility.AgilityConfig(**fields)
