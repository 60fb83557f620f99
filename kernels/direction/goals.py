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


@wp.kernel
def _sample_commands(
  # Params (per world):
  command_period: wp.array(dtype=int),
  command_period_spread: wp.array(dtype=int),
  command_speed: wp.array(dtype=float),
  command_speed_spread: wp.array(dtype=float),
  stop_probability: wp.array(dtype=float),
  # In:
  step_count_in: wp.array(dtype=int),
  # In/out:
  rng_inout: wp.array(dtype=wp.uint32),
  next_command_inout: wp.array(dtype=int),
  # Out:
  command_out: wp.array(dtype=wp.vec2),
):
  worldid = wp.tid()
  step = step_count_in[worldid]
  if step != 0 and step < next_command_inout[worldid]:
    return
  rng = rng_inout[worldid]
  angle = wp.randf(rng) * 2.0 * wp.pi
  speed = command_speed[worldid] + wp.randf(rng) * command_speed_spread[worldid]
  if wp.randf(rng) < stop_probability[worldid]:
    speed = 0.0
  spread = wp.max(command_period_spread[worldid], 0)
  # randf is in [0, 1): the hold is uniform over period .. period + spread steps.
  hold = command_period[worldid] + wp.min(int(wp.randf(rng) * float(spread + 1)), spread)
  rng_inout[worldid] = rng
  next_command_inout[worldid] = step + wp.max(hold, 1)  # a raw write of 0 must not resample every step forever
  command_out[worldid] = speed * wp.vec2(wp.cos(angle), wp.sin(angle))


def sample_commands(params: dict, step_count: wp.array, rng: wp.array, next_command: wp.array, command: wp.array):
  """Draws a velocity command where a world's episode starts or its hold ends: a uniform
  bearing, a speed uniform in [command_speed, command_speed + spread] (0 with probability
  stop_probability), held for a number of steps uniform in [command_period, + spread]."""
  names = ("command_period", "command_period_spread", "command_speed", "command_speed_spread", "stop_probability")
  wp.launch(
    _sample_commands,
    dim=command.shape[0],
    inputs=[*(params[name] for name in names), step_count],
    outputs=[rng, next_command, command],
    device=command.device,
  )
