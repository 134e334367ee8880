"""What a sweep stores in each result (``metadata.sweep``) and how a rerun reads it back.

A job's result ``out_dir/<name>.npz`` holds a :class:`JobRecord`; each take of
a robust group's folder holds the group's :class:`RobustRecord`. A job (or
group) whose stored record has the same inputs' hash is skipped; a record that
is absent, damaged or of another format means "compute it again".
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.sweep.jobs import Role, as_role
from drake_collab.sweep.rows import RobustRow, SummaryRow
from drake_collab.sweep.specs import FORMAT, JobTask, RobustTask

__all__ = [
    "JobRecord",
    "RobustRecord",
    "finished_robust_row",
    "finished_row",
    "stored_record",
]


def _text(doc: Mapping[str, Any], key: str) -> str:
    value = doc.get(key)
    if not isinstance(value, str):
        raise DataFormatError(f"sweep record: {key!r} must be text, got {value!r}")
    return value


def _check_keys(doc: Mapping[str, Any], keys: tuple[str, ...], kind: str) -> None:
    if doc.get("format") != FORMAT:
        raise DataFormatError(f"sweep record: format {doc.get('format')!r}, expected {FORMAT!r}")
    unknown = sorted(k for k in doc if k not in keys)
    missing = [k for k in keys if k not in doc]
    if unknown or missing:
        raise DataFormatError(f"{kind}: unknown keys {unknown}, missing keys {missing}")


def _row_record(doc: Mapping[str, Any]) -> Mapping[str, Any]:
    row = doc.get("row")
    if not isinstance(row, Mapping):
        raise DataFormatError(f"sweep record: 'row' must be an object, got {row!r}")
    return row


@dataclass(frozen=True)
class JobRecord:
    """``metadata.sweep`` of a job's result: which job, the inputs' hash, its summary row."""

    job: str
    inputs_hash: str
    demo: str
    workspace: str
    role: Role
    row: SummaryRow

    _KEYS = ("format", "job", "inputs_hash", "demo", "workspace", "role", "row")

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "job": self.job,
            "inputs_hash": self.inputs_hash,
            "demo": self.demo,
            "workspace": self.workspace,
            "role": self.role,
            "row": self.row.to_record(),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> JobRecord:
        """The record a result holds; :class:`DataFormatError` for anything else."""
        _check_keys(doc, cls._KEYS, "job record")
        row = SummaryRow.from_record(_row_record(doc))
        return cls(
            job=_text(doc, "job"),
            inputs_hash=_text(doc, "inputs_hash"),
            demo=_text(doc, "demo"),
            workspace=_text(doc, "workspace"),
            role=_role(doc),
            row=row,
        )


def _role(doc: Mapping[str, Any]) -> Role:
    try:
        return as_role(doc.get("role"))
    except InvalidInputError as err:
        raise DataFormatError(f"job record: {err}") from err


@dataclass(frozen=True)
class RobustRecord:
    """``metadata.sweep`` of each take of a robust group: the group, its hash, its row."""

    group: str
    inputs_hash: str
    takes: tuple[str, ...]
    row: RobustRow

    _KEYS = ("format", "kind", "group", "inputs_hash", "takes", "row")

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "kind": "robust",
            "group": self.group,
            "inputs_hash": self.inputs_hash,
            "takes": list(self.takes),
            "row": self.row.to_record(),
        }

    @classmethod
    def from_json(cls, doc: Mapping[str, Any]) -> RobustRecord:
        """The record a take holds; :class:`DataFormatError` for anything else."""
        _check_keys(doc, cls._KEYS, "robust record")
        if doc.get("kind") != "robust":
            raise DataFormatError(f"robust record: kind {doc.get('kind')!r}, expected 'robust'")
        takes = doc.get("takes")
        if not isinstance(takes, list) or not all(isinstance(t, str) for t in takes):
            raise DataFormatError(f"robust record: 'takes' must list job names, got {takes!r}")
        return cls(
            group=_text(doc, "group"),
            inputs_hash=_text(doc, "inputs_hash"),
            takes=tuple(takes),
            row=RobustRow.from_record(_row_record(doc)),
        )


def stored_record(path: Path) -> dict[str, Any] | None:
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


def finished_row(task: JobTask) -> SummaryRow | None:
    """The stored summary row if the task's result exists with the same inputs."""
    doc = stored_record(Path(task.result_path))
    if doc is None or doc.get("inputs_hash") != task.inputs_hash:
        return None
    try:
        return JobRecord.from_json(doc).row
    except DataFormatError:
        return None


def finished_robust_row(task: RobustTask) -> RobustRow | None:
    """The stored row if the group's folder holds every take with the same inputs."""
    folder = Path(task.result_path)
    doc = stored_record(folder / "take_000.npz")
    if doc is None or doc.get("inputs_hash") != task.inputs_hash:
        return None
    if not all((folder / f"take_{i:03d}.npz").is_file() for i in range(len(task.takes))):
        return None
    try:
        return RobustRecord.from_json(doc).row
    except DataFormatError:
        return None
