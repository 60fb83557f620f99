"""Videos: the recorded trajectory is the env's, and frames survive the round trip to disk."""

import ctypes.util
import os
import pathlib
import subprocess
import sys

import imageio.v3 as iio
import mujoco
import numpy as np
import pytest
import torch
from test_eval_depth import SIZE, count_loads, pixel_high_level

import wdodge
from wdodge import gl, render


def test_record_qpos_follows_the_world():
  env = wdodge.make("DodgeBall-v0", num_worlds=2, seed=0)
  qpos = render.record_qpos(env, lambda obs: torch.zeros(2, 8), steps=5, world=1)
  assert qpos.shape == (6, env.mjm.nq)
  np.testing.assert_array_equal(qpos[-1], env.state["qpos"][1].numpy())
  assert not np.allclose(qpos[0], qpos[-1])


def test_gif_round_trip(tmp_path):
  frames = [np.full((8, 12, 3), 40 * i, dtype=np.uint8) for i in range(5)]
  path = render.save_video(frames, tmp_path / "clip.gif")
  back = iio.imread(path)
  assert back.shape == (5, 8, 12, 3)
  np.testing.assert_allclose(back[:, 0, 0, 0], [0, 40, 80, 120, 160], atol=2)


def test_mp4_keeps_the_default_frame_size(tmp_path):
  pytest.importorskip("imageio_ffmpeg")
  frames = [np.full((360, 480, 3), 40 * i, dtype=np.uint8) for i in range(5)]
  path = render.save_video(frames, tmp_path / "clip.mp4")
  back = iio.imread(path)
  assert back.shape == (5, 360, 480, 3)
  np.testing.assert_allclose(back[:, 180, 240, 0], [0, 40, 80, 120, 160], atol=4)


def test_policy_checkpoints_are_checked_against_the_task(tmp_path):
  from wdodge.sac import SAC, SACConfig
  from wdodge.sac import checkpoint as ckpt

  env = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0)
  agent = SAC(env.obs_size, 8, SACConfig(hidden_sizes=(8,)), "cpu")
  ckpt.save_atomic({"agent": agent.policy_state_dict()}, tmp_path / "e2e.pt")
  e2e = render.make_policy(render.RenderConfig(checkpoint=tmp_path / "e2e.pt"), env)
  obs = env.reset()
  torch.testing.assert_close(e2e(obs), agent.act(obs, deterministic=True))
  with pytest.raises(ValueError, match=r"checkpoint takes obs of size 33; Direction-v0 \(ant\) has 29"):
    render.make_policy(render.RenderConfig(task="Direction-v0", checkpoint=tmp_path / "e2e.pt"),
                       wdodge.make("Direction-v0", num_worlds=1, seed=0))  # fmt: skip
  with pytest.raises(ValueError, match="high_checkpoint and low_checkpoint go together"):
    render.make_policy(render.RenderConfig(high_checkpoint=tmp_path / "e2e.pt"), env)
  go1_high = SAC(41, 2, SACConfig(hidden_sizes=(8,)), "cpu")
  ckpt.save_atomic({"agent": go1_high.policy_state_dict()}, tmp_path / "go1_high.pt")
  feudal = render.RenderConfig(high_checkpoint=tmp_path / "go1_high.pt", low_checkpoint=tmp_path / "e2e.pt")
  with pytest.raises(ValueError, match=r"high_checkpoint takes obs of size 41; DodgeBall-v0 \(ant\) has 33"):
    render.make_policy(feudal, env)
  with pytest.raises(ValueError, match=rf"checkpoint: .*{tmp_path / 'nope.pt'}"):
    render.make_policy(render.RenderConfig(checkpoint=tmp_path / "nope.pt"), env)
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(8,)), "cpu")  # a train_high policy as --checkpoint
  ckpt.save_atomic({"agent": high.policy_state_dict()}, tmp_path / "high.pt")
  with pytest.raises(ValueError, match=r"checkpoint outputs 2 actions; the ant takes 8 \(a train_high policy plays "
                                       r"through --high-checkpoint and --low-checkpoint\)"):  # fmt: skip
    render.make_policy(render.RenderConfig(checkpoint=tmp_path / "high.pt"), env)
  with pytest.raises(ValueError, match="steps must be an int >= 1, got 0"):
    render.RenderConfig(steps=0)
  (tmp_path / "afile").write_text("")
  for out in ("clip", "clip.png", tmp_path / "afile" / "clip.gif", tmp_path):  # refused before the rollout, not after
    with pytest.raises(ValueError, match=rf"out must be a file path ending in .mp4 or .gif, in a folder that is or "
                                         rf"can be made, got '{out}'"):  # fmt: skip
      render.RenderConfig(out=pathlib.Path(out))
  render.RenderConfig(out=tmp_path / "new" / "clip.GIF")  # a folder to make, either case of the suffix
  with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2\*\*32\), got -1"):
    render.RenderConfig(seed=-1)
  with pytest.raises(ValueError, match=r"partial must be False on Direction-v0 \(no partial observation\), got True"):
    render.RenderConfig(task="Direction-v0", partial=True)


