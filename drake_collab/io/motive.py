"""OptiTrack Motive CSV exports (rigid bodies, skeleton bones, their markers and markers).

The layout of a Motive export, as Motive writes it::

    Format Version,1.23,Take Name,...,Export Frame Rate,120.000000,...,Rotation Type,
        Quaternion,Length Units,Millimeters,Coordinate Space,Global
    <blank line>
    ,Type,Rigid Body,...,Rigid Body Marker,...,Marker,...
    ,Name,Wrist,...,Wrist:Marker1,...,Unlabeled 1000,...
    ,ID,1,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,...
    0,0.000000,...

Header rows are found by their shape: the column row is the one starting
``Frame,Time``; the category row (Rotation/Position/...) is the row right above it;
the rows above that are Type, Name, ID (and the optional Parent of skeleton
exports), found by their label when they have one and by their order when the label
cell is empty (Motive 1.21 and 1.22 write ``,,Rigid Body,...``). Occluded samples are
blank cells (a literal NaN counts as blank); a body with any blank cell in a frame
is occluded there. Every data row must have a cell for every column: a short row
(a file cut in the middle of a line) is an error naming that row, not an occlusion.

Motive's world is Y-up; ours is Z-up. Positions and orientations are converted with
C = Rx(+90°): p_Z = C·p_M = (x, −z, y) and R_Z = C·R_M, so each body keeps its own
axes (a body at Motive's identity orientation has orientation C in our world).
Lengths are converted to metres; quaternions come out as (w, x, y, z).

Rotations exported as Euler angles (Rotation Type XYZ, XZY, YXZ, YZX, ZXY or ZYX: three
rotation columns X, Y, Z in degrees) are read as intrinsic rotations in that order,
R = R_a(α)·R_b(β)·R_c(γ) for order "abc" — the reading under which the markers of an
Euler-exported body in a real Motive 1.22 export stay fixed in the body (mean
0.008 mm, against ≥ 0.05 mm for every other order; an extrinsic reading is an
intrinsic one in the reversed order). A body whose Euler order the header does not
give is skipped with a warning that names it (pass ``rotation_type=``); its markers
still load.

Occlusions are filled up to ``max_gap``: the longest time between two valid samples
that is filled (k missing frames at rate r are a gap of (k + 1) / r seconds).

The legacy OptiTrack format 1.1 (``comment``/``info``/``frame`` rows) is not read;
re-export such takes from Motive.
"""

from __future__ import annotations

import csv
import io as _io
import math
import warnings
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drake_collab.exceptions import DataFormatError, InvalidInputError, shown
from drake_collab.io._common import (
    C_ZM,
    CUT_ROW_CONTEXT,
    LEGACY_OPTITRACK_ROWS,
    LENGTH_UNITS,
    R_ZM,
    OnLongGap,
    PathLike,
    check_different_bodies,
    check_flag,
    check_last_row,
    check_max_gap,
    check_not_a_bad_link,
    check_rate,
    checked_demo,
    default_on_long_gap,
    demo_checks_units,
    filled_track,
    filled_tracks,
    name_list,
    parse_float,
    unit_quaternions,
    wanted_names,
    write_text,
)
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import TIME_TOL, Trajectory
from drake_collab.workspace.plausibility import (
    check_recording_scale,
    estimated_statures,
)

__all__ = [
    "EULER_ORDERS",
    "MotiveTake",
    "load_demo_motive",
    "load_motive_csv",
    "load_motive_markers",
    "read_motive_csv",
    "save_motive_csv",
]

MOTIVE_LENGTH_UNITS = {"meters": 1.0, "centimeters": 1e-2, "millimeters": 1e-3}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
MARKER_KINDS = ("Marker", "Rigid Body Marker", "Bone Marker")
_SIX_DOF_TYPES = ("Rigid Body", "Bone")
_HEADER_LABELS = ("Type", "Name", "ID", "Parent")
_ERROR_CATEGORIES = ("Mean Marker Error", "Error Per Marker")
# A header this long without a "Frame,Time" row is not a Motive export.
_MAX_HEADER_ROWS = 64
# The header rate and the Time column must agree this closely.
_RATE_TOLERANCE = 0.05


