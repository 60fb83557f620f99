"""Speed against what it changes: the physics options (wdodge.envs.physics), the learner's
arithmetic (bench_update.py modes) and the memory of the env and the replay buffer, in one
run on one card, written as one JSON and one markdown table.

    python bench/bench_speed.py --device cuda:0 --out runs/speed           # about 7 minutes on an H100
    python bench/bench_speed.py --device cpu --quick --out runs/speed-cpu  # every stage on tiny sizes

Physics, per option (OPTIONS), each beside the paper preset (today's default) kept alive:
  speed: bare physics steps/s (a graph of frame_skip x mujoco_warp.step on the env's model
    and data) and env steps/s (the env's graph, fixed random actions), at each world count,
    interleaved rounds with the default's, median kept;
  task: hits per episode of a motionless ant and of the low level walking one steady
    direction per world (wdodge/experiments/dodge_baselines.py), the low level's speed along its goal on
    Direction-v0 (wdodge/experiments/low_paths.py), NaN resets over a full episode of random actions;
    each with a 95 % interval over worlds (Wilson's for the NaN share).
Update: updates/s of bench_update.py modes at each batch size.
Memory: bytes of the env per world and of a replay transition, from the arrays allocated
  (Warp array capacities, torch storage), the largest world count and buffer that fit a card.
"""

import dataclasses
import datetime
import gc
import json
import math
import pathlib
import statistics
import time

import mujoco
import mujoco_warp as mjw
import torch
import tyro
import warp as wp
from bench_env import _capture, _timed
from bench_update import measure as measure_update

import wdodge
from wdodge.envs.physics import PhysicsConfig
from wdodge.experiments.dodge_baselines import SO_SIZE, episode_hits, random_goals
from wdodge.feudal import GOAL_SIZE, FrozenLowLevel
from wdodge.machine import card_name, git_commit
from wdodge.sac import ReplayBuffer

FEET = ("torso_geom", "left_ankle_geom", "right_ankle_geom", "third_ankle_geom", "fourth_ankle_geom")
# Each option: the make() fields it changes from the default ("paper", today's), most telling first.
OPTIONS = {
  "paper": {},
  "fast": {"physics": PhysicsConfig("fast")},
  "iter4_ls8": {"physics": PhysicsConfig(iterations=4, ls_iterations=8)},
  "margin0": {"physics": PhysicsConfig(margin=0.0)},
  "feet_on_floor": {"physics": PhysicsConfig(floor_geoms=FEET)},
  "iter1_ls4": {"physics": PhysicsConfig(iterations=1, ls_iterations=4)},
  "tol1e-4": {"physics": PhysicsConfig(tolerance=1e-4)},
  "ls10": {"physics": PhysicsConfig(ls_iterations=10)},
  "sap_tile": {"physics": PhysicsConfig(broadphase="sap_tile")},
  "cg": {"physics": PhysicsConfig(solver="cg")},
  "elliptic": {"cone": "elliptic"},
}
UPDATE_MODES = ("graph", "graph+tf32", "graph+bf16", "graph+fused", "graph+fused+tf32", "graph+fused+bf16",
                "compile+graph+fused+tf32")  # fmt: skip
CPU_UPDATE_MODES = ("eager", "fused", "bf16", "fused+bf16")


@dataclasses.dataclass(frozen=True)
class SpeedConfig:
  out: pathlib.Path
  """Directory for speed.json and speed.md."""
  device: str = "cuda:0"
  """Warp/torch device."""
  num_worlds: tuple[int, ...] = (8192, 32768)
  """World counts of the speed measurements; the task statistics run on the first."""
  options: tuple[str, ...] = tuple(OPTIONS)
  """Physics options to measure (OPTIONS), in this order; "paper" is always measured."""
  seconds: float = 1.2
  """Wall time of each speed loop, over all rounds."""
  rounds: int = 3
  """Interleaved timing rounds (option, default) per loop; the median is kept."""
  low: pathlib.Path = pathlib.Path("results/training/h200/low_policy.pt")
  """The low level (policy.pt of pretrain_low) for the walking statistics."""
  seed: int = 11
  """Env seed of the statistics (another than the training runs' 0)."""
  update_batches: tuple[int, ...] = (8192, 32768)
  """Batch sizes of the update benchmark."""
  update_modes: tuple[str, ...] | None = None
  """bench_update.py modes; None: UPDATE_MODES on CUDA, CPU_UPDATE_MODES on the CPU."""
  card_gib: float = 80.0
  """Card memory (GiB) the scale table fits into."""
  budget_minutes: float = 6.0
  """Start no physics option past this wall time of the whole run (the rest are listed as
  skipped; an option takes about 30 s at 8,192 + 32,768 worlds on an H100), and run the
  torch.compile update modes (a cold inductor compile each) after the physics only within
  a minute more."""
  episode_steps: int | None = None
  """Shorter dodge-ball and direction episodes (a dry run); None: the tasks' own."""
  quick: bool = False
  """A dry run: 16 worlds, 200-step episodes, batch 256, short loops."""


