"""Faults the env must flag, count and survive: overflows, non-finite actions and
parameters, bad states and configs. Each case was once silent."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import torch

import wdodge
from wdodge.envs.base import FAULTS

_N = 3


def _env(task="DodgeBall-v0", **config):
  env = wdodge.make(task, num_worlds=_N, seed=0, **config)
  env.reset()
  return env


def _bury(env, worlds):
  """Sinks the torso of ``worlds`` into the floor and parks the ball on it: every ant geom
  and the ball touch the floor and each other, the most contacts the model can make."""
  qpos = env.state["qpos"]
  qpos[worlds, 2] = -0.3
  if env.obs_size == 33:
    qpos[worlds, 15:18] = qpos[worlds, 0:3]


@pytest.fixture(scope="module")
def dodge():
  return _env()


# ---- overflow ----------------------------------------------------------------------------


def test_default_sizes_hold_a_buried_ant():
  """The default nconmax and njmax are the model's worst case: burying every ant under its
  ball overflows nothing, and the contacts seen stay within the bound."""
  env = _env(frame_skip=1)  # one substep: the contacts read after the step are the burst's
  assert env.nconmax >= 39 and env.njmax >= 4 * 39
  _bury(env, slice(None))
  _, _, _, _, info = env.step(torch.zeros(_N, 8))
  assert not info["overflow"].any()
  # Far past the 16 contacts and 64 rows a world had before sizes came from the model.
  assert int(env.data.nacon.numpy()[0]) > 16 * _N and (env.data.nefc.numpy() > 64).all()


def test_shared_contact_overflow_flags_every_world():
  """A shared-buffer overflow may drop any world's contacts: all worlds are reset and flagged."""
  env = _env(nconmax=2)
  _bury(env, [0])
  _, reward, _, truncated, info = env.step(torch.zeros(_N, 8))
  assert info["overflow"].all() and info["bad_reset"].all() and truncated.all() and (reward == 0).all()
  assert not info["nan_physics"].any() and env.faults()["overflow"] == _N


def test_constraint_overflow_flags_only_its_world():
  """Constraint rows are per world: only the world past njmax is flagged."""
  env = _env(njmax=8)
  env.state["qpos"][1:, 2] = 3.0  # worlds 1 and 2 drop from 3 m: no contact for the first steps
  _bury(env, [0])
  _, _, _, _, info = env.step(torch.zeros(_N, 8))
  assert info["overflow"].tolist() == [True, False, False]
  assert env.faults() == {**dict.fromkeys(FAULTS, 0), "overflow": 1}


def test_overflow_in_an_early_substep_is_caught():
  """A contact burst in the first substep, gone by the last, still flags the world: the
  torso is thrown up out of the floor at 40 m/s and clears it within one substep."""
  env = _env(njmax=8, frame_skip=5)
  env.state["qpos"][1:, 2] = 3.0
  _bury(env, [0])
  env.state["qvel"][0, 2] = 40.0
  _, _, _, _, info = env.step(torch.zeros(_N, 8))
  assert int(env.data.nefc.numpy()[0]) <= 8  # the last substep alone would pass
  assert info["overflow"][0]


# ---- non-finite actions ------------------------------------------------------------------


def test_nan_action_unchecked_is_flagged_and_isolated():
  """With check_actions=False a NaN action is caught in the graph: that world is reset as
  bad with zero reward, and the other worlds step as if it were not there."""
  env, ref = _env(check_actions=False), _env(check_actions=False)
  action = torch.rand(_N, 8, generator=torch.Generator().manual_seed(0)) * 2 - 1
  for _ in range(3):
    env.step(action)
    ref.step(action)
  bad_action = action.clone()
  bad_action[1, 4] = float("nan")
  obs, reward, terminated, truncated, info = env.step(bad_action)
  ref_obs, *_ = ref.step(action)
  assert info["bad_action"].tolist() == [False, True, False] and info["bad_reset"].tolist() == [False, True, False]
  assert truncated[1] and not terminated[1] and reward[1] == 0.0
  np.testing.assert_array_equal(obs[[0, 2]], ref_obs[[0, 2]])
  assert env.faults() == {**dict.fromkeys(FAULTS, 0), "bad_action": 1}
  assert int(env.counters["bad_resets"][0]) == 1 and all(v.shape[0] == _N for v in info.values())


