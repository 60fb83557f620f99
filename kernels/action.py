"""Actions into ``d.ctrl`` through the robot's action map, clamped to the control range of the
actuators that MuJoCo clamps (``ctrllimited``); non-finite ones flagged."""

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def _apply_action(
  # Model:
  actuator_ctrllimited: wp.array(dtype=wp.bool),
  actuator_ctrlrange: wp.array2d(dtype=wp.vec2),
  action_offset: wp.array(dtype=float),
  action_scale: wp.array(dtype=float),
  # In:
  action_in: wp.array2d(dtype=float),
  # Data out:
  ctrl_out: wp.array2d(dtype=float),
  # Out:
  bad_action_out: wp.array(dtype=wp.bool),
):
  worldid, actid = wp.tid()
  a = action_in[worldid, actid]
  if not wp.isfinite(a):
    # clamp(NaN) is a bound, which would pass for a real command: zero it and flag the world.
    bad_action_out[worldid] = True
    a = 0.0
  ctrl = action_offset[actid] + action_scale[actid] * a
  # An unlimited actuator's ctrlrange is (0, 0) by default: clamping it would silence it.
  if actuator_ctrllimited[actid]:
    ctrlrange = actuator_ctrlrange[worldid % actuator_ctrlrange.shape[0], actid]
    ctrl = wp.clamp(ctrl, ctrlrange[0], ctrlrange[1])
  ctrl_out[worldid, actid] = ctrl


def apply_action(
  actuator_ctrllimited: wp.array,
  actuator_ctrlrange: wp.array,
  action_offset: wp.array,
  action_scale: wp.array,
  action: wp.array,
  ctrl: wp.array,
  bad_action: wp.array,
):
  """ctrl = offset + scale * action for every world and actuator (the robot's action map:
  offset 0 and scale 1 for torque motors, the home pose and a range in rad for position
  servos), clamped to ctrlrange where ``actuator_ctrllimited`` (as MuJoCo clamps); a
  non-finite action entry becomes 0 and sets ``bad_action`` of its world (zero it first)."""
  wp.launch(
    _apply_action,
    dim=ctrl.shape,
    inputs=[actuator_ctrllimited, actuator_ctrlrange, action_offset, action_scale, action],
    outputs=[ctrl, bad_action],
    device=ctrl.device,
  )
