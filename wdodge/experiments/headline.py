"""The headline table: every number computed from a committed raw file under results/, none typed.

    python -m wdodge.experiments.headline            # writes docs/headline.md
    python -m wdodge.experiments.headline --check    # exits 1 where docs/headline.md disagrees

Each row names its file, its card and the commit its launch recorded ("not recorded" for runs made
before launches recorded one). Each goal is measured three ways: the training epochs' own time, then
with the launch's start-up and compile, then with the low level's pretraining too.
"""

import dataclasses
import json
import pathlib
import sys
from collections.abc import Sequence

import numpy as np
import tyro

ROOT = pathlib.Path(__file__).resolve().parents[2]
RESULTS = ROOT / "results"
PAGE = ROOT / "docs" / "headline.md"
NOT_RECORDED = "not recorded"
AGENT_NAMES = {
  "feudal_full": "feudal, full obs",
  "feudal_partial": "feudal, partial obs",
  "e2e_full": "end-to-end, full obs",
  "e2e_partial": "end-to-end, partial obs",
}


@dataclasses.dataclass(frozen=True)
class Row:
  quantity: str
  value: str
  interval: str
  seeds: str
  card: str
  commit: str
  file: str


@dataclasses.dataclass(frozen=True)
class Goal:
  goal: str
  epochs_only: str
  with_startup: str
  with_pretraining: str
  file: str


def read(path: str):
  """A results file: JSON, or JSONL as a list of its rows."""
  text = (RESULTS / path).read_text()
  if path.endswith(".jsonl"):
    return [json.loads(line) for line in text.splitlines() if line.strip()]
  return json.loads(text)


def cited(path: str) -> str:
  return f"`results/{path}`"


def commits(summary: dict) -> str:
  named = [c for c in summary.get("commits", []) if c != "unknown"]
  return ", ".join(named) or NOT_RECORDED


def bench_row(quantity: str, value: str, how: str, card: str, record: dict, path: str) -> Row:
  """A benchmark's row: one run, so no seeds and no interval but how it was measured."""
  return Row(quantity, value, f"none ({how})", "-", card, record.get("commit", NOT_RECORDED), cited(path))


def span(stat: dict, fmt: str = ".2f", scale: float = 1.0) -> str:
  """[lo, hi] of a {mean, lo, hi} statistic; none where one seed or run gives no interval."""
  lo, hi = stat.get("lo"), stat.get("hi")
  if lo is None or hi is None or not np.isfinite([lo, hi]).all():
    return "none (one seed)"
  return f"[{lo * scale:{fmt}}, {hi * scale:{fmt}}]"


def verdict(seconds: float | None, limit_s: float) -> str:
  if seconds is None:
    return "not reached: not met"
  return f"{seconds:.0f} s: {'met' if seconds <= limit_s else 'not met'}"


# ---- quantities --------------------------------------------------------------------------------


def agent_rows(path: str, label: str, agents: Sequence[str]) -> list[Row]:
  """Balls dodged of 10 over each agent's last 10 epochs, mean over seeds (summary.json)."""
  summary = read(path)
  rows = []
  for agent in agents:
    stats = summary["agents"][agent]
    first, last = min(stats["epochs"]), max(stats["epochs"])
    epochs = str(first) if first == last else f"{first}-{last}"
    quantity = f"{AGENT_NAMES[agent]}, {label}: balls dodged of 10 at epoch {epochs}"
    seeds = ", ".join(str(s) for s in stats["seeds"])
    card = ", ".join(summary["cards"])
    value = f"{stats['dodged']['mean']:.2f}"
    rows.append(Row(quantity, value, span(stats["dodged"]), seeds, card, commits(summary), cited(path)))
  return rows


def env_row(path: str = "env/h200/results.jsonl", worlds: int = 32_768) -> Row:
  row = next(r for r in read(path) if r["num_worlds"] == worlds)
  value = f"{row['env_steps_per_s'] / 1e6:.2f} M (x{row['ratio']:.2f} bare mujoco-warp)"
  quantity = f"DodgeBall-v0 env steps/s, {worlds:,} worlds, action check on"
  return bench_row(quantity, value, "median of 3 rounds", row["gpu"], row, path)


