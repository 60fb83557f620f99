"""Stopping on SIGINT, SIGTERM and SIGHUP (Ctrl-C, a cluster's time limit, `kill`, a closed
terminal) without losing work.

A training run that gets one of them finishes its epoch, writes a checkpoint, its plot and
summary, and exits with status 128 + the signal (raises Stopped, a KeyboardInterrupt, to a
caller in Python); a second one, a second or more later, stops
it at once (from its last checkpoint). A repeat within the second is the same stop: a
cluster's time limit signals every process of a job, and torchrun passes the signal on as
well. Before the epochs begin a signal stops the run at once. The launchers
(wdodge.train.sweep, wdodge.experiments.experiment) start their runs in sessions of their own, so that
Ctrl-C reaches the launcher alone, which passes each signal on to every run, starts no new
one and exits with 128 + the signal; a run whose launcher is gone (SIGKILL, the OOM killer)
stops as on SIGHUP. A signal that the process ignores (nohup, a background job of a script)
stays ignored.
"""

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
REPEAT_S = 1.0  # a repeat within this many seconds is the same stop
LAUNCHER_PID = "WDODGE_LAUNCHER_PID"  # set by a launcher in its runs' environment


def child_env(env: dict[str, str] | None = None) -> dict[str, str]:
  """The environment (env, else this process's) of a run that this process launches."""
  return {**(os.environ if env is None else env), LAUNCHER_PID: str(os.getpid())}


def launcher_gone() -> bool:
  """Whether this process was launched by a launcher that is no longer its parent."""
  pid = os.environ.get(LAUNCHER_PID, "")
  return pid.isdigit() and os.getppid() != int(pid)


def exit_status(signum: int) -> int:
  """The shell's status of a process stopped by signal signum."""
  return 128 + signum


class Interrupted(KeyboardInterrupt):
  """A stop at once by signal signum."""

  def __init__(self, signum: int):
    super().__init__(signal.Signals(signum).name)
    self.signum = signum


class Stopped(Interrupted):
  """A run stopped by signal signum after an epoch, with a checkpoint: KeyboardInterrupt to
  a caller in Python (a notebook's interrupt), 128 + signum to the shell (wdodge.sac.trainer.cli)."""


def signum_of(stop: KeyboardInterrupt) -> int:
  """The signal that raised stop: Interrupted's, else SIGINT (Python's own Ctrl-C)."""
  return getattr(stop, "signum", signal.SIGINT)


def interrupt(signum: int) -> None:
  """The handler of a process with nothing to save: Ctrl-C's KeyboardInterrupt for each signal."""
  raise Interrupted(signum)


@contextlib.contextmanager
def handled(on_signal: Callable[[int], None]) -> Iterator[None]:
  """Calls on_signal(signum) for each signal of SIGNALS that the process does not ignore,
  while inside; the previous handlers after. Outside the main thread (where Python cannot set
  handlers) it does nothing."""
  if threading.current_thread() is not threading.main_thread():
    yield
    return
  previous = {}
  for signum in SIGNALS:
    if signal.getsignal(signum) is not signal.SIG_IGN:
      previous[signum] = signal.signal(signum, lambda signum, _: on_signal(signum))
  try:
    yield
  finally:
    for signum, handler in previous.items():
      signal.signal(signum, handler)


class StopRequest:
  """Notes the first signal for the epoch loop to stop after its epoch; raises Interrupted on
  one that comes REPEAT_S or more later."""

  def __init__(self):
    self.signum: int | None = None
    self.at = 0.0

  def __call__(self, signum: int) -> None:
    if self.signum is None:
      self.signum, self.at = signum, time.monotonic()
      print(f"{signal.Signals(signum).name}: stopping after this epoch, with a checkpoint (another signal, "
            f"{REPEAT_S:g} s or more later, stops now)", file=sys.stderr, flush=True)  # fmt: skip
    elif time.monotonic() - self.at >= REPEAT_S:
      raise Interrupted(signum)

  def check_launcher(self) -> None:
    """A stop as on SIGHUP once the launcher is gone: no one would pass a signal on."""
    if self.signum is None and launcher_gone():
      print(f"the launcher (pid {os.environ[LAUNCHER_PID]}) is gone", file=sys.stderr, flush=True)
      self(signal.SIGHUP)


class Forwarder:
  """Passes each signal on to the running child processes, and notes that one came so that
  the launcher starts no further run."""

  def __init__(self):
    self.signum: int | None = None
    self.children: set = set()  # subprocess.Popen
    self.lock = threading.RLock()  # the handler may run in the thread that holds it (the sweep's)

  def __call__(self, signum: int) -> None:
    self.signum = signum  # before the children are read: add() sees it or its child is among them
    with self.lock:
      children = list(self.children)
    name = signal.Signals(signum).name
    print(f"{name}: passed to {len(children)} running run(s), each of which stops after its epoch with a checkpoint "
          "(at once before its first); no new run starts", file=sys.stderr, flush=True)  # fmt: skip
    for child in children:
      self.send(child, signum)

  def start(self, command: list[str], env: dict[str, str] | None = None, **popen) -> subprocess.Popen:
    """Starts a run in a session of its own (Ctrl-C reaches the launcher alone, which passes
    it on), with env (else this process's) and the launcher's pid (child_env), and counts it
    among the running ones (add)."""
    child = subprocess.Popen(command, env=child_env(env), start_new_session=True, **popen)
    self.add(child)
    return child

  def add(self, child) -> None:
    """Counts child among the running ones; passes on a signal that came while it started."""
    with self.lock:
      self.children.add(child)
    if self.signum is not None:  # maybe sent twice (the handler ran meanwhile): the same stop, REPEAT_S
      self.send(child, self.signum)

  def discard(self, child) -> None:
    with self.lock:
      self.children.discard(child)

  @staticmethod
  def send(child, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError):
      child.send_signal(signum)
