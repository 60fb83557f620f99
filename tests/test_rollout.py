"""python -m wdodge.rollout: totals over the episodes that ended, and no mean over none."""

import math

import pytest

from wdodge.rollout import RolloutConfig, rollout


def test_no_episode_ended_gives_no_mean_return():
  result = rollout(RolloutConfig(num_worlds=2, steps=20, policy="still"))
  assert result["episodes"] == 0 and result["balls_spawned"] == 0
  assert math.isnan(result["mean_return"])


def test_ended_episodes_are_counted_once_each():
  # A motionless ant stays upright, so each Direction-v0 episode runs its 300 steps.
  result = rollout(RolloutConfig(task="Direction-v0", num_worlds=2, steps=300, policy="still"))
  assert result["episodes"] == 2
  assert math.isfinite(result["mean_return"])


@pytest.mark.parametrize("field", ["num_worlds", "steps"])
def test_counts_below_one_are_refused_by_name(field):
  with pytest.raises(ValueError, match=f"{field} must be an int >= 1, got 0"):
    RolloutConfig(**{field: 0})


def test_partial_is_refused_where_there_is_no_ball():
  with pytest.raises(ValueError, match=r"partial must be False on Direction-v0 \(no partial observation\), got True"):
    RolloutConfig(task="Direction-v0", partial=True)