def memory_row(path: str = "speed/h200/speed.json", worlds: int = 8_192) -> Row:
  speed = read(path)
  measured = next(m for m in speed["memory"]["measured"] if m["num_worlds"] == worlds)
  value = f"{measured['measured_bytes'] / 2**30:.2f} GiB"
  quantity = f"DodgeBall-v0 Warp memory, {worlds:,} worlds (today's contact buffers)"
  meta = speed["meta"]
  return bench_row(quantity, value, "one measurement", meta["device"], meta, path)


def update_row(path: str = "update/h100/results.jsonl", batch: int = 8_192) -> Row:
  rows = read(path)
  graph = next(r for r in rows if r["mode"] == "graph" and r["batch_size"] == batch)
  eager = next(r for r in rows if r["mode"] == "eager" and r["batch_size"] == batch)
  value = f"{graph['updates_per_s']:.0f} (eager {eager['updates_per_s']:.0f})"
  quantity = f"SAC updates/s, CUDA graph, batch {batch:,}"
  return bench_row(quantity, value, "median of 3 rounds", graph["device"], graph, path)


def steady_walk_row(path: str, low: str) -> Row:
  evaluation = read(path)
  hit_rate = evaluation["results"]["steady"]["hit_rate"]
  seeds = ", ".join(str(s) for s in evaluation["config"]["seeds"])
  quantity = f"steady walk, {low} low level: balls hit (%), {evaluation['config']['num_worlds']} worlds an env seed"
  value = f"{hit_rate['mean'] * 100:.1f}"
  card = f"{evaluation['config']['device']} (model not recorded)"
  return Row(quantity, value, span(hit_rate, ".1f", 100), f"env {seeds}", card, NOT_RECORDED, cited(path))


def eval_row(path: str, controller: str, quantity: str, metric: str = "hit_rate", commit: str = NOT_RECORDED) -> Row:
  """One controller's metric from a wdodge.eval file: a hit rate in %, a reaction distance in m."""
  evaluation = read(path)
  stat = evaluation["results"][controller][metric]
  percent = metric == "hit_rate"
  fmt, scale = (".1f", 100) if percent else (".2f", 1.0)
  seeds = ", ".join(str(s) for s in evaluation["config"]["seeds"])
  policies = "high_partial" if controller.endswith("partial") else "high"
  trained = len(evaluation["config"].get(policies, [])) if controller.startswith("feudal") else 0  # built-ins: none
  card = evaluation.get("machine", f"{evaluation['config']['device']} (model not recorded)")
  value = f"{stat['mean'] * scale:{fmt}}"
  seeds = f"env {seeds}" + (f"; {trained} trained" if trained else "")
  return Row(quantity, value, span(stat, fmt, scale), seeds, card, commit, cited(path))


def quantities() -> list[Row]:
  return [
    env_row(),
    memory_row(),
    update_row(),
    *agent_rows("paper/cpu/summary.json", "paper protocol", tuple(AGENT_NAMES)),
    *agent_rows("gpu-healthy/h200/summary.json", "gpu preset", ("feudal_full",)),
    *agent_rows("gpu-healthy/h100/summary.json", "gpu preset", ("feudal_partial",)),
    *agent_rows("gpu-e2e/h100/summary.json", "gpu preset", ("e2e_full", "e2e_partial")),
    steady_walk_row("gpu-healthy/h200/eval-baselines/eval.json", "healthy (the default)"),
    steady_walk_row("gpu/h100/eval-baselines/eval.json", "speed-only"),
    eval_row(
      AGILE_REACT,
      "feudal",
      "DodgeBallReact-v0, feudal ant over the agile low level: balls hit (%)",
      commit="34f74fd (its README)",
    ),  # fmt: skip
    *react_k2_rows(),
    eval_row(
      REACTION,
      "feudal",
      "DodgeBall-v0, feudal full obs: ball distance at reaction (twin measure, m)",
      "reaction_distance",
      "6fff02e (its README)",
    ),  # fmt: skip
    eval_row(
      REACTION,
      "feudal/partial",
      "DodgeBall-v0, feudal partial obs: ball distance at reaction (twin measure, m)",
      "reaction_distance",
      "6fff02e (its README)",
    ),  # fmt: skip
  ]


