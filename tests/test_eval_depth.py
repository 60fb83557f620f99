"""wdodge.eval of a feudal high level from pixels: loaded from its policy.pt as train_high writes it,
stepped on a depth env of its run's camera, with the hit rate, the reaction twins and the frame strip."""

import collections
import dataclasses
import json
import pathlib

import numpy as np
import pytest
import torch
from test_depth_camera import camera_frame
from test_feudal import low_level_checkpoint

import wdodge
from wdodge import eval as ev
from wdodge import gl
from wdodge.feudal import FeudalPolicy, FrozenLowLevel
from wdodge.sac import checkpoint as ckpt
from wdodge.sac.learner import Counters
from wdodge.sac.pixels import FrozenPixelPolicy
from wdodge.sac.resume import policy_file
from wdodge.sac.trainer import Placement
from wdodge.train import common, train_high

N, SIZE, STEPS = 2, 12, 100
DEPTH = {"resolution": (SIZE, SIZE), "frames": 2}


def pixel_high_level(folder):
  """A random-init pixel high level saved as train_high saves its policy.pt (folder/high.pt), over
  a random low level (folder/low.pt); returns its learner."""
  low_level_checkpoint(folder / "low.pt")
  config = train_high.Config(num_worlds=N, env=wdodge.DodgeBallConfig(obs_mode="depth", depth=DEPTH))
  config = dataclasses.replace(config, feudal=dataclasses.replace(config.feudal, low_checkpoint=str(folder / "low.pt")))
  config = dataclasses.replace(
    config, sac=dataclasses.replace(config.sac, hidden_sizes=(16, 16), cuda_graph=False, buffer_size=64, batch_size=4)
  )
  config = dataclasses.replace(config, pixels=dataclasses.replace(config.pixels, features=8, channels=4))
  torch.manual_seed(0)
  learner = train_high.feudal_learner(config, Placement("cpu", 0))
  learner.agent.observe({"state": torch.randn(64, 27) * 3 + 1})  # normaliser statistics away from (0, 1)
  ckpt.save_atomic(policy_file(learner, Counters(), common.saved_config(config)), folder / "high.pt", kind="policy")
  return learner


@pytest.fixture(scope="module")
def files(tmp_path_factory):
  folder = tmp_path_factory.mktemp("pixel_eval")
  return folder, pixel_high_level(folder)


def test_the_policy_file_loads_as_the_agent_acts(files):
  folder, learner = files
  high = ev.FrozenPolicy.from_checkpoint(folder / "high.pt", "cpu")
  assert isinstance(high, FrozenPixelPolicy) and high.depth_shape == (2, SIZE, SIZE)
  assert high.depth_config == wdodge.DodgeBallConfig(depth=DEPTH).depth
  env = wdodge.make("DodgeBall-v0", N, obs_mode="depth", depth=DEPTH, seed=1)
  env.reset()
  obs, *_ = env.step(torch.rand(N, env.action_size) * 2 - 1)
  torch.testing.assert_close(high(obs), learner.agent.act(obs, deterministic=True))
  with pytest.raises(ckpt.CheckpointError, match=r"is a policy from pixels \(obs_mode 'depth'\); a FrozenLowLevel"):
    FrozenLowLevel.from_checkpoint(folder / "high.pt", "cpu")


def test_a_pixel_high_level_is_evaluated_on_its_camera(files, tmp_path):
  folder, _ = files
  config = ev.EvalConfig(controllers=("still", "feudal"), low=folder / "low.pt", high=(folder / "high.pt",),
                         num_worlds=N, seeds=(3,), episode_steps=STEPS, bootstrap=20, out=tmp_path)  # fmt: skip
  lines = []
  summary = ev.evaluate(config, log=lines.append)
  saved = json.loads((tmp_path / "eval.json").read_text())
  assert set(saved["results"]) == {"still", "feudal"}
  feudal = saved["results"]["feudal"]
  for field in ("hit_rate", "closest", "measured", "reacted", "reaction_time", "reaction_distance", "flipped"):
    assert set(feudal[field]) == {"mean", "lo", "hi", "n"}, field
  flights = [f for world in summary["_flights"]["feudal"][0] for f in world]
  counted = [f for f in flights if f["counted"]]
  assert feudal["flights"] == len(counted) > 0
  assert feudal["hit_rate"]["mean"] == pytest.approx(np.mean([f["hit"] for f in counted]))
  assert feudal["measured"]["n"] == len(counted) and any(f["measured"] for f in counted)  # its twins ran
  # The same controller on a fresh depth env of the run's camera: the flights' hits are its hit counters.
  env = wdodge.make("DodgeBall-v0", N, obs_mode="depth", depth=DEPTH, seed=3)
  controller = ev.make_controller("feudal", env, config, 3, folder / "high.pt")
  assert isinstance(controller.act, FeudalPolicy)
  frames = ev.rollout(env, controller, STEPS, seed=3)
  hits = [sum(f["hit"] for f in world) for world in summary["_flights"]["feudal"][0]]
  assert hits == env.info["hits"].tolist() and frames["strip_depth"].shape == (STEPS + 1, SIZE, SIZE)
  np.testing.assert_array_equal(frames["root_pos"], summary["_frames"]["feudal"]["root_pos"])
  assert "strip_qpos" not in summary["_frames"]["still"]  # the state env's controllers have no image
  try:
    gl.ensure()
  except gl.NoOpenGL:  # a machine without EGL or OSMesa: the next test covers it
    return
  strip = summary["_frames"]["feudal"]["strip_scene"]
  assert strip.shape[1:] == (240, 320, 3) and strip.std() > 5  # a scene, not a blank
  assert (tmp_path / "depth_strip.png").stat().st_size > 5000


