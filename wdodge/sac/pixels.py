"""SAC from pixels: a small CNN over the depth frames, concatenated with the robot's state.

As in DrQ (Kostrikov et al. 2020, arXiv:2004.13649) and DrQ-v2 (Yarats et al. 2021,
arXiv:2107.09645): one encoder serves the actor and the critics; the critic's loss trains it,
the actor reads its features detached; every image of a batch is shifted at random (padded
by replicating its border, then cropped back at a random offset) on each use.
"""

import dataclasses
from typing import Literal

import torch
from torch import nn
from torch.nn import functional as F

from wdodge import robots
from wdodge.checks import as_config, check, is_int
from wdodge.envs.depth import DepthConfig
from wdodge.sac.agent import SAC, SACConfig
from wdodge.sac.pixel_replay import DepthCodec, PixelReplayBuffer
from wdodge.sac.policy import FrozenPolicy, actor_and_normalizer
from wdodge.sac.replay import Batch

MAX_PAD = 16
MAX_FEATURES = 4096


@dataclasses.dataclass(frozen=True)
class PixelConfig:
  """The pixel learner's encoder, augmentation and replay storage (read with obs_mode "depth")."""

  features: int = 50
  """Width of the encoder's output (DrQ's 50), concatenated with the state."""
  channels: int = 32
  """Filters of each conv layer."""
  shift: int = 4
  """Random-shift augmentation: pixels of replicate padding, so shifts span [-shift, shift]; 0 is off."""
  depth_dtype: Literal["uint8", "float16"] = "uint8"
  """How the replay buffer stores depth: uint8 (quantised over the camera's [near, far]) or float16."""

  def __post_init__(self):
    check(is_int(self.features) and 1 <= self.features <= MAX_FEATURES, "pixels.features",
          f"an int in [1, {MAX_FEATURES}]", self.features)  # fmt: skip
    check(is_int(self.channels) and 1 <= self.channels <= 512, "pixels.channels", "an int in [1, 512]", self.channels)
    check(is_int(self.shift) and 0 <= self.shift <= MAX_PAD, "pixels.shift", f"an int in [0, {MAX_PAD}]", self.shift)
    check(self.depth_dtype in ("uint8", "float16"), "pixels.depth_dtype", "'uint8' or 'float16'", self.depth_dtype)


def shift_images(images: torch.Tensor, dy: torch.Tensor, dx: torch.Tensor, pad: int) -> torch.Tensor:
  """images (B, C, H, W) moved by (dy, dx) (B,) int pixels each, |dy|, |dx| <= pad: out[b, :, i, j]
  = images[b, :, i + dy, j + dx], the index clamped to the image (replicate padding)."""
  b, _, h, w = images.shape
  padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")
  rows = (torch.arange(h, device=images.device) + pad)[None] + dy[:, None]  # (B, H)
  cols = (torch.arange(w, device=images.device) + pad)[None] + dx[:, None]  # (B, W)
  batch = torch.arange(b, device=images.device)[:, None, None]
  return padded[batch, :, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)  # (B, H, W, C) -> (B, C, H, W)


def random_shift(images: torch.Tensor, pad: int) -> torch.Tensor:
  """DrQ's augmentation: each image shifted by its own uniform integer (dy, dx) in [-pad, pad]^2."""
  if pad == 0:
    return images
  dy, dx = torch.randint(-pad, pad + 1, (2, images.shape[0]), device=images.device)
  return shift_images(images, dy, dx, pad)


