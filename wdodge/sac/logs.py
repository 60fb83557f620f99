"""Run logs: progress.csv (one row per epoch), tensorboard scalars, the return plot and
the final summary."""

import csv
import io
import math
import sys
import warnings
from pathlib import Path

from wdodge.jsonfile import write_atomic
from wdodge.sac.collect import FAULT_KEYS

CSV_NAME = "progress.csv"
FAULT_SCALARS = tuple(FAULT_KEYS)  # world-steps flagged: bad_resets, then each fault
_FAULT_LABELS = {
  "nan_physics": "NaN physics", "overflows": "overflows", "bad_actions": "non-finite actions",
  "out_of_scene": "out of the scene", "bad_quaternions": "bad quaternions", "too_fast": "too fast",
}  # fmt: skip
TRAIN_SCALARS = ("critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy", "q")  # SAC.update's metrics


def csv_fields(metrics: tuple[str, ...]) -> tuple[str, ...]:
  """progress.csv's columns: the counters, the env's episode metrics (return, length and
  whatever the task declares), the faults, the update's metrics and the rates."""
  return ("epoch", "env_samples", "updates", "episodes", *metrics, *FAULT_SCALARS, *TRAIN_SCALARS, "env_sps", "ups",
          "wall_s")  # fmt: skip


class EpochLog:
  """progress.csv (one row per epoch) and tensorboard scalars, both cut back on resume so
  that no epoch appears twice."""

  def __init__(self, directory: Path, resume_epoch: int, resume_step: int, metrics: tuple[str, ...]):
    self.path = directory / CSV_NAME
    self.metrics = tuple(metrics)
    self.fields = csv_fields(self.metrics)
    self._write_rows(self._kept_rows(resume_epoch))
    self.writer = None
    try:
      from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415  (slow import, only when logging)
    except ImportError:  # a trimmed install (a bare GPU image, say) still trains and writes the CSV
      warnings.warn("tensorboard is not installed: scalars go to progress.csv only", stacklevel=2)
      return
    self.writer = SummaryWriter(str(directory / "tb"), purge_step=resume_step + 1 if resume_epoch else None)

  def _kept_rows(self, resume_epoch: int) -> list[dict]:
    """The rows of the epochs before resume_epoch; a row cut short (a full disk or a crash
    mid-write: the file is appended to) is dropped with a warning rather than kept as blanks."""
    if not resume_epoch:
      return []
    rows = read_csv(self.path)
    whole = [row for row in rows if None not in row.values() and None not in row and row["epoch"].isdigit()]
    if len(whole) < len(rows):
      warnings.warn(f"{self.path}: dropped {len(rows) - len(whole)} incomplete row(s) on resume", stacklevel=3)
    kept = [row for row in whole if int(row["epoch"]) < resume_epoch]
    if len(kept) < len(whole):  # epochs after the last checkpoint: they run again
      print(f"{self.path}: {len(whole) - len(kept)} row(s) past the checkpoint's epoch {resume_epoch} are trained "
            "again", file=sys.stderr, flush=True)  # fmt: skip
    return kept

  def _write_rows(self, rows: list[dict]) -> None:
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=self.fields, extrasaction="ignore")  # rows of older versions too
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(self.path, text.getvalue())

  def add(self, row: dict) -> None:
    with open(self.path, "a", newline="") as f:
      csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore").writerow(row)
    if self.writer is None:
      return
    step = int(row["env_samples"])
    for name in (*self.metrics, "episodes"):
      if math.isfinite(row[name]):
        self.writer.add_scalar(f"episode/{name}", row[name], step)
    for name in TRAIN_SCALARS:
      if math.isfinite(row[name]):
        self.writer.add_scalar(f"train/{name}", row[name], step)
    for name in FAULT_SCALARS:
      self.writer.add_scalar(f"faults/{name}", row[name], step)
    self.writer.add_scalar("perf/env_sps", row["env_sps"], step)
    self.writer.add_scalar("perf/ups", row["ups"], step)

  def close(self) -> None:
    if self.writer is not None:
      self.writer.close()


def read_csv(path: Path) -> list[dict]:
  if not path.exists():
    return []
  with open(path, newline="") as f:
    return list(csv.DictReader(f))


