"""Several balls, their aim and dynamics, and the presets, measured through the env on Warp's CPU device."""

import pathlib

import gymnasium
import numpy as np
import pytest
import torch

import wdodge
from wdodge import models, robots

FIXTURE = pathlib.Path(__file__).parent / "data" / "dodgeball_v0_rollout.npz"
SO = 27  # the ant's s_o


def _rollout(kind: str, **config):
  """The rollout the fixture recorded on the single-ball code: 3 worlds, seed 4, 300 steps
  (random actions, partial obs, or zero torques), every 5th obs, every reward and hit count."""
  env = wdodge.make("DodgeBall-v0", num_worlds=3, seed=4, max_episode_steps=130, respawn_period=60,
                    partial=kind == "partial", **config)  # fmt: skip
  env.reset()
  generator = torch.Generator().manual_seed(0)
  scale = 0 if kind == "still" else 2
  obs_record, rewards, hits = [], [], []
  for t in range(300):
    action = torch.rand(3, env.action_size, generator=generator) * scale - scale / 2
    obs, reward, _, _, info = env.step(action)
    rewards.append(reward.clone())
    hits.append(info["hits"].clone())
    if t % 5 == 0:
      obs_record.append(obs.clone())
  return torch.stack(obs_record).numpy(), torch.stack(rewards).numpy(), torch.stack(hits).numpy()


@pytest.mark.parametrize("kind", ["full", "partial", "still"])
def test_one_ball_reproduces_the_single_ball_task(kind):
  """B = 1 aimed at the torso is the paper's DodgeBall-v0 bit for bit (fixture recorded before several balls)."""
  ref = np.load(FIXTURE)
  obs, reward, hits = _rollout(kind)
  np.testing.assert_array_equal(obs, ref[f"{kind}_obs"])
  np.testing.assert_array_equal(reward, ref[f"{kind}_reward"])
  np.testing.assert_array_equal(hits, ref[f"{kind}_hits"])
  if kind == "still":
    assert (hits.max(axis=0) > 0).all()


@pytest.fixture(scope="module")
def three_balls():
  """A motionless ant under three balls at 5 m/s (1 s flights; periods 30, 40, 50; phases 0, 10, 25), 120 steps."""
  env = wdodge.make("DodgeBall-v0", num_worlds=4, seed=2, num_balls=3, respawn_period=(30, 40, 50),
                    respawn_phase=(0, 10, 25), ball_speed=5.0, max_episode_steps=120)  # fmt: skip
  obs0 = env.reset().clone()
  record = {k: [] for k in ("obs", "reward", "spawned", "status", "hits", "balls", "ball_pos", "ball_vel", "root")}
  action = torch.zeros(4, env.action_size)
  for _ in range(119):
    obs, reward, _, _, info = env.step(action)
    for key, value in (("obs", obs), ("reward", reward), ("spawned", info["ball_spawned"]),
                       ("status", info["ball_status"]), ("hits", info["hits"]), ("balls", info["balls_spawned"]),
                       ("ball_pos", env.ball_pos), ("ball_vel", env.ball_vel), ("root", env.root_pos)):  # fmt: skip
      record[key].append(value.clone())
  return env, obs0, {k: torch.stack(v) for k, v in record.items()}


def test_obs_layout_of_several_balls(three_balls):
  env, obs0, rec = three_balls
  assert env.num_balls == 3 and env.obs_size == SO + 18 and obs0.shape == (4, SO + 18)
  for b in range(3):
    ball = rec["obs"][..., SO + 6 * b : SO + 6 * b + 6]
    shown = rec["status"][..., b] != 2
    expected_pos = (rec["ball_pos"][:, :, b] - rec["root"]) * shown[..., None]
    np.testing.assert_allclose(ball[..., :3], expected_pos, atol=1e-5)
    np.testing.assert_allclose(ball[..., 3:], rec["ball_vel"][:, :, b] * shown[..., None], atol=1e-6)
  # Ball 2 waits until step 25: unseen, at rest above the ant.
  assert (rec["status"][:24, :, 2] == 2).all() and (rec["obs"][:24, :, SO + 12 :] == 0).all()
  assert (rec["ball_pos"][:24, :, 2, 2] > 50.0).all()


