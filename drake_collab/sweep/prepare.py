"""Jobs into tasks, on the client: each input file hashed once, the scenario in canonical YAML.

A job's inputs' hash is the SHA-256 of the demonstration file's bytes, the
workspace file's bytes, a robot model file's bytes, the robot, cell and role
labels, the body names and the job's scenario as canonical YAML (which holds
the cell's geometry). A result stored with the same hash is the job's answer
(see :mod:`drake_collab.sweep.records`); the hash's recipe is fixed, so old
sweep folders resume.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drake_collab.exceptions import ConfigError, InvalidInputError
from drake_collab.sweep.config import load_cell
from drake_collab.sweep.jobs import CELL_LAYOUTS, Job, JobLabels
from drake_collab.sweep.specs import FORMAT, JobTask

if TYPE_CHECKING:
    from drake_collab.schema.cell import Cell
    from drake_collab.schema.robot_source import RobotSource
    from drake_collab.schema.scenario import Scenario

__all__ = ["Preparer", "sha256"]

_WORKSPACE_SUFFIXES = (".csv", ".npz", ".json")
# What may differ between the takes of one robust group: how each demonstration is read.
_PER_TAKE_INPUTS = ("demo_sha256", "human_body", "robot_body", "max_gap")


def sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _digest(inputs: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()


class Preparer:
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
                self._hashes[path] = sha256(path)
            except OSError as err:
                raise InvalidInputError(
                    f"{what} file {path}: cannot read ({err.strerror})"
                ) from err
        return self._hashes[path]

    def scenario(self, given: Scenario | str | os.PathLike[str] | None) -> Scenario:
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
        self, given: str | os.PathLike[str] | RobotSource, base: Scenario
    ) -> tuple[RobotSource, str | None, str]:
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
        self, given: str | os.PathLike[str] | Cell | None, base: Scenario
    ) -> tuple[Cell | None, str]:
        """The job's cell (None: none) and its label."""
        from drake_collab.schema.cell import Cell

        if given is None:
            return base.cell, (base.cell.name if base.cell is not None else "")
        if isinstance(given, Cell):
            return given.validate(), given.name or "cell"
        if isinstance(given, str) and given in CELL_LAYOUTS:
            cell: Cell = getattr(Cell, given)()
            return cell, given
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

    def task(self, job: Job) -> JobTask:
        """The job's task: its files hashed, its scenario canonical, its result's path."""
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
            "format": FORMAT,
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
        shared = {k: inputs[k] for k in inputs if k not in _PER_TAKE_INPUTS}
        return JobTask(
            name=job.name,
            demo=str(demo),
            workspace=str(workspace),
            workspace_sha=workspace_sha,
            human_body=job.human_body,
            robot_body=job.robot_body,
            max_gap=float(job.max_gap),
            role=job.role,
            scenario_yaml=scenario_yaml,
            inputs_hash=_digest(inputs),
            result_path=str(self.out_dir / f"{job.name}.npz"),
            labels=JobLabels(
                demo=os.fspath(job.demo),
                workspace=os.fspath(job.workspace),
                robot=robot_label,
                cell=cell_label,
                role=job.role,
            ),
            group_key=_digest(shared),
        )
