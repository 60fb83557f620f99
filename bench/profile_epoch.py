"""Where one epoch of each training script goes: collection (env step, acting, replay writes,
episode bookkeeping) and updates, as wall time and, on CUDA, device time; with the host syncs,
the launches per env step and the Python (host) time per step.

    python bench/profile_epoch.py --preset gpu --out-dir results/profile/<card>
    python bench/profile_epoch.py --preset paper --device cpu --num-worlds 4 --steps 8 --out-dir results/profile/cpu

Each script's learner is built as the script builds it (its preset, wdodge.sac.learner and
wdodge.feudal's builders), warmed up (compile, graph capture), then driven by the training
loop itself (wdodge.sac.trainer.run_epoch) with its pieces wrapped from outside:
  timed pass: wall clock (and CUDA events, the device span) around each phase; host syncs on
    CUDA counted by torch.cuda.set_sync_debug_mode;
  counting pass (count_steps steps, env replayed eagerly): torch ops dispatched and Warp
    launches per phase, and on CUDA the kernels run and their busy time (torch.profiler).
The Warp launches are wp.launch and wp.launch_tiled calls (array fills and copies are not);
the host syncs are those torch sees (a Warp-side wait, such as an eager capture_if, is not).
The policies act from the first profiled step (the run is taken past learning_starts) and
updates run at the preset's ratio. Python time per step (CUDA): the epoch's wall time less its
kernels' busy time, per env step: the host time the device does not hide. On the CPU host and device are
one: the split is not separable.
"""

import collections
import contextlib
import dataclasses
import functools
import json
import pathlib
import time
import warnings
from collections.abc import Callable, Iterator
from typing import Literal

import torch
import tyro
import warp as wp
from torch.utils._python_dispatch import TorchDispatchMode

import wdodge
from wdodge.machine import card_name, git_commit
from wdodge.sac import trainer
from wdodge.sac.agent import UpdateSchedule
from wdodge.train import pretrain_low, train_e2e, train_high

SCRIPTS = ("pretrain_low", "train_high", "train_e2e")
# Each parent phase's children; its time not in them is the remainder named in REMAINDER.
TREE = {"epoch": ("collect", "update"), "collect": ("env_step", "act", "high_act", "low_act", "replay_write",
                                                    "obs_norm", "episode_stats")}  # fmt: skip
REMAINDER = {"epoch": "loop", "collect": "bookkeeping"}
SYNC_WARNING = "synchronizing CUDA operation"
COLUMNS = ("phase", "wall ms / env step", "device ms / env step", "share of the epoch", "torch ops / step",
           "Warp launches / step")  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ProfileConfig:
  scripts: tuple[Literal["pretrain_low", "train_high", "train_e2e"], ...] = SCRIPTS
  """Training scripts to profile."""
  preset: Literal["paper", "gpu"] = "gpu"
  """The scripts' preset whose learner and env are profiled."""
  device: str | None = None
  """Device of env and learner; None: the preset's."""
  num_worlds: int | None = None
  """Worlds; None: the preset's."""
  buffer_size: int | None = None
  """Replay capacity; None: the preset's (the gpu preset's 4M rows need ~1 GB)."""
  steps: int | None = None
  """Env steps timed; None: one epoch of the preset."""
  warmup_steps: int = 10
  """Env steps (with updates) before timing: compile, CUDA graph capture."""
  count_steps: int = 3
  """Env steps of the counting pass."""
  low_checkpoint: str = "results/training-healthy/h200/low_policy.pt"
  """train_high's frozen low level."""
  out_dir: pathlib.Path | None = None
  """Append rows to <out_dir>/results.jsonl and write <out_dir>/profile.md."""

  def __post_init__(self):
    for name in ("num_worlds", "buffer_size", "steps"):
      value = getattr(self, name)
      if value is not None and (not isinstance(value, int) or value < 1):
        raise ValueError(f"{name} must be an int >= 1 or None, got {value!r}")
    for name in ("warmup_steps", "count_steps"):
      if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
        raise ValueError(f"{name} must be an int >= 1, got {getattr(self, name)!r}")


# ---- phase accounting (pure) -----------------------------------------------------------


def leaves(totals: dict[str, float]) -> dict[str, float]:
  """The leaf phases of ``totals`` (per phase, nested as TREE), each parent's remainder
  (REMAINDER) its total less its children's: the leaves sum to totals["epoch"]."""
  out = {}

  def split(parent: str) -> None:
    children = [name for name in TREE[parent] if name in totals]
    for name in children:
      if name in TREE:
        split(name)
      else:
        out[name] = totals[name]
    out[REMAINDER[parent]] = totals[parent] - sum(totals[name] for name in children)

  split("epoch")
  return out