def quick(config: SpeedConfig) -> SpeedConfig:
  """The --quick sizes: every stage runs, in minutes on two CPU cores."""
  return dataclasses.replace(config, num_worlds=(16,), seconds=0.3, rounds=2, update_batches=(256,), episode_steps=200)


# ---- physics speed ------------------------------------------------------------------


def _make(task: str, num_worlds: int, config: SpeedConfig, fields: dict, **extra):
  steps = {} if config.episode_steps is None else {"max_episode_steps": config.episode_steps}
  if task == "DodgeBall-v0" and config.episode_steps is not None:
    steps["respawn_period"] = min(100, max(60, config.episode_steps // 10))  # a ball flies 50 steps to the ant
  return wdodge.make(task, num_worlds=num_worlds, device=config.device, seed=config.seed, check_actions=False,
                     **steps, **fields, **extra)  # fmt: skip


def _loops(env) -> dict:
  """The two timed loops of one env: bare physics and the env step under fixed random actions."""
  device = wp.get_device(str(env.device))

  def bare():
    for _ in range(env.frame_skip):
      mjw.step(env.model, env.data)

  generator = torch.Generator().manual_seed(0)
  action = (torch.rand(env.num_worlds, env.action_size, generator=generator) * 2 - 1).to(env.device)
  env.reset()
  for _ in range(20):  # walking, contacts made
    env.step(action)
  return {"bare": _capture(bare, device), "env": lambda: env.step(action)}


def speed(option_env, default_env, config: SpeedConfig) -> dict:
  """Physics steps/s and env steps/s of an option's env and the default's, interleaved."""
  device = wp.get_device(config.device)
  n, skip = option_env.num_worlds, option_env.frame_skip
  loops = {"option": _loops(option_env), "default": _loops(default_env)}
  rates = {(who, kind): [] for who in loops for kind in ("bare", "env")}
  for _ in range(config.rounds):
    for (who, kind), values in rates.items():
      values.append(_timed(loops[who][kind], device, config.seconds / config.rounds / 4) * n)
  med = {key: statistics.median(values) for key, values in rates.items()}
  return {
    "num_worlds": n, "physics_steps_per_s": med["option", "bare"] * skip, "env_steps_per_s": med["option", "env"],
    "default_physics_steps_per_s": med["default", "bare"] * skip, "default_env_steps_per_s": med["default", "env"],
    "physics_speedup": med["option", "bare"] / med["default", "bare"],
    "env_speedup": med["option", "env"] / med["default", "env"],
  }  # fmt: skip


# ---- task statistics ----------------------------------------------------------------


def mean_interval(values: torch.Tensor) -> dict:
  """Mean and its 95 % normal interval over worlds."""
  values = values.double().cpu()
  half = 1.96 * values.std().item() / math.sqrt(len(values)) if len(values) > 1 else float("nan")
  mean = values.mean().item()
  return {"mean": mean, "lo": mean - half, "hi": mean + half}


def wilson(count: int, total: int) -> dict:
  """A share and its 95 % Wilson score interval (sound at a count of 0)."""
  z, p = 1.96, count / total
  centre = (p + z * z / (2 * total)) / (1 + z * z / total)
  half = z * math.sqrt(p * (1 - p) / total + z * z / (4 * total * total)) / (1 + z * z / total)
  return {"count": count, "worlds": total, "mean": p, "lo": max(0.0, centre - half), "hi": min(1.0, centre + half)}


def hits_per_world(env, act, seed: int) -> torch.Tensor:
  """Hits (N,) of one episode from the seeded start (the same start for every option)."""
  env.reset(seed=seed)
  episode_hits(env, act)
  return env.info["hits"].clone()


def dodge_statistics(env, low: FrozenLowLevel, config: SpeedConfig) -> dict:
  """Hits of a motionless ant and of a steady walk, NaN resets under random actions."""
  n, still = env.num_worlds, torch.zeros(env.num_worlds, env.action_size, device=env.device)
  goal = random_goals(n, env.device, None, config.seed)
  walk = lambda obs, step: low(obs[:, :SO_SIZE], goal(step))  # noqa: E731
  stats = {
    "hits_still": mean_interval(hits_per_world(env, lambda obs, step: still, config.seed)),
    "hits_steady_walk": mean_interval(hits_per_world(env, walk, config.seed)),
  }
  generator = torch.Generator(device=env.device).manual_seed(config.seed)
  env.reset(seed=config.seed)
  niter = wp.to_torch(env.data.solver_niter)  # (N,) solver iterations of each world's last physics step
  niter_sum, niter_max = torch.zeros_like(niter, dtype=torch.float64), torch.zeros_like(niter)
  for _ in range(env.max_episode_steps):  # the last step resets every world: the full episode
    env.step(torch.rand(n, env.action_size, generator=generator, device=env.device) * 2 - 1)
    niter_sum += niter
    torch.maximum(niter_max, niter, out=niter_max)
  faults = env.faults()
  stats["solver_iterations_random"] = {"mean": (niter_sum / env.max_episode_steps).mean().item(),
                                       "p99_of_world_max": niter_max.double().quantile(0.99).item(),
                                       "max": int(niter_max.max())}  # fmt: skip
  stats["nan_resets_random"] = wilson(faults["nan_physics"], n)
  stats["overflow_resets_random"] = faults["overflow"]
  return stats


def walking_speed(env, low: FrozenLowLevel, seed: int) -> dict:
  """The low level's torso speed along its goal (m/s) on Direction-v0, per world over one
  episode (wdodge/experiments/low_paths.py's measure)."""
  obs = env.reset(seed=seed)
  dt = env.frame_skip * env.mjm.opt.timestep
  along = torch.zeros(env.num_worlds, device=env.device, dtype=torch.float64)
  steps = env.max_episode_steps - 1  # the last step resets the worlds
  for _ in range(steps):
    goal, xy = obs[:, SO_SIZE:].clone(), env.state["qpos"][:, :2].clone()
    obs, *_ = env.step(low(obs[:, :SO_SIZE], goal))
    along += ((env.state["qpos"][:, :2] - xy) / dt * goal).sum(-1)
  return mean_interval(along / steps)


STATISTICS = ("hits_still", "hits_steady_walk", "walk_along_goal_m_s")


def beyond_interval(row: dict, default: dict) -> list[str]:
  """The statistics where the option differs from the default by more than the 95 %
  interval of the difference (half-widths added in quadrature), and a NaN share whose
  interval lies above the default's."""
  changed = []
  for name in STATISTICS:
    a, b = row[name], default[name]
    half = math.hypot(a["hi"] - a["mean"], b["hi"] - b["mean"])
    if abs(a["mean"] - b["mean"]) > half:
      changed.append(name)
  if row["nan_resets_random"]["lo"] > default["nan_resets_random"]["hi"]:
    changed.append("nan_resets_random")
  return changed


# ---- stages -------------------------------------------------------------------------


def physics_stage(config: SpeedConfig, log, rows: list[dict], skipped: list[str], save, start: float) -> None:
  """Appends one row per option to ``rows`` (and calls ``save``) as it goes, until the
  budget (from ``start``, the run's perf_counter) is spent."""
  low = FrozenLowLevel.from_checkpoint(config.low, config.device)
  defaults = {n: _make("DodgeBall-v0", n, config, {}) for n in config.num_worlds}
  names = ["paper", *[name for name in config.options if name != "paper"]]
  for name in names:
    if time.perf_counter() - start > 60.0 * config.budget_minutes:
      skipped.append(name)
      continue
    try:
      rows.append(measure_option(name, config, defaults, low, rows[0] if rows else None))
    except Exception as error:  # noqa: BLE001  (an option that fails is reported, the others still run)
      log(f"{name:>14}: failed: {type(error).__name__}: {error}")
      skipped.append(f"{name} (failed: {type(error).__name__})")
      continue
    log(_physics_line(rows[-1]))
    save()
    gc.collect()  # the option's envs (a 32,768-world one holds GiBs) go before the next is built


def measure_option(name: str, config: SpeedConfig, defaults: dict, low: FrozenLowLevel, default_row: dict | None):
  """One option's row: speed beside the default at each world count, then its task statistics."""
  t0, fields = time.perf_counter(), OPTIONS[name]
  envs = {n: defaults[n] if name == "paper" else _make("DodgeBall-v0", n, config, fields) for n in config.num_worlds}
  first = envs[config.num_worlds[0]]
  row = {"option": name, "fields": {k: _plain(v) for k, v in fields.items()}, "physics": first.physics,
         "nconmax": first.nconmax, "njmax": first.njmax}  # fmt: skip
  row["speed"] = [speed(envs[n], defaults[n], config) for n in envs]
  row.update(dodge_statistics(first, low, config))
  direction = _make("Direction-v0", config.num_worlds[0], config, fields, terminate_when_unhealthy=False)
  row["walk_along_goal_m_s"] = walking_speed(direction, low, config.seed)
  row["wall_s"] = time.perf_counter() - t0
  row["beyond_interval"] = beyond_interval(row, default_row or row)
  return row


def _plain(value):
  return dataclasses.asdict(value) if dataclasses.is_dataclass(value) else value


def _physics_line(row: dict) -> str:
  s = row["speed"][-1]
  return (f"{row['option']:>14}: x{s['physics_speedup']:.2f} physics at {s['num_worlds']} worlds, "
          f"still {row['hits_still']['mean']:.2f}, walk {row['hits_steady_walk']['mean']:.2f} hits, "
          f"along {row['walk_along_goal_m_s']['mean']:.2f} m/s, NaN {row['nan_resets_random']['count']} "
          f"({row['wall_s']:.0f} s)")  # fmt: skip


def update_modes(config: SpeedConfig) -> tuple[list[str], list[str]]:
  """The update modes without torch.compile, and those with it (run last: cold compiles)."""
  modes = config.update_modes or (UPDATE_MODES if config.device.startswith("cuda") else CPU_UPDATE_MODES)
  compiled = [mode for mode in modes if "compile" in mode.split("+")]
  return [mode for mode in modes if mode not in compiled], compiled


def update_stage(config: SpeedConfig, log, modes: list[str]) -> list[dict]:
  from bench_update import BenchConfig

  device = "cuda" if config.device.startswith("cuda") else "cpu"
  bench = BenchConfig(device=config.device if device == "cuda" else "cpu", seconds=1.5 if not config.quick else 0.3)
  rows = []
  for batch in config.update_batches:
    for mode in modes:
      if device == "cuda":
        torch.cuda.reset_peak_memory_stats()
      try:
        row = measure_update(mode, batch, bench)
      except Exception as error:  # noqa: BLE001  (one mode failing must not cost the run the others)
        log(f"update batch {batch:>6} {mode:>24}: failed: {type(error).__name__}: {error}")
        continue
      if device == "cuda":
        row["peak_gib"] = torch.cuda.max_memory_allocated() / 2**30
      rows.append(row)
      log(f"update batch {batch:>6} {mode:>24}: {row['updates_per_s']:8.1f} updates/s")
  return rows


def _warp_bytes(obj, seen: set) -> int:
  """Capacity of every Warp array reachable from obj (dataclasses, dicts, lists), each once."""
  if isinstance(obj, wp.array):
    if obj.ptr in seen or obj.ptr is None:
      return 0
    seen.add(obj.ptr)
    return obj.capacity
  if isinstance(obj, dict):
    return sum(_warp_bytes(v, seen) for v in obj.values())
  if isinstance(obj, (list, tuple)):
    return sum(_warp_bytes(v, seen) for v in obj)
  ours = hasattr(obj, "__dict__") and type(obj).__module__.startswith(("mujoco_warp", "wdodge"))
  if dataclasses.is_dataclass(obj) or ours:
    return sum(_warp_bytes(v, seen) for v in vars(obj).values())
  return 0


def env_bytes(task: str, num_worlds: int, device: str) -> int:
  env = wdodge.make(task, num_worlds=num_worlds, device=device, check_actions=False)
  return _warp_bytes(env, set())


def memory_stage(config: SpeedConfig, log) -> dict:
  """Bytes per world (the slope between two small builds on the run's device, which compiles
  no other kernels), per replay transition, and what fits a card."""
  table = {"card_gib": config.card_gib}
  for task in ("DodgeBall-v0", "Direction-v0"):
    small, large = env_bytes(task, 8, config.device), env_bytes(task, 16, config.device)
    per_world = (large - small) / 8
    table[task] = {"bytes_per_world": per_world, "fixed_bytes": small - 8 * per_world}
  sizes = {"high level (obs 33, goal 2)": (33, GOAL_SIZE), "low level (obs 29, action 8)": (29, 8),
           "end-to-end (obs 33, action 8)": (33, 8)}  # fmt: skip
  table["replay_bytes_per_transition"] = {}
  for name, (obs, act) in sizes.items():
    replay = ReplayBuffer(1000, obs, act, "cpu")
    total = sum(t.untyped_storage().nbytes() for t in replay.storage.values())
    table["replay_bytes_per_transition"][name] = total / 1001
  table["fits"] = _fits(table, config.card_gib)
  if config.device.startswith("cuda"):
    table["measured"] = rows = _measured_gpu(config, table)
    if len(rows) >= 2:  # the slope of the card's own growth, scratch of the captured graphs included
      (a, b) = rows[0], rows[-1]
      per_world = (b["measured_bytes"] - a["measured_bytes"]) / (b["num_worlds"] - a["num_worlds"])
      fixed = a["measured_bytes"] - a["num_worlds"] * per_world
      measured = {**table, "DodgeBall-v0": {"bytes_per_world": per_world, "fixed_bytes": fixed}}
      table["fits_measured"] = _fits(measured, config.card_gib)
  log(json.dumps({k: v for k, v in table.items() if not k.startswith("fits")}))
  return table


RESERVE_GIB = 2.0  # CUDA context, cuBLAS workspaces, the networks and a batch-32,768 update's activations


def _fits(table: dict, card_gib: float) -> dict:
  """The largest dodge-ball world count with no buffer and with the gpu preset's (4,194,304
  high-level transitions), and the largest buffer beside 4,096 to 131,072 worlds."""
  free = (card_gib - RESERVE_GIB) * 2**30
  env, per_transition = table["DodgeBall-v0"], table["replay_bytes_per_transition"]["high level (obs 33, goal 2)"]
  room = free - env["fixed_bytes"]
  buffers = {n: int((room - n * env["bytes_per_world"]) // per_transition) for n in (4096, 8192, 32768, 131072)}
  return {"max_worlds_no_buffer": int(room // env["bytes_per_world"]),
          "max_worlds_with_gpu_buffer": int((room - 4_194_304 * per_transition) // env["bytes_per_world"]),
          "max_buffer_at_worlds": buffers}  # fmt: skip


def _measured_gpu(config: SpeedConfig, table: dict) -> list[dict]:
  """Warp's memory pool growth of a dodge-ball env build at each world count, against the model."""
  device, rows = wp.get_device(config.device), []
  for n in config.num_worlds:
    gc.collect()  # the envs built before are gone from the pool
    wp.synchronize_device(device)
    before = wp.get_mempool_used_mem_current(device)
    env = _make("DodgeBall-v0", n, config, {})
    env.reset(seed=config.seed)
    env.step(torch.zeros(n, env.action_size, device=env.device))
    wp.synchronize_device(device)
    used = wp.get_mempool_used_mem_current(device) - before
    model = table["DodgeBall-v0"]["fixed_bytes"] + n * table["DodgeBall-v0"]["bytes_per_world"]
    rows.append({"num_worlds": n, "measured_bytes": used, "model_bytes": model, "ratio": used / model})
    del env
  return rows


def profile_stage(config: SpeedConfig, log) -> dict:
  """Where the time goes: the default physics step's kernels by GPU time (Warp's timing,
  eager, at the largest world count; CUDA only) and the eager update's top operators by
  device time (torch.profiler, at the first batch size)."""
  out = {}
  if config.device.startswith("cuda"):
    env = _make("DodgeBall-v0", config.num_worlds[-1], config, {})
    _loops(env)
    with wp.ScopedDevice(config.device):
      wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
      for _ in range(3):
        for _ in range(env.frame_skip):
          mjw.step(env.model, env.data)
      results = wp.timing_end()
    out["physics_kernels"] = _top(((r.name, r.elapsed) for r in results), 15)
    out["physics_kernels_worlds"] = env.num_worlds
    del env
  out["update_ops"] = _profile_update(config)
  log(json.dumps(out)[:2000])
  return out


def _top(named_ms, count: int) -> list[dict]:
  """The ``count`` names of most total time, with their share of the whole."""
  totals: dict[str, float] = {}
  for name, ms in named_ms:
    totals[name] = totals.get(name, 0.0) + ms
  whole = sum(totals.values()) or 1.0
  ranked = sorted(totals.items(), key=lambda item: -item[1])[:count]
  return [{"name": name, "ms": ms, "share": ms / whole} for name, ms in ranked]


def _profile_update(config: SpeedConfig) -> list[dict]:
  from bench_update import BenchConfig, build

  cuda = config.device.startswith("cuda")
  step = build("eager", config.update_batches[0], BenchConfig(device=config.device if cuda else "cpu"))
  for _ in range(3):
    step()
  activities = [torch.profiler.ProfilerActivity.CPU] + ([torch.profiler.ProfilerActivity.CUDA] if cuda else [])
  with torch.profiler.profile(activities=activities) as prof:
    for _ in range(5):
      step()
    if cuda:
      torch.cuda.synchronize()
  events = prof.key_averages()
  attr = "self_device_time_total" if cuda else "self_cpu_time_total"  # self time: kernels, each counted once
  return _top(((e.key, getattr(e, attr) / 1e3) for e in events if getattr(e, attr) > 0), 15)


# ---- output -------------------------------------------------------------------------


def meta(config: SpeedConfig) -> dict:
  cuda = config.device.startswith("cuda")
  return {
    "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    "device": card_name(config.device),
    "cuda_driver": wp.get_cuda_driver_version() if cuda else None, "torch_threads": torch.get_num_threads(),
    "torch": torch.__version__, "warp": wp.__version__, "mujoco": mujoco.__version__,
    "mujoco_warp": mjw.__version__, "cuda": torch.version.cuda, "commit": git_commit(), "config": _config_dict(config),
  }  # fmt: skip


def _config_dict(config: SpeedConfig) -> dict:
  return {k: str(v) if isinstance(v, pathlib.Path) else v for k, v in dataclasses.asdict(config).items()}


def _interval(stat: dict, digits: int = 2) -> str:
  return f"{stat['mean']:.{digits}f} [{stat['lo']:.{digits}f}, {stat['hi']:.{digits}f}]"


def markdown(result: dict) -> str:
  m = result["meta"]
  lines = [f"## {m['device']} ({m['date']}; torch {m['torch']}, Warp {m['warp']}, mujoco-warp {m['mujoco_warp']})", ""]
  if result.get("physics"):
    sizes = [s["num_worlds"] for s in result["physics"][0]["speed"]]
    head = [f"physics steps/s at {n:,} (x default)" for n in sizes]
    lines += [
      "| option | " + " | ".join(head) + " | hits, still | hits, steady walk | walk along goal (m/s) | "
      "NaN resets, random | solver iterations, mean / max | beyond interval |",  # fmt: skip
      "| --- | " + " | ".join("---:" for _ in head) + " | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for row in result["physics"]:
      cells = [f"{s['physics_steps_per_s'] / 1e6:.2f} M (x{s['physics_speedup']:.2f})" for s in row["speed"]]
      nan = row["nan_resets_random"]
      lines.append(f"| {row['option']} | " + " | ".join(cells) + f" | {_interval(row['hits_still'])} | "
                   f"{_interval(row['hits_steady_walk'])} | {_interval(row['walk_along_goal_m_s'])} | "
                   f"{nan['count']} of {nan['worlds']:,} (<= {nan['hi']:.1e}) | "
                   f"{row['solver_iterations_random']['mean']:.1f} / {row['solver_iterations_random']['max']} | "
                   f"{', '.join(row['beyond_interval']) or '-'} |")  # fmt: skip
    if result.get("skipped"):
      lines.append(f"\nNot measured (past the budget, or failed): {', '.join(result['skipped'])}.")
    lines.append("")
  if result.get("update"):
    lines += ["| batch | mode | updates/s | samples/s through the update |", "| ---: | --- | ---: | ---: |"]
    for row in result["update"]:
      rates = f"{row['updates_per_s']:,.0f} | {row['samples_per_s']:,.0f}"
      lines.append(f"| {row['batch_size']:,} | {row['mode']} | {rates} |")
    lines.append("")
  if result.get("memory"):
    lines += _memory_lines(result["memory"])
  if result.get("profile"):
    lines += ["", *_profile_lines(result["profile"])]
  return "\n".join(lines) + "\n"


def _memory_lines(mem: dict) -> list[str]:
  lines = ["| what | bytes |", "| --- | ---: |"]
  for task in ("DodgeBall-v0", "Direction-v0"):
    lines.append(f"| {task} env, per world | {mem[task]['bytes_per_world']:,.0f} |")
    lines.append(f"| {task} env, fixed | {mem[task]['fixed_bytes']:,.0f} |")
  for name, value in mem["replay_bytes_per_transition"].items():
    lines.append(f"| replay transition, {name} | {value:,.0f} |")
  for key, source in (("fits", "the allocations above"), ("fits_measured", "the card's measured growth")):
    if key in mem:
      lines += ["", _fits_line(mem[key], mem["card_gib"], source)]
  for row in mem.get("measured", []):
    gib = row["measured_bytes"] / 2**30
    lines.append(f"Measured on the card at {row['num_worlds']:,} worlds: {gib:.2f} GiB of Warp memory, "
                 f"{row['ratio']:.2f} x the allocations' {row['model_bytes'] / 2**30:.2f} GiB.")  # fmt: skip
  return lines


def _profile_lines(profile: dict) -> list[str]:
  lines = []
  worlds = profile.get("physics_kernels_worlds", 0)
  titles = {"physics_kernels": f"physics kernels (eager, {worlds:,} worlds)", "update_ops": "eager update"}
  for key, title in titles.items():
    if profile.get(key):
      lines += [f"| {title} | ms | share |", "| --- | ---: | ---: |"]
      lines += [f"| `{row['name'][:70]}` | {row['ms']:.2f} | {row['share']:.0%} |" for row in profile[key]]
      lines.append("")
  return lines


def _fits_line(fits: dict, card_gib: float, source: str) -> str:
  buffers = ", ".join(f"{n:,} worlds: {b / 1e6:.0f} M" for n, b in fits["max_buffer_at_worlds"].items())
  return (f"From {source}, on a {card_gib:.0f} GiB card ({RESERVE_GIB:.0f} GiB kept for the context and the learner): "
          f"{fits['max_worlds_no_buffer']:,} dodge-ball worlds with no buffer, {fits['max_worlds_with_gpu_buffer']:,} "
          f"beside the gpu preset's 4,194,304-transition buffer; the largest buffer beside {buffers}.")  # fmt: skip


def main(config: SpeedConfig) -> None:
  if config.quick:
    config = quick(config)
  unknown = sorted(set(config.options) - set(OPTIONS))
  if unknown:
    raise ValueError(f"options must be among {sorted(OPTIONS)}, got {unknown}")
  wp.config.log_level = wp.LOG_WARNING
  config.out.mkdir(parents=True, exist_ok=True)
  result = {"meta": meta(config)}
  start = time.perf_counter()

  def log(line: str) -> None:
    print(f"[{time.perf_counter() - start:6.0f} s] {line}", flush=True)

  def save() -> None:  # after every stage: a run cut short keeps what it measured
    (config.out / "speed.json").write_text(json.dumps(result, indent=1) + "\n")
    (config.out / "speed.md").write_text(markdown(result))

  result["memory"] = memory_stage(config, log)
  save()
  plain, compiled = update_modes(config)
  result["update"] = update_stage(config, log, plain)
  save()
  result["physics"], result["skipped"] = [], []
  physics_stage(config, log, result["physics"], result["skipped"], save, start)
  try:
    result["profile"] = profile_stage(config, log)
  except Exception as error:  # noqa: BLE001  (the profile is a note; its failure costs nothing else)
    log(f"profile failed: {type(error).__name__}: {error}")
  save()
  if time.perf_counter() - start < 60.0 * (config.budget_minutes + 1.0):
    result["update"] += update_stage(config, log, compiled)
  else:
    result["skipped"] += compiled
  result["meta"]["wall_s"] = time.perf_counter() - start
  save()
  print(markdown(result))


if __name__ == "__main__":
  main(tyro.cli(SpeedConfig))
