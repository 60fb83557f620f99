"""Python's garbage collector held off while a CUDA graph is captured.

A dead object that the collector frees mid-capture can run a CUDA call that a capturing stream
refuses (a torch CUDAGraph's reset, a Warp graph's or array's free); the capture is then
invalidated and the next launch fails with CUDA error 901 ("operation failed due to a previous
error during capture"). Reference cycles make this likely: a collector, its agent and their
graphs die together only at a collection. torch.cuda.graph collects first only under
torch.compiler.config.force_cudagraph_gc, and Warp's ScopedCapture never does.
"""

import contextlib
import gc


@contextlib.contextmanager
def gc_paused(active: bool = True):
  """Collects what is dead now, then keeps the collector off until the block ends; nothing where
  ``active`` is False (a CPU capture, which a free does not invalidate: a full collection costs
  about 0.3 s with warp, mujoco_warp and torch loaded, once per capture)."""
  if not active:
    yield
    return
  gc.collect()
  enabled = gc.isenabled()
  gc.disable()
  try:
    yield
  finally:
    if enabled:
      gc.enable()
