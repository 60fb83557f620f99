"""Unitree Go1 from MuJoCo Menagerie: 12 position-servoed joints, actions move their targets
around the standing pose."""

from wdodge.robots.base import Robot

GO1 = Robot(
  name="go1",
  asset="go1/go1.xml",
  root_body="trunk",
  frame_skip=10,
  healthy_z_range=(0.15, 0.6),
  reset_noise_scale=0.05,
  noise_root=False,
  action_scale=0.5,
  home_key="home",
)
