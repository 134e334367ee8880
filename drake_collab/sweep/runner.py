"""Many placements at once: demonstrations × cells × robots × roles, on Dask distributed.

A cell designer decides a layout from many takes: 100 takes, 10 candidate
layouts, 2 arms and both role assignments are 4,000 placements. Each one is a
:class:`Job` (file paths and a few settings); :func:`run_sweep` runs them on a
Dask cluster — by default a ``LocalCluster`` on this machine (one process per
core, one thread each, BLAS limited to one thread, the restarts inside a job
serial), or a user's ``Client`` / scheduler address::

    from drake_collab.sweep.runner import Job, run_sweep

    jobs = [
        Job(f"take{k:02d}-{cell}", demo=f"takes/take{k:02d}.npz",
            workspace=f"cells/{cell}_points.csv", cell=cell, scenario="scenario.yaml")
        for k in range(100) for cell in ("table_left", "table_right")
    ]
    summary = run_sweep(jobs, "sweep_out/")            # or client="tcp://scheduler:8786"
    print(summary)                                     # computed / skipped / failed

What travels to a worker is a :class:`_Task`: the job's paths, the scenario as
YAML text and a hash (≈ 2 kB pickled); never a plant or a demonstration. The
paths must be readable from every worker (on a real cluster: a shared file
system), and so must ``out_dir``, where the workers write the results. Each
worker process builds a robot once (a per-process cache keyed by the robot's
source and its cell) and reuses it for every job that names it.

Resumable and safe:

- each job writes ``out_dir/<name>.npz`` through :meth:`PlacementResult.save`
  (atomic: a job killed half-way leaves no result and no temporary file once
  the sweep ends), with its scenario inside;
- the result's ``metadata["sweep"]`` holds the inputs' hash (SHA-256 of the
  demonstration file's bytes, the workspace file's bytes, a robot model file's
  bytes, the robot, cell and role, the body names and the job's scenario as
  canonical YAML, which includes the cell's geometry) and the job's summary row;
  a job whose result holds the same hash is skipped without starting a worker;
  a result with another hash is recomputed and replaced;
- a job that raises is recorded (``SweepSummary.failed``, ``.errors``) and the
  others go on; a worker that dies mid-job (killed, out of memory, a crash in
  native code) has its job rescheduled by Dask on another worker (up to
  ``distributed.scheduler.allowed-failures`` deaths, then it is reported as
  failed), and jobs cancelled by a scheduler restart are resubmitted;
- Ctrl-C cancels what is running and raises :class:`SweepInterrupted` after
  writing the summary of what finished; rerunning the same sweep picks up the
  rest.

What the user reads: ``out_dir/summary.csv`` (one row per job, see
:data:`drake_collab.sweep.report.COLUMNS`) and ``out_dir/index.html`` (best cell
per demonstration, best robot per cell, spread of θ across takes, with PNG
plots beside it); see :mod:`drake_collab.sweep.report`.

Robust placement across takes (``run_sweep(..., robust=True)``, ``robust: true``
in the sweep file, ``--robust``): the jobs that share cell, robot, role,
workspace file (its bytes) and scenario are the takes of one group; each group
of two or more takes is one more task, ``optimize_placement(demos=[...])``,
one θ for all of them with the cost summed over the takes. Each take is read
as its job reads it (its role applied); the group's result is the folder
``out_dir/robust/<cell>__<robot>__<role>/`` (:class:`~drake_collab.MultiTakeResult`,
written whole or not at all), resumable like a job (its hash: the takes'
input hashes and the group's labels). ``out_dir/robust.csv`` (see
:data:`drake_collab.sweep.report.ROBUST_COLUMNS`) sets each group against the
sum of its takes' own optima, and ``index.html`` shows both per take.

The command line, ``drake-collab sweep SWEEP.yaml --out DIR [--scheduler ADDRESS]
[--workers N]``, reads a :class:`SweepConfig` (see its docstring for the YAML).
This module defines no ``from __future__ import annotations``: Drake's YAML
reader needs the config dataclasses' real types.

Needs ``dask[distributed]`` (``pip install drake-collab[scale]``).
"""

import argparse
import contextlib
import glob
import hashlib
import inspect
import json
import logging
import math
import os
import re
import shutil
import socket
import sys
import threading
import time
import traceback
import uuid
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import KW_ONLY, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drake_collab._files import atomic_write
from drake_collab.exceptions import (
    ConfigError,
    DataFormatError,
    DrakeCollabError,
    InvalidInputError,
)

if TYPE_CHECKING:
    from distributed import Client

    from drake_collab.drake.robot import Robot
    from drake_collab.motion.demo import CollaborativeDemo
    from drake_collab.results.multi_take import MultiTakeResult
    from drake_collab.results.placement_result import PlacementResult
    from drake_collab.schema.cell import Cell
    from drake_collab.schema.robot_source import RobotSource
    from drake_collab.schema.scenario import Scenario
    from drake_collab.sweep import report as sweep_report
    from drake_collab.workspace.model import HumanWorkspaceModel

__all__ = [
    "CELL_LAYOUTS",
    "ROLES",
    "Job",
    "SweepCell",
    "SweepConfig",
    "SweepInterrupted",
    "SweepJob",
    "SweepSummary",
    "add_sweep_arguments",
    "load_sweep",
    "run_sweep",
    "run_sweep_command",
]

ROLES = ("recorded", "swapped")
"""``recorded``: the demonstration's robot part is the arm's; ``swapped``: the other partner's."""

CELL_LAYOUTS = ("table_left", "table_right")
"""Cells a job can name directly (factories on :class:`drake_collab.schema.cell.Cell`)."""

_FORMAT = "drake_collab.sweep/1"
_MARKER = "sweep.json"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,127}")
_WORKSPACE_SUFFIXES = (".csv", ".npz", ".json")
_ONE_THREAD = {
    name: "1"
    for name in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "BLIS_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    )
}
# What may differ between the takes of one robust group: how each demonstration is read.
_PER_TAKE_INPUTS = ("demo_sha256", "human_body", "robot_body", "max_gap")
_ROBUST_DIR = "robust"
# A scheduler restart cancels every task; a job is resubmitted this many times at most.
_MAX_RESUBMISSIONS = 3
# summary.csv is rewritten while the sweep runs at most this often [s], so even a
# client killed with SIGKILL leaves an up-to-date table behind.
_CSV_PERIOD = 10.0


# --------------------------------------------------------------------------- jobs
def check_job_name(name: object) -> str:
    """``name`` if it is a safe file name for ``<name>.npz``, else :class:`InvalidInputError`."""
    if not isinstance(name, str):
        raise InvalidInputError(f"a job name must be a string, got {type(name).__name__}")
    if not _NAME.fullmatch(name):
        raise InvalidInputError(
            f"job name {name!r} is not a safe file name: use 1-128 letters, digits, '_', '-' "
            "and '.', starting with a letter or digit"
        )
    return name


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
    role: str = "recorded"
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


