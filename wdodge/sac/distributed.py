"""Data-parallel SAC over the ranks of a torch.distributed process group (torchrun).

Every rank steps its own worlds into its own replay buffer and samples its own batch; the
ranks hold one agent: the same initial weights (broadcast from rank 0), gradients averaged
across ranks before every optimiser step, and observation-normaliser moments summed across
ranks before they are merged, so parameters, temperature and statistics stay identical on
every rank and an update of N ranks is one update on the union of their N batches.

Gradients are averaged by one all_reduce of the flattened gradients per optimiser step
rather than by DistributedDataParallel: SAC takes three optimiser steps per update, the
actor's loss backpropagates through the critics without training them, and it computes its
gradients with torch.autograd.grad, none of which DDP's backward hooks serve. A plain
all_reduce on the current stream is also what a captured CUDA graph can hold (NCCL
collectives are capturable), so the graphed update stays one graph.

Without a process group (no torchrun) every function here is the identity: single-process
training runs exactly the code it ran before.
"""

import os
from collections.abc import Callable, Iterable
from typing import TypeVar

import numpy as np
import torch
import torch.distributed as dist

T = TypeVar("T")


def launched() -> bool:
  """Whether this process was started by torchrun (or another launcher setting WORLD_SIZE)."""
  return "WORLD_SIZE" in os.environ


def active() -> bool:
  """Whether a process group of more than one rank is running."""
  return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def rank() -> int:
  return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0


def world_size() -> int:
  return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def init(device: str) -> torch.device:
  """The device of this rank, after starting the process group where torchrun launched us.

  Under torchrun a CUDA device (cuda or cuda:N) becomes cuda:LOCAL_RANK with NCCL; any other
  device is used as given, with gloo. Without torchrun: torch.device(device), no group.
  """
  requested = torch.device(device)
  if not launched():
    return requested
  if requested.type == "cuda":
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if local >= torch.cuda.device_count():
      raise ValueError(f"device 'cuda' under torchrun needs a GPU per local rank: LOCAL_RANK {local} but "
                       f"{torch.cuda.device_count()} CUDA device(s) visible")  # fmt: skip
    requested = torch.device("cuda", local)
    torch.cuda.set_device(requested)
  if not dist.is_initialized():
    backend = "nccl" if requested.type == "cuda" else "gloo"
    dist.init_process_group(backend, device_id=requested if requested.type == "cuda" else None)
  return requested


def shutdown() -> None:
  """Ends the process group, if one was started."""
  if dist.is_available() and dist.is_initialized():
    dist.destroy_process_group()


def rank_seed(seed: int) -> int:
  """This rank's seed (env worlds, exploration, replay sampling): seed itself on rank 0, so
  that one rank is the single-process run; a distinct stream of (seed, rank) on the others."""
  r = rank()
  return seed if r == 0 else int(np.random.SeedSequence([seed, r]).generate_state(1)[0] >> 1)


def sum_(tensor: torch.Tensor) -> torch.Tensor:
  """Sums tensor across ranks in place (all_reduce); returns it."""
  if active():
    dist.all_reduce(tensor)
  return tensor


def average_(tensors: list[torch.Tensor]) -> None:
  """Replaces every tensor by its mean across ranks: one all_reduce of them flattened."""
  if not active() or not tensors:
    return
  flat = torch.cat([t.reshape(-1) for t in tensors])
  dist.all_reduce(flat)
  flat.div_(world_size())
  for t, mean in zip(tensors, flat.split([t.numel() for t in tensors])):
    t.copy_(mean.view_as(t))


def broadcast_(tensors: Iterable[torch.Tensor]) -> None:
  """Overwrites every tensor with rank 0's (in place)."""
  if active():
    for t in tensors:
      dist.broadcast(t, 0)


def broadcast_object(value: T) -> T:
  """Rank 0's value on every rank (pickled)."""
  if not active():
    return value
  box = [value]
  dist.broadcast_object_list(box, 0)
  return box[0]


def barrier() -> None:
  if active():
    dist.barrier()


def on_rank0(fn: Callable[[], T]) -> T:
  """fn() on rank 0 alone, its result on every rank; an exception it raises is raised on
  every rank (the same type and message), so that no rank waits for one that failed."""
  if not active():
    return fn()
  outcome: tuple[bool, object] = (True, None)
  if rank() == 0:
    try:
      outcome = (True, fn())
    except Exception as error:  # noqa: BLE001  (re-raised below, on every rank)
      outcome = (False, error)
  ok, value = broadcast_object(outcome)
  if not ok:
    raise value
  return value


def agent_tensors(agent) -> list[torch.Tensor]:
  """What makes a SAC agent (wdodge.sac.SAC) act and learn: the networks' parameters and
  buffers, log(alpha) and the normaliser's statistics."""
  modules = [agent.actor, agent.critic, agent.critic_target] + ([agent.obs_norm] if agent.obs_norm is not None else [])
  tensors = [t for m in modules for t in (*m.parameters(), *m.buffers())]
  return [*tensors, agent.log_alpha]


@torch.no_grad()
def broadcast_agent(agent) -> None:
  """Gives every rank rank 0's agent (weights, temperature, normaliser)."""
  broadcast_(agent_tensors(agent))
