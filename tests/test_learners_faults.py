"""A bad world through every learner (``pytest -m learners``): a NaN action in world 1 (the
env made with check_actions=False) resets it as bad; each library must find the fault flags
where it looks, and its default algorithm must not bootstrap from that world's zero obs."""

import numpy as np
import pytest
import torch

from wdodge.learners import FAULT_FLAGS

pytestmark = [pytest.mark.learners, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

NUM_ENVS = 2
FLAGS = {flag: flag in ("bad_reset", "bad_action") for flag in FAULT_FLAGS}  # world 1's: a non-finite action alone


def nan_in_world_1() -> torch.Tensor:
  action = torch.zeros(NUM_ENVS, 8)
  action[1, 0] = float("nan")
  return action


def test_sb3_infos_flag_the_world_and_its_buffer_bootstraps_none():
  from stable_baselines3.common.buffers import ReplayBuffer

  from wdodge.learners.sb3 import SB3VecEnv

  env = SB3VecEnv("DodgeBall-v0", num_envs=NUM_ENVS, check_actions=False)
  obs = env.reset()
  action = nan_in_world_1().numpy()
  next_obs, reward, dones, infos = env.step(action)
  assert dones.tolist() == [False, True] and infos[0] == {}
  assert {flag: infos[1][flag] for flag in FAULT_FLAGS} == FLAGS
  assert not infos[1]["TimeLimit.truncated"]  # an end, not a time-out: nothing to bootstrap from
  buffer = ReplayBuffer(4, env.observation_space, env.action_space, n_envs=NUM_ENVS)
  buffer.add(obs, next_obs, action, reward, dones, infos)
  assert buffer.dones[0].tolist() == [0.0, 1.0] and buffer.timeouts[0].tolist() == [0.0, 0.0]


def test_rsl_rl_extras_flag_the_world_and_ppo_bootstraps_none(tmp_path):
  from rsl_rl.runners import OnPolicyRunner
  from rsl_rl.utils import utils
  from test_learners import rsl_rl_cfg

  from wdodge.learners.rsl_rl import RslRlVecEnv

  env = RslRlVecEnv("DodgeBall-v0", num_envs=NUM_ENVS, check_actions=False)
  runner = OnPolicyRunner(env, rsl_rl_cfg(), log_dir=str(tmp_path), device="cpu")
  obs = env.get_observations()
  with torch.inference_mode():
    runner.alg.act(obs)
    obs, reward, dones, extras = env.step(nan_in_world_1())
    if hasattr(utils, "find_nonfinite"):  # rsl-rl-lib 6's NaN check of each step (final_obs too) passes
      assert not any(utils.find_nonfinite(obs, reward, dones, extras).values())
    runner.alg.process_env_step(obs, reward, dones, extras)
  assert {flag: bool(extras[flag][1]) for flag in FAULT_FLAGS} == FLAGS
  assert dones.tolist() == [0, 1] and extras["time_outs"].tolist() == [False, False]
  assert extras["log"]["Episode/bad_reset"].tolist() == [1.0]
  # PPO adds gamma * value to a time-out's reward: world 1 keeps its 0.
  assert runner.alg.storage.rewards[0, 1, 0] == 0.0 and reward[1] == 0.0


def test_rsl_rl_sac_stores_the_bad_world_as_terminal(tmp_path):
  runners = pytest.importorskip("rsl_rl.runners")
  if not hasattr(runners, "OffPolicyRunner"):
    pytest.skip("rsl-rl-lib 5 has no SAC (no OffPolicyRunner): it is in 6")
  from test_learners import rsl_rl_sac_cfg

  from wdodge.learners.rsl_rl import RslRlVecEnv

  env = RslRlVecEnv("DodgeBall-v0", num_envs=NUM_ENVS, check_actions=False)
  runner = runners.OffPolicyRunner(env, rsl_rl_sac_cfg(), log_dir=str(tmp_path), device="cpu")
  with torch.inference_mode():
    runner.alg.act(env.get_observations())
    runner.alg.process_env_step(*env.step(nan_in_world_1()))
  # SAC's target bootstraps unless terminated
  assert runner.alg.storage.terminated[0].tolist() == [False, True]


def test_torchrl_keys_flag_the_world_through_vec_gym_env_transform():
  from wdodge.learners.torchrl import make_env

  env = make_env("DodgeBall-v0", num_envs=NUM_ENVS, check_actions=False)
  out = env.step(env.reset().set("action", nan_in_world_1()))["next"]
  assert {flag: bool(out[flag][1]) for flag in FAULT_FLAGS} == FLAGS
  assert not any(bool(out[flag][0]) for flag in FAULT_FLAGS)
  # TorchRL's value estimators bootstrap unless terminated.
  assert out["terminated"][:, 0].tolist() == [False, True] and not out["truncated"].any()
  assert torch.equal(out["observation"][1], torch.zeros(33)) and out["reward"][1, 0] == 0.0


def test_skrl_infos_flag_the_world_and_its_episode_log_counts_it():
  from wdodge.learners.skrl import SkrlEnv

  env = SkrlEnv("DodgeBall-v0", num_envs=NUM_ENVS, check_actions=False)
  env.reset()
  _, reward, terminated, truncated, info = env.step(nan_in_world_1())
  assert {flag: bool(info[flag][1]) for flag in FAULT_FLAGS} == FLAGS
  # skrl's agents cut the bootstrap where terminated.
  assert terminated[:, 0].tolist() == [False, True] and not truncated.any()
  assert info["episode"]["Episode / bad_reset"] == 1.0 and info["episode"]["Episode / bad_action"] == 1.0
  np.testing.assert_array_equal(info["final_obs"][1].numpy(), np.zeros(33, np.float32))
