"""The garbage collector is off while a graph is captured (wdodge.gc_pause)."""

import gc

import pytest
import torch
import warp as wp

import wdodge
from wdodge.gc_pause import gc_paused

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


class Cycle:
  """Garbage only a collection frees: it refers to itself; finalized records when it was freed."""

  def __init__(self, finalized: list):
    self.me, self.finalized = self, finalized

  def __del__(self):
    self.finalized.append(gc.isenabled())


def test_what_is_dead_before_goes_first_and_nothing_dies_inside():
  finalized = []
  Cycle(finalized)  # dead, uncollected
  with gc_paused():
    assert finalized == [True]  # collected on entry, before any capture could begin
    threshold = gc.get_threshold()
    try:
      gc.set_threshold(1)  # a collection at nearly every allocation, were the collector on
      Cycle(finalized)
      _ = [[i] for i in range(1000)]
      assert finalized == [True]
    finally:
      gc.set_threshold(*threshold)
  gc.collect()
  assert finalized == [True, True]


def test_the_collector_comes_back_as_it_was():
  with gc_paused():
    assert not gc.isenabled()
  assert gc.isenabled()
  gc.disable()
  try:
    with gc_paused():
      pass
    assert not gc.isenabled()  # a caller that had it off keeps it off
  finally:
    gc.enable()


def test_an_inactive_pause_leaves_the_collector_alone():
  finalized = []
  Cycle(finalized)
  with gc_paused(active=False):
    assert gc.isenabled() and finalized == []
  gc.collect()
  assert finalized == [True]


def captures_seen(monkeypatch, device: str) -> list[bool]:
  """Whether the collector was on at each Warp capture of an env built on ``device``."""
  seen = []

  class Spy(wp.ScopedCapture):
    def __enter__(self):
      seen.append(gc.isenabled())
      return super().__enter__()

  monkeypatch.setattr(wp, "ScopedCapture", Spy)
  wdodge.make("Direction-v0", 2, device=device)
  return seen


@cuda
def test_the_env_captures_its_cuda_step_with_the_collector_off(monkeypatch):
  assert captures_seen(monkeypatch, "cuda") == [False, False]  # one graph per obs buffer


def test_the_env_captures_its_cpu_step_without_a_collection(monkeypatch):
  assert captures_seen(monkeypatch, "cpu") == [True, True]
