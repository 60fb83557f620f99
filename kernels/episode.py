"""Episode bookkeeping shared by every task: counters, the fault checks (NaN, overflow, a world that
leaves the scene), done flags."""

import warp as wp

from wdodge.kernels.robot import RobotLayout

wp.set_module_options({"enable_backward": False})


# Indices of fault_counts: why a world was reset as bad.
FAULT_NAN_PHYSICS, FAULT_OVERFLOW, FAULT_BAD_ACTION = 0, 1, 2
FAULT_OUT_OF_SCENE, FAULT_BAD_QUATERNION, FAULT_TOO_FAST = 3, 4, 5
NUM_FAULTS = 6
# The squared norms of the quaternions a step accepts. Before the physics: any finite one
# that has a direction (the reset noise of Ant-v5 leaves them off unit; the physics
# normalises them), not one of norm ~0, which MuJoCo would replace by the identity. After
# it: unit, but for float32 rounding (~1e-7).
QUATERNION_NORM2_BEFORE = (1e-6, float("inf"))
QUATERNION_NORM2_AFTER = (1.0 - 1e-3, 1.0 + 1e-3)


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
def _check_quaternions(
  # Model:
  quat_adr: wp.array(dtype=int),
  norm2_range: wp.vec2,
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  # Out:
  bad_quaternion_out: wp.array(dtype=wp.bool),
):
  worldid, quatid = wp.tid()
  adr = quat_adr[quatid]
  norm2 = float(0.0)
  for i in range(4):
    norm2 += qpos_in[worldid, adr + i] * qpos_in[worldid, adr + i]
  # Written so that a NaN fails it too.
  if not (norm2 >= norm2_range[0] and norm2 <= norm2_range[1]):
    bad_quaternion_out[worldid] = True


def check_quaternions(quat_adr: wp.array, norm2_range: tuple[float, float], qpos: wp.array, bad_quaternion: wp.array):
  """Sets ``bad_quaternion`` (N,) where a quaternion of qpos (at the addresses ``quat_adr``:
  every free and ball joint's) is non-finite or has a squared norm outside ``norm2_range``
  (QUATERNION_NORM2_BEFORE, run before the physics, which would normalise a NaN or zero one
  into a unit one and hide it; QUATERNION_NORM2_AFTER after it)."""
  if quat_adr.shape[0] == 0:
    return
  wp.launch(
    _check_quaternions,
    dim=(qpos.shape[0], quat_adr.shape[0]),
    inputs=[quat_adr, wp.vec2(*norm2_range), qpos],
    outputs=[bad_quaternion],
    device=qpos.device,
  )


@wp.kernel
def _check_scene(
  # Model:
  robot: RobotLayout,
  # Scene bounds:
  half_width: float,
  z_range: wp.vec2,
  max_qvel: float,
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  # Out:
  out_of_scene_out: wp.array(dtype=wp.bool),
  too_fast_out: wp.array(dtype=wp.bool),
):
  worldid = wp.tid()
  x = qpos_in[worldid, robot.root_qposadr]
  y = qpos_in[worldid, robot.root_qposadr + 1]
  z = qpos_in[worldid, robot.root_qposadr + 2]
  # Comparisons with NaN are False: a non-finite state is nan_physics, not these.
  out_of_scene_out[worldid] = wp.abs(x) > half_width or wp.abs(y) > half_width or z < z_range[0] or z > z_range[1]
  too_fast = bool(False)
  for i in range(robot.nv):
    if wp.abs(qvel_in[worldid, robot.root_dofadr + i]) > max_qvel:
      too_fast = True
  too_fast_out[worldid] = too_fast


def check_scene(
  robot: RobotLayout,
  half_width: float,
  z_range: tuple[float, float],
  max_qvel: float,
  qpos: wp.array,
  qvel: wp.array,
  out_of_scene: wp.array,
  too_fast: wp.array,
):
  """Sets ``out_of_scene`` (N,) where the robot's root (x, y, z) is past ``half_width`` in x
  or y or outside ``z_range``, and ``too_fast`` (N,) where any of the robot's qvel entries is
  past ``max_qvel`` in magnitude (a ball shot faster is no fault); clears both elsewhere."""
  wp.launch(
    _check_scene,
    dim=qpos.shape[0],
    inputs=[robot, half_width, wp.vec2(*z_range), max_qvel, qpos, qvel],
    outputs=[out_of_scene, too_fast],
    device=qpos.device,
  )


