"""The scaling table of data-parallel training runs (bench/gpu_session.sh stages ddp and scaling).

  python bench/bench_ddp.py --runs plain:1:runs/ddp_plain torchrun:1:runs/ddp_torchrun1 \\
      --card "$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)" --out runs/gpu/ddp.jsonl
Each run is LABEL:GPUS:DIR, a training run's directory. Per run, from its progress.csv: env
samples/s (every rank's worlds) and updates/s (an update takes one batch on every rank),
medians over the epochs after the first (which holds the warm-up and the graph captures), and
the epoch-loop wall time and env samples to the first epoch whose episodes dodged 90 % of their
balls (none: not reached in the budget). One JSON line per run goes to --out, and a Markdown
table to stdout.
"""

import argparse
import json
import statistics
import sys
from pathlib import Path

from wdodge.train import logs

DODGED = 0.9


def scaling_row(label: str, gpus: int, directory: Path, card: str) -> dict:
  rows = logs.read_csv(directory / logs.CSV_NAME)
  steady = rows[1:] or rows
  row = {
    "run": label, "gpus": gpus, "card": card, "epochs": len(rows),
    "env_sps": statistics.median(float(r["env_sps"]) for r in steady),
    "ups": statistics.median(float(r["ups"]) for r in steady),
    "minutes_to_90": None, "samples_to_90": None,
  }  # fmt: skip
  wall = 0.0
  for r in rows:
    wall += float(r["wall_s"])
    balls = float(r.get("balls") or "nan")
    if balls > 0 and float(r["dodged"]) >= DODGED * balls:
      row.update(minutes_to_90=wall / 60.0, samples_to_90=int(r["env_samples"]))
      break
  return row


def main() -> None:
  parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  parser.add_argument("--runs", nargs="+", required=True, help="LABEL:GPUS:DIR of each run")
  parser.add_argument("--card", default="unknown", help="the GPU the runs ran on")
  parser.add_argument("--out", default=None, help="JSONL file the rows are appended to")
  args = parser.parse_args()
  table = []
  for spec in args.runs:
    label, gpus, directory = spec.split(":", 2)
    if not (Path(directory) / logs.CSV_NAME).exists():
      print(f"{label}: no {logs.CSV_NAME} in {directory}, left out", file=sys.stderr)
      continue
    table.append(scaling_row(label, int(gpus), Path(directory), args.card))
  if args.out:
    with open(args.out, "a") as f:
      f.writelines(json.dumps(row) + "\n" for row in table)
  print(f"| run | GPUs ({args.card}) | env samples/s | updates/s | minutes to 90 % dodged | env samples then |")
  print("| --- | --- | --- | --- | --- | --- |")
  for r in table:
    reached = r["minutes_to_90"] is not None
    minutes, samples = (f"{r['minutes_to_90']:.1f}", f"{r['samples_to_90']:,}") if reached else ("not reached", "")
    print(f"| {r['run']} | {r['gpus']} | {r['env_sps']:,.0f} | {r['ups']:.0f} | {minutes} | {samples} |")


if __name__ == "__main__":
  main()
