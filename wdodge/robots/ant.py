"""Gymnasium's Ant-v5 ant: 8 torque-controlled hinges, actions are the motor commands."""

from wdodge.robots.base import Robot

ANT = Robot(
  name="ant",
  asset="ant.xml",
  root_body="torso",
  frame_skip=5,
  healthy_z_range=(0.2, 1.0),
  reset_noise_scale=0.1,
  noise_root=True,
)
