"""n-step returns: the writer's buffer against a plain-Python reference on random
trajectories (episode ends, faults, masked-out steps), and its refusal of bad n."""

import numpy as np
import pytest
import torch

from wdodge.sac import ReplayBuffer, SACConfig
from wdodge.sac.nstep import NStepWriter

GAMMA = 0.9


def random_steps(rng: np.random.Generator, worlds: int, steps: int) -> list[dict]:
  """Per step: which worlds add a transition, end their episode with it, or are reset for a
  fault (no transition); rewards and bootstraps drawn at random."""
  out = []
  for _ in range(steps):
    drop = rng.random(worlds) < 0.05
    mask = ~drop & (rng.random(worlds) < 0.8)
    end = mask & (rng.random(worlds) < 0.15)
    bootstrap = np.where(end & (rng.random(worlds) < 0.5), 0.0, 1.0)
    out.append(dict(mask=mask, end=end, drop=drop, reward=rng.normal(size=worlds), bootstrap=bootstrap))
  return out


def reference(steps: list[dict], n: int) -> dict[int, tuple[float, int, float]]:
  """Each written transition, keyed by the step id of its first obs: (reward sum, step id of
  its next obs, bootstrap with gamma^(m-1))."""
  written = {}
  worlds = len(steps[0]["mask"])
  for w in range(worlds):
    pending = []  # [id, reward sum, length]
    for t, step in enumerate(steps):
      if step["drop"][w]:
        pending = []
      if not step["mask"][w]:
        continue
      sid = t * worlds + w
      for entry in pending:
        entry[1] += GAMMA ** entry[2] * step["reward"][w]
        entry[2] += 1
      pending.append([sid, step["reward"][w], 1])
      done = [e for e in pending if e[2] == n or step["end"][w]]
      for first, total, length in done:
        written[first] = (total, sid, step["bootstrap"][w] * GAMMA ** (length - 1))
      pending = [e for e in pending if e not in done]
  return written


def feed(writer: NStepWriter, steps: list[dict], start: int = 0) -> None:
  """Steps start, start + 1, ... of ``steps``; obs, action and next obs carry the step id."""
  worlds = len(steps[0]["mask"])
  for t, step in enumerate(steps[start:], start=start):
    ids = (torch.arange(worlds) + t * worlds).float()[:, None]
    f = {k: torch.as_tensor(v) for k, v in step.items()}
    writer.add(ids, ids, f["reward"].float(), ids, f["bootstrap"].float(), f["mask"], f["end"], f["drop"])


def run_writer(steps: list[dict], n: int) -> dict[int, tuple[float, int, float]]:
  replay = ReplayBuffer(10_000, 1, 1, "cpu")
  feed(NStepWriter(replay, n, GAMMA, len(steps[0]["mask"])), steps)
  return written(replay)


def written(replay: ReplayBuffer) -> dict[int, tuple[float, int, float]]:
  size = len(replay)
  s = replay.storage
  ids = s["obs"][:size, 0].long().tolist()
  assert ids == s["action"][:size, 0].long().tolist()  # obs and action stay paired
  values = zip(s["reward"][:size].tolist(), s["next_obs"][:size, 0].long().tolist(), s["bootstrap"][:size].tolist())
  out = dict(zip(ids, values))
  assert len(out) == size  # no transition is written twice
  return out


@pytest.mark.parametrize("n", [1, 2, 3, 5])
def test_writer_matches_the_reference_on_random_trajectories(n):
  steps = random_steps(np.random.default_rng(n), worlds=6, steps=60)
  got, want = run_writer(steps, n), reference(steps, n)
  assert got.keys() == want.keys()
  for first in want:
    np.testing.assert_allclose(got[first][0], want[first][0], rtol=1e-5, atol=1e-5)
    assert got[first][1] == want[first][1], first
    np.testing.assert_allclose(got[first][2], want[first][2], rtol=1e-6)


def test_three_steps_by_hand():
  """One world, rewards 1, 2, 3, 4 then an end: (1 + 0.9*2 + 0.81*3) at step 2, then the
  end writes the last two (2 + 0.9*3 + 0.81*4 ...) and the rest."""
  steps = [
    dict(mask=np.array([True]), end=np.array([e]), drop=np.array([False]), reward=np.array([r]), bootstrap=np.ones(1))
    for r, e in ((1.0, False), (2.0, False), (3.0, False), (4.0, True))
  ]  # fmt: skip
  got = run_writer(steps, 3)
  assert got[0][:2] == (pytest.approx(1 + 0.9 * 2 + 0.81 * 3), 2)
  assert got[1][:2] == (pytest.approx(2 + 0.9 * 3 + 0.81 * 4), 3)
  assert got[2] == (pytest.approx(3 + 0.9 * 4), 3, pytest.approx(0.9))
  assert got[3] == (pytest.approx(4.0), 3, pytest.approx(1.0))


def test_state_round_trip_goes_on_as_the_uninterrupted_writer():
  steps = random_steps(np.random.default_rng(7), worlds=4, steps=40)
  whole = run_writer(steps, 4)
  replay = ReplayBuffer(10_000, 1, 1, "cpu")
  first = NStepWriter(replay, 4, GAMMA, 4)
  feed(first, steps[:20])
  second = NStepWriter(replay, 4, GAMMA, 4)
  second.load_state_dict(first.state_dict())
  feed(second, steps, start=20)
  resumed = written(replay)
  assert resumed.keys() == whole.keys()
  np.testing.assert_allclose([resumed[k] for k in sorted(whole)], [whole[k] for k in sorted(whole)])


@pytest.mark.parametrize("n", [0, -1, 2.5, "3"])
def test_bad_n_step_is_refused(n):
  with pytest.raises(ValueError, match=r"n_step must be an int in \[1, 1000\]"):
    SACConfig(n_step=n)
  with pytest.raises(ValueError, match="n_step must be an int >= 1"):
    NStepWriter(ReplayBuffer(10, 1, 1, "cpu"), n, GAMMA, 2)
