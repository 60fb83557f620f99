"""What the training scripts share over the runtime (wdodge.sac.trainer): the presets, the
dodge-ball scripts' run, and the config a run saves with the fingerprints of what it is built on."""

import dataclasses
from collections.abc import Callable

import wdodge
from wdodge import robots
from wdodge.feudal import low_sha256
from wdodge.sac import SACConfig, trainer
from wdodge.sac.trainer import Learner, RunConfig

PAPER_PRESET = "The paper's protocol: 2,000 epochs of 2,000 env samples and 200 updates (batch 256)."
# The gpu presets skip the env's per-step action check (its one host sync): a policy's
# tanh output is finite, and were it ever NaN the worlds would show up in bad_actions and bad_resets.
# Large-batch learner for thousands of worlds on one GPU: 8 updates of 8,192 per 4,096-world
# step, each replayed as a CUDA graph.
GPU_SAC = SACConfig(
  batch_size=8192, buffer_size=4_194_304, utd_ratio=1 / 512, learning_starts=4096 * 10, cuda_graph=True
)
# The dodge-ball learners (feudal high level, end-to-end) take 1 update per 2,048 env samples
# (8 per 16,384-world step): a high-level transition spans k env steps, so this is already 20
# high-level samples trained on per transition at k = 5. TF32 matmuls and 16,384 worlds (for
# 4,096 at float32) trained at 1.65x the env samples/s on an H100 and held 90 % dodged after
# 1.7 minutes against 2.7, at the same updates per sample (docs/results.md, "Physics options").
GPU_DODGE_SAC = dataclasses.replace(GPU_SAC, utd_ratio=1 / 2048, precision="tf32")
GPU_DODGE_WORLDS = 16384
# 4,096,000 env samples an epoch: 250 steps of each world, so episodes end every 4th epoch.
GPU_DODGE_RUN = RunConfig(epochs=100, samples_per_epoch=4096 * 1000, checkpoint_every=5)


def dodge_presets(config_type) -> dict:
  """The paper and gpu presets of the dodge-ball scripts (train_high, train_e2e): one place, so
  that a change to the large-batch settings reaches the feudal agent and its baseline alike."""
  gpu = config_type(device="cuda", num_worlds=GPU_DODGE_WORLDS, env=wdodge.DodgeBallConfig(check_actions=False),
                    sac=GPU_DODGE_SAC, run=GPU_DODGE_RUN)  # fmt: skip
  gpu_doc = ("Large batch: 16,384 worlds, batch 8,192, 8 CUDA-graphed TF32 updates per env step, "
             "250 env steps per epoch.")  # fmt: skip
  return {"paper": (PAPER_PRESET, config_type()), "gpu": (gpu_doc, gpu)}


def train_task(
  make_learner: Callable[[], Learner],
  config,
  task: str,
  script: str,
  agent: str,
  after_epoch: trainer.AfterEpoch | None = None,
) -> dict[str, float]:
  """trainer.train for a script's Config on ``task``: run directory and plot title from its obs
  (full, or partial where the task has one) and agent, the title naming the registered task
  config.env is (DodgeBallReact-v0 for DodgeBall-v0's script on its balls); the run directory is
  checked before make_learner builds the env."""
  partial = getattr(config.env, "partial", False)
  name = f"{script}-partial" if partial else script
  directory = trainer.checked_run_dir(config.run, name, config.seed, dataclasses.asdict(config))
  title = f"{wdodge.envs.task_label(config.env, task)} ({'partial' if partial else 'full'} obs), {agent}"
  return trainer.train(make_learner(), config.run, directory, config.seed, saved_config(config), title, after_epoch)


def saved_config(config) -> dict:
  """A script's config as its checkpoints and config.json hold it, with the fingerprints of
  what the run is built on: a resume compares them (an edited MJCF keeps the robot's name, a
  low level retrained or copied over keeps its path)."""
  saved = {**dataclasses.asdict(config), "robot_sha256": robots.get(config.env.robot).fingerprint()}
  feudal = getattr(config, "feudal", None)
  if feudal is not None:
    saved["low_sha256"] = low_sha256(feudal.low_checkpoint)
  return saved