@wp.struct
class EpisodeRule:
  """When episodes end, per world (N,) each: the step limit and the health rule."""

  max_episode_steps: wp.array(dtype=int)
  healthy_z_range: wp.array(dtype=wp.vec2)  # root heights counted as healthy
  healthy_min_up: wp.array(dtype=float)  # lowest z of the root's up axis counted as healthy
  terminate_when_unhealthy: wp.array(dtype=wp.bool)


@wp.func
def is_healthy(rule: EpisodeRule, qpos: wp.array2d(dtype=float), root_z_adr: int, worldid: int) -> bool:
  """The health rule: the root's height within healthy_z_range and the z of its up axis at
  least healthy_min_up (False for a non-finite state)."""
  z = qpos[worldid, root_z_adr]
  z_range = rule.healthy_z_range[worldid]
  # The free joint's quaternion (w, x, y, z) follows the root position; the z component of
  # the root's up axis is 1 - 2 (x^2 + y^2): 1 upright, -1 upside down.
  qx = qpos[worldid, root_z_adr + 2]
  qy = qpos[worldid, root_z_adr + 3]
  up = 1.0 - 2.0 * (qx * qx + qy * qy)
  return z >= z_range[0] and z <= z_range[1] and up >= rule.healthy_min_up[worldid]


@wp.struct
class Episode:
  """Each world's episode (N,) and what this step did to it.

  step_count, episode_return: the open episode's steps and return (in/out).
  terminated, truncated, done: how the step ended it (out).
  final_return, final_length: the ended episode's return and length (out where done).
  any_done: (1,) set to 1 if any world ended (zero it first).
  """

  step_count: wp.array(dtype=int)
  episode_return: wp.array(dtype=float)
  terminated: wp.array(dtype=wp.bool)
  truncated: wp.array(dtype=wp.bool)
  done: wp.array(dtype=wp.bool)
  final_return: wp.array(dtype=float)
  final_length: wp.array(dtype=int)
  any_done: wp.array(dtype=int)


# What of an Episode a later step reads back: the env state get_state() copies.
EPISODE_STATE = ("step_count", "episode_return")


@wp.struct
class Faults:
  """Why worlds are bad this step (N,) each, and counts over all worlds.

  overflow, bad_action, out_of_scene, bad_quaternion, too_fast: set by the step's earlier
  kernels (in).
  nan_physics: qpos, qvel or reward not finite; bad: any fault (out).
  bad_resets (1,), counts (NUM_FAULTS,): bad worlds, and each fault, summed (in/out).
  """

  overflow: wp.array(dtype=wp.bool)
  bad_action: wp.array(dtype=wp.bool)
  out_of_scene: wp.array(dtype=wp.bool)
  bad_quaternion: wp.array(dtype=wp.bool)
  too_fast: wp.array(dtype=wp.bool)
  nan_physics: wp.array(dtype=wp.bool)
  bad: wp.array(dtype=wp.bool)
  bad_resets: wp.array(dtype=int)
  counts: wp.array(dtype=int)


