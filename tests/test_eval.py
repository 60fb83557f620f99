"""wdodge.eval on synthetic trajectories whose answers are known, and end to end on a short episode."""

import dataclasses
import json
import math
import pathlib
import types
import warnings

import mujoco
import numpy as np
import pytest
import torch

import wdodge
from wdodge import eval as ev
from wdodge import machine, render
from wdodge.feudal import subgoal
from wdodge.reaction import Twins

DT = 0.05


def _frames(steps, root_pos, root_vel, ball_pos, ball_vel, hit=None, seen=None, root_up=None, twin_vel=None,
            twin_hit=None, twin_in_step=None):  # fmt: skip
  """Frames of one world with one ball shot at frame 0; its twin stands still unless told."""
  spawned = np.zeros((steps, 1, 1), bool)
  spawned[0] = True
  column = lambda value, default: (default if value is None else value)[:, None, None]  # noqa: E731
  return {
    "root_pos": root_pos[:, None], "root_vel": root_vel[:, None],
    "root_up": np.ones((steps, 1)) if root_up is None else root_up[:, None],
    "ball_pos": ball_pos[:, None, None], "ball_vel": ball_vel[:, None, None], "spawned": spawned,
    "hit": column(hit, np.zeros(steps, bool)), "seen": column(seen, np.ones(steps, bool)), "dt": np.float64(DT),
    "twin_vel": column(twin_vel, np.zeros((steps, 2))), "twin_hit": column(twin_hit, np.zeros(steps, bool)),
    "twin_in_step": column(twin_in_step, np.ones(steps, bool)),
  }  # fmt: skip


def _straight_ball(steps, start=(5.0, 0.0, 0.5), velocity=(-2.0, 0.0, 0.0)):
  t = np.arange(steps)[:, None] * DT
  return np.asarray(start) + t * np.asarray(velocity), np.tile(velocity, (steps, 1))


def _root(steps, turn, velocity):
  """At the origin (z 0.5) until frame ``turn``, then at constant ``velocity``."""
  vel = np.zeros((steps, 3))
  vel[turn:] = velocity
  pos = np.array([0.0, 0.0, 0.5]) + np.concatenate([np.zeros((1, 3)), np.cumsum(vel[:-1] * DT, axis=0)])
  return pos, vel


def _flight(frames, **fields):
  (flight,) = ev.flights(frames, ev.EvalConfig(controllers=("still",), **fields))[0]
  return flight


def test_reaction_of_a_sidestep_the_twin_did_not_make():
  """A ball from 5 m at 2 m/s; the root steps aside at 1 m/s from frame 20, its twin stays:
  the reaction is frame 20, 1.0 s after the shot, with the ball 3 m away."""
  steps = 80
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 20, (0.0, 1.0, 0.0))
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel))
  assert flight["counted"] and flight["measured"] and not flight["hit"]
  assert flight["reaction_time"] == pytest.approx(20 * DT)
  assert flight["reaction_distance"] == pytest.approx(3.0)
  # Closest: the least distance over the frames, the root stepping 1 m/s along y as the ball flies along x.
  t = np.arange(steps) * DT
  reference = np.hypot(5.0 - 2.0 * t, np.maximum(t - 20 * DT, 0.0)).min()
  assert flight["closest"] == pytest.approx(reference) and 1.0 < reference < 1.5


def test_motion_the_twin_makes_too_is_no_reaction():
  """Walking, however fast and whichever way, is no reaction where the twin that never saw the
  ball walks alike; a difference within the threshold is none either."""
  steps = 80
  ball, ball_vel = _straight_ball(steps, start=(5.0, 1.0, 0.5))
  for velocity in ((1.0, 0.0, 0.0), (0.0, -0.8, 0.0), (0.0, 2.5, 0.0)):
    root, root_vel = _root(steps, 0, velocity)
    flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_vel=root_vel[:, :2] + 0.1))
    assert flight["measured"] and math.isnan(flight["reaction_time"]), velocity
    assert math.isnan(flight["reaction_distance"])
  root, root_vel = _root(steps, 0, (0.0, -0.8, 0.0))
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_vel=root_vel[:, :2] + 0.1),
                   reaction_threshold=0.1)  # fmt: skip
  assert flight["reaction_time"] == 0.0 and flight["reaction_distance"] == pytest.approx(np.hypot(5.0, 1.0))


