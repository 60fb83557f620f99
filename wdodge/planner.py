"""The planner: the scripted dodger (wdodge.controllers.Dodger) that, where it finds a threat,
tries its candidate commands in the simulator and keeps the best one.

It is an oracle: it reads the true ball states and plans with a copy of the simulator, which
knows how the low level will walk each command and where every ball will fly. What it gets is
an upper bound on what any high level over the same frozen low level can get with commands
held k steps; a learned high level, which sees only its obs, is not expected to reach it.
"""

import math

import torch

import wdodge
from wdodge.checks import check, is_int
from wdodge.controllers import Dodger
from wdodge.feudal import FrozenLowLevel
from wdodge.kernels.dodgeball.respawn import HIT
from wdodge.sac.collect import state_part

MAX_BEARINGS = 64  # compass bearings a planner may try: each is one more copy of every world
MAX_HORIZON = 100  # env steps a lookahead may run (5 s at DodgeBall's 0.05 s: longer than any flight)
PENALTY = 1.0e4  # m: more than any ball-to-root distance in a scene, so that a hit or a flip outranks any distance


def check_lookahead(bearings: int, horizon: int, names: tuple[str, str] = ("bearings", "horizon")) -> None:
  """Refuses a planner's bearings or horizon out of range, named as the caller calls them."""
  check(is_int(bearings) and 1 <= bearings <= MAX_BEARINGS, names[0], f"an int in [1, {MAX_BEARINGS}]", bearings)
  check(is_int(horizon) and 1 <= horizon <= MAX_HORIZON, names[1], f"an int in [1, {MAX_HORIZON}] (env steps)", horizon)


