"""Atomic checkpoint files, the previous one kept beside the latest, and the RNG state that
goes in them."""

import contextlib
import os
import pickle
from pathlib import Path

import torch

from wdodge.sac import distributed


class CheckpointError(RuntimeError):
  """A checkpoint file that cannot be read (missing, empty, truncated or corrupt)."""


@contextlib.contextmanager
def blame(argument: str, error: type[ValueError] = ValueError):
  """Names the argument that gave a checkpoint in the error of reading or fitting it: the
  user learns which of several files is wrong."""
  try:
    yield
  except (CheckpointError, FileNotFoundError, ValueError) as cause:
    raise error(f"{argument}: {cause}") from cause


def previous(path: str | os.PathLike) -> Path:
  """Where save_atomic(..., keep_previous=True) keeps the file path held before:
  checkpoint.pt -> checkpoint.prev.pt."""
  path = Path(path)
  return path.with_suffix(".prev" + path.suffix)


def save_atomic(state: dict, path: str | os.PathLike, keep_previous: bool = False) -> None:
  """Writes state to path so that a reader (or a run killed mid-write) never sees a torn file.

  The state goes to a temporary file in the same directory, is flushed to disk, and then
  replaces path in one rename. With keep_previous, the file path held before becomes
  previous(path), also in one rename, through a hard link: at every moment path and
  previous(path) are each a complete checkpoint (or absent). Where the file system has no
  hard links, path itself is renamed, and for a moment only previous(path) exists.
  """
  path = Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  tmp = path.with_name(path.name + ".tmp")
  with open(tmp, "wb") as f:
    torch.save(state, f)
    f.flush()
    os.fsync(f.fileno())
  if keep_previous and path.exists():
    prev = previous(path)
    prev_tmp = prev.with_name(prev.name + ".tmp")
    prev_tmp.unlink(missing_ok=True)
    try:
      os.link(path, prev_tmp)
      os.replace(prev_tmp, prev)
    except OSError:  # no hard links here (some network and FUSE file systems)
      os.replace(path, prev)
  os.replace(tmp, path)


def load(path: str | os.PathLike) -> dict:
  """Reads a checkpoint onto the CPU; tensors are moved where they are loaded into.

  mmap keeps a large replay buffer out of memory until it is copied. A file that torch
  cannot read raises CheckpointError naming it (FileNotFoundError if there is none).
  """
  path = Path(path)
  if path.is_dir():
    raise CheckpointError(f"checkpoint {path} is a directory: name its policy.pt or checkpoint.pt")
  size = path.stat().st_size
  if size == 0:
    raise CheckpointError(f"checkpoint {path} is empty (0 bytes)")
  try:
    return torch.load(path, map_location="cpu", weights_only=True, mmap=True)
  except (RuntimeError, OSError, ValueError, EOFError, pickle.UnpicklingError):  # zip reader, mmap, unpickler
    message = f"checkpoint {path} ({size:,} bytes) is truncated or corrupt: torch.load cannot read it"
    raise CheckpointError(message) from None


def rng_state() -> dict[str, object]:
  """Torch's global RNG states (CPU and every CUDA device; a torchrun rank's own device alone,
  since reading another's would open a CUDA context there): all the learner draws from."""
  state: dict[str, object] = {"torch": torch.get_rng_state()}
  if torch.cuda.is_available() and distributed.launched():
    state["cuda_rank"] = torch.cuda.get_rng_state(torch.cuda.current_device())
  elif torch.cuda.is_available():
    state["cuda"] = torch.cuda.get_rng_state_all()
  return state


def set_rng_state(state: dict[str, object]) -> None:
  torch.set_rng_state(state["torch"])
  if "cuda_rank" in state and torch.cuda.is_available():
    torch.cuda.set_rng_state(state["cuda_rank"], torch.cuda.current_device())
  elif "cuda" in state and torch.cuda.is_available():
    torch.cuda.set_rng_state_all(state["cuda"])
