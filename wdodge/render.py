"""Videos of one world: record its qpos on the device, render with MuJoCo's renderer.

    MUJOCO_GL=egl python -m wdodge.render --policy still --out runs/still.mp4

Rendering needs an OpenGL context: ``MUJOCO_GL=egl`` on a GPU machine, ``osmesa`` on a
CPU one (Debian's libosmesa6); unset, without a display, one of them is chosen (wdodge.gl).
Videos are .mp4 when imageio-ffmpeg is installed, else .gif.

A feudal high level trained from pixels (train_high --env.obs-mode depth) steps an env of
obs_mode "depth" with its run's camera config (as wdodge.eval does), fed the dict obs; its
video shows the depth image it read beside the scene.
"""

import atexit
import dataclasses
import pathlib
import weakref
from collections.abc import Callable
from typing import TYPE_CHECKING, Literal

import mujoco
import numpy as np
import torch
import tyro

from wdodge import gl
from wdodge.checks import check, check_counts, creatable, is_seed
from wdodge.envs import BatchedEnv, TaskId, make, observation_fields, partial_tasks, task_fields
from wdodge.sac.checkpoint import blame

if TYPE_CHECKING:
  from wdodge.eval import PolicyFiles

Policy = Callable[[torch.Tensor | dict[str, torch.Tensor]], torch.Tensor]  # the dict: obs_mode "depth"


def record(env: BatchedEnv, policy: Policy, steps: int, world: int = 0) -> tuple[np.ndarray, np.ndarray | None]:
  """Steps every world with ``policy``; returns world ``world``'s qpos (steps + 1, nq) and, on an
  env of obs_mode "depth", the newest depth frame of its obs (steps + 1, H, W) (m), else None."""
  qpos, depth = [], []

  def keep(obs):
    qpos.append(env.state["qpos"][world].clone())
    if isinstance(obs, dict):  # a copy: the obs buffers are refilled two steps on
      depth.append(obs["depth"][world, 0].clone())

  obs = env.reset()
  keep(obs)
  for _ in range(steps):
    obs, *_ = env.step(policy(obs))
    keep(obs)
  return torch.stack(qpos).cpu().numpy(), (torch.stack(depth).cpu().numpy() if depth else None)


def record_qpos(env: BatchedEnv, policy: Policy, steps: int, world: int = 0) -> np.ndarray:
  """Steps every world with ``policy`` and returns world ``world``'s qpos, (steps + 1, nq)."""
  return record(env, policy, steps, world)[0]


def view(mjm: mujoco.MjModel) -> str | mujoco.MjvCamera:
  """The robot's camera named track, else a camera like it that follows the robot's root,
  so a robot of one's own renders too. The root is the top body with the largest subtree: a
  ball or a static obstacle is one body, a robot many."""
  if mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_CAMERA, "track") >= 0:
    return "track"
  camera = mujoco.MjvCamera()
  sizes = np.bincount(mjm.body_rootid[1:], minlength=mjm.nbody)
  camera.type, camera.trackbodyid = mujoco.mjtCamera.mjCAMERA_TRACKING, int(np.argmax(sizes))
  camera.distance, camera.elevation, camera.azimuth = 9.0, -45.0, 90.0  # about the ant's track camera
  return camera


class FrameRenderer:
  """A MuJoCo renderer kept open over calls, for envs rendered every step: each new one
  makes a GL context (0.4 s a frame on osmesa, against 0.09 s reused). ``close()`` frees it."""

  def __init__(self, mjm: mujoco.MjModel, height: int = 360, width: int = 480, camera=None):
    gl.ensure()  # a clear NoOpenGL, never MuJoCo's FatalError (or, the second time, an abort)
    self.mjm = mjm
    self.camera = view(mjm) if camera is None else camera
    self._data = mujoco.MjData(mjm)
    self._renderer = mujoco.Renderer(mjm, height, width)
    # An owner that never calls close() (an env left open) would free the GL context during
    # interpreter teardown, after the GL library is gone (osmesa prints tracebacks): free it at
    # exit, before the EGL display is terminated (an atexit hook of mujoco.egl's, registered
    # earlier: atexit runs the latest first; weakref.finalize's own hook may be older).
    self._close = weakref.finalize(self, self._renderer.close)
    self._close.atexit = False
    atexit.register(self._close)

  def __call__(self, qpos: np.ndarray) -> list[np.ndarray]:
    """One RGB frame (height, width, 3) per row of ``qpos``."""
    frames = []
    for q in qpos:
      self._data.qpos[:] = q
      mujoco.mj_forward(self.mjm, self._data)
      self._renderer.update_scene(self._data, camera=self.camera)
      frames.append(self._renderer.render().copy())
    return frames

  def close(self) -> None:
    self._close()  # once: a later call does nothing
    atexit.unregister(self._close)

  def __enter__(self):
    return self

  def __exit__(self, *exc):
    self.close()