AGILE_REACT = "agile/h200/react/eval_react_ant/eval.json"


@dataclasses.dataclass(frozen=True)
class ReactK2:
  """DodgeBallReact-v0 at k = 2 for one robot: its feudal high level (trained on the card its
  results README names), the scripted dodger and the planner (an oracle) over the same low level,
  each a wdodge.eval file of the CPU at unseen env seeds (23; the feudal and dodger rows 23-25),
  with the commit it ran."""

  feudal: tuple[str, str]
  dodger: tuple[str, str]
  planner: tuple[str, str]
  low: str
  trained: str  # how long, and how the learner differed from the gpu preset


REACT_K2 = {
  "ant": ReactK2(feudal=("react-nstep/h200/eval-cpu-nstep3-seeds/eval.json", "63a2b5f"),
                 dodger=("react-nstep/h200/eval-cpu-nstep3-seeds/eval.json", "63a2b5f"),
                 planner=("dodger/cpu/planner-ant-agile-k2/eval.json", "9086f66"), low="agile",
                 trained="45 epochs, 3-step returns"),
  "Go1": ReactK2(feudal=("react-k2-long/h100/eval-cpu-go1-seeds/eval.json", "472cde7"),
                 dodger=("react-k2-long/h100/eval-cpu-go1-seeds/eval.json", "472cde7"),
                 planner=("dodger/cpu/planner-go1-direction-k2/eval.json", "9086f66"), low="direction",
                 trained="31 epochs"),
}  # fmt: skip


def react_k2_rows() -> list[Row]:
  rows = []
  for robot, runs in REACT_K2.items():
    where = f"{robot} over the {runs.low} low level, k = 2"
    for controller, name in (("dodger", "scripted dodger"), ("planner", "planner (an oracle)"),
                             ("feudal", f"feudal ({runs.trained})")):  # fmt: skip
      path, commit = getattr(runs, controller)
      rows.append(eval_row(path, controller, f"DodgeBallReact-v0, {name}, {where}: balls hit (%)", commit=commit))
  return rows


REACTION = "reaction/cpu/dodgeball-ant/eval.json"


# ---- goals -------------------------------------------------------------------------------------


def time_goal(path: str, agent: str, rate: float, limit_s: float) -> Goal:
  """A time-to-dodge goal, median over seeds of each seed's time: the epochs' summed wall time,
  plus the launch's own overhead (start-up, kernel compile, checkpoint writes: the launch's wall
  time less its epochs'), plus the low level's pretraining."""
  summary = read(path)
  runs = summary["agents"][agent]["runs"]
  within = f"{limit_s:.0f} s" if limit_s < 120 else f"{limit_s / 60:g} minutes"
  where = f"{', '.join(summary['cards'])}, {len(runs)} seeds"
  goal = f"{AGENT_NAMES[agent]}: >= {rate * 100:.0f} % dodged in {within} ({where})"
  epochs_s = [r["time_to_dodge"][f"{rate:g}"]["train_s"] for r in runs]
  if any(s is None for s in epochs_s):
    reached = f"{sum(s is not None for s in epochs_s)} of {len(runs)} seeds reached it: not met"
    return Goal(goal, reached, reached, reached, cited(path))
  startup = [s + r["launch_wall_s"] - r["wall_s"] for s, r in zip(epochs_s, runs, strict=True)]
  pretrain_s = summary["low_level"]["pretrain_s"]
  low = [s + pretrain_s for s in startup]
  return Goal(
    goal,
    verdict(float(np.median(epochs_s)), limit_s),
    verdict(float(np.median(startup)), limit_s),
    f"{verdict(float(np.median(low)), limit_s)} ({pretrain_s:.0f} s of it pretraining)",
    cited(path),
  )


