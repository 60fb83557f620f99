"""Circular replay buffer of preallocated tensors on the env's device."""

import os
from typing import NamedTuple

import torch


class Batch(NamedTuple):
  """A batch of transitions; every field has leading size B."""

  obs: torch.Tensor  # (B, obs_size)
  action: torch.Tensor  # (B, action_size)
  reward: torch.Tensor  # (B,)
  next_obs: torch.Tensor  # (B, obs_size)
  bootstrap: torch.Tensor  # (B,) 0.0 where next_obs is terminal, else 1.0


def check_fits(rows: int, row_bytes: int, device: torch.device) -> None:
  """Refuses a buffer larger than the device's whole memory (a typo such as 2**40), which
  torch's allocator would refuse with a traceback; what merely does not fit now is its to say."""
  if device.type == "cuda":
    total = torch.cuda.get_device_properties(device).total_memory
  else:
    total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
  if rows * row_bytes > total:
    raise ValueError(f"capacity must be at most {total // row_bytes - 1:,} transitions on {device} ({row_bytes} "
                     f"bytes each, {total / 2**30:.1f} GiB in all; sac.buffer_size of the training scripts), "
                     f"got {rows - 1:,}")  # fmt: skip


class ReplayBuffer:
  """Fixed-capacity FIFO of transitions, written a batch of worlds at a time.

  Inserts take a row mask and never leave the device: masked-out rows are written to a
  scratch row past the end, the write position and fill level are device tensors, so a
  step of thousands of worlds costs one index_copy_ per field and no host sync.
  Storage (capacity + 1 rows, the last one scratch):
    obs, next_obs: (capacity + 1, obs_size); action: (capacity + 1, action_size);
    reward, bootstrap: (capacity + 1,)
  """

  def __init__(self, capacity: int, obs_size: int, action_size: int, device: torch.device | str):
    if capacity < 1:
      raise ValueError(f"capacity must be >= 1, got {capacity}")
    self.capacity = capacity
    self.device = torch.device(device)
    rows = capacity + 1
    check_fits(rows, (2 * obs_size + action_size + 2) * 4, self.device)
    self.storage = {
      "obs": torch.zeros(rows, obs_size, device=self.device),
      "action": torch.zeros(rows, action_size, device=self.device),
      "reward": torch.zeros(rows, device=self.device),
      "next_obs": torch.zeros(rows, obs_size, device=self.device),
      "bootstrap": torch.zeros(rows, device=self.device),
    }
    self.ptr = torch.zeros((), dtype=torch.long, device=self.device)
    self.size = torch.zeros((), dtype=torch.long, device=self.device)
    self._window: tuple[torch.Tensor, torch.Tensor] | None = None  # hold_out's (ptr, size) at the last freeze
    self._held_out = 0

  def __len__(self) -> int:
    return int(self.size)  # host sync: for logging and checks, not the hot loop

  def add(
    self,
    obs: torch.Tensor,
    action: torch.Tensor,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    bootstrap: torch.Tensor,
    mask: torch.Tensor | None = None,
  ) -> None:
    """Appends the rows of a batch of N transitions where mask (N,) is true.

    obs, next_obs: (N, obs_size); action: (N, action_size); reward, bootstrap: (N,).
    Tensors are copied, so they may alias env buffers.
    """
    self._add({"obs": obs, "action": action, "reward": reward, "next_obs": next_obs, "bootstrap": bootstrap}, mask)

  def _add(self, fields: dict[str, torch.Tensor], mask: torch.Tensor | None) -> None:
    """Writes each storage field's rows (N, ...) where mask (N,) is true."""
    n = fields["reward"].shape[0]
    if n > self.capacity:
      raise ValueError(f"a batch of {n} transitions does not fit a capacity of {self.capacity}")
    if mask is None:
      mask = torch.ones(n, dtype=torch.bool, device=self.device)
    offsets = torch.cumsum(mask.long(), 0) - 1
    rows = torch.where(mask, (self.ptr + offsets) % self.capacity, self.capacity)
    for name, value in fields.items():
      self.storage[name].index_copy_(0, rows, value.to(self.storage[name].dtype))
    added = mask.long().sum()
    self.ptr.copy_((self.ptr + added) % self.capacity)
    self.size.copy_(torch.clamp(self.size + added, max=self.capacity))

  def sample(self, batch_size: int) -> Batch:
    """Draws batch_size transitions uniformly with replacement (torch's global RNG).

    The buffer must hold at least one transition.
    """
    idx = self._sample_rows(batch_size)
    return Batch(**{name: value[idx] for name, value in self.storage.items()})

  def _sample_rows(self, batch_size: int) -> torch.Tensor:
    # A 62-bit draw modulo the fill level: uniform up to a 2^-30 bias, with no host sync.
    draws = torch.randint(0, 2**62, (batch_size,), device=self.device)
    if self._window is not None:
      return window_rows(draws, *self._window, self.capacity, self._held_out)
    return draws % self.size.clamp(min=1)

  def hold_out(self, rows: int) -> None:
    """From here on, sample only the rows written by the last freeze(), less the oldest of them
    that the next ``rows`` writes from there overwrite once the ring wraps: what a collection
    step running beside the updates (wdodge.sac.overlap) cannot be writing. Call it before a
    captured update (wdodge.sac.graphed) is recorded: the graph keeps the path it saw."""
    if not 1 <= rows < self.capacity:
      raise ValueError(f"rows must be in [1, capacity ({self.capacity:,})), got {rows}")
    self._window = (self.ptr.clone(), self.size.clone())
    self._held_out = rows

  def freeze(self) -> None:
    """Fixes hold_out's window at the current write position and fill level (device copies)."""
    if self._window is not None:
      self._window[0].copy_(self.ptr)
      self._window[1].copy_(self.size)

  def state_dict(self) -> dict[str, torch.Tensor]:
    """The filled rows (in storage order) and the write position, as compact CPU copies:
    torch.save of a slice would write the whole preallocated storage."""
    filled = len(self)
    state = {name: value[:filled].to("cpu", copy=True) for name, value in self.storage.items()}
    state.update(ptr=self.ptr.to("cpu", copy=True), size=self.size.to("cpu", copy=True))
    return state

  def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
    filled = int(state["size"])
    if filled > self.capacity:
      raise ValueError(f"saved buffer holds {filled} transitions, more than capacity {self.capacity}")
    for name, value in self.storage.items():
      value[:filled].copy_(state[name])  # copy_ moves across devices
    self.ptr.copy_(state["ptr"] % self.capacity)
    self.size.copy_(state["size"])


def window_rows(
  draws: torch.Tensor, ptr: torch.Tensor, size: torch.Tensor, capacity: int, held_out: int
) -> torch.Tensor:
  """Rows for draws (B,) (int64 >= 0), uniform over the ``size`` rows of a ring of ``capacity``
  last written before ``ptr``, less the oldest ones that the next ``held_out`` writes from
  ``ptr`` overwrite (rows [ptr, ptr + held_out) mod capacity). ptr, size: device scalars."""
  skip = (size + held_out - capacity).clamp(min=0)  # the oldest rows the next writes reach
  count = (size - skip).clamp(min=1)
  return (ptr - size + skip + draws % count) % capacity
