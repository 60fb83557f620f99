"""Collection and updates overlapped on two CUDA streams (sac.overlap_updates).

An epoch runs in phases. Phase t collects env step t, C(t), on torch's current stream (the env
launches its Warp graph there) while the updates owed after step t - 1, U(t - 1), run on an
update stream; the two join at the phase's end (events, no host sync). The first phase has no
updates beside it, and a last phase runs the final step's updates alone, so an epoch makes the
updates the sequential loop makes (UpdateSchedule's counts, one phase later).

What both streams would touch is kept apart by construction:
  - the actor: C(t) acts through an ActingCopy whose actor is refreshed at the phase's start
    from the weights U(t - 2) left, before U(t - 1) writes them. The acting policy is at most
    one update phase old (the sequential loop acts with U(t - 1)'s weights);
  - the obs normaliser: C(t) writes its statistics into the copy's normaliser, which is copied
    into the agent's at the phase's end, so U(t - 1) reads the agent's, after C(t - 1), as the
    sequential loop does. The collection's writes land at the phase's end, rather than the
    updates reading a snapshot, because acting reads the normaliser too (the copy serves both),
    and the update, captured graph and checkpoint keep the agent's own tensors unchanged;
  - the replay buffer: U(t - 1) samples the rows written before the phase, less the oldest
    ones C(t) may overwrite once the ring is full (ReplayBuffer.hold_out, freeze);
  - the episode statistics are C(t)'s alone; the update's metrics are summed on its stream.
Both streams draw from torch's default CUDA generator: the draws depend on the order in which
the two streams' kernels are launched, so a run's random numbers differ from a sequential
run's (each is still a valid stream of draws; the RNG's host counter hands out disjoint offsets).

On the CPU (a learner built with an ActingCopy, as the tests do) the same phases run in order
on the one stream: snapshot, updates, collection, merge.
"""

import contextlib
import copy
import dataclasses
from collections.abc import Callable, Iterator, Sequence

import torch

from wdodge.checks import check
from wdodge.sac import distributed
from wdodge.sac.agent import SAC, UpdateSchedule


@dataclasses.dataclass(frozen=True)
class Phase:
  """One phase of an overlapped epoch."""

  collect: int | None
  """The env step collected, C(t); None in the epoch's closing phase (the last step's updates)."""
  update_step: int | None
  """The env step whose owed updates run beside it, U(t - 1); None in the first phase."""
  updates: int
  """How many updates that step owes."""


def phases(owed: Sequence[int]) -> Iterator[Phase]:
  """The overlapped order of an epoch whose env step t owes owed[t] updates (the sequential
  loop runs them right after step t): phase t collects step t beside step t - 1's updates,
  then a closing phase runs the last step's."""
  steps = len(owed)
  for t in range(steps + 1 if steps else 0):
    yield Phase(t if t < steps else None, t - 1 if t else None, owed[t - 1] if t else 0)


class ActingCopy:
  """What a collector acts and observes through under sac.overlap_updates: SAC's own act and
  observe over a copy of the agent's actor (refreshed by refresh) and the collection's own
  obs normaliser (merged into the agent's by merge). Everything else is the agent's."""

  act = SAC.act
  normalize = SAC.normalize
  observe = SAC.observe

  def __init__(self, agent: SAC):
    check(type(agent).act is SAC.act, "sac.overlap_updates", "False for a learner that acts through more than its "
          "actor and normaliser (the pixel learner's encoder)", True)  # fmt: skip
    self.agent = agent
    self.config, self.device = agent.config, agent.device
    self.obs_size, self.action_size = agent.obs_size, agent.action_size
    self.actor = copy.deepcopy(agent.actor).requires_grad_(False)
    self.obs_norm = copy.deepcopy(agent.obs_norm)

  @property
  def generation(self) -> int:
    return self.agent.generation

  @torch.no_grad()
  def refresh(self) -> None:
    """The copy's actor takes the agent's weights."""
    for mine, theirs in zip(self.actor.parameters(), self.agent.actor.parameters()):
      mine.copy_(theirs)

  @torch.no_grad()
  def merge(self) -> None:
    """The agent's normaliser takes the collection's statistics."""
    _copy_buffers(self.agent.obs_norm, self.obs_norm)

  @torch.no_grad()
  def pull(self) -> None:
    """The collection's normaliser from the agent's: an epoch's start, where a checkpoint may
    have been loaded (the actor is refreshed at every phase's start)."""
    _copy_buffers(self.obs_norm, self.agent.obs_norm)


def _copy_buffers(into: torch.nn.Module | None, source: torch.nn.Module | None) -> None:
  if into is not None:
    for mine, theirs in zip(into.buffers(), source.buffers()):
      mine.copy_(theirs)


class Overlap:
  """Runs an epoch's steps as overlapped phases for a Learner built with an ActingCopy (its
  collector acting through it); on the CPU the phases run in order on the one stream."""

  def __init__(self, learner):
    agent, replay = learner.agent, learner.replay
    check(not distributed.active(), "sac.overlap_updates", "False in a data-parallel run (torchrun "
          "--nproc-per-node > 1: the normaliser's and the gradients' all_reduce would share the ranks on two streams)",
          True)  # fmt: skip
    window = agent.config.n_step * learner.num_worlds  # the most rows one collection step writes
    check(replay.capacity > window, "sac.buffer_size", f"> sac.n_step x num_worlds ({window:,}) with "
          "sac.overlap_updates (the rows a step writes are held out of sampling)", replay.capacity)  # fmt: skip
    replay.hold_out(window)
    self.learner, self.acting = learner, learner.acting
    self.stream = torch.cuda.Stream(agent.device) if agent.device.type == "cuda" else None

  def run(self, steps: int, schedule: UpdateSchedule, counters, absorb: Callable[[dict], None]) -> int:
    """Collects ``steps`` env steps with the updates owed, each update's metrics passed to
    absorb on the update stream; advances counters.env_samples and returns the updates made."""
    learner, n = self.learner, self.learner.num_worlds
    start, learning_starts = counters.env_samples, learner.agent.config.learning_starts
    owed = [schedule.owed(start + (t + 1) * n) for t in range(steps)]
    self.acting.pull()
    for phase in phases(owed):
      self._begin()
      with self._update_stream():
        for _ in range(phase.updates):
          absorb(learner.update())
      if phase.collect is not None:
        learner.collector.step(random_actions=start + phase.collect * n < learning_starts)
      self._end()
    counters.env_samples = start + steps * n
    return sum(owed)

  def _begin(self) -> None:
    """On the collection stream, before the update stream may start: the acting snapshot of the
    weights the last phase's updates left, and the replay window of the rows written so far."""
    self.acting.refresh()
    self.learner.replay.freeze()
    if self.stream is not None:
      self.stream.wait_stream(torch.cuda.current_stream(self.stream.device))

  def _update_stream(self):
    return contextlib.nullcontext() if self.stream is None else torch.cuda.stream(self.stream)

  def _end(self) -> None:
    if self.stream is not None:
      torch.cuda.current_stream(self.stream.device).wait_stream(self.stream)
    self.acting.merge()
