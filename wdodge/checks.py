"""Argument checks that raise ValueError naming the argument, the accepted range and the
value given: the one error style of envs, learner and training configs."""

import math


def check(ok: bool, name: str, accepted: str, value) -> None:
  """Raises ValueError naming the argument, the accepted range and the value given."""
  if not ok:
    raise ValueError(f"{name} must be {accepted}, got {value!r}")


def check_counts(config, *names: str) -> None:
  """Each named field is an int >= 1."""
  for name in names:
    value = getattr(config, name)
    check(isinstance(value, int) and not isinstance(value, bool) and value >= 1, name, "an int >= 1", value)


def check_finite(config, *names: str, positive: bool = False) -> None:
  """Each named field is a finite number (and > 0 if ``positive``)."""
  for name in names:
    value = getattr(config, name)
    ok = isinstance(value, (int, float)) and math.isfinite(value) and (value > 0.0 or not positive)
    check(ok, name, "a finite number > 0" if positive else "a finite number", value)


def check_range(name: str, value) -> None:
  check(
    isinstance(value, (tuple, list)) and len(value) == 2 and math.isfinite(value[0]) and value[0] <= value[1],
    name,
    "a pair (lo, hi) of finite numbers with lo <= hi",
    value,
  )
