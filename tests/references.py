"""NumPy (or torch) references that several kernel and env tests compare against."""


def up_z(quat):
  """z of a body's up axis in the world: the rotation matrix of each row's quaternion
  (w, x, y, z), not assumed unit, times (0, 0, 1). Rows of an (N, 4) array or tensor."""
  w, x, y, z = (quat[:, i] for i in range(4))
  return (w * w - x * x - y * y + z * z) / (w * w + x * x + y * y + z * z)
