"""Env step throughput of each path a learner can take into wdodge, side by side in one run.

    python bench/bench_learners.py --num-worlds 64 --out results/learners/cpu/results.jsonl

Paths: the native env (zero-copy), the native env plus the clones that every other path
pays, the Gymnasium VectorEnv, the single-world Gymnasium Env, and the adapters of rsl_rl,
Stable-Baselines3, skrl and TorchRL (``pip install -e '.[learners]'``). Each path steps its
own env with fixed random actions; paths are timed in interleaved rounds, median reported,
as env steps/s (worlds x steps per second).
"""

import dataclasses
import json
import os
import pathlib
import statistics
import time

import torch
import tyro
import warp as wp

import wdodge
from wdodge.gym import SingleWorldEnv, VectorEnv
from wdodge.machine import card_name, git_commit


@dataclasses.dataclass(frozen=True)
class BenchConfig:
  task: str = "DodgeBall-v0"
  """Task to measure."""
  num_worlds: int = 64
  """Worlds stepped together (the single-world path steps one)."""
  seconds: float = 1.0
  """Wall time of each path's loop per round."""
  rounds: int = 10
  """Interleaved timing rounds; the median rate is reported, and the median over rounds of
  each path's rate over the native one of the same round (robust to a shared, drifting CPU)."""
  out: pathlib.Path | None = None
  """Append the results as JSON lines to this file."""


def native_paths(c: BenchConfig, actions: torch.Tensor) -> dict:
  env = wdodge.make(c.task, num_worlds=c.num_worlds)
  env.reset()
  clone_env = wdodge.make(c.task, num_worlds=c.num_worlds)
  clone_env.reset()

  def cloned(action):
    obs, reward, terminated, truncated, info = clone_env.step(action)
    return obs.clone(), reward.clone(), terminated.clone(), truncated.clone(), {k: v.clone() for k, v in info.items()}

  vector = VectorEnv(c.task, num_envs=c.num_worlds)
  vector.reset()
  single = SingleWorldEnv(c.task)
  single.reset()
  single_action = actions[0, 0].numpy()

  def single_step(_):
    *_, terminated, truncated, _ = single.step(single_action)
    if terminated or truncated:
      single.reset()

  return {
    "native (zero-copy)": (env.step, c.num_worlds),
    "native + clones": (cloned, c.num_worlds),
    "gymnasium VectorEnv": (vector.step, c.num_worlds),
    "gymnasium single-world Env": (single_step, 1),
  }


def adapter_paths(c: BenchConfig) -> dict:
  from wdodge.learners.rsl_rl import RslRlVecEnv  # noqa: PLC0415  (the learners extra)
  from wdodge.learners.sb3 import SB3VecEnv  # noqa: PLC0415
  from wdodge.learners.skrl import SkrlEnv  # noqa: PLC0415
  from wdodge.learners.torchrl import make_env  # noqa: PLC0415

  sb3 = SB3VecEnv(c.task, num_envs=c.num_worlds)
  sb3.reset()
  skrl = SkrlEnv(c.task, num_envs=c.num_worlds)
  skrl.reset()
  torchrl = make_env(c.task, num_envs=c.num_worlds)
  state = {"td": torchrl.reset()}

  def torchrl_step(action):
    # What TorchRL's collectors call each step: step, then reset the worlds that ended.
    _, state["td"] = torchrl.step_and_maybe_reset(state["td"].set("action", action))

  return {
    "rsl_rl RslRlVecEnv": (RslRlVecEnv(c.task, num_envs=c.num_worlds).step, c.num_worlds),
    "Stable-Baselines3 SB3VecEnv": (lambda action: sb3.step(action.numpy()), c.num_worlds),
    "skrl SkrlEnv": (skrl.step, c.num_worlds),
    "TorchRL make_env (WdodgeWrapper)": (torchrl_step, c.num_worlds),
  }


def steps_per_s(step, actions: torch.Tensor, seconds: float) -> float:
  """Calls of ``step`` per second over a loop of about ``seconds``, cycling ``actions``."""
  step(actions[0])
  start = time.perf_counter()
  calls = 0
  while time.perf_counter() - start < seconds:
    step(actions[calls % len(actions)])
    calls += 1
  return calls / (time.perf_counter() - start)


def main(c: BenchConfig):
  wp.config.log_level = wp.LOG_WARNING
  generator = torch.Generator().manual_seed(0)
  actions = torch.rand(32, c.num_worlds, 8, generator=generator) * 2 - 1
  paths = {**native_paths(c, actions), **adapter_paths(c)}
  rates = {name: [] for name in paths}
  for _ in range(c.rounds):
    for name, (step, worlds) in paths.items():
      rates[name].append(steps_per_s(step, actions, c.seconds) * worlds)
  native = rates["native (zero-copy)"]
  cpu, versions, commit = card_name("cpu"), library_versions(), git_commit()
  print(f"{c.task}, {c.num_worlds} worlds, {cpu}, torch {torch.__version__}")
  print("| path | env steps/s | vs native |\n| --- | ---: | ---: |")
  rows = []
  for name, values in rates.items():
    rate, ratio = statistics.median(values), statistics.median(v / n for v, n in zip(values, native))
    print(f"| {name} | {rate:,.0f} | {ratio:.2f} |")
    worlds = paths[name][1]
    rows.append({"task": c.task, "num_worlds": worlds, "path": name, "env_steps_per_s": rate, "vs_native": ratio,
                 "rounds": values, "cpu": cpu, "cores": os.cpu_count(), "versions": versions,
                 "commit": commit})  # fmt: skip
  if c.out is not None:
    with c.out.open("a") as f:
      for row in rows:
        f.write(json.dumps(row) + "\n")


def library_versions() -> dict[str, str]:
  from importlib.metadata import version  # noqa: PLC0415

  names = ("torch", "warp-lang", "mujoco-warp", "gymnasium", "rsl-rl-lib", "stable-baselines3", "skrl", "torchrl")
  return {name: version(name) for name in names}


if __name__ == "__main__":
  main(tyro.cli(BenchConfig))
