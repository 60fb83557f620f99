"""Each per-world parameter is declared once, in its config's table: the env's arrays, the
config check and set_params' rules all follow it."""

import math
import re

import numpy as np
import pytest
import torch

import wdodge
from wdodge.envs import params as rules

_DTYPES = {"float32": torch.float32, "int32": torch.int32, "bool": torch.bool}


@pytest.fixture(scope="module")
def velocity():
  """The task with every kind of parameter: per ball, pairs, float and int ranges, flags."""
  return wdodge.make("Velocity-v0", num_worlds=3, num_balls=2, ball_speed=(2.0, 7.0), command_period=(5, 9))


def _expected_shape(param, num_worlds: int, config) -> tuple:
  return (num_worlds, *(getattr(config, dim) if isinstance(dim, str) else dim for dim in param.shape))


def test_the_arrays_are_the_tables_names_dtypes_and_shapes(velocity):
  expected = {}
  for param in velocity.config.params:
    for name in param.rules(velocity.config):
      expected[name] = (_DTYPES[param.dtype], _expected_shape(param, 3, velocity.config))
  got = {name: (view.dtype, tuple(view.shape)) for name, view in velocity.params.items()}
  assert got == expected
  assert "ball_speed_spread" in got and "command_period_spread" in got and "healthy_reward" in got


def test_a_range_is_its_lo_and_its_spread_and_the_defaults_fill_the_rest(velocity):
  p = {name: view.cpu().numpy() for name, view in velocity.params.items()}
  np.testing.assert_array_equal(p["ball_speed"], [2.0] * 3)
  np.testing.assert_array_equal(p["ball_speed_spread"], [5.0] * 3)  # 7 - 2
  np.testing.assert_array_equal(p["command_period"], [5] * 3)
  np.testing.assert_array_equal(p["command_period_spread"], [4] * 3)
  np.testing.assert_array_equal(p["respawn_phase"], [[25, 25]] * 3)  # one for every ball: (N, B)
  np.testing.assert_array_equal(p["visibility_radius"], [math.inf] * 3)  # the full observation sees every ball
  np.testing.assert_allclose(p["healthy_z_range"], [velocity.robot.healthy_z_range] * 3, rtol=1e-6)  # None: the robot's
  np.testing.assert_allclose(p["spawn_arc"], [(0.0, 2.0 * math.pi)] * 3, rtol=1e-6)


_BAD = [  # (name, a value both the config and set_params refuse)
  ("ball_speed", -1.0),
  ("ball_speed", float("nan")),
  ("spawn_distance", 0.1),  # inside the ball's radius
  ("aim_noise", 2e4),
  ("ball_gravity", -9.81),
  ("hit_reward", 1e7),
  ("stop_probability", 1.5),
  ("tracking_weight", float("inf")),
  ("command_speed", -0.5),
  ("command_period", 0),
  ("respawn_period", 0),
  ("max_episode_steps", 0),
  ("reset_noise_scale", 11.0),
  ("healthy_min_up", 2.0),
  ("spawn_arc", (1.0, 1.0)),
  ("spawn_height", (0.1, 0.5)),  # starts in the floor
  ("lead_aim", 1),
]


@pytest.mark.parametrize(("name", "value"), _BAD, ids=[f"{n}={v}" for n, v in _BAD])
def test_the_config_and_set_params_refuse_alike(velocity, name, value):
  with pytest.raises(ValueError) as by_config:
    wdodge.VelocityConfig(num_balls=2, **{name: value})
  with pytest.raises(ValueError) as by_set_params:
    velocity.set_params(**{name: value})
  accepted = re.fullmatch(rf"params\['{name}'\] must be (.+), got .+", str(by_set_params.value)).group(1)
  assert str(by_config.value).startswith(f"{name} must be {accepted}")  # the same rule, in the same words


def test_the_relation_between_parameters_is_checked_by_both(velocity):
  with pytest.raises(ValueError, match=r"respawn_phase must be < max_episode_steps .*at step 30 of 20"):
    wdodge.VelocityConfig(max_episode_steps=20, respawn_phase=30)
  with pytest.raises(ValueError, match=r"params\['respawn_phase'\] must be < params\['max_episode_steps'\] .*world 0"):
    velocity.set_params(max_episode_steps=20)


def test_a_field_of_the_wrong_form_is_refused_by_name():
  with pytest.raises(ValueError, match=r"respawn_period must be .*, or a tuple of num_balls \(2\) of them"):
    wdodge.DodgeBallConfig(num_balls=2, respawn_period=(10, 20, 30))
  with pytest.raises(ValueError, match=r"ball_speed must be .*, or a pair \(lo, hi\) of them with lo <= hi"):
    wdodge.DodgeBallConfig(ball_speed=(1.0, 2.0, 3.0))
  with pytest.raises(ValueError, match=r"spawn_height must be a pair"):
    wdodge.DodgeBallConfig(spawn_height=0.5)
  with pytest.raises(ValueError, match=r"command_period must be an int >= 1"):
    wdodge.VelocityConfig(command_period=(2.5, 5))


def test_a_param_seeds_two_arrays_only_when_it_declares_a_spread():
  plain = rules.Param("gain", "float32", (), rules.FINITE)
  ranged = rules.Param("gain", "float32", (), rules.FINITE, spread=rules.NON_NEGATIVE)

  class Config:
    gain = (1.0, 4.0)

  assert ranged.seeds(Config) == {"gain": 1.0, "gain_spread": 3.0}
  assert plain.seeds(Config) == {"gain": (1.0, 4.0)}
  assert set(ranged.rules(Config)) == {"gain", "gain_spread"}
