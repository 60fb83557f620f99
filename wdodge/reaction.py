"""The reaction measure: what a controller does because it saw a ball, against a twin that did not.

At the step a ball is shot, the env is forked: a twin of the same task, size and config takes
its state (``get_state`` / ``set_state``) and is stepped beside it by a fork of the controller
(the same clock, held command and random stream; wdodge.controllers) that is given the obs with
that ball's 6 entries zeroed, and (the scripted dodger, the planner) ignores that ball in the simulator. With
obs_mode "depth" the twin's camera renders without that ball (DodgeBallEnv.hide_from_camera: its
geoms are moved out of sight for the render alone), so the image shows it no more than the state.
Everything else is the same, so the two roots move apart only where the controller acted on
the ball. Under partial observation this is a fork at first sight: until the ball comes within
the visibility radius the real world's obs holds zeros for it as well. One twin runs per ball
in flight (a pool, so that balls in flight at once each have theirs; DodgeBallReact-v0's three
balls fly 33 steps apart and reuse one).

A twin runs from the shot for the straight arrival time of the slowest-arriving world's ball
(its distance to the root over its speed) plus ``arrival_margin`` steps: the span a flight
must last to count. All worlds start together and each ball's schedule is the same in every
world, so one fork serves the ball's shot in every world; a world whose episode restarted
(terminated, or reset as bad) is out of step (its ``step_count`` is not the rollout's) and its
flights are left out of the measure, in either env.

Per flight (wdodge.eval), the reaction is the first step, from the one where the ball is first
seen in the real world (its shot under full observation; the first step its obs entries are
not zero under partial), at which the two roots' horizontal velocities differ by more than
``threshold`` (m/s), before the ball first touches the robot in either world and before its
closest approach to the real root; "no reaction" where none. A controller that never reads
the ball steps both worlds alike (to the bit on the CPU) and never reacts; the threshold keeps
rounding differences (a GPU's atomic sums may add in another order) from reading as one.
"""

import dataclasses

import numpy as np
import torch

import wdodge
from wdodge.controllers import hide
from wdodge.kernels.dodgeball.respawn import HIT


@dataclasses.dataclass
class _Twin:
  env: object
  controller: object
  obs: torch.Tensor
  ball: int
  last: int  # the last frame it is stepped to


