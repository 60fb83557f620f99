"""The OpenGL context MuJoCo renders in, chosen and checked once per process.

MuJoCo picks its context from ``MUJOCO_GL`` when it is imported: GLFW, which needs a
display, where the variable is unset. On a machine without one the first renderer raises
a FatalError and a second one aborts the process (a recursive static initialisation in
MuJoCo's C++). ``ensure`` opens one small renderer per process and keeps the outcome:
every later call returns it or raises the same NoOpenGL. Where ``MUJOCO_GL`` is unset and
there is no display, it renders headless through EGL, else OSMesa, where their libraries
are installed.
"""

import ctypes.util
import os
import sys

import mujoco

VALUES = ("egl", "osmesa", "glfw")  # the MUJOCO_GL values of Linux's contexts
_HEADLESS = (("egl", "EGL"), ("osmesa", "OSMesa"))  # MUJOCO_GL value, its library
_outcome: str | Exception | None = None  # the backend, or why there is none


class NoOpenGL(RuntimeError):
  """This machine cannot render: no OpenGL context (MUJOCO_GL unset or its library missing)."""


def ensure() -> str:
  """The OpenGL backend renderers use here ("egl", "osmesa", "glfw" or MUJOCO_GL's value);
  raises NoOpenGL, naming MUJOCO_GL and its values, where none works (the same error on
  every call: a failed context is never tried again)."""
  global _outcome
  if _outcome is None:
    try:
      _outcome = _choose()
    except NoOpenGL as error:
      _outcome = error
  if isinstance(_outcome, Exception):
    raise _outcome
  return _outcome


def _choose() -> str:
  asked = os.environ.get("MUJOCO_GL", "").strip().lower()
  display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
  if asked or display or not sys.platform.startswith("linux"):
    _probe(asked or "glfw", f"MUJOCO_GL={asked}" if asked else "MUJOCO_GL is unset")
    return asked or "glfw"
  # PyOpenGL keeps the platform of PYOPENGL_PLATFORM (a parent that imported mujoco with
  # MUJOCO_GL=osmesa leaves it set): the other backend cannot load beside it.
  platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
  for name, library in _HEADLESS:
    if platform in (name, "") and ctypes.util.find_library(library) is not None:
      # One try only: PyOpenGL keeps the platform it was first imported with.
      _use(name)
      _probe(name, f"MUJOCO_GL is unset and there is no display; {name} was chosen, as lib{library} is installed")
      return name
  _probe("glfw", "MUJOCO_GL is unset, and neither libEGL nor libOSMesa is installed")
  return "glfw"


def _use(name: str) -> None:
  """Makes mujoco.Renderer open ``name``'s context (what MUJOCO_GL=name at import would do)."""
  from mujoco.rendering.classic import gl_context  # noqa: PLC0415  (the module mujoco.Renderer reads)

  try:
    module = __import__(f"mujoco.{name}", fromlist=["GLContext"])
  except (ImportError, OSError, AttributeError) as error:
    raise _no_gl(f"MUJOCO_GL is unset and there is no display; {name} cannot be loaded", error) from None
  gl_context.GLContext = module.GLContext


def _probe(name: str, why: str) -> None:
  try:
    mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 8, 8).close()
  except Exception as error:  # mujoco raises FatalError, RuntimeError or a GL error, by backend
    raise _no_gl(f"{why}, and {name} opened no context", error) from None


def _no_gl(why: str, error: Exception) -> NoOpenGL:
  return NoOpenGL(f"rendering needs an OpenGL context: set MUJOCO_GL=egl (GPU) or osmesa (CPU, libosmesa6), or glfw "
                  f"with a display, before Python starts (MUJOCO_GL takes {', '.join(VALUES)}); {why} "
                  f"({type(error).__name__}: {error})")  # fmt: skip
