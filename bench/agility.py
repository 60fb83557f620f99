"""How agile a frozen low level is: how fast it takes a new command, how fast it runs, how it
stops, and how often ball impacts knock it over.

    python bench/agility.py --low results/training-healthy/h200/low_policy.pt --out results/agility/cpu/ant.json
    python bench/agility.py --low runs/velocity/policy.pt --device cuda --num-worlds 1024 --out agility.json

The low level walks on its own robot (the one its run recorded) in DodgeBall worlds, driven
with commands of this script's choosing; the velocity is the root's horizontal displacement
over an env step divided by its length (what Direction-v0 rewards). Every world holds each
command for ``phase_steps`` env steps:
  walk: along a direction drawn uniformly per world (so the robot's heading relative to it,
    and its world heading at the switches, are random), at the fastest command;
  turn 90: the direction turned by 90 degrees, left or right at random per world;
  turn 180: the direction turned back;
  stop (velocity form only): the zero command; a direction low level always walks;
  start (velocity form only): the fastest command along a new random direction.
Balls wait, unseen, above the worlds throughout, except in the impact run.

Measures, each over the worlds, with median and interquartile range:
  top speed: the mean velocity along the command over the walk's last ``steady_steps``;
  time to reach: after a turn (or the start), the time until the velocity along the new command
    reaches ``reach_fraction`` of the commanded speed (a velocity low level) or of the median top
    speed over the worlds (a direction one walks at its one speed; at least ``min_speed``) and
    holds it for ``hold_steps`` steps; a world that never does within the phase reads "never"
    (the share of those is reported, the quartiles are of the others). Beside it, the steady
    speed after the switch (over the phase's last ``steady_steps``) tells a walker that turns
    slowly from one that walks on more slowly;
  stopping: the time until the speed falls below ``rest_speed`` and stays there for
    ``hold_steps`` steps, and the distance covered until then;
  fallen: the share of steps the robot is unhealthy by the rule it was pretrained under (its up
    axis tilted below healthy_min_up, past its side by default, or its root out of
    healthy_z_range), walking one random direction for ``impact_steps`` steps under the balls
    of ``impact_task``, against the same walk without balls.
Writes the JSON at --out and a markdown table beside it (.md), naming the card, the git commit
and the low level's file and sha256.
"""

import dataclasses
import math
import pathlib
import time

import numpy as np
import torch
import tyro

import wdodge
from wdodge import robots
from wdodge.checks import check, check_counts, creatable, is_finite, is_seed
from wdodge.envs import partial_tasks
from wdodge.feudal import FrozenLowLevel, low_sha256
from wdodge.jsonfile import write_json
from wdodge.machine import card_name, git_commit

DIRECTION_ONLY = "skipped: a direction low level has no stop or speed command"