def test_each_ball_keeps_its_schedule(three_balls):
  env, obs0, rec = three_balls
  steps = torch.arange(1, 120)[:, None]  # record t is after env step t + 1
  period, phase = torch.tensor([30, 40, 50]), torch.tensor([0, 10, 25])
  expected = (steps >= phase) & ((steps - phase) % period == 0)
  np.testing.assert_array_equal(rec["spawned"], expected[:, None, :].expand(-1, 4, -1))
  np.testing.assert_array_equal(rec["balls"][:, 0], 1 + expected.sum(dim=1).cumsum(0))  # ball 0 shot at step 0
  # Every shot starts 5 m off at 5 m/s.
  for t, w, b in expected[:, None, :].expand(-1, 4, -1).nonzero().tolist():
    offset = rec["ball_pos"][t, w, b, :2] - rec["root"][t, w, :2]
    np.testing.assert_allclose(torch.linalg.norm(offset), 5.0, rtol=1e-4)
    np.testing.assert_allclose(torch.linalg.norm(rec["ball_vel"][t, w, b]), 5.0, rtol=1e-4)


def test_hits_count_once_per_ball_flight(three_balls):
  env, obs0, rec = three_balls
  status = rec["status"]
  became_hit = (status[1:] == 1) & (status[:-1] == 0)
  np.testing.assert_array_equal(rec["hits"][1:] - rec["hits"][:-1], became_hit.sum(dim=2))
  np.testing.assert_allclose(rec["reward"][1:], -5.0 * became_hit.sum(dim=2))
  assert rec["hits"][-1].min() >= 3, "a motionless ant is hit by the balls in flight"
  assert (rec["reward"] <= -10.0).any() or (became_hit.sum(dim=2) <= 1).all()


def test_lead_aim_hits_a_walker_that_aim_at_spawn_misses():
  """A torso carried at constant velocity: led shots hit it, the paper's aim at its position misses."""

  def hits(lead_aim):
    env = wdodge.make("DodgeBall-v0", num_worlds=8, seed=1, lead_aim=lead_aim, ball_speed=4.0, respawn_period=30,
                      reset_noise_scale=0.0)  # fmt: skip
    env.reset()
    velocity = torch.tensor([0.8, -0.6, 0.0])
    start = env.root_pos.clone()
    for step in range(1, 151):
      env.step(torch.zeros(8, env.action_size))
      # Carry the robot rigidly along a straight line clear of the floor (nothing slows it
      # within a step: no friction, no swinging legs); the shots of steps 30, 60, .. lead it.
      env.root_pos[:] = start + velocity * 0.05 * step
      env.root_pos[:, 2] = 1.5
      env.state["qvel"][:, :14] = 0.0
      env.root_vel[:] = velocity
      if step == 29:
        hits_before = env.info["hits"].clone()
    return int((env.info["hits"] - hits_before).sum()), int(env.info["balls_spawned"][0] - 1)

  (led, shots), (at_spawn, _) = hits(True), hits(False)
  assert shots == 5, shots  # steps 30 .. 150; the last has not arrived
  # Contacts within the flight still nudge the carried robot: most, not all, led shots hit.
  assert led >= 0.85 * 8 * (shots - 1) and at_spawn <= led / 2, (led, at_spawn)


def test_lobbed_balls_fall_on_a_motionless_ant():
  env = wdodge.make("DodgeBall-v0", num_worlds=4, seed=3, ball_gravity=9.81, respawn_period=60, max_episode_steps=61)
  env.reset()
  z0 = env.ball_pos[:, 0, 2].clone()
  peak = z0.clone()
  for _ in range(60):
    _, _, _, _, info = env.step(torch.zeros(4, env.action_size))
    peak = torch.maximum(peak, env.ball_pos[:, 0, 2])
  assert (peak > z0 + 5.0).all(), "not lobbed: a 2.5 s flight rises g T^2 / 8 ~ 7.7 m"
  assert (info["hits"] == 1).all()
  # Per world: a straight world beside a lobbed one, in one graph.
  env.set_params(torch.tensor([True, False, True, False]), ball_gravity=0.0)
  env.reset()
  for _ in range(20):
    env.step(torch.zeros(4, env.action_size))
  assert (env.ball_pos[0::2, 0, 2] < 1.0).all() and (env.ball_pos[1::2, 0, 2] > 2.0).all()


