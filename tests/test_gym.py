"""The Gymnasium adapters: registered ids, env_checker, vector spaces and autoreset."""

import importlib
import os
import pathlib
import re
import subprocess
import sys

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import wdodge  # registers the ids
import wdodge.gym
from wdodge.envs.base import FAULTS
from wdodge.gym import SingleWorldEnv


@pytest.mark.parametrize("env_id", ["wdodge/DodgeBall-v0", "wdodge/Direction-v0"])
@pytest.mark.filterwarnings("ignore:.*infinity:UserWarning")  # unbounded Box, as in Ant-v5
def test_single_world_env_passes_env_checker(env_id):
  env = gymnasium.make(env_id)
  check_env(env.unwrapped, skip_render_check=True)
  obs, _ = env.reset(seed=0)
  assert obs.shape == env.observation_space.shape and obs.dtype == np.float32


@pytest.mark.parametrize("limit", [400, -1])
def test_gymnasium_make_max_episode_steps_sets_the_episode_length(limit):
  # Direction-v0 is 300 steps of its own: Gymnasium's TimeLimit, not the env, ends episodes here.
  env = gymnasium.make("wdodge/Direction-v0", max_episode_steps=limit)
  env.reset(seed=0)
  for t in range(1, 402):
    _, _, terminated, truncated, _ = env.step(np.zeros(8, dtype=np.float32))
    assert not terminated and truncated == (t == limit), f"step {t}"
    if truncated:
      break
  env.close()


def test_single_world_returns_last_obs_at_episode_end():
  # Built directly: gymnasium.make takes max_episode_steps for its own TimeLimit wrapper.
  env = SingleWorldEnv("Direction-v0", max_episode_steps=5)
  env.reset(seed=0)
  for _ in range(4):
    _, _, _, truncated, info = env.step(np.zeros(8, dtype=np.float32))
    assert not truncated
    # Per-episode entries come at the episode's end only, never a stale earlier episode's.
    assert not any(k.startswith("episode_") for k in info) and "done" not in info
  obs, _, _, truncated, info = env.step(np.zeros(8, dtype=np.float32))
  assert truncated and info["episode_length"] == 5
  assert "episode_length" not in env.step(np.zeros(8, dtype=np.float32))[4]  # the next episode's first step
  # The last obs, not the next episode's first: the torso has moved off its start.
  first, _ = env.reset(seed=0)
  assert not np.allclose(obs, first)


def test_both_faces_render_at_the_envs_own_frame_rate():
  """render_fps is env steps per simulated second (RecordVideo plays in real time)."""
  single = SingleWorldEnv("Direction-v0", frame_skip=10)
  vec = wdodge.gym.VectorEnv("Direction-v0", num_envs=2, frame_skip=10)
  fps = 1.0 / (single.env.mjm.opt.timestep * 10)
  assert single.metadata["render_fps"] == vec.metadata["render_fps"] == round(fps)
  assert SingleWorldEnv("Direction-v0").metadata["render_fps"] == round(2 * fps)


def test_single_world_refuses_an_action_of_another_shape():
  """A (2, 4) action holds 8 numbers but is not an action of one world: refused, not reshaped."""
  env = SingleWorldEnv("Direction-v0")
  env.reset(seed=0)
  for bad in (np.zeros((2, 4), np.float32), np.zeros((1, 8), np.float32), np.zeros(7, np.float32)):
    with pytest.raises(ValueError, match=r"action must have shape \(8,\), got \("):
      env.step(bad)
  with pytest.raises(ValueError, match=r"options must be None or a dict of the keys \[\], got \{'reset_mask'"):
    env.reset(options={"reset_mask": np.ones(1, bool)})  # a VectorEnv's option, meaningless here


def test_a_single_world_env_refuses_num_worlds_and_names_make_vec():
  match = r"num_worlds: a gymnasium.make env is one world; .*make_vec\(\.\.\., num_envs=N\)"
  with pytest.raises(ValueError, match=match):
    gymnasium.make("wdodge/DodgeBall-v0", num_worlds=4)


def test_vector_env_spaces_and_same_step_autoreset():
  envs = gymnasium.make_vec(
    "wdodge/DodgeBall-v0", num_envs=3, vectorization_mode="vector_entry_point", max_episode_steps=3
  )
  assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
  assert envs.single_observation_space.shape == (33,) and envs.observation_space.shape == (3, 33)
  assert envs.single_action_space.shape == (8,) and envs.action_space.shape == (3, 8)
  obs, _ = envs.reset(seed=1)
  assert obs.shape == (3, 33)
  for _ in range(3):
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
  assert truncated.all() and info["_final_obs"].all()
  assert not torch.equal(info["final_obs"], obs)
  assert isinstance(reward, torch.Tensor) and reward.shape == (3,)