@dataclass(frozen=True, eq=False)
class MotiveTake:
    """One Motive export, converted to Z-up metres, with occlusions kept as NaN.

    Attributes:
        path: the file read.
        header: the first line's key/value pairs (``"Export Frame Rate"`` → ``"120.000000"``).
        frame_rate: export frame rate [Hz].
        frames: (N,) Motive frame numbers.
        times: (N,) ``Time (Seconds)`` column [s].
        rigid_bodies: name → (N, 7) array (x, y, z [m], qw, qx, qy, qz); NaN rows are occluded.
        bones: skeleton bones (e.g. ``"763:RHand"``), same layout as rigid_bodies.
        rigid_body_markers: name → (N, 3) [m] expected marker positions of rigid bodies.
        bone_markers: name → (N, 3) [m] expected marker positions of skeleton bones.
        markers: name → (N, 3) [m] labeled and unlabeled marker positions.
        mean_marker_error: rigid-body name → (N,) [m], when exported (Motive 1.21 calls
            it "Error Per Marker").
        marker_quality: rigid-body (or bone) marker name → (N,) in [0, 1], when exported.
        skipped: rigid body or bone name → why it could not be read (e.g. Euler angles
            without an order).
        lines: (N,) 1-based file line of each frame (for error messages).
    """

    path: Path
    header: dict[str, str]
    frame_rate: float
    frames: np.ndarray
    times: np.ndarray
    rigid_bodies: dict[str, np.ndarray] = field(default_factory=dict)
    bones: dict[str, np.ndarray] = field(default_factory=dict)
    rigid_body_markers: dict[str, np.ndarray] = field(default_factory=dict)
    bone_markers: dict[str, np.ndarray] = field(default_factory=dict)
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    mean_marker_error: dict[str, np.ndarray] = field(default_factory=dict)
    marker_quality: dict[str, np.ndarray] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    lines: np.ndarray | None = None

    @property
    def six_dof(self) -> dict[str, np.ndarray]:
        """Rigid bodies and skeleton bones together, name → (N, 7)."""
        return {**self.rigid_bodies, **self.bones}

    def rigid_body(self, name: str, *, max_gap: float = 0.1) -> Trajectory:
        """The pose trajectory of rigid body or bone ``name``, occlusions of up to max_gap filled.

        ``max_gap`` [s] is the longest time between two valid samples that is filled.
        """
        six_dof = self.six_dof
        if name not in six_dof:
            raise self.unknown([name], "rigid body or bone")
        kind = "rigid body" if name in self.rigid_bodies else "bone"
        values = six_dof[name]
        return filled_track(
            self.times,
            values[:, :3],
            values[:, 3:],
            rate_hz=self.frame_rate,
            max_gap=check_max_gap(max_gap),
            label=f"{kind} {name!r}",
            path=self.path,
        )

    def marker(self, name: str, *, kind: str = "Marker", max_gap: float = 0.1) -> Trajectory:
        """The position-only trajectory of a marker (``kind`` one of :data:`MARKER_KINDS`)."""
        table = self.marker_table(kind)
        if name not in table:
            raise InvalidInputError(
                f"{self.path}: no {kind} named {name!r}; the file has {kind}s: {name_list(table)}"
            )
        return filled_track(
            self.times,
            table[name],
            None,
            rate_hz=self.frame_rate,
            max_gap=check_max_gap(max_gap),
            label=f"{kind.lower()} {name!r}",
            path=self.path,
        )

    def marker_table(self, kind: str) -> dict[str, np.ndarray]:
        """The (N, 3) positions of every marker of one kind, by name."""
        tables = {
            "Marker": self.markers,
            "Rigid Body Marker": self.rigid_body_markers,
            "Bone Marker": self.bone_markers,
        }
        if kind not in tables:
            raise InvalidInputError(
                f"kind must be one of {', '.join(repr(k) for k in MARKER_KINDS)}, got {kind!r}"
            )
        return tables[kind]

    def unknown(self, names: list[str], what: str) -> InvalidInputError:
        """The error for names the file does not have: it lists everything that is there."""
        parts = [
            f"rigid bodies: {name_list(self.rigid_bodies)}",
            f"skeleton bones: {name_list(self.bones)}",
            f"markers: {name_list(self.markers)}",
        ]
        if self.skipped:
            parts.append(f"skipped (unreadable): {name_list(self.skipped)}")
        return InvalidInputError(
            f"{self.path}: no {what} named {', '.join(repr(n) for n in names)}; the file has "
            + "; ".join(parts)
        )


# -- reading ----------------------------------------------------------------------------------


def _legacy_error(path: Path) -> DataFormatError:
    version = "1.1"
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            for _, line in zip(range(200), f, strict=False):
                cells = [c.strip().strip('"') for c in line.split(",")]
                if len(cells) >= 3 and cells[0] == "info" and cells[1] == "version":
                    version = cells[2][:20]
                    break
    except OSError:  # pragma: no cover - the file was just opened
        pass
    return DataFormatError(
        f"this is the legacy OptiTrack CSV export format {version} (rows 'comment', 'info', "
        "'rigidbody', 'frame'), which is not supported; export the take again from Motive "
        "as CSV (Format Version 1.2x)",
        path=path,
        row=1,
    )


def _header_pairs(cells: list[str], path: Path) -> dict[str, str]:
    first = cells[0].strip('"').lower() if cells else ""
    if first in LEGACY_OPTITRACK_ROWS:
        raise _legacy_error(path)
    if first != "format version":
        raise DataFormatError(
            "not a Motive CSV export: the first line must start with 'Format Version' "
            "(export with 'Header information' enabled)",
            path=path,
            row=1,
        )
    return {
        cells[i]: (cells[i + 1] if i + 1 < len(cells) else "")
        for i in range(0, len(cells), 2)
        if cells[i]
    }


