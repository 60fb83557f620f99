"""The training runtime: a run's config, its epoch loop with checkpoints, resume and logs, and
the command-line wrapper of a training script. wdodge's scripts (wdodge.train.*) are thin
layers over it; a script of one's own builds a Learner and calls train:

  learner = trainer.flat_learner(wdodge.make("Direction-v0", 64, "cuda"), SACConfig())
  trainer.train(learner, trainer.RunConfig(epochs=100), Path("runs/mine"), seed=0, config={}, title="mine")

An epoch collects samples_per_epoch env samples (world steps) and interleaves the gradient
updates owed at the learner's update-to-data ratio. wdodge.sac.resume writes the checkpoints and
resumes from them, wdodge.sac.rundir holds the run directory's rules, wdodge.sac.logs the logs,
and wdodge.signals the stop signals that the launchers share with the runs.

Under torchrun every rank runs this loop over its own worlds and replay buffer, training one
agent (wdodge.sac.distributed); rank 0 alone holds the run directory's lock, logs and writes
the checkpoint's agent.
"""

import contextlib
import dataclasses
import json
import math
import signal
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from wdodge import signals
from wdodge.checks import check, check_bools, check_counts, is_finite, is_int
from wdodge.jsonfile import write_atomic, write_json
from wdodge.sac import checkpoint as ckpt
from wdodge.sac import distributed, logs, rundir
from wdodge.sac.agent import HEALTH, SAC, SACConfig, UpdateSchedule
from wdodge.sac.learner import Counters as Counters
from wdodge.sac.learner import Learner as Learner
from wdodge.sac.learner import flat_learner as flat_learner
from wdodge.sac.resume import ensure_policy, resume, save_checkpoint

METRICS = logs.TRAIN_SCALARS  # the update's metrics, averaged per epoch and logged


@dataclasses.dataclass(frozen=True)
class RunConfig:
  """Budget, logging and checkpointing of a run."""

  epochs: int = 2_000
  """Number of epochs."""
  samples_per_epoch: int = 2_000
  """Env samples (world steps) per epoch, rounded up to a multiple of num_worlds; a resume
  changes it only when named in allow_change (the epochs' x axis changes with it)."""
  checkpoint_every: int = 10
  """Write a checkpoint every this many epochs (and after the last)."""
  dir: str | None = None
  """Run directory for the checkpoint, CSV, tensorboard events and plot; None: runs/<name>-seed<seed>."""
  resume: bool = False
  """Continue the run in the run directory from its checkpoint (from the previous one if the
  latest cannot be read); the config must be the checkpoint's but for the budget and logging
  fields and those named in allow_change. An empty or missing directory, or one whose run
  stopped before its first checkpoint, starts a fresh run."""
  overwrite: bool = False
  """Start a fresh run in a run directory that is not empty: first delete the files a run
  writes there (checkpoints, policies, progress.csv, config.json, resumes.jsonl, summary.json,
  return.png, tb/), naming them; other files are kept."""
  allow_change: tuple[str, ...] = ()
  """Config fields (dotted: sac.actor_lr env.ctrl_cost_weight) that --run.resume may change
  from the checkpoint's; they are applied to the restored learner and env. Fields fixed by
  the run (num_worlds, seed, sizes, the obs normaliser...) are refused even when named."""
  progress: bool = True
  """Show a progress bar (env samples/s, updates/s, return)."""
  max_minutes: float | None = None
  """Stop (with a checkpoint, the plot and the summary) after the first epoch that ends
  past this wall time; None: run every epoch. A later --run.resume goes on from there."""
  torch_threads: int | None = None
  """Torch intra-op threads; None: 1 on a CPU device (the simulator shares the cores, and
  torch's spinning OpenMP workers stall it and are stalled by it), torch's default otherwise."""

  def steps_per_epoch(self, num_worlds: int) -> int:
    """Env steps of every world an epoch: samples_per_epoch over num_worlds, rounded up."""
    return math.ceil(self.samples_per_epoch / num_worlds)

  def __post_init__(self):
    check_counts(self, "epochs", "samples_per_epoch", "checkpoint_every")
    check_bools(self, "resume", "overwrite", "progress")
    threads = self.torch_threads
    check(threads is None or (is_int(threads) and threads >= 1), "torch_threads", "an int >= 1 or None", threads)
    minutes = self.max_minutes
    check(minutes is None or (is_finite(minutes) and minutes > 0), "max_minutes", "a float > 0 or None", minutes)
    check(not (self.resume and self.overwrite), "overwrite", "False when resume is True (one or the other)", True)