class Twins:
  """The twins of one rollout of ``env`` over ``steps`` steps; records per frame t, world w and
  ball b: ``vel`` (T+1, N, B, 2) the twin root's horizontal velocity (NaN where ball b's twin
  did not run), ``hit`` (T+1, N, B) ball b touched the robot in its twin, ``in_step`` (T+1, N,
  B) both worlds' episodes are at step t."""

  def __init__(self, env, steps: int, arrival_margin: int, pool: list | None = None):
    self.env, self.steps, self.arrival_margin = env, steps, arrival_margin
    self.pool = pool if pool is not None else []  # idle twin envs, reused across rollouts
    self.running: list[_Twin] = []
    shape = (steps + 1, env.num_worlds, env.num_balls)
    self.vel = np.full((*shape, 2), np.nan, np.float32)
    self.hit = np.zeros(shape, bool)
    self.in_step = np.zeros(shape, bool)
    self.dt = env.frame_skip * env.mjm.opt.timestep

  def _twin_env(self):
    if self.pool:
      return self.pool.pop()
    env = self.env
    return wdodge.make(env.task_id, env.num_worlds, str(env.device), config=env.config)

  def _window(self, ball: int, worlds: torch.Tensor) -> int:
    """Steps a twin of ``ball`` shot in ``worlds`` runs: the latest straight arrival plus the margin."""
    env = self.env
    distance = (env.ball_pos[worlds, ball] - env.root_pos[worlds]).norm(dim=-1)
    speed = env.ball_vel[worlds, ball].norm(dim=-1)
    return int(arrival_window(distance.cpu().numpy(), speed.cpu().numpy(), self.dt, self.arrival_margin).max())

  def fork(self, t: int, controller) -> None:
    """Starts a twin for each ball shot at frame ``t`` (just recorded; before ``controller``
    acts on its obs) in the worlds in step."""
    env = self.env
    in_step = env.step_count == t
    shot = env.info["ball_spawned"] & in_step[:, None]
    for b in torch.nonzero(shot.any(dim=0)).flatten().tolist():
      self._retire([twin for twin in self.running if twin.ball == b])  # its last flight: frames t on are the new one's
      twin_env = self._twin_env()
      if twin_env.depth_shape is not None:  # a camera: the twin's must not see the ball either
        twin_env.hide_from_camera([b])
      obs = twin_env.set_state(env.get_state())
      last = min(t + self._window(b, shot[:, b]), self.steps)
      twin = _Twin(twin_env, controller.fork(twin_env, frozenset({b})), obs, b, last)
      self.running.append(twin)
      self._record(t, twin)

  def _retire(self, twins: list[_Twin]) -> None:
    self.pool += [twin.env for twin in twins]
    self.running = [twin for twin in self.running if twin not in twins]

  def step(self, t: int) -> None:
    """Steps every running twin to frame ``t`` and retires those at their last frame."""
    for twin in self.running:
      action = twin.controller(hide(twin.obs, self.env.state_size, frozenset({twin.ball})))
      twin.obs, *_ = twin.env.step(action)
      self._record(t, twin)
    self._retire([twin for twin in self.running if twin.last <= t])

  def _record(self, t: int, twin: _Twin) -> None:
    b = twin.ball
    self.vel[t, :, b] = twin.env.root_vel[:, :2].cpu().numpy()
    self.hit[t, :, b] = (twin.env.info["ball_status"][:, b] == HIT).cpu().numpy()
    self.in_step[t, :, b] = ((twin.env.step_count == t) & (self.env.step_count == t)).cpu().numpy()

  def close(self) -> dict[str, np.ndarray]:
    """The frames (``twin_vel``, ``twin_hit``, ``twin_in_step``); the twins go back to the pool."""
    self._retire(self.running)
    return {"twin_vel": self.vel, "twin_hit": self.hit, "twin_in_step": self.in_step}


def arrival_window(distance, speed, dt: float, arrival_margin: int) -> np.ndarray:
  """Steps a flight must last to count, elementwise: its straight arrival time (``distance`` (m)
  over ``speed`` (m/s), in env steps of ``dt`` s, rounded up) plus ``arrival_margin``. The eval
  counts a flight by it and a twin runs for it, so that every counted flight has its twin."""
  arrival = np.asarray(distance, np.float64) / np.maximum(np.asarray(speed, np.float64), 1e-9) / dt
  return np.ceil(arrival).astype(np.int64) + arrival_margin


def reaction_step(real_vel: np.ndarray, twin_vel: np.ndarray, in_step: np.ndarray, first: int, end: int,
                  threshold: float) -> tuple[int, bool]:  # fmt: skip
  """The reaction of one flight from its frames (T,): the real and twin roots' velocities (T, 2)
  (the twin's NaN where it did not run), whether both worlds were in step, the first seen
  frame and the end (exclusive: the first touch or closest approach). Returns (the first frame
  t in [first, end) where the velocities differ by more than ``threshold``, or -1; whether the
  flight was measured: its twin ran from its first frame, in step until the reaction or the
  twin's last frame)."""
  ran = ~np.isnan(twin_vel[:, 0])
  if not (ran[0] and in_step[0]):
    return -1, False
  stop = min(end, int(np.argmin(ran)) if not ran.all() else len(ran))  # the twin's last frame + 1
  differ = np.linalg.norm(real_vel[:stop] - twin_vel[:stop], axis=1) > threshold
  differ[:first] = False
  out_of_step = ~in_step[:stop]
  t = int(np.argmax(differ)) if differ.any() else -1
  desync = int(np.argmax(out_of_step)) if out_of_step.any() else stop
  if t >= 0 and t < desync:
    return t, True
  return -1, desync >= stop
