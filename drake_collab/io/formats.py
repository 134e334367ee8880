"""Load a demonstration or workspace points from any supported file, chosen by its suffix.

* ``.npz``: a demo (:func:`~drake_collab.io.load_demo_npz`) or points (key ``points``);
* ``.csv``: a Motive export (recognised by its ``Format Version`` first line; the
  legacy OptiTrack 1.1 format is recognised and refused), else the project's demo
  CSV (:func:`~drake_collab.io.load_demo_csv`) or points CSV ``x,y[,z]``;
* ``.c3d``: two markers (a demo) or one marker (points).

This is the only module of ``drake_collab.io`` that imports the format modules; none
of them imports it, so there is no import cycle.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.io._common import (
    PathLike,
    check_different_bodies,
    check_flag,
    check_not_a_bad_link,
    demo_checks_units,
    looks_like_motive,
    sniff_first_line,
)
from drake_collab.io.c3d import load_c3d
from drake_collab.io.motive import load_demo_motive, plausible_demo, read_motive_csv
from drake_collab.io.tabular import load_demo_csv, load_demo_npz
from drake_collab.io.tabular import load_points as load_table_points
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import Trajectory

__all__ = ["is_motive_export", "load_demo", "load_points"]

_DEMO_SUFFIXES = ".npz, .csv or .c3d"


def is_motive_export(path: PathLike) -> bool:
    """True when ``path`` is a Motive CSV export (or legacy OptiTrack file), by its first line."""
    path = Path(path)
    check_not_a_bad_link(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    return looks_like_motive(sniff_first_line(path))


# The old private name, still imported by cli.py.
_is_motive = is_motive_export


def load_demo(
    path: PathLike,
    *,
    human: str | None = None,
    robot: str | None = None,
    max_gap: float = 0.1,
    name: str | None = None,
    check_plausible: bool = True,
) -> CollaborativeDemo:
    """Load a demonstration, choosing the reader from the file.

    Args:
        path: ``.npz`` (:func:`~drake_collab.io.load_demo_npz`), ``.csv`` (a Motive
            export, or :func:`~drake_collab.io.load_demo_csv`) or ``.c3d``.
        human, robot: for Motive and C3D files, the two bodies (Motive rigid bodies,
            skeleton bones or markers; C3D marker labels); they must differ.
        max_gap: longest occlusion filled in Motive and C3D files [s] (time between
            valid samples).
        name: the demo's name (default: the file's own, or its stem).
        check_plausible: for Motive and C3D files, refuse hands that do not move like a
            person's in metres (wrong units?); pass False if the data are right.
    """
    path = Path(path)
    check_flag(check_plausible, "check_plausible")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        demo = load_demo_npz(path)
        return demo if name is None else dataclasses.replace(demo, name=name)
    if suffix == ".csv":
        if not is_motive_export(path):
            return load_demo_csv(path, name=name)
        if human is None or robot is None:
            read_motive_csv(path)  # a legacy or broken export says so first
            raise InvalidInputError(
                f"{path} is a Motive export: pass human= and robot= (rigid bodies, skeleton "
                "bones or markers)"
            )
        return load_demo_motive(
            path,
            human=human,
            robot=robot,
            max_gap=max_gap,
            name=name,
            check_plausible=check_plausible,
        )
    if suffix == ".c3d":
        if human is None or robot is None:
            raise InvalidInputError(f"{path} is a C3D file: pass human= and robot= marker names")
        check_different_bodies(human, robot, what="marker")
        with demo_checks_units():
            markers = load_c3d(path, markers=[human, robot], max_gap=max_gap, on_long_gap="raise")
        try:
            demo = CollaborativeDemo.aligned(
                markers[human],
                markers[robot],
                name=path.stem if name is None else name,
                metadata={
                    "source": os.fspath(path),
                    "format": "c3d",
                    "human_marker": human,
                    "robot_marker": robot,
                },
            )
        except InvalidInputError as e:
            raise DataFormatError(str(e), path=path) from None
        plausible_demo(
            demo, path=path, units="the C3D file's POINT:UNITS", check_plausible=check_plausible
        )
        return demo
    raise DataFormatError(
        f"unknown demonstration file type {path.suffix!r}; expected {_DEMO_SUFFIXES}", path=path
    )


def load_points(
    path: PathLike,
    *,
    body: str | None = None,
    max_gap: float = 0.1,
) -> np.ndarray:
    """Load workspace points (N, 2|3) [m] from any supported file.

    Args:
        path: ``.npz`` (key ``points``) or ``.csv`` ``x,y[,z]`` (see
            :func:`drake_collab.io.tabular.load_points`); a Motive ``.csv`` export or a
            ``.c3d`` file, whose ``body`` gives the points.
        body: for Motive and C3D files, the rigid body, skeleton bone or marker whose
            positions (Z-up metres, occlusions up to ``max_gap`` filled) are the points.
        max_gap: longest occlusion filled [s] (time between valid samples).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    track: Trajectory
    if suffix == ".npz" or (suffix == ".csv" and not is_motive_export(path)):
        return load_table_points(path)
    if suffix == ".csv":
        if body is None:
            raise InvalidInputError(
                f"{path} is a Motive export: pass body= (whose positions to use)"
            )
        take = read_motive_csv(path)
        if body in take.six_dof:
            track = take.rigid_body(body, max_gap=max_gap)
        elif body in take.markers:
            track = take.marker(body, max_gap=max_gap)
        else:
            raise take.unknown([body], "rigid body, bone or marker")
        return np.array(track.positions)
    if suffix == ".c3d":
        if body is None:
            raise InvalidInputError(f"{path} is a C3D file: pass body= (a marker label)")
        track = load_c3d(path, markers=[body], max_gap=max_gap, on_long_gap="raise")[body]
        return np.array(track.positions)
    raise DataFormatError(
        f"unknown points file type {path.suffix!r}; expected .npz, .csv or .c3d", path=path
    )