def test_reaction_must_come_before_the_touch_in_either_world():
  steps = 80
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 30, (0.0, 1.0, 0.0))
  for touch in ("hit", "twin_hit"):
    touched = np.zeros(steps, bool)
    touched[30:] = True  # at the step the velocities part: knocked, not a reaction
    flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, **{touch: touched}))
    assert flight["measured"] and math.isnan(flight["reaction_time"]), touch
    touched[:] = False
    touched[31:] = True
    flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, **{touch: touched}))
    assert flight["reaction_time"] == pytest.approx(30 * DT), touch
  assert flight["hit"] is False  # a touch in the twin alone is no hit


def test_partial_reaction_counts_from_first_seen():
  """Seen from frame 15 (within 3.5 m): the time counted from there; a difference before it
  (a CUDA rollout's noise: unseen, the worlds act alike) is none."""
  steps = 80
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 25, (0.0, -1.0, 0.0))
  root_vel[5, 0] = 1.0
  seen = np.arange(steps) >= 15
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, seen=seen))
  assert flight["reaction_time"] == pytest.approx(10 * DT) and flight["reaction_distance"] == pytest.approx(2.5)


def test_flights_out_of_step_with_their_twin_are_not_measured():
  """A world that restarted its episode (or a flight its twin did not run for) is left out; a
  reaction before the restart stands."""
  steps = 80
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 20, (0.0, 1.0, 0.0))
  in_step = np.arange(steps) < 10
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_in_step=in_step))
  assert not flight["measured"] and math.isnan(flight["reaction_time"])
  in_step = np.arange(steps) < 25
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_in_step=in_step))
  assert flight["measured"] and flight["reaction_time"] == pytest.approx(20 * DT)
  not_run = np.full((steps, 2), np.nan)
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_vel=not_run))
  assert not flight["measured"] and math.isnan(flight["reaction_time"])
  twin_ended = np.where(np.arange(steps)[:, None] < 15, 0.0, np.nan)  # its last frame 14: measured up to it
  flight = _flight(_frames(steps, root, root_vel, ball, ball_vel, twin_vel=twin_ended))
  assert flight["measured"] and math.isnan(flight["reaction_time"])
  frames = _frames(steps, root, root_vel, ball, ball_vel)
  for key in ("twin_vel", "twin_hit", "twin_in_step"):  # measured without twins: no reaction read
    frames.pop(key)
  assert not _flight(frames)["measured"]
  stats = ev.summarise([[[_flight(_frames(steps, root, root_vel, ball, ball_vel, twin_vel=v))] for v in
                         (None, not_run, root_vel[:, :2])]], resamples=20)  # fmt: skip
  assert stats["measured"]["mean"] == pytest.approx(2 / 3) and stats["reacted"]["mean"] == 0.5
  assert stats["reacted"]["n"] == 2


def test_short_flights_are_not_counted():
  """A shot 2.5 s from arrival with 40 frames left never arrived: it does not count."""
  steps = 40
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 0, (0.0, 0.0, 0.0))
  (flight,) = ev.flights(_frames(steps, root, root_vel, ball, ball_vel), ev.EvalConfig(controllers=("still",)))[0]
  assert not flight["counted"]