def test_sync_vectorization_takes_the_observation_wrappers():
  """make_vec's "sync" mode (next-step autoreset) runs NormalizeObservation through episode
  ends, and its running mean is that of the raw obs."""
  from gymnasium.wrappers.vector import NormalizeObservation  # noqa: PLC0415

  def make():
    return gymnasium.make_vec("wdodge/Direction-v0", num_envs=2, vectorization_mode="sync", max_episode_steps=3)

  raw, normalized = make(), NormalizeObservation(make())
  seen = [raw.reset(seed=0)[0]]
  normalized.reset(seed=0)
  for _ in range(5):  # through one episode end and the autoreset step after it
    action = np.zeros((2, 8), np.float32)
    seen.append(raw.step(action)[0])
    normalized.step(action)
  np.testing.assert_allclose(normalized.obs_rms.mean, np.concatenate(seen).mean(axis=0), rtol=1e-3, atol=1e-6)


# ---- VectorEnv conformance ------------------------------------------------------------------


@pytest.fixture(scope="module")
def vec():
  mode = "vector_entry_point"
  return gymnasium.make_vec("wdodge/DodgeBall-v0", num_envs=4, vectorization_mode=mode, max_episode_steps=5)


def test_vector_env_declares_what_gymnasium_and_learners_read(vec):
  assert vec.autoreset_mode == vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
  assert vec.metadata["render_modes"] == ["rgb_array"] and vec.render_mode is None and vec.render() is None
  assert vec.device == torch.device("cpu")
  # max_episode_steps reaches the env (it truncates there) and the spec.
  assert vec.spec.max_episode_steps == vec.max_episode_steps == vec.env.max_episode_steps == 5
  assert gymnasium.spec("wdodge/Direction-v0").max_episode_steps == 300


def test_vector_env_info_is_per_world_with_masks_and_no_done(vec):
  vec.reset(seed=0)
  for _ in range(5):
    *_, truncated, info = vec.step(torch.zeros(4, 8))
  assert truncated.all()
  assert "done" not in info and "bad_resets" not in info
  assert vec.counters == {"bad_resets": 0, **dict.fromkeys(FAULTS, 0)}
  final = info.pop("final_info")
  for key, value in info.items():
    assert value.shape[0] == 4, key
  assert {"_final_obs", "_episode_return", "_episode_length", "_episode_hits", "_final_info"} <= set(info)
  assert info["_final_obs"].all() and (info["episode_length"] == 5).all()
  # SyncVectorEnv's final_info: the ended worlds' episode entries, with their masks.
  assert set(final) == {key for key in info if key.lstrip("_").startswith("episode_")}
  for key, value in final.items():
    torch.testing.assert_close(value, info[key], rtol=0, atol=0)


def test_vector_env_outputs_are_the_callers_not_env_buffers(vec):
  # Reference: clones of the native env's outputs, stepped with the same actions from the same state.
  vec.reset(seed=3)
  ref = wdodge.make("DodgeBall-v0", num_worlds=4, max_episode_steps=5)
  ref.set_state(vec.env.get_state())
  actions = torch.rand(7, 4, 8) * 2 - 1
  kept, expected = [], []
  for action in actions:
    kept.append(vec.step(action))
    obs, reward, terminated, truncated, info = ref.step(action)
    final = torch.where(info["done"][:, None], info["final_obs"], 0.0)  # zeros where no episode ended
    expected.append((obs.clone(), reward.clone(), truncated.clone(), final, info["episode_length"].clone()))
  for (obs, reward, _, truncated, info), (obs_ref, reward_ref, truncated_ref, final, length) in zip(kept, expected):
    assert torch.equal(obs, obs_ref) and torch.equal(reward, reward_ref) and torch.equal(truncated, truncated_ref)
    assert torch.equal(info["final_obs"], final) and torch.equal(info["_final_obs"], truncated_ref)
    assert torch.equal(info["episode_length"], torch.where(truncated_ref, length, 0))
  assert not torch.equal(kept[0][0], kept[1][0])


