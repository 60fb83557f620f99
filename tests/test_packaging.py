"""An installed wheel carries the kernels, the MJCF and the training scripts, and loads the
models by package resource from any working directory."""

import os
import pathlib
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> pathlib.Path:
  out = tmp_path_factory.mktemp("wheel")
  subprocess.run(
    [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(out), str(ROOT)],
    check=True,
  )
  (path,) = out.glob("wdodge-*.whl")
  return path


def test_wheel_contains_kernels_mjcf_and_train(wheel):
  names = set(zipfile.ZipFile(wheel).namelist())
  kernels = ("action", "episode", "rng", "robot", "dodgeball/respawn", "dodgeball/hits", "dodgeball/observe",
             "direction/goals", "direction/reward", "direction/observe")  # fmt: skip
  for kernel in kernels:
    assert f"wdodge/kernels/{kernel}.py" in names
  assert {"wdodge/mjcf/ant.xml", "wdodge/mjcf/go1/go1.xml", "wdodge/mjcf/go1/LICENSE", "wdodge/robots/go1.py"} <= names
  assert "wdodge/train/__init__.py" in names
  meshes = {f"wdodge/mjcf/go1/assets/{mesh}.stl" for mesh in ("trunk", "hip", "thigh", "thigh_mirror", "calf")}
  assert meshes <= names


def source_packages() -> set[str]:
  """Every package folder of the source, as the wheel's path (the top-level folders mapped into wdodge)."""
  folders = {"wdodge": "wdodge", "wdodge/kernels": "kernels", "wdodge/mjcf": "mjcf", "wdodge/train": "train"}
  found = set()
  for inside, folder in folders.items():
    for path, _, files in os.walk(ROOT / folder):  # not into wdodge/'s development links to the folders
      if "__init__.py" in files:
        found.add(str(pathlib.PurePosixPath(inside, pathlib.Path(path).relative_to(ROOT / folder))))
  return found


def test_wheel_holds_every_package_of_the_source(wheel):
  """A new package folder (kernels/<task>/, say) ships with no list to edit (setup.py finds it)."""
  names = set(zipfile.ZipFile(wheel).namelist())
  packages = source_packages()
  assert {"wdodge/envs", "wdodge/kernels/dodgeball", "wdodge/kernels/direction", "wdodge/train"} <= packages
  assert {p for p in packages if f"{p}/__init__.py" not in names} == set()


def test_installed_wheel_loads_models_outside_the_repo(wheel, tmp_path):
  target = tmp_path / "site"
  with zipfile.ZipFile(wheel) as archive:
    archive.extractall(target)  # a wheel is a zip of the installed tree
  script = (
    "import wdodge, wdodge.models as m, wdodge.robots as r, wdodge.kernels.dodgeball.respawn;"
    f"assert wdodge.__file__.startswith({str(target)!r}), wdodge.__file__;"
    "print(m.scene(r.get('ant'), ball_radius=0.2).ngeom, m.scene(r.get('ant')).nq,"
    " m.scene(r.get('go1'), ball_radius=0.2).ngeom)"
  )
  result = subprocess.run(
    [sys.executable, "-c", script],
    cwd=tmp_path,
    env={"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"},
    capture_output=True,
    text=True,
    check=True,
  )
  assert result.stdout.split() == ["15", "15", "57"]