def test_action_that_requires_grad_leaves_no_graph_in_the_env(dodge):
  weight = torch.ones(8, requires_grad=True)
  dodge.step(torch.zeros(_N, 8) * weight)
  assert not dodge._action_t.requires_grad and dodge._action_t.grad_fn is None


# ---- parameters --------------------------------------------------------------------------


@pytest.mark.parametrize(
  "name, value, match",
  [
    ("respawn_period", 0, r"params\['respawn_period'\] must be an int >= 1 and <= 2147483647, got 0"),
    ("respawn_period", 2**40, r"must be an int >= 1 and <= 2147483647, got 1099511627776"),
    ("respawn_period", 2.5, r"must be an int >= 1.*got 2.5 \(dtype torch.float64\)"),
    ("max_episode_steps", 0, r"params\['max_episode_steps'\] must be an int >= 1"),
    (
      "hit_reward",
      float("nan"),
      r"params\['hit_reward'\] must be a finite number, at most 1e\+06 in magnitude, got nan",
    ),
    ("hit_reward", float("inf"), r"must be a finite number, at most 1e\+06 in magnitude, got inf"),
    ("visibility_radius", float("nan"), r"params\['visibility_radius'\] must be a number > 0 \(inf: everywhere\)"),
    ("visibility_radius", -1.0, r"must be a number > 0"),
    ("spawn_distance", 0.1, r"params\['spawn_distance'\] must be a finite number > ball_radius \(0.15\)"),
    ("spawn_height", (1.0, 0.5), r"params\['spawn_height'\] must be a pair \(lo, hi\)"),
    (
      "spawn_height",
      (0.1, 0.5),
      r"with ball_radius \(0.15\) <= lo <= hi, at most 10000 in magnitude, got \[0.1, 0.5\]",
    ),
    ("ball_speed", 1e39, r"ball_speed'\] must be a finite number > 0, at most 10000 in magnitude, got 1e\+39"),
    ("hit_reward", torch.tensor(-1e39, dtype=torch.float64), r"at most 1e\+06 in magnitude"),
    ("healthy_z_range", (0.2, 1e39), r"at most 3.403e\+38 in magnitude \(stored as float32\)"),
    ("healthy_min_up", 2.0, r"params\['healthy_min_up'\] must be a finite number in \[-1.0, 1.0\]"),
    # Finite float32 values whose squares or sums are not: a shot from 1e30 m gave inf obs.
    ("spawn_distance", 1e30, r"params\['spawn_distance'\] must be .*, at most 10000 in magnitude, got 1e\+30"),
    ("spawn_height", (0.3, 1e30), r"params\['spawn_height'\] must be .*, at most 10000 in magnitude"),
    ("ball_speed", 2e4, r"params\['ball_speed'\] must be a finite number > 0, at most 10000 in magnitude"),
    ("hit_reward", -3e38, r"params\['hit_reward'\] must be a finite number, at most 1e\+06 in magnitude"),
    ("ball_gravity", -1.0, r"params\['ball_gravity'\] must be a finite number >= 0"),
    ("terminate_when_unhealthy", 1, r"must be True or False, got 1 \(dtype torch.int64\)"),
    # True is no reward weight or speed: make refuses it, set_params too.
    ("hit_reward", True, r"params\['hit_reward'\] must be a finite number, .*got True \(dtype torch.bool\)"),
    ("ball_speed", torch.tensor([True, False, True]), r"params\['ball_speed'\] must be .*got dtype torch.bool"),
    ("spawn_height", (True, True), r"params\['spawn_height'\] must be a pair"),
    ("ball_speed", torch.ones(5), r"must be a scalar or broadcast to shape \(3,\), got \(5,\)"),
    ("ball_colour", 1.0, r"set_params: name must be one of \["),
    (
      "respawn_phase",
      1000,
      r"params\['respawn_phase'\] must be < params\['max_episode_steps'\] for every ball: a "
      r"later first shot never comes; world 0 would shoot first at step 1000 of 1000",
    ),
  ],
)
def test_set_params_refuses_bad_values_and_writes_nothing(dodge, name, value, match):
  before = {k: v.clone() for k, v in dodge.params.items()}
  with pytest.raises(ValueError, match=match):
    dodge.set_params(reset_noise_scale=0.2, **{name: value})  # a good value first: all or nothing
  for key, view in dodge.params.items():
    np.testing.assert_array_equal(view, before[key], err_msg=key)


