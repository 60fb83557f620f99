"""What the depth camera costs: the env step with depth against the state-only step, and bare
mujoco-warp physics and render, side by side in one process on one device.

    python bench/depth_speed.py --device cpu --out results/depth/cpu
    python bench/depth_speed.py --device cuda:0 --robots ant go1 --out results/depth/<card>

For each robot and world count N (default 1,024 4,096 8,192 32,768 on CUDA, 4 16 on the CPU):
  state: env.step of the task with obs_mode "state";
  depth: env.step with obs_mode "depth" at each resolution (square) and render period;
  physics: a captured graph of frame_skip x mujoco_warp.step on the depth env's model and data;
  physics+render: that, then the camera's frame (wdodge.envs.camera.render: kinematics, BVH
    refit, mujoco-warp's render, on a render context made as the env makes its own);
  render: the frame alone.
The loops of one resolution are timed in interleaved rounds, the median kept (bench_env's
_timed: a warm-up call, then a loop synchronised at its ends only), every graph captured before.
Rows: env_steps_per_s (world steps), frames_per_s (depth frames of one world each; an env that
renders every n-th step renders a frame per n steps), ratio (env steps/s over the state step's
timed beside it), mem_gib (what the loop's env or render context allocated: Warp's mempool on
CUDA, the process's resident memory on the CPU) and peak_gib (torch's peak plus Warp's pool on
CUDA, the process's peak on the CPU). A world count that runs out of memory gives a row that
says so, and the others go on. Writes results.jsonl and results.md (card, commit) to --out.
"""

import dataclasses
import gc
import json
import pathlib
import re
import resource
import statistics
import sys

import mujoco_warp as mjw
import torch
import tyro
import warp as wp
from bench_env import _capture, _timed

import wdodge
from wdodge.checks import check, check_counts, creatable
from wdodge.envs import camera
from wdodge.machine import card_name, git_commit

CUDA_WORLDS = (1_024, 4_096, 8_192, 32_768)
CPU_WORLDS = (4, 16)
GIB = 2.0**30


@dataclasses.dataclass(frozen=True)
class DepthBenchConfig:
  device: str = "cpu"
  """Warp/torch device: cpu, cuda or cuda:N."""
  num_worlds: tuple[int, ...] | None = None
  """World counts; None: 1,024 4,096 8,192 32,768 on CUDA, 4 16 on the CPU."""
  resolutions: tuple[int, ...] = (16, 32, 64)
  """Square depth images, pixels a side."""
  render_every: tuple[int, ...] = (1, 4)
  """Render periods of the depth env (depth.render_every)."""
  robots: tuple[str, ...] = ("ant",)
  """Robots (wdodge.robots) to measure."""
  task: str = "DodgeBall-v0"
  """Ball task to step."""
  seconds: float = 2.0
  """Target wall time of each loop, over all rounds."""
  rounds: int = 3
  """Interleaved timing rounds per loop; the median is reported."""
  out: pathlib.Path | None = None
  """Folder for results.jsonl and results.md; None: print only."""

  def __post_init__(self):
    check_counts(self, "rounds")
    for name in ("num_worlds", "resolutions", "render_every"):
      values = getattr(self, name)
      ok = values is None and name == "num_worlds"
      ok = ok or (isinstance(values, tuple) and len(values) > 0 and all(isinstance(v, int) and v > 0 for v in values))
      check(ok, name, "a non-empty tuple of ints > 0", values)
    check(self.seconds > 0, "seconds", "a number > 0", self.seconds)
    check(self.out is None or creatable(self.out, folder=True), "out", "None or a folder", str(self.out))

  def worlds(self) -> tuple[int, ...]:
    if self.num_worlds is not None:
      return self.num_worlds
    return CUDA_WORLDS if wp.get_device(self.device).is_cuda else CPU_WORLDS


class _Counted:
  """A loop body that counts its calls: depth frames are due on every ``every``-th env step
  since the env's reset."""

  def __init__(self, fn, every: int | None):
    self.fn, self.every, self.calls = fn, every, 0

  def __call__(self):
    self.fn()
    self.calls += 1

  def frames(self) -> int:
    """Frames of one world rendered in the calls so far (0: the loop renders none)."""
    return 0 if self.every is None else self.calls // self.every


