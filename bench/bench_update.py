"""SAC gradient steps per second: eager, torch.compile, CUDA graph, the fused critic and
the matmul precision, alone and combined.

    python bench/bench_update.py --device cpu --batch-sizes 256
    python bench/bench_update.py --device cuda --batch-sizes 256 8192 32768 --out results/update/<card>/results.jsonl
    python bench/bench_update.py --device cuda --batch-sizes 8192 32768 --modes graph graph+fused+tf32 graph+bf16

A mode is "+"-joined options (MODES): eager, compile, graph, fused, tf32, bf16.

One step is UpdateStep()'s: a replay sample of batch_size transitions plus the critic,
actor and temperature steps and the target update, on the low level's sizes (obs 29,
action 8) and a full buffer of random transitions. Warm-up (compilation, capture) is
excluded; the rate is the median of three timed rounds.
"""

import dataclasses
import json
import pathlib
import statistics
import time

import torch
import tyro

from wdodge.machine import card_name, git_commit
from wdodge.sac import SAC, ReplayBuffer, SACConfig, UpdateStep

MODES = {"eager": {}, "compile": {"compile": True}, "graph": {"cuda_graph": True}, "fused": {"fused_critic": True},
         "tf32": {"precision": "tf32"}, "bf16": {"precision": "bf16"}}  # fmt: skip


def mode_fields(mode: str) -> dict:
  """SACConfig fields of a "+"-joined mode such as "graph+fused+tf32"."""
  parts = mode.split("+")
  unknown = sorted(set(parts) - set(MODES))
  if unknown or ("tf32" in parts and "bf16" in parts):
    raise ValueError(f"modes must be '+'-joined options among {sorted(MODES)} (tf32 or bf16, not both), got {mode!r}")
  return {key: value for part in parts for key, value in MODES[part].items()}


@dataclasses.dataclass(frozen=True)
class BenchConfig:
  device: str = "cuda"
  """Torch device."""
  batch_sizes: tuple[int, ...] = (256, 8192)
  """Batch sizes to measure."""
  modes: tuple[str, ...] | None = None
  """"+"-joined options among eager, compile, graph, fused, tf32, bf16 (graph and tf32 need CUDA);
  None: eager and graph on CUDA, eager and compile on the CPU."""
  hidden_sizes: tuple[int, ...] = (256, 256)
  """Network widths."""
  seconds: float = 2.0
  """Wall time of each measurement, over all rounds."""
  out: pathlib.Path | None = None
  """Append the results as JSON lines to this file."""


def sync(device: torch.device) -> None:
  if device.type == "cuda":
    torch.cuda.synchronize(device)


def updates_per_second(step: UpdateStep, device: torch.device, seconds: float) -> float:
  for _ in range(5):  # eager warm-up, capture, compilation
    step()
  sync(device)
  start = time.perf_counter()
  step()
  sync(device)
  calls = max(3, int(seconds / 3 / max(time.perf_counter() - start, 1e-6)))
  rates = []
  for _ in range(3):
    start = time.perf_counter()
    for _ in range(calls):
      step()
    sync(device)
    rates.append(calls / (time.perf_counter() - start))
  return statistics.median(rates)


def build(mode: str, batch_size: int, config: BenchConfig) -> UpdateStep:
  """An UpdateStep of ``mode`` over a full buffer of random transitions."""
  device = torch.device(config.device)
  sac = SACConfig(hidden_sizes=config.hidden_sizes, batch_size=batch_size, **mode_fields(mode))
  agent = SAC(29, 8, sac, device)
  replay = ReplayBuffer(max(batch_size, 100_000), 29, 8, device)
  n = replay.capacity
  obs, next_obs = torch.randn(n, 29, device=device), torch.randn(n, 29, device=device)
  action, reward = torch.rand(n, 8, device=device) * 2 - 1, torch.randn(n, device=device)
  replay.add(obs, action, reward, next_obs, torch.ones(n, device=device))
  return UpdateStep(agent, replay)


def measure(mode: str, batch_size: int, config: BenchConfig) -> dict:
  device = torch.device(config.device)
  start = time.perf_counter()
  rate = updates_per_second(build(mode, batch_size, config), device, config.seconds)
  name = card_name(config.device)
  return {"mode": mode, "batch_size": batch_size, "updates_per_s": rate, "samples_per_s": rate * batch_size,
          "hidden_sizes": list(config.hidden_sizes), "wall_s": time.perf_counter() - start, "device": name,
          "torch": torch.__version__, "commit": git_commit()}  # fmt: skip


CUDA_ONLY = ("graph", "tf32")


def chosen_modes(config: BenchConfig) -> tuple[str, ...]:
  """The modes to measure, checked before the first one runs."""
  cuda = torch.device(config.device).type == "cuda"
  modes = config.modes or (("eager", "graph") if cuda else ("eager", "compile"))
  for mode in modes:
    mode_fields(mode)
  needs_cuda = [mode for mode in modes if set(mode.split("+")) & set(CUDA_ONLY)]
  if needs_cuda and not cuda:
    raise ValueError(f"modes {needs_cuda} need a CUDA device (--device cuda): {' and '.join(CUDA_ONLY)} "
                     f"run only there; got --device {config.device}")  # fmt: skip
  return modes


def main(config: BenchConfig) -> None:
  modes = chosen_modes(config)
  for batch_size in config.batch_sizes:
    for mode in modes:
      row = measure(mode, batch_size, config)
      print(f"batch {batch_size:>6}  {mode:>24}: {row['updates_per_s']:8.1f} updates/s", flush=True)
      if config.out is not None:
        with open(config.out, "a") as f:
          f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
  main(tyro.cli(BenchConfig))
