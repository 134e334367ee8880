"""What a sweep is made of: a :class:`Job` per placement, its name, the labels of its rows.

This module defines no ``from __future__ import annotations`` (as the config
module beside it), so the dataclasses keep their real types.
"""

import math
import os
import re
from collections.abc import Iterable
from dataclasses import KW_ONLY, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from drake_collab.exceptions import InvalidInputError

if TYPE_CHECKING:
    from drake_collab.schema.cell import Cell
    from drake_collab.schema.robot_source import RobotSource
    from drake_collab.schema.scenario import Scenario

__all__ = [
    "CELL_LAYOUTS",
    "ROLES",
    "CellLayout",
    "GroupLabels",
    "Job",
    "JobLabels",
    "Role",
    "as_role",
    "check_job_name",
    "check_jobs",
    "labels_of",
    "safe_name",
]

Role = Literal["recorded", "swapped"]
"""``recorded``: the demonstration's robot part is the arm's; ``swapped``: the other partner's."""

ROLES: tuple[Role, ...] = get_args(Role)
"""Every :data:`Role`, in this order."""

CellLayout = Literal["table_left", "table_right"]
"""Cells a job can name directly (factories on :class:`drake_collab.schema.cell.Cell`)."""

CELL_LAYOUTS: tuple[CellLayout, ...] = get_args(CellLayout)
"""Every :data:`CellLayout`, in this order."""

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")
"""A safe file name: a job's ``<name>.npz``, a robust group's folder."""


def as_role(value: object) -> Role:
    """``value`` as a :data:`Role`, or :class:`InvalidInputError`."""
    for role in ROLES:
        if value == role:
            return role
    raise InvalidInputError(f"role must be one of {ROLES}, got {value!r}")


def check_job_name(name: object) -> str:
    """``name`` if it is a safe file name for ``<name>.npz``, else :class:`InvalidInputError`."""
    if not isinstance(name, str):
        raise InvalidInputError(f"a job name must be a string, got {type(name).__name__}")
    if not NAME.fullmatch(name):
        raise InvalidInputError(
            f"job name {name!r} is not a safe file name: use 1-128 letters, digits, '_', '-' "
            "and '.', starting with a letter or digit"
        )
    return name


def safe_name(text: str) -> str:
    """``text`` with every character a file name should not hold replaced by ``_``."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text).strip(".") or "x"


@dataclass(frozen=True)
class Job:
    """One placement of a sweep: a demonstration file placed in a cell for a robot.

    Args:
        name: the job's name; its result is ``out_dir/<name>.npz`` (letters,
            digits, ``_``, ``-``, ``.``; unique within a sweep).
        demo: a demonstration file: anything :func:`drake_collab.io.load_demo`
            reads (demo NPZ/CSV; a Motive CSV or C3D with ``human_body`` and
            ``robot_body``); positions [m], times [s].
        workspace: where humans work in the cell: a points file (CSV ``x,y[,z]``
            or NPZ, [m]; fitted with ``HumanWorkspaceModel(random_state=seed)``,
            seed = the scenario's) or a saved model (``.json``).
        robot: a shipped robot (``"iiwa14"``, ``"lwr4"``), a URDF/SDF path or
            ``package://`` URL (packages from the scenario's robot), or a
            :class:`~drake_collab.drake.robot.RobotSource`. Replaces the scenario's robot.
        cell: None (the scenario's cell), ``"table_left"``/``"table_right"``,
            a Cell YAML file, or a :class:`~drake_collab.schema.cell.Cell`.
        role: ``"recorded"`` (the demonstration's robot part is the arm's) or
            ``"swapped"`` (the arm replaces the other partner).
        scenario: None (``Scenario()``), a :class:`~drake_collab.schema.scenario.Scenario`,
            or a scenario YAML path. The sweep runs its restarts serially
            (``workers`` = 1: the parallelism is across jobs).
        human_body, robot_body: rigid-body (Motive) or marker (C3D) names of
            the two partners as recorded, for those formats.
        max_gap: longest occlusion [s] filled in Motive and C3D files.

    Relative paths are resolved against the current folder when the sweep starts.
    """

    name: str
    _: KW_ONLY
    demo: "str | os.PathLike[str]"
    workspace: "str | os.PathLike[str]"
    robot: "str | os.PathLike[str] | RobotSource" = "iiwa14"
    cell: "str | os.PathLike[str] | Cell | None" = None
    role: Role = "recorded"
    scenario: "Scenario | str | os.PathLike[str] | None" = None
    human_body: str | None = None
    robot_body: str | None = None
    max_gap: float = 0.1

    def __post_init__(self) -> None:
        check_job_name(self.name)
        if self.role not in ROLES:
            raise InvalidInputError(
                f"job {self.name!r}: role must be one of {ROLES}, got {self.role!r}"
            )
        for what in ("demo", "workspace"):
            if not isinstance(getattr(self, what), str | os.PathLike):
                raise InvalidInputError(
                    f"job {self.name!r}: {what} must be a file path, got "
                    f"{type(getattr(self, what)).__name__}"
                )
        for what in ("human_body", "robot_body"):
            value = getattr(self, what)
            if value is not None and (not isinstance(value, str) or not value):
                raise InvalidInputError(
                    f"job {self.name!r}: {what} must be a non-empty name or None, got {value!r}"
                )
        if (
            not isinstance(self.max_gap, int | float)
            or isinstance(self.max_gap, bool)
            or not math.isfinite(self.max_gap)
            or self.max_gap < 0
        ):
            raise InvalidInputError(
                f"job {self.name!r}: max_gap must be a finite number >= 0 [s], got {self.max_gap!r}"
            )


def check_jobs(jobs: Iterable[Job]) -> list[Job]:
    """``jobs`` as a list, each a :class:`Job`, names unique ignoring case."""
    jobs = list(jobs)
    seen: dict[str, str] = {}
    for i, job in enumerate(jobs):
        if not isinstance(job, Job):
            raise InvalidInputError(f"jobs[{i}] must be a Job, got {type(job).__name__}")
        # Case-insensitive: two names that differ only in case are one file on macOS/Windows.
        key = job.name.lower()
        if key in seen:
            raise InvalidInputError(
                f"jobs[{i}]: job name {job.name!r} repeats {seen[key]!r}; names must be unique "
                "(ignoring case): each is a result file"
            )
        seen[key] = job.name
    return jobs


@dataclass(frozen=True)
class JobLabels:
    """What a job's row in ``summary.csv`` is labelled with (its name aside)."""

    demo: str
    workspace: str
    robot: str
    cell: str
    role: Role


@dataclass(frozen=True)
class GroupLabels:
    """What a robust group's row in ``robust.csv`` is labelled with."""

    group: str
    cell: str
    robot: str
    role: Role
    workspace: str


def labels_of(job: Job) -> JobLabels:
    """The labels of a job that failed before it had a task (from the job as given)."""
    robot = job.robot if isinstance(job.robot, str | os.PathLike) else job.robot.name
    cell = job.cell
    if cell is None or isinstance(cell, str | os.PathLike):
        cell_label = "" if cell is None else os.fspath(cell)
    else:
        cell_label = cell.name or "cell"
    return JobLabels(
        demo=os.fspath(job.demo),
        workspace=os.fspath(job.workspace),
        robot=Path(os.fspath(robot)).stem,
        cell=Path(str(cell_label)).stem if cell_label else "",
        role=job.role,
    )
