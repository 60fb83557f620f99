"""The collection step split for CUDA graph capture (wdodge.sac.capture) stores what the
previous step stored: the same transitions in the same order, statistics, normaliser and
obs, bit for bit, with episode ends and NaN worlds reset as bad (CPU, against
tests/reference_collect.py). On CUDA: the captured step matches the eager one and neither
synchronises with the host."""

import math
import operator

import pytest
import torch
from reference_collect import ReferenceFeudalCollector, ReferenceFlatCollector

import wdodge
from wdodge.feudal import FeudalCollector, FrozenLowLevel
from wdodge.sac import SAC, ReplayBuffer, SACConfig
from wdodge.sac.capture import GraphedCall
from wdodge.sac.collect import FlatCollector
from wdodge.sac.networks import Actor
from wdodge.sac.normalizer import RunningNormalizer

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
CAPACITY = 40  # 5 worlds x 12 steps wraps the ring once
STEPS, RANDOM_STEPS = 12, 4


class RandomWorlds:
  """5 worlds whose obs, rewards, episode ends and faults are drawn from a seeded generator;
  the action moves the obs and the reward, so the policy's draws matter. A world reset as bad
  (info["bad_reset"], "nan_physics") is truncated and its final_obs is NaN; an ended world's
  final_obs differs from its next obs."""

  num_worlds, obs_size, state_size, action_size = 5, 6, 4, 3
  device = torch.device("cpu")

  def __init__(self, seed: int):
    self.gen = torch.Generator().manual_seed(seed)
    self.length = torch.zeros(self.num_worlds)

  def _randn(self, *shape: int) -> torch.Tensor:
    return torch.randn(*shape, generator=self.gen)

  def reset(self, seed: int | None = None) -> torch.Tensor:
    self.length.zero_()
    return self._randn(self.num_worlds, self.obs_size)

  def step(self, action: torch.Tensor):
    n = self.num_worlds
    obs = self._randn(n, self.obs_size)
    obs[:, 0] += action.sum(1)
    reward = self._randn(n) + action[:, 0]
    ends, bad = torch.rand(n, generator=self.gen), torch.rand(n, generator=self.gen) < 0.15
    terminated = (ends < 0.15) & ~bad
    truncated = ((ends >= 0.15) & (ends < 0.3)) | bad
    done = terminated | truncated
    self.length += 1
    final_obs = torch.where(done[:, None], self._randn(n, self.obs_size), obs)
    final_obs[bad] = float("nan")
    info = {"final_obs": final_obs, "bad_reset": bad, "nan_physics": bad.clone(), "episode_return": reward * 2,
            "episode_length": self.length.clone()}  # fmt: skip
    self.length[done] = 0
    return obs, reward, terminated, truncated, info


class StaticWorlds(RandomWorlds):
  """RandomWorlds returning its outputs in the same tensors every step, the obs alternating
  between two buffers, as a wdodge env's do (what a captured step needs)."""

  def __init__(self, seed: int):
    super().__init__(seed)
    self.parity, self.buffers = 0, None

  def step(self, action: torch.Tensor):
    outputs = super().step(action)
    if self.buffers is None:
      self.buffers = [[t.clone() for t in (*outputs[:4], *outputs[4].values())] for _ in range(2)]
    self.parity ^= 1
    static = self.buffers[self.parity]
    for buffer, value in zip(static, (*outputs[:4], *outputs[4].values())):
      buffer.copy_(value)
    return (*static[:4], dict(zip(outputs[4], static[4:])))


def flat(collector_type, n_step: int, env_type=RandomWorlds):
  torch.manual_seed(0)
  env = env_type(seed=1)
  agent = SAC(env.obs_size, env.action_size, SACConfig(hidden_sizes=(8,), n_step=n_step), "cpu")
  return collector_type(env, agent, ReplayBuffer(CAPACITY, env.obs_size, env.action_size, "cpu"))


def feudal(collector_type, n_step: int, env_type=RandomWorlds):
  torch.manual_seed(0)
  env = env_type(seed=1)
  low = FrozenLowLevel(Actor(env.state_size + 2, env.action_size, (8,)), RunningNormalizer(env.state_size + 2))
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(8,), n_step=n_step), "cpu")
  return collector_type(env, high, low, ReplayBuffer(CAPACITY, env.obs_size, 2, "cpu"), k=3)


def run(collector, steps: int = STEPS, random_steps: int = RANDOM_STEPS):
  collector.reset(seed=0)
  for step in range(steps):
    collector.step(random_actions=step < random_steps)
  return collector


def storage_gap(a, b) -> float:
  """The largest difference of two collectors' replay rows (NaN rows equal)."""
  rows = [(a.replay.storage[name][:-1], b.replay.storage[name][:-1]) for name in a.replay.storage]
  return max(float((x.float().nan_to_num() - y.float().nan_to_num()).abs().max()) for x, y in rows)


