"""The packages: wdodge's own and, mapped into it, the top-level folders the design card keeps
beside it (an installed wheel finds them by import, never by a working-directory path). Every
package under them is found, so a new kernels/<task>/ ships with no edit here; pyproject.toml's
packages.find could not give a folder another package name."""

from setuptools import find_packages, setup

MAPPED = {"wdodge.kernels": "kernels", "wdodge.mjcf": "mjcf", "wdodge.train": "train"}


def packages() -> list[str]:
  own = find_packages(include=["wdodge", "wdodge.*"], exclude=[f"{name}*" for name in MAPPED])
  mapped = [f"{name}.{sub}" for name, folder in MAPPED.items() for sub in find_packages(folder)]
  return sorted([*own, *MAPPED, *mapped])


setup(packages=packages(), package_dir={"wdodge": "wdodge", **MAPPED})
