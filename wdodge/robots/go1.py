"""Unitree Go1 from MuJoCo Menagerie: 12 position-servoed joints, actions move their targets
around the standing pose."""

from wdodge.robots.base import Robot
from wdodge.robots.camera import DepthCamera

GO1 = Robot(
  name="go1",
  asset="go1/go1.xml",
  root_body="trunk",
  frame_skip=10,
  healthy_z_range=(0.15, 0.6),
  reset_noise_scale=0.1,  # joints +-0.1 rad around home, qvel N(0, 0.1): it stays standing
  noise_root=False,
  action_scale=0.25,  # about forcerange / kp (23.7 / 100): the targets a servo can reach
  home_key="home",
  # At the head (the asset's "head" site is at x 0.3), looking forward, level.
  camera=DepthCamera(pos=(0.31, 0.0, 0.0), xyaxes=(0.0, -1.0, 0.0, 0.0, 0.0, 1.0)),
)