@wp.kernel
def _finish_step(
  # Model:
  nq: int,
  nv: int,
  root_z_adr: int,
  # Params (per world):
  rule: EpisodeRule,
  # Data in:
  qpos_in: wp.array2d(dtype=float),
  qvel_in: wp.array2d(dtype=float),
  # In/out:
  reward_inout: wp.array(dtype=float),
  episode: Episode,
  faults: Faults,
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
  overflow = faults.overflow[worldid]
  bad_action = faults.bad_action[worldid]
  left = faults.out_of_scene[worldid] or faults.bad_quaternion[worldid] or faults.too_fast[worldid]
  bad = not finite or overflow or bad_action or left

  if bad:
    reward_inout[worldid] = 0.0
  step = episode.step_count[worldid] + 1
  ret = episode.episode_return[worldid] + reward_inout[worldid]
  episode.step_count[worldid] = step
  episode.episode_return[worldid] = ret

  unhealthy = not is_healthy(rule, qpos_in, root_z_adr, worldid)
  terminated = not bad and rule.terminate_when_unhealthy[worldid] and unhealthy
  # A bad world ends as truncated: its end says nothing about the policy's value.
  truncated = not terminated and (bad or step >= rule.max_episode_steps[worldid])
  done = terminated or truncated

  episode.terminated[worldid] = terminated
  episode.truncated[worldid] = truncated
  episode.done[worldid] = done
  faults.nan_physics[worldid] = not finite
  faults.bad[worldid] = bad
  if done:
    episode.any_done[0] = 1
    episode.final_return[worldid] = ret
    episode.final_length[worldid] = step
  if bad:
    wp.atomic_add(faults.bad_resets, 0, 1)
  if not finite:
    wp.atomic_add(faults.counts, FAULT_NAN_PHYSICS, 1)
  if overflow:
    wp.atomic_add(faults.counts, FAULT_OVERFLOW, 1)
  if bad_action:
    wp.atomic_add(faults.counts, FAULT_BAD_ACTION, 1)
  if faults.out_of_scene[worldid]:
    wp.atomic_add(faults.counts, FAULT_OUT_OF_SCENE, 1)
  if faults.bad_quaternion[worldid]:
    wp.atomic_add(faults.counts, FAULT_BAD_QUATERNION, 1)
  if faults.too_fast[worldid]:
    wp.atomic_add(faults.counts, FAULT_TOO_FAST, 1)


def finish_step(
  nq: int,
  nv: int,
  root_z_adr: int,
  rule: EpisodeRule,
  qpos: wp.array,
  qvel: wp.array,
  reward: wp.array,
  episode: Episode,
  faults: Faults,
):
  """Advances the episode counters and decides which worlds end this step.

  A world is bad when its qpos, qvel or reward is not finite (``faults.nan_physics``), when
  its physics dropped contacts or constraint rows (``faults.overflow``), when its action
  was not finite (``faults.bad_action``) or when it left the scene (``faults.out_of_scene``,
  ``bad_quaternion``, ``too_fast``): its reward is zeroed, it ends as truncated and
  ``faults.bad_resets`` and ``faults.counts`` count it. Grouped in structs, the arrays of
  one role cannot be passed in the place of another's.
  """
  wp.launch(
    _finish_step,
    dim=qpos.shape[0],
    inputs=[nq, nv, root_z_adr, rule, qpos, qvel],
    outputs=[reward, episode, faults],
    device=qpos.device,
  )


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
  episode_out: Episode,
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
  episode_out.step_count[worldid] = 0
  episode_out.episode_return[worldid] = 0.0


def begin_episode(
  robot: RobotLayout,
  home_qpos: wp.array,
  reset_noise_scale: wp.array,
  reset: wp.array,
  rng: wp.array,
  qpos: wp.array,
  qvel: wp.array,
  episode: Episode,
):
  """Puts the robot of the worlds in ``reset`` at ``home_qpos`` (nq,) plus reset noise on its
  noised qpos, draws its qvel (after ``mujoco_warp.reset_data``, which set the rest of the
  world to qpos0) and zeroes their episode's step count and return."""
  wp.launch(
    _begin_episode,
    dim=qpos.shape[0],
    inputs=[robot, home_qpos, reset_noise_scale, reset],
    outputs=[rng, qpos, qvel, episode],
    device=qpos.device,
  )


@wp.kernel
def _carry_obs(
  # In:
  done_in: wp.array(dtype=wp.bool),
  bad_in: wp.array(dtype=wp.bool),
  obs_in: wp.array2d(dtype=float),
  # Out:
  final_obs_out: wp.array2d(dtype=float),
):
  worldid, i = wp.tid()
  if bad_in[worldid]:
    final_obs_out[worldid, i] = 0.0
  elif not done_in[worldid]:
    final_obs_out[worldid, i] = obs_in[worldid, i]


def carry_obs(done: wp.array, bad: wp.array, obs: wp.array, final_obs: wp.array):
  """Copies ``obs`` into ``final_obs`` (N, obs_size) in the worlds not ``done``: there the
  step's successor obs is the one returned, shots of this step included. Zeroes it in the
  ``bad`` worlds: their last obs was read from a NaN or dropped-contact state, and a learner
  that bootstraps from final_obs would carry its NaN into the critic."""
  wp.launch(_carry_obs, dim=obs.shape, inputs=[done, bad, obs], outputs=[final_obs], device=obs.device)