def test_a_wrong_argument_ends_the_command_with_its_message(tmp_path, monkeypatch):
  monkeypatch.setattr(gl, "ensure", lambda: "egl")  # the error comes before any frame
  monkeypatch.setattr("sys.argv", ["render", "--checkpoint", str(tmp_path / "nope.pt")])
  with pytest.raises(SystemExit, match=r"wdodge.render: error: checkpoint: .*nope.pt"):
    render.main()


def test_no_opengl_is_named_before_the_rollout(monkeypatch):
  tries = []

  def no_context(*args):
    tries.append(args)
    raise mujoco.FatalError("an OpenGL platform library has not been loaded")

  monkeypatch.setattr(gl, "_outcome", None)  # this process's outcome, found afresh
  monkeypatch.setenv("MUJOCO_GL", "osmesa")
  monkeypatch.setattr(mujoco, "Renderer", no_context)
  for _ in range(2):  # the same error again, the context never tried twice (the second try aborted)
    with pytest.raises(
      gl.NoOpenGL,
      match=r"rendering needs an OpenGL context: set MUJOCO_GL=egl .GPU. or osmesa "
      r".*MUJOCO_GL takes egl, osmesa, glfw\); MUJOCO_GL=osmesa, and osmesa opened no context",
    ):
      gl.ensure()
  assert len(tries) == 1
  monkeypatch.setattr("sys.argv", ["render"])  # the command: the message before any env is built, no traceback
  monkeypatch.setattr(render, "make", lambda *args, **kwargs: pytest.fail("built an env before checking OpenGL"))
  with pytest.raises(SystemExit, match=r"wdodge.render: error: rendering needs an OpenGL context"):
    render.main()


def headless_python(code: str) -> subprocess.CompletedProcess:
  """Runs code in a Python without MUJOCO_GL and without a display."""
  env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY", "WAYLAND_DISPLAY")}
  return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)


def test_rendering_without_any_opengl_is_one_python_error_each_time_never_an_abort():
  """No MUJOCO_GL, no display, no EGL or OSMesa: MuJoCo's GLFW context fails, and a second
  renderer used to abort the process."""
  code = """
import ctypes.util
ctypes.util.find_library = lambda name: None  # neither libEGL nor libOSMesa
import gymnasium, wdodge
from wdodge import gl
env = gymnasium.make("wdodge/DodgeBall-v0", render_mode="rgb_array")
env.reset(seed=0)
for _ in range(2):
  try:
    env.render()
  except gl.NoOpenGL as error:
    print("NoOpenGL:", error)
"""
  done = headless_python(code)
  lines = [line for line in done.stdout.splitlines() if line.startswith("NoOpenGL:")]
  assert done.returncode == 0, done.stderr[-2000:]
  assert len(lines) == 2 and lines[0] == lines[1]
  assert "set MUJOCO_GL=egl (GPU) or osmesa" in lines[0] and "neither libEGL nor libOSMesa is installed" in lines[0]


HEADLESS_GL = any(ctypes.util.find_library(library) for library in ("EGL", "OSMesa"))


