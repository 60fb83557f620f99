"""Replay of dict obs {state, depth} on the device, depth stored compactly (uint8 or float16).

At 32x32 depth a float32 frame is 4 KiB against ~100 bytes of state: two of them per
transition dominate the buffer. uint8 over the camera's [near, far] keeps the error within
(far - near) / 510 (10 mm for the default 0.05-10 m camera) at a quarter of the memory.
"""

import math

import torch

from wdodge.checks import check
from wdodge.sac.replay import Batch, ReplayBuffer, check_fits

UINT8_MAX = 255


class DepthCodec:
  """Depth (m) to its stored form and back: uint8 codes of [near, far] in 255 equal steps
  (values outside clamp to the range: dropout's zeros read near), or float16 as it is."""

  def __init__(self, dtype: str, near: float, far: float):
    check(dtype in ("uint8", "float16"), "depth_dtype", "'uint8' or 'float16'", dtype)
    self.dtype = torch.uint8 if dtype == "uint8" else torch.float16
    self.near, self.far = near, far

  @property
  def max_error(self) -> float:
    """The largest |decode(encode(d)) - d| (m) for d in [near, far] (uint8: half a step; float16:
    half a unit in the last place at far, 2^-11 relative)."""
    if self.dtype == torch.uint8:
      return (self.far - self.near) / (2 * UINT8_MAX)
    return 2.0 ** (math.floor(math.log2(self.far)) - 11)

  def encode(self, depth: torch.Tensor) -> torch.Tensor:
    if self.dtype == torch.float16:
      return depth.to(torch.float16)
    scaled = (depth - self.near) * (UINT8_MAX / (self.far - self.near))
    return scaled.round().clamp(0, UINT8_MAX).to(torch.uint8)

  def decode(self, stored: torch.Tensor) -> torch.Tensor:
    if self.dtype == torch.float16:
      return stored.float()
    return stored.float() * ((self.far - self.near) / UINT8_MAX) + self.near


class PixelReplayBuffer(ReplayBuffer):
  """ReplayBuffer whose obs are dicts: "obs" and "next_obs" hold the state, "depth" and
  "next_depth" the coded frames. Storage (capacity + 1 rows, the last one scratch):
    obs, next_obs: (capacity + 1, state_size) float32; depth, next_depth: (capacity + 1, C, H, W)
    uint8 or float16; action: (capacity + 1, action_size); reward, bootstrap: (capacity + 1,)
  """

  def __init__(
    self,
    capacity: int,
    state_size: int,
    depth_shape: tuple[int, int, int],
    action_size: int,
    codec: DepthCodec,
    device: torch.device | str,
  ):
    self.codec = codec
    frame = (codec.dtype.itemsize, *depth_shape)
    check_fits(capacity + 1, 2 * math.prod(frame) + (2 * state_size + action_size + 2) * 4, torch.device(device))
    super().__init__(capacity, state_size, action_size, device)
    rows = capacity + 1
    for name in ("depth", "next_depth"):
      self.storage[name] = torch.zeros(rows, *depth_shape, dtype=codec.dtype, device=self.device)

  @property
  def bytes_per_transition(self) -> int:
    """Device memory a transition takes, every field counted."""
    return sum(value[0].numel() * value.element_size() for value in self.storage.values())

  def add(self, obs, action, reward, next_obs, bootstrap, mask=None) -> None:
    """As ReplayBuffer.add, obs and next_obs dicts of "state" (N, state_size) and "depth" (N, C, H, W)."""
    self._add({
      "obs": obs["state"], "depth": self.codec.encode(obs["depth"]), "action": action, "reward": reward,
      "next_obs": next_obs["state"], "next_depth": self.codec.encode(next_obs["depth"]), "bootstrap": bootstrap,
    }, mask)  # fmt: skip

  def sample(self, batch_size: int) -> Batch:
    """A Batch whose obs and next_obs are dicts of "state" and "depth" (float32, decoded)."""
    rows = self._sample_rows(batch_size)
    s = self.storage
    return Batch(
      obs={"state": s["obs"][rows], "depth": self.codec.decode(s["depth"][rows])},
      action=s["action"][rows],
      reward=s["reward"][rows],
      next_obs={"state": s["next_obs"][rows], "depth": self.codec.decode(s["next_depth"][rows])},
      bootstrap=s["bootstrap"][rows],
    )


def memory_report(replay: PixelReplayBuffer) -> str:
  """One line: the bytes a transition takes (its depth's share) and the buffer's total."""
  per = replay.bytes_per_transition
  depth = sum(replay.storage[name][0].numel() * replay.storage[name].element_size() for name in ("depth", "next_depth"))
  total = per * replay.capacity / 2**20
  dtype = str(replay.codec.dtype).removeprefix("torch.")
  return (f"replay: {per:,} bytes per transition ({depth:,} of them depth as {dtype}), "
          f"{total:,.1f} MiB for {replay.capacity:,} transitions on {replay.device}")  # fmt: skip
