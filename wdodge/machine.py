"""The machine and the code a result ran on, as every results file names them: the CUDA card, else
the CPU model, and the git commit."""

import functools
import os
import pathlib
import platform
import subprocess


def card_name(device: str | None) -> str:
  """The CUDA card's name, or the CPU's with its core count ("AMD EPYC (2 cores)")."""
  if device is not None and device.startswith("cuda"):
    import torch  # noqa: PLC0415  (CPU-only callers need no torch)

    if torch.cuda.is_available():
      return torch.cuda.get_device_name(torch.device(device))
    return "CUDA device (none visible)"
  try:
    lines = pathlib.Path("/proc/cpuinfo").read_text().splitlines()
  except OSError:
    lines = []
  models = [line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")]
  return f"{models[0]} ({len(models)} cores)" if models else platform.processor() or platform.machine()


@functools.cache  # one git process per tree: a benchmark asks for every row it writes
def git_commit(where: pathlib.Path = pathlib.Path(__file__).parent) -> str:
  """The commit of the code that runs (git rev-parse HEAD in this package's tree), so that a
  result names what it ran; "<hash>-dirty" where tracked files differ from that commit
  (uncommitted edits, or a copy of a newer tree over older git metadata); "unknown" outside a
  git checkout (an installed wheel)."""
  try:
    head = _git(where, "rev-parse", "HEAD")
    if head.returncode != 0:
      return "unknown"
    status = _git(where, "status", "--porcelain", "--untracked-files=no")
  except (OSError, subprocess.TimeoutExpired):
    return "unknown"
  dirty = status.returncode == 0 and status.stdout.strip()
  return head.stdout.strip() + ("-dirty" if dirty else "")


def _git(where: pathlib.Path, *args: str) -> subprocess.CompletedProcess:
  return subprocess.run(["git", *args], cwd=where, capture_output=True, text=True, timeout=10)


def process_age() -> float:
  """Seconds since this process started (Linux: its start time in /proc/self/stat, to 10 ms),
  so that a time to result counts the interpreter's start-up and imports; 0.0 where unknown."""
  try:
    fields = pathlib.Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()
    uptime = float(pathlib.Path("/proc/uptime").read_text().split()[0])
  except (OSError, IndexError, ValueError):
    return 0.0
  started = int(fields[19]) / os.sysconf("SC_CLK_TCK")  # field 22 (starttime), counted after the name's ")"
  return max(uptime - started, 0.0)