@pytest.mark.skipif(not HEADLESS_GL, reason="no libEGL or libOSMesa")
def test_a_headless_backend_is_chosen_where_mujoco_gl_is_unset():
  code = """
import gymnasium, numpy, wdodge
from wdodge import gl
env = gymnasium.make("wdodge/DodgeBall-v0", render_mode="rgb_array")
env.reset(seed=0)
frame = env.render()
print(gl.ensure(), frame.shape, float(numpy.std(frame)))
env.close()
"""
  done = headless_python(code)
  assert done.returncode == 0, done.stderr[-2000:]
  backend, *shape, std = done.stdout.split()[-5:]
  assert backend in ("egl", "osmesa") and " ".join(shape) == "(360, 480, 3)" and float(std) > 5  # a scene


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL"), reason="needs an OpenGL backend: set MUJOCO_GL (egl, osmesa)")
def test_render_shows_the_ball_moving():
  env = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0)
  qpos = render.record_qpos(env, lambda obs: torch.zeros(1, 8), steps=30)
  frames = render.render(env.mjm, qpos[[20, 30]], height=120, width=160)
  red = [np.argwhere((f[..., 0] > 150) & (f[..., 1] < 60)) for f in frames]
  assert all(len(r) > 0 for r in red)
  assert np.abs(red[0].mean(axis=0) - red[1].mean(axis=0)).max() > 2  # the ball moved across the picture


def test_a_robot_without_a_track_camera_is_followed(tmp_path, monkeypatch):
  """A robot of one's own need not carry wdodge's camera: render follows its root instead."""
  import dataclasses  # noqa: PLC0415
  import importlib.resources  # noqa: PLC0415

  from wdodge import robots  # noqa: PLC0415

  monkeypatch.setattr(robots, "ROBOTS", dict(robots.ROBOTS))
  asset = tmp_path / "ant.xml"
  xml = (importlib.resources.files("wdodge.mjcf") / "ant.xml").read_text()
  rock = '<worldbody><body name="rock" pos="4 4 0.2"><geom type="box" size="0.2 0.2 0.2"/></body>'
  asset.write_text(xml.replace('name="track"', 'name="other"').replace("<worldbody>", rock, 1))
  env = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0, robot=dataclasses.replace(robots.ANT, name="a", asset=asset))
  camera = render.view(env.mjm)
  assert isinstance(camera, mujoco.MjvCamera) and env.mjm.body(camera.trackbodyid).name == "torso"
  assert render.view(wdodge.make("DodgeBall-v0", num_worlds=1, seed=0).mjm) == "track"
  if os.environ.get("MUJOCO_GL"):
    frame = render.render(env.mjm, env.state["qpos"].numpy(), height=90, width=120)[0]
    assert frame.std() > 5  # a scene, not a blank picture


def test_the_depth_image_is_drawn_right_of_the_scene():
  """Each depth pixel becomes a block of the frame's height over its rows, coloured by viridis_r
  over [0, the largest depth of the recording]."""
  from matplotlib import colormaps  # noqa: PLC0415

  scenes = [np.full((16, 12, 3), 7 * i, dtype=np.uint8) for i in range(2)]
  depth = np.array([[[1.0, 2.0], [3.0, 4.0]], [[4.0, 4.0], [4.0, 4.0]]], dtype=np.float32)
  frames = render.beside_depth(scenes, depth)
  expected = colormaps["viridis_r"](depth / 4.0, bytes=True)[..., :3]  # (2, 2, 2, 3)
  for frame, scene, colours in zip(frames, scenes, expected, strict=True):
    assert frame.shape == (16, 12 + 16, 3)  # the panel is square, as the image, and as high as the scene
    np.testing.assert_array_equal(frame[:, :12], scene)
    np.testing.assert_array_equal(frame[:, 12:], colours.repeat(8, axis=0).repeat(8, axis=1))
  wide = render.beside_depth(scenes[:1], np.ones((1, 2, 4), dtype=np.float32))  # h 2, w 4
  assert wide[0].shape == (16, 12 + 32, 3)