def count_loads(monkeypatch) -> collections.Counter:
  """The torch.load calls from here on, by the file each reads."""
  loads, load = collections.Counter(), torch.load

  def counted(path, *args, **kwargs):
    loads[pathlib.Path(path)] += 1
    return load(path, *args, **kwargs)

  monkeypatch.setattr(torch, "load", counted)
  return loads


def test_each_policy_file_is_read_once_per_evaluation(files, monkeypatch):
  folder, _ = files
  config = ev.EvalConfig(controllers=("steady", "feudal"), low=folder / "low.pt", high=(folder / "high.pt",),
                         num_worlds=N, seeds=(3, 4), episode_steps=5, bootstrap=20, reaction=False)  # fmt: skip
  loads = count_loads(monkeypatch)
  ev.evaluate(config, log=lambda line: None)
  assert loads == {folder / "low.pt": 1, folder / "high.pt": 1}  # the checks, the env's camera, both seeds' runs


def test_without_opengl_the_strip_is_skipped_and_said_so(files, tmp_path, monkeypatch):
  folder, _ = files

  def no_gl():
    raise gl.NoOpenGL("rendering needs an OpenGL context")

  monkeypatch.setattr(gl, "ensure", no_gl)
  config = ev.EvalConfig(controllers=("feudal",), low=folder / "low.pt", high=(folder / "high.pt",), num_worlds=N,
                         seeds=(3,), episode_steps=5, bootstrap=20, reaction=False, out=tmp_path)  # fmt: skip
  lines = []
  ev.evaluate(config, log=lines.append)
  assert "no depth strip: rendering needs an OpenGL context" in lines and (tmp_path / "eval.json").exists()
  assert not (tmp_path / "depth_strip.png").exists()


def test_the_twin_of_a_depth_agent_does_not_see_the_ball():
  """Forked at the shot, the twin's first image is the real world's state rendered without that
  ball (an env told to hide it, as DodgeBallEnv.hide_from_camera's test checks against mj_ray);
  the real world's shows it."""
  env = wdodge.make("DodgeBall-v0", N, obs_mode="depth", depth=DEPTH, seed=2)
  env.reset()
  state = env.get_state()
  position, axis = camera_frame(env, state["qpos"].numpy()[0])
  state["qpos"][0, env._ball_qposadr : env._ball_qposadr + 3] = torch.from_numpy(position + 1.0 * axis)
  env.set_state(state)  # world 0's ball 1 m ahead of its camera
  assert env.info["ball_spawned"].all()  # one ball, shot at step 0
  twins = ev.Twins(env, 10, 0)
  twins.fork(0, ev.Still(env))
  (twin,) = twins.running
  reference = wdodge.make("DodgeBall-v0", N, obs_mode="depth", depth=DEPTH)
  reference.hide_from_camera([0])
  hidden = reference.set_state(env.get_state())["depth"]
  torch.testing.assert_close(twin.obs["depth"], hidden, rtol=0.0, atol=0.0)
  shown = env.set_state(env.get_state())["depth"]
  assert not torch.equal(shown, hidden) and (hidden >= shown - 1e-6).all()  # the ball only ever hides what is behind
  assert twin.env.set_state(env.get_state())["depth"].equal(hidden)  # it stays hidden in the twin


def test_a_pixel_policy_as_a_flat_one_is_refused(files):
  folder, _ = files
  config = ev.EvalConfig(controllers=("flat",), flat=(folder / "high.pt",), num_worlds=N, seeds=(0,), episode_steps=5)
  with pytest.raises(ev.CheckpointMismatch, match=r"a policy from pixels \(obs_mode 'depth'\) is a feudal high"):
    ev.evaluate(config, log=lambda line: None)
