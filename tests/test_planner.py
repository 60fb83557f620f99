"""The planner (wdodge.planner): its lookahead copies step as the real env does, to the bit on
the CPU; its choice is the candidate that scores best when each is tried by hand in the real
env, and it escapes a ball the steady walk takes; a ball hidden from it moves it no more than
its twin; bad input names its field."""

import math
import pathlib

import pytest
import torch

import wdodge
from wdodge import eval as ev
from wdodge.controllers import Dodger
from wdodge.feudal import FrozenLowLevel
from wdodge.kernels.dodgeball.respawn import HIT
from wdodge.planner import PENALTY, Planner
from wdodge.reaction import Twins
from wdodge.sac.collect import state_part

LOW = pathlib.Path(__file__).parents[1] / "results" / "training-healthy" / "h200" / "low_policy.pt"  # direction


def _walk(env, low, goal, steps):
  """Steps ``env`` from a reset, the low level walking ``goal``; returns the obs."""
  obs = env.reset()
  for _ in range(steps):
    obs, *_ = env.step(low(state_part(obs, env.state_size), goal))
  return obs


def test_a_lookahead_copy_steps_as_its_world_to_the_bit():
  env = wdodge.make("DodgeBallReact-v0", 2, seed=1)
  low = FrozenLowLevel.from_checkpoint(LOW, "cpu")
  planner = Planner(env, low, k=2, margin=2.0, bearings=1)
  m = planner.num_candidates
  assert m == 4  # away, its opposite, the held command, one bearing: a direction low level has no stop
  goal = torch.tensor([[0.6, 0.8], [-1.0, 0.0]])
  obs = _walk(env, low, goal, 12)  # ball 0 in flight (shot at step 0)
  look_obs = planner.replicate()
  for _ in range(6):
    obs, *_ = env.step(low(state_part(obs, env.state_size), goal))
    look_obs, *_ = planner.lookahead.step(planner.act(look_obs, goal.repeat_interleave(m, 0)))
  real, copies = env.get_state(), planner.lookahead.get_state()
  assert (real["ball_status"][:, 0] == HIT).all()  # ball 0 hit both worlds: the copies took the same hit
  for name, value in real.items():
    if name != "identity":
      assert torch.equal(copies[name], value.repeat_interleave(m, 0)), name


def test_a_state_field_not_per_world_fails_loudly(monkeypatch):
  env = wdodge.make("DodgeBallReact-v0", 2, seed=1)
  planner = Planner(env, FrozenLowLevel.from_checkpoint(LOW, "cpu"), k=2, margin=2.0, bearings=1)
  env.reset()
  state = env.get_state()
  monkeypatch.setattr(env, "get_state", lambda: {**state, "time": state["time"][:1]})
  with pytest.raises(ValueError, match=r"state\['time'\] has shape \(1,\), not one row per world \(2\)"):
    planner.replicate()


def _by_hand(env, low, state, command, steps):
  """(N,) the planner's score of ``command`` (N, 2) held ``steps`` steps, tried in ``env`` from
  ``state``; and whether a ball hit in those steps."""
  obs = env.set_state(state)
  hit = torch.zeros(env.num_worlds, dtype=torch.bool)
  flipped, closest = hit.clone(), torch.full((env.num_worlds,), torch.inf)
  for _ in range(steps):
    obs, *_, info = env.step(low(state_part(obs, env.state_size), command))
    hit |= (info["ball_status"] == HIT).any(dim=1)  # every ball in flight at the start (one ball)
    flipped |= env.root_up < 0.0
    closest = torch.minimum(closest, (env.ball_pos - env.root_pos[:, None]).norm(dim=-1).amin(dim=1))
  return closest - PENALTY * (2.0 * hit.float() + flipped.float()), hit


