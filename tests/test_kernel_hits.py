"""Tests for kernels/hits.py on synthetic flat contact buffers."""

import numpy as np
import pytest
import warp as wp

from wdodge.kernels.dodgeball import hits

_DEVICE = "cpu"
_SENTINEL = -12345
# Geoms ordered like the dodge-ball model's (floor, the ant's, the ball), plus a non-ant prop:
# floor 0, ant 1..9, ball 10, prop 11.
_FLOOR, _BALL, _PROP = 0, 10, 11
_ANT = np.arange(1, 10)
_GEOM_IS_ANT = np.isin(np.arange(12), _ANT)
_GEOM_BALL = np.where(np.arange(12) == _BALL, 0, -1).astype(np.int32)  # one ball: index 0


def _buffer(nworld: int, naconmax: int, nacon: int, seed: int) -> dict:
  """A shuffled contact buffer mixing every kind of contact in random worlds.

  Every world has ant-floor contacts and one role: 0 ball-ant touches (several, plus an
  inactive one), 1 only inactive ball-ant contacts (dist >= includemargin), 2 ball-ant
  touches only beyond nacon, 3 ball-floor, ball-prop and ball-(-1) contacts, 4 floor-ant, 5
  nothing more. The listed part is padded with inactive ball-ant contacts of random worlds,
  the part beyond nacon with active ball-ant contacts (stale ones of an earlier step).
  """
  r = np.random.default_rng(seed)
  nlisted = min(nacon, naconmax)
  role = r.integers(0, 6, nworld)
  role[:6] = np.arange(6)

  def ball_ant(worldid, active):
    pair = [_BALL, int(r.choice(_ANT))]
    return [worldid, *(pair if r.random() < 0.5 else pair[::-1]), active]

  listed, beyond = [], []
  for worldid in range(nworld):
    listed += [[worldid, int(r.choice(_ANT)), _FLOOR, 1] for _ in range(r.integers(1, 4))]
    if role[worldid] == 0:
      listed += [ball_ant(worldid, 1) for _ in range(r.integers(1, 5))] + [ball_ant(worldid, 0)]
    elif role[worldid] == 1:
      listed += [ball_ant(worldid, 0) for _ in range(3)]
    elif role[worldid] == 2:
      beyond += [ball_ant(worldid, 1) for _ in range(2)]
    elif role[worldid] == 3:
      listed += [[worldid, _BALL, _FLOOR, 1], [worldid, _PROP, _BALL, 1], [worldid, _BALL, -1, 1]]
    elif role[worldid] == 4:
      listed += [[worldid, _FLOOR, int(r.choice(_ANT)), 1]]
  assert len(listed) <= nlisted, "buffer too small for the contacts"
  listed += [ball_ant(int(r.integers(nworld)), 0) for _ in range(nlisted - len(listed))]
  beyond = (beyond + [ball_ant(int(r.integers(nworld)), 1) for _ in range(naconmax)])[: naconmax - nlisted]
  rows = np.array([listed[i] for i in r.permutation(nlisted)] + [beyond[i] for i in r.permutation(len(beyond))])

  includemargin = r.uniform(0.0, 0.02, naconmax).astype(np.float32)
  active = rows[:, 3] == 1
  below, above = r.uniform(0.001, 0.05, naconmax), r.uniform(0.0, 0.01, naconmax)
  dist = np.where(active, includemargin - below, includemargin + above).astype(np.float32)
  at_margin = ~active & (r.random(naconmax) < 0.3)  # dist == includemargin is not active
  dist[at_margin] = includemargin[at_margin]
  return {
    "nacon": np.array([nacon], dtype=np.int32),
    "dist": dist,
    "includemargin": includemargin,
    "geom": rows[:, 1:3].astype(np.int32),
    "worldid": rows[:, 0].astype(np.int32),
    "role": role,
  }


def _reference(buf: dict, naconmax: int, ball_hit, hits_, reward, hit_reward):
  touched = np.zeros(len(ball_hit), dtype=bool)
  for conid in range(min(int(buf["nacon"][0]), naconmax)):
    g0, g1 = buf["geom"][conid]
    if buf["dist"][conid] >= buf["includemargin"][conid]:
      continue
    other = g1 if g0 == _BALL else g0 if g1 == _BALL else -1
    if other >= 0 and _GEOM_IS_ANT[other]:
      touched[buf["worldid"][conid]] = True
  new = touched & (ball_hit == 0)
  return np.where(new, 1, ball_hit), hits_ + new, np.where(new, reward + hit_reward, reward)