def test_vector_env_seeds_int_numpy_int_and_list(vec):
  by_int, _ = vec.reset(seed=3)
  by_np, _ = vec.reset(seed=np.int64(3))
  by_list, _ = vec.reset(seed=[3, 3, 3, 3])  # world i of seed 3 is world i of [3, ..., 3]
  assert torch.equal(by_int, by_np) and torch.equal(by_int, by_list)
  mixed, _ = vec.reset(seed=[3, 4, 3, 4])
  by_4, _ = vec.reset(seed=4)
  assert torch.equal(mixed[[0, 2]], by_int[[0, 2]]) and torch.equal(mixed[[1, 3]], by_4[[1, 3]])
  assert not torch.equal(by_int, by_4)
  vec.reset(seed=7)
  draw = vec.np_random.random()
  vec.reset(seed=7)
  assert vec.np_random.random() == draw and vec.np_random_seed == 7
  accepted = r"seed must be None, an int in \[0, 2\*\*32\) or a list of 4 such ints or None"
  # 2**32 aliased seed 0; -1 was refused only after every world had reset
  for seeds in ([1, 2], [2**32] * 4, [-1, 0, 0, 0]):
    vec.reset(seed=0)
    vec.step(torch.zeros(4, 8))
    with pytest.raises(ValueError, match=rf"{accepted}, got \[{', '.join(map(str, seeds))}\]"):
      vec.reset(seed=seeds)
    assert vec.step_count.tolist() == [1] * 4  # refused before any world was touched


def test_vector_env_first_reset_leaves_a_none_world_its_plain_start():
  plain, _ = wdodge.gym.VectorEnv("DodgeBall-v0", num_envs=np.int64(2), seed=3).reset()  # a NumPy count too
  mixed, _ = wdodge.gym.VectorEnv("DodgeBall-v0", num_envs=2, seed=3).reset(seed=[None, 9])
  by_9, _ = wdodge.gym.VectorEnv("DodgeBall-v0", num_envs=2, seed=9).reset()
  assert torch.equal(mixed[0], plain[0]) and torch.equal(mixed[1], by_9[1])


def test_vector_env_reset_mask_restarts_only_masked_worlds(vec):
  vec.reset(seed=0)
  for _ in range(3):
    obs, *_ = vec.step(torch.zeros(4, 8))
  mask = np.array([True, False, True, False])
  after, _ = vec.reset(options={"reset_mask": mask})
  assert vec.step_count.tolist() == [0, 3, 0, 3]
  assert torch.equal(after[~torch.from_numpy(mask)], obs[~torch.from_numpy(mask)])
  assert not torch.equal(after[0], obs[0])
  with pytest.raises(ValueError, match=r'options\["reset_mask"\] must be a bool array of shape \(4,\)'):
    vec.reset(options={"reset_mask": np.ones(3, dtype=bool)})
  with pytest.raises(ValueError, match=r"options must be None or a dict of the keys \['reset_mask'\], got \{'mask'"):
    vec.reset(options={"mask": mask})  # a misspelt key would otherwise restart every world


def test_vector_env_call_get_attr_set_attr(vec):
  assert vec.get_attr("num_envs") == (4, 4, 4, 4)
  assert vec.call("max_episode_steps") == (5,) * 4
  vec.set_attr("ball_speed", [1.0, 2.0, 3.0, 4.0])
  assert vec.get_attr("ball_speed") == (1.0, 2.0, 3.0, 4.0)
  assert torch.equal(vec.env.params["ball_speed"], torch.tensor([1.0, 2.0, 3.0, 4.0]))
  vec.set_attr("ball_speed", 2.0)
  assert vec.get_attr("ball_speed") == (2.0,) * 4
  with pytest.raises(ValueError, match=r"name must be one of the task parameters"):
    vec.set_attr("num_envs", 5)
  # A world's value covers its balls (the per-ball schedule is (N, B)), never other worlds'.
  vec.set_attr("respawn_period", [50, 60, 70, 80])
  assert vec.env.params["respawn_period"].tolist() == [[50], [60], [70], [80]]
  vec.set_attr("respawn_period", 100)


@pytest.mark.parametrize(
  "name, values, match",
  [
    ("ball_speed", -1.0, r"params\['ball_speed'\] must be a finite number > 0, at most 10000 in magnitude, got -1.0"),
    (
      "ball_speed",
      [1.0, 2.0, float("nan"), 4.0],
      r"params\['ball_speed'\] must be a finite number > 0, at most 10000 in magnitude, got nan",
    ),
    ("ball_speed", [1.0, 2.0], r"values must be one value, or a list of 4 \(one per world\)"),
    ("respawn_period", 0, r"params\['respawn_period'\] must be an int >= 1"),
    ("respawn_period", 50.7, r"must be an int >= 1 and <= 2147483647, got 50.7"),
    (
      "hit_reward",
      float("nan"),
      r"params\['hit_reward'\] must be a finite number, at most 1e\+06 in magnitude, got nan",
    ),
  ],
)
def test_vector_env_set_attr_checks_like_set_params(vec, name, values, match):
  before = {k: v.clone() for k, v in vec.env.params.items()}
  with pytest.raises(ValueError, match=match):
    vec.set_attr(name, values)
  assert all(torch.equal(before[k], vec.env.params[k]) for k in before), "a refused value was written"


