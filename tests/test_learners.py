"""Real learner libraries over wdodge, each through its adapter (``pytest -m learners``;
needs ``pip install -e '.[learners]'``): their own collectors and trainers for a few
hundred env steps, their env checkers, recorded data against a reference stepping of the
native env, and bad actions getting the native env's errors."""

import atexit
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

import wdodge

pytestmark = [pytest.mark.learners, pytest.mark.filterwarnings("ignore::DeprecationWarning")]

NUM_ENVS = 4
EPISODE = 7  # short episodes, so every run crosses truncations


def reference_steps(task: str, actions: torch.Tensor, seed: int = 0, state: dict | None = None):
  """The native env, reset with ``seed`` (or set to ``state``), stepped with ``actions``
  (T, N, action_size): its first obs and, per step, clones of obs, final_obs, reward,
  terminated, truncated."""
  env = wdodge.make(task, num_worlds=actions.shape[1], seed=seed, max_episode_steps=EPISODE)
  first = (env.reset() if state is None else env.set_state(state)).clone()
  steps = []
  for action in actions:
    obs, reward, terminated, truncated, info = env.step(action.contiguous())
    steps.append({"obs": obs.clone(), "final_obs": info["final_obs"].clone(), "reward": reward.clone(),
                  "terminated": terminated.clone(), "truncated": truncated.clone()})  # fmt: skip
  return first, steps