def _length_scale(header: Mapping[str, str], length_units: str | None, path: Path) -> float:
    units = length_units if length_units is not None else header.get("Length Units")
    if units is None:
        raise DataFormatError(
            "the header has no 'Length Units'; pass length_units='Meters' (or "
            "'Centimeters', 'Millimeters') to say what the file holds",
            path=path,
            row=1,
        )
    scale = MOTIVE_LENGTH_UNITS.get(str(units).strip().lower())
    if scale is None:
        scale = LENGTH_UNITS.get(str(units).strip().lower())
    if scale is None:
        raise DataFormatError(
            f"unknown Length Units {units!r}; expected one of Meters, Centimeters, Millimeters",
            path=path,
            row=1,
        )
    return scale


def _frame_rate(
    header: Mapping[str, str], frames: np.ndarray, times: np.ndarray, path: Path
) -> float:
    rate, source = None, ""
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        if header.get(key):
            rate = check_rate(header[key], what=f"'{key}'", path=path, row=1)
            source = f"'{key}' {rate:g} Hz"
            break
    if len(times) < 2:
        if rate is None:
            raise DataFormatError("no frame rate in the header and fewer than 2 frames", path=path)
        return rate
    # Over the whole take: some exports round the times to 1 ms, so single steps vary.
    count = float(frames[-1] - frames[0]) if frames[-1] > frames[0] else float(len(times) - 1)
    step = float(times[-1] - times[0]) / count
    if rate is None:
        return check_rate(1.0 / step, what="the Time column's rate", path=path)
    if abs(step * rate - 1.0) > _RATE_TOLERANCE:
        raise DataFormatError(
            f"the header's {source} does not match the Time column, which advances by "
            f"{step:.6g} s per frame ({1.0 / step:.6g} Hz)",
            path=path,
        )
    return rate


def read_motive_csv(
    path: PathLike,
    *,
    length_units: str | None = None,
    y_up: bool = True,
    rotation_type: str | None = None,
) -> MotiveTake:
    """Read every column of a Motive CSV export into a :class:`MotiveTake`.

    Args:
        path: the exported ``.csv`` file.
        length_units: overrides the header's ``Length Units`` (Meters, Centimeters,
            Millimeters); needed only for exports without one.
        y_up: the file uses Motive's default Y-up axes (convert with C = Rx(+90°));
            pass False for exports already in a Z-up axis convention.
        rotation_type: overrides the header's ``Rotation Type`` ("Quaternion" or an
            Euler order such as "XYZ"); needed only to read Euler angles from an export
            whose header does not say the order.

    Rigid bodies and bones that cannot be read (see ``MotiveTake.skipped``) are left
    out with one warning that names them.
    """
    return _read(
        path, length_units=length_units, y_up=y_up, rotation_type=rotation_type, warn_skipped=True
    )