@pytest.mark.parametrize(
  "action, error, match",
  [
    (np.zeros((3, 8), dtype=np.float32), ValueError, r"action must have shape \(4, 8\)"),
    (torch.zeros(4, 8, dtype=torch.float64), TypeError, r"action must have dtype torch.float32"),
    (np.zeros((4, 8), dtype=np.int64), TypeError, r"actions must be a float NumPy array .*dtype int64"),
    (torch.zeros(4, 8, device="meta"), ValueError, r"action must be on the env's device cpu"),
    (np.full((4, 8), np.nan, dtype=np.float32), ValueError, r"action must be finite.*worlds \[0, 1, 2, 3\]"),
    ([[0.0] * 8] * 4, TypeError, r"actions must be a torch.Tensor or a NumPy array, got list"),
  ],
  ids=["shape", "float64", "int64", "device", "nan", "list"],
)
def test_vector_env_bad_action_gets_the_native_error(vec, action, error, match):
  vec.reset(seed=0)
  with pytest.raises(error, match=match):
    vec.step(action)


def test_vector_env_takes_numpy_float64_actions_as_float32(vec):
  action = np.random.default_rng(0).uniform(-1, 1, (4, 8))
  vec.reset(seed=3)
  obs64 = vec.step(action)[0]
  vec.reset(seed=3)
  obs32 = vec.step(torch.from_numpy(action.astype(np.float32)))[0]
  torch.testing.assert_close(obs64, obs32, rtol=0, atol=0)
  vec.reset(seed=3)
  reversed_view = vec.step(action[::-1].copy()[::-1])[0]  # negative strides, the same values
  torch.testing.assert_close(reversed_view, obs32, rtol=0, atol=0)


def test_vector_env_episode_length_follows_set_attr(vec):
  vec.set_attr("max_episode_steps", [5, 7, 5, 5])
  assert vec.max_episode_steps == vec.spec.max_episode_steps == 7  # the longest world's
  vec.set_attr("max_episode_steps", 5)
  assert vec.max_episode_steps == vec.spec.max_episode_steps == 5


def learner_guide_snippets() -> list[str]:
  """The Python blocks of docs/learners.md's "Use wdodge from your learner", in order."""
  text = (pathlib.Path(__file__).resolve().parents[1] / "docs" / "learners.md").read_text()
  section = text.split("## Use wdodge from your learner", 1)[1].split("\n## ", 1)[0]
  return re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)


def test_learner_guide_final_obs_example_runs():
  (snippet, *_) = learner_guide_snippets()
  assert "final_obs" in snippet
  exec(compile(snippet, "docs/learners.md", "exec"), {})


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL"), reason="needs an OpenGL backend: set MUJOCO_GL (egl, osmesa)")
def test_an_env_left_open_exits_without_gl_errors():
  """Its renderer is freed at exit, while the GL library is still there (osmesa printed
  "Exception ignored" tracebacks from interpreter teardown)."""
  script = "import gymnasium, wdodge; env = gymnasium.make('wdodge/Direction-v0', render_mode='rgb_array'); "
  script += "env.reset(); assert env.render().shape == (360, 480, 3)"
  done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
  assert done.returncode == 0, done.stderr
  assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL"), reason="needs an OpenGL backend: set MUJOCO_GL (egl, osmesa)")
def test_vector_env_renders_one_frame_per_world():
  vec = wdodge.gym.VectorEnv("DodgeBall-v0", num_envs=2, render_mode="rgb_array")
  vec.reset(seed=0)
  for _ in range(20):
    vec.step(torch.tensor([[1.0] * 8, [-1.0] * 8]))
  frames = vec.render()
  assert len(frames) == 2 and frames[0].shape == (360, 480, 3) and frames[0].dtype == np.uint8
  assert not np.array_equal(frames[0], frames[1])  # two worlds, two poses
  assert vec.call("render")[1].shape == (360, 480, 3)
  # One renderer kept over calls draws what a fresh one draws, and close() lets it go.
  from wdodge.render import render  # noqa: PLC0415  (needs an OpenGL context)

  fresh = render(vec.env.mjm, vec.env.state["qpos"].numpy())
  assert all(np.array_equal(a, b) for a, b in zip(vec.render(), fresh, strict=True))
  vec.close()
  vec.close()
  assert np.array_equal(vec.render()[0], fresh[0])  # a closed face renders again on request