def assert_same(a, b, atol: float = 0.0) -> None:
  exact = atol == 0.0
  tol = {"rtol": 0.0, "atol": atol}
  for name, value in a.replay.storage.items():  # the last row is the masked-out rows' scratch
    torch.testing.assert_close(b.replay.storage[name][:-1], value[:-1], equal_nan=True, msg=name, **tol)
  assert int(a.replay.ptr) == int(b.replay.ptr) and int(a.replay.size) == int(b.replay.size)
  torch.testing.assert_close(b.obs, a.obs, **tol)
  agent_a, agent_b = (a.agent, b.agent) if hasattr(a, "agent") else (a.high, b.high)
  for name, value in agent_a.obs_norm.state_dict().items():
    torch.testing.assert_close(agent_b.obs_norm.state_dict()[name], value, msg=name, **tol)
  for name, value in a.writer.state_dict().items():
    torch.testing.assert_close(b.writer.state_dict()[name], value, msg=f"n_step {name}", **tol)
  for name in ("window_obs", "action", "goal", "reward_sum", "steps"):
    if hasattr(a, "window_obs"):
      torch.testing.assert_close(getattr(b, name), getattr(a, name), msg=name, **tol)
  stats_a, stats_b = a.stats.read(), b.stats.read()
  assert stats_a.keys() == stats_b.keys()
  for name, value in stats_a.items():
    same = stats_b[name] == value if exact else math.isclose(stats_b[name], value, rel_tol=atol, abs_tol=atol)
    assert same or math.isnan(stats_b[name]) and math.isnan(value), name


@pytest.mark.parametrize("n_step", [1, 3])
@pytest.mark.parametrize("build, new, reference", [
  (flat, FlatCollector, ReferenceFlatCollector), (feudal, FeudalCollector, ReferenceFeudalCollector),
], ids=["flat", "feudal"])  # fmt: skip
def test_split_step_stores_what_the_previous_step_stored(build, new, reference, n_step):
  expected, got = run(build(reference, n_step)), run(build(new, n_step))
  assert expected.stats.faults[0] > 0 and expected.stats.episodes > 0  # bad resets and episode ends alike
  assert torch.isfinite(got.replay.storage["next_obs"][:-1]).all()  # a bad world's NaN final obs is dropped
  assert_same(expected, got)


class ReplayedCall:
  """A CUDA graph's stand-in on the CPU: a replay calls the function again on the tensors it
  was captured with and writes its result into the capture's output, as a graph reads and
  writes the addresses it captured."""

  def __init__(self, fn, args: tuple):
    self.fn, self.args = fn, args
    self.outputs = fn(*args)

  def replay(self) -> None:
    result = self.fn(*self.args)
    if result is not None:
      self.outputs.copy_(result)


def replayed_capture(self, args: tuple):
  graph = ReplayedCall(self.fn, args)
  return graph, graph.outputs


@pytest.mark.parametrize("n_step", [1, 3])
@pytest.mark.parametrize("build, new, reference", [
  (flat, FlatCollector, ReferenceFlatCollector), (feudal, FeudalCollector, ReferenceFeudalCollector),
], ids=["flat", "feudal"])  # fmt: skip
def test_replayed_step_stores_what_the_previous_step_stored(build, new, reference, n_step, monkeypatch):
  """The graphed path's keys, warm-up and static tensors, with graphs stood in for on the CPU."""
  monkeypatch.setattr(GraphedCall, "_capture", replayed_capture)
  expected = run(build(reference, n_step, StaticWorlds), steps=16)
  collector = build(new, n_step, StaticWorlds)
  collector._step.graphs = True
  got = run(collector, steps=16)
  assert len(got._step._act._graphs) == 2 and len(got._step._absorb._graphs) == 2  # policy x the two obs buffers
  assert_same(expected, got)


@pytest.mark.parametrize("build, collector_type", [(flat, FlatCollector), (feudal, FeudalCollector)])
def test_state_keeps_its_addresses_across_steps_and_resets(build, collector_type):
  collector = run(build(collector_type, n_step=3), steps=3, random_steps=1)
  names = ["obs", "writer.slot", "stats.sums", "stats.faults"] + (["window_obs", "goal"] if build is feudal else [])

  def addresses():
    return [operator.attrgetter(name)(collector).data_ptr() for name in names]

  before = addresses()
  run(collector, steps=3, random_steps=1)
  collector.stats.read()
  assert addresses() == before


def test_a_drift_tolerance_still_catches_a_wrong_row():
  a, b = run(feudal(FeudalCollector, 1)), run(feudal(FeudalCollector, 1))
  assert storage_gap(a, b) == 0.0  # the CPU's physics repeats to the bit
  b.replay.storage["obs"][2, 0] += 0.5  # one stale or misplaced entry
  assert storage_gap(a, b) == pytest.approx(0.5)
  with pytest.raises(AssertionError, match="obs"):
    assert_same(a, b, atol=DRIFT_FACTOR * MAX_DRIFT)


