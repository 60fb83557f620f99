"""A collection step with its torch work replayed as CUDA graphs around the env's step.

A collector's step has three parts: acting (the policy's forward pass and sampling, or uniform
draws), the env step, and absorbing what the env returned (the n-step writer and the replay
write, the obs normaliser, the episode sums, the obs copy). Eagerly, acting and absorbing are
a few hundred small kernel launches from Python a step. With capture on, each of the two is
captured once as a torch.cuda.CUDAGraph and replayed from then on, so that a step is: replay
the acting graph, copy the action into the env and launch its Warp graph, replay the absorbing
graph; all on torch's current stream (the env launches Warp there), with no host sync.

The env's step stays a graph of its own: it holds conditional nodes (wp.capture_if) and
memory nodes, which CUDA does not accept in a child graph (Warp's is_valid_child_graph), and
a graph launch is not captured into another graph.

A graph reads and writes fixed addresses: the collector keeps its state in tensors updated in
place, and the absorbing graph is captured per set of env output tensors (a wdodge env
alternates between two obs buffers: two graphs). Random draws use torch's default CUDA
generator, whose philox offsets a replay advances as the eager ops would: a replay draws the
numbers the eager step would have drawn.
"""

import warnings
from collections.abc import Callable, Hashable

import torch

from wdodge.gc_pause import gc_paused
from wdodge.sac import distributed

WARMUP_CALLS = 2  # eager calls of each variant before its capture: lazy inits (cuBLAS handles) happen outside it
MAX_VARIANTS = 8  # graphs kept per part; an env that returns new tensors every step would otherwise grow them


def tensors_of(value) -> list[torch.Tensor]:
  """Every tensor in a nest of tuples, lists and dicts (dicts in key order), depth first."""
  if isinstance(value, torch.Tensor):
    return [value]
  if isinstance(value, dict):
    return [t for key in sorted(value, key=str) for t in tensors_of(value[key])]
  if isinstance(value, (tuple, list)):
    return [t for item in value for t in tensors_of(item)]
  return []


def layout_key(value) -> tuple:
  """What a graph captured over ``value``'s tensors depends on: their addresses, shapes,
  strides and dtypes, and a dict's keys."""
  keys = tuple(sorted(map(str, value[-1]))) if isinstance(value, tuple) and isinstance(value[-1], dict) else ()
  return keys, tuple((t.data_ptr(), tuple(t.shape), t.stride(), t.dtype) for t in tensors_of(value))


class GraphedCall:
  """Calls ``fn(*args)`` eagerly WARMUP_CALLS times per key, then captures it and replays.

  A replay returns the graph's own output tensors, the same ones every time: the caller reads
  or copies them before the next call of that key. ``fn`` must write its lasting effects in
  place and read its inputs from tensors whose addresses the key pins down.
  """

  def __init__(self, fn: Callable, name: str):
    self.fn, self.name = fn, name
    self._graphs: dict[Hashable, tuple[torch.cuda.CUDAGraph, object]] = {}
    self._eager_calls: dict[Hashable, int] = {}
    self._overflowed = False

  def clear(self) -> None:
    self._graphs.clear()
    self._eager_calls.clear()

  def __call__(self, key: Hashable, *args):
    if key in self._graphs:
      graph, outputs = self._graphs[key]
      graph.replay()
      return outputs
    calls = self._eager_calls.get(key, 0)
    if calls < WARMUP_CALLS or self._full():
      self._eager_calls[key] = calls + 1
      return self.fn(*args)
    self._graphs[key] = self._capture(args)
    return self._graphs[key][1]

  def _capture(self, args: tuple) -> tuple[torch.cuda.CUDAGraph, object]:
    """Captures fn(*args) and runs it once (capture records the step without running it)."""
    graph = torch.cuda.CUDAGraph()
    # thread_local: CUDA calls of other threads (Warp's, a logger's) do not break the capture.
    with gc_paused(), torch.cuda.graph(graph, capture_error_mode="thread_local"):
      outputs = self.fn(*args)
    graph.replay()
    return graph, outputs

  def _full(self) -> bool:
    if len(self._graphs) < MAX_VARIANTS:
      return False
    if not self._overflowed:
      self._overflowed = True
      warnings.warn(f"the collector's {self.name} step was captured for {MAX_VARIANTS} layouts of its tensors and "
                    "meets new ones (an env that returns new tensors every step?): it runs eagerly from here on; "
                    "sac.cuda_graph_collect needs an env whose outputs keep their addresses", stacklevel=3)  # fmt: skip
    return True


class CollectStep:
  """One collection step: ``act(random_actions)`` -> action, ``env.step(action)``,
  ``absorb(action, next_obs, reward, terminated, truncated, info)``. With ``graphs`` on (CUDA
  only) acting and absorbing are replayed as CUDA graphs (GraphedCall), keyed by
  ``random_actions`` and by the layout of the action and the env's outputs; ``key`` (a
  callable) adds what else both depend on (the agent's generation). A data-parallel run steps
  eagerly: the normaliser's all_reduce stays out of the graphs."""

  def __init__(self, act: Callable, env, absorb: Callable, graphs: bool, key: Callable[[], Hashable] = tuple):
    if graphs and env.device.type != "cuda":
      raise ValueError(f"sac.cuda_graph_collect needs a CUDA env, got device {str(env.device)!r}")
    self.env, self.key = env, key
    self.graphs = graphs
    self._act = GraphedCall(act, "acting")
    self._absorb = GraphedCall(absorb, "absorbing")

  def clear(self) -> None:
    """Forgets the captured graphs: the next calls warm up and capture again."""
    self._act.clear()
    self._absorb.clear()

  @torch.no_grad()
  def __call__(self, random_actions: bool) -> None:
    if not self.graphs or distributed.active():
      action = self._act.fn(random_actions)
      self._absorb.fn(action, *self.env.step(action))
      return
    action = self._act((random_actions, self.key()), random_actions)
    outputs = (action, *self.env.step(action))
    self._absorb((layout_key(outputs), self.key()), *outputs)