class DepthEncoder(nn.Module):
  """Depth (B, C, H, W), metres in [near, far], to features (B, features): scaled to [-0.5, 0.5],
  three 3x3 convs (the first of stride 2), then linear, LayerNorm and tanh (DrQ's)."""

  def __init__(self, shape: tuple[int, int, int], near: float, far: float, channels: int, features: int):
    super().__init__()
    self.near, self.far = near, far
    c, h, w = shape
    self.convs = nn.Sequential(
      nn.Conv2d(c, channels, 3, stride=2), nn.ReLU(),
      nn.Conv2d(channels, channels, 3), nn.ReLU(),
      nn.Conv2d(channels, channels, 3), nn.ReLU(), nn.Flatten(),
    )  # fmt: skip
    with torch.no_grad():
      flat = self.convs(torch.zeros(1, c, h, w)).shape[1]
    self.head = nn.Sequential(nn.Linear(flat, features), nn.LayerNorm(features), nn.Tanh())

  def forward(self, depth: torch.Tensor) -> torch.Tensor:
    return self.head(self.convs((depth - self.near) / (self.far - self.near) - 0.5))


def check_pixel_config(config: SACConfig) -> None:
  """Refuses the SAC options the pixel learner lacks, naming them."""
  check(config.n_step == 1, "sac.n_step", "1 with obs_mode 'depth' (the pixel replay holds one-step transitions)",
        config.n_step)  # fmt: skip
  check(not config.fused_critic, "sac.fused_critic", "False with obs_mode 'depth'", config.fused_critic)
  check(not config.cuda_graph, "sac.cuda_graph", "False with obs_mode 'depth' (--sac.no-cuda-graph)", config.cuda_graph)
  check(not config.compile, "sac.compile", "False with obs_mode 'depth'", config.compile)
  check(not config.cuda_graph_collect, "sac.cuda_graph_collect", "False with obs_mode 'depth'",
        config.cuda_graph_collect)  # fmt: skip
  check(not config.overlap_updates, "sac.overlap_updates", "False with obs_mode 'depth'", config.overlap_updates)


