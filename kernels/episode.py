"""Episode bookkeeping shared by every task: counters, NaN and overflow checks, done flags."""

import warp as wp

from wdodge.kernels.robot import RobotLayout

wp.set_module_options({"enable_backward": False})


# Indices of fault_counts: why a world was reset as bad.
FAULT_NAN_PHYSICS, FAULT_OVERFLOW, FAULT_BAD_ACTION = 0, 1, 2
NUM_FAULTS = 3


@wp.kernel
def _check_overflow(
  # Data in:
  naconmax_in: int,
  njmax_in: int,
  nacon_in: wp.array(dtype=int),
  ncollision_in: wp.array(dtype=int),
  nefc_in: wp.array(dtype=int),
  # Out:
  overflow_out: wp.array(dtype=wp.bool),
):
  worldid = wp.tid()
  # The contact and collision-pair buffers are shared by all worlds and fill in no set
  # order: once either overflows, any world may have lost contacts, so every world is
  # flagged. Constraint rows are per world: only the world past njmax lost rows.
  shared = nacon_in[0] > naconmax_in or ncollision_in[0] > naconmax_in
  if shared or nefc_in[worldid] > njmax_in:
    overflow_out[worldid] = True


def check_overflow(naconmax: int, njmax: int, nacon: wp.array, ncollision: wp.array, nefc: wp.array, overflow):
  """Sets ``overflow`` (N,) where this physics step dropped contacts or constraint rows;
  run after every substep (zero ``overflow`` once per env step)."""
  wp.launch(
    _check_overflow,
    dim=overflow.shape[0],
    inputs=[naconmax, njmax, nacon, ncollision, nefc],
    outputs=[overflow],
    device=overflow.device,
  )


@wp.kernel
def _finish_step(
  # Model:
  nq: int,
  nv: int,
  torso_z_adr: int,
  # Params (per world):
  max_episode_steps: wp.array(dtype=int),
  healthy_z_range: wp.array(dtype=wp.vec2),
  healthy_min_up: wp.array(dtype=float),
  terminate_when_unhealthy: wp.array(dtype=wp.bool),
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  overflow_in: wp.array(dtype=wp.bool),
  bad_action_in: wp.array(dtype=wp.bool),
  # In/out:
  reward_inout: wp.array(dtype=float),
  step_count_inout: wp.array(dtype=int),
  episode_return_inout: wp.array(dtype=float),
  # Out:
  terminated_out: wp.array(dtype=wp.bool),
  truncated_out: wp.array(dtype=wp.bool),
  nan_physics_out: wp.array(dtype=wp.bool),
  bad_out: wp.array(dtype=wp.bool),
  done_out: wp.array(dtype=wp.bool),
  any_done_out: wp.array(dtype=int),
  bad_resets_out: wp.array(dtype=int),
  fault_counts_out: wp.array(dtype=int),
  final_return_out: wp.array(dtype=float),
  final_length_out: wp.array(dtype=int),
):
  worldid = wp.tid()

  # A non-finite reward (a NaN per-world weight, say) is caught with the physics state.
  finite = wp.isfinite(reward_inout[worldid])
  for i in range(nq):
    if not wp.isfinite(qpos_in[worldid, i]):
      finite = False
  for i in range(nv):
    if not wp.isfinite(qvel_in[worldid, i]):
      finite = False
  overflow = overflow_in[worldid]
  bad_action = bad_action_in[worldid]
  bad = not finite or overflow or bad_action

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
  nan_physics_out[worldid] = not finite
  bad_out[worldid] = bad
  done_out[worldid] = done
  if done:
    any_done_out[0] = 1
    final_return_out[worldid] = ret
    final_length_out[worldid] = step
  if bad:
    wp.atomic_add(bad_resets_out, 0, 1)
  if not finite:
    wp.atomic_add(fault_counts_out, FAULT_NAN_PHYSICS, 1)
  if overflow:
    wp.atomic_add(fault_counts_out, FAULT_OVERFLOW, 1)
  if bad_action:
    wp.atomic_add(fault_counts_out, FAULT_BAD_ACTION, 1)


def finish_step(
  nq: int,
  nv: int,
  torso_z_adr: int,
  max_episode_steps: wp.array,
  healthy_z_range: wp.array,
  healthy_min_up: wp.array,
  terminate_when_unhealthy: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  overflow: wp.array,
  bad_action: wp.array,
  reward: wp.array,
  step_count: wp.array,
  episode_return: wp.array,
  terminated: wp.array,
  truncated: wp.array,
  nan_physics: wp.array,
  bad: wp.array,
  done: wp.array,
  any_done: wp.array,
  bad_resets: wp.array,
  fault_counts: wp.array,
  final_return: wp.array,
  final_length: wp.array,
):
  """Advances the episode counters and decides which worlds end this step.

  A world is bad when its qpos, qvel or reward is not finite (``nan_physics``), when its
  physics dropped contacts or constraint rows (``overflow``) or when its action was not
  finite (``bad_action``): its reward is zeroed, it ends as truncated, ``bad_resets[0]``
  counts it and ``fault_counts`` (NUM_FAULTS,) counts each of its faults. ``any_done[0]``
  is set to 1 if any world ends (zero it first); ``final_return`` and ``final_length`` are
  written where done.
  """
  wp.launch(
    _finish_step,
    dim=qpos.shape[0],
    inputs=[
      nq, nv, torso_z_adr, max_episode_steps, healthy_z_range, healthy_min_up, terminate_when_unhealthy,
      qpos, qvel, overflow, bad_action,
    ],
    outputs=[
      reward, step_count, episode_return, terminated, truncated, nan_physics, bad, done, any_done, bad_resets,
      fault_counts, final_return, final_length,
    ],
    device=qpos.device,
  )  # fmt: skip


@wp.kernel
def _begin_episode(
  # Model:
  robot: RobotLayout,
  home_qpos: wp.array(dtype=float),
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
  # Ant-v5's start: home + U(-s, s) on the robot's noised coordinates, qvel = s * N(0, 1).
  scale = reset_noise_scale[worldid]
  rng = rng_inout[worldid]
  for i in range(robot.nq):
    adr = robot.root_qposadr + i
    qpos_inout[worldid, adr] = home_qpos[adr]
  for i in range(robot.noise_nq):
    adr = robot.noise_qposadr + i
    qpos_inout[worldid, adr] = qpos_inout[worldid, adr] + scale * (2.0 * wp.randf(rng) - 1.0)
  for i in range(robot.nv):
    qvel_out[worldid, robot.root_dofadr + i] = scale * wp.randn(rng)
  rng_inout[worldid] = rng
  step_count_out[worldid] = 0
  episode_return_out[worldid] = 0.0


def begin_episode(
  robot: RobotLayout,
  home_qpos: wp.array,
  reset_noise_scale: wp.array,
  reset: wp.array,
  rng: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  step_count: wp.array,
  episode_return: wp.array,
):
  """Puts the robot of the worlds in ``reset`` at ``home_qpos`` (nq,) plus reset noise on its
  noised qpos, draws its qvel (after ``mujoco_warp.reset_data``, which set the rest of the
  world to qpos0) and zeroes their counters."""
  wp.launch(
    _begin_episode,
    dim=qpos.shape[0],
    inputs=[robot, home_qpos, reset_noise_scale, reset],
    outputs=[rng, qpos, qvel, step_count, episode_return],
    device=qpos.device,
  )