@dataclasses.dataclass(frozen=True)
class AgilityConfig:
  low: pathlib.Path
  """policy.pt (or checkpoint.pt) of a pretrain_low run: a direction or a velocity low level."""
  out: pathlib.Path | None = None
  """JSON to write (the markdown table goes beside it as .md); None: print only."""
  num_worlds: int = 64
  """Worlds driven together."""
  seed: int = 11
  """Env seed (another than the training run's 0), and the seed of the commands' directions."""
  device: str = "cpu"
  """Warp/torch device: cpu, cuda or cuda:N."""
  phase_steps: int = 60
  """Env steps each command is held (60: 3 s)."""
  steady_steps: int = 20
  """Last steps of the walk whose mean velocity along the command is the top speed."""
  reach_fraction: float = 0.9
  """Fraction of the target speed that counts as reached."""
  hold_steps: int = 3
  """Consecutive steps a speed must hold to count: a gait's speed swings within a stride."""
  min_speed: float = 0.2
  """Lowest target (m/s) of a direction low level: a slower top speed is no walk at all."""
  rest_speed: float = 0.1
  """Speed (m/s) below which a stopping robot is at rest."""
  impact_task: str = "DodgeBallReact-v0"
  """Ball task (wdodge.TASKS) whose balls are shot at the walking robot."""
  impact_steps: int = 300
  """Env steps of the walk with and without balls."""

  def __post_init__(self):
    check(isinstance(self.low, (str, pathlib.Path)) and pathlib.Path(self.low).is_file(), "low",
          "an existing policy.pt file", str(self.low))  # fmt: skip
    out_ok = self.out is None or (pathlib.Path(self.out).suffix == ".json" and creatable(self.out, folder=False))
    check(out_ok, "out", "None or a path to a .json file (the .md goes beside it)", str(self.out))
    check_counts(self, "num_worlds", "phase_steps", "steady_steps", "hold_steps", "impact_steps")
    check(is_seed(self.seed), "seed", "an int in [0, 2**32)", self.seed)
    check(self.steady_steps <= self.phase_steps, "steady_steps", f"at most phase_steps ({self.phase_steps})",
          self.steady_steps)  # fmt: skip
    check(self.hold_steps <= self.phase_steps, "hold_steps", f"at most phase_steps ({self.phase_steps})",
          self.hold_steps)  # fmt: skip
    fraction = self.reach_fraction
    check(is_finite(fraction) and 0.0 < fraction <= 1.0, "reach_fraction", "a number in (0, 1]", fraction)
    for name in ("min_speed", "rest_speed"):
      value = getattr(self, name)
      check(is_finite(value) and value > 0.0, name, "a finite number > 0 (m/s)", value)
    check(
      self.impact_task in partial_tasks(), "impact_task", f"a ball task, one of {partial_tasks()}", self.impact_task
    )
    last = wdodge.TASKS[self.impact_task].config.max_episode_steps - 1
    check(self.impact_steps <= last, "impact_steps", f"an int in [1, {last}] (one {self.impact_task} episode)",
          self.impact_steps)  # fmt: skip


# ---- metrics: pure functions of velocity traces (T steps, N worlds) -------------------------


def first_held(condition: np.ndarray, hold: int) -> np.ndarray:
  """Per world (N,), the first step t of ``condition`` (T, N) from which it holds for ``hold``
  consecutive steps, all inside the trace; -1 where there is none."""
  steps, worlds = condition.shape
  out = np.full(worlds, -1)
  if hold > steps:
    return out
  window = np.lib.stride_tricks.sliding_window_view(condition, hold, axis=0)  # (T - hold + 1, N, hold)
  held = window.all(axis=-1)
  found = held.any(axis=0)
  out[found] = held.argmax(axis=0)[found]
  return out


def along(velocity: np.ndarray, command: np.ndarray) -> np.ndarray:
  """Velocity (T, N, 2) along each world's command direction (N, 2): (T, N) m/s."""
  unit = command / np.linalg.norm(command, axis=-1, keepdims=True)
  return np.einsum("tni,ni->tn", velocity, unit)


def reach_time(speed: np.ndarray, target: np.ndarray | float, fraction: float, hold: int, dt: float) -> np.ndarray:
  """Seconds (N,) until ``speed`` (T, N) reaches ``fraction`` of ``target`` (N,) and holds it:
  the steps before the first such one times ``dt``; NaN where it never does (NaN speeds,
  steps of a reset world, never count)."""
  steps = first_held(speed >= fraction * np.asarray(target), hold)
  return np.where(steps >= 0, steps * dt, np.nan)