@pytest.mark.parametrize(
  "start, velocity", [((5.0, 0.0, 0.5), (-2.0, 0.0, 0.0)), ((3.1, -1.2, 0.9), (-1.7, 0.6, -0.2))]
)
def test_a_twin_runs_exactly_as_long_as_a_counted_flight_must_last(start, velocity):
  """The twin's window and the eval's count rest on one straight arrival time: a flight of
  ``window`` steps after its shot counts, one a step shorter does not."""
  margin = 3
  ball0, root0, vel = np.asarray(start), np.array([0.0, 0.0, 0.5]), np.asarray(velocity)
  mjm = types.SimpleNamespace(opt=types.SimpleNamespace(timestep=DT))
  env = types.SimpleNamespace(
    num_worlds=1,
    num_balls=1,
    frame_skip=1,
    mjm=mjm,
    ball_pos=torch.tensor(ball0[None, None]),
    root_pos=torch.tensor(root0[None]),
    ball_vel=torch.tensor(vel[None, None]),
  )
  window = Twins(env, steps=1, arrival_margin=margin)._window(0, torch.tensor([True]))
  by_hand = math.ceil(np.linalg.norm(ball0 - root0) / np.linalg.norm(vel) / DT) + margin
  assert window == by_hand
  for steps, counted in ((window + 1, True), (window, False)):
    ball, ball_vel = _straight_ball(steps, start, velocity)
    root, root_vel = _root(steps, 0, (0.0, 0.0, 0.0))
    assert _flight(_frames(steps, root, root_vel, ball, ball_vel), arrival_margin=margin)["counted"] == counted


def test_flights_shot_at_a_flipped_robot_are_counted_apart():
  """Three episodes of one flight each, by hand: upright and missed, upright and hit, on its back
  and hit. Flipped 1 of 3; hit rates 1 of 2 upright, 1 of 1 flipped; up 0 (on its side) is upright."""
  steps = 80
  ball, ball_vel = _straight_ball(steps)
  root, root_vel = _root(steps, 0, (0.0, 0.0, 0.0))
  hit = np.zeros(steps, bool)
  hit[50:] = True
  config = ev.EvalConfig(controllers=("still",))
  cases = ((np.zeros(steps), None), (np.zeros(steps), hit), (np.full(steps, -0.4), hit))
  episodes = [
    ev.flights(_frames(steps, root, root_vel, ball, ball_vel, hit=h, root_up=up), config)[0] for up, h in cases
  ]
  assert [ep[0]["flipped"] for ep in episodes] == [False, False, True]
  stats = ev.summarise([episodes], resamples=50)
  assert stats["flipped"]["mean"] == pytest.approx(1 / 3) and stats["flipped"]["n"] == 3
  assert stats["hit_rate_upright"]["mean"] == 0.5 and stats["hit_rate_upright"]["n"] == 2
  assert stats["hit_rate_flipped"] == {"mean": 1.0, "lo": 1.0, "hi": 1.0, "n": 1}
  assert stats["hit_rate"]["mean"] == pytest.approx(2 / 3)


def test_hit_rates_by_arrival_time_part_fast_balls_from_slow():
  """Balls shot from 5 m at 2 m/s (2.5 s to arrive; one hit of two) and at 7 m/s (5/7 s; hit):
  two bands, each with its own hit rate; the empty bands are left out."""
  steps, hit = 80, np.zeros(80, bool)
  hit[40:] = True
  root, root_vel = _root(steps, 0, (0.0, 0.0, 0.0))
  episodes = []
  for speed, h in ((2.0, None), (2.0, hit), (7.0, hit)):
    ball, ball_vel = _straight_ball(steps, velocity=(-speed, 0.0, 0.0))
    episodes.append([_flight(_frames(steps, root, root_vel, ball, ball_vel, hit=h))])
  assert [ep[0]["arrival"] for ep in episodes] == pytest.approx([2.5, 2.5, 5.0 / 7.0])
  bands = ev.summarise([episodes], resamples=50)["hit_rate_by_arrival"]
  assert list(bands) == ["0.7-0.8 s", "2-4 s"]
  assert bands["0.7-0.8 s"]["mean"] == 1.0 and bands["0.7-0.8 s"]["n"] == 1
  assert bands["2-4 s"]["mean"] == 0.5 and bands["2-4 s"]["n"] == 2


