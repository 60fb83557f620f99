"""From nothing to a dodging agent in one command: pretrain the low level, train the high level
over it, evaluating it on unseen env seeds as it trains, and report the wall time to each dodge
threshold: from the process's start, and summed over the launches of a run resumed after a kill.

  python -m wdodge.train.pipeline gpu --seed 1                   # Direction-v0 walker, then DodgeBall-v0
  python -m wdodge.train.pipeline gpu --low-minutes 4 --high-minutes 2
  python -m wdodge.train.pipeline agile                          # Velocity-v0 walker, velocity subgoals
  python -m wdodge.train.pipeline go1-react                      # the Go1, its high level on DodgeBallReact-v0
  python -m wdodge.train.pipeline cpu --dir /tmp/tiny            # a tiny run on the CPU (a minute)
The run directory holds low/ (a pretrain_low run), high/ (a train_high run over low/policy.pt),
evals.jsonl (one row per evaluation), launches.json (each launch's start and wall time, to its
end or last epoch) and time_to_policy.json. Run the same command again after a kill: a finished
stage is skipped, an unfinished one resumes from its checkpoint (--run.resume).
"""

import time

from wdodge.machine import process_age

START = time.perf_counter() - process_age()  # the process's start, interpreter and imports included

import dataclasses  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402

import tyro  # noqa: E402
from tqdm import tqdm  # noqa: E402

import wdodge  # noqa: E402
from wdodge.checks import check, check_bools, is_finite, is_int  # noqa: E402
from wdodge.feudal import FeudalConfig  # noqa: E402
from wdodge.sac import SACConfig, rundir, trainer  # noqa: E402
from wdodge.train import pretrain_low, train_high  # noqa: E402
from wdodge.train.launches import Ledger  # noqa: E402
from wdodge.train.time_to_policy import RESULT, EvalSchedule, Evaluator, check_thresholds  # noqa: E402

FINISHED = ("completed", "out of time")  # a stage whose summary.json ends so is done: skipped on a rerun


def clock() -> float:
  """Seconds since the process started."""
  return time.perf_counter() - START


@dataclasses.dataclass(frozen=True)
class Config:
  """Low-level pretraining, then the high level over it, with evaluations as it trains."""

  low: pretrain_low.Config = pretrain_low.Config()
  """The low level's run (pretrain_low); its seed, run.dir, run.resume and run.overwrite are the pipeline's."""
  high: train_high.Config = train_high.Config()
  """The high level's run (train_high); its seed, run.dir, run.resume, run.overwrite and
  feudal.low_checkpoint (low/policy.pt) are the pipeline's."""
  name: str = "custom"
  """The preset's name, as time_to_policy.json records it."""
  seed: int = 0
  """Seed of both runs."""
  dir: str | None = None
  """Run directory (low/, high/, evals.jsonl, time_to_policy.json); None: runs/pipeline-<name>-seed<seed>."""
  low_minutes: float | None = None
  """Wall-time budget (minutes) of the low level's epochs; None: low.run.max_minutes."""
  high_minutes: float | None = None
  """Wall-time budget (minutes) of the high level's epochs, evaluations included; None: high.run.max_minutes."""
  thresholds: tuple[float, ...] = (0.9, 0.95, 0.99)
  """Dodged rates (of counted flights, in evaluation) whose times are reported, increasing, in (0, 1]."""
  stop_at_last: bool = True
  """End the high level's training (with a checkpoint) once the last threshold is reached."""
  evaluation: EvalSchedule = EvalSchedule()
  """The evaluations during the high level's training."""

  def __post_init__(self):
    for name in ("low_minutes", "high_minutes"):
      minutes = getattr(self, name)
      check(minutes is None or (is_finite(minutes) and minutes > 0), name, "a number > 0 (minutes) or None", minutes)
    check_thresholds(self.thresholds)
    check_bools(self, "stop_at_last")
    check(is_int(self.seed) and self.seed >= 0, "seed", "an int >= 0", self.seed)
    check(self.seed not in self.evaluation.seeds, "evaluation.seeds", f"seeds other than the training's ({self.seed})",
          self.evaluation.seeds)  # fmt: skip

  @property
  def directory(self) -> Path:
    return Path(self.dir) if self.dir is not None else Path("runs") / f"pipeline-{self.name}-seed{self.seed}"


# ---- presets -------------------------------------------------------------------------------

_TINY_SAC = SACConfig(learning_starts=60, batch_size=32, hidden_sizes=(32, 32), buffer_size=10_000)
_TINY_RUN = trainer.RunConfig(epochs=2, samples_per_epoch=120, checkpoint_every=1, progress=False)
# One ball a 50-step episode, shot from 2 m: its flight (20 steps, 25 with the margin) counts; aimed
# within 1 m of the torso, some miss.
_TINY_BALLS = wdodge.DodgeBallConfig(max_episode_steps=50, respawn_period=50, spawn_distance=2.0, aim_noise=1.0)
_GPU_LOW, _GPU_HIGH = pretrain_low.PRESETS["gpu"][1], train_high.PRESETS["gpu"][1]
# 1,024 worlds of one 1,000-step episode (about 10,000 flights) every 2nd epoch of 7 s.
_GPU_EVAL = EvalSchedule(every=2, num_worlds=1024)
_REACT_HIGH = train_high.PRESETS["react"][1]
# The Go1 on DodgeBallReact-v0 at k = 2 (results/react-k2-long/h100: 8.3 % hit after 31 epochs of
# 29 s, with one-step returns, as run there): its direction walker, then train_high react.
_GO1_REACT = Config(
  low=dataclasses.replace(_GPU_LOW, env=dataclasses.replace(_GPU_LOW.env, robot="go1")),
  high=dataclasses.replace(_REACT_HIGH, env=dataclasses.replace(_REACT_HIGH.env, robot="go1"),
                           sac=dataclasses.replace(_REACT_HIGH.sac, n_step=1)),
  name="go1-react", low_minutes=5.0, high_minutes=15.0, thresholds=(0.8, 0.85, 0.9),
  evaluation=EvalSchedule(every=2, num_worlds=256),
)  # fmt: skip

