"""The rows of ``summary.csv`` and ``robust.csv``: :class:`SummaryRow`, :class:`RobustRow`.

A row's fields are the CSV's columns, in order (units in the names); a few
more fields travel with a row but are not columns (``traceback``,
``take_costs``). Each field's annotation says how it is written and read:

- ``str``: text, always there; ``str | None``: text, empty where absent;
- ``float | None``, ``int | None``, ``bool | None``: a number or flag, None
  where it does not apply (a job that failed, a measure not offered);
- ``Role``, ``Status``: one of :data:`~drake_collab.sweep.jobs.ROLES`,
  :data:`STATUSES`.

Three forms of a row:

- the CSV's (:meth:`~_Row.to_csv_row`, :meth:`~_Row.from_csv_row`): text
  per column, None empty; ``summary.csv`` writes a non-finite number empty,
  ``robust.csv`` writes ``nan`` (a number that cannot be computed is not a
  column that does not apply) and flags as ``true``/``false``;
- the stored record's (:meth:`~_Row.to_record`, :meth:`~_Row.from_record`):
  the JSON object a result file keeps in ``metadata.sweep.row``, what a
  rerun reads back to skip the job. Its keys are the fields that are set;
  ``worker`` is never stored (the job is reported under the worker that ran
  it now), and the fields marked *blank* (optional measures, ``notes``) are
  stored as ``""`` where absent, as the sweep always wrote them;
- a read-only mapping by column name (``row["cost_total"]``, ``row.get``,
  ``dict(row)``), holding the fields that are set: what the report's
  functions read, which take plain dicts as well.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields
from functools import cache
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args

from drake_collab._files import atomic_write
from drake_collab.exceptions import DataFormatError
from drake_collab.sweep.jobs import GroupLabels, JobLabels, Role, as_role

__all__ = [
    "COLUMNS",
    "DONE",
    "ROBUST_COLUMNS",
    "STATUSES",
    "RobustRow",
    "Status",
    "SummaryRow",
    "one_line",
    "write_robust_csv",
    "write_summary_csv",
]

Status = Literal["computed", "skipped", "failed", "not run"]
"""What became of a job or group: ``skipped`` had a result with the same inputs."""

STATUSES: tuple[Status, ...] = get_args(Status)
DONE: tuple[Status, ...] = ("computed", "skipped")
"""The statuses of a job or group that has a result."""

_R = TypeVar("_R", bound="_Row")

# Field metadata: an absent value is stored as "" (not left out) / never stored / not a column.
_BLANK = {"blank": True}
_NOT_STORED = {"stored": False}
_NOT_IN_CSV = {"csv": False}


def one_line(err: BaseException) -> str:
    """An error as a row's text: its message on one line (its type where it has none)."""
    text = " ".join(str(err).split())
    return text or type(err).__name__


# --------------------------------------------------------------------------- codecs
def _text_from_cell(text: str) -> str:
    return text


def _optional_text_from_cell(text: str) -> str | None:
    return text or None


def _number_from_cell(text: str) -> float | None:
    return float(text) if text else None


def _count_from_cell(text: str) -> int | None:
    return int(text) if text else None


def _required_count_from_cell(text: str) -> int:
    return int(text)


def _flag_from_cell(text: str) -> bool | None:
    flags = {"true": True, "false": False, "": None}
    if text not in flags:
        raise ValueError(f"expected true or false, got {text!r}")
    return flags[text]


def _role_from_cell(text: str) -> Role:
    return as_role(text)


def _status_from_cell(text: str) -> Status:
    for status in STATUSES:
        if text == status:
            return status
    raise ValueError(f"expected one of {STATUSES}, got {text!r}")


def _not_a_column(text: str) -> None:
    raise ValueError("not a column")


def _text_from_json(value: object) -> str:
    if not isinstance(value, str):
        raise ValueError(f"expected text, got {value!r}")
    return value


def _optional_text_from_json(value: object) -> str | None:
    return None if value is None or value == "" else _text_from_json(value)


def _number_from_json(value: object) -> float | None:
    if value is None or value == "":
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"expected a number, got {value!r}")
    return float(value)


def _required_number(value: object) -> float:
    number = _number_from_json(value)
    if number is None:
        raise ValueError(f"expected a number, got {value!r}")
    return number


