"""ROS packages for Drake's parser: our shipped models and the user's local folders.

Private: :mod:`drake_collab.drake.robot` re-exports :func:`register_package` and
:func:`models_path`; :mod:`drake_collab.schema.cell` uses them for the files a user's
cell comes from, without importing the robot module.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap

from drake_collab.exceptions import RobotModelError

__all__ = [
    "MODELS_PACKAGE",
    "models_path",
    "package_folders",
    "register_package",
    "register_packages",
]

MODELS_PACKAGE = "drake_collab_models"


def models_path() -> Path:
    """The folder of the shipped models (the ``drake_collab_models`` package)."""
    return Path(str(resources.files(MODELS_PACKAGE)))


def register_package(package_map: PackageMap, name: str, path: str | Path) -> None:
    """Register a local ROS package folder ``path`` under ``name``.

    Drake's default package map already knows some names (``drake_models``) as
    remote archives that cannot be downloaded offline; a local folder given
    here replaces such an entry instead of failing.
    """
    path = Path(path)
    if not path.is_dir():
        raise RobotModelError(f"package '{name}': {path} is not a folder")
    if package_map.Contains(name):
        # Never GetPath() here: for a remote entry it would start a download.
        package_map.Remove(name)
    package_map.Add(name, path)


def register_packages(
    package_map: PackageMap, packages: Mapping[str, str | Path] | None = None
) -> None:
    """Register our ``drake_collab_models`` and every ``packages`` entry (name → local folder)."""
    register_package(package_map, MODELS_PACKAGE, models_path())
    for name, path in (packages or {}).items():
        register_package(package_map, name, path)


def package_folders(packages: Mapping[str, str | Path] | None = None) -> dict[str, Path]:
    """The local folders :func:`register_packages` registers, package name → folder."""
    folders = {MODELS_PACKAGE: models_path()}
    folders.update({str(name): Path(path) for name, path in (packages or {}).items()})
    return folders