def plot_returns(rows: list[dict], path: Path, title: str) -> None:
  """PNG of the mean episode return per epoch (epochs in which no episode ended are skipped)."""
  try:
    figure = return_figure(rows, title)
  except ImportError:
    warnings.warn(f"matplotlib is not installed: no plot at {path}", stacklevel=2)
    return
  figure.savefig(path, dpi=100)


def return_figure(rows: list[dict], title: str):
  """plot_returns' matplotlib Figure; ImportError without matplotlib."""
  from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
  from matplotlib.figure import Figure  # noqa: PLC0415

  points = [(int(r["epoch"]), float(r["return"])) for r in rows if math.isfinite(float(r["return"]))]
  fig = Figure(figsize=(7, 4))
  FigureCanvasAgg(fig)
  ax = fig.add_subplot()
  if points:
    epochs, returns = zip(*points)
    ax.plot(epochs, returns, marker="." if len(points) < 50 else None)
  else:  # an empty frame would read as a broken plot
    ax.text(0.5, 0.5, f"no episode ended in {len(rows)} epochs", ha="center", va="center", transform=ax.transAxes)
  ax.set(xlabel="epoch", ylabel="mean episode return", title=title)
  ax.grid(alpha=0.3)
  fig.tight_layout()
  return fig


def summarize(rows: list[dict], metrics: tuple[str, ...], last: int = 10) -> dict[str, float]:
  """Episode-weighted means over the episodes that ended in the last epochs, and the fault
  counts summed over every epoch."""
  tail = rows[-last:]
  episodes = sum(float(r["episodes"]) for r in tail)

  def mean(key: str) -> float:
    values = [(float(r[key]), float(r["episodes"])) for r in tail if float(r["episodes"]) > 0]
    if not values or not all(math.isfinite(v) for v, _ in values):
      return float("nan")
    return sum(v * n for v, n in values) / episodes

  wall = sum(float(r["wall_s"]) for r in rows)  # the epochs' own time: no checkpoint writes
  last_row = rows[-1] if rows else {"env_samples": 0, "updates": 0}
  faults = {name: sum(float(r.get(name) or 0) for r in rows) for name in FAULT_SCALARS}  # every epoch, not the tail
  return {
    "epochs": len(rows),
    "wall_s": wall,
    "env_sps": float(last_row["env_samples"]) / wall if wall else float("nan"),
    "ups": float(last_row["updates"]) / wall if wall else float("nan"),
    "last_epochs": len(tail),
    "episodes": episodes,
    **{name: mean(name) for name in metrics},
    **faults,
  }


def fault_line(counts: dict) -> str:
  """The faults of an epoch or a run in one line: worlds reset for a fault, and why."""
  said = (f"{label} {float(counts.get(name, 0.0)):,.0f}" for name, label in _FAULT_LABELS.items())
  return f"bad worlds {float(counts['bad_resets']):,.0f} ({', '.join(said)})"


def summary_line(summary: dict[str, float], metrics: tuple[str, ...]) -> str:
  n = summary["last_epochs"]
  line = f"final return (mean over the episodes of the last {n} epochs): {summary['return']:.3f}"
  others = [name for name in metrics if name not in ("return", "length")]
  if others:
    line += "; per episode: " + ", ".join(f"{name} {summary[name]:.2f}" for name in others)
  rates = f"{summary['wall_s'] / 60:.1f} min, {summary['env_sps']:,.0f} env samples/s, {summary['ups']:.1f} updates/s"
  return line + f"\n{summary['epochs']} epochs in {rates}\nfaults over the run: {fault_line(summary)}"


def returned(row: dict, digits: int) -> str:
  """An epoch's mean episode return, or "-" where no episode ended in it (NaN in progress.csv)."""
  return f"{row['return']:.{digits}f}" if math.isfinite(row["return"]) else "- (no episode ended)"


def progress_line(row: dict, epochs: int) -> str:
  """One line per checkpoint when the progress bar is off (e.g. in a batch job's log)."""
  return (
    f"epoch {row['epoch'] + 1}/{epochs}  env samples {row['env_samples']:,}  updates {row['updates']:,}  "
    f"return {returned(row, 3)}  env samples/s {row['env_sps']:.0f}  updates/s {row['ups']:.1f}  "
    f"faults: {fault_line(row)}"
  )
