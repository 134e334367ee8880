"""The sweep file (:class:`SweepConfig`, YAML) and the jobs it describes; cell files.

This module defines no ``from __future__ import annotations``: Drake's YAML
reader needs the config dataclasses' real types (so roles here are ``str``,
checked by :meth:`SweepConfig.validate`, not the :data:`~drake_collab.sweep.jobs.Role`
literal).
"""

import glob
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

from drake_collab.exceptions import ConfigError
from drake_collab.sweep.jobs import CELL_LAYOUTS, ROLES, Job, Role, check_jobs, safe_name

if TYPE_CHECKING:
    from drake_collab.schema.cell import Cell

__all__ = ["SweepCell", "SweepConfig", "SweepJob", "load_cell", "load_sweep"]

_MODEL_SUFFIXES = (".urdf", ".sdf", ".xml", ".yaml")


@dataclass
class SweepCell:
    """A candidate cell of a sweep and the workspace recorded in it.

    Attributes:
        name: its label (in job names and the report).
        workspace: points file or saved model of where humans work in it (relative
            to the sweep file); empty: the sweep's ``workspace``.
        cell: ``table_left``/``table_right``, a Cell YAML path, or null: ``name``
            if it is one of those layouts, else the scenario's cell.
    """

    name: str = ""
    workspace: str = ""
    cell: str | None = None


@dataclass
class SweepJob:
    """An explicit job of a sweep file (see :class:`Job`; paths relative to the sweep file)."""

    name: str = ""
    demo: str = ""
    workspace: str = ""
    robot: str = "iiwa14"
    cell: str | None = None
    role: str = "recorded"
    scenario: str | None = None