class Planner(Dodger):
  """The dodger's threat test, read relative to the root's motion, with the command chosen by lookahead.

  Every k steps, where a world has a threat (Dodger.imminent, each flight taken relative to the
  root's velocity: a ball led at a walking root is a threat however far its line passes from
  where the root stands), it scores M candidate commands:
  the dodger's way out, its opposite, the command held now, ``bearings`` compass directions at
  the low level's top speed and, over a velocity low level, a stop. A lookahead env of N M
  worlds takes the real env's state, M copies of each world, and walks each copy's candidate,
  held, for the threat's time to its closest approach plus ``horizon_margin`` steps (at most
  ``horizon``). A copy a shown ball touched ranks last, then one that flipped (root up axis
  below 0), then by the least distance (m) from a shown ball to the root: the largest wins.
  Worlds without a threat walk on as the dodger does. Its balls do not collide with the robot
  (DodgeBallConfig.ball_collisions False): a hidden ball then acts on the lookahead no more than
  on the real world.
  """

  relative_motion = True

  def __init__(self, env, low: FrozenLowLevel, k: int, margin: float, bearings: int = 8, horizon: int = 25,
               horizon_margin: int = 3, hidden: frozenset[int] = frozenset()):  # fmt: skip
    check_lookahead(bearings, horizon)
    check(is_int(horizon_margin) and 0 <= horizon_margin <= MAX_HORIZON, "horizon_margin",
          f"an int in [0, {MAX_HORIZON}] (env steps)", horizon_margin)  # fmt: skip
    super().__init__(env, low, k, margin, hidden)
    self.bearings, self.horizon, self.horizon_margin = bearings, horizon, horizon_margin
    self.num_candidates = 3 + bearings + (low.stop_command(1) is not None)
    self.lookahead = wdodge.make(env.task_id, env.num_worlds * self.num_candidates, str(env.device), config=env.config)
    self.lookahead.reset()
    self.identity = self.lookahead.get_state()["identity"]
    self.dt = env.frame_skip * env.mjm.opt.timestep

  def decide(self) -> None:
    away, threat, time = self.imminent()
    walk_on = self.low.walk_command(self.direction)
    if not bool(threat.any()):
      self.goal = walk_on
      return
    candidates = self.candidates(away)
    steps = min(self.horizon, math.ceil(float(time[threat].max()) / self.dt) + self.horizon_margin)
    best = self.score(candidates, steps).argmax(dim=1)
    chosen = candidates[torch.arange(len(best), device=best.device), best]
    self.goal = torch.where(threat[:, None], chosen, walk_on)
    speed = self.goal.norm(dim=1, keepdim=True)
    self.direction = torch.where(threat[:, None] & (speed > 1e-6), self.goal / speed.clamp(min=1e-12), self.direction)

  def candidates(self, away: torch.Tensor) -> torch.Tensor:
    """(N, M, 2) commands in the low level's form: along ``away`` (N, 2), against it, the held
    one, the compass bearings (from +x, counterclockwise) and, where the low level can, a stop."""
    n, device = self.env.num_worlds, self.env.device
    angle = torch.arange(self.bearings, device=device) * (2.0 * torch.pi / self.bearings)
    compass = torch.stack([angle.cos(), angle.sin()], dim=1).expand(n, -1, -1)
    walks = self.low.walk_command(torch.cat([away[:, None], -away[:, None], compass], dim=1))
    commands = [walks[:, :2], self.goal[:, None], walks[:, 2:]]
    stop = self.low.stop_command(n)
    if stop is not None:
      commands.append(stop[:, None])
    return torch.cat(commands, dim=1)

  def score(self, candidates: torch.Tensor, steps: int) -> torch.Tensor:
    """(N, M): the least distance (m) from a shown ball to the root while each candidate of
    ``candidates`` (N, M, 2) is held ``steps`` steps from the real env's state, less PENALTY
    where the robot flipped and twice that where a ball touched it."""
    look, shown = self.lookahead, self.shown()
    obs = self.replicate()
    goal = candidates.flatten(0, 1)
    status = look.info["ball_status"].clone()
    hit = torch.zeros(look.num_worlds, dtype=torch.bool, device=look.device)
    flipped, live = hit.clone(), ~hit  # live: the copy's episode has not ended (a reset world is another)
    closest = torch.full((look.num_worlds,), torch.inf, device=look.device)
    for _ in range(steps):
      obs, _, _, _, info = look.step(self.act(obs, goal))
      touched = (info["ball_status"] == HIT) & (status != HIT) & shown
      hit |= live & touched.any(dim=1)
      flipped |= live & (look.root_up < 0.0)
      distance = torch.where(shown, (look.ball_pos - look.root_pos[:, None]).norm(dim=-1), torch.inf).amin(dim=1)
      closest = torch.where(live, torch.minimum(closest, distance), closest)
      live &= ~info["done"]
      status = info["ball_status"].clone()
    score = closest - PENALTY * (2.0 * hit.float() + flipped.float())
    return score.view(self.env.num_worlds, self.num_candidates)

  def act(self, obs: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """The low level's actions (N M, action_size) for the lookahead's obs and commands, one
    candidate at a time: in batches of the real env's N rows, which the low level's matrix
    products round as they round the real env's (a batch of another size may round otherwise,
    and a copy of a world then parts from it)."""
    n, m = self.env.num_worlds, self.num_candidates
    s_o, goal = state_part(obs, self.env.state_size).unflatten(0, (n, m)), goal.unflatten(0, (n, m))
    return torch.stack([self.low(s_o[:, c], goal[:, c]) for c in range(m)], dim=1).flatten(0, 1)

  def replicate(self) -> torch.Tensor:
    """Sets the lookahead env to the real env's state, world w's M copies at rows w M .. w M + M - 1;
    returns its obs. Every state field must be per world (N rows) to be copied so."""
    n, m = self.env.num_worlds, self.num_candidates
    copies = {"identity": self.identity}
    for name, value in self.env.get_state().items():
      if name == "identity":
        continue
      if value.ndim == 0 or value.shape[0] != n:
        raise ValueError(f"state[{name!r}] has shape {tuple(value.shape)}, not one row per world ({n}): the "
                         "planner cannot copy it per world")  # fmt: skip
      copies[name] = value.repeat_interleave(m, dim=0)
    return self.lookahead.set_state(copies)