@dataclass(frozen=True)
class _Task:
    """What travels to a worker for one job: paths, labels, scenario YAML, the inputs' hash."""

    name: str
    demo: str
    workspace: str
    workspace_sha: str
    human_body: str | None
    robot_body: str | None
    max_gap: float
    role: str
    scenario_yaml: str
    inputs_hash: str
    result_path: str
    labels: dict[str, str]
    # Jobs with the same key are takes of one cell: same cell, robot (and its model
    # file's bytes), role, workspace file bytes and scenario.
    group_key: str = ""


@dataclass(frozen=True)
class _Take:
    """How one take of a robust group is read: its job's demonstration file and role."""

    name: str
    demo: str
    human_body: str | None
    robot_body: str | None
    max_gap: float
    role: str


@dataclass(frozen=True)
class _RobustTask:
    """What travels to a worker for one robust group: its takes, the shared inputs, a hash."""

    name: str
    takes: tuple[_Take, ...]
    workspace: str
    workspace_sha: str
    scenario_yaml: str
    inputs_hash: str
    result_path: str
    labels: dict[str, str]


# --------------------------------------------------------------------------- the summary
class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_sweep`; ``summary`` says what finished (results are kept)."""

    def __init__(self, summary: "SweepSummary") -> None:
        super().__init__(
            f"sweep interrupted: {len(summary.computed)} computed, {len(summary.skipped)} "
            f"skipped, {len(summary.failed)} failed, {len(summary.not_run)} not run; "
            "run the same sweep again to continue"
        )
        self.summary = summary


@dataclass
class SweepSummary:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: the sweep's folder.
        computed, skipped, failed, not_run: job names (in job order); ``skipped``
            jobs had a result with the same inputs; ``not_run`` is non-empty only
            after an interruption.
        errors: job name → the error that failed it.
        rows: one summary row per job (the columns of ``summary.csv``).
        wall_time: seconds the sweep took.
        workers: worker threads of the cluster that ran it (0: nothing ran).
        summary_csv, index_html: the files written.
        robust: whether one placement per group of takes was asked for
            (``run_sweep(robust=True)``).
        robust_computed, robust_skipped, robust_failed, robust_not_run: robust
            group names (``out_dir/robust/<group>/``), as for jobs.
        robust_errors: group name → the error that failed it.
        robust_rows: one row per group (the columns of ``robust.csv``).
        robust_csv: ``out_dir/robust.csv`` (None without ``robust``).
    """

    out_dir: Path
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    not_run: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    wall_time: float = 0.0
    workers: int = 0
    summary_csv: Path | None = None
    index_html: Path | None = None
    robust: bool = False
    robust_computed: list[str] = field(default_factory=list)
    robust_skipped: list[str] = field(default_factory=list)
    robust_failed: list[str] = field(default_factory=list)
    robust_not_run: list[str] = field(default_factory=list)
    robust_errors: dict[str, str] = field(default_factory=dict)
    robust_rows: list[dict[str, Any]] = field(default_factory=list)
    robust_csv: Path | None = None

    @property
    def ok(self) -> bool:
        """Every job and every robust group has a result (computed now or before)."""
        return not (self.failed or self.not_run or self.robust_failed or self.robust_not_run)

    def __str__(self) -> str:
        lines = [
            f"sweep {self.out_dir}: {len(self.computed)} computed, {len(self.skipped)} skipped, "
            f"{len(self.failed)} failed"
            + (f", {len(self.not_run)} not run" if self.not_run else "")
            + f" in {self.wall_time:.1f} s"
            + (f" on {self.workers} workers" if self.workers else "")
        ]
        for name in self.failed:
            lines.append(f"  failed {name}: {self.errors.get(name, '')}")
        if self.robust:
            groups = len(self.robust_rows)
            lines.append(
                f"  robust placement: {groups} group{'s' if groups != 1 else ''} of >= 2 takes: "
                f"{len(self.robust_computed)} computed, {len(self.robust_skipped)} skipped, "
                f"{len(self.robust_failed)} failed"
                + (f", {len(self.robust_not_run)} not run" if self.robust_not_run else "")
            )
            for name in self.robust_failed:
                lines.append(f"  failed robust {name}: {self.robust_errors.get(name, '')}")
        if self.index_html is not None:
            lines.append(f"  -> {self.index_html}")
        return "\n".join(lines)


# --------------------------------------------------------------------------- client side
def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


class _Preparer:
    """Turns jobs into tasks on the client, reading each file once (hashes, scenario files)."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self._hashes: dict[Path, str] = {}
        self._scenarios: dict[Path, Scenario] = {}
        self._default: Scenario | None = None
        # (base scenario, robot, cell) -> canonical YAML: one Drake YAML round trip
        # per combination, not per job (≈ 9 ms each). The base is kept to pin its id.
        self._canonical: dict[tuple[int, str, str], tuple[Scenario, str]] = {}

    def file_hash(self, path: Path, what: str) -> str:
        if path not in self._hashes:
            if not path.is_file():
                raise InvalidInputError(f"{what} file {path} does not exist")
            try:
                self._hashes[path] = _sha256(path)
            except OSError as err:
                raise InvalidInputError(
                    f"{what} file {path}: cannot read ({err.strerror})"
                ) from err
        return self._hashes[path]

    def scenario(self, given: "Scenario | str | os.PathLike[str] | None") -> "Scenario":
        from drake_collab.schema.scenario import Scenario, load_scenario

        if given is None:
            if self._default is None:
                self._default = Scenario()
            return self._default
        if isinstance(given, Scenario):
            return given
        if isinstance(given, str | os.PathLike):
            path = Path(given).resolve()
            if path not in self._scenarios:
                self._scenarios[path] = load_scenario(path)
            return self._scenarios[path]
        raise InvalidInputError(
            f"scenario must be None, a Scenario or a YAML path, got {type(given).__name__}"
        )

    def robot(
        self, given: "str | os.PathLike[str] | RobotSource", base: "Scenario"
    ) -> tuple["RobotSource", str | None, str]:
        """The robot's source, its model file's hash (local files) and its label."""
        from drake_collab.schema.robot_source import SHIPPED_MODELS, RobotSource

        packages = dict(base.robot.packages) if base.robot is not None else {}
        model_suffixes = (".urdf", ".sdf", ".xml", ".yaml")
        if isinstance(given, RobotSource):
            source = given
        elif isinstance(given, str) and (
            given in SHIPPED_MODELS or ("/" not in given and not given.endswith(model_suffixes))
        ):
            # A name (validate() lists the shipped ones if it is not one of them).
            source = RobotSource(name=given, packages=packages)
        elif isinstance(given, str | os.PathLike):
            text = os.fspath(given)
            if "://" in text:
                source = RobotSource(name=Path(text).stem, url=text, packages=packages)
            else:
                path = Path(text).resolve()
                source = RobotSource(name=path.stem, url=str(path), packages=packages)
        else:
            raise InvalidInputError(
                f"robot must be a shipped name, a model path or a RobotSource, got "
                f"{type(given).__name__}"
            )
        try:
            source.validate()
        except ConfigError as err:
            raise ConfigError(
                f"robot {os.fspath(given) if not isinstance(given, RobotSource) else given}: {err}"
            ) from err
        model_hash = None
        if source.url is not None and "://" not in source.url:
            model_hash = self.file_hash(Path(source.url), "robot model")
        return source, model_hash, source.name

    def cell(
        self, given: "str | os.PathLike[str] | Cell | None", base: "Scenario"
    ) -> tuple["Cell | None", str]:
        """The job's cell (None: none) and its label."""
        from drake_collab.schema.cell import Cell

        if given is None:
            return base.cell, (base.cell.name if base.cell is not None else "")
        if isinstance(given, Cell):
            return given.validate(), given.name or "cell"
        if isinstance(given, str) and given in CELL_LAYOUTS:
            return getattr(Cell, given)(), given
        if isinstance(given, str | os.PathLike):
            path = Path(given).resolve()
            if path.suffix.lower() not in (".yaml", ".yml"):
                raise InvalidInputError(
                    f"cell {os.fspath(given)!r}: expected one of {CELL_LAYOUTS} or a Cell YAML "
                    "file (.yaml)"
                )
            return load_cell(path), path.stem
        raise InvalidInputError(
            f"cell must be None, a layout name, a YAML path or a Cell, got {type(given).__name__}"
        )

    def task(self, job: Job) -> _Task:
        demo = Path(job.demo).resolve()
        workspace = Path(job.workspace).resolve()
        demo_sha = self.file_hash(demo, "demonstration")
        if workspace.suffix.lower() not in _WORKSPACE_SUFFIXES:
            raise InvalidInputError(
                f"workspace file {workspace}: expected points (.csv, .npz) or a saved "
                "HumanWorkspaceModel (.json)"
            )
        workspace_sha = self.file_hash(workspace, "workspace")
        base = self.scenario(job.scenario)
        source, model_hash, robot_label = self.robot(job.robot, base)
        cell, cell_label = self.cell(job.cell, base)
        key = (id(base), repr(source), repr(cell))
        cached = self._canonical.get(key)
        if cached is None or cached[0] is not base:
            scenario = base.with_overrides(robot=source, cell=cell, workers=1).canonical()
            cached = self._canonical[key] = (base, scenario.to_yaml())
        scenario_yaml = cached[1]
        inputs = {
            "format": _FORMAT,
            "demo_sha256": demo_sha,
            "workspace_sha256": workspace_sha,
            "workspace_kind": workspace.suffix.lower(),
            "robot": robot_label,
            "robot_model_sha256": model_hash,
            "cell": cell_label,
            "role": job.role,
            "human_body": job.human_body,
            "robot_body": job.robot_body,
            "max_gap": float(job.max_gap),
            "scenario": scenario_yaml,
        }
        inputs_hash = hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()
        shared = {k: inputs[k] for k in inputs if k not in _PER_TAKE_INPUTS}
        group_key = hashlib.sha256(json.dumps(shared, sort_keys=True).encode()).hexdigest()
        return _Task(
            name=job.name,
            demo=str(demo),
            workspace=str(workspace),
            workspace_sha=workspace_sha,
            human_body=job.human_body,
            robot_body=job.robot_body,
            max_gap=float(job.max_gap),
            role=job.role,
            scenario_yaml=scenario_yaml,
            inputs_hash=inputs_hash,
            result_path=str(self.out_dir / f"{job.name}.npz"),
            labels={
                "demo": os.fspath(job.demo),
                "workspace": os.fspath(job.workspace),
                "robot": robot_label,
                "cell": cell_label,
                "role": job.role,
            },
            group_key=group_key,
        )


def load_cell(path: "str | os.PathLike[str]") -> "Cell":
    """A :class:`~drake_collab.Cell` from a YAML file (what a scenario holds at ``cell:``)."""
    from drake_collab.schema.cell import Cell
    from drake_collab.schema.scenario import load_typed_yaml

    return load_typed_yaml(path, Cell, what="cell file")


def _stored_record(path: Path) -> dict[str, Any] | None:
    """``metadata["sweep"]`` of a result file, or None when absent or unreadable.

    Reads only the result's JSON record (not its arrays), so checking thousands
    of finished jobs on a rerun takes milliseconds each.
    """
    import numpy as np

    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
        record = meta["metadata"]["sweep"]
    except Exception:  # noqa: BLE001 - any damage means "recompute"
        return None
    if not str(meta.get("format", "")).startswith("drake_collab.PlacementResult/"):
        return None
    return record if isinstance(record, dict) else None


def _finished_row(task: _Task) -> dict[str, Any] | None:
    """The stored summary row if the task's result exists with the same inputs."""
    record = _stored_record(Path(task.result_path))
    if record is None or record.get("inputs_hash") != task.inputs_hash:
        return None
    row = record.get("row")
    return dict(row) if isinstance(row, dict) else None


# --------------------------------------------------------------------------- robust groups
def _group_name(labels: Sequence[str]) -> str:
    """A safe file name from a group's cell, robot and role labels."""
    name = "__".join(_safe(p) for p in labels if p) or "takes"
    if not _NAME.fullmatch(name):
        name = ("g" + name)[:128]
    return name


def _robust_groups(tasks: Sequence[_Task], out_dir: Path) -> list[_RobustTask]:
    """The sweep's takes of one cell, robot, role, workspace and scenario, where >= 2.

    Jobs with the same inputs (the same take twice) count once. Groups are in
    the order of their first job; each is named ``<cell>__<robot>__<role>``,
    with a short hash of its shared inputs where those labels would repeat
    (ignoring case, as for job names).
    """
    members: dict[str, dict[str, _Task]] = {}
    for task in tasks:
        members.setdefault(task.group_key, {}).setdefault(task.inputs_hash, task)
    groups = [list(takes.values()) for takes in members.values() if len(takes) >= 2]
    names = [
        _group_name([g[0].labels["cell"], g[0].labels["robot"], g[0].labels["role"]])
        for g in groups
    ]
    repeated = {n.lower() for n in names if sum(m.lower() == n.lower() for m in names) > 1}
    out = []
    for name, group in zip(names, groups, strict=True):
        first = group[0]
        if name.lower() in repeated:
            name = f"{name[:118]}__{first.group_key[:8]}"
        labels = {
            "group": name,
            "cell": first.labels["cell"],
            "robot": first.labels["robot"],
            "role": first.labels["role"],
            "workspace": first.labels["workspace"],
        }
        inputs = {
            "format": _FORMAT,
            "kind": "robust",
            "labels": [labels["cell"], labels["robot"], labels["role"]],
            "takes": [t.inputs_hash for t in group],
        }
        out.append(
            _RobustTask(
                name=name,
                takes=tuple(
                    _Take(t.name, t.demo, t.human_body, t.robot_body, t.max_gap, t.role)
                    for t in group
                ),
                workspace=first.workspace,
                workspace_sha=first.workspace_sha,
                scenario_yaml=first.scenario_yaml,
                inputs_hash=hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest(),
                result_path=str(out_dir / _ROBUST_DIR / name),
                labels=labels,
            )
        )
    return out


def _seeded(group: _RobustTask, rows: Mapping[str, Mapping[str, Any]]) -> _RobustTask:
    """The group started also from each take's own θ*, as its finished job found it.

    One layout for every take is then at least as good, in Σφ, as the best of
    the takes' own layouts (up to the descent's tolerance), whatever basin the
    random restarts find. The starts enter the group's inputs hash.
    """
    from drake_collab.schema.scenario import Scenario

    starts = []
    for take in group.takes:
        row = rows.get(take.name, {})
        if row.get("status") not in ("computed", "skipped"):
            continue
        theta = [row.get(k) for k in ("x_m", "y_m", "yaw_rad")]
        numbers = [float(v) for v in theta if isinstance(v, int | float)]
        if len(numbers) == 3 and all(math.isfinite(v) for v in numbers):
            starts.append(numbers)
    if not starts:
        return group
    scenario = Scenario.from_yaml(group.scenario_yaml, source=f"robust group {group.name}")
    scenario.starts = [*scenario.starts, *starts]
    digest = hashlib.sha256(
        json.dumps({"inputs": group.inputs_hash, "starts": starts}).encode()
    ).hexdigest()
    return replace(group, scenario_yaml=scenario.to_yaml(), inputs_hash=digest)


def _finished_robust_row(task: _RobustTask) -> dict[str, Any] | None:
    """The stored row if the group's folder holds every take with the same inputs."""
    folder = Path(task.result_path)
    record = _stored_record(folder / "take_000.npz")
    if record is None or record.get("inputs_hash") != task.inputs_hash:
        return None
    if not all((folder / f"take_{i:03d}.npz").is_file() for i in range(len(task.takes))):
        return None
    row = record.get("row")
    return dict(row) if isinstance(row, dict) else None


_TEMPORARY = re.compile(r"\.(?P<target>.+)\.[A-Za-z0-9_]{8}(?P<suffix>\.[A-Za-z0-9]+)")
# atomic_directory's folders: ``.<name>.XXXXXXXX`` and ``.<name>.old.XXXXXXXX``.
_TEMPORARY_DIR = re.compile(r"\.(?P<target>.+?)(\.old)?\.[A-Za-z0-9_]{8}")


def _remove_temporaries(
    out_dir: Path, names: Iterable[str], group_names: Iterable[str] = ()
) -> list[Path]:
    """Delete temporaries a killed writer left behind for the files and folders we write."""
    ours = {f"{name}.npz" for name in names} | {"summary.csv", "robust.csv", "index.html", _MARKER}
    removed = []
    groups = set(group_names)
    for path in (out_dir / _ROBUST_DIR).glob(".*") if groups else ():
        match = _TEMPORARY_DIR.fullmatch(path.name)
        if match is not None and match["target"] in groups and path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
            removed.append(path)
    for path in out_dir.glob(".*"):
        match = _TEMPORARY.fullmatch(path.name)
        if match is None or not path.is_file():
            continue
        target = match["target"]
        if target in ours or target.endswith(".png"):
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


def _claim(out_dir: Path) -> None:
    """Make ``out_dir`` a sweep folder, refusing a non-empty folder that is not one."""
    if out_dir.exists() and not out_dir.is_dir():
        raise InvalidInputError(f"out_dir {out_dir} is a file, not a folder")
    marker = out_dir / _MARKER
    if marker.is_file():
        try:
            doc = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise DataFormatError(f"not a sweep marker ({err})", path=marker) from err
        if not isinstance(doc, dict) or doc.get("format") != _FORMAT:
            raise DataFormatError(f"not a sweep marker (expected format {_FORMAT!r})", path=marker)
        return
    if out_dir.exists() and any(out_dir.iterdir()):
        raise InvalidInputError(
            f"out_dir {out_dir} holds files but no {_MARKER}: it is not a sweep's folder; "
            "choose a new or empty folder"
        )
    from drake_collab._version import __version__

    text = json.dumps({"format": _FORMAT, "version": __version__}) + "\n"
    atomic_write(marker, lambda tmp: tmp.write_text(text, encoding="utf-8"))


@contextlib.contextmanager
def _connect(client: "Client | str | None", n_workers: int) -> Iterator["Client"]:
    """The user's client, a client of the scheduler at an address, or a new LocalCluster's."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise DrakeCollabError(
            "run_sweep needs Dask distributed: pip install 'drake-collab[scale]' "
            "(or 'dask[distributed]')"
        ) from err
    if isinstance(client, Client):
        yield client
        return
    if isinstance(client, str):
        try:
            own = Client(client, set_as_default=False, timeout=30)
        except OSError as err:
            raise InvalidInputError(f"cannot reach the Dask scheduler at {client}: {err}") from err
        try:
            yield own
        finally:
            own.close()
        return
    if client is not None:
        raise InvalidInputError(
            f"client must be a distributed.Client, a scheduler address or None, got "
            f"{type(client).__name__}"
        )
    # BLAS threads are set before the workers start (threadpoolctl inside the task
    # covers users' clusters); no dashboard: a fixed port would clash between sweeps.
    cluster = LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        env=dict(_ONE_THREAD),
        silence_logs=logging.ERROR,
    )
    try:
        own = Client(cluster, set_as_default=False)
        try:
            # Ctrl-C in a terminal reaches every process of the group: the client
            # alone handles it (and closes the cluster), the workers stay quiet.
            own.register_plugin(_ignore_interrupts(), name="drake_collab-sweep-ignore-sigint")
            yield own
        finally:
            own.close()
    finally:
        cluster.close()


def _ignore_interrupts() -> Any:
    """A Dask worker plugin: the worker process ignores SIGINT (the sweep's client handles it)."""
    from distributed import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        def setup(self, worker: object) -> None:
            import signal

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _check_jobs(jobs: Iterable[Job]) -> list[Job]:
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


def _labels_row(job: Job) -> dict[str, Any]:
    """The labels of a job that failed before it had a task."""
    robot = job.robot if isinstance(job.robot, str | os.PathLike) else job.robot.name
    cell = job.cell
    if cell is None or isinstance(cell, str | os.PathLike):
        cell_label = "" if cell is None else os.fspath(cell)
    else:
        cell_label = cell.name or "cell"
    return {
        "name": job.name,
        "demo": os.fspath(job.demo),
        "workspace": os.fspath(job.workspace),
        "robot": Path(os.fspath(robot)).stem,
        "cell": Path(str(cell_label)).stem if cell_label else "",
        "role": job.role,
    }


def run_sweep(
    jobs: Iterable[Job],
    out_dir: "str | os.PathLike[str]",
    *,
    client: "Client | str | None" = None,
    n_workers: int | None = None,
    progress: bool = True,
    retries: int = 2,
    report: bool = True,
    robust: bool = False,
) -> SweepSummary:
    """Run every job not already done on a Dask cluster; write ``summary.csv`` and ``index.html``.

    Args:
        jobs: the placements (:class:`Job`), names unique.
        out_dir: the sweep's folder (new, empty, or a previous run's: finished
            jobs with the same inputs are skipped); results are
            ``out_dir/<name>.npz``. Must be writable from every worker.
        client: None (a ``LocalCluster`` on this machine: processes, one thread
            each), a ``distributed.Client`` (left open), or a scheduler address
            (``"tcp://host:8786"``).
        n_workers: processes of the local cluster (default: the cores, at most
            the jobs to run); only with ``client=None``.
        progress: show a progress bar over jobs.
        retries: Dask's retries of a task whose call itself raised (a job's own
            errors are caught and reported, not retried; a worker's death is
            rescheduled by Dask independently of this).
        report: write ``index.html`` and its plots (``summary.csv`` is always written).
        robust: also find one placement for every group of >= 2 takes that share
            cell, robot, role, workspace file and scenario
            (``optimize_placement(demos=[...])``, the cost summed over the
            takes): one more task per group, written atomically as
            ``out_dir/robust/<group>/`` (:class:`~drake_collab.MultiTakeResult`),
            skipped when there with the same inputs; ``out_dir/robust.csv``
            compares each with its takes' own optima.

    Raises:
        InvalidInputError: bad jobs (types, repeated names), an ``out_dir`` that
            holds files but is not a sweep's, n_workers with a client.
        SweepInterrupted: on Ctrl-C, after the summary of what finished is written.
    """
    from tqdm import tqdm

    from drake_collab.sweep import report as sweep_report

    started = time.perf_counter()
    jobs = _check_jobs(jobs)
    if n_workers is not None:
        if client is not None:
            raise InvalidInputError("n_workers sizes the local cluster: do not pass it with client")
        if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
            raise InvalidInputError(f"n_workers must be an integer >= 1, got {n_workers!r}")
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise InvalidInputError(f"retries must be an integer >= 0, got {retries!r}")
    if not isinstance(robust, bool):
        raise InvalidInputError(f"robust must be True or False, got {robust!r}")
    out = Path(out_dir).resolve()
    _claim(out)
    summary = SweepSummary(out_dir=out, robust=robust)
    rows: dict[str, dict[str, Any]] = {}
    status: dict[str, str] = {}
    preparer = _Preparer(out)
    prepared: list[_Task] = []
    pending: list[_Task | _RobustTask] = []
    for job in jobs:
        try:
            task = preparer.task(job)
        except DrakeCollabError as err:
            rows[job.name] = {**_labels_row(job), "status": "failed", "error": _one_line(err)}
            status[job.name] = "failed"
            continue
        prepared.append(task)
        row = _finished_row(task)
        if row is not None:
            rows[job.name] = {**row, "status": "skipped"}
            status[job.name] = "skipped"
        else:
            rows[job.name] = {**task.labels, "name": job.name, "status": "not run"}
            pending.append(task)

    groups = _robust_groups(prepared, out) if robust else []
    robust_rows: dict[str, dict[str, Any]] = {}
    robust_status: dict[str, str] = {}
    unprepared = [job for job in jobs if status.get(job.name) == "failed"]
    for group in groups:
        robust_rows[group.name] = {
            **group.labels,
            "takes": len(group.takes),
            "members": ";".join(t.name for t in group.takes),
            "status": "not run",
        }
    group_names = [group.name for group in groups]
    _remove_temporaries(out, [job.name for job in jobs], group_names)

    csv_path = out / "summary.csv"
    robust_csv_path = out / "robust.csv"

    def ordered_rows() -> list[dict[str, Any]]:
        return [rows[job.name] for job in jobs]

    def record(task: "_Task | _RobustTask", row: dict[str, Any]) -> None:
        if isinstance(task, _RobustTask):
            robust_rows[task.name] = row
            robust_status[task.name] = row["status"]
        else:
            rows[task.name] = row
            status[task.name] = row["status"]

    def finish() -> SweepSummary:
        # Nothing of ours writes into out_dir any more: the last temporaries can go.
        _remove_temporaries(out, [job.name for job in jobs], group_names)
        for task in pending:
            name = task.name
            if isinstance(task, _RobustTask):
                if name not in robust_status:
                    row = _finished_robust_row(task)
                    if row is not None:
                        record(task, {**row, "status": "computed"})
            elif name not in status:
                # Written by a worker whose answer never reached us (Ctrl-C, say).
                row = _finished_row(task)
                if row is not None:
                    record(task, {**row, "status": "computed"})
        for job in jobs:
            state = status.get(job.name, "not run")
            {
                "computed": summary.computed,
                "skipped": summary.skipped,
                "failed": summary.failed,
            }.get(state, summary.not_run).append(job.name)
            if state == "failed":
                summary.errors[job.name] = str(rows[job.name].get("error", ""))
        summary.rows = ordered_rows()
        summary.summary_csv = sweep_report.write_summary_csv(summary.rows, csv_path)
        if robust:
            by_name = {row["name"]: row for row in summary.rows}
            summary.robust_rows = []
            for group in groups:
                state = robust_status.get(group.name, "not run")
                {
                    "computed": summary.robust_computed,
                    "skipped": summary.robust_skipped,
                    "failed": summary.robust_failed,
                }.get(state, summary.robust_not_run).append(group.name)
                row = dict(robust_rows[group.name])
                row["status"] = state
                if state == "failed":
                    summary.robust_errors[group.name] = str(row.get("error", ""))
                left_out = _left_out(group, unprepared)
                if left_out:
                    note = f"left out (failed before running): {', '.join(left_out)}"
                    row["notes"] = "; ".join(n for n in (row.get("notes"), note) if n)
                members = [by_name[t.name] for t in group.takes]
                summary.robust_rows.append(sweep_report.compare_with_takes(row, members))
            summary.robust_csv = sweep_report.write_robust_csv(summary.robust_rows, robust_csv_path)
        summary.wall_time = time.perf_counter() - started
        return summary

    last_write = [time.monotonic()]

    def write_now_and_then() -> None:
        if time.monotonic() - last_write[0] >= _CSV_PERIOD:
            last_write[0] = time.monotonic()
            sweep_report.write_summary_csv(ordered_rows(), csv_path)

    def plan_groups() -> list[_RobustTask]:
        """After the takes: each group seeded with its takes' θ*; a stored one is skipped."""
        planned = []
        for i, group in enumerate(groups):
            groups[i] = group = _seeded(group, rows)
            row = _finished_robust_row(group)
            if row is not None:
                record(group, {**row, "status": "skipped"})
                bar.update(1)
            else:
                planned.append(group)
        return planned

    done_before = sum(1 for s in status.values() if s in ("skipped", "failed"))
    bar = tqdm(
        total=len(jobs) + len(groups),
        initial=done_before,
        disable=not progress,
        desc="sweep",
        unit="task",
        dynamic_ncols=True,
    )
    try:
        with contextlib.ExitStack() as stack:
            connected: list[Client] = []

            def dask_client() -> "Client":
                if not connected:
                    n_local = min(n_workers or _cores(), len(pending) + len(groups))
                    connected.append(stack.enter_context(_connect(client, n_local)))
                    summary.workers = sum(connected[0].nthreads().values())
                return connected[0]

            if pending:
                _run_tasks(
                    dask_client(), pending, record, bar, retries, on_progress=write_now_and_then
                )
            # The groups start from their takes' own θ*: they run once the takes are done.
            planned = plan_groups()
            if planned:
                pending.extend(planned)
                _run_tasks(
                    dask_client(), planned, record, bar, retries, on_progress=write_now_and_then
                )
    except KeyboardInterrupt:
        bar.close()
        finish()
        raise SweepInterrupted(summary) from None
    finally:
        bar.close()
    finish()
    if report:
        summary.index_html = sweep_report.write_report(
            summary.rows,
            out,
            robust=_load_robust(out, summary.robust_rows) if robust else None,
        )
    return summary


def _left_out(group: _RobustTask, unprepared: Sequence[Job]) -> list[str]:
    """Jobs that failed before running but carry the group's cell, robot, role and workspace."""
    names = []
    for job in unprepared:
        labels = _labels_row(job)
        same = all(labels[k] == group.labels[k] for k in ("cell", "robot", "role", "workspace"))
        if same:
            names.append(job.name)
    return names


def _load_robust(
    out_dir: Path, robust_rows: Sequence[dict[str, Any]]
) -> "list[sweep_report.RobustGroup]":
    """Each group's row with its result read back (None where it has none or it is damaged)."""
    from drake_collab.results.multi_take import MultiTakeResult
    from drake_collab.sweep.report import DONE, RobustGroup

    groups = []
    for row in robust_rows:
        result = None
        if row.get("status") in DONE:
            try:
                result = MultiTakeResult.load(out_dir / _ROBUST_DIR / str(row["group"]))
            except DrakeCollabError as err:
                row["notes"] = "; ".join(
                    n for n in (row.get("notes"), f"result unreadable: {_one_line(err)}") if n
                )
        groups.append(RobustGroup(row=row, result=result))
    return groups


def _run_tasks(
    client: "Client",
    tasks: Sequence["_Task | _RobustTask"],
    record: Callable[["_Task | _RobustTask", dict[str, Any]], None],
    bar: Any,
    retries: int,
    *,
    on_progress: Any,
) -> None:
    """Submit ``tasks`` and ``record(task, row)`` each outcome as it arrives."""
    from distributed import as_completed
    from distributed.scheduler import KilledWorker

    token = uuid.uuid4().hex[:8]
    by_key: dict[str, tuple[_Task | _RobustTask, int]] = {}
    failed = [0]

    def submit(task: "_Task | _RobustTask", attempt: int) -> Any:
        if isinstance(task, _RobustTask):
            # A group solves every take at each step: it goes first, so it does not
            # start last and finish long after the single takes.
            key = f"drake_collab-sweep-robust-{task.name}-{token}-{attempt}"
            future = client.submit(
                _run_robust_task, task, key=key, pure=False, retries=retries, priority=1
            )
        else:
            key = f"drake_collab-sweep-{task.name}-{token}-{attempt}"
            future = client.submit(_run_task, task, key=key, pure=False, retries=retries)
        by_key[key] = (task, attempt)
        return future

    futures = [submit(task, 0) for task in tasks]
    queue = as_completed(futures, loop=client.loop, with_results=False)
    try:
        for future in queue:
            task, attempt = by_key.pop(future.key)
            if future.status == "cancelled":
                if attempt < _MAX_RESUBMISSIONS:
                    # A scheduler restart (client.restart) cancels every task: run it again.
                    queue.add(submit(task, attempt + 1))
                    continue
                outcome = _failure(task, f"cancelled {attempt + 1} times by the scheduler")
            elif future.status == "error":
                err = future.exception()
                if isinstance(err, KilledWorker):
                    outcome = _failure(
                        task,
                        "the workers running this job died repeatedly (killed by the OS, out "
                        f"of memory, a crash in native code?): {err}",
                    )
                else:
                    outcome = _failure(task, f"{type(err).__name__}: {err}")
            else:
                outcome = future.result()
            future.release()
            record(task, outcome["row"])
            bar.update(1)
            if outcome["row"]["status"] == "failed":
                failed[0] += 1
                bar.set_postfix(failed=failed[0])
            on_progress()
    except BaseException:
        client.cancel([f for f in futures if not f.done()] + list(queue.futures))
        raise


def _failure(task: "_Task | _RobustTask", message: str) -> dict[str, Any]:
    row: dict[str, Any] = {**task.labels, "status": "failed", "error": message}
    if isinstance(task, _RobustTask):
        row.update(takes=len(task.takes), members=";".join(t.name for t in task.takes))
    else:
        row["name"] = task.name
    return {"row": row}


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text or type(err).__name__


# --------------------------------------------------------------------------- worker side
# Each worker process builds a robot once per (thread, robot source, cell) — a
# Robot is not thread-safe — and fits a workspace model once per (file, seed).
# Measured: a robot with its cell 10-35 ms, EM on 1000 points 0.13 s; small
# against a job (seconds), but paid once per process instead of once per job.
_ROBOTS: "OrderedDict[tuple[int, str], Robot]" = OrderedDict()
_MODELS: "OrderedDict[tuple[str, int], HumanWorkspaceModel]" = OrderedDict()
_CACHE_SIZE = 8
_cache_lock = threading.Lock()


def _cached(cache: "OrderedDict[Any, Any]", key: Any, build: Any) -> Any:
    with _cache_lock:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    value = build()
    with _cache_lock:
        cache[key] = value
        while len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    return value


def _robot_for(scenario: "Scenario") -> "Robot":
    source = scenario.robot
    if source is None:
        raise ConfigError("the job's scenario names no robot")
    key = (threading.get_ident(), repr((source, scenario.cell)))

    def build() -> "Robot":
        from drake_collab.drake.robot import load_robot

        return load_robot(source, cell=scenario.cell)

    return _cached(_ROBOTS, key, build)


def _workspace_for(task: "_Task | _RobustTask", seed: int) -> "HumanWorkspaceModel":
    from drake_collab.io import load_points
    from drake_collab.workspace.model import HumanWorkspaceModel

    def build() -> HumanWorkspaceModel:
        if task.workspace.lower().endswith(".json"):
            return HumanWorkspaceModel.load(task.workspace)
        return HumanWorkspaceModel(random_state=seed).fit(load_points(task.workspace))

    return _cached(_MODELS, (task.workspace_sha, seed), build)


def _demo_for(task: "_Task | _Take") -> "CollaborativeDemo":
    from drake_collab.io import load_demo
    from drake_collab.motion.demo import CollaborativeDemo

    demo = load_demo(task.demo, human=task.human_body, robot=task.robot_body, max_gap=task.max_gap)
    if task.role == "swapped":
        if hasattr(demo, "swapped"):
            return demo.swapped()
        return CollaborativeDemo(human=demo.robot, robot=demo.human, name=demo.name)
    return demo


def _measure(result: "PlacementResult", name: str, reduce: str = "min") -> float | str:
    """A measure others add to PlacementResult (attribute or method), reduced to one number."""
    import numpy as np

    value = getattr(result, name, None)
    if value is None:
        return ""
    if callable(value):
        value = value()
    for attribute in ("minimum", "min", "value"):
        if not isinstance(value, int | float | np.ndarray | list | tuple) and hasattr(
            value, attribute
        ):
            value = getattr(value, attribute)
            value = value() if callable(value) else value
            break
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return ""
    if array.size == 0 or not np.any(np.isfinite(array)):
        return ""
    return float(np.nanmin(array) if reduce == "min" else np.nanmean(array))


def _slowdown(result: "PlacementResult", robot: "Robot") -> float | str:
    """How much slower than the demonstration the arm must go (``result.retime()``), if offered."""
    method = getattr(result, "retime", None)
    if not callable(method):
        return ""
    parameters = inspect.signature(method).parameters
    retiming = method(robot=robot) if "robot" in parameters else method()
    slowdown = getattr(retiming, "slowdown", None)
    return "" if slowdown is None else float(slowdown)


def _summary_row(
    result: "PlacementResult", task: _Task, robot: "Robot", notes: list[str]
) -> dict[str, Any]:
    import numpy as np

    theta = result.theta
    row: dict[str, Any] = {**task.labels, "name": task.name, "status": "computed"}
    row.update({"x_m": float(theta.x), "y_m": float(theta.y), "yaw_rad": float(theta.yaw)})
    for term in ("total", "accuracy", "orientation", "human", "joints", "workspace"):
        row[f"cost_{term}"] = float(getattr(result.cost, term))
    row["frames_reached"] = int(np.sum(result.reachable))
    row["frames"] = int(len(result.reachable))
    row["max_position_error_m"] = float(np.max(result.position_error))
    orientation = np.asarray(result.orientation_error, dtype=float)
    row["max_orientation_error_rad"] = (
        float(np.nanmax(orientation)) if np.any(np.isfinite(orientation)) else ""
    )
    human_start = result.placed_demo.human.positions[0]
    row["human_start_x_m"] = float(human_start[0])
    row["human_start_y_m"] = float(human_start[1])
    row["min_joint_margin"] = _measure(result, "joint_margin")
    row["human_comfort"] = _measure(result, "human_comfort", reduce="mean")
    row["min_clearance_m"] = _measure(result, "clearance")
    row["min_human_clearance_m"] = _measure(result, "human_clearance")
    try:
        row["slowdown"] = _slowdown(result, robot)
    except Exception as err:  # noqa: BLE001 - an optional measure must not fail the job
        row["slowdown"] = ""
        notes.append(f"retime failed: {_one_line(err)}")
    row["notes"] = "; ".join(dict.fromkeys(notes))
    return row


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@contextlib.contextmanager
def _placing() -> Iterator[list[warnings.WarningMessage]]:
    """BLAS at one thread (the batched solver's systems are 7×7), every warning recorded."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def _notes(caught: list[warnings.WarningMessage]) -> list[str]:
    return [" ".join(str(w.message).split()) for w in caught]


def _failed_row(row: dict[str, Any], started: float, error: str) -> dict[str, Any]:
    """``row`` marked failed with ``error``, the traceback being handled and the wall time."""
    row["status"] = "failed"
    row["wall_time_s"] = time.perf_counter() - started
    row["error"] = error
    row["traceback"] = traceback.format_exc(limit=8)
    return row


def _run_task(task: _Task) -> dict[str, Any]:
    """One job, on a worker: load, place, save atomically; never raises for the job's own errors."""
    started = time.perf_counter()
    worker = _worker_name()
    try:
        # A result lost with a dead worker's memory is recomputed by Dask: the
        # file may already be there.
        row = _finished_row(task)
        if row is not None:
            return {"row": {**row, "status": "computed", "worker": worker}}
        from drake_collab.schema.scenario import Scenario
        from drake_collab.search.optimizer import optimize_placement

        with _placing() as caught:
            scenario = Scenario.from_yaml(task.scenario_yaml, source=f"job {task.name}")
            robot = _robot_for(scenario)
            demo = _demo_for(task)
            model = _workspace_for(task, scenario.seed)
            result = optimize_placement(demo, model, robot, scenario=scenario, progress=False)
            row = _summary_row(result, task, robot, _notes(caught))
            row["worker"] = worker
            row["wall_time_s"] = time.perf_counter() - started
            result.metadata = replace(
                result.metadata,
                sweep={
                    "format": _FORMAT,
                    "job": task.name,
                    "inputs_hash": task.inputs_hash,
                    "demo": task.demo,
                    "workspace": task.workspace,
                    "role": task.role,
                    "row": {k: v for k, v in row.items() if k != "worker"},
                },
            )
            result.save(task.result_path, overwrite=True)
        return {"row": row}
    except Exception as err:  # noqa: BLE001 - every job error is reported, the sweep goes on
        row = {**task.labels, "name": task.name, "worker": worker}
        return {"row": _failed_row(row, started, f"{type(err).__name__}: {_one_line(err)}")}


def _robust_row(result: "MultiTakeResult", task: _RobustTask, notes: list[str]) -> dict[str, Any]:
    """The group's own numbers (the per-take comparison is added on the client)."""
    import numpy as np

    theta = result.theta
    row: dict[str, Any] = {
        **task.labels,
        "takes": len(task.takes),
        "members": ";".join(take.name for take in task.takes),
        "status": "computed",
        "x_m": float(theta.x),
        "y_m": float(theta.y),
        "yaw_rad": float(theta.yaw),
        "robust_cost_total": float(result.cost.total),
        "take_costs": [float(c) for c in result.take_costs],
        "all_reached": bool(result.all_reached),
        "frames_reached": int(sum(int(np.sum(t.reachable)) for t in result.takes)),
        "frames": int(sum(len(t.reachable) for t in result.takes)),
        "max_position_error_m": float(max(np.max(t.position_error) for t in result.takes)),
    }
    margins = [_measure(take, "joint_margin") for take in result.takes]
    numbers = [m for m in margins if isinstance(m, float)]
    row["min_joint_margin"] = min(numbers) if numbers else ""
    row["notes"] = "; ".join(dict.fromkeys(notes))
    return row


def _run_robust_task(task: _RobustTask) -> dict[str, Any]:
    """One placement for every take of a group, on a worker; never raises for its own errors."""
    started = time.perf_counter()
    worker = _worker_name()
    stage = "preparing"
    try:
        row = _finished_robust_row(task)
        if row is not None:
            return {"row": {**row, "status": "computed", "worker": worker}}
        from drake_collab.schema.scenario import Scenario
        from drake_collab.search.optimizer import optimize_placement

        with _placing() as caught:
            scenario = Scenario.from_yaml(task.scenario_yaml, source=f"robust group {task.name}")
            robot = _robot_for(scenario)
            demos = []
            for take in task.takes:
                stage = f"take {take.name}"
                demos.append(_demo_for(take))
            stage = "workspace"
            model = _workspace_for(task, scenario.seed)
            stage = "placement"
            result = optimize_placement(
                workspace_model=model,
                robot=robot,
                demos=demos,
                scenario=scenario,
                progress=False,
                workers=1,
            )
            row = _robust_row(result, task, _notes(caught))
            row["worker"] = worker
            row["wall_time_s"] = time.perf_counter() - started
            record = {
                "format": _FORMAT,
                "kind": "robust",
                "group": task.name,
                "inputs_hash": task.inputs_hash,
                "takes": [take.name for take in task.takes],
                "row": {k: v for k, v in row.items() if k != "worker"},
            }
            for take_result in result.takes:
                take_result.metadata = replace(take_result.metadata, sweep=record)
            stage = "saving"
            result.save(task.result_path, overwrite=True)
        return {"row": row}
    except Exception as err:  # noqa: BLE001 - every group error is reported, the sweep goes on
        where = f" ({stage})" if stage not in ("placement", "saving") else ""
        row = {**task.labels, "takes": len(task.takes), "worker": worker}
        row["members"] = ";".join(take.name for take in task.takes)
        return {"row": _failed_row(row, started, f"{type(err).__name__}{where}: {_one_line(err)}")}


# --------------------------------------------------------------------------- the YAML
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
                    robot_spec: str | Path = (
                        robot
                        if "://" in robot or not robot.endswith((".urdf", ".sdf", ".xml", ".yaml"))
                        else path(robot)
                    )
                    for role in self.roles:
                        parts = [demo.stem, cell.name, Path(robot).stem, role]
                        name = "__".join(_safe(p) for p in parts if p)
                        jobs.append(
                            Job(
                                name,
                                demo=demo,
                                workspace=workspace,
                                robot=robot_spec,
                                cell=cell_spec,
                                role=role,
                                scenario=scenario,
                                human_body=self.human_body,
                                robot_body=self.robot_body,
                                max_gap=self.max_gap,
                            )
                        )
        for spec in self.jobs:
            robot_spec = (
                spec.robot
                if "://" in spec.robot
                or not spec.robot.endswith((".urdf", ".sdf", ".xml", ".yaml"))
                else path(spec.robot)
            )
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
                    robot=robot_spec,
                    cell=cell_spec,
                    role=spec.role,
                    scenario=path(spec.scenario) if spec.scenario else scenario,
                    human_body=self.human_body,
                    robot_body=self.robot_body,
                    max_gap=self.max_gap,
                )
            )
        return _check_jobs(jobs)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text).strip(".") or "x"


def load_sweep(path: "str | os.PathLike[str]") -> SweepConfig:
    """Read and validate a sweep YAML file (errors name the file)."""
    from drake_collab.schema.scenario import load_typed_yaml

    return load_typed_yaml(path, SweepConfig, what="sweep file")


# --------------------------------------------------------------------------- command line
def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``drake-collab sweep``'s arguments to ``parser``; return it."""
    parser.add_argument("config", metavar="SWEEP.yaml", help="the sweep file (SweepConfig)")
    parser.add_argument("--out", required=True, metavar="DIR", help="the sweep's folder")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask scheduler (default: a local cluster)"
    )
    where.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: the cores)"
    )
    parser.add_argument(
        "--robust",
        action="store_true",
        help="also one placement per cell, robot and role for all its takes (robust.csv)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def run_sweep_command(args: argparse.Namespace) -> int:
    """Run ``drake-collab sweep``: 0 all has a result, 1 a job or group failed, 130 interrupted."""
    if args.workers is not None and args.workers < 1:
        raise InvalidInputError(f"--workers must be >= 1, got {args.workers}")
    config_path = Path(args.config)
    config = load_sweep(config_path)
    jobs = config.to_jobs(config_path.parent)
    try:
        summary = run_sweep(
            jobs,
            args.out,
            client=args.scheduler,
            n_workers=args.workers,
            progress=not args.quiet,
            robust=bool(getattr(args, "robust", False) or config.robust),
        )
    except SweepInterrupted as stop:
        print(f"\n{stop}", file=sys.stderr)
        print(f"  summary of what finished -> {stop.summary.summary_csv}", file=sys.stderr)
        return 130
    print(summary)
    return 0 if not summary.failed and not summary.robust_failed else 1


def _main(argv: list[str] | None = None) -> int:
    """``python -m drake_collab.sweep`` (the same as ``drake-collab sweep``)."""
    parser = add_sweep_arguments(
        argparse.ArgumentParser(prog="drake-collab sweep", description=run_sweep.__doc__)
    )
    args = parser.parse_args(argv)
    try:
        return run_sweep_command(args)
    except DrakeCollabError as err:
        print(f"drake-collab sweep: error: {_one_line(err)}", file=sys.stderr)
        return 2