@dataclass
class SweepConfig:
    """A sweep file: the product demos × cells × robots × roles, plus explicit jobs.

    Loads with ``yaml_load_typed``; paths are relative to the file::

        demos: [takes/*.npz]            # files or glob patterns
        cells:
          - {name: table_left, workspace: cells/left_points.csv}
          - {name: table_right, workspace: cells/right_points.csv}
          - {name: corner, workspace: cells/corner.json, cell: cells/corner.yaml}
        robots: [iiwa14, lwr4]
        roles: [recorded, swapped]
        scenario: scenario.yaml         # settings of every placement (null: defaults)
        human_body: Receiver            # for Motive / C3D takes
        robot_body: Giver
        robust: true                    # also one θ per cell for all its takes
        jobs:                           # more jobs, one by one
          - {name: special, demo: takes/odd.csv, workspace: cells/left_points.csv,
             cell: table_left, robot: lwr4, role: swapped}

    Product jobs are named ``<demo stem>__<cell>__<robot>__<role>``; ``robust``
    is ``run_sweep(robust=...)`` (the command line's ``--robust`` also sets it).
    """

    demos: list[str] = field(default_factory=list)
    cells: list[SweepCell] = field(default_factory=list)
    robots: list[str] = field(default_factory=lambda: ["iiwa14"])
    roles: list[str] = field(default_factory=lambda: ["recorded"])
    workspace: str | None = None
    scenario: str | None = None
    human_body: str | None = None
    robot_body: str | None = None
    max_gap: float = 0.1
    robust: bool = False
    jobs: list[SweepJob] = field(default_factory=list)

    def validate(self) -> "SweepConfig":
        """Raise :class:`ConfigError` naming the first bad field; return self."""
        for role in self.roles:
            if role not in ROLES:
                raise ConfigError(f"roles: {role!r} is not one of {ROLES}")
        if self.demos and not self.robots:
            raise ConfigError("robots: give at least one robot")
        if self.demos and not self.roles:
            raise ConfigError("roles: give at least one role")
        for i, cell in enumerate(self.cells):
            if not cell.name:
                raise ConfigError(f"cells[{i}]: give the cell a name")
            if not cell.workspace and not self.workspace:
                raise ConfigError(
                    f"cells[{i}] ({cell.name}): give its workspace (or the sweep's workspace)"
                )
        if self.demos and not self.cells and not self.workspace:
            raise ConfigError("give cells (each with its workspace) or a workspace")
        if not self.demos and not self.jobs:
            raise ConfigError("the sweep has no jobs: give demos (and cells) or jobs")
        for i, job in enumerate(self.jobs):
            for what in ("name", "demo", "workspace"):
                if not getattr(job, what):
                    raise ConfigError(f"jobs[{i}]: {what} is required")
        return self

    def to_jobs(self, base_dir: "str | os.PathLike[str]" = ".") -> list[Job]:
        """The jobs this file describes, paths resolved against ``base_dir``."""
        self.validate()
        base = Path(base_dir)

        def path(text: str) -> Path:
            return Path(text) if Path(text).is_absolute() else base / text

        def robot_spec(robot: str) -> str | Path:
            # A name or a URL as it is; a model file relative to the sweep file.
            return robot if "://" in robot or not robot.endswith(_MODEL_SUFFIXES) else path(robot)

        demos: list[Path] = []
        for pattern in self.demos:
            found = sorted(glob.glob(str(path(pattern))))
            if glob.has_magic(pattern):
                if not found:
                    raise ConfigError(f"demos: no file matches {pattern!r} (in {base})")
                demos.extend(Path(p) for p in found)
            else:
                demos.append(path(pattern))  # a missing file fails its jobs, reported
        scenario = path(self.scenario) if self.scenario else None
        cells = self.cells or [SweepCell(name="", workspace=self.workspace or "")]
        jobs: list[Job] = []
        for demo in demos:
            for cell in cells:
                workspace = path(cell.workspace or self.workspace or "")
                cell_spec: str | Path | None
                if cell.cell is not None:
                    cell_spec = cell.cell if cell.cell in CELL_LAYOUTS else path(cell.cell)
                else:
                    cell_spec = cell.name if cell.name in CELL_LAYOUTS else None
                for robot in self.robots:
                    for role in self.roles:
                        parts = [demo.stem, cell.name, Path(robot).stem, role]
                        name = "__".join(safe_name(p) for p in parts if p)
                        jobs.append(
                            Job(
                                name,
                                demo=demo,
                                workspace=workspace,
                                robot=robot_spec(robot),
                                cell=cell_spec,
                                role=cast(Role, role),  # checked by validate()
                                scenario=scenario,
                                human_body=self.human_body,
                                robot_body=self.robot_body,
                                max_gap=self.max_gap,
                            )
                        )
        for spec in self.jobs:
            cell_spec = (
                None
                if spec.cell is None
                else spec.cell
                if spec.cell in CELL_LAYOUTS
                else path(spec.cell)
            )
            jobs.append(
                Job(
                    spec.name,
                    demo=path(spec.demo),
                    workspace=path(spec.workspace),
                    robot=robot_spec(spec.robot),
                    cell=cell_spec,
                    role=cast(Role, spec.role),  # checked by Job
                    scenario=path(spec.scenario) if spec.scenario else scenario,
                    human_body=self.human_body,
                    robot_body=self.robot_body,
                    max_gap=self.max_gap,
                )
            )
        return check_jobs(jobs)


def load_sweep(path: "str | os.PathLike[str]") -> SweepConfig:
    """Read and validate a sweep YAML file (errors name the file)."""
    from drake_collab.schema.scenario import load_typed_yaml

    return load_typed_yaml(path, SweepConfig, what="sweep file")


def load_cell(path: "str | os.PathLike[str]") -> "Cell":
    """A :class:`~drake_collab.Cell` from a YAML file (what a scenario holds at ``cell:``)."""
    from drake_collab.schema.cell import Cell
    from drake_collab.schema.scenario import load_typed_yaml

    return load_typed_yaml(path, Cell, what="cell file")
