"""One SAC gradient step (replay sample included), optionally replayed as a CUDA graph.

At batch sizes of thousands the update's few hundred small kernels cost more in launch
overhead than in compute; a captured graph launches them all at once. Replay reads the
same memory every time, which is why everything it touches is updated in place: the
replay storage and fill level, the normaliser's statistics, the parameters and the
optimiser states (Adam with capturable=True keeps its step count on the device).
"""

import torch

from wdodge.gc_pause import gc_paused
from wdodge.sac.agent import SAC
from wdodge.sac.replay import ReplayBuffer

WARMUP_UPDATES = 3


class UpdateStep:
  """Calls agent.update(replay.sample(batch_size)); returns its metrics (device scalars).

  With agent.config.cuda_graph, the first WARMUP_UPDATES calls run eagerly on a side
  stream (torch.cuda.graph needs the optimiser state and cuBLAS workspaces to exist before
  capture), the next one captures the update and every call from then on replays it. The
  metrics returned by a replay are the graph's own output tensors: read them before the
  next call. A checkpoint load (SAC.load_state_dict replaces the optimiser state) makes
  the next call warm up and capture again.
  """

  def __init__(self, agent: SAC, replay: ReplayBuffer):
    self.agent = agent
    self.replay = replay
    self._graph: torch.cuda.CUDAGraph | None = None
    self._outputs: dict[str, torch.Tensor] = {}
    self._generation = -1
    self._eager_calls = 0

  def _update(self) -> dict[str, torch.Tensor]:
    return self.agent.update(self.replay.sample(self.agent.config.batch_size))

  def __call__(self) -> dict[str, torch.Tensor]:
    if not self.agent.config.cuda_graph:
      return self._update()
    if self._generation != self.agent.generation:
      self._graph, self._generation, self._eager_calls = None, self.agent.generation, 0
    if self._graph is None and self._eager_calls < WARMUP_UPDATES:
      self._eager_calls += 1
      return self._on_side_stream()
    if self._graph is None:
      self._capture()
    self._graph.replay()
    return self._outputs

  def _on_side_stream(self) -> dict[str, torch.Tensor]:
    side, current = torch.cuda.Stream(), torch.cuda.current_stream()
    side.wait_stream(current)
    with torch.cuda.stream(side):
      outputs = self._update()
    current.wait_stream(side)
    return outputs

  def _capture(self) -> None:
    graph = torch.cuda.CUDAGraph()
    with gc_paused(), torch.cuda.graph(graph):
      self._outputs = self._update()
    self._graph = graph