def render(mjm: mujoco.MjModel, qpos: np.ndarray, height: int = 360, width: int = 480, camera=None):
  """One RGB frame (height, width, 3) per row of ``qpos``, from ``camera`` (a name or an
  MjvCamera; None: ``view(mjm)``)."""
  with FrameRenderer(mjm, height, width, camera) as renderer:
    return renderer(qpos)


def beside_depth(frames: list[np.ndarray], depth: np.ndarray) -> list[np.ndarray]:
  """Each frame (H, W, 3) with its depth image (``depth`` (F, h, w), m) to its right: scaled to
  H rows by nearest pixel, coloured as eval's depth strip (viridis_r over [0, the largest
  depth recorded]: near is yellow, far purple), one scale for every frame."""
  from matplotlib import colormaps  # noqa: PLC0415  (only depth videos need it)

  height, (h, w) = frames[0].shape[0], depth.shape[1:]
  width = max(8, round(height * w / h / 8) * 8)  # a multiple of 8: the mp4's macro block
  rows, cols = np.arange(height) * h // height, np.arange(width) * w // width
  scale = max(float(depth.max()), 1e-6)
  panels = colormaps["viridis_r"](depth[:, rows][:, :, cols] / scale, bytes=True)[..., :3]
  return [np.concatenate([frame, panel], axis=1) for frame, panel in zip(frames, panels, strict=True)]


def save_video(frames: list[np.ndarray], path: pathlib.Path, fps: int = 20) -> pathlib.Path:
  """Writes ``frames`` to ``path``; falls back to a .gif where no ffmpeg is installed."""
  import imageio.v3 as iio  # noqa: PLC0415  (only videos need it)

  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  if path.suffix.lower() == ".mp4":
    try:
      import imageio_ffmpeg  # noqa: F401, PLC0415
    except ImportError:
      path = path.with_suffix(".gif")
  if path.suffix.lower() == ".gif":
    iio.imwrite(path, np.stack(frames), duration=1000 / fps, loop=0)
  else:
    # imageio-ffmpeg's default macro block of 16 would resize the default 480x360 to 368 rows;
    # 8 divides both and keeps the even sizes that yuv420p players need.
    iio.imwrite(path, np.stack(frames), fps=fps, macro_block_size=8)
  return path


@dataclasses.dataclass(frozen=True)
class RenderConfig:
  task: TaskId = "DodgeBall-v0"
  """Task to film."""
  robot: str = "ant"
  """The robot (wdodge.robots), filmed by its camera named track, else one following its root."""
  policy: Literal["random", "still"] = "still"
  """random: uniform actions; still: zero torques (when no checkpoint is given)."""
  checkpoint: pathlib.Path | None = None
  """policy.pt of a flat SAC run on the task's obs: train_e2e (DodgeBall-v0), pretrain_low (Direction-v0)."""
  high_checkpoint: pathlib.Path | None = None
  """policy.pt of a train_high run: the feudal agent on DodgeBall-v0 (with low_checkpoint). One
  from pixels (--env.obs-mode depth) steps a depth env of its run's camera, its image beside the scene."""
  low_checkpoint: pathlib.Path | None = None
  """policy.pt of the pretrain_low run the high level was trained over."""
  k: int = 5
  """Env steps each subgoal of the feudal agent is held: as in its training (train_high's default is 5)."""
  partial: bool = False
  """The dodge-ball tasks with the partially observed ball (as the policy was trained)."""
  steps: int = 300
  """Env steps to film (20 frames per simulated second)."""
  out: pathlib.Path = pathlib.Path("runs/rollout.mp4")
  """Video path (.mp4 or .gif)."""
  device: str = "cpu"
  """Device the env steps on."""
  seed: int = 0
  """Env seed."""

  def __post_init__(self):
    check_counts(self, "k", "steps")
    check(self.policy in ("random", "still"), "policy", "'random' or 'still'", self.policy)
    observation_fields(self.task, self.partial)
    # before the rollout, whose frames an unknown suffix would lose at the end
    check(pathlib.Path(self.out).suffix.lower() in (".mp4", ".gif") and creatable(self.out, folder=False), "out",
          "a file path ending in .mp4 or .gif, in a folder that is or can be made", str(self.out))  # fmt: skip
    check(is_seed(self.seed), "seed", "an int in [0, 2**32)", self.seed)


