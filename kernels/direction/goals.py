"""Goal directions g: a uniform unit vector per world, resampled every goal_period steps."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _sample_goals(
  # Params (per world):
  goal_period: wp.array(dtype=int),
  # In:
  step_count_in: wp.array(dtype=int),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  # Out:
  goal_out: wp.array(dtype=wp.vec2),
):
  worldid = wp.tid()
  period = goal_period[worldid]
  if period <= 0 or step_count_in[worldid] % period != 0:  # a raw write of 0 must not divide by zero
    return
  rng = rng_inout[worldid]
  angle = wp.randf(rng) * 2.0 * wp.pi
  rng_inout[worldid] = rng
  goal_out[worldid] = wp.vec2(wp.cos(angle), wp.sin(angle))


def sample_goals(goal_period: wp.array, step_count: wp.array, rng: wp.array, goal: wp.array):
  """Draws a uniform unit direction where ``step_count`` is a multiple of ``goal_period``
  (so at every episode start, whose step count is 0)."""
  wp.launch(_sample_goals, dim=goal.shape[0], inputs=[goal_period, step_count], outputs=[rng, goal], device=goal.device)
