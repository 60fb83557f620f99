"""Bad input gets a clear error naming the argument and what is accepted."""

import copy
import dataclasses
import json
import pickle
import warnings

import numpy as np
import pytest
import torch
import warp as wp

import wdodge


@pytest.fixture(scope="module")
def env():
  env = wdodge.make("DodgeBall-v0", num_worlds=2)
  env.reset()
  return env


@pytest.mark.parametrize(
  "action, error, match",
  [
    (torch.zeros(3, 8), ValueError, r"action must have shape \(2, 8\)"),
    (torch.zeros(2, 7), ValueError, r"action must have shape \(2, 8\)"),
    (torch.zeros(16), ValueError, r"action must have shape \(2, 8\)"),
    (torch.zeros(2, 8, dtype=torch.float64), TypeError, r"action must have dtype torch.float32"),
    (torch.zeros(2, 8, dtype=torch.int32), TypeError, r"action must have dtype torch.float32"),
    (torch.zeros(2, 8, device="meta"), ValueError, r"action must be on the env's device cpu"),
    (torch.full((2, 8), float("nan")), ValueError, r"action must be finite.*worlds \[0, 1\]"),
    (torch.tensor([[0.0] * 8, [0.0] * 7 + [float("inf")]]), ValueError, r"action must be finite.*worlds \[1\]"),
    ([[0.0] * 8] * 2, TypeError, r"action must be a torch.Tensor"),
  ],
  ids=["worlds", "actuators", "flat", "float64", "int32", "device", "nan", "inf", "list"],
)
def test_bad_action(env, action, error, match):
  with pytest.raises(error, match=match):
    env.step(action)


def test_good_action_after_bad_ones_still_steps(env):
  obs, *_ = env.step(torch.zeros(2, 8))
  assert torch.isfinite(obs).all()


@pytest.mark.parametrize(
  "kwargs, match",
  [
    ({"num_worlds": 0}, r"num_worlds must be an int >= 1, got 0"),
    ({"num_worlds": 2.5}, r"num_worlds must be an int >= 1"),
    ({"ball_radius": 0.0}, r"ball_radius must be a finite number > 0, got 0.0"),
    ({"ball_radius": -1.0}, r"ball_radius must be a finite number > 0"),
    ({"ball_radius": 1e-9}, r"ball_radius must be a radius >= 0.001 m"),
    ({"ball_speed": 0.0}, r"ball_speed must be a finite number > 0, at most 10000 .*, got 0.0"),
    ({"ball_speed": float("nan")}, r"ball_speed must be a finite number > 0"),
    ({"spawn_distance": -5.0}, r"spawn_distance must be a finite number > ball_radius \(0.15\)"),
    ({"visibility_radius": 0.0}, r"visibility_radius must be a number > 0 \(inf: everywhere\)"),
    ({"spawn_height": (1.0, 0.5)}, r"spawn_height must be a pair \(lo, hi\)"),
    ({"spawn_height": (-1.0, -0.5)}, r"spawn_height must be a pair \(lo, hi\) .*with ball_radius \(0.15\) <= lo"),
    ({"ball_speed": 1e39}, r"ball_speed must be a finite number > 0, at most 10000 in magnitude.*got 1e\+39"),
    (
      {"healthy_z_range": (0.2, 1e39)},
      r"healthy_z_range must be at most 3.403e\+38 in magnitude \(stored as float32\)",
    ),
    ({"ball_speed": True}, r"ball_speed must be a finite number > 0, .*got True"),
    ({"hit_reward": -1e40}, r"hit_reward must be a finite number, at most 1e\+06 in magnitude"),
    ({"respawn_phase": 5000}, r"respawn_phase must be < max_episode_steps for every ball.*at step 5000 of 1000"),
    ({"respawn_period": 0}, r"respawn_period must be an int >= 1"),
    ({"max_episode_steps": 0}, r"max_episode_steps must be an int >= 1"),
    ({"frame_skip": 0}, r"frame_skip must be an int in \[1, 1000\] or None"),
    ({"frame_skip": 2**31 - 1}, r"frame_skip must be an int in \[1, 1000\] or None"),  # not 2**31 physics steps
    ({"cone": "round"}, r"cone must be 'pyramidal', 'elliptic' or None"),
    ({"device": "tpu"}, r"device must be one of \['cpu'.*got 'tpu'"),
    ({"device": "cuda:9"}, r"device must be one of .*got 'cuda:9'"),
  ],
)
def test_bad_config(kwargs, match):
  with pytest.raises(ValueError, match=match):
    wdodge.make("DodgeBall-v0", **kwargs)


