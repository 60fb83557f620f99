"""Warp kernels of wdodge, each launched over every world at once.

What every task shares sits here (actions, episode bookkeeping, random streams, the
robot's own state); each task's own kernels sit in its subpackage (``dodgeball``,
``direction``). Robots need no kernels of their own: they are described by data
(``wdodge.robots``) that the shared kernels read through ``robot.RobotLayout``.

Every host function takes per-world parameters as arrays indexed by ``worldid`` and runs
unchanged on Warp's "cpu" device and on CUDA (inside or outside a captured graph).
"""
