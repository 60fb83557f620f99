"""Train the feudal high level on DodgeBall-v0 over a frozen pretrained low level.

  python -m wdodge.train.train_high paper --feudal.low-checkpoint runs/pretrain_low-seed0/policy.pt
  python -m wdodge.train.train_high paper --env.partial ...   # partially observed ball
  python -m wdodge.train.train_high react --feudal.low-checkpoint ...   # DodgeBallReact-v0 at k = 2
  python -m wdodge.train.train_high paper --env.obs-mode depth --sac.no-cuda-graph ...   # from pixels
The high level's action (2-D, normalised to a unit direction g) is held for k env steps;
see wdodge.feudal for how windows, rewards and episode ends are handled.
"""

import dataclasses
from collections.abc import Sequence

import tyro

import wdodge
from wdodge.feudal import FeudalConfig, check_low_checkpoint, high_level_learner
from wdodge.sac import trainer
from wdodge.sac.pixel_replay import PixelReplayBuffer, memory_report
from wdodge.sac.pixels import PixelConfig
from wdodge.train import common


@dataclasses.dataclass(frozen=True)
class Config(trainer.ScriptConfig):
  """Feudal high level on the dodge-ball task."""

  env: wdodge.DodgeBallConfig = wdodge.DodgeBallConfig()
  """The dodge-ball task (--env.partial for the partially observed ball)."""
  feudal: FeudalConfig = FeudalConfig()
  """The hierarchy."""
  pixels: PixelConfig = PixelConfig()
  """The high level's depth encoder and replay storage, with --env.obs-mode depth."""


PRESETS = common.dodge_presets(Config)
_GPU = PRESETS["gpu"][1]
# A React ball arrives 0.4-1.0 s after its shot: a subgoal held 0.25 s (k = 5) is much of that, and
# k = 2 cut the scripted dodger's hits by 11-17 points (docs/results.md). 3-step returns carry a
# hit's -5 three decisions back in one update: the ant was hit by 39.4 % after 45 epochs, against
# 45.5 % with one-step returns after 30 (results/react-nstep/h200).
PRESETS["react"] = (
  "DodgeBallReact-v0's balls (3 a world, 5-7 m/s from 3-5 m, led): the gpu preset at k = 2 with 3-step returns.",
  dataclasses.replace(_GPU, env=wdodge.envs.with_task(_GPU.env, "DodgeBallReact-v0"),
                      feudal=dataclasses.replace(_GPU.feudal, k=2), sac=dataclasses.replace(_GPU.sac, n_step=3)),
)  # fmt: skip


def feudal_learner(config: Config, where: trainer.Placement) -> trainer.Learner:
  check_low_checkpoint(config.feudal.low_checkpoint)  # before the env's build
  env = wdodge.make("DodgeBall-v0", config.num_worlds, where.device, where.seed, config=config.env)
  learner = high_level_learner(env, config.feudal, config.sac, config.pixels)
  if isinstance(learner.replay, PixelReplayBuffer):
    print(memory_report(learner.replay))
  return learner


def run(config: Config, after_epoch: trainer.AfterEpoch | None = None) -> dict[str, float]:
  """Trains, writes the run directory and returns the summary of the last epochs; after_epoch:
  see trainer.train."""
  where = trainer.setup_torch(config.seed, config.device, config.run)
  agent = f"feudal, k={config.feudal.k}"
  return common.train_task(lambda: feudal_learner(config, where), config, "DodgeBall-v0", "train_high", agent,
                           after_epoch)  # fmt: skip


def main(args: Sequence[str] | None = None) -> dict[str, float]:
  return run(tyro.extras.overridable_config_cli(PRESETS, args=args))


if __name__ == "__main__":
  trainer.cli(main)