PRESETS = {
  "gpu": (
    "pretrain_low gpu for 5.5 minutes, then train_high gpu for 2, evaluated every 2nd epoch on 1,024 worlds of an "
    "unseen seed.",
    Config(low=_GPU_LOW, high=_GPU_HIGH, name="gpu", low_minutes=5.5, high_minutes=2.0, evaluation=_GPU_EVAL),
  ),
  "agile": (
    "pretrain_low agile (Velocity-v0) for 5.5 minutes, then train_high gpu with velocity subgoals for 2.",
    Config(low=pretrain_low.PRESETS["agile"][1], name="agile", low_minutes=5.5, high_minutes=2.0,
           high=dataclasses.replace(_GPU_HIGH, feudal=FeudalConfig(subgoal="velocity")), evaluation=_GPU_EVAL),
  ),
  "go1-react": (
    "The Go1 on DodgeBallReact-v0: pretrain_low gpu for 5 minutes, then train_high gpu on the React preset at k = 2 "
    "for 15, evaluated every 2nd epoch on 256 worlds of an unseen seed; thresholds 80, 85 and 90 % dodged.",
    _GO1_REACT,
  ),
  "cpu": (
    "A tiny run on the CPU: 4 worlds, 2 epochs each level (of 120 and 200 env samples), small networks (a test's "
    "minute).",
    Config(
      low=pretrain_low.Config(num_worlds=4, env=wdodge.DirectionConfig(max_episode_steps=30), sac=_TINY_SAC,
                              run=_TINY_RUN),
      high=train_high.Config(num_worlds=4, env=_TINY_BALLS, feudal=FeudalConfig(k=4), sac=_TINY_SAC,
                             run=dataclasses.replace(_TINY_RUN, samples_per_epoch=200)),
      name="cpu", evaluation=EvalSchedule(num_worlds=8, seeds=(1_000_003, 1_000_004), bootstrap=200),
    ),
  ),
}  # fmt: skip


# ---- the stages ----------------------------------------------------------------------------


def stage(script_config, directory: Path, minutes: float | None, seed: int, **fields):
  """A sub-run's config: resumed in directory (a fresh run where it holds none) under the pipeline's seed."""
  run = dataclasses.replace(script_config.run, dir=str(directory), resume=True, overwrite=False,
                            max_minutes=script_config.run.max_minutes if minutes is None else minutes)  # fmt: skip
  return dataclasses.replace(script_config, seed=seed, run=run, **fields)


def finished(directory: Path) -> str | None:
  """How a sub-run in directory ended where it is done (its policy written, its summary ending
  so), else None: it has yet to start or to resume."""
  try:
    ended = json.loads((directory / "summary.json").read_text())["ended"]
  except (OSError, ValueError, KeyError):
    return None
  return ended if ended in FINISHED and (directory / rundir.POLICY).is_file() else None


def say(line: str) -> None:
  tqdm.write(f"[pipeline {clock():7.1f} s] {line}", file=sys.stdout)


def run(config: Config) -> dict:
  """Runs (or resumes) both stages and returns time_to_policy.json's content."""
  directory = config.directory
  directory.mkdir(parents=True, exist_ok=True)
  low = stage(config.low, directory / "low", config.low_minutes, config.seed)
  feudal = dataclasses.replace(config.high.feudal, low_checkpoint=str(directory / "low" / rundir.POLICY))
  high = stage(config.high, directory / "high", config.high_minutes, config.seed, feudal=feudal)
  context = {"preset": config.name, "seed": config.seed}
  ledger = Ledger(directory, clock)
  evaluator = Evaluator(directory, high, config.evaluation, config.thresholds, config.stop_at_last, ledger, context,
                        say)  # fmt: skip
  stages = {}
  heartbeat = lambda learner, row: ledger.beat()  # noqa: E731  (the evaluator beats the high level's epochs)
  trainers = {"low": (low, lambda c: pretrain_low.run(c, heartbeat)),
              "high": (high, lambda c: train_high.run(c, evaluator))}  # fmt: skip
  for name, (script_config, train) in trainers.items():
    where = script_config.run.dir
    done = finished(Path(where))
    say(f"{name} level: {where} is done ({done}); skipped" if done else f"{name} level: training in {where}")
    if done is None:
      train(script_config)
    stages[name] = {"dir": where, "skipped": done is not None, "ended_s": clock()}
    ledger.beat()
  ledger.beat(ended=True)
  result = evaluator.write(stages=stages, total_s=ledger.entry["seconds"])
  for entry in result["thresholds"]:
    over = f"; {entry['total_seconds']:.1f} s over {entry['launches']} launches" if (entry["launches"] or 1) > 1 else ""
    when = f"{entry['seconds']:.1f} s (epoch {entry['epoch']}{over})" if entry["reached"] else "not reached"
    say(f"time to {entry['dodged']:.0%} dodged: {when}")
  say(f"wrote {directory / RESULT}")
  return result


def main(args: Sequence[str] | None = None) -> dict:
  return run(tyro.extras.overridable_config_cli(PRESETS, args=args))


if __name__ == "__main__":
  trainer.cli(main)