def shares(values: dict[str, float]) -> dict[str, float]:
  """Each value over their sum."""
  total = sum(values.values())
  return {name: value / total for name, value in values.items()}


# ---- the recorder: phases timed and counted ----------------------------------------------


class PhaseRecorder:
  """Wall time, CUDA events and probe counts (name -> a running count) summed per phase."""

  def __init__(self, cuda: bool = False, clock: Callable[[], float] = time.perf_counter, probes: dict | None = None):
    self.cuda, self.clock, self.probes = cuda, clock, dict(probes or {})
    self.wall = collections.defaultdict(float)
    self.calls = collections.Counter()
    self.counts = {probe: collections.Counter() for probe in self.probes}
    self._events = collections.defaultdict(list)

  @contextlib.contextmanager
  def phase(self, name: str) -> Iterator[None]:
    before = {probe: read() for probe, read in self.probes.items()}
    if self.cuda:
      start = torch.cuda.Event(enable_timing=True)
      start.record()
    began = self.clock()
    try:
      yield
    finally:
      self.wall[name] += self.clock() - began
      self.calls[name] += 1
      if self.cuda:
        end = torch.cuda.Event(enable_timing=True)
        end.record()
        self._events[name].append((start, end))
      for probe, read in self.probes.items():
        self.counts[probe][name] += read() - before[probe]

  def device_s(self) -> dict[str, float] | None:
    """Per phase, the summed spans between its CUDA events (waits for them); None off CUDA."""
    if not self.cuda:
      return None
    torch.cuda.synchronize()
    return {name: sum(a.elapsed_time(b) for a, b in pairs) / 1e3 for name, pairs in self._events.items()}


class Slot:
  """The recorder the wrapped pieces report to (swapped between passes)."""

  recorder = PhaseRecorder()

  def wrap(self, name: str, fn: Callable) -> Callable:
    @functools.wraps(fn)
    def timed(*args, **kwargs):
      with self.recorder.phase(name):
        return fn(*args, **kwargs)

    return timed


def instrument(learner: trainer.Learner, slot: Slot) -> None:
  """Wraps the learner's collector, env, policies, replay writes and update in place."""
  collector = learner.collector
  collector.env.step = slot.wrap("env_step", collector.env.step)
  collector.writer.add = slot.wrap("replay_write", collector.writer.add)
  collector.stats.add = slot.wrap("episode_stats", collector.stats.add)
  learner.agent.observe = slot.wrap("obs_norm", learner.agent.observe)
  if hasattr(collector, "low"):  # FeudalCollector: the high level decides in _decide
    collector._decide = slot.wrap("high_act", collector._decide)
    collector.low.forward = slot.wrap("low_act", collector.low.forward)
  else:
    learner.agent.act = slot.wrap("act", learner.agent.act)
  collector.step = slot.wrap("collect", collector.step)
  learner.update = slot.wrap("update", learner.update)


# ---- counting probes ---------------------------------------------------------------------


class OpCounter(TorchDispatchMode):
  """Counts the torch ops dispatched (on CUDA each is a kernel launch or more)."""

  count = 0

  def __torch_dispatch__(self, func, types, args=(), kwargs=None):
    self.count += 1
    return func(*args, **(kwargs or {}))


@contextlib.contextmanager
def counting_warp_launches() -> Iterator[list[int]]:
  """Counts Warp kernel launches (wp.launch and wp.launch_tiled) while open."""
  context, original = wp._src.context, wp._src.context.launch
  count = [0]

  def counted(*args, **kwargs):
    count[0] += 1
    return original(*args, **kwargs)

  context.launch, wp.launch = counted, counted  # launch_tiled calls the context's launch
  try:
    yield count
  finally:
    context.launch, wp.launch = original, original


@contextlib.contextmanager
def eager_env(env) -> Iterator[None]:
  """The env's step run launch by launch instead of as its captured graph."""
  graphs, env._graphs = env._graphs, None
  try:
    yield
  finally:
    env._graphs = graphs


@contextlib.contextmanager
def counting_syncs() -> Iterator[list]:
  """The host syncs torch reports (CUDA) while open, as recorded warnings."""
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    torch.cuda.set_sync_debug_mode("warn")
    try:
      yield caught
    finally:
      torch.cuda.set_sync_debug_mode("default")


