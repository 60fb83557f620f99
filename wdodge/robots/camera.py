"""A robot's depth camera, as data: where it sits on the robot and what it sees.

The camera joins the model when a task builds its scene (``mount``), so a robot's MJCF
stays as its source ships it. MuJoCo's camera convention: it looks along its frame's -z,
with +y up in the image; ``xyaxes`` gives the frame's x and y axes in the body's frame.
"""

import dataclasses
import math

import mujoco

from wdodge.checks import check, is_finite, is_int, plain_fields

CAMERA_NAME = "depth_camera"
"""The camera's name in the built model (a robot's own cameras keep theirs)."""
MAX_RESOLUTION = 512  # pixels a side: past it, one frame of 8,192 worlds passes 8 GiB
MAX_FAR = 1000.0  # m


@dataclasses.dataclass(frozen=True)
class DepthCamera:
  """A head-mounted depth camera: pinhole, planar depth (distance along its optical axis)."""

  pos: tuple[float, float, float]
  """Position (m) in the frame of ``body``: ahead of the robot's own geoms, which it would
  otherwise see from inside (a ray from inside a geom passes through it)."""
  xyaxes: tuple[float, float, float, float, float, float]
  """The camera frame's x (image right) and y (image up) axes in the body's frame; it
  looks along x cross y's opposite. (0, -1, 0, 0, 0, 1) looks along the body's +x, level."""
  fovy: float = 90.0
  """Vertical field of view (degrees), in (0, 180)."""
  resolution: tuple[int, int] = (32, 32)
  """Image (width, height) in pixels, each in [1, MAX_RESOLUTION]."""
  near: float = 0.05
  """Nearest depth (m) it reads: anything closer reads ``near``."""
  far: float = 10.0
  """Farthest depth (m): nothing is seen beyond, and a ray that meets nothing reads ``far``."""
  body: str | None = None
  """The body it is fixed to; None: the robot's root body."""

  def __post_init__(self):
    plain_fields(self)
    vector = lambda value, size: isinstance(value, tuple) and len(value) == size and all(map(is_finite, value))
    check(vector(self.pos, 3), "camera.pos", "3 finite numbers (m)", self.pos)
    check(vector(self.xyaxes, 6), "camera.xyaxes", "6 finite numbers (the x and y axes)", self.xyaxes)
    x, y = self.xyaxes[:3], self.xyaxes[3:]
    cross = (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2], x[0] * y[1] - x[1] * y[0])
    check(math.hypot(*cross) > 1e-6, "camera.xyaxes", "two non-parallel, non-zero axes", self.xyaxes)
    check(is_finite(self.fovy) and 0.0 < self.fovy < 180.0, "camera.fovy", "a number of degrees in (0, 180)", self.fovy)
    check_resolution("camera.resolution", self.resolution)
    check(is_finite(self.near) and self.near > 0.0, "camera.near", "a finite number > 0 (m)", self.near)
    check(is_finite(self.far) and self.near < self.far <= MAX_FAR, "camera.far", f"in (near, {MAX_FAR:g}] (m)",
          self.far)  # fmt: skip
    check(self.body is None or isinstance(self.body, str), "camera.body", "a body name or None", self.body)

  def mount(self, spec: mujoco.MjSpec, root_body: str) -> None:
    """Adds the camera, named CAMERA_NAME, to ``spec`` on ``body`` (or ``root_body``)."""
    name = self.body or root_body
    body = spec.body(name)
    check(body is not None, "camera.body", "a body of the robot's asset", name)
    width, height = self.resolution
    camera = body.add_camera(name=CAMERA_NAME, pos=list(self.pos), fovy=self.fovy, resolution=[width, height])
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = list(self.xyaxes)


def check_resolution(name: str, value) -> None:
  ok = isinstance(value, tuple) and len(value) == 2 and all(is_int(v) and 1 <= v <= MAX_RESOLUTION for v in value)
  check(ok, name, f"(width, height), two ints in [1, {MAX_RESOLUTION}]", value)
