"""End-to-end baseline: plain SAC from the dodge-ball obs straight to 8 motor commands,
on the same budget and with the same logging as train_high.

  python -m wdodge.train.train_e2e paper
  python -m wdodge.train.train_e2e paper --env.partial
"""

import dataclasses
from collections.abc import Sequence

import tyro

import wdodge
from wdodge.sac import trainer
from wdodge.train import common


@dataclasses.dataclass(frozen=True)
class Config(trainer.ScriptConfig):
  """End-to-end SAC on the dodge-ball task."""

  env: wdodge.DodgeBallConfig = wdodge.DodgeBallConfig()
  """The dodge-ball task (--env.partial for the partially observed ball)."""


PRESETS = common.dodge_presets(Config)


def e2e_learner(config: Config, where: trainer.Placement) -> trainer.Learner:
  env = wdodge.make("DodgeBall-v0", config.num_worlds, where.device, where.seed, config=config.env)
  return trainer.flat_learner(env, config.sac)


def run(config: Config) -> dict[str, float]:
  """Trains, writes the run directory and returns the summary of the last epochs."""
  where = trainer.setup_torch(config.seed, config.device, config.run)
  return common.train_task(lambda: e2e_learner(config, where), config, "DodgeBall-v0", "train_e2e", "end-to-end")


def main(args: Sequence[str] | None = None) -> dict[str, float]:
  return run(tyro.extras.overridable_config_cli(PRESETS, args=args))


if __name__ == "__main__":
  trainer.cli(main)