def stopping(velocity: np.ndarray, rest_speed: float, hold: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
  """Seconds (N,) until the speed of ``velocity`` (T, N, 2) falls below ``rest_speed`` and stays,
  and the distance (N,, m) from the start to where it comes to rest; NaN where it never does."""
  steps = first_held(np.linalg.norm(velocity, axis=-1) < rest_speed, hold)
  travelled = np.cumsum(np.nan_to_num(velocity), axis=0) * dt  # displacement at the end of each step
  before = np.concatenate([np.zeros_like(travelled[:1]), travelled])[np.maximum(steps, 0), np.arange(len(steps))]
  distance = np.linalg.norm(before, axis=-1)
  return np.where(steps >= 0, steps * dt, np.nan), np.where(steps >= 0, distance, np.nan)


def spread(values: np.ndarray) -> dict[str, float]:
  """Median and quartiles of the finite values (N,), their mean, how many there are, and the
  share of worlds without one (NaN: never reached, never stopped)."""
  finite = values[np.isfinite(values)]
  q25, median, q75 = np.percentile(finite, [25, 50, 75]) if len(finite) else (math.nan,) * 3
  mean = finite.mean() if len(finite) else math.nan
  never = 1.0 - len(finite) / len(values)
  return {"median": float(median), "q25": float(q25), "q75": float(q75), "mean": float(mean),
          "never": float(never), "n": int(len(values))}  # fmt: skip


def unhealthy(up: np.ndarray, height: np.ndarray, min_up: float, z_range: tuple[float, float]) -> np.ndarray:
  """Where the robot is unhealthy (T, N) by the env's rule: its up axis's z (T, N) below
  ``min_up`` or its root height (T, N) outside ``z_range``."""
  return (up < min_up) | (height < z_range[0]) | (height > z_range[1])


# ---- rollouts ------------------------------------------------------------------------------


def rotate(vectors: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
  """Each 2-D vector (N, 2) turned counterclockwise by its angle (N,) in rad."""
  c, s = torch.cos(angles), torch.sin(angles)
  return torch.stack([c * vectors[:, 0] - s * vectors[:, 1], s * vectors[:, 0] + c * vectors[:, 1]], dim=1)


def random_directions(n: int, generator: torch.Generator) -> torch.Tensor:
  return rotate(torch.tensor([[1.0, 0.0]]).expand(n, 2), 2.0 * math.pi * torch.rand(n, generator=generator))


def command_phases(low: FrozenLowLevel, n: int, seed: int) -> dict[str, torch.Tensor]:
  """The commands (N, 2) of each phase, in order (see the module's docstring)."""
  generator = torch.Generator().manual_seed(seed)
  walk = random_directions(n, generator)
  side = torch.where(torch.rand(n, generator=generator) < 0.5, -1.0, 1.0)
  turned = rotate(walk, side * math.pi / 2)
  device = next(low.parameters()).device
  phases = {name: low.walk_command(d.to(device)) for name, d in (("walk", walk), ("turn 90", turned),
                                                                  ("turn 180", -turned))}  # fmt: skip
  if low.command_form == "velocity":
    phases["stop"] = low.stop_command(n)
    phases["start"] = low.walk_command(random_directions(n, generator).to(device))
  return phases


def drive(env, low, commands: list[torch.Tensor], phase_steps: int, seed: int) -> dict[str, np.ndarray]:
  """Every world of ``env`` from a reset with ``seed``, each command (N, 2) held for
  ``phase_steps`` steps in turn. Returns the velocity (T, N, 2, NaN on a step that reset the
  world), the up axis's z and the root height after each step (T, N), and the ball counts (N,)."""
  obs = env.reset(seed)
  velocity, up, height = [], [], []
  dt = env.frame_skip * env.mjm.opt.timestep
  with torch.no_grad():
    for command in commands:
      command = command.to(env.device)
      for _ in range(phase_steps):
        before = env.root_pos[:, :2].clone()
        obs, _, terminated, truncated, _ = env.step(low(obs[:, : env.state_size], command))
        step_velocity = (env.root_pos[:, :2] - before) / dt
        velocity.append(torch.where((terminated | truncated)[:, None], torch.nan, step_velocity))
        up.append(env.root_up)
        height.append(env.root_pos[:, 2].clone())
  # Copied to the host once, at the end: a copy each step would wait on the device each step.
  traces = {"velocity": velocity, "up": up, "height": height}
  counts = {"hits": env.info["hits"], "balls": env.info["balls_spawned"]}
  host = {name: torch.stack(steps).cpu().numpy() for name, steps in traces.items()}
  return {**host, **{name: count.cpu().numpy() for name, count in counts.items()}, "dt": dt}


def ball_free(robot: str, config: AgilityConfig, steps: int):
  """DodgeBall worlds whose one ball waits above them for more than ``steps`` steps: its first
  shot is due on the episode's last step, after the run."""
  last = steps + 1
  return wdodge.make("DodgeBall-v0", config.num_worlds, config.device, config.seed, robot=robot,
                     max_episode_steps=last + 1, respawn_period=last, respawn_phase=last)  # fmt: skip


# ---- the measures --------------------------------------------------------------------------


def low_robot(low: FrozenLowLevel) -> str:
  """The robot the low level was pretrained on (the ant where its run recorded none)."""
  return low.env_config.get("robot") or "ant"


def health_rule(low: FrozenLowLevel) -> tuple[float, tuple[float, float]]:
  """The healthy_min_up and healthy_z_range the low level was pretrained under (Direction-v0's
  and its robot's where its run recorded none)."""
  trained = low.env_config
  min_up = trained.get("healthy_min_up", wdodge.DirectionConfig().healthy_min_up)
  z_range = trained.get("healthy_z_range") or robots.get(low_robot(low)).healthy_z_range
  return float(min_up), (float(z_range[0]), float(z_range[1]))


def switch_measures(low, trace: dict, phases: dict, config: AgilityConfig) -> dict:
  """Top speed, the turns' (and the start's) times to reach, and the stop, from one drive."""
  dt, k = trace["dt"], config.phase_steps
  names = list(phases)
  phase = {name: slice(i * k, (i + 1) * k) for i, name in enumerate(names)}
  walk = trace["velocity"][phase["walk"]]
  top = along(walk, phases["walk"].cpu().numpy())[-config.steady_steps :].mean(axis=0)
  top_speed = spread(top)
  if low.command_form == "velocity":
    target, target_means = low.max_speed, "the commanded speed"
  else:  # one target for every world, as a velocity low level's command is
    target = max(np.nan_to_num(top_speed["median"]), config.min_speed)
    target_means = f"the median top speed (at least min_speed, {config.min_speed:g} m/s)"
  out = {"top_speed": top_speed, "reach_target": {"speed": float(target), "is": target_means}}
  fallen = unhealthy(trace["up"], trace["height"], *health_rule(low))
  for name in ("turn 90", "turn 180", "start"):
    key = "reach_" + name.replace(" ", "_")
    if name not in phases:
      out[key] = DIRECTION_ONLY
      continue
    speed = along(trace["velocity"][phase[name]], phases[name].cpu().numpy())
    at_switch = fallen[phase[name].start - 1]
    out[key] = {**spread(reach_time(speed, target, config.reach_fraction, config.hold_steps, dt)),
                "fallen_at_switch": float(at_switch.mean()),
                "steady_speed_after": spread(speed[-config.steady_steps :].mean(axis=0))}  # fmt: skip
  if "stop" in phases:
    seconds, metres = stopping(trace["velocity"][phase["stop"]], config.rest_speed, config.hold_steps, dt)
    out["stop_time"], out["stop_distance"] = spread(seconds), spread(metres)
  else:
    out["stop_time"] = out["stop_distance"] = DIRECTION_ONLY
  return out


def impact_measures(low, free_env, config: AgilityConfig) -> dict:
  """The share of steps fallen walking one random direction with the impact task's balls and
  without, the share of worlds that ever fell, and the share of the balls shot that hit."""
  walk = [command_phases(low, config.num_worlds, config.seed + 1)["walk"]]
  balls_env = wdodge.make(config.impact_task, config.num_worlds, config.device, config.seed, robot=low_robot(low))
  rule = health_rule(low)
  out = {}
  for name, env in (("with_balls", balls_env), ("without_balls", free_env)):
    trace = drive(env, low, walk, config.impact_steps, config.seed)
    fallen = unhealthy(trace["up"], trace["height"], *rule)
    out[name] = {"fallen_share": float(fallen.mean()), "worlds_ever_fallen": float(fallen.any(axis=0).mean())}
    if name == "with_balls":
      shots = int(trace["balls"].sum())
      out[name] |= {"balls": shots, "hit_share": float(trace["hits"].sum() / shots) if shots else math.nan}
  return out


# ---- the card ------------------------------------------------------------------------------


def _stat(value: dict | str, unit: str, digits: int = 2) -> str:
  """A spread as "median [q25, q75] unit, never x %", or the reason it was skipped."""
  if isinstance(value, str):
    return value
  if not math.isfinite(value["median"]):
    return f"never, in all {value['n']} worlds"
  text = f"{value['median']:.{digits}f} [{value['q25']:.{digits}f}, {value['q75']:.{digits}f}] {unit}"
  return text + (f"; never in {value['never']:.0%} of {value['n']} worlds" if value["never"] else "")


def _reach(value: dict | str) -> str:
  """A time to reach, and the speed walked once the phase settles."""
  if isinstance(value, str):
    return value
  return f"{_stat(value, 's')}; then {_stat(value['steady_speed_after'], 'm/s')}"


def markdown(result: dict) -> str:
  """The short table of a result: median [interquartile range] over the worlds."""
  m, impact, config = result["measures"], result["measures"]["impacts"], result["config"]
  with_balls, without = impact["with_balls"], impact["without_balls"]
  share = f"{config['reach_fraction']:.0%}"
  rows = [
    ("top speed (along the command)", _stat(m["top_speed"], "m/s")),
    (f"time to {share} after a 90° turn", _reach(m["reach_turn_90"])),
    (f"time to {share} after a 180° turn", _reach(m["reach_turn_180"])),
    (f"time to {share} from standing", _reach(m["reach_start"])),
    ("stopping time", _stat(m["stop_time"], "s")),
    ("stopping distance", _stat(m["stop_distance"], "m")),
    (f"time fallen, {config['impact_task']} balls", f"{with_balls['fallen_share']:.1%} (hit by "
     f"{with_balls['hit_share']:.0%} of {with_balls['balls']} balls)"),
    ("time fallen, no balls", f"{without['fallen_share']:.1%}"),
  ]  # fmt: skip
  low, target = result["low"], m["reach_target"]
  head = (f"Agility of `{low['path']}` ({low['robot']}, {low['command_form']} command; sha256 "
          f"{low['sha256'][:12]}), {config['num_worlds']} worlds, {config['phase_steps']} steps "
          f"({config['phase_steps'] * result['dt']:g} s) a command, on {result['card']}, commit "
          f"{result['commit']}. Reach target: {target['is']}, {target['speed']:.2f} m/s. Median [interquartile "
          "range] over the worlds.")  # fmt: skip
  table = "\n".join(f"| {name} | {value} |" for name, value in rows)
  return f"{head}\n\n| measure | value |\n| --- | --- |\n{table}\n"


# ---- the run -------------------------------------------------------------------------------


def measure(config: AgilityConfig, low: FrozenLowLevel | None = None, log=print) -> dict:
  """Every measure of the low level at ``config.low`` (or ``low``, a stand-in that acts as
  one: it maps (s_o, command) to actions), as the JSON holds them."""
  start = time.perf_counter()
  low = low or FrozenLowLevel.from_checkpoint(config.low, config.device)
  robot = low_robot(low)
  phases = command_phases(low, config.num_worlds, config.seed)
  env = ball_free(robot, config, max(len(phases) * config.phase_steps, config.impact_steps))
  if low.state_size != env.state_size or low.action_size != env.action_size:
    raise ValueError(f"low maps s_o ({low.state_size}) to {low.action_size} actions; its robot {robot!r} has s_o of "
                     f"{env.state_size} and {env.action_size} actuators")  # fmt: skip
  low.warn_if_trained_on_another(env.robot, config.low)
  trace = drive(env, low, list(phases.values()), config.phase_steps, config.seed)
  measures = switch_measures(low, trace, phases, config)
  log(f"agility {robot}: {' / '.join(phases)}, {len(phases) * config.phase_steps} steps of {config.num_worlds} "
      f"worlds; top speed {_stat(measures['top_speed'], 'm/s')} ({time.perf_counter() - start:.0f} s)")  # fmt: skip
  measures["impacts"] = impact_measures(low, env, config)
  impact = measures["impacts"]
  log(f"agility {robot}: fallen {impact['with_balls']['fallen_share']:.1%} of the time under balls, "
      f"{impact['without_balls']['fallen_share']:.1%} without ({time.perf_counter() - start:.0f} s)")  # fmt: skip
  return {
    "card": card_name(config.device),
    "commit": git_commit(),
    "low": {
      "path": str(config.low),
      "sha256": low_sha256(config.low),
      "robot": robot,
      "command_form": low.command_form,
      "max_speed": low.max_speed,
    },
    "config": {k: str(v) if isinstance(v, pathlib.Path) else v for k, v in dataclasses.asdict(config).items()},
    "dt": trace["dt"],
    "measures": measures,
  }


def main(config: AgilityConfig) -> None:
  result = measure(config)
  table = markdown(result)
  print(table)
  if config.out is not None:
    config.out.parent.mkdir(parents=True, exist_ok=True)
    write_json(result, config.out)
    config.out.with_suffix(".md").write_text(table)


if __name__ == "__main__":
  main(tyro.cli(AgilityConfig))