def _read(
    path: PathLike,
    *,
    length_units: str | None,
    y_up: bool,
    rotation_type: str | None,
    warn_skipped: bool,
) -> MotiveTake:
    path = Path(path)
    y_up = bool(check_flag(y_up, "y_up"))
    if rotation_type is not None and (
        not isinstance(rotation_type, str)
        or (rotation_type != "Quaternion" and rotation_type.upper() not in EULER_ORDERS)
    ):
        raise InvalidInputError(
            f"rotation_type must be 'Quaternion' or one of {', '.join(EULER_ORDERS)}, got "
            f"{rotation_type!r}"
        )
    check_not_a_bad_link(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = _header_rows(reader, path)
            header = _header_pairs(rows[0][1], path)
            take = _parse_take(
                path, reader, rows, header, length_units=length_units, y_up=y_up,
                rotation_type=rotation_type,
            )  # fmt: skip
    except IsADirectoryError:
        raise DataFormatError("is a folder, not a Motive CSV export", path=path) from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise DataFormatError(f"not a readable CSV text file ({e})", path=path) from None
    for arr in (take.frames, take.times, take.lines):
        if arr is not None:
            arr.setflags(write=False)
    _check_units(take, length_units)
    if take.skipped and warn_skipped:
        reasons = "; ".join(f"{name!r}: {why}" for name, why in take.skipped.items())
        warnings.warn(
            f"{path}: skipped {len(take.skipped)} bodies: {reasons}", UserWarning, stacklevel=2
        )
    return take


def _check_units(take: MotiveTake, length_units: str | None) -> None:
    """Warn when the whole take, in metres, is kilometres or millimetres across (wrong unit)."""
    tables = [v[:, :3] for v in take.six_dof.values()]
    for kind in MARKER_KINDS:
        tables += list(take.marker_table(kind).values())
    if not tables:
        return
    units = length_units if length_units is not None else take.header.get("Length Units", "?")
    check_recording_scale(
        np.vstack(tables),
        units=units,
        what=str(take.path),
        hint="pass length_units='Millimeters' (or 'Meters', 'Centimeters') if the file's "
        "Length Units label is wrong",
    )


def _is_column_row(cells: list[str]) -> bool:
    return len(cells) >= 2 and cells[0].lower() == "frame" and cells[1].lower().startswith("time")


def _header_rows(reader: Iterable[list[str]], path: Path) -> list[tuple[int, list[str]]]:
    """The non-blank rows up to and including the ``Frame,Time`` column row."""
    rows: list[tuple[int, list[str]]] = []
    for cells in reader:
        stripped = [c.strip() for c in cells]
        if not any(stripped):
            continue
        rows.append((reader.line_num, stripped))  # type: ignore[attr-defined]
        if len(rows) == 1:
            _header_pairs(stripped, path)  # fail early on files that are not Motive exports
        if _is_column_row(stripped):
            return rows
        if len(rows) > _MAX_HEADER_ROWS:
            break
    if not rows:
        raise DataFormatError("empty file; expected a Motive CSV export", path=path)
    raise DataFormatError(
        "no column row starting with 'Frame,Time (Seconds)' in the header", path=path
    )


def _label(cells: list[str]) -> str:
    return next((c for c in cells[:2] if c), "")


def _header_table(
    rows: list[tuple[int, list[str]]], path: Path
) -> tuple[dict[str, list[str]], list[str], list[str], int]:
    """(labelled rows Type/Name/ID/Parent, category row, column row, column-row line)."""
    col_line, col_cells = rows[-1]
    middle = rows[1:-1]
    labelled: dict[str, list[str]] = {}
    unlabelled: list[list[str]] = []
    category: list[str] | None = None
    if middle:
        line, cells = middle[-1]
        if not cells[0] and (len(cells) < 2 or not cells[1]):
            category = cells
            middle = middle[:-1]
    for line, cells in middle:
        label = _label(cells)
        if label in _HEADER_LABELS and cells[0] in ("", label):
            if label in labelled:
                raise DataFormatError(f"a second {label!r} header row", path=path, row=line)
            labelled[label] = cells
        elif not cells[0] and len(cells) > 1 and not cells[1]:
            unlabelled.append(cells)
        else:
            raise DataFormatError(
                f"unexpected header row starting {','.join(cells[:3])[:80]!r}; expected the "
                "Type, Name, ID (and optional Parent) rows and the category row",
                path=path,
                row=line,
            )
    # Motive 1.21/1.22 leave the label cells empty: the rows come in the usual order.
    free = [label for label in _HEADER_LABELS if label not in labelled]
    if len(unlabelled) > len(free):
        raise DataFormatError(
            f"{len(unlabelled) + len(labelled)} header rows above line {col_line}; expected "
            "at most Type, Name, ID and Parent",
            path=path,
        )
    for label, cells in zip(free, unlabelled, strict=False):
        labelled[label] = cells
    data_columns = [c for c in col_cells[2:] if c]
    if not data_columns and not any(any(c[2:]) for c in labelled.values()):
        raise DataFormatError(
            "the export has no data columns (only Frame and Time): export again with "
            "Markers, Rigid Bodies or Bones enabled",
            path=path,
        )
    for label in ("Type", "Name"):
        if label not in labelled:
            raise DataFormatError(f"no {label!r} header row above line {col_line}", path=path)
    if category is None:
        raise DataFormatError(
            f"no category row (Rotation/Position/...) right above line {col_line}", path=path
        )
    return labelled, category, col_cells, col_line


def _data_row(
    cells: list[str], width: int, line: int, column_names: list[str], path: Path
) -> list[float]:
    """Floats of one data row; blank (or NaN) cells are occlusions and become NaN."""
    if len(cells) > width:
        if any(c.strip() for c in cells[width:]):
            raise DataFormatError(
                f"{len(cells)} cells, but the header has only {width} columns",
                path=path,
                row=line,
            )
        cells = cells[:width]
    elif len(cells) < width:
        raise DataFormatError(
            f"only {len(cells)} of the header's {width} cells: the row is incomplete "
            "(was the file cut off?)",
            path=path,
            row=line,
        )
    try:
        return [float(c) if c.strip() else math.nan for c in cells]
    except ValueError:
        for j, c in enumerate(cells):  # slow path, only to name the bad cell
            if c.strip():
                parse_float(c, path=path, line=line, column=column_names[j])
        raise AssertionError("unreachable: a bad cell must have been reported") from None


def _parse_take(  # noqa: C901 (one flat check per Motive header row)
    path: Path,
    reader: Iterable[list[str]],
    rows: list[tuple[int, list[str]]],
    header: dict[str, str],
    *,
    length_units: str | None,
    y_up: bool,
    rotation_type: str | None,
) -> MotiveTake:
    scale = _length_scale(header, length_units, path)
    space = header.get("Coordinate Space", "Global")
    if space.strip().lower() != "global":
        raise DataFormatError(
            f"Coordinate Space {space!r} is not supported; export in Global coordinates",
            path=path,
            row=1,
        )
    labelled, category, col_cells, col_line = _header_table(rows, path)
    header_rows = [labelled["Type"], labelled["Name"], category, col_cells]
    width = 2
    for cells in header_rows:
        filled = [j for j, c in enumerate(cells) if c]
        if filled:
            width = max(width, filled[-1] + 1)

    def padded(cells: list[str]) -> list[str]:
        return (list(cells) + [""] * width)[:width]

    types, names, cats, axes = (padded(c) for c in header_rows)

    # Group the columns of each (type, name) by (category, axis).
    groups: dict[tuple[str, str], dict[tuple[str, str], int]] = {}
    column_names = ["Frame", "Time (Seconds)"]
    for j in range(2, width):
        kind, name, cat, axis = types[j], names[j], cats[j], axes[j]
        column_names.append(" ".join(x for x in (kind, repr(name) if name else "", cat, axis) if x))
        if not kind and not name and not cat and not axis:
            continue
        if not kind or not name:
            raise DataFormatError(
                f"column {j + 1} has no Type or Name in the header", path=path, row=col_line
            )
        cols = groups.setdefault((kind, name), {})
        if (cat, axis) in cols:
            raise DataFormatError(f"duplicate column {column_names[-1]!r}", path=path, row=col_line)
        cols[(cat, axis)] = j

    # Stream the data: a long take has millions of cells. Each row is parsed when
    # the next one arrives: the last one may be cut off (see check_last_row).
    data_rows, lines = [], []
    recent: deque[list[str]] = deque(maxlen=CUT_ROW_CONTEXT)
    pending: tuple[int, list[str]] | None = None
    for cells in reader:
        if any(c.strip() for c in cells):
            if pending is not None:
                data_rows.append(_data_row(pending[1], width, pending[0], column_names, path))
                lines.append(pending[0])
                recent.append(pending[1])
            pending = (reader.line_num, cells)  # type: ignore[attr-defined]
    if pending is not None:
        check_last_row(path, pending, recent, width)
        data_rows.append(_data_row(pending[1], width, pending[0], column_names, path))
        lines.append(pending[0])
    if not data_rows:
        raise DataFormatError("no data rows after the header", path=path)
    values = np.array(data_rows, dtype=float)
    del data_rows
    infinite = np.isinf(values)
    if infinite.any():
        r, c = np.argwhere(infinite)[0]
        raise DataFormatError(
            f"column {column_names[c]!r}: expected a finite number", path=path, row=lines[r]
        )
    blank = np.isnan(values)
    for j, label in ((0, "Frame"), (1, "Time (Seconds)")):
        if blank[:, j].any():
            i = int(np.flatnonzero(blank[:, j])[0])
            raise DataFormatError(f"column {label!r}: empty cell", path=path, row=lines[i])
    frames = values[:, 0]
    odd = (frames != np.round(frames)) | (np.abs(frames) > 2.0**53)
    if odd.any():
        i = int(np.flatnonzero(odd)[0])
        raise DataFormatError(
            f"column 'Frame': expected a frame number, got {shown(frames[i])}",
            path=path,
            row=lines[i],
        )
    times = values[:, 1]
    steps = np.diff(times)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DataFormatError(
            f"column 'Time (Seconds)': {shown(times[i])} s does not come after "
            f"{shown(times[i - 1])} s",
            path=path,
            row=lines[i],
        )
    C = C_ZM if y_up else np.eye(3)
    R_C = R_ZM if y_up else Rotation.identity()

    take = MotiveTake(
        path=path,
        header=header,
        frame_rate=_frame_rate(header, frames, times, path),
        frames=frames.astype(np.int64),
        times=times,
        lines=np.asarray(lines),
    )
    order = rotation_type if rotation_type is not None else header.get("Rotation Type")
    for (kind, name), cols in groups.items():
        label = f"{kind} {name!r}"
        if kind in _SIX_DOF_TYPES:
            why = _six_dof(take, kind, name, cols, values, blank, scale, C, R_C, order, lines)
            if why is not None:
                take.skipped[name] = why
            if kind == "Rigid Body":
                for cat in _ERROR_CATEGORIES:
                    if (cat, "") in cols:
                        take.mean_marker_error[name] = values[:, cols[(cat, "")]] * scale
        elif kind in MARKER_KINDS:
            idx = _position_columns(cols)
            if idx is None:
                raise DataFormatError(
                    f"{label}: no Position X, Y and Z columns", path=path, row=col_line
                )
            out = values[:, idx] * scale @ C.T
            out[blank[:, idx].any(axis=1)] = np.nan
            take.marker_table(kind)[name] = out
            if kind != "Marker" and ("Marker Quality", "") in cols:
                take.marker_quality[name] = values[:, cols[("Marker Quality", "")]]
        # Other asset types (force plates, trained markersets, ...) are not used here.
    return take


def _six_dof(
    take: MotiveTake,
    kind: str,
    name: str,
    cols: dict[tuple[str, str], int],
    values: np.ndarray,
    blank: np.ndarray,
    scale: float,
    C: np.ndarray,
    R_C: Rotation,
    order: str | None,
    lines: list[int],
) -> str | None:
    """Store one rigid body or bone in ``take``; return why it was skipped, or None."""
    idx = _position_columns(cols)
    if idx is None:
        return "no Position X, Y and Z columns"
    rot_axes = sorted(a for (c, a) in cols if c == "Rotation")
    if rot_axes == ["W", "X", "Y", "Z"]:
        rot = [cols[("Rotation", a)] for a in ("X", "Y", "Z", "W")]
    elif rot_axes == ["X", "Y", "Z"]:
        if order is None or order.upper() not in EULER_ORDERS:
            said = "does not say" if order is None else f"says {order!r}, not"
            return (
                f"its rotation is 3 Euler angles (X, Y, Z), but the header {said} in which "
                "order; pass rotation_type='XYZ' (or the order it was exported with) to read it"
            )
        rot = [cols[("Rotation", a)] for a in order.upper()]
    else:
        return (
            f"its rotation columns {rot_axes} are neither a quaternion (X, Y, Z, W) nor Euler "
            "angles (X, Y, Z)"
        )
    n = len(take.times)
    occluded = blank[:, idx + rot].any(axis=1)
    ok = ~occluded
    out = np.full((n, 7), np.nan)
    rows = np.flatnonzero(ok)
    out[ok, :3] = values[np.ix_(rows, np.array(idx))] * scale @ C.T
    raw = values[np.ix_(rows, np.array(rot))]
    valid_lines = [lines[i] for i in np.flatnonzero(ok)]
    label = f"{kind} {name!r} rotation"
    if len(rot) == 4:
        q_xyzw = unit_quaternions(raw, path=take.path, lines=valid_lines, columns=label)
        R_M = Rotation.from_quat(q_xyzw)  # scipy's default is scalar-last, as Motive writes
    else:
        assert order is not None
        R_M = Rotation.from_euler(order.upper(), raw, degrees=True)
    if ok.any():
        out[ok, 3:] = (R_C * R_M).as_quat(scalar_first=True)
    (take.rigid_bodies if kind == "Rigid Body" else take.bones)[name] = out
    return None


def _position_columns(cols: Mapping[tuple[str, str], int]) -> list[int] | None:
    if any(("Position", a) not in cols for a in ("X", "Y", "Z")):
        return None
    return [cols[("Position", a)] for a in ("X", "Y", "Z")]


def _six_dof_take(take: MotiveTake) -> dict[str, np.ndarray]:
    six_dof = take.six_dof
    if not six_dof:
        if take.skipped:
            raise DataFormatError(
                f"no rigid body or skeleton bone could be read (skipped: "
                f"{name_list(take.skipped)}; see the warning for why)",
                path=take.path,
            )
        markers = {kind: take.marker_table(kind) for kind in MARKER_KINDS}
        count = sum(len(t) for t in markers.values())
        raise DataFormatError(
            f"the export holds no rigid bodies or skeleton bones, only {count} markers "
            f"({name_list(take.markers, limit=10)}); load them with load_motive_markers()",
            path=take.path,
        )
    return six_dof


def load_motive_csv(
    path: PathLike,
    *,
    rigid_bodies: Iterable[str] | str | None = None,
    max_gap: float = 0.1,
    length_units: str | None = None,
    y_up: bool = True,
    rotation_type: str | None = None,
) -> dict[str, Trajectory]:
    """Load rigid-body and skeleton-bone pose trajectories from a Motive export (Z-up, metres).

    Args:
        path: the exported ``.csv`` file.
        rigid_bodies: names to load, rigid bodies or skeleton bones such as
            ``"763:RHand"`` (default: all of them).
        max_gap: longest occlusion to fill [s], measured as the time between the valid
            samples on either side; longer ones raise GapTooLongError.
        length_units, y_up, rotation_type: see :func:`read_motive_csv`.

    Occluded frames (any blank cell of the body) are dropped and the gaps filled at the
    export frame rate; a body's trajectory starts at its first tracked frame. A file
    with markers only raises DataFormatError pointing to :func:`load_motive_markers`.
    """
    take = read_motive_csv(path, length_units=length_units, y_up=y_up, rotation_type=rotation_type)
    max_gap = check_max_gap(max_gap)
    six_dof = _six_dof_take(take)
    names = wanted_names(rigid_bodies)
    if names is None:
        names = sorted(take.rigid_bodies) + sorted(take.bones)
    unknown = [n for n in names if n not in six_dof]
    if unknown:
        raise take.unknown(unknown, "rigid body or bone")
    return {name: take.rigid_body(name, max_gap=max_gap) for name in names}


def load_motive_markers(
    path: PathLike,
    *,
    markers: Iterable[str] | str | None = None,
    kind: str = "Marker",
    max_gap: float = 0.1,
    on_long_gap: OnLongGap | None = None,
    length_units: str | None = None,
    y_up: bool = True,
) -> dict[str, Trajectory]:
    """Load position-only marker trajectories from a Motive CSV export (Z-up, metres).

    Args:
        markers: names to load (default: every marker of that kind that is ever tracked).
        kind: "Marker" (reconstructed markers, labeled or not), "Rigid Body Marker" or
            "Bone Marker" (where a rigid body or a skeleton expects its markers).
        max_gap: longest occlusion to fill [s], measured as the time between the valid
            samples on either side.
        on_long_gap: what a longer occlusion does: "raise" (GapTooLongError) or "drop"
            (the marker is left out; one warning lists all dropped markers). Default:
            "drop" when loading every marker, "raise" for markers named in ``markers``.
    """
    # The markers do not depend on how (or whether) the bodies' rotations can be read.
    take = _read(path, length_units=length_units, y_up=y_up, rotation_type=None, warn_skipped=False)
    table = take.marker_table(kind)
    max_gap = check_max_gap(max_gap)
    names = wanted_names(markers)
    policy = default_on_long_gap(on_long_gap, names)
    if names is None:
        names = [n for n in sorted(table) if not np.all(np.isnan(table[n]))]
    else:
        unknown = [n for n in names if n not in table]
        if unknown:
            raise InvalidInputError(
                f"{take.path}: no {kind} named {', '.join(repr(n) for n in unknown)}; the "
                f"file has {kind}s: {name_list(table)}"
            )
    tracks = {name: (table[name], None) for name in names}
    return filled_tracks(
        tracks,
        take.times,
        rate_hz=take.frame_rate,
        max_gap=max_gap,
        on_long_gap=policy,
        kind=kind.lower(),
        path=take.path,
    )


def _part(take: MotiveTake, name: str, max_gap: float) -> Trajectory:
    """A rigid body or bone (pose), else a labeled marker (position only)."""
    if name in take.six_dof:
        return take.rigid_body(name, max_gap=max_gap)
    if name in take.markers:
        return take.marker(name, max_gap=max_gap)
    if name in take.skipped:
        raise DataFormatError(
            f"body {name!r} could not be read: {take.skipped[name]}", path=take.path
        )
    raise take.unknown([name], "rigid body, bone or marker")


def load_demo_motive(
    path: PathLike,
    *,
    human: str,
    robot: str,
    max_gap: float = 0.1,
    name: str | None = None,
    length_units: str | None = None,
    y_up: bool = True,
    rotation_type: str | None = None,
    check_plausible: bool = True,
    despike: bool = False,
) -> CollaborativeDemo:
    """Load a collaborative demonstration from two bodies of one Motive export.

    Args:
        human: the partner who stays human: a rigid body, a skeleton bone
            (``"763:RHand"``) or a labeled marker (then position-only).
        robot: the partner the robot replaces (same kinds of name); must differ from
            ``human``.
        max_gap: longest occlusion to fill [s] (time between valid samples).
        name: the demo's name (default: the take name).
        length_units, y_up, rotation_type: see :func:`read_motive_csv`.
        check_plausible: refuse hands that do not move like a person's in metres
            (see :func:`drake_collab.workspace.plausibility.check_demo`) — typically a file
            labelled Millimeters that holds metres; pass False if the data are right.
            Speed spikes, copied tracks and skeletons of odd height (from their arm
            bones) are warned about
            (:func:`~drake_collab.workspace.plausibility.check_recording`).
        despike: cut off the wrists' speed spikes at the start and end of the take and
            interpolate across those inside it, with a warning saying what was done
            (:func:`~drake_collab.workspace.plausibility.despiked_demo`).

    The demo spans the frames where both bodies are tracked (after gap filling).
    """
    check_different_bodies(human, robot, what="body")
    check_flag(check_plausible, "check_plausible")
    with demo_checks_units():
        take = read_motive_csv(
            path, length_units=length_units, y_up=y_up, rotation_type=rotation_type
        )
    max_gap = check_max_gap(max_gap)
    missing = [n for n in (human, robot) if n not in take.six_dof and n not in take.markers]
    missing = [n for n in missing if n not in take.skipped]
    if missing:
        raise take.unknown(missing, "rigid body, bone or marker")
    h = _part(take, human, max_gap)
    r = _part(take, robot, max_gap)
    t0, t1 = max(h.times[0], r.times[0]), min(h.times[-1], r.times[-1])
    if t1 < t0:
        raise DataFormatError(
            f"bodies {human!r} and {robot!r} are never tracked at the same time", path=take.path
        )
    h, r = h.trim(t0, t1), r.trim(t0, t1)
    metadata = {
        "source": str(take.path),
        "format": "motive",
        "human_body": human,
        "robot_body": robot,
        "frame_rate": take.frame_rate,
        "motive_header": dict(take.header),
    }
    label = take.header.get("Take Name", "") if name is None else name
    if h.num_frames == r.num_frames and np.max(np.abs(h.times - r.times)) <= TIME_TOL:
        demo = CollaborativeDemo(h, r, name=label, metadata=metadata)
    else:
        demo = CollaborativeDemo.aligned(
            h, r, rate_hz=take.frame_rate, name=label, metadata=metadata
        )
    units = length_units if length_units is not None else take.header.get("Length Units", "?")
    # The skeletons' heights from their arm bones (a skeleton's bones are "<name>:<bone>").
    statures = estimated_statures({name: bone[:, :3] for name, bone in take.bones.items()})
    return checked_demo(
        demo,
        path=take.path,
        units=repr(units),
        check_plausible=check_plausible,
        despike=despike,
        statures=statures,
    )


# -- writing ----------------------------------------------------------------------------------


def _frame_indices(traj: Trajectory, t_ref: float, rate: float, label: str) -> np.ndarray:
    k = (traj.times - t_ref) * rate
    frames = np.round(k).astype(np.int64)
    if np.max(np.abs(k - frames)) > 1e-3:
        raise InvalidInputError(
            f"{label}: times are not on the {rate:g} Hz frame grid; resample it first"
        )
    return frames


def save_motive_csv(
    path: PathLike,
    bodies: Mapping[str, Trajectory],
    *,
    frame_rate: float,
    length_units: str = "Meters",
    take_name: str = "drake_collab",
    markers: Mapping[str, Trajectory] | None = None,
    overwrite: bool = False,
) -> Path:
    """Write rigid bodies (and markers) as a Motive CSV export (Y-up, scalar-last).

    Args:
        bodies: name → pose Trajectory (Z-up, metres, with orientation).
        frame_rate: export frame rate [Hz]; every sample time must lie on its frame grid.
        length_units: "Meters", "Centimeters" or "Millimeters".
        markers: name → position Trajectory, written as unlabeled-style "Marker" columns.
        overwrite: replace an existing file.

    Frames where a body has no sample (its occlusions) are written as blank cells.
    Numbers get 9 decimals, so a round trip is exact to about 1e-9 (in file units).
    """
    try:
        rate = float(frame_rate)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"frame_rate must be a number [Hz], got {shown(frame_rate)}"
        ) from None
    if not (np.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"frame_rate must be positive [Hz], got {shown(frame_rate)}")
    scale = MOTIVE_LENGTH_UNITS.get(str(length_units).lower())
    if scale is None:
        raise InvalidInputError(
            f"unknown length_units {length_units!r}; expected Meters, Centimeters or Millimeters"
        )
    markers = dict(markers or {})
    if not bodies and not markers:
        raise InvalidInputError("nothing to write: pass at least one body or marker")
    for name, traj in bodies.items():
        if not isinstance(traj, Trajectory) or not traj.has_orientation:
            raise InvalidInputError(
                f"rigid body {name!r} needs a Trajectory with orientation; "
                "pass position-only data as markers="
            )
    for name, traj in markers.items():
        if not isinstance(traj, Trajectory):
            raise InvalidInputError(
                f"marker {name!r} must be a Trajectory, got {type(traj).__name__}"
            )
    for name in [*bodies, *markers]:
        if not isinstance(name, str) or not name or any(c in name for c in ',"\r\n'):
            raise InvalidInputError(
                f"body and marker names must be non-empty, without commas, quotes or line "
                f"breaks; got {name!r}"
            )

    everything = [("rigid body", n, t) for n, t in bodies.items()]
    everything += [("marker", n, t) for n, t in markers.items()]
    t_ref = min(t.times[0] for _, _, t in everything)
    index = {(w, n): _frame_indices(t, t_ref, rate, f"{w} {n!r}") for w, n, t in everything}
    num_frames = int(max(f[-1] for f in index.values())) + 1

    columns = []  # (type, name, id, category, axis)
    blocks = []  # (N_frames, k) arrays, NaN where not tracked
    for j, (name, traj) in enumerate(bodies.items(), start=1):
        p_M = traj.positions @ C_ZM / scale  # C^T p, row-wise
        R_M = R_ZM.inv() * traj.rotations()
        block = np.full((num_frames, 7), np.nan)
        block[index[("rigid body", name)]] = np.hstack([R_M.as_quat(), p_M])  # x, y, z, w
        blocks.append(block)
        columns += [("Rigid Body", name, str(j), "Rotation", a) for a in "XYZW"]
        columns += [("Rigid Body", name, str(j), "Position", a) for a in "XYZ"]
    for j, (name, traj) in enumerate(markers.items(), start=len(bodies) + 1):
        block = np.full((num_frames, 3), np.nan)
        block[index[("marker", name)]] = traj.positions @ C_ZM / scale
        blocks.append(block)
        columns += [("Marker", name, str(j), "Position", a) for a in "XYZ"]
    table = np.hstack(blocks)

    buf = _io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([
        "Format Version", "1.23", "Take Name", take_name, "Take Notes", "",
        "Capture Frame Rate", f"{rate:.6f}", "Export Frame Rate", f"{rate:.6f}",
        "Capture Start Time", "2024-01-01 12.00.00.000 PM", "Capture Start Frame", "0",
        "Total Frames in Take", str(num_frames), "Total Exported Frames", str(num_frames),
        "Rotation Type", "Quaternion", "Length Units", length_units,
        "Coordinate Space", "Global",
    ])  # fmt: skip
    writer.writerow([])
    writer.writerow(["", "Type"] + [c[0] for c in columns])
    writer.writerow(["", "Name"] + [c[1] for c in columns])
    writer.writerow(["", "ID"] + [c[2] for c in columns])
    writer.writerow(["", ""] + [c[3] for c in columns])
    writer.writerow(["Frame", "Time (Seconds)"] + [c[4] for c in columns])
    for k in range(num_frames):
        cells = [str(k), f"{t_ref + k / rate:.9f}"]
        cells += ["" if np.isnan(v) else f"{v:.9f}" for v in table[k]]
        writer.writerow(cells)
    return write_text(path, buf.getvalue(), overwrite=overwrite)
