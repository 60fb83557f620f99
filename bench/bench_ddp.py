"""The scaling table of data-parallel training runs (bench/gpu_session.sh stages ddp and scaling).

  python bench/bench_ddp.py --runs plain:1:runs/ddp_plain torchrun:1:runs/ddp_torchrun1 \\
      --card "$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)" --out runs/gpu/ddp.jsonl
Each run is LABEL:GPUS:DIR, a training run's directory. Per run, from its progress.csv: env
samples/s (every rank's worlds) and updates/s (an update takes one batch on every rank),
medians over the epochs after the first (which holds the warm-up and the graph captures), and
the epoch-loop wall time and env samples to 90 % of balls dodged: in one epoch's episodes (the
first sign) and over the first full --window of epochs (the time to dodge of
docs/reproduction.md); not reached in the budget: none. One JSON line per run goes to --out,
and a Markdown table to stdout.
"""

import argparse
import json
import statistics
import sys
from pathlib import Path

from wdodge.experiments import run_stats
from wdodge.sac import logs

DODGED = 0.9


def reach(rows: list[dict], window: int) -> tuple[float | None, int | None]:
  """Minutes and env samples at the end of the first full window at DODGED; None if none."""
  at = run_stats.first_window_at_rate(rows, DODGED, window)
  if at is None:
    return None, None
  return float(run_stats.x_values(rows, "wall_s")[at]) / 60.0, int(float(rows[at]["env_samples"]))


def scaling_row(label: str, gpus: int, directory: Path, card: str, window: int) -> dict:
  rows = logs.read_csv(directory / logs.CSV_NAME)
  steady = rows[1:] or rows
  (minutes, samples), (window_minutes, window_samples) = reach(rows, 1), reach(rows, window)
  return {
    "run": label, "gpus": gpus, "card": card, "epochs": len(rows),
    "env_sps": statistics.median(float(r["env_sps"]) for r in steady),
    "ups": statistics.median(float(r["ups"]) for r in steady),
    "minutes_to_90": minutes, "samples_to_90": samples,
    "window": window, "minutes_to_90_window": window_minutes, "samples_to_90_window": window_samples,
  }  # fmt: skip


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--runs", nargs="+", required=True, help="LABEL:GPUS:DIR of each run")
  parser.add_argument("--card", default="unknown", help="the GPU the runs ran on")
  parser.add_argument("--window", type=int, default=10, help="epochs of the time to dodge's window (>= 1)")
  parser.add_argument("--out", default=None, help="JSONL file the rows are appended to")
  args = parser.parse_args()
  if args.window < 1:
    parser.error(f"--window must be >= 1, got {args.window}")
  table = []
  for spec in args.runs:
    label, gpus, directory = spec.split(":", 2)
    if not (Path(directory) / logs.CSV_NAME).exists():
      print(f"{label}: no {logs.CSV_NAME} in {directory}, left out", file=sys.stderr)
      continue
    table.append(scaling_row(label, int(gpus), Path(directory), args.card, args.window))
  if args.out:
    with open(args.out, "a") as f:
      f.writelines(json.dumps(row) + "\n" for row in table)
  print(f"| run | GPUs ({args.card}) | env samples/s | updates/s | minutes to 90 % dodged: one epoch "
        f"| env samples then | {args.window}-epoch window | env samples then |")  # fmt: skip
  print("| --- | --- | --- | --- | --- | --- | --- | --- |")
  for r in table:
    epoch = reached(r["minutes_to_90"], r["samples_to_90"])
    window = reached(r["minutes_to_90_window"], r["samples_to_90_window"])
    print(f"| {r['run']} | {r['gpus']} | {r['env_sps']:,.0f} | {r['ups']:.0f} | {epoch} | {window} |")


def reached(minutes: float | None, samples: int | None) -> str:
  return "not reached | " if minutes is None else f"{minutes:.1f} | {samples:,}"


if __name__ == "__main__":
  main()
