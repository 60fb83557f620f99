"""Episode bookkeeping shared by every task: counters, NaN and overflow checks, done flags."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _count_contacts(
  # Data in:
  naconmax_in: int,
  nacon_in: wp.array(dtype=int),
  contact_worldid_in: wp.array(dtype=int),
  # Out:
  ncon_out: wp.array(dtype=int),
):
  conid = wp.tid()
  if conid >= wp.min(nacon_in[0], naconmax_in):
    return
  wp.atomic_add(ncon_out, contact_worldid_in[conid], 1)


def count_contacts(naconmax: int, nacon: wp.array, contact_worldid: wp.array, ncon: wp.array):
  """Adds each world's number of contacts in the buffer to ``ncon`` (zero it first)."""
  wp.launch(
    _count_contacts, dim=naconmax, inputs=[naconmax, nacon, contact_worldid], outputs=[ncon], device=ncon.device
  )


@wp.kernel
def _finish_step(
  # Model:
  nq: int,
  nv: int,
  torso_z_adr: int,
  nconmax: int,
  # Params (per world):
  max_episode_steps: wp.array(dtype=int),
  healthy_z_range: wp.array(dtype=wp.vec2),
  healthy_min_up: wp.array(dtype=float),
  terminate_when_unhealthy: wp.array(dtype=wp.bool),
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  naconmax_in: int,
  nacon_in: wp.array(dtype=int),
  ncon_in: wp.array(dtype=int),
  # In/out:
  reward_inout: wp.array(dtype=float),
  step_count_inout: wp.array(dtype=int),
  episode_return_inout: wp.array(dtype=float),
  # Out:
  terminated_out: wp.array(dtype=wp.bool),
  truncated_out: wp.array(dtype=wp.bool),
  bad_out: wp.array(dtype=wp.bool),
  done_out: wp.array(dtype=wp.bool),
  any_done_out: wp.array(dtype=int),
  bad_resets_out: wp.array(dtype=int),
  final_return_out: wp.array(dtype=float),
  final_length_out: wp.array(dtype=int),
):
  worldid = wp.tid()

  finite = bool(True)
  for i in range(nq):
    if not wp.isfinite(qpos_in[worldid, i]):
      finite = False
  for i in range(nv):
    if not wp.isfinite(qvel_in[worldid, i]):
      finite = False
  # The buffer is shared: on overflow, blame the worlds that used their whole share.
  overflow = nacon_in[0] > naconmax_in and ncon_in[worldid] >= nconmax
  bad = not finite or overflow

  if bad:
    reward_inout[worldid] = 0.0
  step = step_count_inout[worldid] + 1
  ret = episode_return_inout[worldid] + reward_inout[worldid]
  step_count_inout[worldid] = step
  episode_return_inout[worldid] = ret

  z = qpos_in[worldid, torso_z_adr]
  z_range = healthy_z_range[worldid]
  # The free joint's quaternion (w, x, y, z) follows the torso position; the z component of
  # the torso's up axis is 1 - 2 (x^2 + y^2): 1 upright, -1 upside down.
  qx = qpos_in[worldid, torso_z_adr + 2]
  qy = qpos_in[worldid, torso_z_adr + 3]
  up = 1.0 - 2.0 * (qx * qx + qy * qy)
  unhealthy = not (z >= z_range[0] and z <= z_range[1] and up >= healthy_min_up[worldid])
  terminated = not bad and terminate_when_unhealthy[worldid] and unhealthy
  # A bad world ends as truncated: its end says nothing about the policy's value.
  truncated = not terminated and (bad or step >= max_episode_steps[worldid])
  done = terminated or truncated

  terminated_out[worldid] = terminated
  truncated_out[worldid] = truncated
  bad_out[worldid] = bad
  done_out[worldid] = done
  if done:
    any_done_out[0] = 1
    final_return_out[worldid] = ret
    final_length_out[worldid] = step
  if bad:
    wp.atomic_add(bad_resets_out, 0, 1)


def finish_step(
  nq: int,
  nv: int,
  torso_z_adr: int,
  nconmax: int,
  max_episode_steps: wp.array,
  healthy_z_range: wp.array,
  healthy_min_up: wp.array,
  terminate_when_unhealthy: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  naconmax: int,
  nacon: wp.array,
  ncon: wp.array,
  reward: wp.array,
  step_count: wp.array,
  episode_return: wp.array,
  terminated: wp.array,
  truncated: wp.array,
  bad: wp.array,
  done: wp.array,
  any_done: wp.array,
  bad_resets: wp.array,
  final_return: wp.array,
  final_length: wp.array,
):
  """Advances the episode counters and decides which worlds end this step.

  A world is bad when its qpos or qvel is not finite, or when the shared contact buffer
  overflowed and it holds ``nconmax`` contacts or more: its reward is zeroed, it ends as
  truncated and ``bad_resets[0]`` counts it. ``any_done[0]`` is set to 1 if any world
  ends (zero it first); ``final_return`` and ``final_length`` are written where done.
  """
  wp.launch(
    _finish_step,
    dim=qpos.shape[0],
    inputs=[
      nq, nv, torso_z_adr, nconmax, max_episode_steps, healthy_z_range, healthy_min_up, terminate_when_unhealthy,
      qpos, qvel, naconmax, nacon, ncon,
    ],
    outputs=[
      reward, step_count, episode_return, terminated, truncated, bad, done, any_done, bad_resets,
      final_return, final_length,
    ],
    device=qpos.device,
  )


@wp.kernel
def _begin_episode(
  # Model:
  ant_nq: int,
  ant_nv: int,
  # Params (per world):
  reset_noise_scale: wp.array(dtype=float),
  # In:
  reset_in: wp.array(dtype=wp.bool),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  qpos_inout: wp.array2d(dtype=float),
  # Out:
  qvel_out: wp.array2d(dtype=float),
  step_count_out: wp.array(dtype=int),
  episode_return_out: wp.array(dtype=float),
):
  worldid = wp.tid()
  if not reset_in[worldid]:
    return
  # Ant-v5's start: qpos0 + U(-s, s), qvel = s * N(0, 1).
  scale = reset_noise_scale[worldid]
  rng = rng_inout[worldid]
  for i in range(ant_nq):
    qpos_inout[worldid, i] = qpos_inout[worldid, i] + scale * (2.0 * wp.randf(rng) - 1.0)
  for i in range(ant_nv):
    qvel_out[worldid, i] = scale * wp.randn(rng)
  rng_inout[worldid] = rng
  step_count_out[worldid] = 0
  episode_return_out[worldid] = 0.0


def begin_episode(
  ant_nq: int,
  ant_nv: int,
  reset_noise_scale: wp.array,
  reset: wp.array,
  rng: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  step_count: wp.array,
  episode_return: wp.array,
):
  """Adds Ant-v5's reset noise to the ant's first ``ant_nq``/``ant_nv`` coordinates of the
  worlds in ``reset`` (after ``mujoco_warp.reset_data``) and zeroes their counters."""
  wp.launch(
    _begin_episode,
    dim=qpos.shape[0],
    inputs=[ant_nq, ant_nv, reset_noise_scale, reset],
    outputs=[rng, qpos, qvel, step_count, episode_return],
    device=qpos.device,
  )