@dataclasses.dataclass(frozen=True)
class Placement:
  """Where this process's share of a run lives. Without torchrun: the config's device and seed."""

  device: str
  """The device of this rank's env and learner (cuda:LOCAL_RANK for a CUDA run under torchrun)."""
  seed: int
  """The seed of this rank's worlds (the run's seed on rank 0, a stream of (seed, rank) on the others)."""


def setup_torch(seed: int, device: str, run: RunConfig) -> Placement:
  """Starts the process group under torchrun, seeds torch's global RNG on every device (the
  only randomness the learner draws; the run's seed on every rank, so that the networks start
  alike) and sets its thread count; returns this rank's device and env seed."""
  rank_device = distributed.init(device)
  torch.manual_seed(seed)
  threads = run.torch_threads
  if threads is None and rank_device.type == "cpu":
    threads = 1
  if threads is not None:
    torch.set_num_threads(threads)
  return Placement(str(rank_device), distributed.rank_seed(seed))


def check_worlds_and_device(num_worlds: int, device: str, buffer_size: int) -> None:
  check(is_int(num_worlds) and num_worlds >= 1, "num_worlds", "an int >= 1", num_worlds)
  check(buffer_size >= num_worlds, "sac.buffer_size", f">= num_worlds ({num_worlds})", buffer_size)
  try:
    torch.device(device)
  except (RuntimeError, TypeError):  # TypeError: not a string (None, True)
    raise ValueError(f"device must be a torch device string such as 'cpu' or 'cuda', got {device!r}") from None


@dataclasses.dataclass(frozen=True)
class ScriptConfig:
  """What every training script takes besides its task (and hierarchy)."""

  seed: int = 0
  """Seed of torch (networks, exploration, replay sampling) and of the env (under torchrun:
  rank 0's; the other ranks draw distinct streams from it)."""
  device: str = "cpu"
  """Device of the env and of the learner (one device for all): cpu, cuda, cuda:N (under
  torchrun, cuda means each rank's cuda:LOCAL_RANK)."""
  num_worlds: int = 2
  """Worlds stepped together (under torchrun, on each rank)."""
  sac: SACConfig = SACConfig()
  """The learner (for the high level, its discount applies once per high-level transition)."""
  run: RunConfig = RunConfig()
  """Budget, logging and checkpoints."""

  def __post_init__(self):
    check_worlds_and_device(self.num_worlds, self.device, self.sac.buffer_size)
    samples = self.run.epochs * self.run.steps_per_epoch(self.num_worlds) * self.num_worlds
    if self.sac.learning_starts >= samples:  # a warning: random actions alone can be the point (a benchmark)
      warnings.warn(f"sac.learning_starts ({self.sac.learning_starts:,}) >= the run's {samples:,} env samples: "
                    "it will make no update", stacklevel=3)  # fmt: skip


def run_dir(run: RunConfig, name: str, seed: int) -> Path:
  """The run's directory: run.dir, else runs/<name>-seed<seed> (under the working directory)."""
  return Path(run.dir) if run.dir is not None else Path("runs") / f"{name}-seed{seed}"


def env_seed(seed: int, epoch: int) -> int:
  """The env's seed when a run starts (epoch 0) or resumes at epoch: distinct streams."""
  return seed if epoch == 0 else int(np.random.SeedSequence([seed, epoch]).generate_state(1)[0] >> 1)


def checked_run_dir(run: RunConfig, name: str, seed: int, config: dict) -> Path:
  """run_dir, once what train would refuse of it and of run.allow_change has been refused,
  touching nothing but its lock file: for a script to call before it builds its env."""
  directory = run_dir(run, name, seed)
  rundir.check_allowed(run.allow_change, config)
  distributed.on_rank0(lambda: rundir.precheck(directory, run.resume, run.overwrite))
  return directory


