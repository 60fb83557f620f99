"""bench/bench_update.py picks modes the device can run and refuses the others before timing any."""

import pathlib
import re
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "bench"))

import bench_update  # noqa: E402


def test_the_cpu_default_runs_only_cpu_modes():
  assert bench_update.chosen_modes(bench_update.BenchConfig(device="cpu")) == ("eager", "compile")
  assert bench_update.chosen_modes(bench_update.BenchConfig(device="cuda")) == ("eager", "graph")


@pytest.mark.parametrize("mode", ["graph", "eager+tf32", "graph+fused+bf16"])
def test_cuda_modes_on_the_cpu_are_refused_by_name(mode):
  refusal = rf"\['{re.escape(mode)}'\] need a CUDA device \(--device cuda\).*got --device cpu"
  with pytest.raises(ValueError, match=refusal):
    bench_update.chosen_modes(bench_update.BenchConfig(device="cpu", modes=("eager", mode)))


def test_an_unknown_mode_is_refused():
  with pytest.raises(ValueError, match="modes must be"):
    bench_update.chosen_modes(bench_update.BenchConfig(device="cpu", modes=("eager+warp",)))
