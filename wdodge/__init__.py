"""wdodge: batched dodge-ball and direction tasks for MuJoCo robots (the ant, the Go1) on mujoco-warp."""

import gymnasium

from wdodge.envs import TASKS as TASKS
from wdodge.envs import DirectionConfig as DirectionConfig
from wdodge.envs import DirectionEnv as DirectionEnv
from wdodge.envs import DodgeBallConfig as DodgeBallConfig
from wdodge.envs import DodgeBallEnv as DodgeBallEnv
from wdodge.envs import VelocityConfig as VelocityConfig
from wdodge.envs import VelocityEnv as VelocityEnv
from wdodge.envs import make as make
from wdodge.envs.physics import PhysicsConfig as PhysicsConfig
from wdodge.robots import ROBOTS as ROBOTS

# Registration only records entry-point strings: nothing is built or compiled here. The
# spec's max_episode_steps is the task's; make_vec hands it (or the caller's) to the env.
for _task in TASKS:
  if f"wdodge/{_task}" not in gymnasium.registry:
    gymnasium.register(
      f"wdodge/{_task}",
      entry_point="wdodge.gym:SingleWorldEnv",
      vector_entry_point="wdodge.gym:VectorEnv",
      max_episode_steps=TASKS[_task].config.max_episode_steps,
      kwargs={"task": _task},
    )
