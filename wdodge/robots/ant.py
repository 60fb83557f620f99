"""Gymnasium's Ant-v5 ant: 8 torque-controlled hinges, actions are the motor commands."""

from wdodge.robots.base import Robot
from wdodge.robots.camera import DepthCamera

ANT = Robot(
  name="ant",
  asset="ant.xml",
  root_body="torso",
  frame_skip=5,
  healthy_z_range=(0.2, 1.0),
  reset_noise_scale=0.1,
  noise_root=True,
  # On the torso sphere's front (radius 0.25), looking along +x, level with the torso.
  camera=DepthCamera(pos=(0.26, 0.0, 0.0), xyaxes=(0.0, -1.0, 0.0, 0.0, 0.0, 1.0)),
)