def run_epoch(learner: Learner, schedule: UpdateSchedule, counters: Counters, steps: int) -> dict[str, float]:
  """Collects steps env steps of every world with the updates owed in between (overlapped on
  two streams where the learner has an Overlap: wdodge.sac.overlap). The row holds,
  besides the logged values, nonfinite_<part> (the updates whose losses, gradients or
  parameters went non-finite, HEALTH) and nonfinite_at_end (1 where a learned tensor is
  non-finite after the epoch): flags summed on the device, read with the means."""
  agent, config = learner.agent, learner.agent.config
  metric_sums = torch.zeros(len(METRICS), device=agent.device)
  health = torch.zeros(len(HEALTH), device=agent.device)

  def absorb(metrics: dict[str, torch.Tensor]) -> None:
    metric_sums.add_(torch.stack([metrics[name] for name in METRICS]))
    health.add_(metrics["nonfinite"])

  start = time.perf_counter()
  overlap = getattr(learner, "overlap", None)  # a stand-in learner of one's own may have none
  if overlap is not None:
    updates = overlap.run(steps, schedule, counters, absorb)
  else:
    updates = 0
    for _ in range(steps):
      learner.collector.step(random_actions=counters.env_samples < config.learning_starts)
      counters.env_samples += learner.num_worlds
      for _ in range(schedule.owed(counters.env_samples)):
        absorb(learner.update())
        updates += 1
  counters.updates += updates
  at_end = (~agent.parameters_max_abs().isfinite()).to(health.dtype)[None]
  # Every rank makes the same updates on its own batch: the logged losses are the ranks' mean.
  totals = distributed.sum_(torch.cat([metric_sums / distributed.world_size(), health, at_end]))
  totals = totals.tolist()  # host syncs: here and in stats.read, once per epoch
  means = [total / max(updates, 1) for total in totals[: len(METRICS)]]
  wall = time.perf_counter() - start
  row = learner.collector.stats.read()
  row.update({name: value if updates else float("nan") for name, value in zip(METRICS, means)})
  row.update({f"nonfinite_{name}": value for name, value in zip((*HEALTH, "at_end"), totals[len(METRICS) :])})
  row.update(env_sps=steps * learner.num_worlds * distributed.world_size() / wall, ups=updates / wall, wall_s=wall)
  return row


class Diverged(RuntimeError):
  """A run stopped after an epoch that must not be saved: its learner went non-finite, or
  every world was reset as bad at every step. No checkpoint or policy of it was written."""


def unhealthy(row: dict[str, float], updates: int, world_steps: int) -> str | None:
  """Why an epoch's learner must not be checkpointed (run_epoch's row), or None."""
  flagged = [f"{name} in {row[f'nonfinite_{name}']:,.0f}" for name in HEALTH if row[f"nonfinite_{name}"]]
  if flagged:
    return f"the learner went non-finite: {', '.join(flagged)} of the epoch's {updates:,} updates"
  if row["nonfinite_at_end"]:
    return "the learner holds non-finite weights or normaliser statistics"
  if row["bad_resets"] >= world_steps:
    return (f"every world was reset as bad at every step ({row['bad_resets']:,.0f} of {world_steps:,} world-steps; "
            f"{logs.fault_line(row)})")  # fmt: skip
  return None


@contextlib.contextmanager
def rank0_lock(directory: Path):
  """rundir.RunLock held by rank 0 alone (every rank raises if it cannot be taken)."""
  lock = rundir.RunLock(directory)
  distributed.on_rank0(lambda: lock.__enter__() and None)
  try:
    yield
  finally:
    if distributed.rank() == 0:
      lock.__exit__(None, None, None)


def start_ranks(agent: SAC, seed: int) -> None:
  """A fresh data-parallel run: every rank takes rank 0's agent, then draws its own
  exploration and replay samples (distributed.rank_seed)."""
  if distributed.active():
    distributed.broadcast_agent(agent)
    if distributed.rank() > 0:
      torch.manual_seed(distributed.rank_seed(seed))


# Called with the learner and the epoch's row (as logged) after each healthy epoch, before its
# checkpoint: evaluations during training (wdodge.train.pipeline). True ends the run there as
# its time budget would: a checkpoint, then "out of time" (single process; under torchrun each
# rank's answer but rank 0's is ignored).
AfterEpoch = Callable[[Learner, dict[str, float]], bool | None]


