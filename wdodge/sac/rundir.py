"""The run directory: one run per directory, held under a lock, never truncated implicitly,
and resumed only with the config it ran with (or with changes the user names).

What a run does in its directory (the lock file aside):
  empty or missing             starts (with --run.resume too, saying so)
  holds a checkpoint           --run.resume continues it, --run.overwrite deletes the run files first; else refused
  holds a run's first epochs   --run.resume starts afresh (the run there stopped before its first checkpoint:
  alone (FIRST_EPOCHS_FILES)   its files are deleted, named), --run.overwrite too; else refused
  holds other files            --run.overwrite deletes the run files first; else refused, --run.resume too
"""

import datetime
import fcntl
import json
import os
import re
import shutil
import socket
import sys
from pathlib import Path

LOCK = "run.lock"
CHECKPOINT = "checkpoint.pt"  # what --run.resume continues from
POLICY = "policy.pt"  # the actor and normaliser alone, written beside every checkpoint
CHECKPOINTS = (CHECKPOINT, "checkpoint.prev.pt")
# What a run writes; --run.overwrite deletes these (and nothing else).
RUN_FILES = (
  *CHECKPOINTS, "checkpoint.pt.bad", POLICY, "policy.prev.pt", "progress.csv", "config.json", "resumes.jsonl",
  "summary.json", "return.png", "tb",
)  # fmt: skip
RANK_FILE = re.compile(r"checkpoint\.rank\d+(\.prev)?\.pt(\.bad)?")  # a data-parallel rank's share
# What a run holds before its first checkpoint (a .tmp: a save cut short); any other run file
# means a checkpoint was written once (a policy.pt, a .bad one): never deleted unasked.
FIRST_EPOCHS_FILES = ("config.json", "progress.csv", "tb")

# Fields a resume may change freely: the budget and the logging, not what is learned.
FREE = {
  "run.epochs", "run.max_minutes", "run.progress", "run.resume", "run.overwrite", "run.allow_change",
  "run.torch_threads", "run.checkpoint_every", "run.dir",
}  # fmt: skip
# Fields a resume changes when named in --run.allow-change: the learner is built from the new
# config and reads them on every update (sac.*_lr are written into the restored optimisers),
# the collector and the env's step are built with the new settings; env.<name> for every name
# in env.params is written into the restored env (fixed_reason). feudal.low_checkpoint is a
# path: a moved file may be named, another policy is refused by its low_sha256.
NAMED = {
  "sac.actor_lr", "sac.critic_lr", "sac.alpha_lr", "sac.discount", "sac.tau", "sac.batch_size",
  "sac.target_entropy", "sac.compile", "sac.precision", "sac.fused_critic", "run.samples_per_epoch", "feudal.k",
  "feudal.low_deterministic", "feudal.low_checkpoint", "sac.cuda_graph_collect", "sac.overlap_updates",
  "env.check_actions", "env.graph",
}  # fmt: skip
# Why a live run cannot take a new value of these, even when named.
FIXED = {
  "seed": "the run's env and torch random streams were drawn from it",
  "num_worlds": "the env, its snapshot, the replay buffer and the windows are sized by it",
  "device": "the run's tensors and random streams live there",
  "sac.hidden_sizes": "the networks' shapes",
  "sac.buffer_size": "the replay buffer's capacity",
  "sac.normalize_obs": "the obs normaliser's statistics are part of the learned policy",
  "sac.init_alpha": "alpha is learned: the checkpoint's value is restored",
  "sac.utd_ratio": "the update schedule counts the updates owed since the run's first sample at one ratio",
  "sac.learning_starts": "the update schedule counts the updates owed since the run's first sample",
  "sac.cuda_graph": "the optimisers' capturable state is set when they are built",
  "sac.n_step": "the buffer's transitions and the pending ones were summed over n steps",
  "low_sha256": "the low level's file holds another policy than the one the high level was trained over",
  "robot_sha256": "the robot's asset or fields were edited since the run started; its policy learned the old robot",
}
ENV_FIXED = "it is built into the model or the captured step; only per-world env.params change live"


class RunDirError(RuntimeError):
  """A run directory that this run may not use as asked."""