def _detect(buf: dict, naconmax: int, hit_reward, ball_hit, hits_, reward, geom_ball=_GEOM_BALL, geom_is_ant=None):
  geom_is_ant = _GEOM_IS_ANT if geom_is_ant is None else geom_is_ant
  hits.detect_hits(
    wp.array(geom_ball, dtype=int, device=_DEVICE), wp.array(geom_is_ant, dtype=wp.bool, device=_DEVICE),
    wp.array(hit_reward, dtype=float, device=_DEVICE),
    naconmax, wp.array(buf["nacon"], dtype=int, device=_DEVICE),
    wp.array(buf["dist"], dtype=float, device=_DEVICE), wp.array(buf["includemargin"], dtype=float, device=_DEVICE),
    wp.array(buf["geom"], dtype=wp.vec2i, device=_DEVICE), wp.array(buf["worldid"], dtype=int, device=_DEVICE),
    ball_hit, hits_, reward,
  )  # fmt: skip


@pytest.mark.parametrize("nacon_over", [-60, 0, 25])  # fewer than naconmax, all, and an overflowing buffer
def test_detect_hits_matches_reference(nacon_over):
  nworld, naconmax = 23, 200
  buf = _buffer(nworld, naconmax, naconmax + nacon_over, seed=100 + nacon_over)
  r = np.random.default_rng(1)
  ball_hit0 = (r.random(nworld) < 0.3).astype(np.int32)
  hits0 = r.integers(0, 4, nworld).astype(np.int32)
  reward0 = r.normal(size=nworld).astype(np.float32)
  hit_reward = r.uniform(-10.0, -1.0, nworld).astype(np.float32)

  ball_hit = wp.array(ball_hit0[:, None], dtype=int, device=_DEVICE)
  hits_ = wp.array(hits0, dtype=int, device=_DEVICE)
  reward = wp.array(reward0, dtype=float, device=_DEVICE)
  _detect(buf, naconmax, hit_reward, ball_hit, hits_, reward)

  ref_ball_hit, ref_hits, ref_reward = _reference(buf, naconmax, ball_hit0, hits0, reward0, hit_reward)
  ref_ball_hit = ref_ball_hit[:, None]
  scored = ref_hits != hits0
  assert scored.any() and (~scored).any() and (buf["role"][scored] == 0).all()
  np.testing.assert_array_equal(ball_hit.numpy(), ref_ball_hit, err_msg="mismatch: ball_hit")
  np.testing.assert_array_equal(hits_.numpy(), ref_hits, err_msg="mismatch: hits")
  np.testing.assert_allclose(reward.numpy(), ref_reward, rtol=1e-6, atol=1e-6, err_msg="mismatch: reward")
  # Worlds not scored keep their reward bit for bit.
  np.testing.assert_array_equal(reward.numpy()[~scored], reward0[~scored])

  # Calling again with the same contacts scores nothing more.
  _detect(buf, naconmax, hit_reward, ball_hit, hits_, reward)
  np.testing.assert_array_equal(ball_hit.numpy(), ref_ball_hit, err_msg="ball_hit after a second call")
  np.testing.assert_array_equal(hits_.numpy(), ref_hits, err_msg="hits after a second call")
  np.testing.assert_allclose(reward.numpy(), ref_reward, rtol=1e-6, atol=1e-6, err_msg="reward after a second call")


def test_many_contacts_count_once():
  """Every world's ball touches the ant many times over: one hit and one hit_reward each."""
  nworld, per_world = 9, 12
  naconmax = nworld * per_world
  r = np.random.default_rng(2)
  worldid = r.permutation(np.repeat(np.arange(nworld), per_world)).astype(np.int32)
  geom = np.stack([np.full(naconmax, _BALL), r.choice(_ANT, naconmax)], axis=1).astype(np.int32)
  buf = {
    "nacon": np.array([naconmax], dtype=np.int32),
    "dist": np.full(naconmax, -0.01, dtype=np.float32),
    "includemargin": np.zeros(naconmax, dtype=np.float32),
    "geom": geom,
    "worldid": worldid,
  }
  hit_reward = r.uniform(-10.0, -1.0, nworld).astype(np.float32)
  ball_hit = wp.zeros((nworld, 1), dtype=int, device=_DEVICE)
  hits_ = wp.array(np.full(nworld, 2, dtype=np.int32), dtype=int, device=_DEVICE)
  reward = wp.zeros(nworld, dtype=float, device=_DEVICE)
  _detect(buf, naconmax, hit_reward, ball_hit, hits_, reward)
  np.testing.assert_array_equal(ball_hit.numpy(), 1)
  np.testing.assert_array_equal(hits_.numpy(), 3)
  np.testing.assert_allclose(reward.numpy(), hit_reward, rtol=1e-6)