@pytest.mark.parametrize("robot", ["ant", "go1"])
def test_root_up_against_mujoco_on_random_orientations(robot):
  """env.root_up is the z-z entry of the root's rotation matrix (mju_quat2Mat) for any unit quaternion."""
  env = wdodge.make("DodgeBall-v0", 8, robot=robot)
  assert (env.root_up > 0.9).all()  # the reset pose stands
  quat = np.random.default_rng(3).normal(size=(8, 4))
  quat /= np.linalg.norm(quat, axis=1, keepdims=True)
  adr = env._layout.root_qposadr + 3
  env.state["qpos"][:, adr : adr + 4] = torch.as_tensor(quat, dtype=env.state["qpos"].dtype)
  matrix = np.zeros(9)
  for q, up in zip(quat, env.root_up.numpy()):
    mujoco.mju_quat2Mat(matrix, q)
    assert up == pytest.approx(matrix[8], abs=1e-6)


def test_bootstrap_intervals():
  r = np.random.default_rng(0)
  episodes = [r.random(10) < 0.3 for _ in range(200)]
  stat = ev.bootstrap([[e.astype(float) for e in episodes]], 1000)
  pooled = np.concatenate(episodes).mean()
  assert stat["mean"] == pytest.approx(pooled) and stat["n"] == 2000
  # The 95 % interval of a proportion of 2,000 draws (clusters of 10 independent ones): +- 1.96 sqrt(p q / n).
  half = 1.96 * math.sqrt(pooled * (1 - pooled) / 2000)
  assert stat["lo"] == pytest.approx(pooled - half, abs=0.01) and stat["hi"] == pytest.approx(pooled + half, abs=0.01)
  constant = ev.bootstrap([[np.full(5, 2.0)] * 4, [np.full(5, 2.0)] * 3], 100)
  assert constant == {"mean": 2.0, "lo": 2.0, "hi": 2.0, "n": 35}
  # Training seeds apart: the interval spans the seeds' spread, not the episodes' alone.
  seeds = ev.bootstrap([[np.full(5, 0.0)] * 50, [np.full(5, 1.0)] * 50], 400)
  assert seeds["lo"] == 0.0 and seeds["hi"] == 1.0
  nan = ev.bootstrap([[np.array([np.nan])]], 10)
  assert nan["n"] == 0 and math.isnan(nan["mean"])


def test_ball_view_takes_the_nearest_seen_ball():
  obs = torch.zeros(2, 4 + 18)
  obs[:, :4] = 7.0
  obs[0, 4:10] = torch.tensor([3.0, 0, 0, 1, 1, 1])
  obs[0, 10:16] = torch.tensor([1.0, 1, 0, 2, 2, 2])
  obs[1, 16:22] = torch.tensor([0.0, 4, 0, 3, 3, 3])  # the only one seen
  view = ev.ball_view(obs, 4, 3)
  np.testing.assert_array_equal(view[0], [7, 7, 7, 7, 1, 1, 0, 2, 2, 2])
  np.testing.assert_array_equal(view[1], [7, 7, 7, 7, 0, 4, 0, 3, 3, 3])


def test_fit_pads_missing_balls_and_refuses_other_sizes():
  class Env:
    state_size, num_balls = 4, 1

  obs = torch.arange(10.0)[None]
  np.testing.assert_array_equal(ev._fit(obs, 22, Env), torch.cat([obs, torch.zeros(1, 12)], dim=1))
  with pytest.raises(ValueError, match=r"the policy takes obs of size 13; the env gives 10 \(1 ball\)"):
    ev._fit(obs, 13, Env)


