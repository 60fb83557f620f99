"""Stopping on SIGINT and SIGTERM (Ctrl-C, a cluster's time limit, `kill`) without losing work.

A training run that gets one of them finishes its epoch, writes a checkpoint, its plot and
summary, and exits with status 128 + the signal; a second signal stops it at once (from its
last checkpoint). The launchers (wdodge.train.sweep, bench/experiment.py) start their runs in
sessions of their own, so that Ctrl-C reaches the launcher alone, which passes each signal
on to every run once and starts no new one.
"""

import contextlib
import signal
import sys
import threading
from collections.abc import Callable, Iterator

SIGNALS = (signal.SIGINT, signal.SIGTERM)


def exit_status(signum: int) -> int:
  """The shell's status of a process stopped by signal signum."""
  return 128 + signum


@contextlib.contextmanager
def handled(on_signal: Callable[[int], None]) -> Iterator[None]:
  """Calls on_signal(signum) for SIGINT and SIGTERM while inside; the previous handlers after.
  Outside the main thread (where Python cannot set handlers) it does nothing."""
  if threading.current_thread() is not threading.main_thread():
    yield
    return
  previous = {signum: signal.signal(signum, lambda signum, _: on_signal(signum)) for signum in SIGNALS}
  try:
    yield
  finally:
    for signum, handler in previous.items():
      signal.signal(signum, handler)


class StopRequest:
  """Notes the first signal for the epoch loop to stop after its epoch; raises
  KeyboardInterrupt on the second."""

  def __init__(self):
    self.signum: int | None = None

  def __call__(self, signum: int) -> None:
    if self.signum is not None:
      raise KeyboardInterrupt
    self.signum = signum
    print(f"{signal.Signals(signum).name}: stopping after this epoch, with a checkpoint (a second one stops now)",
          file=sys.stderr, flush=True)  # fmt: skip


class Forwarder:
  """Passes each signal on to the running child processes, and notes that one came so that
  the launcher starts no further run."""

  def __init__(self):
    self.signum: int | None = None
    self.children: set = set()  # subprocess.Popen
    self.lock = threading.Lock()

  def __call__(self, signum: int) -> None:
    self.signum = signum
    with self.lock:
      children = list(self.children)
    print(f"{signal.Signals(signum).name}: passed to {len(children)} running run(s), which stop after their epoch "
          "with a checkpoint; no new run starts", file=sys.stderr, flush=True)  # fmt: skip
    for child in children:
      with contextlib.suppress(ProcessLookupError):
        child.send_signal(signum)