def physics_goal(paths: Sequence[str] = ("speed/h200/speed.json", "speed-remaining/h200/speed.json")) -> Goal:
  """The fastest physics option that keeps every task statistic, timed against the default."""
  options = [
    (speed["physics_speedup"], option["option"])
    for path in paths
    for option in read(path)["physics"]
    if option["option"] != "paper" and not option["beyond_interval"]
    for speed in option["speed"]
    if speed["num_worlds"] == 32_768
  ]
  best, name = max(options)
  measured = f"x{best:.2f} ({name}): {'met' if best >= 1.5 else 'not met'}"
  goal = "physics >= 1.5x the default, 32,768 worlds, no task statistic changed"
  return Goal(goal, measured, "n/a (a rate)", "n/a", ", ".join(cited(p) for p in paths))


def learner_goal(path: str = "speed/h200/speed.json", batch: int = 8_192) -> Goal:
  rates = {u["mode"]: u["updates_per_s"] for u in read(path)["update"] if u["batch_size"] == batch}
  mode = max(("graph+tf32", "graph+bf16"), key=rates.get)
  gain = rates[mode] / rates["graph"]
  measured = f"x{gain:.2f} ({mode}): {'met' if gain >= 2 else 'not met'}"
  return Goal(f"learner >= 2x the graphed updates/s, batch {batch:,}", measured, "n/a (a rate)", "n/a", cited(path))


def depth_goal(path: str = "depth/h100/results.jsonl", worlds: int = 8_192, ratio: float = 0.5) -> Goal:
  """The env step with 32 x 32 depth every step at ``ratio`` or more of the state step's rate."""
  row = next(r for r in read(path) if r["num_worlds"] == worlds and r["loop"] == "depth"
             and r["resolution"] == "32x32" and r["render_every"] == 1)  # fmt: skip
  measured = f"{row['ratio'] * 100:.0f} % on an {row['machine']}: {'met' if row['ratio'] >= ratio else 'not met'}"
  goal = f"env step with 32 x 32 depth every step >= {ratio * 100:.0f} % of the state step's, {worlds:,} worlds"
  return Goal(goal, measured, "n/a (a rate)", "n/a", cited(path))


def react_goal(path: str = "eval/cpu/react/eval.json") -> Goal:
  hit = read(path)["results"]
  still, steady = hit["still"]["hit_rate"]["mean"], hit["steady"]["hit_rate"]["mean"]
  met = still >= 0.95 and steady >= 0.70
  measured = f"{still * 100:.1f} % and {steady * 100:.1f} %: {'met' if met else 'not met'}"
  goal = "DodgeBallReact-v0 hits >= 95 % of a motionless ant's balls, >= 70 % of a steady walk's"
  return Goal(goal, measured, "n/a (an evaluation)", "n/a", cited(path))


def react_k2_goal(robot: str, limit: float) -> Goal:
  """DodgeBallReact-v0: the learned feudal agent at most ``limit`` hit, and below the scripted
  dodger over the same low level; the planner's rate says what that low level allows."""
  runs = REACT_K2[robot]
  feudal, dodger, planner = (read(getattr(runs, name)[0])["results"][name]["hit_rate"]["mean"]
                             for name in ("feudal", "dodger", "planner"))  # fmt: skip
  met = feudal <= limit and feudal < dodger
  measured = (f"{feudal * 100:.1f} % against the dodger's {dodger * 100:.1f} % and the planner's {planner * 100:.1f} % "
              f"(one training seed): {'met' if met else 'not met'}")  # fmt: skip
  goal = f"DodgeBallReact-v0: the feudal {robot} is hit by at most {limit * 100:.0f} % and less than the dodger"
  return Goal(goal, measured, "n/a (an evaluation)", "n/a", cited(runs.feudal[0]))