def train(
  learner: Learner,
  run: RunConfig,
  directory: Path,
  seed: int,
  config: dict,
  title: str,
  after_epoch: AfterEpoch | None = None,
) -> dict[str, float]:
  """The epoch loop with checkpoints, logs, the final plot and summary, holding the run
  directory's lock; returns the summary. A fresh run starts, or run.resume continues the one in
  directory, as wdodge.sac.rundir's table says. config is what the checkpoints and config.json
  keep (a script's dataclasses.asdict, with any fingerprints), and what a resume compares
  field by field; seed seeds the env's episodes; title is the return plot's; after_epoch, if
  given, is called after each healthy epoch (AfterEpoch)."""
  rundir.check_allowed(run.allow_change, config)
  stop = signals.StopRequest()
  with rank0_lock(directory), signals.handled(stop):
    resuming = distributed.on_rank0(lambda: rundir.prepare(directory, run.resume, run.overwrite))
    if resuming:
      counters, restored, record = resume(directory, learner, config, run.allow_change)
      distributed.on_rank0(lambda: ensure_policy(directory, learner, counters, config))
      if counters.epoch >= run.epochs:
        message = (f"--run.resume: {directory} has {counters.epoch} epochs, --run.epochs {run.epochs} asks no more; "
                   "nothing to train (raise --run.epochs to continue)")  # fmt: skip
        distributed.on_rank0(lambda: print(message, file=sys.stderr, flush=True))
        end = ended("completed", f"epoch {counters.epoch}")
        return distributed.on_rank0(lambda: finish(directory, learner.collector.stats.names, title, end))
      distributed.on_rank0(record)
    else:
      counters, restored = Counters(), False
      start_ranks(learner.agent, seed)
    return run_epochs(learner, run, directory, seed, config, counters, restored, title, stop, after_epoch)


def run_epochs(
  learner: Learner,
  run: RunConfig,
  directory: Path,
  seed: int,
  config: dict,
  counters: Counters,
  episodes_restored: bool,
  title: str,
  stop: signals.StopRequest,
  after_epoch: AfterEpoch | None = None,
) -> dict[str, float]:
  """train's epochs, from counters on, in a directory train has locked and prepared, until
  the last, the time budget or a signal (stop: then signals.Stopped is raised after the
  checkpoint, plot and summary). The logged env samples and env samples/s count every rank's
  worlds; only rank 0 writes."""
  from tqdm import tqdm

  lead, ranks = distributed.rank() == 0, distributed.world_size()
  path = directory / rundir.CHECKPOINT
  metrics = learner.collector.stats.names
  log = None
  if lead:
    write_atomic(directory / "config.json", json.dumps(config, indent=2, default=str))
    log = logs.EpochLog(directory, counters.epoch, counters.env_samples * ranks, metrics)
  schedule = UpdateSchedule(learner.agent.config.utd_ratio, learner.agent.config.learning_starts, counters.updates)
  steps = run.steps_per_epoch(learner.num_worlds)
  if not episodes_restored:
    learner.collector.reset(seed=env_seed(distributed.rank_seed(seed), counters.epoch))
  bar = tqdm(total=run.epochs, initial=counters.epoch, disable=not (run.progress and lead), unit="epoch",
             dynamic_ncols=True)  # fmt: skip
  start = time.perf_counter()
  signalled, diverged, saved_epoch = None, None, counters.epoch
  try:
    for epoch in range(counters.epoch, run.epochs):
      updates_before = counters.updates
      row = run_epoch(learner, schedule, counters, steps)
      counters.epoch = epoch + 1
      row.update(epoch=epoch, env_samples=counters.env_samples * ranks, updates=counters.updates)
      if log is not None:
        log.add(row)
      diverged = unhealthy(row, counters.updates - updates_before, steps * learner.num_worlds * ranks)
      if diverged is not None:  # every rank read the same sums: all stop here, none saves
        break
      bar.update(1)
      bar.set_postfix(
        sps=f"{row['env_sps']:.0f}", ups=f"{row['ups']:.1f}", ret=logs.returned(row, 2), bad=f"{row['bad_resets']:.0f}"
      )
      done = after_epoch is not None and bool(after_epoch(learner, row))
      out_of_time = done or (run.max_minutes is not None and time.perf_counter() - start > 60.0 * run.max_minutes)
      stop.check_launcher()
      # rank 0's clock and signal: every rank stops together
      out_of_time, signalled = distributed.broadcast_object((out_of_time, stop.signum))
      stopping = out_of_time or signalled is not None
      checkpointed = counters.epoch % run.checkpoint_every == 0 or counters.epoch == run.epochs or stopping
      if checkpointed:
        save_checkpoint(path, learner, counters, config)
        saved_epoch = counters.epoch
      if lead and checkpointed and not run.progress:
        print(logs.progress_line(row, run.epochs), flush=True)
      elif lead and any(row[name] for name in logs.FAULT_SCALARS):  # a faulty epoch is never silent
        bar.write(f"epoch {epoch + 1}/{run.epochs}  faults: {logs.fault_line(row)}")
      if stopping:
        break
  finally:
    bar.close()
    if log is not None:
      log.close()
  return conclude(run, directory, metrics, title, counters, saved_epoch, diverged, signalled)