def test_the_planner_takes_the_best_candidate_and_escapes_a_ball_the_steady_walk_takes():
  """One ball, 5 m/s from 4 m, lead-aimed at an ant that has walked +x for 30 steps (seed 1,
  6 worlds): each candidate, tried by hand in the real env, scores as the planner's lookahead
  scored it; the planner commands the best; in world 5 the steady walk (the held +x) is hit
  and the planner's command is not."""
  env = wdodge.make("DodgeBallReact-v0", 6, seed=1, num_balls=1, ball_speed=(5.0, 5.0), spawn_distance=(4.0, 4.0),
                    respawn_phase=30)  # fmt: skip
  low = FrozenLowLevel.from_checkpoint(LOW, "cpu")
  planner = Planner(env, low, k=2, margin=2.0)
  steady = planner.goal.clone()
  obs = _walk(env, low, steady, 30)
  assert env.info["ball_spawned"].all()  # just shot
  state = env.get_state()
  away, threat, time = planner.imminent()
  # The dodger reads each line against where the root stands: in worlds 0 and 4 it misses by
  # over 2 m. Relative to the walking root, a ball led at it heads at it: a threat in every world.
  assert Dodger(env, low, k=2, margin=2.0).imminent()[1].tolist() == [False, True, True, True, False, True]
  assert threat.all()
  candidates = planner.candidates(away)
  torch.testing.assert_close(candidates[:, :3], torch.stack([away, -away, steady], dim=1))
  torch.testing.assert_close(candidates[0, 3:], torch.tensor([[math.cos(a), math.sin(a)] for a in
                                                              torch.arange(8) * math.pi / 4]))  # fmt: skip
  steps = math.ceil(float(time[threat].max()) / planner.dt) + planner.horizon_margin
  scored = planner.score(candidates, steps)
  by_hand = [_by_hand(env, low, state, candidates[:, c], steps) for c in range(planner.num_candidates)]
  assert torch.equal(scored, torch.stack([score for score, _ in by_hand], dim=1))
  env.set_state(state)
  planner(obs)  # its first decision
  best = scored.argmax(dim=1)
  torch.testing.assert_close(planner.goal[threat], candidates[threat, best[threat]])
  torch.testing.assert_close(planner.goal[~threat], steady[~threat])  # no threat: on as the dodger walks
  hits = torch.stack([hit for _, hit in by_hand], dim=1)
  assert hits[5, 2] and not hits[5, best[5]], hits[5]


def test_a_ball_hidden_from_the_planner_reads_no_reaction_in_its_twins():
  """DodgeBallReact-v0's three balls shot every 40 steps at an ant (2 worlds, 120 steps), ball 0
  hidden from the planner: its twins, which hide that ball too, step as the planner does
  (no reaction to ball 0), while it reacts to most flights of the balls it reads."""
  config = ev.EvalConfig(task="DodgeBallReact-v0", controllers=("planner",), low=LOW, k=2, planner_bearings=1,
                         num_worlds=2, seeds=(5,), episode_steps=120, bootstrap=20)  # fmt: skip
  env = wdodge.make("DodgeBallReact-v0", 2, respawn_period=40)
  planner = Planner(env, FrozenLowLevel.from_checkpoint(LOW, "cpu"), k=2, margin=2.0, bearings=1, hidden={0})
  frames = ev.rollout(env, planner, 120, seed=5, twins=Twins(env, 120, config.arrival_margin))
  counted = [f for world in ev.flights(frames, config) for f in world if f["counted"] and f["measured"]]
  reacted = {b: [not math.isnan(f["reaction_time"]) for f in counted if f["ball"] == b] for b in range(3)}
  assert len(reacted[0]) >= 4 and not any(reacted[0]), reacted
  shown = reacted[1] + reacted[2]
  assert len(shown) >= 8 and sum(shown) > 0.5 * len(shown), reacted


def test_eval_builds_the_planner_and_bad_input_names_its_field(tmp_path):
  config = ev.EvalConfig(task="DodgeBallReact-v0", controllers=("planner",), low=LOW, k=3, planner_bearings=5,
                         planner_horizon=9, num_worlds=2)  # fmt: skip
  env = wdodge.make("DodgeBallReact-v0", 2)
  planner = ev.make_controller("planner", env, config, 0, None)
  assert (type(planner), planner.k, planner.bearings, planner.horizon, planner.num_candidates) == (Planner, 3, 5, 9, 8)
  assert planner.lookahead.num_worlds == 16
  for field, value in (("planner_bearings", 0), ("planner_horizon", 101)):
    with pytest.raises(ValueError, match=f"{field} must be an int in \\[1, "):
      ev.EvalConfig(task="DodgeBallReact-v0", controllers=("planner",), low=LOW, **{field: value})
  low = FrozenLowLevel.from_checkpoint(LOW, "cpu")
  for field, value in (("bearings", 65), ("horizon", 0), ("horizon_margin", -1)):
    with pytest.raises(ValueError, match=f"^{field} must be an int in \\["):
      Planner(env, low, k=2, margin=2.0, **{field: value})