def test_state_round_trip_with_several_balls():
  env = wdodge.make("DodgeBallReact-v0", num_worlds=2, seed=6, max_episode_steps=80)
  env.reset()
  generator = torch.Generator().manual_seed(1)
  actions = [torch.rand(2, 8, generator=generator) * 2 - 1 for _ in range(60)]
  for a in actions[:20]:
    env.step(a)
  saved = env.get_state()
  first = torch.stack([env.step(a)[0].clone() for a in actions[20:]])
  other = wdodge.make("DodgeBallReact-v0", num_worlds=2, seed=9, max_episode_steps=80)
  other.reset()
  other.set_state(saved)
  np.testing.assert_array_equal(first, torch.stack([other.step(a)[0].clone() for a in actions[20:]]))


def test_presets_are_registered():
  env = wdodge.make("DodgeBallReact-v0", num_worlds=2, seed=0)
  assert env.num_balls == 3 and env.obs_size == SO + 18 and env.config.lead_aim
  assert env.params["respawn_phase"].tolist() == [[0, 33, 66]] * 2
  assert wdodge.make("DodgeBallReact-v0", num_balls=2).num_balls == 2  # fields still override the preset
  single = gymnasium.make("wdodge/DodgeBallReact-v0")
  assert single.observation_space.shape == (SO + 18,)
  single.close()


@pytest.mark.parametrize(
  ("fields", "message"),
  [
    ({"num_balls": 0}, r"num_balls must be an int in \[1, 64\]"),
    ({"num_balls": 1000}, r"num_balls must be an int in \[1, 64\]"),  # not a model compiled for minutes
    ({"num_balls": 2, "respawn_period": (10, 20, 30)}, r"respawn_period must be .* a tuple of num_balls \(2\)"),
    ({"respawn_phase": -1}, r"respawn_phase must be an int >= 0"),
    # The default stagger too, which set_params(max_episode_steps=20) refuses as well.
    ({"num_balls": 3, "max_episode_steps": 20}, r"respawn_phase must be < max_episode_steps.*at step 66 of 20"),
    ({"ball_speed": (3.0, 2.0)}, r"ball_speed must be .*, or a pair \(lo, hi\) of them with lo <= hi, got \(3.0, 2"),
    ({"ball_speed": float("nan")}, r"ball_speed must be a finite number > 0"),
    ({"ball_speed": (float("nan"), 2.0)}, r"ball_speed must be a finite number > 0, .*got \(nan, 2.0\)"),
    ({"ball_speed": (0.0, 2.0)}, r"ball_speed must be a finite number > 0, .*or a pair \(lo, hi\) of them"),
    ({"spawn_distance": (6.0, 4.0)}, r"spawn_distance must be .*or a pair \(lo, hi\) of them with lo <= hi"),
    ({"spawn_distance": (0.1, 4.0)}, r"spawn_distance must be a finite number > ball_radius \(0.15\)"),
    ({"spawn_arc": (1.0, 1.0)}, r"spawn_arc must be a pair \(lo, hi\) .*with lo < hi <= lo \+ 2 pi"),
    ({"spawn_arc": (0.0, 7.0)}, r"spawn_arc must be a pair \(lo, hi\) .*with lo < hi <= lo \+ 2 pi"),
    ({"aim_noise": -0.1}, r"aim_noise must be a finite number >= 0, at most 10000 in magnitude"),
    # Finite but past float32's squares: a shot from 1e30 m gave inf obs.
    ({"spawn_distance": 1e30}, r"spawn_distance must be .*, at most 10000 in magnitude"),
    ({"ball_speed": (1.0, 1e30)}, r"ball_speed must be .*, at most 10000 in magnitude"),
    ({"spawn_height": (0.3, 1e30)}, r"spawn_height must be .*, at most 10000 in magnitude"),
    ({"hit_reward": -3e38}, r"hit_reward must be a finite number, at most 1e\+06"),  # an inf return after 2 hits
    ({"reset_noise_scale": 1e12}, r"reset_noise_scale must be a finite number in \[0.0, 10.0\]"),
    ({"ball_gravity": -9.81}, r"ball_gravity must be a finite number >= 0, at most 10000 in magnitude"),
    ({"ball_gravity": 1e30}, r"ball_gravity must be a finite number >= 0, at most 10000 in magnitude"),
    ({"lead_aim": 1}, r"lead_aim must be True or False"),
  ],
)
def test_bad_config_is_refused(fields, message):
  with pytest.raises(ValueError, match=message):
    wdodge.DodgeBallConfig(**fields)


