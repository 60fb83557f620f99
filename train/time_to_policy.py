"""Evaluations of the live high level during its training, and the wall time to each dodge
threshold: what wdodge.train.pipeline logs (evals.jsonl) and writes (time_to_policy.json).

Each evaluation copies the high level's actor as it is after the epoch, walks it over the
frozen low level on an env of its own (never the training's), with mean actions of both and
under a forked torch RNG: the training's worlds, episodes and random streams go on as if it
had not run (tests/test_pipeline.py compares a run with evaluations to one without).
"""

import dataclasses
import json
from pathlib import Path

import torch

import wdodge
from wdodge import eval as ev
from wdodge.checks import SEEDS_ACCEPTED, are_seeds, check, check_counts, is_int
from wdodge.envs import task_label
from wdodge.feudal import FeudalPolicy, FrozenLowLevel, implied_subgoal
from wdodge.jsonfile import strict, write_json
from wdodge.machine import card_name, git_commit
from wdodge.sac.learner import Learner
from wdodge.sac.policy import FrozenPolicy
from wdodge.train.launches import LEDGER, Ledger, over_launches

EVALS = "evals.jsonl"
RESULT = "time_to_policy.json"


@dataclasses.dataclass(frozen=True)
class EvalSchedule:
  """The evaluations during the high level's training."""

  every: int = 1
  """Evaluate after every this many epochs of the high level (and never in between)."""
  num_worlds: int = 256
  """Worlds of the evaluation's env: one episode of each per seed."""
  seeds: tuple[int, ...] = (1_000_003,)
  """Env seeds of the evaluation's episodes: unseen in training (the training's seed is refused)."""
  episode_steps: int | None = None
  """Steps per evaluation episode (at most the task's episode less its last step); None: all of them."""
  bootstrap: int = 1000
  """Bootstrap resamples of the hit rate's 95 % interval."""

  def __post_init__(self):
    check_counts(self, "every", "num_worlds", "bootstrap")
    check(isinstance(self.seeds, (tuple, list)) and are_seeds(self.seeds) and len(self.seeds) > 0, "evaluation.seeds",
          f"at least one env seed, {SEEDS_ACCEPTED}", self.seeds)  # fmt: skip
    steps = self.episode_steps
    check(steps is None or (is_int(steps) and steps >= 1), "evaluation.episode_steps", "an int >= 1 or None", steps)


