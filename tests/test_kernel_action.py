"""Tests for kernels/action.py: actions clamped into the control ranges of limited actuators,
non-finite ones flagged."""

import numpy as np
import pytest
import warp as wp

from wdodge.kernels import action

_DEVICE = "cpu"
_NU = 8


def _f(x) -> wp.array:
  return wp.array(np.asarray(x, dtype=np.float32), dtype=float, device=_DEVICE)


def _limited(mask) -> wp.array:
  return wp.array(np.asarray(mask, dtype=bool), dtype=wp.bool, device=_DEVICE)


_ALL = _limited(np.ones(_NU, bool))


def _ctrlrange(nrow: int, r: np.random.Generator) -> np.ndarray:
  lo = r.uniform(-2.0, -0.1, (nrow, _NU))
  hi = r.uniform(0.1, 2.0, (nrow, _NU))
  return np.stack([lo, hi], axis=-1).astype(np.float32)


@pytest.mark.parametrize("per_world", [False, True], ids=["shared_motors", "per_world_servos"])
@pytest.mark.parametrize("some_unlimited", [False, True], ids=["all_limited", "some_unlimited"])
def test_apply_action_matches_reference(per_world, some_unlimited):
  nworld = 21
  r = np.random.default_rng(int(per_world) + 2 * int(some_unlimited))
  limited = np.arange(_NU) % 3 != 0 if some_unlimited else np.ones(_NU, bool)
  ctrlrange = _ctrlrange(nworld if per_world else 1, r)
  act = r.uniform(-3.0, 3.0, (nworld, _NU)).astype(np.float32)
  rows = np.broadcast_to(ctrlrange, (nworld, _NU, 2))
  # Values on the bounds, just inside and just outside them.
  act[0] = rows[0, :, 0]
  act[1] = rows[1, :, 1]
  act[2] = np.nextafter(rows[2, :, 0], np.float32(-np.inf))
  act[3] = np.nextafter(rows[3, :, 1], np.float32(np.inf))
  act[4] = np.nextafter(rows[4, :, 0], np.float32(np.inf))
  act[5, :4], act[5, 4:] = np.inf, -np.inf
  act[6, 2] = np.nan

  ctrl = wp.array(np.full((nworld, _NU), np.nan, dtype=np.float32), dtype=float, device=_DEVICE)
  prior = np.zeros(nworld, bool)
  prior[7] = True  # set by the caller's earlier launch: kept
  bad = wp.array(prior, dtype=wp.bool, device=_DEVICE)
  offset = r.uniform(-0.5, 0.5, _NU).astype(np.float32) if per_world else np.zeros(_NU, np.float32)
  scale = r.uniform(0.2, 2.0, _NU).astype(np.float32) if per_world else np.ones(_NU, np.float32)
  ranges = wp.array(ctrlrange, dtype=wp.vec2, device=_DEVICE)
  action.apply_action(_limited(limited), ranges, _f(offset), _f(scale), _f(act), ctrl, bad)
  finite = np.isfinite(act)
  target = offset + scale * np.where(finite, act, np.float32(0.0))
  expected = np.where(limited, np.clip(target, rows[..., 0], rows[..., 1]), target)  # MuJoCo's rule
  assert (expected != target).any() and (expected == target).any()
  assert not some_unlimited or (np.abs(expected[:, ~limited]) > 2.0).any()  # past any range: not clamped
  np.testing.assert_array_equal(ctrl.numpy(), expected)
  np.testing.assert_array_equal(bad.numpy(), prior | ~finite.all(axis=1))


def test_per_world_ranges_are_not_shared():
  """With (nworld, nu) ranges, world w uses row w: disjoint ranges give disjoint controls."""
  nworld = 10
  lo = np.arange(nworld, dtype=np.float32)[:, None].repeat(_NU, axis=1)
  ctrlrange = np.stack([lo, lo + 0.5], axis=-1)
  act = np.full((nworld, _NU), -100.0, dtype=np.float32)
  act[::2] = 100.0
  ctrl = wp.array(np.full((nworld, _NU), np.nan, dtype=np.float32), dtype=float, device=_DEVICE)
  bad = wp.zeros(nworld, dtype=wp.bool, device=_DEVICE)
  action.apply_action(
    _ALL, wp.array(ctrlrange, dtype=wp.vec2, device=_DEVICE), _f(np.zeros(_NU)), _f(np.ones(_NU)), _f(act), ctrl, bad
  )
  np.testing.assert_array_equal(ctrl.numpy(), np.where(act > 0.0, lo + 0.5, lo))
  assert not bad.numpy().any()
