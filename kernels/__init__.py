"""Warp kernels of wdodge, each launched over every world at once.

What every task shares sits here (actions, episode bookkeeping, random streams, the
robot's own state); each task's own kernels sit in its subpackage (``dodgeball``,
``direction``). Robots need no kernels of their own: they are described by data
(``wdodge.robots``) that the shared kernels read through ``robot.RobotLayout``.

Every host function takes per-world parameters as arrays indexed by ``worldid`` and runs
unchanged on Warp's "cpu" device and on CUDA (inside or outside a captured graph).

One argument style, mujoco_warp's: a kernel's parameters are flat and grouped under
``# Model:``, ``# Params (per world):``, ``# In:``, ``# In/out:`` and ``# Out:`` comments (with
``_in`` / ``_out`` suffixes), and its host function takes them in the same order. Arrays that
travel together through several kernels or stand for one role are a ``wp.struct``
(``robot.RobotLayout``, ``episode.Episode``, ``episode.Faults``, ``episode.EpisodeRule``,
``dodgeball.respawn.Shots``), so that one role's array cannot be passed in another's place;
mujoco-warp's own buffers (``d.contact.*``) are passed flat, as mujoco-warp passes them.
"""