def test_a_contact_with_no_geom_scores_nothing():
  """A ball's contact with geom -1 (a flex or heightfield element) is no touch of the robot,
  whatever the last geom is: Warp reads index -1 as the last element, here a robot geom."""
  rows = np.array([[0, _BALL, -1], [0, -1, _BALL], [1, _BALL, int(_ANT[0])]], dtype=np.int32)
  naconmax = len(rows)
  buf = {
    "nacon": np.array([naconmax], dtype=np.int32),
    "dist": np.full(naconmax, -0.01, dtype=np.float32),
    "includemargin": np.zeros(naconmax, dtype=np.float32),
    "geom": rows[:, 1:3],
    "worldid": rows[:, 0],
  }
  geom_ball, robot_geom_last = np.r_[_GEOM_BALL, -1], np.r_[_GEOM_IS_ANT, True]
  ball_hit = wp.zeros((2, 1), dtype=int, device=_DEVICE)
  hits_, reward = wp.zeros(2, dtype=int, device=_DEVICE), wp.zeros(2, dtype=float, device=_DEVICE)
  _detect(buf, naconmax, np.float32([-5.0, -5.0]), ball_hit, hits_, reward, geom_ball, robot_geom_last)
  np.testing.assert_array_equal(hits_.numpy(), [0, 1])
  np.testing.assert_array_equal(reward.numpy(), [0.0, -5.0])


def test_each_ball_counts_once_per_flight():
  """B balls per world, touching in shuffled contacts: a ball in flight scores once, a ball
  already hit or still waiting never does, and hits of several balls in one call all count."""
  nworld, num_balls, per_ball = 11, 4, 3
  floor, first_ball = 0, 10
  robot = np.arange(1, 10)
  ngeom = first_ball + num_balls
  geom_ball = np.where(np.arange(ngeom) >= first_ball, np.arange(ngeom) - first_ball, -1).astype(np.int32)
  geom_is_robot = np.isin(np.arange(ngeom), robot)
  r = np.random.default_rng(4)
  status0 = r.choice([hits.IN_FLIGHT, hits.HIT, 2], (nworld, num_balls)).astype(np.int32)
  touching = r.random((nworld, num_balls)) < 0.6
  status0[0], touching[0] = hits.IN_FLIGHT, True  # every ball of world 0 hit in one call
  rows = []
  for w in range(nworld):
    for b in range(num_balls):
      rows += [[w, first_ball + b, int(r.choice(robot)), 1 if touching[w, b] else 0] for _ in range(per_ball)]
      rows += [[w, first_ball + b, floor, 1], [w, first_ball + b, first_ball + (b + 1) % num_balls, 1]]
  rows = np.array(rows)[r.permutation(len(rows))]
  flip = r.random(len(rows)) < 0.5
  rows[flip, 1:3] = rows[flip, 2:0:-1]
  naconmax = len(rows)
  buf = {
    "nacon": np.array([naconmax], dtype=np.int32),
    "dist": np.where(rows[:, 3] == 1, -0.01, 0.01).astype(np.float32),
    "includemargin": np.zeros(naconmax, dtype=np.float32),
    "geom": rows[:, 1:3].astype(np.int32),
    "worldid": rows[:, 0].astype(np.int32),
  }
  hit_reward = r.uniform(-10.0, -1.0, nworld).astype(np.float32)
  status = wp.array(status0, dtype=int, device=_DEVICE)
  hits_ = wp.zeros(nworld, dtype=int, device=_DEVICE)
  reward = wp.zeros(nworld, dtype=float, device=_DEVICE)
  for _ in range(2):  # a second call with the same contacts scores nothing more
    _detect(buf, naconmax, hit_reward, status, hits_, reward, geom_ball, geom_is_robot)
    new = touching & (status0 == hits.IN_FLIGHT)
    np.testing.assert_array_equal(status.numpy(), np.where(new, hits.HIT, status0))
    np.testing.assert_array_equal(hits_.numpy(), new.sum(axis=1))
    np.testing.assert_allclose(reward.numpy(), new.sum(axis=1) * hit_reward, rtol=1e-6)
  assert hits_.numpy()[0] == num_balls and (new.sum(axis=1) == 0).any()


def test_record_episode():
  nworld = 17
  r = np.random.default_rng(3)
  done = r.random(nworld) < 0.5
  done[:2] = [True, False]
  hits0 = r.integers(0, 9, nworld).astype(np.int32)
  balls0 = r.integers(1, 11, nworld).astype(np.int32)
  episode_hits = wp.array(np.full(nworld, _SENTINEL, dtype=np.int32), dtype=int, device=_DEVICE)
  episode_balls = wp.array(np.full(nworld, _SENTINEL, dtype=np.int32), dtype=int, device=_DEVICE)
  hits.record_episode(
    wp.array(done, dtype=wp.bool, device=_DEVICE), wp.array(hits0, dtype=int, device=_DEVICE),
    wp.array(balls0, dtype=int, device=_DEVICE), episode_hits, episode_balls,
  )  # fmt: skip
  np.testing.assert_array_equal(episode_hits.numpy(), np.where(done, hits0, _SENTINEL))
  np.testing.assert_array_equal(episode_balls.numpy(), np.where(done, balls0, _SENTINEL))