def test_bad_config_is_refused(tmp_path):
  with pytest.raises(ValueError, match=r"controllers must be among"):
    ev.EvalConfig(controllers=("still", "jump"))
  with pytest.raises(ValueError, match=r"low must name a low-level policy.pt for \['steady'\]"):
    ev.EvalConfig(controllers=("steady",))
  presets = r"task must be a dodge-ball preset, one of \['DodgeBall-v0', 'DodgeBallReact-v0'\], got 'Direction-v0'"
  with pytest.raises(ValueError, match=presets):
    ev.EvalConfig(task="Direction-v0", controllers=("still",))
  for name, unit in (("reaction_threshold", "m/s"), ("dodger_margin", "m")):
    for value in (0.0, float("inf"), True):  # inf: nothing could ever count as a reaction, or every ball as a threat
      with pytest.raises(ValueError, match=rf"{name} must be a finite number > 0 \({unit}\), got {value}"):
        ev.EvalConfig(controllers=("still",), **{name: value})
  with pytest.raises(ValueError, match=r"reaction must be True or False, got 1"):
    ev.EvalConfig(controllers=("still",), reaction=1)
  with pytest.raises(ValueError, match=r"controllers must be among .*, at least one, got \[\]"):
    ev.EvalConfig(controllers=())
  with pytest.raises(ValueError, match=r"controllers must be a tuple, got None"):
    ev.EvalConfig(controllers=None)
  with pytest.raises(
    ValueError, match=r"robot must be one of \['ant', 'go1'\] \(wdodge.robots.register adds one\), got 'spot'"
  ):
    ev.EvalConfig(controllers=("still",), robot="spot")
  for steps in (0, -5, 1000):
    with pytest.raises(ValueError, match=rf"episode_steps must be None or an int in \[1, 999\].*got {steps}"):
      ev.EvalConfig(controllers=("still",), episode_steps=steps)
  with pytest.raises(ValueError, match=r"arrival_margin must be an int >= 0 \(env steps\), got -1"):
    ev.EvalConfig(controllers=("still",), arrival_margin=-1)
  with pytest.raises(ValueError, match=r"paths must be an int >= 1, got 0"):
    ev.EvalConfig(controllers=("still",), paths=0)
  with pytest.raises(ValueError, match=r"num_worlds must be an int >= 1, got 0"):
    ev.EvalConfig(num_worlds=0)  # the bad value is named before the default controllers' missing --low
  for seeds in ((), (11, 11), (-1,)):  # a repeated seed would count its episodes twice
    accepted = r"env seeds, distinct ints in \[0, 2\*\*32\), at least one"
    with pytest.raises(ValueError, match=rf"seeds must be {accepted}, got \[{', '.join(map(str, seeds))}\]"):
      ev.EvalConfig(controllers=("still",), seeds=seeds)
  missing = tmp_path / "nope.pt"
  with pytest.raises(ValueError, match=rf"high must name an existing policy.pt file, got '{missing}'"):
    ev.EvalConfig(controllers=("feudal",), low=pathlib.Path(__file__), high=(missing,))
  with pytest.raises(ValueError, match=rf"low must name an existing policy.pt file, got '{tmp_path}'"):
    ev.EvalConfig(controllers=("steady",), low=tmp_path)
  (tmp_path / "afile").write_text("")
  for out in (tmp_path / "afile", tmp_path / "afile" / "eval"):  # refused before the rollouts, not after them
    with pytest.raises(ValueError, match=rf"out must be None or a folder \(or a path to make one\), got '{out}'"):
      ev.EvalConfig(controllers=("still",), out=out)


def test_each_observation_runs_its_own_policies():
  here, low = pathlib.Path(__file__), dict(low=pathlib.Path(__file__))
  partial_only = ev.EvalConfig(controllers=("feudal", "flat"), observations=("partial",), high_partial=(here,),
                               flat_partial=(here,), **low)  # fmt: skip
  expected = [("feudal/partial", "feudal", "partial", here), ("flat/partial", "flat", "partial", here)]
  assert ev.runs(partial_only) == expected
  both = ev.EvalConfig(controllers=("feudal",), observations=("full", "partial"), high=(here,), **low)
  assert ev.runs(both) == [("feudal", "feudal", "full", here), ("feudal/partial", "feudal", "partial", here)]
  with pytest.raises(ValueError, match=r"high must name at least one high-level policy.pt for feudal under the full"):
    ev.EvalConfig(controllers=("feudal",), observations=("full", "partial"), high_partial=(here,), **low)
  with pytest.raises(ValueError, match=r"flat_partial or flat must name at least one end-to-end policy.pt for flat "
                                       r"under the partial observation"):  # fmt: skip
    ev.EvalConfig(controllers=("flat",), observations=("partial",))
  with pytest.raises(ValueError, match=r"high_partial runs under the partial observation only: add partial to "
                                       r"observations \(got \('full',\)\)"):  # fmt: skip
    ev.EvalConfig(controllers=("feudal",), high=(here,), high_partial=(here,), **low)
  with pytest.raises(ValueError, match=r"high name policies that only feudal runs: add feudal to controllers "
                                       r"\(got \('still',\)\)"):  # fmt: skip
    ev.EvalConfig(controllers=("still",), high=(here,))