def _count_from_json(value: object) -> int | None:
    if value is None:
        return None
    if not isinstance(value, int) or isinstance(value, bool):
        raise ValueError(f"expected an integer, got {value!r}")
    return value


def _required_count_from_json(value: object) -> int:
    count = _count_from_json(value)
    if count is None:
        raise ValueError("expected an integer, got null")
    return count


def _flag_from_json(value: object) -> bool | None:
    if value is not None and not isinstance(value, bool):
        raise ValueError(f"expected true or false, got {value!r}")
    return value


def _numbers_from_json(value: object) -> tuple[float, ...] | None:
    if value is None:
        return None
    if not isinstance(value, list | tuple):
        raise ValueError(f"expected a list of numbers, got {value!r}")
    return tuple(_required_number(v) for v in value)


def _role_from_json(value: object) -> Role:
    return _role_from_cell(_text_from_json(value))


def _status_from_json(value: object) -> Status:
    return _status_from_cell(_text_from_json(value))


# annotation -> (from a CSV cell, from a JSON value)
_CODECS: dict[str, tuple[Callable[[str], Any], Callable[[object], Any]]] = {
    "str": (_text_from_cell, _text_from_json),
    "str | None": (_optional_text_from_cell, _optional_text_from_json),
    "float | None": (_number_from_cell, _number_from_json),
    "int": (_required_count_from_cell, _required_count_from_json),
    "int | None": (_count_from_cell, _count_from_json),
    "bool | None": (_flag_from_cell, _flag_from_json),
    "tuple[float, ...] | None": (_not_a_column, _numbers_from_json),
    "Role": (_role_from_cell, _role_from_json),
    "Status": (_status_from_cell, _status_from_json),
}


@dataclass(frozen=True)
class _Field:
    name: str
    from_cell: Callable[[str], Any]
    from_json: Callable[[object], Any]
    csv: bool
    stored: bool
    blank: bool


@cache
def _spec(cls: type[_Row]) -> tuple[_Field, ...]:
    out = []
    for f in fields(cls):  # type: ignore[arg-type]
        annotation = str(f.type)
        if annotation not in _CODECS:
            raise TypeError(f"{cls.__name__}.{f.name}: no codec for annotation {annotation!r}")
        from_cell, from_json = _CODECS[annotation]
        out.append(
            _Field(
                name=f.name,
                from_cell=from_cell,
                from_json=from_json,
                csv=f.metadata.get("csv", True),
                stored=f.metadata.get("stored", True),
                blank=f.metadata.get("blank", False),
            )
        )
    return tuple(out)


@cache
def _names(cls: type[_Row]) -> frozenset[str]:
    return frozenset(f.name for f in _spec(cls))


# --------------------------------------------------------------------------- CSV text
def _summary_cell_text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def _robust_cell_text(value: object) -> str:
    # A number that cannot be computed (a take without its own optimum) reads "nan",
    # not empty as if the column did not apply.
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(value)