class RunLock:
  """An exclusive lock (flock) on directory/run.lock, which names its holder: pid, host and
  start time. The kernel drops it when the holder exits, killed or not."""

  def __init__(self, directory: Path):
    self.path = Path(directory) / LOCK
    self.fd: int | None = None

  def __enter__(self) -> "RunLock":
    try:
      self.path.parent.mkdir(parents=True, exist_ok=True)
      fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as error:  # a file at the path, or a folder this user cannot write
      raise RunDirError(f"run directory {self.path.parent} cannot be used: {error.strerror} ({error.filename}); "
                        "name a directory this user can write with --run.dir") from None  # fmt: skip
    try:
      fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
      holder = os.read(fd, 4096).decode(errors="replace")
      os.close(fd)
      raise RunDirError(f"run directory {self.path.parent} is in use by {describe_holder(holder)} "
                        f"(lock file {self.path}); wait for it or use another --run.dir") from None  # fmt: skip
    os.ftruncate(fd, 0)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "started": started}).encode())
    self.fd = fd
    return self

  def __exit__(self, *exc) -> None:
    fcntl.flock(self.fd, fcntl.LOCK_UN)
    os.close(self.fd)
    self.fd = None


def describe_holder(text: str) -> str:
  try:
    holder = json.loads(text)
    return f"pid {holder['pid']} on host {holder['host']}, running since {holder['started']}"
  except (ValueError, KeyError, TypeError):
    return "another process (its lock file names no holder yet)"


def prepare(directory: Path, resume: bool, overwrite: bool) -> bool:
  """Applies the table of the module docstring to directory (held under RunLock); returns
  whether to resume from its checkpoint."""
  resuming = plan(directory, resume, overwrite)
  entries = run_entries(directory)
  if overwrite:
    delete_run_files(directory, entries, "--run.overwrite:")
  elif resume and not resuming and entries:  # a requeued job that died before its first checkpoint
    delete_run_files(directory, entries, "--run.resume: no checkpoint to continue yet, starting afresh;")
  elif resume and not resuming:
    print(f"--run.resume: {directory} holds no run yet; starting a fresh run", file=sys.stderr, flush=True)
  elif leftovers := [name for name in entries if name.endswith(".tmp")]:  # saves cut short by a kill or a full disk
    for name in leftovers:
      (directory / name).unlink()
    print(f"--run.resume: deleted {', '.join(leftovers)} (writes cut short) in {directory}", file=sys.stderr,
          flush=True)  # fmt: skip
  return resuming


def precheck(directory: Path, resume: bool, overwrite: bool) -> None:
  """Refuses what prepare would refuse, and a directory held by another run, touching
  nothing but the lock file: for a script to call before it builds its env."""
  if directory.exists():
    with RunLock(directory):
      plan(directory, resume, overwrite)


def run_entries(directory: Path) -> list[str]:
  return sorted(p.name for p in directory.iterdir() if p.name != LOCK)


def plan(directory: Path, resume: bool, overwrite: bool) -> bool:
  """Whether to resume from directory's checkpoint, or raises RunDirError (the table of the
  module docstring), without touching it."""
  entries = run_entries(directory)
  if overwrite:
    return False
  if resume and any(name in entries for name in CHECKPOINTS):
    return True
  if not entries or (resume and all(name in FIRST_EPOCHS_FILES or name.endswith(".tmp") for name in entries)):
    return False
  listing = ", ".join(entries[:8]) + (f" and {len(entries) - 8} more" if len(entries) > 8 else "")
  if resume:
    raise RunDirError(f"--run.resume: run directory {directory} holds no checkpoint ({CHECKPOINTS[0]}) but is not "
                      f"empty ({listing}); pass --run.overwrite to delete its run files and start afresh, "
                      "or use another --run.dir")  # fmt: skip
  raise RunDirError(f"run directory {directory} is not empty ({listing}); pass --run.resume to continue its run, "
                    "--run.overwrite to delete its run files and start afresh, or use another --run.dir")  # fmt: skip


def delete_run_files(directory: Path, entries: list[str], why: str) -> None:
  """Deletes what a run writes (RUN_FILES, RANK_FILE, *.tmp), naming each after why; keeps the rest."""
  doomed = [name for name in entries if name in RUN_FILES or RANK_FILE.fullmatch(name) or name.endswith(".tmp")]
  for name in doomed:
    path = directory / name
    if path.is_dir():
      shutil.rmtree(path)
    else:
      path.unlink()
  kept = [name for name in entries if name not in doomed]
  print(f"{why} deleted {', '.join(doomed) or 'nothing'} in {directory}"
        + (f"; kept {', '.join(kept)}" if kept else ""), file=sys.stderr, flush=True)  # fmt: skip


def flatten(config: dict, prefix: str = "") -> dict[str, object]:
  """Nested config dict -> {dotted name: value}, values as JSON has them (tuples as lists)."""
  out = {}
  for key, value in config.items():
    if isinstance(value, dict):
      out.update(flatten(value, f"{prefix}{key}."))
    else:
      out[prefix + key] = json.loads(json.dumps(value, default=str))
  return out


