"""Velocity-v0 (the agile low level's task) through the env on Warp's CPU device, and the
velocity subgoal over a low level pretrained on it."""

import pathlib

import numpy as np
import pytest
import torch
from references import up_z

import wdodge
from wdodge.feudal import FeudalPolicy, FrozenLowLevel, check_subgoal_form, velocity_subgoal
from wdodge.sac.policy import FrozenPolicy

ROOT = pathlib.Path(__file__).resolve().parents[1]
AGILE_LOW = ROOT / "results/agile/h200/low/agile_ant_policy.pt"
AGILE_HIGH = ROOT / "results/agile/h200/react/react_ant_policy.pt"  # feudal.subgoal velocity
DIRECTION_LOW = ROOT / "results/training-healthy/h200/low_policy.pt"
STATE = 27  # the ant's s_o


@pytest.fixture(scope="module")
def env():
  # Short holds and many stops, so that 40 steps see switches and standing commands; balls hit
  # and push the ant (hit_reward 0), which the reward must not see.
  return wdodge.make("Velocity-v0", num_worlds=4, seed=3, command_period=(2, 6), stop_probability=0.3,
                     terminate_when_unhealthy=False, ctrl_cost_weight=0.1)  # fmt: skip


def test_reward_tracks_the_command_and_commands_switch_within_their_hold(env):
  obs = env.reset(seed=3)
  generator = torch.Generator().manual_seed(0)
  command, due, stops, switches = obs[:, STATE:].clone(), env.get_state()["next_command"], 0, 0
  for step in range(1, 41):
    xy = env.state["qpos"][:, :2].clone()
    action = torch.rand(4, 8, generator=generator) * 2 - 1
    obs, reward, terminated, truncated, info = env.step(action)
    qpos = env.state["qpos"]
    velocity = (qpos[:, :2] - xy) / 0.05
    healthy = (qpos[:, 2] >= 0.2) & (qpos[:, 2] <= 1.0) & (up_z(qpos[:, 3:7].double()) >= 0.0)
    tracking = command.norm(dim=1) - (velocity - command).norm(dim=1)
    expected = tracking + healthy - 0.1 * (action**2).sum(dim=1)
    np.testing.assert_allclose(reward, expected, rtol=1e-4, atol=1e-3, err_msg=f"step {step}")
    np.testing.assert_array_equal(obs[:, STATE:], info["goal"])
    # A new command (a stop may follow a stop) sets the step of the next: its hold is in [2, 6].
    next_due = env.get_state()["next_command"]
    drawn = next_due != due
    assert not ((obs[:, STATE:] != command).any(dim=1) & ~drawn).any(), f"a command changed undrawn at step {step}"
    hold = (next_due - due)[drawn]
    assert ((hold >= 2) & (hold <= 6)).all(), f"a hold outside [2, 6] at step {step}: {hold}"
    speed = obs[:, STATE:].norm(dim=1)
    assert ((speed == 0) | ((speed > 0) & (speed <= 3.0 + 1e-5))).all()
    stops += int((speed == 0).sum())
    switches += int(drawn.sum())
    command, due = obs[:, STATE:].clone(), next_due
  assert switches >= 20 and stops > 0, (switches, stops)
  assert info["balls_spawned"].sum() > 0, "the balls must be shot at the walker"


def test_state_round_trip_replays_the_commands_and_balls(env):
  env.reset(seed=5)
  for _ in range(7):
    env.step(torch.zeros(4, 8))
  state = env.get_state()
  assert {"goal", "next_command"} <= set(state)
  actions = [torch.rand(4, 8, generator=torch.Generator().manual_seed(i)) * 2 - 1 for i in range(30)]
  first = [[x.clone() for x in env.step(a)[:2]] for a in actions]  # step's outputs are reused buffers
  env.set_state(state)
  again = [[x.clone() for x in env.step(a)[:2]] for a in actions]
  for (obs, reward), (obs2, reward2) in zip(first, again):
    torch.testing.assert_close(obs2, obs, rtol=0, atol=0)
    torch.testing.assert_close(reward2, reward, rtol=0, atol=0)


def test_set_params_stops_every_command(env):
  env.reset(seed=7)
  env.set_params(stop_probability=1.0, command_period=1, command_period_spread=0)
  try:
    for _ in range(10):  # the commands drawn before hold for up to 6 steps
      obs = env.step(torch.zeros(4, 8))[0]
    assert (obs[:, STATE:] == 0).all()
  finally:
    env.set_params(stop_probability=0.3, command_period=2, command_period_spread=4)
  with pytest.raises(ValueError, match=r"stop_probability"):
    env.set_params(stop_probability=1.5)


@pytest.mark.parametrize(
  ("field", "value", "message"),
  [
    ("partial", True, r"partial must be False on Velocity-v0"),
    ("command_period", (0, 5), r"command_period must be an int >= 1 and <= 2147483647, or a pair"),
    ("command_period", (6, 5), r"with lo <= hi"),
    ("command_speed", -1.0, r"command_speed must be a finite number >= 0"),
    ("stop_probability", 1.5, r"stop_probability must be a finite number in \[0.0, 1.0\]"),
  ],
)
def test_bad_config_is_refused_by_name(field, value, message):
  with pytest.raises(ValueError, match=message):
    wdodge.VelocityConfig(**{field: value})


def test_velocity_subgoal_clips_the_length_to_the_top_speed():
  action = torch.tensor([[0.3, 0.4], [1.0, 1.0], [0.0, 0.0], [-1.0, 0.0]])
  command = velocity_subgoal(action, 3.0)
  expected = torch.tensor([[0.9, 1.2], [3.0 / 2**0.5, 3.0 / 2**0.5], [0.0, 0.0], [-3.0, 0.0]])
  torch.testing.assert_close(command, expected)


def test_a_low_level_of_velocity_tells_its_form_and_refuses_a_direction_high_level():
  agile, walker = FrozenLowLevel.from_checkpoint(AGILE_LOW, "cpu"), FrozenLowLevel.from_checkpoint(DIRECTION_LOW, "cpu")
  assert (agile.command_form, agile.task, agile.max_speed) == ("velocity", "Velocity-v0", 3.0)
  assert (walker.command_form, walker.max_speed) == ("direction", None)
  torch.testing.assert_close(agile.walk_command(torch.tensor([[0.0, 1.0]])), torch.tensor([[0.0, 3.0]]))
  assert walker.stop_command(2) is None and (agile.stop_command(2) == 0).all()
  check_subgoal_form("velocity", agile)
  with pytest.raises(ValueError, match=r"subgoal 'vector' commands a direction; low.pt takes a velocity command "
                     r"\(pretrained on Velocity-v0\): use subgoal 'velocity'"):  # fmt: skip
    check_subgoal_form("vector", agile, "low.pt")
  with pytest.raises(ValueError, match=r"subgoal 'velocity' commands a velocity; the low level takes a direction"):
    check_subgoal_form("velocity", walker)
  high = FrozenPolicy.from_checkpoint(AGILE_HIGH, "cpu")
  policy = FeudalPolicy(high, agile, k=5)  # the form its run recorded
  assert policy.form == "velocity"
  with pytest.raises(ValueError, match=r"commands a velocity; the low level takes a direction"):
    FeudalPolicy(high, walker, k=5)
