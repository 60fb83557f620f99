"""Hit detection over mujoco-warp's flat contact buffer, per ball.

Contacts of all worlds share one buffer in no guaranteed order, so each contact thread
claims its ball with an atomic: only the first touch of a ball after its shot counts,
however many contacts or substeps see it, and however many balls touch in one substep.
"""

import warp as wp

from wdodge.kernels.dodgeball.respawn import HIT, IN_FLIGHT

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _detect_hits(
  # Model:
  geom_ball: wp.array(dtype=int),
  geom_is_robot: wp.array(dtype=wp.bool),
  hit_reward: wp.array(dtype=float),
  # Data in:
  naconmax_in: int,
  nacon_in: wp.array(dtype=int),
  contact_dist_in: wp.array(dtype=float),
  contact_includemargin_in: wp.array(dtype=float),
  contact_geom_in: wp.array(dtype=wp.vec2i),
  contact_worldid_in: wp.array(dtype=int),
  # In/out:
  ball_status_inout: wp.array2d(dtype=int),
  hits_inout: wp.array(dtype=int),
  reward_inout: wp.array(dtype=float),
):
  conid = wp.tid()
  if conid >= wp.min(nacon_in[0], naconmax_in):
    return
  # The list holds contacts within the geom margin; those within includemargin are the
  # ones the solver pushes on (MuJoCo's active contacts), so they are what a touch is.
  if contact_dist_in[conid] >= contact_includemargin_in[conid]:
    return

  geom = contact_geom_in[conid]
  ball = int(-1)
  other = int(-1)
  if geom[0] >= 0 and geom_ball[geom[0]] >= 0:
    ball = geom_ball[geom[0]]
    other = geom[1]
  elif geom[1] >= 0 and geom_ball[geom[1]] >= 0:
    ball = geom_ball[geom[1]]
    other = geom[0]
  if ball < 0 or other < 0 or not geom_is_robot[other]:
    return

  worldid = contact_worldid_in[conid]
  # A waiting ball (status above HIT) keeps its status: atomic_max never lowers it.
  if wp.atomic_max(ball_status_inout, worldid, ball, HIT) == IN_FLIGHT:
    wp.atomic_add(hits_inout, worldid, 1)
    wp.atomic_add(reward_inout, worldid, hit_reward[worldid])


def detect_hits(
  geom_ball: wp.array,
  geom_is_robot: wp.array,
  hit_reward: wp.array,
  naconmax: int,
  nacon: wp.array,
  contact_dist: wp.array,
  contact_includemargin: wp.array,
  contact_geom: wp.array,
  contact_worldid: wp.array,
  ball_status: wp.array,
  hits: wp.array,
  reward: wp.array,
):
  """Scores the first touch of each ball in flight.

  ``geom_ball`` (ngeom,) is each geom's ball index (-1 for other geoms). A ball b of world
  w whose ``ball_status[w, b]`` is IN_FLIGHT and that has an active contact (``dist <
  includemargin``) with a geom with ``geom_is_robot`` set gets status HIT, one more
  ``hits[w]`` and ``hit_reward[w]`` added to ``reward[w]``.
  """
  wp.launch(
    _detect_hits,
    dim=naconmax,
    inputs=[
      geom_ball,
      geom_is_robot,
      hit_reward,
      naconmax,
      nacon,
      contact_dist,
      contact_includemargin,
      contact_geom,
      contact_worldid,
    ],
    outputs=[ball_status, hits, reward],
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
