"""Per-world parameters: each declared once, as a ``Param`` of its task config's table.

From a config's ``params`` table come the config's check of its fields (``check_fields``),
the arrays the captured step reads (``env.params``) and what ``env.set_params`` accepts,
all or nothing. The kernels also survive raw writes (a period of 0 never divides, a NaN
reward resets the world as bad), but only these rules say what was wrong.
"""

import dataclasses
import math
from collections.abc import Callable

import numpy as np
import torch

from wdodge.checks import FLOAT32_ACCEPTED, FLOAT32_MAX, INT32_MAX, check, is_int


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


# ---- the table ------------------------------------------------------------------------


def span(value) -> tuple:
  """A number or a range as (lo, hi)."""
  return tuple(value) if isinstance(value, (tuple, list)) else (value, value)


@dataclasses.dataclass(frozen=True)
class Param:
  """One per-world parameter: its array's dtype and shape per world, and its rule.

  ``shape`` is () for a scalar a world, (2,) for a pair (lo, hi), or (count,) for one value
  per entity, ``count`` naming the config field that counts them (("num_balls",): one per
  ball; the field is one value for all or a tuple of one each). The config field of the
  same name seeds it; ``value`` (of the config) where it is not the field as it stands (a
  default filled in, one value per entity). A field that is a number or a range (lo, hi)
  drawn from per draw has a ``spread`` rule: it becomes two parameters, ``name`` (lo) and
  ``name_spread`` (hi - lo). A field that may be None (the robot's value) is not checked then.
  """

  name: str
  dtype: str  # "float32", "int32" or "bool"
  shape: tuple
  rule: Rule | Callable  # a Rule, or the config -> its Rule (bounds that follow other fields)
  spread: Rule | None = None
  value: Callable | None = None

  def rule_for(self, config) -> Rule:
    return self.rule if isinstance(self.rule, Rule) else self.rule(config)

  def rules(self, config) -> dict[str, Rule]:
    """The rule of each parameter this one makes (``name``, and ``name_spread`` if a range)."""
    own = {self.name: self.rule_for(config)}
    return own if self.spread is None else {**own, f"{self.name}_spread": self.spread}

  def seeds(self, config) -> dict:
    """The value of each parameter this one makes, for every world, from ``config``."""
    raw = self.value(config) if self.value is not None else getattr(config, self.name)
    if self.spread is None:
      return {self.name: raw}
    lo, hi = span(raw)
    return {self.name: lo, f"{self.name}_spread": hi - lo}

  def accepted(self, config) -> str:
    """What the config field accepts, in words."""
    accepted = self.rule_for(config).accepted
    if self.spread is not None:
      return f"{accepted}, or a pair (lo, hi) of them with lo <= hi"
    if self.per_entity:
      return f"{accepted}, or a tuple of {self.shape[0]} ({getattr(config, self.shape[0])}) of them"
    return accepted

  @property
  def per_entity(self) -> bool:
    """One value per entity (a ball, say), counted by the config field ``shape[0]``."""
    return len(self.shape) == 1 and isinstance(self.shape[0], str)


@dataclasses.dataclass(frozen=True)
class Relation:
  """A rule between parameters, on every world's values (``names``: those it reads).

  ``broken(values)`` takes each name's tensor (N, ...) and returns, per world, whether the
  rule is broken; ``shown(values, w)`` tells world w's values in words. Errors say
  ``{first name} must be {accepted}; {where} {shown}``."""

  names: tuple[str, ...]
  accepted: str
  broken: Callable[[dict], torch.Tensor]
  shown: Callable[[dict, int], str]

  def check(self, values: dict, label: Callable[[str], str], where: Callable[[int], str]) -> None:
    broken = torch.nonzero(self.broken(values))
    if len(broken):
      w = int(broken[0])
      accepted = self.accepted.format(*map(label, self.names))
      raise ValueError(f"{label(self.names[0])} must be {accepted}; {where(w)} {self.shown(values, w)}")


def _entries(param: Param, rule: Rule, value, config) -> list | None:
  """A config field's values, each to pass the rule (the pair of a pair rule as one), or None
  where the field's form is wrong (a range of three, a tuple of the wrong entity count)."""
  if not isinstance(value, (tuple, list)):
    return None if rule.kind == "pair" else [value]
  if rule.kind == "pair" or param.spread is not None:
    return list(value) if len(value) == 2 else None
  return list(value) if param.per_entity and len(value) == getattr(config, param.shape[0]) else None


def _field_ok(param: Param, rule: Rule, value, config) -> bool:
  """Whether a config field passes its parameter's rule: each end of a range (lo <= hi),
  each entity's value, each of the right type (True is no speed, 2.5 no count)."""
  entries = _entries(param, rule, value, config)
  typed = {"int": is_int, "bool": lambda v: isinstance(v, bool)}.get(rule.kind, _is_number)
  if not entries or not all(map(typed, entries)):
    return False
  if rule.kind == "int":  # into int64's range, where every int rule answers as for the int given
    entries = [min(max(v, -(2**62)), 2**62) for v in entries]
  try:
    wide = torch.tensor(entries, dtype={"int": torch.int64, "bool": torch.bool}.get(rule.kind, torch.float64))
  except (OverflowError, RuntimeError):  # an int past float64's range
    return False
  ok = bool(rule.ok(wide.reshape(1, 2) if rule.kind == "pair" else wide).all())
  return ok and (param.spread is None or entries[0] <= entries[-1])


def _is_number(value) -> bool:
  return isinstance(value, (int, float)) and not isinstance(value, bool)


def check_fields(config) -> None:
  """Each field of ``config`` that seeds a parameter passes its rule, and the rules between
  them hold: the config check, from the same table as ``set_params``."""
  for param in config.params:
    value = getattr(config, param.name)
    if value is None:  # the robot's, or the default stagger (checked by the relations)
      continue
    check(_field_ok(param, param.rule_for(config), value, config), param.name, param.accepted(config), value)
    if param.dtype == "float32":  # a finite float64 beyond float32's range would be stored as inf
      check(all(abs(v) <= FLOAT32_MAX for v in span(value)), param.name, FLOAT32_ACCEPTED, value)
  values = {}
  for param in config.params:
    values.update({name: torch.tensor([seed]) for name, seed in param.seeds(config).items()})
  for relation in config.relations:
    relation.check(values, str, lambda w: "the config")


def check_relations(relations, values: dict, changed: set[str]) -> None:
  """The relations that read a changed parameter, on the values set_params would leave."""
  for relation in relations:
    if changed & set(relation.names):
      relation.check(values, lambda name: f"params[{name!r}]", lambda w: f"world {w}")
