"""The run summary: episode-weighted means of the last epochs, and whole-run rates."""

import math

import pytest

from wdodge.sac import logs


def row(epoch: int, episodes: float, ret: float, wall: float) -> dict[str, str]:
  values = {"epoch": epoch, "episodes": episodes, "return": ret, "length": 9.0, "dodged": 3.0,
            "env_samples": 100 * (epoch + 1), "updates": 10 * (epoch + 1), "wall_s": wall}  # fmt: skip
  return {name: str(value) for name, value in values.items()}  # as read back from the CSV


def test_summary_weights_epochs_by_episodes_and_rates_cover_the_run():
  rows = [row(0, 5, -100.0, 1.0), row(1, 1, -10.0, 2.0), row(2, 3, -20.0, 1.0), row(3, 0, math.nan, 1.0)]
  summary = logs.summarize(rows, ("return", "length", "dodged"), last=3)
  assert summary["return"] == pytest.approx((1 * -10.0 + 3 * -20.0) / 4)  # epoch 0 is not in the last 3
  assert summary["episodes"] == 4 and summary["last_epochs"] == 3 and summary["epochs"] == 4
  assert summary["wall_s"] == 5.0
  assert summary["env_sps"] == pytest.approx(400 / 5.0) and summary["ups"] == pytest.approx(40 / 5.0)
  assert summary["dodged"] == pytest.approx(3.0) and "hits" not in summary  # what the env declared, nothing else


def test_progress_csv_columns_are_the_envs_metrics():
  fields = logs.csv_fields(("return", "length", "hits"))
  assert fields[:7] == ("epoch", "env_samples", "updates", "episodes", "return", "length", "hits")
  assert "balls" not in logs.csv_fields(("return", "length"))


def test_a_progress_line_says_when_no_episode_ended():
  line = {"epoch": 4, "env_samples": 400, "updates": 40, "env_sps": 9.0, "ups": 1.0, "bad_resets": 0.0,
          "nan_physics": 0.0, "overflows": 0.0, "bad_actions": 0.0}  # fmt: skip
  assert "return -2.500  " in logs.progress_line({**line, "return": -2.5}, 9)
  assert "return - (no episode ended)  " in logs.progress_line({**line, "return": math.nan}, 9)


def test_a_resume_cuts_the_epochs_past_the_checkpoint_and_says_so(tmp_path, capsys):
  fields = logs.csv_fields(("return",))
  lines = [",".join(fields)] + [",".join(str(epoch) if f == "epoch" else "0" for f in fields) for epoch in range(5)]
  (tmp_path / logs.CSV_NAME).write_text("\n".join(lines) + "\n")
  logs.EpochLog(tmp_path, resume_epoch=3, resume_step=300, metrics=("return",)).close()
  assert [row["epoch"] for row in logs.read_csv(tmp_path / logs.CSV_NAME)] == ["0", "1", "2"]
  assert "2 row(s) past the checkpoint's epoch 3 are trained again" in capsys.readouterr().err


def test_the_return_plot_draws_the_epochs_with_episodes_and_says_when_there_are_none():
  rows = [row(0, 0, math.nan, 1.0), row(1, 4, -30.0, 1.0), row(2, 0, math.nan, 1.0), row(3, 4, -20.0, 1.0)]
  (line,) = logs.return_figure(rows, "t").axes[0].get_lines()
  assert list(line.get_xdata()) == [1, 3] and list(line.get_ydata()) == [-30.0, -20.0]
  empty = logs.return_figure(rows[:1] + rows[2:3], "t").axes[0]
  assert not empty.get_lines() and [t.get_text() for t in empty.texts] == ["no episode ended in 2 epochs"]