def device_kernels(prof) -> tuple[int | None, float | None]:
  """Kernels run on the GPU under a torch.profiler and their busy time (s); (None, None),
  with a warning, where this torch's profiler keeps no kineto events."""
  try:
    events = [e for e in prof.profiler.kineto_results.events() if e.device_type() == torch.autograd.DeviceType.CUDA]
  except (AttributeError, RuntimeError) as error:
    warnings.warn(
      f"no GPU kernel events from torch.profiler ({error}): kernels and Python time not reported", stacklevel=2
    )
    return None, None
  kernels = [e for e in events if not e.name().startswith(("Memcpy", "Memset"))]
  return len(kernels), sum(e.duration_ns() for e in events) / 1e9


# ---- building and running ----------------------------------------------------------------


def script_config(script: str, c: ProfileConfig):
  """The script's preset config with the profile's overrides."""
  module = {"pretrain_low": pretrain_low, "train_high": train_high, "train_e2e": train_e2e}[script]
  config = module.PRESETS[c.preset][1]
  sac = config.sac if c.buffer_size is None else dataclasses.replace(config.sac, buffer_size=c.buffer_size)
  fields = {"device": c.device or config.device, "num_worlds": c.num_worlds or config.num_worlds, "sac": sac}
  if script == "train_high":
    fields["feudal"] = dataclasses.replace(config.feudal, low_checkpoint=c.low_checkpoint)
  with warnings.catch_warnings():  # learning_starts past a short run's samples: the profile skips it
    warnings.simplefilter("ignore")
    return dataclasses.replace(config, **fields)


def build(script: str, config) -> trainer.Learner:
  """The learner as the script builds it."""
  where = trainer.setup_torch(config.seed, config.device, config.run)
  if script == "train_high":
    return train_high.feudal_learner(config, where)
  if script == "train_e2e":
    return train_e2e.e2e_learner(config, where)
  env = wdodge.make(config.task, config.num_worlds, where.device, where.seed, config=config.env)
  return trainer.flat_learner(env, config.sac)


def profile(script: str, c: ProfileConfig) -> dict:
  """One script's row: warm-up, the timed pass, the counting pass."""
  config = script_config(script, c)
  learner = build(script, config)
  cuda = learner.agent.device.type == "cuda"
  sac = learner.agent.config
  # Past learning_starts: the policies act and updates are owed from the first step.
  counters = trainer.Counters(env_samples=sac.learning_starts)
  schedule = UpdateSchedule(sac.utd_ratio, sac.learning_starts)
  learner.collector.reset(seed=config.seed)
  slot = Slot()
  instrument(learner, slot)
  trainer.run_epoch(learner, schedule, counters, c.warmup_steps)
  steps = c.steps or config.run.steps_per_epoch(learner.num_worlds)
  updates_before = counters.updates
  slot.recorder = timed = PhaseRecorder(cuda)
  with counting_syncs() if cuda else contextlib.nullcontext([]) as caught:
    timed.probes["host_syncs"] = lambda: sum(SYNC_WARNING in str(w.message) for w in caught)
    timed.counts["host_syncs"] = collections.Counter()
    with timed.phase("epoch"):
      epoch_row = trainer.run_epoch(learner, schedule, counters, steps)
  updates = counters.updates - updates_before
  counted = count(learner, slot, schedule, counters, c.count_steps, cuda)
  return row(script, c, config, learner, timed, counted, steps, updates, epoch_row)


def count(learner, slot: Slot, schedule, counters, steps: int, cuda: bool) -> dict:
  """The counting pass: ops and launches per phase (per env step), kernels and busy time on CUDA."""
  ops = OpCounter()
  with counting_warp_launches() as launches, eager_env(learner.collector.env):
    slot.recorder = recorder = PhaseRecorder(
      probes={"torch_ops": lambda: ops.count, "warp_launches": lambda: launches[0]}
    )
    activities = [torch.profiler.ProfilerActivity.CUDA] if cuda else []
    with torch.profiler.profile(activities=activities) if cuda else contextlib.nullcontext() as prof, ops:
      with recorder.phase("epoch"):
        trainer.run_epoch(learner, schedule, counters, steps)
  out = {probe: {name: n / steps for name, n in leaves(counts).items()} for probe, counts in recorder.counts.items()}
  updates = recorder.calls["update"]
  out["torch_ops_per_update"] = recorder.counts["torch_ops"]["update"] / updates if updates else None
  if cuda:
    kernels, busy = device_kernels(prof)
    if kernels is not None:
      out.update(gpu_kernels_per_step=kernels / steps, device_busy_ms_per_step=busy / steps * 1e3)
  return out