def _memory(device: wp.Device) -> float:
  """GiB in use now: Warp's mempool on CUDA, the process's resident memory on the CPU."""
  if device.is_cuda:
    return wp.get_mempool_used_mem_current(device) / GIB
  return int(pathlib.Path("/proc/self/statm").read_text().split()[1]) * resource.getpagesize() / GIB


def _peak(device: wp.Device) -> float:
  if device.is_cuda:
    return (torch.cuda.max_memory_allocated(device.ordinal) + wp.get_mempool_used_mem_high(device)) / GIB
  return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / GIB  # KiB on Linux


def _allocated(device: wp.Device, build):
  """build() and the GiB it allocated."""
  wp.synchronize_device(device)
  gc.collect()  # else garbage of earlier work freed during build() reads as memory it gave back
  before = _memory(device)
  made = build()
  wp.synchronize_device(device)
  return made, _memory(device) - before


def _env(config: DepthBenchConfig, robot: str, n: int, **fields):
  env = wdodge.make(config.task, n, config.device, robot=robot, **fields)
  env.reset()
  action = torch.zeros(n, env.action_size, device=env.device)
  return env, lambda: env.step(action)


def _bare_loops(env, resolution: int, device: wp.Device):
  """(physics, physics+render, render) as captured graphs on ``env``'s model and data, their
  render context (which must outlive them: a graph holds no reference to it) and its GiB."""
  m, d = env.model, env.data

  def physics():
    for _ in range(env.frame_skip):
      mjw.step(m, d)

  with wp.ScopedDevice(device):
    make_context = lambda: camera.render_context(env.mjm, env.num_worlds, env.robot.camera, (resolution,) * 2)
    context, gib = _allocated(device, make_context)
    camera.render(m, d, context)  # compiles the render kernels outside the captures
    physics()
  render = lambda: camera.render(m, d, context)

  def physics_and_render():
    physics()
    render()

  return [_capture(fn, device) for fn in (physics, physics_and_render, render)], context, gib


def _time_together(loops: dict[str, _Counted], config: DepthBenchConfig, device: wp.Device, n: int) -> dict:
  rates = {key: [] for key in loops}
  for _ in range(config.rounds):
    for key, fn in loops.items():
      rates[key].append(_timed(fn, device, config.seconds / config.rounds) * n)
  return {key: statistics.median(values) for key, values in rates.items()}


def row(base: dict, loop: str, fn: _Counted, rate: float, state_rate: float, n: int, **fields) -> dict:
  """A result row: env_steps (world steps called, warm-ups included), frames (depth frames of
  one world each, in those), their rates and the ratio to the state step's rate."""
  steps, frames = fn.calls * n, fn.frames() * n
  return {
    **base, "loop": loop, **fields, "env_steps": steps, "frames": frames, "env_steps_per_s": rate,
    "frames_per_s": rate * frames / steps if steps else 0.0, "ratio": rate / state_rate,
  }  # fmt: skip


def _resolution_loops(config: DepthBenchConfig, robot: str, n: int, resolution: int, device: wp.Device):
  """The depth envs' steps (one per render period) and the bare loops at one resolution:
  {key: (_Counted, render_every, GiB)}, and what the loops need kept alive."""
  loops = {}
  for every in config.render_every:
    depth = {"resolution": (resolution, resolution), "render_every": every}
    build = lambda d=depth: _env(config, robot, n, obs_mode="depth", depth=d)  # noqa: E731
    (env, step), gib = _allocated(device, build)
    loops[f"depth/{every}"] = (_Counted(step, every), every, gib)
  graphs, context, gib = _bare_loops(env, resolution, device)
  loops["physics"] = (_Counted(graphs[0], None), None, 0.0)
  loops["physics+render"] = (_Counted(graphs[1], 1), 1, gib)
  loops["render"] = (_Counted(graphs[2], 1), 1, gib)
  return loops, (env, context)


