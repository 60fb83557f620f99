"""Faults are counted, never silent: the worlds an env flags (bad resets, NaN physics,
contact/constraint overflows, non-finite actions) reach progress.csv, the progress line,
summary.json (strict JSON) and the summary line."""

import json

import pytest
import torch

from wdodge.sac import SACConfig, logs, trainer
from wdodge.sac.collect import EpisodeStats

STEPS = 10  # env steps per epoch (3 worlds, 30 samples)


class FaultyWorlds:
  """3 worlds with 5-step episodes and faults on a fixed schedule of the global step t
  (1, 2, ...): world 0's physics goes NaN when t % 4 == 1, world 1 overflows when
  t % 3 == 2 and world 2's action is non-finite when t % 7 == 0; each such world is reset
  (bad_reset). only_bad_reset: the env flags bad worlds but not why (a third-party env)."""

  num_worlds, obs_size, action_size, device = 3, 2, 1, torch.device("cpu")
  episode_metrics = ("return", "length", "hits")  # hits declared but never reported: NaN in the summary

  def __init__(self, only_bad_reset: bool = False):
    self.only_bad_reset = only_bad_reset
    self.t = 0
    self.length = torch.zeros(3)

  def reset(self, seed: int | None = None) -> torch.Tensor:
    self.length.zero_()
    return torch.zeros(3, 2)

  def step(self, action: torch.Tensor):
    self.t += 1
    t = self.t
    self.length += 1
    flags = {
      "nan_physics": torch.tensor([t % 4 == 1, False, False]),
      "overflow": torch.tensor([False, t % 3 == 2, False]),
      "bad_action": torch.tensor([False, False, t % 7 == 0]),
    }
    bad = flags["nan_physics"] | flags["overflow"] | flags["bad_action"]
    truncated = (self.length >= 5) | bad
    info = {"final_obs": torch.zeros(3, 2), "episode_return": self.length.clone()}
    info["episode_length"] = self.length.clone()
    info.update({"bad_reset": bad} if self.only_bad_reset else {"bad_reset": bad, **flags})
    self.length[truncated] = 0
    return torch.zeros(3, 2), torch.ones(3), torch.zeros(3, dtype=torch.bool), truncated, info


def expected_faults(steps: range) -> dict[str, int]:
  counts = {
    "nan_physics": sum(t % 4 == 1 for t in steps),
    "overflows": sum(t % 3 == 2 for t in steps),
    "bad_actions": sum(t % 7 == 0 for t in steps),
  }
  left = {"out_of_scene": 0, "bad_quaternions": 0, "too_fast": 0}  # FaultyWorlds stays in its scene
  return {"bad_resets": sum(counts.values()), **counts, **left}  # never two faults in one world


def test_episode_stats_count_each_fault_and_leave_bad_worlds_out_of_the_means():
  env, stats = FaultyWorlds(), EpisodeStats(torch.device("cpu"))
  for _ in range(STEPS):
    _, _, terminated, truncated, info = env.step(torch.zeros(3, 1))
    stats.add(info, terminated | truncated)
  row = stats.read()
  assert {name: row[name] for name in logs.FAULT_SCALARS} == expected_faults(range(1, STEPS + 1))
  assert row["episodes"] == 1 and row["length"] == 5  # world 2's first episode; the others ended in a fault
  assert stats.read()["bad_resets"] == 0  # read resets the counts


def test_absent_fault_flags_count_zero():
  env, stats = FaultyWorlds(only_bad_reset=True), EpisodeStats(torch.device("cpu"))
  for _ in range(STEPS):
    _, _, terminated, truncated, info = env.step(torch.zeros(3, 1))
    stats.add(info, terminated | truncated)
  row = stats.read()
  assert row["bad_resets"] == expected_faults(range(1, STEPS + 1))["bad_resets"]
  assert row["nan_physics"] == row["overflows"] == row["bad_actions"] == 0


@pytest.fixture
def faulty_run(tmp_path, capsys):
  sac = SACConfig(hidden_sizes=(8,), batch_size=8, buffer_size=100, learning_starts=10)
  learner = trainer.flat_learner(FaultyWorlds(), sac)
  run = trainer.RunConfig(epochs=2, samples_per_epoch=3 * STEPS, checkpoint_every=2, progress=False)
  summary = trainer.train(learner, run, tmp_path, seed=0, config={}, title="t")
  return tmp_path, summary, capsys.readouterr().out


def test_faults_reach_the_csv_the_progress_lines_and_the_summary(faulty_run):
  directory, summary, out = faulty_run
  rows = logs.read_csv(directory / logs.CSV_NAME)
  epochs = [expected_faults(range(1 + STEPS * e, 1 + STEPS * (e + 1))) for e in range(2)]
  assert [{name: float(r[name]) for name in logs.FAULT_SCALARS} for r in rows] == epochs
  for epoch, faults in enumerate(epochs):
    line = f"bad worlds {faults['bad_resets']} (NaN physics {faults['nan_physics']}, overflows {faults['overflows']}, "
    line += f"non-finite actions {faults['bad_actions']}, out of the scene 0, bad quaternions 0, too fast 0)"
    if epoch == 0:  # not checkpointed: the faulty epoch gets its own line
      assert f"epoch 1/2  faults: {line}\n" in out
    else:  # the progress line of the checkpoint
      assert "epoch 2/2  env samples 60  " in out and f"faults: {line}\n" in out
  total = {name: epochs[0][name] + epochs[1][name] for name in logs.FAULT_SCALARS}
  assert {name: summary[name] for name in logs.FAULT_SCALARS} == total
  assert f"faults over the run: bad worlds {total['bad_resets']} (NaN physics {total['nan_physics']}, " in out


def test_summary_json_is_strict_json_with_null_for_nan(faulty_run):
  directory, summary, _ = faulty_run
  assert summary["hits"] != summary["hits"]  # NaN: this env never reports its hits

  def refuse(constant):
    raise ValueError(f"not strict JSON: {constant}")

  saved = json.loads((directory / "summary.json").read_text(), parse_constant=refuse)
  assert saved["hits"] is None
  assert saved["bad_resets"] == summary["bad_resets"] and saved["episodes"] == summary["episodes"]