def row(script, c, config, learner, timed: PhaseRecorder, counted: dict, steps: int, updates: int, epoch_row) -> dict:
  wall = leaves(timed.wall)
  device = timed.device_s()
  device_leaves = None if device is None else leaves({name: device.get(name, 0.0) for name in timed.wall})
  share = shares(wall)
  phases = {name: {"wall_ms_per_step": wall[name] / steps * 1e3, "share": share[name],
                   "device_ms_per_step": None if device_leaves is None else device_leaves[name] / steps * 1e3}
            for name in wall}  # fmt: skip
  epoch_ms = timed.wall["epoch"] / steps * 1e3
  busy = counted.get("device_busy_ms_per_step")
  env = learner.collector.env
  syncs = dict(timed.counts["host_syncs"]) if device is not None else None
  return {
    "script": script, "preset": c.preset, "task": env.task_id, "device": str(learner.agent.device),
    "card": card_name(str(learner.agent.device)), "commit": git_commit(), "torch": torch.__version__,
    "warp": wp.__version__, "num_worlds": learner.num_worlds, "steps": steps, "updates": updates,
    "updates_per_step": updates / steps, "epoch_wall_s": timed.wall["epoch"], "env_sps": epoch_row["env_sps"],
    "phases": phases,
    "host_syncs": None if syncs is None else leaves({name: float(syncs.get(name, 0)) for name in timed.wall}),
    "torch_ops_per_step": counted["torch_ops"], "warp_launches_per_step": counted["warp_launches"],
    "torch_ops_per_update": counted["torch_ops_per_update"],
    "env_graph_launches_per_step": 0 if env._graphs is None else 1,
    "gpu_kernels_per_step": counted.get("gpu_kernels_per_step"), "device_busy_ms_per_step": busy,
    "python_ms_per_step": None if busy is None else max(0.0, epoch_ms - busy),
    "python_note": "epoch wall minus its kernels' busy time, per step" if busy is not None else
                   "not separable on the CPU: host and device are the same cores",
  }  # fmt: skip


# ---- output ------------------------------------------------------------------------------


def table(row: dict) -> str:
  """A markdown table of one row's phases: ms per env step and share of the epoch."""
  device = any(p["device_ms_per_step"] is not None for p in row["phases"].values())
  run = f"{row['task']}, {row['num_worlds']:,} worlds, {row['steps']} steps, {row['updates']} updates"
  head = f"### {row['script']} ({run})\n\n"
  head += f"Card: {row['card']}; commit {row['commit'][:12]}; torch {row['torch']}, warp {row['warp']}.\n\n"
  lines = [" | ".join(COLUMNS).join(("| ", " |")), "| --- |" + " ---: |" * (len(COLUMNS) - 1)]
  for name, phase in row["phases"].items():
    dev = f"{phase['device_ms_per_step']:.3f}" if device else "-"
    ops, launches = row["torch_ops_per_step"].get(name, 0), row["warp_launches_per_step"].get(name, 0)
    lines.append(
      f"| {name} | {phase['wall_ms_per_step']:.3f} | {dev} | {phase['share']:.1%} | {ops:.0f} | {launches:.0f} |"
    )
  return head + "\n".join(lines) + "\n\n" + summary(row) + "\n"


def summary(row: dict) -> str:
  syncs = "not counted (CPU)" if row["host_syncs"] is None else f"{sum(row['host_syncs'].values()):.0f} in the epoch"
  python = row["python_ms_per_step"]
  python = row["python_note"] if python is None else f"{python:.3f} ms ({row['python_note']})"
  kernels = row["gpu_kernels_per_step"]
  per_update = "no update counted" if row["torch_ops_per_update"] is None else f"{row['torch_ops_per_update']:.0f}"
  return (f"Host syncs: {syncs}. Env graph launches per step: {row['env_graph_launches_per_step']}; Warp launches "
          f"per step replayed eagerly: {row['warp_launches_per_step'].get('env_step', 0):.0f}"
          + ("" if kernels is None else f"; GPU kernels per step (all phases): {kernels:.0f}")
          + f". Torch ops per update (0 where replayed as a CUDA graph): {per_update}"
          + f". Python time per step: {python}. {row['env_sps']:,.0f} env samples/s.")  # fmt: skip


def main(c: ProfileConfig) -> list[dict]:
  wp.config.log_level = wp.LOG_WARNING
  rows = []
  for script in c.scripts:
    rows.append(profile(script, c))
    print(table(rows[-1]), flush=True)
  if c.out_dir is not None:
    c.out_dir.mkdir(parents=True, exist_ok=True)
    with (c.out_dir / "results.jsonl").open("a") as f:
      for r in rows:
        f.write(json.dumps(r) + "\n")
    (c.out_dir / "profile.md").write_text("\n".join(table(r) for r in rows))
  return rows


if __name__ == "__main__":
  main(tyro.cli(ProfileConfig))
