"""One figure of several runs' progress.csv: a metric per epoch, one line per run.

    python bench/plot_runs.py --runs k5=runs/gpu/high_k5_progress.csv k10=... --metric dodged --out runs/k.png
"""

import dataclasses
import math
import pathlib

import tyro
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wdodge.train import logs


@dataclasses.dataclass(frozen=True)
class PlotConfig:
  runs: tuple[str, ...]
  """LABEL=PATH pairs, PATH a progress.csv."""
  out: pathlib.Path
  """PNG to write."""
  metric: str = "return"
  """A progress.csv column: return, dodged, hits, ..."""
  x: str = "epoch"
  """The x axis column: epoch, env_samples, updates."""
  title: str = ""


def main(config: PlotConfig) -> None:
  fig = Figure(figsize=(7, 4))
  FigureCanvasAgg(fig)
  ax = fig.add_subplot()
  for spec in config.runs:
    label, sep, path = spec.partition("=")
    if not sep:
      raise ValueError(f"runs must be LABEL=PATH pairs, got {spec!r}")
    if not pathlib.Path(path).is_file():
      raise ValueError(f"runs: no progress.csv at {path!r} (from {spec!r})")
    rows = logs.read_csv(pathlib.Path(path))
    if rows and config.metric not in rows[0]:
      raise ValueError(f"metric must be a column of {path} ({', '.join(rows[0])}), got {config.metric!r}")
    points = [(float(r[config.x]), float(r[config.metric])) for r in rows if math.isfinite(float(r[config.metric]))]
    if points:
      ax.plot(*zip(*points), label=label)
  ax.set(xlabel=config.x, ylabel=config.metric, title=config.title)
  ax.grid(alpha=0.3)
  ax.legend()
  fig.tight_layout()
  config.out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(config.out, dpi=100)


if __name__ == "__main__":
  main(tyro.cli(PlotConfig))