def other_script(saved: dict, new: dict) -> str | None:
  """Why saved is another training script's config, or None: each script has its own
  sections (train_high's feudal), which a field-by-field diff of the common ones would miss."""
  old, here = ({key for key, value in c.items() if isinstance(value, dict)} for c in (saved, new))
  if old == here:
    return None
  return (f"the run's config has the sections {sorted(old)}, this script's {sorted(here)}: the directory holds "
          "another training script's run")  # fmt: skip


def config_changes(saved: dict, new: dict, allowed: tuple[str, ...], env_params: set[str]) -> dict[str, list]:
  """The fields new changes from saved, {dotted name: [old, new]}, if a resume may take them:
  FREE ones always, the others when named in allowed (and changeable). Raises RunDirError
  with a field-by-field diff otherwise. env_params: names of the env's live parameters."""
  if (why := other_script(saved, new)) is not None:
    raise RunDirError(f"--run.resume: {why}; use another --run.dir")
  old_flat, new_flat = flatten(saved), flatten(new)
  allowed = check_allowed(allowed, new)
  # Only the fields both configs hold: one the checkpoint lacks was added to the code since,
  # and its default keeps what that run did (one the code dropped no longer applies).
  names = old_flat.keys() & new_flat.keys()
  pairs = {name: [old_flat[name], new_flat[name]] for name in names}
  changes = {name: pair for name, pair in sorted(pairs.items()) if pair[0] != pair[1]}
  fixed = {name: why for name in changes if (why := fixed_reason(name, env_params)) is not None}
  unnamed = [name for name in changes if name not in fixed and name not in FREE and name not in allowed]
  if not fixed and not unnamed:
    return changes
  lines = ["--run.resume: this config differs from the checkpoint's (old -> new):"]
  lines += [f"  {name}: {changes[name][0]!r} -> {changes[name][1]!r}" for name in unnamed]
  if unnamed:
    lines.append(f"pass --run.allow-change {' '.join(unnamed)} to apply these to the resumed run, "
                 "or resume with the checkpoint's values")  # fmt: skip
  if fixed:
    lines.append("not changeable on a live run (start a new run to change them):")
    lines += [f"  {name}: {changes[name][0]!r} -> {changes[name][1]!r} ({why})" for name, why in fixed.items()]
  raise RunDirError("\n".join(lines))


def check_allowed(allowed: tuple[str, ...], config: dict) -> set[str]:
  """The --run.allow-change names as config fields (dashes as underscores); raises RunDirError
  naming those that are no field of config: a typo is told at the start of any run, not on
  the resume it was meant for."""
  names = {name.replace("-", "_") for name in allowed}
  unknown = sorted(names - set(flatten(config)) - set(FIXED))  # FIXED: the fingerprints too, refused with why
  if unknown:
    raise RunDirError(f"--run.allow-change names {', '.join(unknown)}, which is no field of this script's config "
                      "(dotted names such as sac.actor_lr or env.ctrl_cost_weight)")  # fmt: skip
  return names


def fixed_reason(name: str, env_params: set[str]) -> str | None:
  """Why a resume cannot change a field, or None if it can (FREE, NAMED or a live env param)."""
  if name in FREE or name in NAMED:
    return None
  if name in FIXED:
    return FIXED[name]
  if name.startswith("env."):
    return None if name.removeprefix("env.") in env_params else ENV_FIXED
  return "a live run cannot take a new value of it"


_HOW_IT_RESUMES = {"run.resume", "run.allow_change", "run.overwrite"}  # differ on every resume: not news


def record_resume(directory: Path, epoch: int, checkpoint: Path, changes: dict[str, list]) -> None:
  """Appends one line per resume to resumes.jsonl, and says it on the console: when, from
  which checkpoint and epoch, and the config changes it applied (config.json holds the
  config as it runs now)."""
  resumed = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
  line = {"resumed": resumed, "epoch": epoch, "checkpoint": checkpoint.name, "changes": changes}
  with open(directory / "resumes.jsonl", "a") as f:
    f.write(json.dumps(line) + "\n")
  said = {name: pair for name, pair in changes.items() if name not in _HOW_IT_RESUMES}
  changed = "".join(f"; {name}: {old!r} -> {new!r}" for name, (old, new) in said.items())
  print(f"--run.resume: {directory} goes on from epoch {epoch} ({checkpoint.name}){changed}", file=sys.stderr,
        flush=True)  # fmt: skip
