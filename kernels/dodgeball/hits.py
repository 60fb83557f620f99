"""Hit detection over mujoco-warp's flat contact buffer.

Contacts of all worlds share one buffer in no guaranteed order, so each contact thread
claims its world's ball with an atomic: only the first touch of a ball after its spawn
counts, however many contacts or substeps see it.
"""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _detect_hits(
  # Model:
  ball_geom: int,
  geom_is_ant: wp.array(dtype=wp.bool),
  hit_reward: wp.array(dtype=float),
  # Data in:
  naconmax_in: int,
  nacon_in: wp.array(dtype=int),
  contact_dist_in: wp.array(dtype=float),
  contact_includemargin_in: wp.array(dtype=float),
  contact_geom_in: wp.array(dtype=wp.vec2i),
  contact_worldid_in: wp.array(dtype=int),
  # In/out:
  ball_hit_inout: wp.array(dtype=int),
  # Out:
  hits_out: wp.array(dtype=int),
  reward_out: wp.array(dtype=float),
):
  conid = wp.tid()
  if conid >= wp.min(nacon_in[0], naconmax_in):
    return
  # The list holds contacts within the geom margin; those within includemargin are the
  # ones the solver pushes on (MuJoCo's active contacts), so they are what a touch is.
  if contact_dist_in[conid] >= contact_includemargin_in[conid]:
    return

  geom = contact_geom_in[conid]
  if geom[0] == ball_geom:
    other = geom[1]
  elif geom[1] == ball_geom:
    other = geom[0]
  else:
    return
  if other < 0 or not geom_is_ant[other]:
    return

  worldid = contact_worldid_in[conid]
  if wp.atomic_max(ball_hit_inout, worldid, 1) == 0:
    hits_out[worldid] = hits_out[worldid] + 1
    reward_out[worldid] = reward_out[worldid] + hit_reward[worldid]


def detect_hits(
  ball_geom: int,
  geom_is_ant: wp.array,
  hit_reward: wp.array,
  naconmax: int,
  nacon: wp.array,
  contact_dist: wp.array,
  contact_includemargin: wp.array,
  contact_geom: wp.array,
  contact_worldid: wp.array,
  ball_hit: wp.array,
  hits: wp.array,
  reward: wp.array,
):
  """Scores the first ball-ant contact of each world's current ball.

  A world whose ``ball_hit`` is 0 and that has an active contact (``dist < includemargin``) between
  ``ball_geom`` and a geom with ``geom_is_ant`` set gets ``ball_hit = 1``, one more
  ``hits`` and ``hit_reward`` added to ``reward``.
  """
  wp.launch(
    _detect_hits,
    dim=naconmax,
    inputs=[
      ball_geom, geom_is_ant, hit_reward, naconmax, nacon, contact_dist, contact_includemargin, contact_geom,
      contact_worldid,
    ],
    outputs=[ball_hit, hits, reward],
    device=nacon.device,
  )


@wp.kernel
def _record_episode(
  # In:
  done_in: wp.array(dtype=wp.bool),
  hits_in: wp.array(dtype=int),
  balls_spawned_in: wp.array(dtype=int),
  # Out:
  episode_hits_out: wp.array(dtype=int),
  episode_balls_out: wp.array(dtype=int),
):
  worldid = wp.tid()
  if done_in[worldid]:
    episode_hits_out[worldid] = hits_in[worldid]
    episode_balls_out[worldid] = balls_spawned_in[worldid]


def record_episode(
  done: wp.array, hits: wp.array, balls_spawned: wp.array, episode_hits: wp.array, episode_balls: wp.array
):
  """Keeps the hit and ball counts of the episodes that end, before their worlds reset."""
  wp.launch(
    _record_episode,
    dim=done.shape[0],
    inputs=[done, hits, balls_spawned],
    outputs=[episode_hits, episode_balls],
    device=done.device,
  )
