"""Every registered task id, with every robot, builds and steps as its config says (as
Playground tests its registry)."""

import dataclasses
import typing

import gymnasium
import pytest
import torch

import wdodge
from wdodge.envs import TASKS
from wdodge.render import RenderConfig
from wdodge.rollout import RolloutConfig


@pytest.mark.parametrize("robot", sorted(wdodge.ROBOTS))
@pytest.mark.parametrize("task", sorted(TASKS))
def test_every_entry_builds_and_steps(task, robot):
  env = wdodge.make(task, num_worlds=2, robot=robot)
  assert isinstance(env, TASKS[task].env)
  assert env.config == dataclasses.replace(TASKS[task].config, robot=robot)
  obs = env.reset()
  assert obs.shape == (2, env.obs_size) and env.obs_size == env.state_size + env.task_obs_size
  obs, reward, terminated, truncated, info = env.step(torch.zeros(2, env.action_size))
  assert torch.isfinite(obs).all() and torch.isfinite(reward).all() and not info["bad_reset"].any()
  assert all(value.shape[0] == 2 for value in info.values())  # per-world values only
  assert f"wdodge/{task}" in gymnasium.registry


def test_config_object_and_fields_compose():
  base = wdodge.DodgeBallConfig(partial=True, ball_speed=3.0)
  env = wdodge.make("DodgeBall-v0", config=base, ball_speed=4.0)
  assert env.config.partial and env.config.ball_speed == 4.0 and env.params["ball_speed"].tolist() == [4.0]
  with pytest.raises(TypeError, match="config must be a DodgeBallConfig, got DirectionConfig"):
    wdodge.make("DodgeBall-v0", config=wdodge.DirectionConfig())


@pytest.mark.parametrize("cli", [RolloutConfig, RenderConfig])
def test_the_task_clis_offer_every_registered_task(cli):
  # Their --task is a Literal of the registry's ids (its choices in --help).
  assert set(typing.get_args(typing.get_type_hints(cli)["task"])) == set(TASKS)


def test_the_tasks_with_a_partial_observation_and_their_fields():
  assert wdodge.envs.partial_tasks() == ["DodgeBall-v0", "DodgeBallReact-v0"]
  for task in TASKS:  # the fields make() takes: partial where the task has a partial observation
    partial = task in wdodge.envs.partial_tasks()
    assert partial == TASKS[task].env.partial_observation  # Velocity-v0 shoots balls its obs does not hold
    assert wdodge.envs.observation_fields(task, False) == ({"partial": False} if partial else {})
  assert wdodge.envs.observation_fields("DodgeBallReact-v0", True) == {"partial": True}
  with pytest.raises(ValueError, match=r"partial must be False on Direction-v0 \(no partial observation\), got True"):
    wdodge.envs.observation_fields("Direction-v0", True)
  with pytest.raises(ValueError, match=r"partial must be False on Velocity-v0 \(no partial observation\), got True"):
    wdodge.envs.observation_fields("Velocity-v0", True)


def test_task_of_names_the_preset_a_config_is():
  for task, entry in TASKS.items():
    assert wdodge.envs.task_of(entry.config) == task
  react = dataclasses.replace(TASKS["DodgeBallReact-v0"].config, robot="go1", partial=True, max_episode_steps=500)
  assert wdodge.envs.task_of(react) == "DodgeBallReact-v0"  # the fields a run sets of its own aside
  assert wdodge.envs.task_of(dataclasses.replace(react, ball_speed=(5.0, 8.0))) is None
  assert wdodge.envs.task_of(wdodge.DodgeBallConfig(num_balls=2)) is None


def test_with_task_sets_a_tasks_fields_and_keeps_the_rest():
  mine = wdodge.DodgeBallConfig(robot="go1", partial=True, num_balls=2)
  react = wdodge.envs.with_task(mine, "DodgeBallReact-v0")
  assert wdodge.envs.task_of(react) == "DodgeBallReact-v0"
  assert (react.robot, react.partial, react.num_balls) == ("go1", True, TASKS["DodgeBallReact-v0"].config.num_balls)
  back = wdodge.envs.with_task(react, "DodgeBall-v0")
  assert back == dataclasses.replace(mine, num_balls=TASKS["DodgeBall-v0"].config.num_balls)
  with pytest.raises(ValueError, match="config must be a DodgeBallConfig for DodgeBallReact-v0, got 'DirectionConfig'"):
    wdodge.envs.with_task(wdodge.DirectionConfig(), "DodgeBallReact-v0")