# ---- TorchRL ---------------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_torchrl_rollout_records_each_steps_next_obs(task):
  from torchrl.envs.utils import check_env_specs

  from wdodge.learners.torchrl import make_env

  env = make_env(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  check_env_specs(env)
  start = env.reset()
  # Staggered episodes: where every world ends in the same step, TorchRL resets them all
  # again (a fresh first obs, valid, but not the one the same-step reset gave).
  native = env.vector_env.env
  state = native.get_state()
  state["step_count"] = torch.arange(NUM_ENVS, dtype=torch.int32) * 2
  native.set_state(state)
  rollout = env.rollout(3 * EPISODE + 2, auto_reset=False, tensordict=start, break_when_any_done=False)  # (N, T)
  first, ref = reference_steps(task, rollout["action"].transpose(0, 1), state=state)
  assert torch.equal(rollout["observation"][:, 0], first)
  for t, step in enumerate(ref):
    # The step's own last obs, also where the episode ended; the next step starts from the reset obs.
    torch.testing.assert_close(rollout["next", "observation"][:, t], step["final_obs"], rtol=0, atol=0)
    torch.testing.assert_close(rollout["next", "reward"][:, t, 0], step["reward"], rtol=0, atol=0)
    assert torch.equal(rollout["next", "truncated"][:, t, 0], step["truncated"])
    if t + 1 < len(ref):
      assert torch.equal(rollout["observation"][:, t + 1], step["obs"])
  assert rollout["next", "truncated"].sum() >= 3 * NUM_ENVS


# ---- Stable-Baselines3 -----------------------------------------------------------------------


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_sb3_sac_trains_on_all_worlds(task, tmp_path):
  from stable_baselines3 import SAC
  from stable_baselines3.common.vec_env import VecCheckNan

  from wdodge.learners.sb3 import SB3VecEnv

  env = VecCheckNan(SB3VecEnv(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE), raise_exception=True)
  net = {"net_arch": [32]}
  model = SAC("MlpPolicy", env, learning_starts=16, batch_size=32, train_freq=4, policy_kwargs=net, seed=0)
  model.learn(total_timesteps=224)  # 56 steps of the 4 worlds
  assert model.num_timesteps == 224 and model.replay_buffer.pos == 56
  assert len(model.ep_info_buffer) == NUM_ENVS * (56 // EPISODE)
  assert all(info["l"] == EPISODE for info in model.ep_info_buffer)
  task_metrics = {"hits", "balls"} if task == "DodgeBall-v0" else set()  # SB3 keeps the task's own metrics too
  assert all({"r", "l", *task_metrics} <= set(info) for info in model.ep_info_buffer)
  # Truncated transitions (timeouts: SB3 bootstraps them) keep the episode's last obs as
  # next obs; every other transition's next obs is the obs of the step after.
  buffer = model.replay_buffer
  obs, next_obs = buffer.observations[:56], buffer.next_observations[:56]
  ended = buffer.timeouts[:56].astype(bool)
  assert ended.sum() == NUM_ENVS * (56 // EPISODE)
  np.testing.assert_array_equal(next_obs[:-1][~ended[:-1]], obs[1:][~ended[:-1]])
  assert not (next_obs[:-1] == obs[1:]).all(axis=-1)[ended[:-1]].any()


def test_sb3_step_matches_native_and_infos_carry_terminal_obs():
  from wdodge.learners.sb3 import SB3VecEnv

  env = SB3VecEnv("DodgeBall-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  env.seed(0)
  actions = torch.rand(EPISODE + 1, NUM_ENVS, 8) * 2 - 1
  first, ref = reference_steps("DodgeBall-v0", actions, seed=0)
  np.testing.assert_array_equal(env.reset(), first.numpy())
  kept = []
  for action, step in zip(actions, ref):
    obs, reward, done, infos = env.step(action.numpy())
    kept.append((obs, reward))
    np.testing.assert_array_equal(done, (step["terminated"] | step["truncated"]).numpy())
    for i in np.flatnonzero(done):
      np.testing.assert_array_equal(infos[i]["terminal_observation"], step["final_obs"][i].numpy())
      assert infos[i]["TimeLimit.truncated"] and infos[i]["episode"]["l"] == EPISODE
  for (obs, reward), step in zip(kept, ref):  # still what was returned: nothing aliases
    np.testing.assert_array_equal(obs, step["obs"].numpy())
    np.testing.assert_array_equal(reward, step["reward"].numpy())


def test_sb3_evaluate_policy_reads_the_envs_own_returns_under_vec_normalize():
  from stable_baselines3.common.evaluation import evaluate_policy
  from stable_baselines3.common.monitor import Monitor
  from stable_baselines3.common.vec_env import VecNormalize

  from wdodge.learners.sb3 import SB3VecEnv

  env = SB3VecEnv("DodgeBall-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE, respawn_phase=0,
                  spawn_distance=0.6, ball_speed=4.0)  # fmt: skip
  assert env.env_is_wrapped(Monitor) == [True] * NUM_ENVS and not any(env.env_is_wrapped(VecNormalize))
  normalized = VecNormalize(env, norm_obs=False, norm_reward=True)
  still = type("Still", (), {"predict": lambda self, obs, **kw: (np.zeros((len(obs), 8), np.float32), None)})()
  with warnings.catch_warnings():
    warnings.simplefilter("error")  # no "not wrapped with a Monitor" warning
    returns, lengths = evaluate_policy(still, normalized, n_eval_episodes=NUM_ENVS, return_episode_rewards=True)
  # a motionless ant is hit by the ball shot at it from 0.6 m: the env's -5, not a scaled reward
  assert returns == [-5.0] * NUM_ENVS and lengths == [EPISODE] * NUM_ENVS


def test_sb3_set_attr_writes_checked_values_in_the_indexed_worlds():
  from wdodge.learners.sb3 import SB3VecEnv

  env = SB3VecEnv("DodgeBall-v0", num_envs=NUM_ENVS)
  env.set_attr("ball_speed", 3.0, indices=[0, 2])
  assert env.get_attr("ball_speed") == [3.0, 2.0, 3.0, 2.0]
  with pytest.raises(
    ValueError, match=r"params\['ball_speed'\] must be a finite number > 0, at most 10000 in magnitude, got -3.0"
  ):
    env.set_attr("ball_speed", -3.0, indices=[1])
  assert env.get_attr("ball_speed")[1] == 2.0, "a refused value was written"


def test_sb3_vec_monitor_takes_the_env_without_a_warning():
  from stable_baselines3.common.monitor import Monitor
  from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

  from wdodge.learners.sb3 import SB3VecEnv

  class LoggedMonitor(VecMonitor):  # a subclass asks through VecMonitor.__init__ too
    pass

  base = SB3VecEnv("Direction-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  with warnings.catch_warnings():
    warnings.simplefilter("error")  # no "already wrapped with a `Monitor`" warning
    env = VecMonitor(base)
    VecMonitor(VecNormalize(base))
    LoggedMonitor(base)
  assert base.env_is_wrapped(Monitor) == [True] * NUM_ENVS  # evaluate_policy's question still gets True
  assert VecNormalize(base).env_is_wrapped(Monitor) == [True] * NUM_ENVS  # also through a wrapper's
  env.reset()
  returns = np.zeros(NUM_ENVS)
  for _ in range(EPISODE):
    _, reward, done, infos = env.step(np.zeros((NUM_ENVS, 8), np.float32))
    returns += reward
  assert done.all() and [info["episode"]["l"] for info in infos] == [EPISODE] * NUM_ENVS
  np.testing.assert_allclose([info["episode"]["r"] for info in infos], returns, rtol=1e-5)


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL"), reason="needs an OpenGL backend: set MUJOCO_GL (egl, osmesa)")
def test_sb3_vec_video_recorder_records_the_tiled_worlds(tmp_path):
  from stable_baselines3.common.vec_env import VecVideoRecorder

  from wdodge.learners.sb3 import SB3VecEnv

  base = SB3VecEnv("Direction-v0", num_envs=2, render_mode="rgb_array", max_episode_steps=EPISODE)
  base.reset()
  frames = base.get_images()
  assert len(frames) == 2 and frames[0].shape == (360, 480, 3) and frames[0].dtype == np.uint8
  assert base.render().shape == (720, 480, 3)  # SB3 tiles the 2 worlds' frames
  pytest.importorskip("moviepy", reason="SB3's VecVideoRecorder writes through moviepy")
  env = VecVideoRecorder(base, str(tmp_path), record_video_trigger=lambda step: step == 0, video_length=4)
  env.reset()
  for _ in range(5):
    env.step(np.zeros((2, 8), np.float32))
  env.close()
  (video,) = tmp_path.glob("*.mp4")
  assert video.stat().st_size > 0


# ---- rsl_rl ----------------------------------------------------------------------------------


def rsl_rl_cfg() -> dict:
  mlp = {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu"}
  return {
    "num_steps_per_env": 16,
    "save_interval": 100,
    "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
    "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 2},
    "actor": {**mlp, "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0}},
    "critic": mlp,
  }


def episode_lengths(runner) -> list[float]:
  logger = runner.logger  # rsl-rl-lib 6 renamed lenbuffer
  return list(getattr(logger, "length_buffer", None) or getattr(logger, "lenbuffer", []))


def logged_scalars(log_dir) -> set[str]:
  """The tags of the scalars in the TensorBoard event files under ``log_dir``."""
  from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

  return {tag for path in log_dir.glob("events.*") for tag in EventAccumulator(str(path)).Reload().Tags()["scalars"]}


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_rsl_rl_ppo_iterations(task, tmp_path):
  from rsl_rl.runners import OnPolicyRunner

  from wdodge.learners.rsl_rl import RslRlVecEnv

  env = RslRlVecEnv(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  runner = OnPolicyRunner(env, rsl_rl_cfg(), log_dir=str(tmp_path), device="cpu")
  runner.learn(num_learning_iterations=3, init_at_random_ep_len=True)
  assert runner.current_learning_iteration == 2
  assert len(episode_lengths(runner)) > 0 and max(episode_lengths(runner)) <= EPISODE
  assert list(tmp_path.glob("model_*.pt"))
  runner.logger.writer.flush()
  metric = "Episode/hits" if task == "DodgeBall-v0" else "Episode/return"
  assert {metric, "Episode/length", "Episode/bad_reset"} <= logged_scalars(tmp_path)  # rsl_rl's own log


def rsl_rl_sac_cfg() -> dict:
  net = {"hidden_dims": [32, 32], "activation": "elu"}
  sac = {"class_name": "SAC", "num_updates": 2, "batch_size": 16, "num_warmup_transitions": 32,
         "replay_buffer_capacity": 256}  # fmt: skip
  return {
    "num_steps_per_env": 8,
    "save_interval": 100,
    "obs_groups": {"actor": ["policy"], "critic": ["policy"]},
    "algorithm": sac,
    "actor": {"class_name": "MLPModel", **net, "distribution_cfg": {"class_name": "SquashedGaussianDistribution"}},
    "critic": {"class_name": "QMLPModel", **net},
  }


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_rsl_rl_sac_trains_and_stores_final_obs(task, tmp_path):
  runners = pytest.importorskip("rsl_rl.runners")
  if not hasattr(runners, "OffPolicyRunner"):
    pytest.skip("rsl-rl-lib 5 has no SAC (no OffPolicyRunner): it is in 6")
  from wdodge.learners.rsl_rl import RslRlVecEnv

  env = RslRlVecEnv(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  steps = []  # what the env returned, to check what SAC stored against
  step = env.step
  env.step = lambda actions: steps.append(step(actions)) or steps[-1]
  runner = runners.OffPolicyRunner(env, rsl_rl_sac_cfg(), log_dir=str(tmp_path), device="cpu")
  runner.learn(num_learning_iterations=3)
  assert runner.current_learning_iteration == 2 and len(steps) == 24
  storage = runner.alg.storage
  stored_next = storage.next_observations["policy"][:24]  # (T, N, obs)
  # Where the episode ended, its own last obs; elsewhere, the obs the step returned.
  expected = torch.stack([torch.where(dones.bool()[:, None], extras["final_obs"]["policy"], obs["policy"])
                          for obs, _, dones, extras in steps])  # fmt: skip
  assert torch.equal(stored_next, expected)
  ended = torch.stack([dones.bool() for _, _, dones, _ in steps])
  assert ended.sum() >= 2 * NUM_ENVS and not storage.terminated[:24].any()  # truncations: bootstrapped


def test_rsl_rl_extras_time_outs_log_and_episode_length_buf():
  from wdodge.learners.rsl_rl import RslRlVecEnv

  env = RslRlVecEnv("DodgeBall-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  assert env.get_observations()["policy"].shape == (NUM_ENVS, 33)
  env.episode_length_buf = torch.tensor([0, 2, 4, 6])  # what init_at_random_ep_len writes
  for t in range(1, EPISODE + 1):
    obs, reward, dones, extras = env.step(torch.zeros(NUM_ENVS, 8))
    first_end = torch.tensor([t + s == EPISODE for s in (0, 2, 4, 6)])
    assert torch.equal(dones.bool(), first_end) and torch.equal(extras["time_outs"], first_end)
    # rsl-rl-lib 6's contract: final_obs as the observation groups, the ended worlds' last obs
    final_obs = extras["final_obs"]["policy"]
    assert final_obs.shape == (NUM_ENVS, 33) and final_obs.data_ptr() != env.env.info["final_obs"].data_ptr()
    torch.testing.assert_close(final_obs, env.env.info["final_obs"], rtol=0, atol=0)
    if first_end.any():
      assert torch.equal(extras["log"]["Episode/length"], torch.full((int(first_end.sum()),), float(EPISODE)))
      assert set(extras["log"]) >= {"Episode/return", "Episode/length", "Episode/hits", "Episode/balls"}
    else:
      assert extras["log"] == {}
    assert torch.equal(env.episode_length_buf, (torch.tensor([0, 2, 4, 6]) + t) % EPISODE)


# ---- skrl ------------------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["DodgeBall-v0", "Direction-v0"])
def test_skrl_sac_trainer_records_final_obs(task):
  from skrl.agents.torch.sac import SAC
  from skrl.memories.torch import RandomMemory
  from skrl.trainers.torch import SequentialTrainer
  from skrl.utils.model_instantiators.torch import deterministic_model, gaussian_model

  from wdodge.learners.skrl import SkrlEnv, with_final_obs

  env = SkrlEnv(task, num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  spaces = {"observation_space": env.observation_space, "action_space": env.action_space, "device": env.device}

  def net(inputs: str) -> list[dict]:
    return [{"name": "net", "input": inputs, "layers": [32], "activations": "elu"}]

  def critic():
    return deterministic_model(**spaces, network=net("concatenate([OBSERVATIONS, ACTIONS])"), output="ONE")

  models = {"policy": gaussian_model(**spaces, network=net("OBSERVATIONS"), output="ACTIONS")}
  models.update({name: critic() for name in ("critic_1", "critic_2", "target_critic_1", "target_critic_2")})
  memory = RandomMemory(memory_size=64, num_envs=NUM_ENVS, device=env.device)
  experiment = {"write_interval": 0, "checkpoint_interval": 0}
  cfg = {"batch_size": 16, "learning_starts": 8, "experiment": experiment}
  agent = with_final_obs(SAC)(models=models, memory=memory, cfg=cfg, **spaces)
  steps = []  # what the env returned, to check what skrl stored against
  step = env.step
  env.step = lambda actions: steps.append(step(actions)) or steps[-1]
  trainer_cfg = {"timesteps": 3 * EPISODE, "disable_progressbar": True, "close_environment_at_exit": False}
  SequentialTrainer(env=env, agents=agent, cfg=trainer_cfg).train()
  stored_next = memory.get_tensor_by_name("next_observations")[: 3 * EPISODE]  # (T, N, obs)
  ended = torch.stack([info["_final_obs"] for *_, info in steps])
  assert ended.sum() >= 2 * NUM_ENVS
  # Where the episode ended, its own last obs; elsewhere, the obs the step returned.
  expected = torch.stack([torch.where(info["_final_obs"][:, None], info["final_obs"], obs) for obs, *_, info in steps])
  assert torch.equal(stored_next, expected)
  # skrl's trainer logs infos["episode"]: each metric's mean over the worlds that ended at a step
  returns = [info["episode_return"][info["_final_obs"]].mean().item() for *_, info in steps if info["_final_obs"].any()]
  assert agent.tracking_data["Episode / return"] == pytest.approx(returns)
  assert len(agent.tracking_data["Episode / length"]) == len(returns)


# ---- Gymnasium's vector wrappers, SB3's checker, and bad actions through every adapter ---------


def test_gymnasium_record_episode_statistics_through_array_conversion():
  from gymnasium.wrappers.vector import RecordEpisodeStatistics
  from gymnasium.wrappers.vector.array_conversion import ArrayConversion

  from wdodge.gym import VectorEnv

  base = VectorEnv("Direction-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE)
  env = RecordEpisodeStatistics(ArrayConversion(base, env_xp=torch, target_xp=np))
  env.reset(seed=0)
  returns = np.zeros(NUM_ENVS)
  for t in range(1, 2 * EPISODE + 1):
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    returns += reward
    assert isinstance(obs, np.ndarray) and isinstance(reward, np.ndarray)
    if t % EPISODE == 0:
      assert info["_episode"].all() and (info["episode"]["l"] == EPISODE).all()
      np.testing.assert_allclose(info["episode"]["r"], returns, rtol=1e-5)
      # The env's own count, summed in float32: a return near 0 needs an absolute tolerance.
      np.testing.assert_allclose(info["episode_return"], returns, rtol=1e-5, atol=1e-4)
      returns[:] = 0.0
  assert len(env.return_queue) == 2 * NUM_ENVS


@pytest.mark.parametrize("wrapper", ["RecordEpisodeStatistics", "NormalizeReward", "DictInfoToList"])
def test_numpy_only_gymnasium_wrappers_on_torch_outputs_point_at_array_conversion(wrapper):
  import gymnasium.wrappers.vector as vector_wrappers

  from wdodge.gym import VectorEnv

  base = VectorEnv("Direction-v0", num_envs=NUM_ENVS)
  env = getattr(vector_wrappers, wrapper)(vector_wrappers.ClipAction(base))  # through a torch-safe wrapper too
  match = rf"{wrapper} does NumPy arithmetic.*wrap the env in gymnasium's ArrayConversion first"
  with pytest.raises(TypeError, match=match):
    env.reset(seed=0)
  base.reset(seed=0)  # reset beneath it: its first step is refused alike
  with pytest.raises(TypeError, match=match):
    env.step(torch.zeros(NUM_ENVS, 8))


def test_final_info_reaches_each_env_through_dict_info_to_list():
  # SyncVectorEnv's final_info, after ArrayConversion to NumPy: each ended env's own.
  from gymnasium.wrappers.vector import DictInfoToList
  from gymnasium.wrappers.vector.array_conversion import ArrayConversion

  from wdodge.gym import VectorEnv

  env = DictInfoToList(ArrayConversion(VectorEnv(num_envs=3, max_episode_steps=3), env_xp=torch, target_xp=np))
  env.reset(seed=1)
  for _ in range(3):
    *_, truncated, infos = env.step(np.zeros((3, 8), np.float32))
  assert truncated.all() and len(infos) == 3
  assert all(info["final_info"]["episode_length"] == 3 for info in infos)


@pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")
def test_sb3_env_checker_passes_on_the_single_world_env():
  from stable_baselines3.common.env_checker import check_env

  from wdodge.gym import SingleWorldEnv

  check_env(SingleWorldEnv("Direction-v0"), warn=True)


def adapter_step(name: str):
  """A step function of the named adapter over 2 DodgeBall-v0 worlds, reset."""
  if name == "vector":
    from wdodge.gym import VectorEnv

    env = VectorEnv("DodgeBall-v0", num_envs=2)
    env.reset()
    return env.step
  if name == "sb3":
    from wdodge.learners.sb3 import SB3VecEnv

    env = SB3VecEnv("DodgeBall-v0", num_envs=2)
    env.reset()
    return env.step
  if name == "rsl_rl":
    from wdodge.learners.rsl_rl import RslRlVecEnv

    return RslRlVecEnv("DodgeBall-v0", num_envs=2).step
  if name == "skrl":
    from wdodge.learners.skrl import SkrlEnv

    env = SkrlEnv("DodgeBall-v0", num_envs=2)
    env.reset()
    return env.step
  from wdodge.learners.torchrl import make_env

  env = make_env("DodgeBall-v0", num_envs=2)
  start = env.reset()
  return lambda action: env.step(start.set("action", action))


BAD_ACTIONS = {
  "shape": (lambda: torch.zeros(3, 8), ValueError, r"action must have shape \(2, 8\) \(num_worlds, action_size\)"),
  "float64": (lambda: torch.zeros(2, 8, dtype=torch.float64), TypeError, r"action must have dtype torch.float32"),
  "device": (lambda: torch.zeros(2, 8, device="meta"), ValueError, r"action must be on the env's device cpu"),
  "nan": (lambda: torch.full((2, 8), float("nan")), ValueError, r"action must be finite.*worlds \[0, 1\]"),
}


@pytest.mark.parametrize("adapter", ["vector", "sb3", "rsl_rl", "skrl", "torchrl"])
def test_bad_actions_through_each_adapter_get_the_native_errors(adapter):
  step = adapter_step(adapter)
  for name, (make_action, error, match) in BAD_ACTIONS.items():
    action = make_action()
    if adapter == "sb3" and action.device.type == "cpu":
      action = action.numpy()  # SB3 hands NumPy actions on
    if adapter == "torchrl" and (action.shape[0] != 2 or action.device.type == "meta"):
      continue  # a TensorDict of batch size (2,) on the env's device cannot hold it: TensorDict refuses or moves it
    if name == "float64" and adapter in ("sb3", "torchrl"):
      step(action)  # handed on as NumPy (GymWrapper too), whose float64 default is taken as float32
      continue
    with pytest.raises(error, match=match):
      step(action)


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_learner_guide_snippets_run(monkeypatch, tmp_path):
  from test_gym import learner_guide_snippets

  monkeypatch.chdir(tmp_path)  # their runs/ folders
  at_exit = []  # skrl's trainer closes its env at exit: here, while the test's streams are open
  monkeypatch.setattr(atexit, "register", at_exit.append)
  snippets = learner_guide_snippets()[1:]
  assert len(snippets) == 5  # gymnasium, rsl_rl, SB3, TorchRL, skrl
  for snippet in snippets:
    exec(compile(snippet, "docs/learners.md", "exec"), {})
  for close in at_exit:
    close()


@pytest.mark.parametrize("adapter", ["rsl_rl", "sb3", "torchrl", "skrl"])
def test_importing_an_adapter_prints_no_warp_banner(adapter):
  done = subprocess.run([sys.executable, "-c", f"import wdodge.learners.{adapter}"], capture_output=True, text=True)
  assert done.returncode == 0, done.stderr
  assert "initialized" not in done.stdout + done.stderr  # Warp's "Warp 1.19.0 initialized:" banner


@pytest.mark.filterwarnings("ignore:To copy construct from a tensor:UserWarning")  # skrl's torch.tensor(tensor)
def test_skrl_own_gymnasium_wrapper_takes_the_vector_env():
  from skrl.envs.wrappers.torch import wrap_env

  from wdodge.gym import VectorEnv

  env = wrap_env(VectorEnv("DodgeBall-v0", num_envs=NUM_ENVS, max_episode_steps=EPISODE), wrapper="gymnasium")
  obs, _ = env.reset()
  assert env.num_envs == NUM_ENVS and obs.shape == (NUM_ENVS, 33)
  for _ in range(EPISODE):
    obs, reward, terminated, truncated, info = env.step(torch.zeros(NUM_ENVS, 8))
  assert truncated.all() and reward.shape == (NUM_ENVS, 1)
  assert env.render() is None  # skrl's trainers call it unless headless: no render_mode, no frames