def test_set_params_refuses_a_start_noise_past_its_bound(dodge):
  with pytest.raises(ValueError, match=r"params\['reset_noise_scale'\] must be a finite number in \[0.0, 10.0\]"):
    dodge.set_params(reset_noise_scale=50.0)  # 1e12 made every world NaN at its reset


def test_first_shots_and_episode_lengths_are_checked_together(dodge):
  dodge.set_params([1], respawn_phase=600)
  with pytest.raises(ValueError, match=r"world 1 would shoot first at step 600 of 500"):
    dodge.set_params(max_episode_steps=500)
  assert dodge.max_episode_steps == 1000
  dodge.set_params([0, 2], max_episode_steps=500)  # their first shot, at 0, comes
  dodge.set_params([1], max_episode_steps=1200)
  assert dodge.params["max_episode_steps"].tolist() == [500, 1200, 500] and dodge.max_episode_steps == 1200
  dodge.set_params(respawn_phase=0, max_episode_steps=1000)


def test_set_params_writes_selected_worlds(dodge):
  dodge.set_params(torch.tensor([True, False, True]), ball_speed=torch.tensor([3.0, 4.0]), respawn_period=50)
  assert dodge.params["ball_speed"].tolist()[0::2] == [3.0, 4.0]
  assert dodge.params["respawn_period"].tolist() == [[50], [100], [50]]  # (N, B): one period per ball
  dodge.set_params(ball_speed=2.0, respawn_period=100)


@pytest.mark.parametrize(
  "worlds", [torch.tensor([0, 3]), [-1], torch.tensor([True, False]), [0.5], torch.zeros(2, 2), torch.tensor([0, 0])]
)
def test_set_params_names_the_worlds_it_accepts(dodge, worlds):
  accepted = r"worlds must be distinct world indices in \[0, 3\), a bool mask of shape \(3,\) or a slice"
  with pytest.raises(ValueError, match=accepted):
    dodge.set_params(worlds, ball_speed=3.0)
  assert dodge.params["ball_speed"].tolist() == [2.0] * 3
  dodge.set_params([1], ball_speed=3.0)  # a list of ints, as a tensor would
  assert dodge.params["ball_speed"].tolist() == [2.0, 3.0, 2.0]
  dodge.set_params(slice(1, 3), ball_speed=2.0)
  assert dodge.params["ball_speed"].tolist() == [2.0] * 3


def test_raw_period_of_zero_does_not_crash():
  env = _env()
  env.params["respawn_period"][:] = 0
  for _ in range(2):
    obs, *_ = env.step(torch.zeros(_N, 8))
  assert torch.isfinite(obs).all()


def test_raw_nan_weight_gives_a_flagged_world_not_a_nan_return():
  env = _env("Direction-v0")
  env.params["progress_weight"][1] = float("nan")
  _, reward, _, truncated, info = env.step(torch.zeros(_N, 8))
  assert torch.isfinite(reward).all() and reward[1] == 0.0 and truncated[1]
  assert info["nan_physics"].tolist() == [False, True, False]


# ---- config ------------------------------------------------------------------------------


@pytest.mark.parametrize(
  "kwargs, match",
  [
    ({"max_episode_steps": 2**31}, r"max_episode_steps must be an int >= 1 and <= 2147483647, got 2147483648"),
    ({"respawn_period": 2**40}, r"respawn_period must be an int >= 1 and <= 2147483647"),
    ({"num_worlds": True}, r"num_worlds must be an int >= 1, got True"),
    ({"seed": True}, r"seed must be an int in \[0, 2\*\*32\), got True"),
    ({"seed": 2**32}, r"seed must be an int in \[0, 2\*\*32\)"),
    ({"seed": -1}, r"seed must be an int in \[0, 2\*\*32\)"),
    ({"partial": "no"}, r"partial must be True or False, got 'no'"),
    ({"graph": 1}, r"graph must be True or False, got 1"),
    ({"spawn_height": (0.3, float("inf"))}, r"spawn_height must be a pair \(lo, hi\) of finite numbers"),
    ({"spawn_distance": 0.1}, r"spawn_distance must be a finite number > ball_radius \(0.15\)"),
    ({"nconmax": 0}, r"nconmax must be an int in \[1, 1,048,576\] or None"),
    ({"njmax": 2**31 - 1}, r"njmax must be an int in \[1, 1,048,576\] or None"),  # before an 8 GiB allocation
    ({"num_worlds": 10**8}, r"num_worlds must be at most [\d,]+ on cpu \(\d+ KiB of physics data a world"),
  ],
)
def test_bad_config_is_refused(kwargs, match):
  with pytest.raises(ValueError, match=match):
    wdodge.make("DodgeBall-v0", **kwargs)


