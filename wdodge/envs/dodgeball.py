"""DodgeBall-v0: the robot must dodge a ball shot at it every ``respawn_period`` steps."""

import torch
import warp as wp

from wdodge import models, robots
from wdodge.envs import params as rules
from wdodge.envs.base import BatchedEnv, per_world, task_config
from wdodge.envs.config import DodgeBallConfig
from wdodge.kernels.dodgeball import hits, observe, respawn


class DodgeBallEnv(BatchedEnv):
  """N worlds of the dodge-ball task.

  Obs (N, state_size + 6): s_o = the robot's qpos without its root's x, y, then its qvel
  (27 for the ant: 13 + 14), then s_h (6) = the ball's position relative to the root (3)
  and its world-frame velocity (3), zeros where ``partial`` and the ball is farther than
  ``visibility_radius``. Reward: ``hit_reward`` the first time each ball touches the
  robot, else 0.

  Extra info (N,): ``hits`` and ``balls_spawned`` of the current episode;
  ``episode_hits`` and ``episode_balls`` of the episode that ended (valid where done).
  """

  task_id = "DodgeBall-v0"
  task_obs_size = 6
  episode_metrics = ("return", "length", "hits", "balls")
  derived_metrics = {"dodged": lambda means: means["balls"] - means["hits"]}

  def __init__(
    self,
    num_worlds: int = 1,
    device: str | torch.device = "cpu",
    seed: int = 0,
    verbose: bool = False,
    config: DodgeBallConfig | None = None,
    **fields,
  ):
    config = task_config(DodgeBallConfig, config, fields)
    mjm = models.scene(robots.get(config.robot), config.cone, ball_radius=config.ball_radius)
    ball = mjm.body("ball")
    self._ball_geom = int(mjm.geom("ball_geom").id)
    self._ball_qposadr = int(mjm.jnt_qposadr[ball.jntadr[0]])
    self._ball_dofadr = int(mjm.jnt_dofadr[ball.jntadr[0]])
    self._geom_is_robot = robots.get(config.robot).geoms(mjm).tolist()
    super().__init__(mjm, config, num_worlds, device, seed, verbose)

  def _task_params(self):
    n, c = self.num_worlds, self.config
    return {
      "respawn_period": per_world(c.respawn_period, n, int),
      "spawn_distance": per_world(c.spawn_distance, n, float),
      "spawn_height": per_world(c.spawn_height, n, wp.vec2),
      "ball_speed": per_world(c.ball_speed, n, float),
      "hit_reward": per_world(c.hit_reward, n, float),
      "visibility_radius": per_world(c.visibility_radius if c.partial else float("inf"), n, float),
    }

  def _param_rules(self):
    return {
      **super()._param_rules(),
      "respawn_period": rules.COUNT,
      "spawn_distance": rules.above(self.config.ball_radius, "ball_radius"),
      "spawn_height": rules.PAIR,
      "ball_speed": rules.POSITIVE,
      "hit_reward": rules.FINITE,
      "visibility_radius": rules.radius_or_inf(),
    }

  def _allocate_task(self):
    n = self.num_worlds
    self._geom_is_robot_wp = wp.array(self._geom_is_robot, dtype=wp.bool)
    self._ball_hit = wp.zeros(n, dtype=int)
    self._hits = wp.zeros(n, dtype=int)
    self._balls_spawned = wp.zeros(n, dtype=int)
    self._episode_hits = wp.zeros(n, dtype=int)
    self._episode_balls = wp.zeros(n, dtype=int)

  def _task_info(self):
    t = wp.to_torch
    return {
      "hits": t(self._hits),
      "balls_spawned": t(self._balls_spawned),
      "episode_hits": t(self._episode_hits),
      "episode_balls": t(self._episode_balls),
    }

  def _task_state(self):
    return {"ball_hit": self._ball_hit, "hits": self._hits, "balls_spawned": self._balls_spawned}

  def _after_substep(self):
    d = self.data
    hits.detect_hits(
      self._ball_geom, self._geom_is_robot_wp, self._params["hit_reward"],
      d.naconmax, d.nacon, d.contact.dist, d.contact.includemargin, d.contact.geom, d.contact.worldid,
      self._ball_hit, self._hits, self._reward,
    )  # fmt: skip

  def _on_episode_end(self):
    hits.record_episode(self._done, self._hits, self._balls_spawned, self._episode_hits, self._episode_balls)

  def _begin_segments(self):
    p, d = self._params, self.data
    respawn.respawn_ball(
      self._root_qposadr, self._ball_qposadr, self._ball_dofadr,
      p["respawn_period"], p["spawn_distance"], p["spawn_height"], p["ball_speed"], self._step_count,
      self._rng, d.qpos, d.qvel, self._ball_hit, self._balls_spawned, self._hits,
    )  # fmt: skip

  def _observe(self, obs):
    d = self.data
    observe.observe_dodgeball(
      self._layout, self._ball_qposadr, self._ball_dofadr, self._params["visibility_radius"], d.qpos, d.qvel, obs
    )