def test_wrong_checkpoints_are_refused_before_any_run(tmp_path):
  """A file for another robot, level or obs fails at once, naming its argument: no controller
  before it has run (and its minutes been lost)."""
  from wdodge.sac import SAC, SACConfig  # noqa: PLC0415
  from wdodge.sac import checkpoint as ckpt  # noqa: PLC0415

  ant = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0)
  paths = {}
  for name, obs_size, action_size in (("low", ant.state_size + 2, 8), ("high", ant.obs_size, 2),
                                      ("high_go1", 41, 2), ("flat", ant.obs_size, 8),
                                      ("high_angle", ant.obs_size, 1)):  # fmt: skip
    agent = SAC(obs_size, action_size, SACConfig(hidden_sizes=(8,)), "cpu")
    paths[name] = tmp_path / f"{name}.pt"
    ckpt.save_atomic({"agent": agent.policy_state_dict()}, paths[name])
  lines = []
  base = dict(num_worlds=1, seeds=(0,), episode_steps=5, bootstrap=10, low=paths["low"])
  cases = [
    (dict(controllers=("still", "flat"), flat=(paths["high"],)),
     rf"flat '{paths['high']}': the policy outputs 2 actions; flat needs the ant's \(8\)"),
    (dict(controllers=("still", "feudal"), high=(paths["flat"],)),
     rf"high '{paths['flat']}': the high level's action size \(the subgoal's\) must be 2 \(a vector\) or 1"),
    (dict(controllers=("still", "feudal"), high=(paths["high"],), high_partial=(paths["high_go1"],),
          observations=("full", "partial")),
     rf"high_partial '{paths['high_go1']}': the policy takes obs of size 41; the env gives 33 \(1 ball\)"),
    (dict(controllers=("steady",), low=pathlib.Path(__file__)), r"low: checkpoint .*test_eval.py"),
    (dict(controllers=("steady",), robot="go1"), r"low: a low level for this robot takes obs of size 37"),
  ]  # fmt: skip
  for fields, message in cases:
    with pytest.raises(ev.CheckpointMismatch, match=message):
      ev.evaluate(ev.EvalConfig(**{**base, **fields}), log=lines.append)
  assert lines == []
  with pytest.raises(SystemExit, match=r"wdodge.eval: error: flat '.*high.pt': the policy outputs 2 actions"):
    ev.main(ev.EvalConfig(**{**base, **cases[0][0]}))  # the command line: the message, no traceback
  angle = ev.evaluate(ev.EvalConfig(**base, controllers=("feudal",), high=(paths["high_angle"],)), log=lines.append)
  assert set(angle["results"]) == {"feudal"}  # a high level of --feudal.subgoal angle (one action) is walked


