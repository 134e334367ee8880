"""Load a demonstration or workspace points from any supported file, chosen by its suffix.

* ``.npz``: a demo (:func:`~drake_collab.io.load_demo_npz`) or points (key ``points``);
* ``.csv``: a Motive export (recognised by its ``Format Version`` first line; the
  legacy OptiTrack 1.1 format is recognised and refused), else the project's demo
  CSV (:func:`~drake_collab.io.load_demo_csv`) or points CSV ``x,y[,z]``;
* ``.c3d``: two markers (a demo) or one marker (points);
* ``.bvh``: two files, one per person (a demo), or one joint of one file (points).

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
    checked_demo,
    demo_checks_units,
    looks_like_motive,
    name_list,
    sniff_first_line,
)
from drake_collab.io.bvh import load_bvh, load_demo_bvh
from drake_collab.io.c3d import load_c3d
from drake_collab.io.motive import load_demo_motive, read_motive_csv
from drake_collab.io.tabular import load_demo_csv, load_demo_npz
from drake_collab.io.tabular import load_points as load_table_points
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import Trajectory

__all__ = ["is_motive_export", "load_demo", "load_points"]

_DEMO_SUFFIXES = ".npz, .csv, .c3d or .bvh"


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
    despike: bool = False,
    partner_file: PathLike | None = None,
    length_unit: str | float | None = None,
) -> CollaborativeDemo:
    """Load a demonstration, choosing the reader from the file.

    Args:
        path: ``.npz`` (:func:`~drake_collab.io.load_demo_npz`), ``.csv`` (a Motive
            export, or :func:`~drake_collab.io.load_demo_csv`), ``.c3d``, or ``.bvh``:
            the skeleton of the person the robot replaces (see ``partner_file``).
        human, robot: for Motive and C3D files, the two bodies (Motive rigid bodies,
            skeleton bones or markers; C3D marker labels); they must differ. For BVH,
            a joint of ``partner_file`` and one of ``path`` (or a segment the aliases
            know, e.g. "RHand"); default: each person's right wrist.
        max_gap: longest occlusion filled in Motive and C3D files [s] (time between
            valid samples).
        name: the demo's name (default: the file's own, or its stem).
        check_plausible: for Motive, C3D and BVH files, refuse hands that do not move
            like a person's in metres (wrong units?); for every file, warn about
            wrists faster than 5 m/s, tracks that are copies of others and skeletons
            of odd height (:func:`~drake_collab.workspace.plausibility.check_recording`).
            Pass False if the data are right.
        despike: cut off the wrists' speed spikes at the start and end of the take and
            interpolate across those inside, with a warning saying what was done
            (:func:`~drake_collab.workspace.plausibility.despiked_demo`).
        partner_file: for BVH (one person per file), the partner's file (the human
            part); see :func:`~drake_collab.io.bvh.load_demo_bvh`.
        length_unit: for BVH, which does not say: "m", "cm", "mm", "in", metres per
            file unit, or "auto" (inferred from the skeleton's height, with a warning).
    """
    path = Path(path)
    check_flag(check_plausible, "check_plausible")
    suffix = path.suffix.lower()
    if suffix != ".bvh" and partner_file is not None:
        raise InvalidInputError(
            f"partner_file= is for BVH files (one person per file); {path} holds both parts"
        )
    if suffix == ".bvh":
        if partner_file is None:
            raise InvalidInputError(
                f"{path} is a BVH file, which holds one person: pass partner_file= (CLI: "
                "--partner-demo) with the partner's BVH file"
            )
        return load_demo_bvh(
            path, partner_file, robot=robot, human=human, length_unit=length_unit, name=name,
            check_plausible=check_plausible, despike=despike,
        )  # fmt: skip
    if suffix == ".npz":
        demo = load_demo_npz(path)
        demo = demo if name is None else dataclasses.replace(demo, name=name)
        return checked_demo(
            demo, path=path, units=None, check_plausible=check_plausible, despike=despike
        )
    if suffix == ".csv":
        if not is_motive_export(path):
            return checked_demo(
                load_demo_csv(path, name=name), path=path, units=None,
                check_plausible=check_plausible, despike=despike,
            )  # fmt: skip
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
            despike=despike,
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
        return checked_demo(
            demo,
            path=path,
            units="the C3D file's POINT:UNITS",
            check_plausible=check_plausible,
            despike=despike,
        )
    raise DataFormatError(
        f"unknown demonstration file type {path.suffix!r}; expected {_DEMO_SUFFIXES}", path=path
    )


def load_points(
    path: PathLike,
    *,
    body: str | None = None,
    max_gap: float = 0.1,
    length_unit: str | float | None = None,
) -> np.ndarray:
    """Load workspace points (N, 2|3) [m] from any supported file.

    Args:
        path: ``.npz`` (key ``points``) or ``.csv`` ``x,y[,z]`` (see
            :func:`drake_collab.io.tabular.load_points`); a Motive ``.csv`` export or a
            ``.c3d`` or ``.bvh`` file, whose ``body`` gives the points.
        body: for Motive and C3D files, the rigid body, skeleton bone or marker whose
            positions (Z-up metres, occlusions up to ``max_gap`` filled) are the points;
            for BVH, a joint.
        max_gap: longest occlusion filled [s] (time between valid samples).
        length_unit: for BVH, its length unit (see :func:`~drake_collab.io.load_bvh`).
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
    if suffix == ".bvh":
        if body is None or length_unit is None:
            raise InvalidInputError(
                f"{path} is a BVH file: pass body= (a joint) and length_unit= (BVH files do "
                "not say their unit)"
            )
        joints = load_bvh(path, length_unit=length_unit)
        if body not in joints:
            raise InvalidInputError(
                f"{path}: no joint named {body!r}; the file has joints: {name_list(joints)}"
            )
        return np.array(joints[body].positions)
    raise DataFormatError(
        f"unknown points file type {path.suffix!r}; expected .npz, .csv, .c3d or .bvh", path=path
    )