# --------------------------------------------------------------------------- the rows
class _Row(Mapping[str, Any]):
    """What both rows share: their columns, their CSV and JSON forms, the mapping view."""

    @staticmethod
    def _cell_text(value: object) -> str:
        """How the CSV writes one value."""
        raise NotImplementedError

    # ------------------------------------------------------------ the mapping view
    def __getitem__(self, key: str) -> Any:
        if key in _names(type(self)):
            value = getattr(self, key)
            if value is not None:
                return value
        raise KeyError(key)

    def __iter__(self) -> Iterator[str]:
        return (f.name for f in _spec(type(self)) if getattr(self, f.name) is not None)

    def __len__(self) -> int:
        return sum(1 for _ in self)

    # ------------------------------------------------------------ CSV
    @classmethod
    def columns(cls) -> tuple[str, ...]:
        """The CSV's header: the fields that are columns, in order."""
        return tuple(f.name for f in _spec(cls) if f.csv)

    @classmethod
    def csv_cells(cls, row: Mapping[str, Any]) -> list[str]:
        """The CSV line of ``row`` (this class's row or any mapping by column name)."""
        return [cls._cell_text(row.get(column)) for column in cls.columns()]

    def to_csv_row(self) -> dict[str, str]:
        """Column → the text the CSV holds."""
        return dict(zip(self.columns(), self.csv_cells(self), strict=True))

    @classmethod
    def from_csv_row(cls: type[_R], cells: Mapping[str, str]) -> _R:
        """The row a CSV line holds (``csv.DictReader``'s dict); every column must be there.

        Exact for what the CSV can hold: the fields that are not columns come back
        None, and so do the non-finite numbers ``summary.csv`` writes empty.
        """
        columns = cls.columns()
        missing = [c for c in columns if c not in cells]
        unknown = [c for c in cells if c not in columns]
        if missing or unknown:
            raise DataFormatError(
                f"not a {cls.__name__} line: "
                + "; ".join(
                    part
                    for part in (
                        f"missing columns {missing}" if missing else "",
                        f"unknown columns {unknown}" if unknown else "",
                    )
                    if part
                )
            )
        values: dict[str, Any] = {}
        for f in _spec(cls):
            if not f.csv:
                continue
            try:
                values[f.name] = f.from_cell(cells[f.name])
            except ValueError as err:
                raise DataFormatError(f"{cls.__name__} column {f.name!r}: {err}") from err
        return cls(**values)

    # ------------------------------------------------------------ the stored record
    def to_record(self) -> dict[str, Any]:
        """The row as a result file stores it (JSON): the fields that are set, but ``worker``."""
        record: dict[str, Any] = {}
        for f in _spec(type(self)):
            if not f.stored:
                continue
            value = getattr(self, f.name)
            if value is None:
                if f.blank:
                    record[f.name] = ""
                continue
            record[f.name] = list(value) if isinstance(value, tuple) else value
        return record

    @classmethod
    def from_record(cls: type[_R], record: Mapping[str, Any]) -> _R:
        """The row a stored record holds; :class:`DataFormatError` for unknown keys, bad values."""
        names = _names(cls)
        unknown = sorted(k for k in record if k not in names)
        if unknown:
            raise DataFormatError(f"{cls.__name__} record: unknown keys {unknown}")
        values: dict[str, Any] = {}
        for f in _spec(cls):
            if f.name not in record:
                continue
            try:
                values[f.name] = f.from_json(record[f.name])
            except ValueError as err:
                raise DataFormatError(f"{cls.__name__} record: {f.name!r}: {err}") from err
        try:
            return cls(**values)
        except TypeError as err:  # a required field missing
            raise DataFormatError(f"{cls.__name__} record: {err}") from err


@dataclass(frozen=True)
class SummaryRow(_Row):
    """One job's row of ``summary.csv``.

    Labels: ``name`` (the job), ``demo`` and ``workspace`` (the files as the job
    gave them), ``robot``, ``cell`` (their labels), ``role``; ``status``. The
    placement θ* (``x_m``, ``y_m`` [m], ``yaw_rad`` [rad]) and its cost φ
    (``cost_total`` and each term), frames reached of ``frames``, the largest
    position [m] and orientation [rad] errors, the smallest joint margin
    [rad], the human's comfort (mean Mahalanobis distance [σ]), the slowdown
    the arm needs, the smallest clearances to the cell and the partner [m],
    the human's placed start (``human_start_x_m``, ``human_start_y_m``), the
    job's ``wall_time_s`` on ``worker``; ``error`` (failed jobs) and
    ``notes`` (the warnings of the placement). ``traceback`` (failed jobs) is
    kept with the row, not in the CSV.
    """

    @staticmethod
    def _cell_text(value: object) -> str:
        return _summary_cell_text(value)

    name: str
    demo: str = ""
    workspace: str = ""
    robot: str = ""
    cell: str = ""
    role: Role = "recorded"
    status: Status = "not run"
    x_m: float | None = None
    y_m: float | None = None
    yaw_rad: float | None = None
    cost_total: float | None = None
    cost_accuracy: float | None = None
    cost_orientation: float | None = None
    cost_human: float | None = None
    cost_joints: float | None = None
    cost_workspace: float | None = None
    frames_reached: int | None = None
    frames: int | None = None
    max_position_error_m: float | None = None
    max_orientation_error_rad: float | None = field(default=None, metadata=_BLANK)
    min_joint_margin: float | None = field(default=None, metadata=_BLANK)
    human_comfort: float | None = field(default=None, metadata=_BLANK)
    slowdown: float | None = field(default=None, metadata=_BLANK)
    min_clearance_m: float | None = field(default=None, metadata=_BLANK)
    min_human_clearance_m: float | None = field(default=None, metadata=_BLANK)
    human_start_x_m: float | None = None
    human_start_y_m: float | None = None
    wall_time_s: float | None = None
    worker: str | None = field(default=None, metadata=_NOT_STORED)
    error: str | None = None
    notes: str | None = field(default=None, metadata=_BLANK)
    traceback: str | None = field(default=None, metadata=_NOT_IN_CSV)

    @classmethod
    def of(
        cls, name: str, labels: JobLabels, status: Status = "not run", error: str | None = None
    ) -> SummaryRow:
        """A row with a job's labels and a status (and the error that failed it)."""
        return cls(
            name=name,
            demo=labels.demo,
            workspace=labels.workspace,
            robot=labels.robot,
            cell=labels.cell,
            role=labels.role,
            status=status,
            error=error,
        )


