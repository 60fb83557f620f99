"""Soft actor-critic in PyTorch, batched over many worlds on one device."""

from wdodge.sac.agent import SAC as SAC
from wdodge.sac.agent import SACConfig as SACConfig
from wdodge.sac.agent import UpdateSchedule as UpdateSchedule
from wdodge.sac.graphed import UpdateStep as UpdateStep
from wdodge.sac.networks import Actor as Actor
from wdodge.sac.networks import TwinQ as TwinQ
from wdodge.sac.normalizer import RunningNormalizer as RunningNormalizer
from wdodge.sac.pixel_replay import PixelReplayBuffer as PixelReplayBuffer
from wdodge.sac.pixels import PixelConfig as PixelConfig
from wdodge.sac.pixels import PixelSAC as PixelSAC
from wdodge.sac.policy import FrozenPolicy as FrozenPolicy
from wdodge.sac.replay import Batch as Batch
from wdodge.sac.replay import ReplayBuffer as ReplayBuffer
