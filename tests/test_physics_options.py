"""Physics options (wdodge.envs.physics): each reaches mujoco-warp's model, bad values are
refused by name, and the default steps exactly as an env built without the options."""

import dataclasses

import numpy as np
import pytest
import torch

import wdodge
from wdodge.envs import physics
from wdodge.envs.physics import PhysicsConfig

PRESETS_FAST_ITERATIONS = physics.PRESETS["fast"]["iterations"]
FEET = ("torso_geom", "left_ankle_geom", "right_ankle_geom", "third_ankle_geom", "fourth_ankle_geom")


def _rollout(env, steps: int = 15) -> np.ndarray:
  """qpos (steps, N, nq) under seeded random actions."""
  env.reset(seed=3)
  generator = torch.Generator().manual_seed(0)
  qpos = []
  for _ in range(steps):
    env.step(torch.rand(env.num_worlds, env.action_size, generator=generator) * 2 - 1)
    qpos.append(env.state["qpos"].clone())
  return torch.stack(qpos).numpy()


def test_default_steps_as_without_options(monkeypatch):
  default = _rollout(wdodge.make("DodgeBall-v0", num_worlds=3))
  with monkeypatch.context() as patch:  # the env as it was before the options existed
    patch.setattr(physics, "apply_to_model", lambda *args: None)
    patch.setattr(physics, "apply_to_warp", lambda *args: None)
    untouched = _rollout(wdodge.make("DodgeBall-v0", num_worlds=3))
  np.testing.assert_array_equal(default, untouched)
  one_iteration = _rollout(wdodge.make("DodgeBall-v0", num_worlds=3, physics=PhysicsConfig(iterations=1)))
  assert not np.array_equal(default, one_iteration)  # the comparison can fail: an option changes the rollout


def test_every_option_reaches_the_warp_model():
  config = PhysicsConfig("fast", solver="cg", ls_iterations=7, tolerance=1e-4, ls_tolerance=0.05, margin=0.002,
                         floor_geoms=FEET, broadphase="sap_tile")  # fmt: skip
  env = wdodge.make("DodgeBall-v0", num_worlds=2, physics=config)
  assert env.physics == {
    "solver": "cg", "iterations": PRESETS_FAST_ITERATIONS, "ls_iterations": 7, "tolerance": 1e-4, "ls_tolerance": 0.05,
    "cone": "pyramidal", "margins": [0.002], "geom_pairs": 5 + 13 + 1, "broadphase": "sap_tile",
  }  # fmt: skip
  names = [env.mjm.geom(i).name for i in range(env.mjm.ngeom)]
  pairs = {frozenset((names[a], names[b])) for a, b in env.model.nxn_geom_pair_filtered.numpy()}
  robot = [n for n, is_robot in zip(names, env.robot.geoms(env.mjm)) if is_robot]
  assert all(frozenset(("ball_geom", g)) in pairs for g in robot)  # the ball still meets every robot geom
  assert {g for g in robot if frozenset(("floor", g)) in pairs} == set(FEET)
  assert frozenset(("ball_geom", "floor")) in pairs
  env.reset()
  assert env.config.physics == config and env.get_state()["identity"]["config"]["physics"]["floor_geoms"] == FEET
  env.step(torch.zeros(2, 8))
  assert env.faults()["nan_physics"] == 0


def test_default_is_the_assets_and_presets_resolve():
  env = wdodge.make("Direction-v0", num_worlds=1, physics="fast")
  assert env.config.physics == PhysicsConfig("fast")
  fast = physics.PRESETS["fast"]
  assert (env.physics["iterations"], env.physics["ls_iterations"]) == (fast["iterations"], fast["ls_iterations"])
  paper = PhysicsConfig().resolved()
  assert paper["broadphase"] == "nxn" and all(paper[k] is None for k in physics.OPTIONS if k != "broadphase")
  assert PhysicsConfig("fast", iterations=3).resolved()["iterations"] == 3  # a field beats its preset


@pytest.mark.parametrize(
  "fields, message",
  [
    ({"preset": "turbo"}, "physics.preset must be one of"),
    ({"solver": "pgs"}, "physics.solver must be one of"),
    ({"iterations": 0}, "physics.iterations must be an int in [1, 1000]"),
    ({"ls_iterations": 2.5}, "physics.ls_iterations must be an int"),
    ({"tolerance": -1e-6}, "physics.tolerance must be a finite number in [0, 1]"),
    ({"tolerance": 1e39}, "physics.tolerance must be a finite number in [0, 1]"),
    ({"margin": float("nan")}, "physics.margin must be a finite number in [0, 1]"),
    ({"margin": 1000.0}, "physics.margin must be a finite number in [0, 1]"),  # every ball touches at once
    ({"floor_geoms": ()}, "physics.floor_geoms must be a non-empty tuple"),
    ({"broadphase": "bvh"}, "physics.broadphase must be one of"),
  ],
)
def test_bad_options_are_refused(fields, message):
  with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
    PhysicsConfig(**fields)


def test_bad_physics_and_unknown_geoms_are_refused():
  with pytest.raises(ValueError, match="physics must be a PhysicsConfig, a preset's name or a dict of its fields"):
    wdodge.DodgeBallConfig(physics=3)
  with pytest.raises(ValueError, match=r"physics must be a dict of PhysicsConfig fields \['broadphase'"):
    wdodge.DodgeBallConfig(physics={"iterations": 4, "turbo": True})
  as_dict = dataclasses.asdict(wdodge.DodgeBallConfig(physics=PhysicsConfig("fast", floor_geoms=["torso_geom"])))
  assert wdodge.DodgeBallConfig(**as_dict).physics == PhysicsConfig("fast", floor_geoms=("torso_geom",))
  with pytest.raises(ValueError, match="physics.preset must be one of"):
    wdodge.DodgeBallConfig(physics="turbo")
  with pytest.raises(ValueError, match=r"physics.floor_geoms must be names of the robot's geoms .*'ball_geom'"):
    wdodge.make("DodgeBall-v0", num_worlds=1, physics=PhysicsConfig(floor_geoms=("torso_geom", "ball_geom")))
  assert dataclasses.replace(wdodge.DodgeBallConfig(), physics="fast").physics.preset == "fast"


def test_a_set_iteration_cap_steps_without_its_warning(capfd, monkeypatch):
  import mujoco_warp as mjw  # noqa: PLC0415

  limits = mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS
  cap = PhysicsConfig(iterations=1, ls_iterations=1)
  assert wdodge.make("DodgeBall-v0", num_worlds=1).model.opt.warn_overflow == mjw.OverflowType.ALL
  capped = wdodge.make("DodgeBall-v0", num_worlds=2, physics=cap)
  assert capped.model.opt.warn_overflow == mjw.OverflowType.ALL & ~limits  # the other warnings stay
  capfd.readouterr()
  _rollout(capped, steps=3)
  assert "iterations limit reached" not in capfd.readouterr().out
  apply_to_warp = physics.apply_to_warp

  def as_mujoco_warp_leaves_it(model, config):
    apply_to_warp(model, config)
    model.opt.warn_overflow = mjw.OverflowType.ALL

  monkeypatch.setattr(physics, "apply_to_warp", as_mujoco_warp_leaves_it)
  _rollout(wdodge.make("DodgeBall-v0", num_worlds=2, physics=cap), steps=3)
  assert "iterations limit reached" in capfd.readouterr().out  # the check can fail: the warning on prints