def test_wdodge_imports_no_learner_library():
  script = "import sys, wdodge, wdodge.gym, wdodge.learners; "
  script += "print(sorted(m for m in sys.modules if m.split('.')[0] in %r))"
  names = ("rsl_rl", "stable_baselines3", "skrl", "torchrl", "tensordict")
  out = subprocess.run([sys.executable, "-c", script % (names,)], capture_output=True, text=True, check=True).stdout
  assert out.strip() == "[]"


@pytest.mark.parametrize(
  "adapter, library, extra",
  [("sb3", "stable_baselines3", "sb3"), ("rsl_rl", "rsl_rl", "rsl_rl"), ("torchrl", "torchrl", "torchrl"),
   ("skrl", "skrl", "skrl")],
)  # fmt: skip
def test_adapter_without_its_library_names_the_extra(monkeypatch, adapter, library, extra):
  monkeypatch.setitem(sys.modules, library, None)  # as if not installed
  monkeypatch.delitem(sys.modules, f"wdodge.learners.{adapter}", raising=False)
  with pytest.raises(ImportError, match=rf"pip install 'wdodge\[{extra}\]'"):
    importlib.import_module(f"wdodge.learners.{adapter}")


def test_gymnasium_make_truncation_info_counts_the_episode_so_far():
  # TimeLimit ends the episode, not the env: hits and balls_spawned carry its counts.
  env = gymnasium.make(
    "wdodge/DodgeBall-v0", max_episode_steps=40, respawn_period=10, spawn_distance=1.0, ball_speed=6.0
  )
  env.reset(seed=0)
  total, truncated = 0.0, False
  while not truncated:
    _, reward, _, truncated, info = env.step(np.zeros(8, dtype=np.float32))
    total += reward
  # Shots at reset, then every 10 steps up to step 40: the last one, at the limit the env
  # never sees, has not flown.
  assert info["hits"] > 0 and info["balls_spawned"] == 40 // 10 + 1 and info["ball_spawned"].sum() == 1
  assert total == pytest.approx(-5.0 * info["hits"])
  env.close()


def test_a_bad_num_envs_is_named_as_the_caller_wrote_it():
  with pytest.raises(ValueError, match=r"num_envs must be an int >= 1, got 0"):
    gymnasium.make_vec("wdodge/DodgeBall-v0", num_envs=0, vectorization_mode="vector_entry_point")


def test_unseeded_single_world_envs_differ_as_gymnasium_envs_do():
  # SyncVectorEnv resets its sub-envs unseeded: each draws its own seed, not one world N times.
  sync = gymnasium.make_vec("wdodge/Direction-v0", num_envs=2, vectorization_mode="sync")
  obs, _ = sync.reset()
  assert not np.array_equal(obs[0], obs[1])
  sync.close()
  seeded = [SingleWorldEnv("Direction-v0", seed=3), SingleWorldEnv("Direction-v0")]
  first = seeded[0].reset()[0]  # a construction seed is the first reset's, as before
  np.testing.assert_array_equal(first, seeded[1].reset(seed=3)[0])
  np.testing.assert_array_equal(seeded[1].reset(seed=3)[0], first)  # a reset seed is reproducible


def test_single_world_info_at_a_termination_counts_the_ended_episode():
  env = SingleWorldEnv("DodgeBall-v0", terminate_when_unhealthy=True, respawn_phase=0, spawn_distance=0.6,
                       ball_speed=4.0)  # fmt: skip
  env.reset(seed=0)
  zeros = np.zeros(8, dtype=np.float32)
  for _ in range(30):
    _, reward, terminated, _, info = env.step(zeros)
    if info["hits"]:
      break
  assert info["hits"] == 1 and info["balls_spawned"] == 1 and not terminated
  env.env.set_params(healthy_z_range=torch.tensor([5.0, 6.0]))  # unhealthy from the next step on
  _, _, terminated, _, info = env.step(zeros)
  assert terminated and info["episode_hits"] == 1 and info["episode_balls"] == 1
  assert info["hits"] == 1 and info["balls_spawned"] == 1 and not info["ball_spawned"].any()
