"""docs/training.md's "Train from Python" example runs as written, and the run it writes
resumes under its config and refuses another."""

import pathlib
import re

import pytest

from wdodge.sac import checkpoint as ckpt
from wdodge.sac import logs, rundir, trainer

_GUIDE = pathlib.Path(__file__).resolve().parents[1] / "docs" / "training.md"


def training_guide_snippet() -> str:
  section = _GUIDE.read_text().split("## Train from Python", 1)[1].split("\n## ", 1)[0]
  (snippet,) = re.findall(r"```python\n(.*?)```", section, flags=re.DOTALL)
  return snippet


def test_the_train_from_python_example_trains_then_resumes(tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)  # the example writes runs/mine-seed0 where it runs
  example = {}
  exec(compile(training_guide_snippet(), str(_GUIDE), "exec"), example)
  directory = tmp_path / "runs" / "mine-seed0"
  assert example["summary"]["epochs"] == 2 and example["summary"]["ended"] == "completed"
  # 2 epochs of 15 steps of 4 worlds; 0.1 updates per sample past the first 60: 6 updates.
  assert ckpt.load(directory / rundir.CHECKPOINT)["counters"] == {"epoch": 2, "env_samples": 120, "updates": 6}
  assert [row["epoch"] for row in logs.read_csv(directory / logs.CSV_NAME)] == ["0", "1"]

  learner, config = example["learner"], {"task": "Direction-v0"}
  more = trainer.RunConfig(epochs=3, samples_per_epoch=60, progress=False, resume=True)
  with pytest.raises(rundir.RunDirError, match=r"task: 'Direction-v0' -> 'Velocity-v0' \(a live run cannot"):
    trainer.train(learner, more, directory, seed=0, config={"task": "Velocity-v0"}, title="t")
  assert trainer.train(learner, more, directory, seed=0, config=config, title="t")["epochs"] == 3
  assert ckpt.load(directory / rundir.CHECKPOINT)["counters"]["epoch"] == 3