@pytest.mark.skipif(any(d.is_cuda for d in wp.get_devices()), reason="a machine without CUDA")
def test_cuda_without_a_driver_is_refused_without_warps_cuda_errors(capfd):
  capfd.readouterr()
  with pytest.raises(ValueError, match=r"device must be one of \['cpu'\], got 'cuda'"):
    wdodge.make("DodgeBall-v0", device="cuda")
  assert "CUDA error" not in capfd.readouterr().err  # the refusal is the one message


def test_the_commands_end_a_refused_device_or_seed_with_its_message(monkeypatch):
  from wdodge import eval as wdodge_eval  # noqa: PLC0415
  from wdodge import rollout  # noqa: PLC0415

  with pytest.raises(SystemExit, match=r"^wdodge.eval: error: device must be one of \['cpu'\], got 'gpu'$"):
    wdodge_eval.main(wdodge_eval.EvalConfig(controllers=("still",), device="gpu"))
  for argv, message in ((["--device", "gpu"], r"device must be one of \['cpu'\], got 'gpu'"),
                        (["--seed", "-1"], r"seed must be an int in \[0, 2\*\*32\), got -1")):  # fmt: skip
    monkeypatch.setattr("sys.argv", ["rollout", "--num-worlds", "1", "--steps", "1", *argv])
    with pytest.raises(SystemExit, match=rf"^wdodge.rollout: error: {message}$"):
      rollout.main()


def test_visibility_radius_without_partial_warns():
  """A radius the full observation ignores is said, not silently dropped; the default and a
  partial config are quiet."""
  for build in (lambda: wdodge.DodgeBallConfig(visibility_radius=2.0),
                lambda: dataclasses.replace(wdodge.DodgeBallConfig(), visibility_radius=2.0),
                lambda: wdodge.make("DodgeBall-v0", visibility_radius=2.0)):  # fmt: skip
    with pytest.warns(UserWarning, match=r"visibility_radius=2.0 has no effect without partial=True") as said:
      build()
    assert [w.filename for w in said] == [__file__]  # the caller's line, not wdodge's or dataclasses'
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    wdodge.DodgeBallConfig(partial=True, visibility_radius=2.0)
    wdodge.DodgeBallConfig()


def test_numpy_scalars_are_taken_as_python_numbers():
  config = wdodge.DodgeBallConfig(
    ball_speed=np.float32(2.5), respawn_period=np.int64(50), spawn_height=(np.float64(0.3), 0.9)
  )
  assert config.ball_speed == 2.5 and type(config.ball_speed) is float
  assert type(config.respawn_period) is int and type(config.spawn_height[0]) is float
  json.dumps(dataclasses.asdict(config))  # a run's config.json holds it
  listed = wdodge.DodgeBallConfig(ball_speed=[2.0, 3.0], spawn_height=[0.3, 0.9])
  assert listed == wdodge.DodgeBallConfig(ball_speed=(2.0, 3.0), spawn_height=(0.3, 0.9)) and hash(listed)


def test_cpu_device_by_torch_name():
  from wdodge.envs.base import resolve_device

  assert resolve_device("cpu:0").alias == resolve_device(torch.device("cpu", 0)).alias == "cpu"


def test_numpy_seed_resets_as_its_int(env):
  first = env.reset(seed=np.int64(3)).clone()
  assert env.seed == 3 and type(env.seed) is int
  torch.testing.assert_close(env.reset(seed=3), first)


def test_unknown_task_and_field():
  tasks = r"\['Direction-v0', 'DodgeBall-v0', 'DodgeBallReact-v0', 'Velocity-v0'\]"
  with pytest.raises(ValueError, match=rf"task must be one of {tasks}"):
    wdodge.make("Dodge-v9")
  with pytest.raises(TypeError, match="ball_colour"):
    wdodge.make("DodgeBall-v0", ball_colour="red")
  with pytest.raises(ValueError, match="goal_period must be an int >= 1"):
    wdodge.make("Direction-v0", goal_period=-1)


def test_step_before_reset():
  env = wdodge.make("Direction-v0", num_worlds=1)
  with pytest.raises(RuntimeError, match=r"call reset\(\) before the first step\(\)"):
    env.step(torch.zeros(1, 8))


def test_an_env_refuses_pickle_and_copy_and_says_what_to_do():
  env = wdodge.make("DodgeBall-v0", 2)
  for duplicate in (pickle.dumps, copy.deepcopy, copy.copy):
    with pytest.raises(TypeError, match=r"a DodgeBallEnv .* cannot be pickled or copied: build another with "
                                        r"wdodge.make\(task, num_worlds, config=env.config\)"):  # fmt: skip
      duplicate(env)
  with pytest.raises(ValueError, match=r"verbose must be True or False, got 'x'"):
    wdodge.make("DodgeBall-v0", verbose="x")
