"""Strict JSON files: what every parser reads (Python's json writes NaN, which is not JSON)."""

import json
import math
import os
import pathlib


def strict(value):
  """``value`` with every NaN and infinity (in nested dicts, lists and tuples) as None."""
  if isinstance(value, dict):
    return {key: strict(v) for key, v in value.items()}
  if isinstance(value, (list, tuple)):
    return [strict(v) for v in value]
  return None if isinstance(value, float) and not math.isfinite(value) else value


def write_json(obj: dict, path: pathlib.Path) -> None:
  """Strict JSON (what every parser reads): NaN and infinities become null."""
  write_atomic(path, json.dumps(strict(obj), indent=2, allow_nan=False) + "\n")


def write_atomic(path: pathlib.Path, text: str) -> None:
  """Writes text to path as it is (no newline translation) through a temporary file beside
  it: a reader (or a run killed mid-write) sees the old file or the new one, never half of one.
  The fsync before the rename keeps that true across a power cut, as in checkpoint.save_atomic."""
  path = pathlib.Path(path)
  tmp = path.with_name(path.name + ".tmp")
  with open(tmp, "w", encoding="utf-8", newline="") as f:
    f.write(text)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)
