"""Train the feudal high level on DodgeBall-v0 over a frozen pretrained low level.

  python -m wdodge.train.train_high paper --feudal.low-checkpoint runs/pretrain_low-seed0/policy.pt
  python -m wdodge.train.train_high paper --env.partial ...   # partially observed ball
The high level's action (2-D, normalised to a unit direction g) is held for k env steps;
see wdodge.feudal for how windows, rewards and episode ends are handled.
"""

import dataclasses
import os
from collections.abc import Sequence
from typing import Literal

import tyro

import wdodge
from wdodge.checks import check, check_bools, check_counts
from wdodge.feudal import SUBGOAL_ACTION_SIZES, FeudalCollector, FrozenLowLevel, check_subgoal_form, implied_subgoal
from wdodge.sac import SAC, ReplayBuffer, trainer
from wdodge.train import common


@dataclasses.dataclass(frozen=True)
class FeudalConfig:
  """How the high level drives the frozen low level."""

  low_checkpoint: str = "runs/pretrain_low-seed0/policy.pt"
  """policy.pt (or checkpoint.pt) of a pretrain_low run: the frozen low level."""
  k: int = 5
  """Env steps each subgoal is held (0.25 s at the env's 0.05 s step; a ball flies ~50 steps).
  Of 5, 10 and 20, 5 dodged best (docs/results.md)."""
  low_deterministic: bool = True
  """Drive the low level with its mean action (False: sample from it)."""
  subgoal: Literal["vector", "angle", "velocity"] | None = None
  """The high level's action: "vector" (2-D, normalised to the direction; the paper's) or "angle"
  (1-D, the direction's angle / pi) for a direction low level (Direction-v0); "velocity" (2-D, its
  length clipped to 1 times the low level's top speed) for a velocity one (Velocity-v0). None: the
  2-D form of the low level's command ("vector" or "velocity")."""

  def __post_init__(self):
    check_counts(self, "k")
    check_bools(self, "low_deterministic")
    forms = " or ".join(map(repr, SUBGOAL_ACTION_SIZES))
    check(self.subgoal is None or self.subgoal in SUBGOAL_ACTION_SIZES, "subgoal", f"None, {forms}", self.subgoal)


@dataclasses.dataclass(frozen=True)
class Config(trainer.ScriptConfig):
  """Feudal high level on the dodge-ball task."""

  env: wdodge.DodgeBallConfig = wdodge.DodgeBallConfig()
  """The dodge-ball task (--env.partial for the partially observed ball)."""
  feudal: FeudalConfig = FeudalConfig()
  """The hierarchy."""


PRESETS = common.dodge_presets(Config)


def feudal_learner(config: Config, where: trainer.Placement) -> trainer.Learner:
  low_path = config.feudal.low_checkpoint
  accepted = "an existing file, a pretrain_low run's policy.pt (python -m wdodge.train.pretrain_low paper)"
  check(os.path.isfile(low_path), "feudal.low_checkpoint", accepted, low_path)  # before the env's build
  env = wdodge.make("DodgeBall-v0", config.num_worlds, where.device, where.seed, config=config.env)
  low = FrozenLowLevel.from_checkpoint(
    low_path, env.device, config.feudal.low_deterministic, state_size=env.state_size, robot=env.robot
  )
  form = config.feudal.subgoal or implied_subgoal(2, low)
  check_subgoal_form(form, low, f"feudal.low_checkpoint {low_path}")
  action_size = SUBGOAL_ACTION_SIZES[form]
  high = SAC(env.obs_size, action_size, config.sac, env.device)
  replay = ReplayBuffer(config.sac.buffer_size, env.obs_size, action_size, env.device)
  collector = FeudalCollector(env, high, low, replay, config.feudal.k, form)
  return trainer.Learner(high, replay, collector, env.num_worlds)


def run(config: Config) -> dict[str, float]:
  """Trains, writes the run directory and returns the summary of the last epochs."""
  where = trainer.setup_torch(config.seed, config.device, config.run)
  return common.train_dodge(lambda: feudal_learner(config, where), config, "train_high", f"feudal, k={config.feudal.k}")


def main(args: Sequence[str] | None = None) -> dict[str, float]:
  return run(tyro.extras.overridable_config_cli(PRESETS, args=args))


if __name__ == "__main__":
  trainer.cli(main)
