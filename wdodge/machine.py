"""The machine a result ran on, as every results file names it: the CUDA card, else the CPU model."""

import pathlib
import platform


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