def test_evaluate_end_to_end(tmp_path):
  """A short React-v0 episode: the flights' hits are the env's hit counters, and the files are written."""
  config = ev.EvalConfig(task="DodgeBallReact-v0", controllers=("still",), observations=("full", "partial"),
                         num_worlds=3, seeds=(1,), episode_steps=70, bootstrap=50, out=tmp_path, paths=5)  # fmt: skip
  lines = []
  summary = ev.evaluate(config, log=lines.append)
  n = summary["results"]["still"]["flights"]
  assert f"hit rate upright {ev._fmt(summary['results']['still']['hit_rate_upright'])} of " in lines[0]
  assert lines[0].endswith(f" of {summary['results']['still']['hit_rate_flipped']['n']}") and n > 0
  env = wdodge.make("DodgeBallReact-v0", num_worlds=3, seed=1)
  env.reset()
  for _ in range(70):
    env.step(torch.zeros(3, env.action_size))
  flights = summary["_flights"]["still"][0]
  assert [sum(f["hit"] for f in world) for world in flights] == env.info["hits"].tolist()
  assert [len(world) for world in flights] == env.info["balls_spawned"].tolist() == [3, 3, 3]
  saved = json.loads((tmp_path / "eval.json").read_text())
  assert set(saved["results"]) == {"still"}  # a built-in runs once: it never reads the balls
  assert saved["machine"] == machine.card_name("cpu") != ""  # CPU rollouts part between CPU models
  counted = [f for world in flights for f in world if f["counted"]]
  assert saved["results"]["still"]["hit_rate"]["mean"] == pytest.approx(np.mean([f["hit"] for f in counted]))
  assert saved["results"]["still"]["flights"] == len(counted) > 0
  assert sum(band["n"] for band in saved["results"]["still"]["hit_rate_by_arrival"].values()) == len(counted)
  for name in ("hit_rate.png", "reaction.png", "paths.png", "hit_by_arrival.png"):
    assert (tmp_path / name).stat().st_size > 1000
  # Three steps: no flight lasts long enough to count, so no statistic has a value: null, not NaN.
  lines = []
  ev.evaluate(dataclasses.replace(config, episode_steps=3, out=tmp_path / "short"), log=lines.append)
  assert lines == ["           still: no flight counted in 3 steps: one counts from its shot to its straight arrival "
                   "plus arrival_margin (5) steps; give a longer episode_steps"]  # fmt: skip
  short = json.loads((tmp_path / "short" / "eval.json").read_text(), parse_constant=pytest.fail)
  assert short["results"]["still"]["hit_rate"] == {"mean": None, "lo": None, "hi": None, "n": 0}


def test_checkpoints_drive_the_env_and_several_are_training_seeds(tmp_path):
  """Flat checkpoints act on the env's obs; a one-ball feudal high level on the nearest ball;
  two flat checkpoints are two training-seed groups."""
  from wdodge.sac import SAC, SACConfig  # noqa: PLC0415
  from wdodge.sac import checkpoint as ckpt  # noqa: PLC0415

  env = wdodge.make("DodgeBallReact-v0", num_worlds=2, seed=0)
  paths = {}
  for name, obs_size, action_size in (("flat0", env.obs_size, 8), ("flat1", env.obs_size, 8),
                                      ("high", env.state_size + 6, 2), ("low", env.state_size + 2, 8)):  # fmt: skip
    torch.manual_seed(len(paths))
    agent = SAC(obs_size, action_size, SACConfig(hidden_sizes=(16,)), "cpu")
    paths[name] = tmp_path / f"{name}.pt"
    ckpt.save_atomic({"agent": agent.policy_state_dict()}, paths[name])
  config = ev.EvalConfig(task="DodgeBallReact-v0", controllers=("flat", "feudal"), low=paths["low"],
                         high=(paths["high"],), flat=(paths["flat0"], paths["flat1"]), num_worlds=2, seeds=(0,),
                         episode_steps=30, bootstrap=20)  # fmt: skip
  obs = env.reset()
  flat = ev.make_controller("flat", env, config, 0, paths["flat0"])
  torch.testing.assert_close(flat(obs), ev.FrozenPolicy.from_checkpoint(paths["flat0"], "cpu")(obs))
  feudal = ev.make_controller("feudal", env, config, 0, paths["high"])
  high = ev.FrozenPolicy.from_checkpoint(paths["high"], "cpu")
  low = ev.FrozenLowLevel.from_checkpoint(paths["low"], "cpu")
  expected = low(obs[:, : env.state_size], subgoal(high(ev.ball_view(obs, env.state_size, 3))))
  torch.testing.assert_close(feudal(obs), expected)
  summary = ev.evaluate(config, log=lambda line: None)
  assert len(summary["_flights"]["flat"]) == 2 and len(summary["_flights"]["feudal"]) == 1


