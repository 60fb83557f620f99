"""What a training run drives and counts: the Learner (one SAC agent, its replay buffer and its
collector) and the Counters of where the run stands."""

import dataclasses

from wdodge.checks import check
from wdodge.sac.agent import SAC, SACConfig
from wdodge.sac.collect import BatchedEnv, Collector, FlatCollector
from wdodge.sac.graphed import UpdateStep
from wdodge.sac.overlap import ActingCopy, Overlap
from wdodge.sac.replay import ReplayBuffer


@dataclasses.dataclass
class Counters:
  """Where a run stands; what a checkpoint restores besides the learner."""

  epoch: int = 0
  env_samples: int = 0
  updates: int = 0


@dataclasses.dataclass
class Learner:
  """The pieces an epoch drives: one SAC agent, its replay buffer and its collector (a
  FlatCollector, wdodge.feudal's FeudalCollector, or any wdodge.sac.collect.Collector).
  Given ``acting`` (an ActingCopy of the agent, which sac.overlap_updates needs), the collector
  acts and observes through it and the epochs run overlapped (wdodge.sac.overlap)."""

  agent: SAC
  replay: ReplayBuffer
  collector: Collector
  num_worlds: int
  acting: ActingCopy | None = None
  update: UpdateStep = dataclasses.field(init=False)
  overlap: Overlap | None = dataclasses.field(init=False)

  def __post_init__(self):
    wanted = self.agent.config.overlap_updates
    check(not wanted or self.acting is not None, "acting", "the ActingCopy the collector acts through with "
          "sac.overlap_updates (as flat_learner builds it)", self.acting)  # fmt: skip
    self.update = UpdateStep(self.agent, self.replay)
    self.overlap = Overlap(self) if self.acting is not None else None  # before any update is captured


def obs_mode(env: BatchedEnv) -> str:
  """The env's obs_mode: "state" or "depth"."""
  return getattr(getattr(env, "config", None), "obs_mode", "state")  # a stand-in env may have no config


def check_state_obs(env: BatchedEnv) -> None:
  """The flat SAC learners read the obs tensor: an env of obs_mode "depth" (a dict) is refused
  (train_high's feudal high level takes it, through wdodge.sac.pixels)."""
  mode = obs_mode(env)
  check(
    mode == "state",
    "env.obs_mode",
    "'state' for the SAC learners of flat obs (train_high's high level learns from depth)",
    mode,
  )


def flat_learner(env: BatchedEnv, sac_config: SACConfig) -> Learner:
  """SAC straight on the env's obs and actions (the low level, the end-to-end baseline)."""
  check_state_obs(env)
  agent = SAC(env.obs_size, env.action_size, sac_config, env.device)
  replay = ReplayBuffer(sac_config.buffer_size, env.obs_size, env.action_size, env.device)
  acting = ActingCopy(agent) if sac_config.overlap_updates else None
  return Learner(agent, replay, FlatCollector(env, acting or agent, replay), env.num_worlds, acting)