class PixelSAC(SAC):
  """SAC on dict obs {"state": (B, state_size), "depth": (B, C, H, W)}: the networks read
  [encoder(shift(depth)), normalised state]. The critic optimiser steps the encoder too; the
  observation normaliser covers the state alone."""

  def __init__(
    self,
    state_size: int,
    depth_shape: tuple[int, int, int],
    depth_range: tuple[float, float],
    action_size: int,
    config: SACConfig,
    pixels: PixelConfig,
    device: torch.device | str,
  ):
    check_pixel_config(config)
    self.state_size, self.depth_shape, self.pixels = state_size, tuple(depth_shape), pixels
    self._depth_range = depth_range
    super().__init__(pixels.features + state_size, action_size, config, device)

  def _build_networks(self) -> None:
    super()._build_networks()
    pixels = self.pixels
    self.encoder = DepthEncoder(self.depth_shape, *self._depth_range, pixels.channels, pixels.features).to(self.device)

  def _norm_size(self) -> int:
    return self.state_size

  def _critic_modules(self) -> list[nn.Module]:
    return [self.critic, self.encoder]

  def normalize(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    return super().normalize(obs["state"])

  def observe(self, obs: dict[str, torch.Tensor], mask: torch.Tensor | None = None) -> None:
    super().observe(obs["state"], mask)

  def encode(self, obs: dict[str, torch.Tensor], augment: bool) -> torch.Tensor:
    """The networks' input (B, features + state_size) for dict obs."""
    depth = random_shift(obs["depth"], self.pixels.shift) if augment else obs["depth"]
    return torch.cat([self.encoder(depth), self.normalize(obs)], dim=-1)

  @torch.no_grad()
  def act(self, obs: dict[str, torch.Tensor], deterministic: bool = False) -> torch.Tensor:
    x = self.encode(obs, augment=False)
    return self.actor.mode(x) if deterministic else self.actor.sample(x)[0]

  def _inputs(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    obs = self.encode(batch.obs, augment=True)
    with torch.no_grad():  # the target's input, as DrQ-v2: no gradient to the encoder
      next_obs = self.encode(batch.next_obs, augment=True)
    return obs, next_obs, obs.detach()  # the actor's loss leaves the encoder alone

  def policy_tensors(self) -> list[torch.Tensor]:
    return super().policy_tensors() + [t.detach() for t in self.encoder.state_dict().values()]

  def policy_state_dict(self) -> dict:
    encoder = {"encoder": self.encoder.state_dict(), "depth_shape": self.depth_shape}
    return {**super().policy_state_dict(), **encoder, "depth_range": (self.encoder.near, self.encoder.far)}

  def load_state_dict(self, state: dict) -> None:
    self.encoder.load_state_dict(state["encoder"])
    super().load_state_dict(state)


class FrozenPixelPolicy(FrozenPolicy):
  """A pixel-trained actor for acting: dict obs {"state": (B, state_size), "depth": (B, C, H, W)}
  -> actions (B, action_size), through its saved encoder (no augmentation); eval mode, no gradients."""

  def __init__(self, actor, obs_norm, encoder: DepthEncoder, depth_shape: tuple[int, int, int],
               deterministic: bool = True, trained_config=None):  # fmt: skip
    super().__init__(actor, obs_norm, deterministic, trained_config)
    self.encoder, self.depth_shape = encoder, tuple(depth_shape)
    self.requires_grad_(False)
    self.eval()

  @classmethod
  def from_state(cls, state: dict, deterministic: bool, trained_config: dict | None) -> "FrozenPixelPolicy":
    """From a PixelSAC's policy_state_dict (a train_high run's policy.pt with --env.obs-mode depth)."""
    conv, head = state["encoder"]["convs.0.weight"], state["encoder"]["head.0.weight"]
    near_far = state.get("depth_range") or _trained_camera_range(trained_config or {})
    shape = tuple(state["depth_shape"])
    encoder = DepthEncoder(shape, *near_far, channels=conv.shape[0], features=head.shape[0])
    encoder.load_state_dict(state["encoder"])
    actor, obs_norm = actor_and_normalizer(state, state["obs_size"] - head.shape[0])
    return cls(actor, obs_norm, encoder, shape, deterministic, trained_config)

  @property
  def state_size(self) -> int:
    return self.obs_size - self.encoder.head[0].out_features

  @property
  def depth_config(self) -> DepthConfig:
    """The depth obs its run trained on (its env.depth), for an env that feeds it the same."""
    env = self.trained_config.get("env")
    depth = env.get("depth") if isinstance(env, dict) else None
    return as_config(depth, DepthConfig, "depth") if isinstance(depth, dict) else DepthConfig()

  @torch.no_grad()
  def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
    state = obs["state"] if self.obs_norm is None else self.obs_norm(obs["state"])
    x = torch.cat([self.encoder(obs["depth"]), state], dim=-1)
    return self.actor.mode(x) if self.deterministic else self.actor.sample(x)[0]


def _trained_camera_range(trained_config: dict) -> tuple[float, float]:
  """(near, far) of the camera of the robot a run trained on (files that record no depth_range)."""
  env = trained_config.get("env")
  camera = robots.get(env.get("robot", "ant") if isinstance(env, dict) else "ant").camera
  return camera.near, camera.far


def depth_range(env) -> tuple[float, float]:
  """The (near, far) clip (m) of a depth env's camera."""
  camera = env.robot.camera
  return camera.near, camera.far


def pixel_agent(env, action_size: int, config: SACConfig, pixels: PixelConfig) -> tuple[PixelSAC, PixelReplayBuffer]:
  """The PixelSAC over a depth env's {state, depth} obs and its compact replay buffer."""
  near_far = depth_range(env)
  uint8_motion = env.config.depth.motion and pixels.depth_dtype == "uint8"
  accepted = "'float16' with depth.motion (uint8 holds [near, far], not a frame difference)"
  check(not uint8_motion, "pixels.depth_dtype", accepted, pixels.depth_dtype)
  agent = PixelSAC(env.state_size, env.depth_shape, near_far, action_size, config, pixels, env.device)
  codec = DepthCodec(pixels.depth_dtype, *near_far)
  replay = PixelReplayBuffer(config.buffer_size, env.state_size, env.depth_shape, action_size, codec, env.device)
  return agent, replay
