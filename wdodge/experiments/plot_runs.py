"""Figures of runs' progress.csv: metrics against epochs, env samples or wall-clock time, one
line per run, or per agent the mean over its seeds with a 95 % t-band (run_stats.band).

    python -m wdodge.experiments.plot_runs --runs k5=runs/gpu/high_k5_progress.csv k10=... --metrics dodged \\
        --out runs/k.png
    python -m wdodge.experiments.plot_runs --runs feudal=s0/progress.csv feudal=s1/progress.csv --x wall_s \\
        --window 10 ...

Runs that share a label are seeds of one agent.
"""

import dataclasses
import math
import pathlib

import numpy as np
import tyro
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wdodge.checks import check, check_counts, creatable
from wdodge.experiments import run_stats
from wdodge.sac import logs

X_LABELS = {"epoch": "epoch", "env_samples": "env samples", "updates": "updates", "wall_s": "wall-clock s (epochs)"}


@dataclasses.dataclass(frozen=True)
class PlotConfig:
  runs: tuple[str, ...]
  """LABEL=PATH pairs, PATH a progress.csv; runs of one label are its seeds."""
  out: pathlib.Path
  """PNG to write."""
  metrics: tuple[str, ...] = ("return",)
  """progress.csv columns, one panel each: return, dodged, hits, ..."""
  x: str = "epoch"
  """The x axis: a progress.csv column (epoch, env_samples, updates) or wall_s (summed epoch times)."""
  window: int = 1
  """Episode-weighted mean over this many epochs ending at each point (1: each epoch's own)."""
  title: str = ""

  def __post_init__(self):
    check(len(self.runs) > 0, "runs", "at least one LABEL=PATH pair", list(self.runs))
    check_counts(self, "window")
    check(pathlib.Path(self.out).suffix == ".png" and creatable(self.out, folder=False), "out",
          "a .png path in a folder that is or can be made", str(self.out))  # fmt: skip


def read_groups(specs: tuple[str, ...]) -> dict[str, list[list[dict]]]:
  """{label: [rows of each of its runs]} from LABEL=PATH pairs, in the order given."""
  groups: dict[str, list[list[dict]]] = {}
  for spec in specs:
    label, sep, path = spec.partition("=")
    if not sep:
      raise ValueError(f"runs must be LABEL=PATH pairs, got {spec!r}")
    if not path.endswith(".csv") or not pathlib.Path(path).is_file():
      raise ValueError(f"runs: no progress.csv at {path!r} (from {spec!r})")
    groups.setdefault(label, []).append(logs.read_csv(pathlib.Path(path)))
  return groups


def check_columns(groups: dict[str, list[list[dict]]], names: tuple[str, ...]) -> None:
  for label, runs in groups.items():
    for rows in runs:
      missing = [name for name in names if rows and name not in rows[0] and name != "wall_s"]
      if missing:
        raise ValueError(f"metrics and x must be columns of {label}'s progress.csv ({', '.join(rows[0])}), "
                         f"got {missing}")  # fmt: skip


def draw(ax, groups: dict[str, list[list[dict]]], metric: str, x: str, window: int) -> None:
  """One line per label: a lone run as it is, several as their mean with a 95 % t-band. The y
  axis spans the lines (a band of few seeds can reach far past them: it is cut at the axes)."""
  lines = []
  for label, runs in groups.items():
    curves = [(run_stats.x_values(rows, x), run_stats.window_means(rows, metric, window)) for rows in runs]
    if len(curves) == 1:
      xs, ys = curves[0]
      finite = ys == ys
      ax.plot(xs[finite], ys[finite], label=label)
      lines.append(ys[finite])
      continue
    stats = run_stats.band(curves, bounds=(0.0, math.inf) if metric in run_stats.COUNTS else (-math.inf, math.inf))
    lines.append(stats["mean"])
    (line,) = ax.plot(stats["x"], stats["mean"], label=f"{label} ({len(curves)} seeds)")
    ax.fill_between(stats["x"], stats["lo"], stats["hi"], color=line.get_color(), alpha=0.2, linewidth=0)
  values = np.concatenate(lines) if lines else np.zeros(0)
  if len(values):
    low, high = float(values.min()), float(values.max())
    pad = 0.15 * (high - low) or 1.0
    ax.set_ylim(low - pad, high + pad)
  ax.set(xlabel=X_LABELS.get(x, x), ylabel=metric)
  ax.grid(alpha=0.3)


def figure(groups: dict[str, list[list[dict]]], metrics: tuple[str, ...], x: str, out: pathlib.Path,
           window: int = 1, title: str = "") -> None:  # fmt: skip
  """A PNG with one panel per metric."""
  check_columns(groups, (*metrics, x))
  fig = Figure(figsize=(6 * len(metrics), 4))
  FigureCanvasAgg(fig)
  for i, metric in enumerate(metrics):
    ax = fig.add_subplot(1, len(metrics), i + 1)
    draw(ax, groups, metric, x, window)
    if i == 0:
      ax.legend(fontsize="small")
  if title:
    fig.suptitle(title)
  fig.tight_layout()
  out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(out, dpi=100)


def main(config: PlotConfig) -> None:
  figure(read_groups(config.runs), config.metrics, config.x, config.out, config.window, config.title)


if __name__ == "__main__":
  try:  # a wrong argument, not a bug: its message, no traceback
    main(tyro.cli(PlotConfig))
  except ValueError as error:
    raise SystemExit(f"plot_runs: error: {error}") from None