def test_seeds_past_2_to_the_31_are_their_own_streams():
  first = wdodge.make("Direction-v0", num_worlds=2, seed=5).reset().clone()
  assert not torch.equal(first, wdodge.make("Direction-v0", num_worlds=2, seed=5 + 2**31).reset())


# ---- set_state ---------------------------------------------------------------------------


def _corrupt(state, name, value):
  return {**state, name: value}


def test_set_state_checks_everything_before_writing(dodge):
  dodge.step(torch.zeros(_N, 8))
  saved = dodge.get_state()
  dodge.step(torch.ones(_N, 8) * 0.5)
  current = dodge.get_state()
  nan_qpos = saved["qpos"].clone()
  nan_qpos[0, 3] = float("nan")  # a NaN quaternion: refused, not renormalised
  bad = [
    (_corrupt(saved, "obs", saved["obs"][0]), r"state\['obs'\] must be a torch.float32 tensor of shape \(3, 33\)"),
    (_corrupt(saved, "qvel", saved["qvel"].double()), r"state\['qvel'\] must be a torch.float32 tensor"),
    (_corrupt(saved, "qpos", nan_qpos), r"state\['qpos'\] must be finite"),
    (_corrupt(saved, "ball_speed", saved["ball_speed"] * 0), r"state\['ball_speed'\] must be a finite number > 0"),
    (_corrupt(saved, "identity", None), r"state must come from an env of the same task, size and config"),
    (_corrupt(saved, "ball_sped", saved["ball_speed"]), r"must hold only the fields .*; got unknown \['ball_sped"),
  ]
  for state, match in bad:
    # The bad field comes last: every field before it would have been written by a naive copy.
    last = ("obs", "qvel", "qpos", "ball_speed", "identity", "ball_sped")
    ordered = {k: state[k] for k in sorted(state, key=lambda k: k in last)}
    with pytest.raises(ValueError, match=match):
      dodge.set_state(ordered)
    after = dodge.get_state()
    for key, value in current.items():
      if isinstance(value, torch.Tensor):
        np.testing.assert_array_equal(after[key], value, err_msg=key)


def test_state_of_another_config_is_refused():
  full = _env()
  partial = _env(partial=True)
  with pytest.raises(ValueError, match=r"partial: False in the state, True here"):
    partial.set_state(full.get_state())
  with pytest.raises(ValueError, match=r"task: 'Direction-v0' in the state, 'DodgeBall-v0' here"):
    full.set_state(_env("Direction-v0").get_state())


def test_state_survives_a_change_of_runtime_fields_and_params():
  """Params travel in the state, and check_actions or graph change nothing it means."""
  saved = _env(hit_reward=-1.0).get_state()
  other = _env(check_actions=False, graph=False)
  other.set_state(saved)
  assert other.params["hit_reward"].tolist() == [-1.0] * _N


# ---- quiet by default --------------------------------------------------------------------


def _build_output(verbose: bool) -> str:
  """What a fresh process prints while it builds an env (modules load once per process)."""
  code = f"import wdodge; wdodge.make('Direction-v0', num_worlds=1, verbose={verbose})"
  return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300).stdout


def test_env_build_is_quiet_unless_verbose():
  quiet, loud = _build_output(False), _build_output(True)
  assert "Module" not in quiet and "Warp 1.19" not in quiet, quiet
  assert "Module wdodge.kernels" in loud


def test_config_fields_are_documented_types():
  """nconmax and njmax default to the model's bound: None, not a guess."""
  fields = {f.name: f for f in dataclasses.fields(wdodge.DodgeBallConfig)}
  assert fields["nconmax"].default is None and fields["njmax"].default is None


def test_a_state_without_identity_restores_with_a_warning(dodge):
  """States written before they carried an identity (older checkpoints) still restore,
  checked field by field, and say that their task and config could not be checked."""
  saved = dodge.get_state()
  legacy = {k: v for k, v in saved.items() if k != "identity"}
  with pytest.warns(UserWarning, match="has no identity"):
    obs = dodge.set_state(legacy)
  np.testing.assert_array_equal(obs, saved["obs"])
