"""A child process that stands in for a training run under a launcher: it says 'ready' once
it can take SIGTERM (and whether its environment names its launcher), then stops on it
with status 143; and a thread that sends this process
SIGTERM once the child's log says so (the launcher under test passes it on)."""

import os
import pathlib
import signal
import threading
import time

RUN = ("import os, signal, sys, time; signal.signal(signal.SIGTERM, lambda *a: (print('stopping', flush=True), "
       "sys.exit(143))); print('ready', os.environ['WDODGE_LAUNCHER_PID'] == str(os.getppid()), flush=True); "
       "time.sleep(60)")  # fmt: skip


def signal_when_ready(log: pathlib.Path) -> None:
  def wait_then_signal():
    while not (log.exists() and "ready" in log.read_text()):
      time.sleep(0.05)
    os.kill(os.getpid(), signal.SIGTERM)

  threading.Thread(target=wait_then_signal, daemon=True).start()
