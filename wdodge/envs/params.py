"""What each per-world parameter accepts, checked before a value reaches the graph.

``env.params`` are the arrays the captured step reads; ``env.set_params`` checks values
against these rules and writes them, all or nothing. The kernels also survive raw writes
(a period of 0 never divides, a NaN reward resets the world as bad), but only
``set_params`` says what was wrong.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from wdodge.checks import FLOAT32_ACCEPTED, INT32_MAX


@dataclasses.dataclass(frozen=True)
class Rule:
  """One parameter's accepted values: ``ok`` maps values (float64 or int64, one entry per
  world, or (N, 2) for pairs) to a bool mask per world."""

  accepted: str
  ok: Callable[[torch.Tensor], torch.Tensor]
  kind: str = "float"  # "float", "int", "bool" or "pair"


COUNT = Rule(f"an int >= 1 and <= {INT32_MAX}", lambda x: (x >= 1) & (x <= INT32_MAX), "int")
STEP = Rule(f"an int >= 0 and <= {INT32_MAX}", lambda x: (x >= 0) & (x <= INT32_MAX), "int")
FLAG = Rule("True or False", lambda x: torch.ones(x.shape, dtype=torch.bool, device=x.device), "bool")
FINITE = Rule("a finite number", torch.isfinite)
POSITIVE = Rule("a finite number > 0", lambda x: torch.isfinite(x) & (x > 0))
NON_NEGATIVE = Rule("a finite number >= 0", lambda x: torch.isfinite(x) & (x >= 0))
PAIR = Rule(
  "a pair (lo, hi) of finite numbers with lo <= hi",
  lambda x: torch.isfinite(x).all(-1) & (x[..., 0] <= x[..., 1]),
  "pair",
)


ARC = Rule(
  "a pair (lo, hi) of finite angles (rad) with lo < hi <= lo + 2 pi",
  lambda x: torch.isfinite(x).all(-1) & (x[..., 0] < x[..., 1]) & (x[..., 1] - x[..., 0] <= 2.0 * math.pi + 1e-6),
  "pair",
)


def above(bound: float, what: str) -> Rule:
  """A finite number > bound."""
  return Rule(f"a finite number > {what} ({bound})", lambda x: torch.isfinite(x) & (x > bound))


def pair_from(bound: float, what: str) -> Rule:
  """A pair (lo, hi) of finite numbers with bound <= lo <= hi."""
  return Rule(
    f"a pair (lo, hi) of finite numbers with {what} ({bound}) <= lo <= hi",
    lambda x: torch.isfinite(x).all(-1) & (x[..., 0] >= bound) & (x[..., 0] <= x[..., 1]),
    "pair",
  )


def within(lo: float, hi: float) -> Rule:
  return Rule(f"a finite number in [{lo}, {hi}]", lambda x: torch.isfinite(x) & (x >= lo) & (x <= hi))


def at_most(rule: Rule, bound: float) -> Rule:
  """``rule``, with every entry at most ``bound`` in magnitude (config.MAX_*: what keeps float32 finite)."""

  def ok(x):
    inside = x.abs() <= bound
    return rule.ok(x) & (inside.all(-1) if rule.kind == "pair" else inside)

  return Rule(f"{rule.accepted}, at most {bound:g} in magnitude", ok, rule.kind)


def radius_or_inf() -> Rule:
  """A distance > 0, inf meaning everywhere."""
  return Rule("a number > 0 (inf: everywhere)", lambda x: ~torch.isnan(x) & (x > 0))


def stage(label: str, rule: Rule, view: torch.Tensor, worlds, value) -> torch.Tensor:
  """``value`` checked against ``rule`` and shaped like ``view[worlds]``, in ``view``'s dtype;
  errors name it ``label`` (``params['ball_speed']``, ``state['ball_speed']``)."""
  target = view if worlds is None else view[worlds]
  # Through NumPy, Python floats stay float64 (torch would round 1e39 to inf before the check).
  try:
    value = torch.as_tensor(value if isinstance(value, torch.Tensor) else np.asarray(value), device=view.device)
  except (TypeError, ValueError, RuntimeError):  # a str, None, a ragged list: no number tensor
    raise ValueError(f"{label} must be {rule.accepted}, a scalar or tensor of them, got {value!r}") from None
  wrong_int = rule.kind == "int" and (value.dtype.is_floating_point or value.dtype == torch.bool)
  # True is no speed or weight: make refuses it in a config, and so does this.
  wrong_float = rule.kind in ("float", "pair") and value.dtype == torch.bool
  if value.dtype.is_complex or wrong_int or wrong_float or (rule.kind == "bool" and value.dtype != torch.bool):
    shown = f"{value.item()!r} (dtype {value.dtype})" if value.numel() == 1 else f"dtype {value.dtype}"
    raise ValueError(f"{label} must be {rule.accepted}, got {shown}")
  wide = value.to(torch.int64 if rule.kind == "int" else torch.bool if rule.kind == "bool" else torch.float64)
  try:
    wide = wide.expand(target.shape)
  except RuntimeError:
    raise ValueError(
      f"{label} must be a scalar or broadcast to shape {tuple(target.shape)}, got {tuple(value.shape)}"
    ) from None
  ok = rule.ok(wide)
  if not bool(ok.all()):
    first = wide[~ok][0].tolist()
    raise ValueError(f"{label} must be {rule.accepted}, got {first!r}")
  stored = wide.to(view.dtype)
  if wide.dtype.is_floating_point:  # a finite float64 beyond float32's range would be stored as inf
    overflow = torch.isfinite(wide) & ~torch.isfinite(stored)
    if bool(overflow.any()):
      raise ValueError(f"{label} must be {FLOAT32_ACCEPTED}, got {wide[overflow][0].item()!r}")
  return stored
