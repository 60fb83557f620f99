"""Env step throughput against bare mujoco-warp on the same model, worlds and run.

    python bench/bench_env.py --device cpu --num-worlds 16 64
    python bench/bench_env.py --device cuda:0 --num-worlds 1024 8192 32768 131072 --out results/env/<card>/results.jsonl
    python bench/bench_env.py --device cuda:0 --robot go1 --num-worlds 8192 32768

For each N: bare = a captured graph of ``frame_skip`` x ``mujoco_warp.step`` on the env's
own model and data; env = ``env.step`` (its captured graph plus the torch-side action
copy and check). Both are replayed back to back and timed with a device synchronize.
"""

import dataclasses
import gc
import json
import pathlib
import statistics
import time
import traceback
from collections.abc import Callable

import mujoco
import mujoco_warp as mjw
import torch
import tyro
import warp as wp

import wdodge
from wdodge import models, robots
from wdodge.machine import card_name, git_commit


@dataclasses.dataclass(frozen=True)
class BenchConfig:
  device: str = "cpu"
  """Warp/torch device."""
  num_worlds: tuple[int, ...] = (16, 64)
  """World counts to measure."""
  seconds: float = 3.0
  """Target wall time of each loop, over all rounds."""
  rounds: int = 3
  """Interleaved timing rounds per loop; the median is reported."""
  task: str = "DodgeBall-v0"
  """Task to measure."""
  robot: str = "ant"
  """Robot the task carries (wdodge.robots)."""
  num_balls: int | None = None
  """Balls per world of a dodge-ball task; None: the task's."""
  nconmax: int | None = None
  """Contacts allocated per world; None: the env's default, the model's bound."""
  njmax: int | None = None
  """Constraint rows allocated per world; None: the env's default, the model's bound."""
  integrators: bool = False
  """Also time bare physics steps of Euler, implicitfast and RK4 at the first world count."""
  out: pathlib.Path | None = None
  """Append the results as JSON lines to this file."""


def _timed(fn, device: wp.Device | torch.device | str, seconds: float | None = None, calls: int | None = None) -> float:
  """Calls per second of ``fn`` over a loop synchronised with ``device`` at its ends only
  (every stream of the card: Warp's and torch's alike): ``calls`` calls where given (the
  caller warmed it up), else a warm-up call, a short probe, and as many as fill ``seconds``."""
  device = wp.get_device(str(device))  # a torch.device names the same card
  if calls is None:
    fn()
    wp.synchronize_device(device)
    start = time.perf_counter()
    fn()
    wp.synchronize_device(device)
    calls = max(3, int(seconds / max(time.perf_counter() - start, 1e-6)))
  wp.synchronize_device(device)
  start = time.perf_counter()
  for _ in range(calls):
    fn()
  wp.synchronize_device(device)
  return calls / (time.perf_counter() - start)


def record_rows(rows: list[dict], measure: Callable[[], list[dict]], failed: dict, device: str, out: pathlib.Path,
                markdown: Callable[[list[dict]], str]) -> None:  # fmt: skip
  """Appends measure()'s rows to ``rows``, or, where it raises (out of memory, say: the other rows
  still come), one row of ``failed`` with the error; frees the memory it held; appends the new rows
  to ``out`` (a .jsonl) as they come and rewrites the table beside it (.md) from all of ``rows``."""
  try:
    new = measure()
  except Exception as error:
    traceback.print_exc()
    new = [{**failed, "error": repr(error)[:300]}]
  gc.collect()  # the env and buffers measured go before the next are built
  if device.startswith("cuda"):
    torch.cuda.empty_cache()
  rows += new
  with open(out, "a") as f:
    f.writelines(json.dumps(row) + "\n" for row in new)
  out.with_suffix(".md").write_text(markdown(rows))
  for row in new:
    print(json.dumps(row), flush=True)


def _capture(fn, device: wp.Device):
  with wp.ScopedDevice(device), wp.ScopedCapture() as capture:
    fn()
  return lambda: wp.capture_launch(capture.graph)


def bench_env(config: BenchConfig, num_worlds: int) -> dict:
  sizes = {"nconmax": config.nconmax, "njmax": config.njmax}
  balls = {} if config.num_balls is None else {"num_balls": config.num_balls}
  env = wdodge.make(config.task, num_worlds=num_worlds, device=config.device, robot=config.robot, **sizes, **balls)
  env.reset()
  device = wp.get_device(config.device)
  frame_skip = env.frame_skip

  def bare():
    for _ in range(frame_skip):
      mjw.step(env.model, env.data)

  bare_graph = _capture(bare, device)
  action = torch.zeros(num_worlds, env.action_size, device=env.device)
  checked = env.config
  unchecked = dataclasses.replace(checked, check_actions=False)

  def env_step(env_config):
    def step():
      env.config = env_config
      env.step(action)

    return step

  loops = {
    "bare_env_steps_per_s": bare_graph,
    "env_steps_per_s": env_step(checked),
    "env_steps_per_s_nocheck": env_step(unchecked),
  }
  # Interleaved rounds, median kept: a machine's drift hits every loop alike.
  rates = {key: [] for key in loops}
  for _ in range(config.rounds):
    for key, fn in loops.items():
      rates[key].append(_timed(fn, device, config.seconds / config.rounds) * num_worlds)
  row = {"task": config.task, "robot": config.robot, "device": config.device, "num_worlds": num_worlds,
         "num_balls": getattr(env, "num_balls", 0), "frame_skip": frame_skip, "nconmax": env.nconmax,
         "njmax": env.njmax}  # fmt: skip
  row.update({key: statistics.median(values) for key, values in rates.items()})
  row["ratio"] = row["env_steps_per_s"] / row["bare_env_steps_per_s"]
  row["ratio_nocheck"] = row["env_steps_per_s_nocheck"] / row["bare_env_steps_per_s"]
  row["bad_resets"] = int(env.counters["bad_resets"][0])
  row["machine"] = card_name(config.device)
  row["commit"] = git_commit()
  if device.is_cuda:
    row["gpu"] = row["machine"]
    used = torch.cuda.max_memory_allocated(env.device) + wp.get_mempool_used_mem_current(device)
    row["warp_mem_gib"] = used / 2**30
  return row


def bench_integrators(config: BenchConfig, num_worlds: int) -> list[dict]:
  rows = []
  device = wp.get_device(config.device)
  for name in ("Euler", "implicitfast", "RK4"):
    mjm = models.scene(robots.get(config.robot), ball_radius=0.15)
    mjm.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{name.upper()}")
    with wp.ScopedDevice(device):
      m = mjw.put_model(mjm)
      d = mjw.make_data(mjm, nworld=num_worlds, nconmax=16, njmax=64)
      step = _capture(lambda m=m, d=d: mjw.step(m, d), device)
      rate = _timed(step, device, config.seconds) * num_worlds
    rows.append({"integrator": name, "device": config.device, "num_worlds": num_worlds, "physics_steps_per_s": rate})
  return rows


def main():
  wp.config.log_level = wp.LOG_WARNING
  config = tyro.cli(BenchConfig)
  rows = [bench_env(config, n) for n in config.num_worlds]
  if config.integrators:
    rows += bench_integrators(config, config.num_worlds[0])
  for row in rows:
    print(json.dumps(row))
  if config.out is not None:
    with open(config.out, "a") as f:
      for row in rows:
        f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
  main()
