"""Strict JSON files: what every parser reads (Python's json writes NaN, which is not JSON)."""

import json
import math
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
  pathlib.Path(path).write_text(json.dumps(strict(obj), indent=2, allow_nan=False) + "\n")