def conclude(
  run: RunConfig,
  directory: Path,
  metrics: tuple[str, ...],
  title: str,
  counters: Counters,
  saved_epoch: int,
  diverged: str | None,
  signalled: int | None,
) -> dict[str, float]:
  """The end of run_epochs: the plot and summary of how the run ended, then Diverged or
  signals.Stopped raised where it did not complete; returns the summary."""
  if diverged is not None:
    kept = f"the last checkpoint, epoch {saved_epoch}, is kept" if saved_epoch else "no checkpoint was written"
    message = (f"stopped at epoch {counters.epoch} of {run.epochs}: {diverged}; nothing of it was saved and {kept} "
               "(lower the learning rates, or check the env's rewards and observations)")  # fmt: skip
    distributed.on_rank0(lambda: finish(directory, metrics, title, ended("diverged", message)))
    raise Diverged(message)
  how = "completed" if counters.epoch >= run.epochs else "stopped" if signalled is not None else "out of time"
  summary = distributed.on_rank0(lambda: finish(directory, metrics, title, ended(how, f"epoch {counters.epoch}")))
  if signalled is not None and counters.epoch < run.epochs:
    message = f"stopped at epoch {counters.epoch} of {run.epochs} with a checkpoint; --run.resume continues"
    distributed.on_rank0(lambda: print(message, file=sys.stderr, flush=True))
    raise signals.Stopped(signalled)
  if signalled is not None:  # the last epoch was under way: the run is done, not stopped (exit status 0)
    message = f"finished all {run.epochs} epochs as the signal came; nothing is left to resume"
    distributed.on_rank0(lambda: print(message, file=sys.stderr, flush=True))
  return summary


def ended(how: str, detail: str) -> dict[str, str]:
  """How a run ended, for its summary: "completed", "stopped" (a signal), "out of time"
  (run.max_minutes) or "diverged" (a non-finite learner or every world bad: Diverged)."""
  return {"ended": how, "ended_detail": detail}


def finish(directory: Path, metrics: tuple[str, ...], title: str, end: dict[str, str]) -> dict:
  """The return plot and summary.json of a run's progress.csv, with how the run ended (ended);
  returns the summary."""
  rows = logs.read_csv(directory / logs.CSV_NAME)
  logs.plot_returns(rows, directory / "return.png", title)
  summary = {**logs.summarize(rows, metrics), **end}
  write_json(summary, directory / "summary.json")
  print(logs.summary_line(summary, metrics), flush=True)
  return summary


def cli(main: Callable[[], object]) -> None:
  """Runs a script's main from the command line: a run directory, checkpoint or value that
  the run cannot use (the checks' ValueError, a missing file) ends it with the error's message
  (exit status 1; said by rank 0 alone under torchrun, where every rank stops), not a traceback,
  as does a full disk (one line naming the file);
  a run stopped by a signal (wdodge.signals) exits with 128 + its number."""
  try:
    with signals.handled(signals.interrupt):  # before the epochs: nothing to save yet
      main()
  except (rundir.RunDirError, ckpt.CheckpointError, Diverged, ValueError, FileNotFoundError) as error:
    raise SystemExit(f"error: {error}" if distributed.rank() == 0 else 1) from None
  except OSError as error:
    if not ckpt.disk_full(error):
      raise
    message = f"error: no space left on the device to write {error.filename}; free space and --run.resume"
    raise SystemExit(message if distributed.rank() == 0 else 1) from None
  except KeyboardInterrupt as error:
    signum = signals.signum_of(error)
    if distributed.rank() == 0 and not isinstance(error, signals.Stopped):  # a Stopped run has said so
      print(f"interrupted ({signal.Signals(signum).name}): --run.resume continues from the last checkpoint, if the "
            "run wrote one", file=sys.stderr, flush=True)  # fmt: skip
    raise SystemExit(signals.exit_status(signum)) from None
  finally:
    distributed.shutdown()
