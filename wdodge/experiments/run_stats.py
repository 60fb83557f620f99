"""Statistics of training runs from their progress.csv rows (logs.read_csv): episode-weighted
windows of a metric, 95 % t-intervals over seeds, and the wall-clock time to a dodge rate."""

import math

import numpy as np

# Student's t 0.975 quantiles for 1 to 30 degrees of freedom (the two-sided 95 % interval).
T975 = (
  12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
  2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
Z975 = 1.959964
COUNTS = ("hits", "dodged", "balls")  # per-episode counts of the dodge-ball task: never below 0


def t975(df: int) -> float:
  """The 0.975 quantile of Student's t with df degrees of freedom (the Cornish-Fisher
  expansion past the table, within 1e-3 there)."""
  if df < 1:
    raise ValueError(f"df must be an int >= 1, got {df!r}")
  if df <= len(T975):
    return T975[df - 1]
  z = Z975
  return z + (z**3 + z) / (4 * df) + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)


def mean_ci(values, bounds: tuple[float, float] = (-math.inf, math.inf)) -> dict:
  """Mean of the finite values and its 95 % t-interval ({mean, lo, hi, n, values}); lo and hi
  are NaN below two values. The interval is cut to bounds, what the values can be (hits >= 0):
  the mean lies there too, so the cut interval covers it as often, and says nothing impossible."""
  values = [float(v) for v in values]
  finite = np.array([v for v in values if math.isfinite(v)])
  n = len(finite)
  mean = float(finite.mean()) if n else float("nan")
  half = t975(n - 1) * float(finite.std(ddof=1)) / math.sqrt(n) if n >= 2 else float("nan")
  lo, hi = (max(mean - half, bounds[0]), min(mean + half, bounds[1])) if n >= 2 else (math.nan, math.nan)
  return {"mean": mean, "lo": lo, "hi": hi, "n": n, "values": values}


def median_range(values) -> dict:
  """Median, least and most of the values that are not None ({median, min, max, n, values})."""
  kept = [float(v) for v in values if v is not None]
  if not kept:
    return {"median": None, "min": None, "max": None, "n": 0, "values": list(values)}
  return {"median": float(np.median(kept)), "min": min(kept), "max": max(kept), "n": len(kept), "values": list(values)}


def _floats(rows: list[dict], key: str) -> np.ndarray:
  return np.array([float(r[key]) if r.get(key) not in (None, "") else math.nan for r in rows])


def window_means(rows: list[dict], metric: str, window: int, full: bool = False) -> np.ndarray:
  """Per epoch, the episode-weighted mean of metric over the window epochs ending there,
  (len(rows),); NaN where none of them ended an episode, and before the first full window
  where full is set."""
  values, episodes = _floats(rows, metric), _floats(rows, "episodes")
  weight = np.where((episodes > 0) & np.isfinite(values), episodes, 0.0)
  weighted = np.where(weight > 0, values, 0.0) * weight
  sums, counts = np.cumsum(np.r_[0.0, weighted]), np.cumsum(np.r_[0.0, weight])
  ends = np.arange(1, len(rows) + 1)
  starts = np.maximum(ends - window, 0)
  total = counts[ends] - counts[starts]
  with np.errstate(invalid="ignore", divide="ignore"):
    out = np.where(total > 0, (sums[ends] - sums[starts]) / total, math.nan)
  if full:
    out[: window - 1] = math.nan
  return out


def dodge_rate(rows: list[dict], window: int, full: bool = False) -> np.ndarray:
  """Per epoch, balls dodged over balls shot in the episodes of the window epochs ending there."""
  return window_means(rows, "dodged", window, full) / window_means(rows, "balls", window, full)


def x_values(rows: list[dict], x: str) -> np.ndarray:
  """The x of each epoch: a progress.csv column, or wall_s summed up to the epoch's end."""
  if x == "wall_s":
    return np.cumsum(_floats(rows, "wall_s"))
  return _floats(rows, x)


def first_window_at_rate(rows: list[dict], rate: float, window: int = 10) -> int | None:
  """The index of the epoch ending the first full window of epochs whose balls dodged over balls shot
  reaches rate; None if none does."""
  reached = np.flatnonzero(dodge_rate(rows, window, full=True) >= rate)
  return int(reached[0]) if len(reached) else None


def time_to_rate(rows: list[dict], rate: float, window: int = 10, offset_s: float = 0.0) -> float | None:
  """Wall-clock seconds (the epochs' wall_s summed, plus offset_s) at the end of the first full
  window of epochs whose balls dodged over balls shot reaches rate; None if none does."""
  epoch = first_window_at_rate(rows, rate, window)
  return None if epoch is None else float(x_values(rows, "wall_s")[epoch] + offset_s)


def band(
  curves: list[tuple[np.ndarray, np.ndarray]], points: int = 200, bounds: tuple[float, float] = (-math.inf, math.inf)
) -> dict[str, np.ndarray]:
  """Mean over seeds and its 95 % t-interval (cut to bounds, as mean_ci's) at each x of a
  common grid: each seed's (x, y), finite points only, interpolated onto the x range that every
  seed covers. Returns x, mean, lo, hi (lo, hi NaN for one seed); empty arrays where the seeds
  share no range."""
  kept = [(xs[np.isfinite(ys)], ys[np.isfinite(ys)]) for xs, ys in curves]
  kept = [(xs, ys) for xs, ys in kept if len(xs)]
  empty = np.zeros(0)
  if not kept:
    return {"x": empty, "mean": empty, "lo": empty, "hi": empty}
  start, stop = max(xs[0] for xs, _ in kept), min(xs[-1] for xs, _ in kept)
  if stop < start:
    return {"x": empty, "mean": empty, "lo": empty, "hi": empty}
  grid = np.linspace(start, stop, points) if stop > start else np.array([start])
  ys = np.stack([np.interp(grid, xs, y) for xs, y in kept])
  mean, n = ys.mean(axis=0), len(kept)
  half = t975(n - 1) * ys.std(axis=0, ddof=1) / math.sqrt(n) if n >= 2 else np.full_like(mean, math.nan)
  return {"x": grid, "mean": mean, "lo": np.maximum(mean - half, bounds[0]), "hi": np.minimum(mean + half, bounds[1])}