def test_a_reseeded_env_rolls_out_as_a_fresh_one():
  """The evaluation keeps one env per observation and reseeds it per run: after another
  run on it, a rollout with seed s is the rollout of a fresh env made with seed s."""
  controller = lambda obs: torch.sin(3.0 * obs[:, :8])  # noqa: E731  (acts on what it sees: RNG-free)
  env = wdodge.make("DodgeBall-v0", 3, partial=True)
  ev.rollout(env, controller, 120, seed=5)
  reused = ev.rollout(env, controller, 120, seed=7)
  fresh = ev.rollout(wdodge.make("DodgeBall-v0", 3, seed=7, partial=True), controller, 120)
  assert reused.keys() == fresh.keys() and reused["spawned"].any()
  for key in reused:
    np.testing.assert_array_equal(reused[key], fresh[key], err_msg=key)


def test_a_high_level_used_otherwise_than_it_was_trained_is_warned_of(tmp_path):
  """Its run's k, low level and observation, where the file records them: another one
  evaluates a policy that never acted so."""
  from wdodge.feudal import low_sha256  # noqa: PLC0415
  from wdodge.sac import SAC, SACConfig  # noqa: PLC0415
  from wdodge.sac import checkpoint as ckpt  # noqa: PLC0415

  env = wdodge.make("DodgeBall-v0", num_worlds=1, seed=0)
  paths = {name: tmp_path / f"{name}.pt" for name in ("low", "other_low", "high")}
  for name, obs_size, action_size in (("low", env.state_size + 2, 8), ("other_low", env.state_size + 2, 8)):
    agent = SAC(obs_size, action_size, SACConfig(hidden_sizes=(8,)), "cpu")
    ckpt.save_atomic({"agent": agent.policy_state_dict()}, paths[name])
  # as a DodgeBall-v0 run's config.json holds its env (a pair as a list)
  trained = {"feudal": {"k": 5}, "env": {"partial": True, "num_balls": 1, "ball_speed": 2.0, "spawn_distance": 5.0,
             "lead_aim": False}, "low_sha256": low_sha256(paths["low"])}  # fmt: skip
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(8,)), "cpu")
  ckpt.save_atomic({"agent": high.policy_state_dict(), "config": trained}, paths["high"])
  base = dict(controllers=("feudal",), low=paths["low"], high=(paths["high"],), observations=("partial",))
  react = {**trained, "env": {"partial": True, "num_balls": 3, "ball_speed": [5.0, 7.0], "spawn_distance": [3.0, 5.0],
           "lead_aim": True}}  # fmt: skip
  paths["react"] = tmp_path / "react.pt"
  ckpt.save_atomic({"agent": high.policy_state_dict(), "config": react}, paths["react"])
  with warnings.catch_warnings():
    warnings.simplefilter("error")
    ev.check_policies(ev.EvalConfig(**base), env)  # as trained: nothing to say
    ev.check_policies(ev.EvalConfig(**{**base, "high": (paths["react"],), "task": "DodgeBallReact-v0"}), env)
  for fields, message in (
    (dict(k=10), r"trained with feudal.k=5 \(here 10\)"),
    (dict(low=paths["other_low"]), "trained with another low level"),
    (dict(observations=("full",)), r"trained with env.partial=True \(here False\)"),
    (
      dict(task="DodgeBallReact-v0"),
      r"trained with env.ball_speed=2.0 \(here \(5.0, 7.0\)\), env.lead_aim=False "
      r"\(here True\), env.num_balls=1 \(here 3\), env.spawn_distance=5.0 \(here \(3.0, 5.0\)\)",
    ),
  ):
    with pytest.warns(UserWarning, match=message):
      ev.check_policies(ev.EvalConfig(**{**base, **fields}), env)
  feudal = render.RenderConfig(high_checkpoint=paths["high"], low_checkpoint=paths["low"], partial=True, k=3)
  with pytest.warns(UserWarning, match=r"trained with feudal.k=5 \(here 3\)"):
    render.make_policy(feudal, env)


def test_a_statistic_without_values_prints_as_a_dash():
  nan = float("nan")
  assert ev._fmt({"mean": nan, "lo": nan, "hi": nan, "n": 4}, count=True) == "- of 4"  # no flight reacted
  assert ev._fmt({"mean": 0.25, "lo": 0.0, "hi": 0.5, "n": 4}, count=True) == "0.250 [0.000, 0.500] of 4"