@pytest.fixture(scope="module")
def react():
  return wdodge.make("DodgeBallReact-v0", num_worlds=3, seed=0)


@pytest.mark.parametrize(
  ("name", "value", "message"),
  [
    (
      "ball_speed",
      float("nan"),
      r"params\['ball_speed'\] must be a finite number > 0, at most 10000 in magnitude, got nan",
    ),
    ("ball_speed_spread", -1.0, r"params\['ball_speed_spread'\] must be a finite number >= 0"),
    ("spawn_arc", (2.0, 2.0), r"params\['spawn_arc'\] must be a pair \(lo, hi\) of finite angles \(rad\) with lo < hi"),
    ("respawn_phase", -3, r"params\['respawn_phase'\] must be an int >= 0"),
    ("respawn_period", torch.ones(3, 2, dtype=torch.int64), r"broadcast to shape \(3, 3\), got \(3, 2\)"),
    ("ball_gravity", float("inf"), r"params\['ball_gravity'\] must be a finite number >= 0"),
    ("ball_gravity", 1e30, r"params\['ball_gravity'\] must be a finite number >= 0, at most 10000 in magnitude"),
    ("lead_aim", 1.0, r"params\['lead_aim'\] must be True or False"),
    ("ball_speed", "fast", r"params\['ball_speed'\] must be a finite number > 0, at most 10000.*tensor .*got 'fast'"),
  ],
)
def test_bad_params_are_refused(react, name, value, message):
  before = {k: v.clone() for k, v in react.params.items()}
  with pytest.raises(ValueError, match=message):
    react.set_params(**{name: value})
  for k, v in react.params.items():
    np.testing.assert_array_equal(v, before[k])


def test_several_balls_on_the_go1():
  """The task reads every address from the model: the Go1 carries balls and sees them the same way."""
  env = wdodge.make("DodgeBallReact-v0", robot="go1", num_worlds=2, seed=0, max_episode_steps=70)
  so = env.state_size
  obs = env.reset()
  assert env.obs_size == so + 18 and obs.shape == (2, so + 18)
  status = env.info["ball_status"].clone()
  for _ in range(40):
    obs, *_ = env.step(torch.zeros(2, env.action_size))
  shown = (env.info["ball_status"] != 2)[..., None]
  balls = obs[:, so:].unflatten(1, (3, 6))
  np.testing.assert_allclose(balls[..., :3], (env.ball_pos - env.root_pos[:, None]) * shown, atol=1e-5)
  np.testing.assert_allclose(balls[..., 3:], env.ball_vel * shown, atol=1e-6)
  assert status[:, 0].eq(0).all() and status[:, 1:].eq(2).all()
  assert (env.info["hits"] == (env.info["ball_status"] == 1).sum(dim=1)).all() and env.info["hits"].sum() >= 2


@pytest.mark.parametrize("collide", [False, True])
def test_ball_ball_collisions_only_when_asked(collide):
  import mujoco_warp as mjw  # noqa: PLC0415

  mjm = models.scene(robots.get("ant"), ball_radius=0.15, num_balls=3, ball_collisions=collide)
  names = models.ball_names(3)
  assert names == ["ball0", "ball1", "ball2"] and models.ball_names(1) == ["ball"]
  balls = {mjm.geom(f"{name}_geom").id for name in names}
  pairs = mjw.put_model(mjm).nxn_geom_pair_filtered.numpy()
  ball_pairs = [p for p in pairs.tolist() if set(p) <= balls]
  assert len(ball_pairs) == (3 if collide else 0)
  floor_and_robot = [p for p in pairs.tolist() if len(set(p) & balls) == 1]
  assert len(floor_and_robot) == 3 * (1 + int(robots.get("ant").geoms(mjm).sum()))