def measure(config: DepthBenchConfig, robot: str, n: int) -> list[dict]:
  """The rows of one robot and world count: the state step, then each resolution's loops timed
  beside it."""
  device = wp.get_device(config.device)
  base = {"task": config.task, "robot": robot, "device": config.device, "num_worlds": n}
  (state_env, state_step), state_gib = _allocated(device, lambda: _env(config, robot, n))
  state = _Counted(state_step, None)
  rows, state_rates = [], []
  for resolution in config.resolutions:
    loops, kept = _resolution_loops(config, robot, n, resolution, device)
    rates = _time_together({"state": state, **{key: fn for key, (fn, _, _) in loops.items()}}, config, device, n)
    state_rates.append(rates["state"])
    for key, (fn, every, gib) in loops.items():
      fields = {"resolution": f"{resolution}x{resolution}", "render_every": every, "mem_gib": gib}
      rows.append(row(base, key.split("/")[0], fn, rates[key], rates["state"], n, **fields))
    del loops, kept
    gc.collect()
  rate = statistics.median(state_rates)
  state_row = row(base, "state", state, rate, rate, n, resolution=None, render_every=None, mem_gib=state_gib)
  for r in (state_row, *rows):
    r.update(peak_gib=_peak(device), machine=card_name(config.device), commit=git_commit())
  del state_env
  return [state_row, *rows]


def out_of_memory(error: Exception) -> bool:
  """Whether ``error`` says a device or the host ran out of memory (Warp's, torch's, or the env's
  refusal of a world count whose data cannot fit)."""
  text = str(error)
  return (
    isinstance(error, (MemoryError, torch.cuda.OutOfMemoryError))
    or bool(re.search(r"out of memory|Failed to allocate \d+ bytes", text, re.IGNORECASE))
    or (isinstance(error, ValueError) and text.startswith("num_worlds must be at most"))
  )


def run(config: DepthBenchConfig, log=print) -> list[dict]:
  rows = []
  for robot in config.robots:
    for n in config.worlds():
      try:
        got = measure(config, robot, n)
      except Exception as error:
        if not out_of_memory(error):
          raise
        got = [{"task": config.task, "robot": robot, "device": config.device, "num_worlds": n,
                "loop": "out of memory", "error": str(error).splitlines()[0],
                "machine": card_name(config.device), "commit": git_commit()}]  # fmt: skip
      finally:
        gc.collect()
        if torch.cuda.is_available():
          torch.cuda.empty_cache()
      for r in got:
        log(json.dumps(r))
      rows += got
  if config.out is not None:
    write(rows, config)
  return rows


def markdown(rows: list[dict], config: DepthBenchConfig) -> str:
  card, commit = card_name(config.device), git_commit()
  lines = [
    f"# Depth camera speed: {config.task} on {card} ({config.device})", "",
    f"Commit {commit}. `python bench/depth_speed.py {' '.join(sys.argv[1:])}`", "",
    "| robot | worlds | loop | depth | every | env steps/s | frames/s | ratio to state | memory GiB |",
    "| --- | ---: | --- | --- | ---: | ---: | ---: | ---: | ---: |",
  ]  # fmt: skip
  for r in rows:
    if r["loop"] == "out of memory":
      lines.append(f"| {r['robot']} | {r['num_worlds']:,} | out of memory: {r['error']} | | | | | | |")
      continue
    every = "" if r["render_every"] is None else r["render_every"]
    lines.append(
      f"| {r['robot']} | {r['num_worlds']:,} | {r['loop']} | {r['resolution'] or ''} | {every} | "
      f"{r['env_steps_per_s']:,.0f} | {r['frames_per_s']:,.0f} | {r['ratio']:.2f} | {r['mem_gib']:.3f} |"
    )
  return "\n".join(lines) + "\n"


def write(rows: list[dict], config: DepthBenchConfig) -> None:
  config.out.mkdir(parents=True, exist_ok=True)
  (config.out / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
  (config.out / "results.md").write_text(markdown(rows, config))


def main():
  wp.config.log_level = wp.LOG_WARNING
  run(tyro.cli(DepthBenchConfig))


if __name__ == "__main__":
  main()