def dodgeball_goal(robot: str, path: str, dodged: float = 0.99, flipped: float = 0.01) -> Goal:
  """DodgeBall-v0: the feudal agent dodges ``dodged`` or more of the counted flights in evaluation,
  with at most ``flipped`` of them shot at a flipped robot (the low level's falls)."""
  evaluation = read(path)
  result = evaluation["results"]["feudal"]
  hit, down = result["hit_rate"]["mean"], result["flipped"]["mean"]
  met = 1.0 - hit >= dodged and down <= flipped
  trained = len(evaluation["config"]["high"])
  measured = (f"{(1.0 - hit) * 100:.1f} % dodged, {down * 100:.1f} % shot at a flipped robot "
              f"({result['flights']:,} flights, {trained} trained): {'met' if met else 'not met'}")  # fmt: skip
  goal = f"DodgeBall-v0: the feudal {robot} dodges >= {dodged * 100:.0f} %, <= {flipped * 100:.0f} % shot flipped"
  return Goal(goal, measured, "n/a (an evaluation)", "n/a", cited(path))


def goals() -> list[Goal]:
  h200, h100 = "gpu-healthy/h200/summary.json", "gpu-healthy/h100/summary.json"
  return [
    time_goal(h200, "feudal_full", 0.9, 90),
    time_goal(h100, "feudal_partial", 0.9, 90),
    time_goal(h200, "feudal_full", 0.95, 300),
    time_goal(h100, "feudal_partial", 0.95, 300),
    physics_goal(),
    learner_goal(),
    react_goal(),
    react_k2_goal("ant", 0.25),
    react_k2_goal("Go1", 0.15),
    dodgeball_goal("ant", "gpu-healthy/h200/eval/eval.json"),
    dodgeball_goal("Go1", "training-go1/h100/eval-cpu/eval.json"),
    depth_goal(),
  ]


# ---- the page ----------------------------------------------------------------------------------

INTRO = """# Headline numbers

Written by `python -m wdodge.experiments.headline` from the committed files under `results/`;
`tests/test_headline.py` fails where this page and those files disagree, so edit the script, not
the page. Intervals: 95 % Student-t over seeds (`summary.json`), 95 % bootstrap over episodes
(`eval.json`), none for a benchmark's single run. Balls dodged are each seed's episode-weighted
mean over its last 10 epochs. "commit" is the git commit the launch recorded. Runs on different
cards are different rows, never pooled. Method and discussion: [results](results.md),
[reproduction](reproduction.md)."""

GOALS_INTRO = """## Goals

A time goal is the median over seeds of the first 10-epoch window at the rate, counted three
ways: the training epochs' own wall time; plus each launch's start-up, kernel compile and
checkpoint writes (its wall time less its epochs'); plus the low level's pretraining."""


def table(items: Sequence, header: Sequence[str]) -> list[str]:
  lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
  lines += ["| " + " | ".join(dataclasses.astuple(item)) + " |" for item in items]
  return lines


def page() -> str:
  rows = table(quantities(), ("quantity", "value", "interval", "seeds", "card", "commit", "file"))
  goal_header = ("goal", "training epochs only", "+ start-up and compile", "+ pretraining", "file")
  return "\n".join([INTRO, "", *rows, "", GOALS_INTRO, "", *table(goals(), goal_header), ""])


@dataclasses.dataclass(frozen=True)
class HeadlineConfig:
  check: bool = False
  """Only compare docs/headline.md with the raw files; exit 1 where they disagree."""


def main(args: Sequence[str] | None = None) -> int:
  config = tyro.cli(HeadlineConfig, args=args)
  text = page()
  if config.check:
    same = PAGE.exists() and PAGE.read_text() == text
    print(f"{PAGE} {'agrees with' if same else 'disagrees with'} results/", file=sys.stderr)
    return 0 if same else 1
  PAGE.write_text(text)
  print(text)
  return 0


if __name__ == "__main__":
  sys.exit(main())