class Evaluator:
  """trainer.AfterEpoch for train_high: every schedule.every epochs, evaluates the high level on
  unseen seeds, appends the row to <directory>/evals.jsonl, says which thresholds it reached
  and rewrites time_to_policy.json; returns True (end the training) once the last threshold is
  reached, where stop_at_last. Every epoch, evaluated or not, is a heartbeat of the ledger."""

  def __init__(self, directory: Path, high, schedule: EvalSchedule, thresholds, stop_at_last: bool, ledger: Ledger,
               context: dict, log):  # fmt: skip
    """high: train_high's Config; ledger: this launch's, whose clock() (seconds since the process
    started) times the evaluations; context: what time_to_policy.json names besides the
    thresholds (preset, low level...); log: a line printer."""
    self.directory, self.high, self.schedule, self.thresholds = directory, high, schedule, tuple(thresholds)
    self.stop_at_last, self.context, self.log = stop_at_last, context, log
    self.ledger, self.clock = ledger, ledger.clock
    self.env, self.low = None, None
    self.launch = {"started": ledger.started}
    self.reached = {t["dodged"] for t in thresholds_reached(read_evals(directory), self.thresholds) if t["reached"]}

  def __call__(self, learner: Learner, row: dict[str, float]) -> bool:
    epoch = int(row["epoch"]) + 1
    self.ledger.beat()
    if epoch % self.schedule.every:
      return False
    seconds = self.clock()
    devices = [torch.device(learner.agent.device)] if torch.device(learner.agent.device).type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
      stats = self.evaluate(learner)
    dodged = {"mean": 1.0 - stats["mean"], "lo": 1.0 - stats["hi"], "hi": 1.0 - stats["lo"], "flights": stats["n"]}
    record = {"epoch": epoch, "env_samples": int(row["env_samples"]), "updates": int(row["updates"]),
              "seconds": seconds, "eval_seconds": self.clock() - seconds, "dodged": dodged, "hit_rate": stats,
              **self.launch}  # fmt: skip
    with open(self.directory / EVALS, "a", encoding="utf-8") as f:
      f.write(json.dumps(strict(record), allow_nan=False) + "\n")  # no flight counted: null, not NaN
    interval = f"[{dodged['lo']:.3f}, {dodged['hi']:.3f}]"
    self.log(f"eval epoch {epoch}: dodged {dodged['mean']:.3f} {interval} of {dodged['flights']:,} flights at "
             f"{seconds:.1f} s ({record['eval_seconds']:.1f} s to evaluate)")  # fmt: skip
    for threshold in self.thresholds:
      if threshold not in self.reached and reaches(dodged["mean"], threshold):
        self.reached.add(threshold)
        self.log(f"dodged {threshold:.0%} at {seconds:.1f} s from the process's start (epoch {epoch}, "
                 f"{record['env_samples']:,} env samples of the high level)")  # fmt: skip
    self.ledger.beat()
    self.write()
    return self.stop_at_last and self.thresholds[-1] in self.reached

  def evaluate(self, learner: Learner) -> dict:
    """The hit rate (eval.bootstrap's mean, lo, hi, n) of the high level as it is now."""
    device = str(learner.agent.device)
    if self.env is None:  # built once, at the first evaluation: its own worlds and graph
      self.env = wdodge.make("DodgeBall-v0", self.schedule.num_worlds, device, self.schedule.seeds[0],
                             config=self.high.env)  # fmt: skip
      self.low = FrozenLowLevel.from_checkpoint(self.high.feudal.low_checkpoint, device, state_size=self.env.state_size)
    config = self.eval_config(device)
    high = FrozenPolicy.from_state(learner.agent.policy_state_dict(), device)
    form = self.high.feudal.subgoal or implied_subgoal(2, self.low)
    steps = config.episode_steps or self.env.max_episode_steps - 1
    episodes = []
    for seed in config.seeds:
      frames = ev.rollout(self.env, FeudalPolicy(high, self.low, self.high.feudal.k, form), steps, seed)
      episodes += ev.flights(frames, config)
    return ev.summarise([episodes], config.bootstrap)["hit_rate"]

  def eval_config(self, device: str) -> ev.EvalConfig:
    """The evaluation as wdodge.eval states it (its flights' rules: arrival_margin)."""
    s = self.schedule
    return ev.EvalConfig(controllers=("still",), robot=self.high.env.robot, k=self.high.feudal.k, device=device,
                         num_worlds=s.num_worlds, seeds=tuple(s.seeds), episode_steps=s.episode_steps,
                         reaction=False, bootstrap=s.bootstrap)  # fmt: skip

  def write(self, **more) -> dict:
    """time_to_policy.json from every evaluation logged so far (this launch's and earlier ones')."""
    launches = self.ledger.launches()
    thresholds = thresholds_reached(read_evals(self.directory), self.thresholds)
    result = {
      "thresholds": [{**t, **over_launches(t["started"], t["seconds"], launches)} for t in thresholds],
      "clock": "seconds: from the start of the launch that evaluated (its process's start time); total_seconds: "
      f"those plus the wall time of every launch before it ({LEDGER}: from its start to its end or last heartbeat); "
      "launches: how many launches total_seconds spans, that one included",
      "launches": len(launches),
      "total_over_launches_s": sum(launch["seconds"] for launch in launches),
      "eval_seeds": list(self.schedule.seeds),
      "eval": {
        **dataclasses.asdict(self.schedule),
        "task": task_label(self.high.env, "DodgeBall-v0"),
        "policy": "mean actions of both levels",
      },
      "card": card_name(self.high.device),
      "commit": git_commit(),
      **self.launch,
      **self.context,
      **more,
    }
    write_json(result, self.directory / RESULT)
    return result


def read_evals(directory: Path) -> list[dict]:
  """The rows of <directory>/evals.jsonl, in order; a line cut short by a kill is dropped."""
  path = directory / EVALS
  if not path.is_file():
    return []
  rows = []
  for line in path.read_text(encoding="utf-8").splitlines():
    try:
      rows.append(json.loads(line))
    except json.JSONDecodeError:
      continue
  return rows


def thresholds_reached(evals: list[dict], thresholds) -> list[dict]:
  """Per threshold, the first evaluation whose mean dodged rate reaches it: its seconds (from
  its launch's start), epoch, env samples, dodged rate (eval) and hit rate, each with its 95 %
  interval; reached False (the rest None) where none did."""
  out = []
  for threshold in thresholds:
    first = next((e for e in evals if reaches(e["dodged"]["mean"], threshold)), None)
    entry = {"dodged": threshold, "reached": first is not None}
    keys = ("seconds", "epoch", "env_samples", "updates", "started")
    entry.update({key: None if first is None else first[key] for key in keys})
    entry["eval"] = None if first is None else first["dodged"]
    entry["hit_rate"] = None if first is None else first["hit_rate"]
    out.append(entry)
  return out


def reaches(dodged: float | None, threshold: float) -> bool:
  """Whether a mean dodged rate reaches threshold; None or NaN (no flight counted) never does."""
  return dodged is not None and dodged >= threshold


def check_thresholds(thresholds) -> None:
  ok = isinstance(thresholds, (tuple, list)) and len(thresholds) > 0
  ok = ok and all(isinstance(t, (int, float)) and 0.0 < t <= 1.0 for t in thresholds)
  check(ok and list(thresholds) == sorted(thresholds), "thresholds",
        "dodged rates in (0, 1], at least one, in increasing order", thresholds)  # fmt: skip