def make_env(config: RenderConfig, files: "PolicyFiles | None" = None) -> BatchedEnv:
  """One world of the task: of obs_mode "depth" and its run's camera config where the high
  level was trained from pixels (wdodge.eval.env_fields), else the state obs. ``files``: the
  film's policies, read once, that make_policy is given too (None: read here)."""
  from wdodge.eval import PolicyFiles, env_fields  # noqa: PLC0415  (as the policies' modules: loaded when a film starts)

  fields = {"robot": config.robot, **observation_fields(config.task, config.partial)}
  if config.high_checkpoint is not None:
    with blame("high_checkpoint"):
      fields |= env_fields((files or PolicyFiles(config.device)).policy(config.high_checkpoint))
  return make(config.task, num_worlds=1, device=config.device, seed=config.seed, **fields)


def make_policy(config: RenderConfig, env: BatchedEnv, files: "PolicyFiles | None" = None) -> Policy:
  """The film's policy; ``files``: its policies as make_env read them (None: read here)."""
  from wdodge.eval import PolicyFiles  # noqa: PLC0415
  from wdodge.feudal import FeudalPolicy, feudal_use  # noqa: PLC0415

  files = files or PolicyFiles(env.device)

  if (config.high_checkpoint is None) != (config.low_checkpoint is None):
    raise ValueError("high_checkpoint and low_checkpoint go together (the feudal agent)")
  if config.high_checkpoint is not None:
    if config.task not in partial_tasks():
      raise ValueError(f"the feudal agent plays the dodge-ball tasks, got task {config.task!r}")
    high = _policy_for(env, config, "high_checkpoint", files)
    with blame("low_checkpoint"):
      low = files.low(config.low_checkpoint, env.state_size, env.robot)
    used = {**feudal_use(config.k, config.low_checkpoint), "env.partial": config.partial, **task_fields(config.task)}
    high.warn_if_used_otherwise(config.high_checkpoint, used)
    return FeudalPolicy(high, low, config.k)
  if config.checkpoint is not None:
    flat = _policy_for(env, config, "checkpoint", files)
    if config.task in partial_tasks():
      flat.warn_if_used_otherwise(config.checkpoint, {"env.partial": config.partial, **task_fields(config.task)})
    return flat
  if config.policy == "random":
    return lambda obs: torch.rand(1, env.action_size, device=env.device) * 2 - 1
  return lambda obs: torch.zeros(1, env.action_size, device=env.device)


def _policy_for(env: BatchedEnv, config: RenderConfig, name: str, files: "PolicyFiles"):
  from wdodge.eval import check_pixel_policy  # noqa: PLC0415
  from wdodge.feudal import check_subgoal_action_size  # noqa: PLC0415
  from wdodge.sac.pixels import FrozenPixelPolicy  # noqa: PLC0415

  with blame(name):
    policy = files.policy(getattr(config, name))
  if isinstance(policy, FrozenPixelPolicy):
    if name != "high_checkpoint":
      raise ValueError(f"{name} is a policy from pixels (obs_mode 'depth'), a feudal high level: render it "
                       "through --high-checkpoint and --low-checkpoint")  # fmt: skip
    with blame(name):
      check_pixel_policy(policy, "feudal", env)
    if env.depth_shape != policy.depth_shape:
      raise ValueError(f"{name} reads depth of shape {policy.depth_shape}; the env gives {env.depth_shape} "
                       "(make_env builds the depth env of its run's camera)")  # fmt: skip
  elif policy.obs_size != env.obs_size:
    has = f"{config.task} ({config.robot}) has {env.obs_size}"
    raise ValueError(f"{name} takes obs of size {policy.obs_size}; {has}: was it trained on another task or robot?")
  if name == "high_checkpoint":
    with blame(name):
      check_subgoal_action_size(policy.action_size)
  elif policy.action_size != env.action_size:
    raise ValueError(f"{name} outputs {policy.action_size} actions; the {config.robot} takes {env.action_size} "
                     "(a train_high policy plays through --high-checkpoint and --low-checkpoint)")  # fmt: skip
  return policy


def main():
  config = tyro.cli(RenderConfig)
  try:  # a wrong argument or a machine without OpenGL, not a bug: its message, no traceback
    gl.ensure()  # before anything is built: a machine without OpenGL learns it at once
    from wdodge.eval import PolicyFiles  # noqa: PLC0415

    files = PolicyFiles(config.device)  # make_env reads a high level's camera from it, make_policy its actor
    env = make_env(config, files)
    policy = make_policy(config, env, files)
  except (ValueError, gl.NoOpenGL) as error:
    raise SystemExit(f"wdodge.render: error: {error}") from None
  qpos, depth = record(env, policy, config.steps)
  frames = render(env.mjm, qpos)
  path = save_video(frames if depth is None else beside_depth(frames, depth), config.out)
  print(f"wrote {path} ({len(qpos)} frames{'' if depth is None else ', the depth image on the right'})")


if __name__ == "__main__":
  main()