@dataclass(frozen=True)
class RobustRow(_Row):
    """One robust group's row of ``robust.csv`` (see :data:`ROBUST_COLUMNS`).

    ``take_costs`` (each take's φ at the group's θ) travels with the row and
    is stored, but is not a column; nor is ``traceback``.
    """

    @staticmethod
    def _cell_text(value: object) -> str:
        return _robust_cell_text(value)

    group: str
    cell: str = ""
    robot: str = ""
    role: Role = "recorded"
    workspace: str = ""
    takes: int = 0
    members: str = ""
    status: Status = "not run"
    x_m: float | None = None
    y_m: float | None = None
    yaw_rad: float | None = None
    robust_cost_total: float | None = None
    per_take_cost_total: float | None = None
    price: float | None = None
    all_reached: bool | None = None
    frames_reached: int | None = None
    frames: int | None = None
    max_position_error_m: float | None = None
    min_joint_margin: float | None = field(default=None, metadata=_BLANK)
    max_distance_m: float | None = None
    max_turn_rad: float | None = None
    wall_time_s: float | None = None
    worker: str | None = field(default=None, metadata=_NOT_STORED)
    error: str | None = None
    notes: str | None = field(default=None, metadata=_BLANK)
    take_costs: tuple[float, ...] | None = field(default=None, metadata=_NOT_IN_CSV)
    traceback: str | None = field(default=None, metadata=_NOT_IN_CSV)

    @classmethod
    def of(
        cls,
        labels: GroupLabels,
        members: Sequence[str],
        status: Status = "not run",
        error: str | None = None,
    ) -> RobustRow:
        """A row with a group's labels, its takes' job names and a status."""
        return cls(
            group=labels.group,
            cell=labels.cell,
            robot=labels.robot,
            role=labels.role,
            workspace=labels.workspace,
            takes=len(members),
            members=";".join(members),
            status=status,
            error=error,
        )

    @property
    def member_names(self) -> list[str]:
        """The takes' job names, in the order of the result's ``take_NNN.npz``."""
        return [m for m in self.members.split(";") if m]


COLUMNS = SummaryRow.columns()
"""The columns of ``summary.csv``; ``status`` is computed, skipped, failed or not run."""

ROBUST_COLUMNS = RobustRow.columns()
"""The columns of ``robust.csv``, one row per group of takes (see ``compare_with_takes``).

``members``: the takes' job names, ``;``-separated, in the order of the
result's ``take_NNN.npz``; ``robust_cost_total``: Σ_k φ_k(θ) at the group's one
θ; ``per_take_cost_total``: Σ_k φ_k(θ*_k) at each take's own optimum (nan when
a take has none); ``price`` = the difference; ``min_joint_margin`` [rad] over
every frame of every take at θ; ``max_distance_m`` / ``max_turn_rad``: the
farthest take's θ* from θ, in the plane and in yaw.
"""


# --------------------------------------------------------------------------- the files
def _write_csv(
    rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str], kind: type[_Row]
) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(kind.columns())
            for row in rows:
                writer.writerow(kind.csv_cells(row))

    return atomic_write(path, write, overwrite=True)


def write_summary_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write ``rows`` as CSV with :data:`COLUMNS` (missing values empty), atomically."""
    return _write_csv(rows, path, SummaryRow)


def write_robust_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write the robust groups' rows as CSV with :data:`ROBUST_COLUMNS`, atomically."""
    return _write_csv(rows, path, RobustRow)