def test_graphed_collection_is_refused_off_cuda():
  with pytest.raises(ValueError, match="sac.cuda_graph_collect needs a CUDA device .*got device 'cpu'"):
    SAC(4, 2, SACConfig(cuda_graph_collect=True), "cpu")


# ---- CUDA ----------------------------------------------------------------------------------

# Two eager runs of one seed part by up to 1e-4 after 16 steps on an H100 (atomic sums in another
# order; results/capture-check/h100/divergence.json), and by more than 1e-4 within 12 steps of the
# feudal collector on an H200 (results/capture-check/h200): the captured run is held to 1e-4 or to
# DRIFT_FACTOR times what a second eager run parts by, whichever is larger. A capture fault (a
# stale buffer, a branch baked in) parts by the obs' own scale, far beyond either.
GPU_MATCH_STEPS, GPU_ATOL, DRIFT_FACTOR, MAX_DRIFT = 12, 1e-4, 10.0, 1e-3
# Each key warms up twice and is captured on its third call; the absorbing step's key takes the
# action's address, new on each eager acting call. With 4 random steps the random acting graph
# replays on step 4, the policy's from step 7, and the absorbing step meets each obs buffer with
# that action a third time on steps 11 and 12, within GPU_MATCH_STEPS.
GPU_WORLDS, GPU_STEPS, GPU_RANDOM = 32, 16, 4


class NaNActionAt:
  """The env, with world 3's action NaN on step ``at``: the env resets that world as bad
  inside its graph (check_actions off)."""

  def __init__(self, env, at: int):
    self.env, self.at, self.t = env, at, 0

  def __getattr__(self, name):
    return getattr(self.env, name)

  def step(self, action):
    self.t += 1
    if self.t == self.at:
      action = action.clone()
      action[3] = float("nan")
    return self.env.step(action)


def gpu_flat(graphs: bool):
  torch.manual_seed(0)
  env = NaNActionAt(wdodge.make("Direction-v0", GPU_WORLDS, device="cuda", check_actions=False, max_episode_steps=5),
                    at=9)  # fmt: skip
  config = SACConfig(hidden_sizes=(32, 32), n_step=2, cuda_graph_collect=graphs)
  agent = SAC(env.obs_size, env.action_size, config, "cuda")
  return FlatCollector(env, agent, ReplayBuffer(4096, env.obs_size, env.action_size, "cuda"))


def gpu_feudal(graphs: bool):
  torch.manual_seed(0)
  env = NaNActionAt(wdodge.make("DodgeBall-v0", GPU_WORLDS, device="cuda", check_actions=False), at=9)
  actor = Actor(env.state_size + 2, env.action_size, (32, 32))
  low = FrozenLowLevel(actor, RunningNormalizer(env.state_size + 2)).to("cuda")
  high = SAC(env.obs_size, 2, SACConfig(hidden_sizes=(32, 32), cuda_graph_collect=graphs), "cuda")
  return FeudalCollector(env, high, low, ReplayBuffer(4096, env.obs_size, 2, "cuda"), k=3)


@cuda
@pytest.mark.parametrize("build", [gpu_flat, gpu_feudal], ids=["flat", "feudal"])
def test_captured_collection_matches_eager(build):
  eager, again = (run(build(graphs=False), GPU_MATCH_STEPS, GPU_RANDOM) for _ in range(2))
  captured = run(build(graphs=True), GPU_MATCH_STEPS, GPU_RANDOM)
  assert len(captured._step._act._graphs) == 2  # random and policy acting were both replayed
  assert len(captured._step._absorb._graphs) >= 2  # each obs buffer of the env's
  assert eager.stats.faults[0] > 0  # the NaN action's world was reset as bad
  drift = storage_gap(eager, again)
  assert drift <= MAX_DRIFT, f"two eager runs part by {drift:.2e}: GPU_MATCH_STEPS outlasts the physics' repeatability"
  assert_same(eager, captured, atol=max(GPU_ATOL, DRIFT_FACTOR * drift))


@cuda
@pytest.mark.parametrize("build", [gpu_flat, gpu_feudal], ids=["flat", "feudal"])
@pytest.mark.parametrize("graphs", [False, True], ids=["eager", "captured"])
def test_collection_step_never_synchronises(build, graphs):
  collector = run(build(graphs=graphs), GPU_STEPS, GPU_RANDOM)  # warmed up and captured
  torch.cuda.synchronize()
  torch.cuda.set_sync_debug_mode("error")
  try:
    for _ in range(4):
      collector.step(random_actions=False)
  finally:
    torch.cuda.set_sync_debug_mode("default")
  torch.cuda.synchronize()