def test_record_keeps_the_depth_image_the_policy_read():
  env = wdodge.make("DodgeBall-v0", 2, obs_mode="depth", depth={"resolution": (12, 10)}, seed=0)
  generator = torch.Generator().manual_seed(0)
  read = []

  def policy(obs):
    read.append(obs["depth"][1, 0].clone())
    return torch.rand(2, env.action_size, generator=generator) * 2 - 1

  qpos, depth = render.record(env, policy, steps=4, world=1)
  assert qpos.shape == (5, env.mjm.nq) and depth.shape == (5, 10, 12)
  np.testing.assert_array_equal(depth[:-1], torch.stack(read).numpy())
  np.testing.assert_array_equal(depth[-1], env.set_state(env.get_state())["depth"][1, 0].numpy())  # the last state's
  assert depth.std() > 0.1  # floor and horizon, not a blank
  state_env = wdodge.make("DodgeBall-v0", 2, seed=0)
  assert render.record(state_env, lambda obs: torch.zeros(2, 8), steps=2)[1] is None


@pytest.fixture(scope="module")
def pixel_files(tmp_path_factory):
  folder = tmp_path_factory.mktemp("pixel_render")
  pixel_high_level(folder)
  return folder


def test_a_pixel_high_level_steps_a_depth_env_of_its_camera(pixel_files):
  config = render.RenderConfig(high_checkpoint=pixel_files / "high.pt", low_checkpoint=pixel_files / "low.pt")
  env = render.make_env(config)
  assert env.depth_shape == (2, SIZE, SIZE)  # its run's env.depth: 12 x 12, two frames
  policy = render.make_policy(config, env)
  qpos, depth = render.record(env, policy, steps=3)
  assert qpos.shape == (4, env.mjm.nq) and depth.shape == (4, SIZE, SIZE)
  with pytest.raises(ValueError, match=r"high_checkpoint reads depth of shape \(2, 12, 12\); the env gives None"):
    render.make_policy(config, wdodge.make("DodgeBall-v0", num_worlds=1, seed=0))
  with pytest.raises(ValueError, match=r"checkpoint is a policy from pixels \(obs_mode 'depth'\), a feudal high level"):
    render.make_policy(render.RenderConfig(checkpoint=pixel_files / "high.pt"), env)


@pytest.mark.skipif(not os.environ.get("MUJOCO_GL"), reason="needs an OpenGL backend: set MUJOCO_GL (egl, osmesa)")
def test_the_video_of_a_pixel_high_level_shows_its_depth_beside_the_scene(pixel_files, tmp_path, monkeypatch):
  videos = {}

  def save_video(frames, path):  # the frames as main composes them, before any codec
    videos[path.stem] = np.stack(frames)
    return path

  monkeypatch.setattr(render, "save_video", save_video)
  high = ["--high-checkpoint", str(pixel_files / "high.pt"), "--low-checkpoint", str(pixel_files / "low.pt")]
  for name, args in (("pixels", high), ("still", [])):
    monkeypatch.setattr("sys.argv", ["render", "--steps", "3", "--out", str(tmp_path / f"{name}.gif"), *args])
    render.main()
  pixels = videos["pixels"]
  assert pixels.shape == (4, 360, 480 + 360, 3)  # the 12 x 12 image as a 360 x 360 panel right of the scene
  assert all(frame[:, :480].std() > 5 and frame[:, 480:].std() > 5 for frame in pixels)  # a scene, an image
  env = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0)  # the state policy: the frames as before
  before = render.render(env.mjm, render.record_qpos(env, lambda obs: torch.zeros(1, 8), steps=3))
  np.testing.assert_array_equal(videos["still"], np.stack(before))


def test_a_film_reads_each_policy_file_once(pixel_files, tmp_path, monkeypatch):
  monkeypatch.setattr(gl, "ensure", lambda: "egl")  # no frame is rendered: the loads are what is counted
  monkeypatch.setattr(render, "render", lambda mjm, qpos: [np.zeros((2, 2, 3), np.uint8)] * len(qpos))
  monkeypatch.setattr(render, "save_video", lambda frames, path: path)
  high = ["--high-checkpoint", str(pixel_files / "high.pt"), "--low-checkpoint", str(pixel_files / "low.pt")]
  monkeypatch.setattr("sys.argv", ["render", "--steps", "2", "--out", str(tmp_path / "film.gif"), *high])
  loads = count_loads(monkeypatch)
  render.main()
  assert loads == {pixel_files / "low.pt": 1, pixel_files / "high.pt": 1}  # the env's camera and the actor: one read
