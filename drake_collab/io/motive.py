"""OptiTrack Motive CSV exports (rigid bodies, rigid-body markers and markers).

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

Header rows are found by their label (``Type``, ``Name``, ``ID`` and the optional
``Parent``) rather than by position; the category row is the one right above the
``Frame,Time (Seconds)`` row. Occluded samples are blank cells (a literal NaN
counts as blank); a rigid body with any blank cell in a frame is occluded there.

Motive's world is Y-up; ours is Z-up. Positions and orientations are converted with
C = Rx(+90°): p_Z = C·p_M = (x, −z, y) and R_Z = C·R_M, so each body keeps its own
axes (a body at Motive's identity orientation has orientation C in our world).
Lengths are converted to metres; quaternions come out as (w, x, y, z).
"""

from __future__ import annotations

import csv
import io as _io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drake_collab.demo import CollaborativeDemo
from drake_collab.exceptions import DataFormatError, GapTooLongError, InvalidInputError
from drake_collab.io.tabular import _check_writable, _parse_float
from drake_collab.trajectory import TIME_TOL, Trajectory

__all__ = [
    "MotiveTake",
    "load_demo_motive",
    "load_motive_csv",
    "load_motive_markers",
    "read_motive_csv",
    "save_motive_csv",
]

LENGTH_UNITS = {"meters": 1.0, "centimeters": 1e-2, "millimeters": 1e-3}
# C = Rx(+90°): Motive's Y-up world into our Z-up world.
C_ZM = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
_R_ZM = Rotation.from_matrix(C_ZM)
_SIX_DOF_TYPES = ("Rigid Body", "Bone")
_POSITION_TYPES = ("Rigid Body Marker", "Marker", "Bone Marker")
_HEADER_LABELS = ("Type", "Name", "ID", "Parent")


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
        bones: skeleton bones, same layout as rigid_bodies.
        rigid_body_markers: name → (N, 3) [m] expected marker positions of rigid bodies.
        markers: name → (N, 3) [m] labeled and unlabeled marker positions.
        mean_marker_error: rigid-body name → (N,) [m], when exported.
        marker_quality: rigid-body-marker name → (N,) in [0, 1], when exported.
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
    markers: dict[str, np.ndarray] = field(default_factory=dict)
    mean_marker_error: dict[str, np.ndarray] = field(default_factory=dict)
    marker_quality: dict[str, np.ndarray] = field(default_factory=dict)
    lines: np.ndarray | None = None

    def rigid_body(self, name: str, *, max_gap: float = 0.1) -> Trajectory:
        """The pose trajectory of rigid body ``name``, occlusions of up to max_gap [s] filled."""
        if name not in self.rigid_bodies:
            raise InvalidInputError(
                f"{self.path}: no rigid body {name!r}; available rigid bodies: "
                f"{sorted(self.rigid_bodies)}"
            )
        return self._trajectory("rigid body", name, self.rigid_bodies[name], max_gap)

    def marker(self, name: str, *, kind: str = "Marker", max_gap: float = 0.1) -> Trajectory:
        """The position-only trajectory of a marker (``kind`` "Marker" or "Rigid Body Marker")."""
        table = self._marker_table(kind)
        if name not in table:
            raise InvalidInputError(
                f"{self.path}: no {kind} {name!r}; available: {sorted(table)}"
            )
        return self._trajectory(kind.lower(), name, table[name], max_gap)

    def _marker_table(self, kind: str) -> dict[str, np.ndarray]:
        tables = {"Marker": self.markers, "Rigid Body Marker": self.rigid_body_markers}
        if kind not in tables:
            raise InvalidInputError(
                f"kind must be 'Marker' or 'Rigid Body Marker', got {kind!r}"
            )
        return tables[kind]

    def _trajectory(self, what: str, name: str, values: np.ndarray, max_gap: float) -> Trajectory:
        valid = ~np.any(np.isnan(values), axis=1)
        if not valid.any():
            raise DataFormatError(f"{what} {name!r} is never tracked", path=self.path)
        q = values[valid, 3:7] if values.shape[1] == 7 else None
        traj = Trajectory(self.times[valid], values[valid, :3], q)
        try:
            return traj.fill_gaps(max_gap, rate_hz=self.frame_rate)
        except GapTooLongError as e:
            raise GapTooLongError(f"{what} {name!r}: occlusion {e}", path=self.path) from None


# -- reading ----------------------------------------------------------------------------------


def _header_pairs(cells: list[str], path) -> dict[str, str]:
    if not cells or cells[0] != "Format Version":
        raise DataFormatError(
            "not a Motive CSV export: the first line must start with 'Format Version' "
            "(export with 'Header information' enabled)",
            path=path,
            row=1,
        )
    return {cells[i]: (cells[i + 1] if i + 1 < len(cells) else "")
            for i in range(0, len(cells), 2) if cells[i]}


def _length_scale(header: Mapping[str, str], length_units: str | None, path) -> float:
    units = length_units if length_units is not None else header.get("Length Units")
    if units is None:
        raise DataFormatError(
            "the header has no 'Length Units'; pass length_units='Meters' (or "
            "'Centimeters', 'Millimeters') to say what the file holds",
            path=path,
            row=1,
        )
    scale = LENGTH_UNITS.get(units.strip().lower())
    if scale is None:
        raise DataFormatError(
            f"unknown Length Units {units!r}; expected one of Meters, Centimeters, Millimeters",
            path=path,
            row=1,
        )
    return scale


def _frame_rate(header: Mapping[str, str], times: np.ndarray, path) -> float:
    for key in ("Export Frame Rate", "Capture Frame Rate"):
        if header.get(key):
            try:
                rate = float(header[key])
            except ValueError:
                raise DataFormatError(
                    f"'{key}' must be a number, got {header[key]!r}", path=path, row=1
                ) from None
            if not (np.isfinite(rate) and rate > 0):
                raise DataFormatError(f"'{key}' must be positive, got {rate!r}", path=path, row=1)
            return rate
    if len(times) < 2:
        raise DataFormatError("no frame rate in the header and fewer than 2 frames", path=path)
    # Without a header rate the median step is the best estimate we have.
    return float(1.0 / np.median(np.diff(times)))


def _to_z_up_positions(p_M: np.ndarray) -> np.ndarray:
    return p_M @ C_ZM.T


def read_motive_csv(path, *, length_units: str | None = None, y_up: bool = True) -> MotiveTake:
    """Read every column of a Motive CSV export into a :class:`MotiveTake`.

    Args:
        path: the exported ``.csv`` file.
        length_units: overrides the header's ``Length Units`` (Meters, Centimeters,
            Millimeters); needed only for exports without one.
        y_up: the file uses Motive's default Y-up axes (convert with C = Rx(+90°));
            pass False for exports already in a Z-up axis convention.
    """
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = _header_rows(reader)
            if not rows:
                raise DataFormatError("empty file; expected a Motive CSV export", path=path)
            header = _header_pairs(rows[0][1], path)
            take = _parse_take(path, reader, rows, header, length_units=length_units, y_up=y_up)
    except (UnicodeDecodeError, csv.Error) as e:
        raise DataFormatError(f"not a readable CSV text file ({e})", path=path) from None
    for arr in (take.frames, take.times, take.lines):
        arr.setflags(write=False)
    return take


def _header_rows(reader) -> list[tuple[int, list[str]]]:
    """The non-blank rows up to and including the ``Frame,Time (Seconds)`` row."""
    rows = []
    for cells in reader:
        cells = [c.strip() for c in cells]
        if any(cells):
            rows.append((reader.line_num, cells))
            if cells[0] == "Frame":
                break
    return rows


def _data_row(cells, width: int, line: int, column_names, path) -> list[float]:
    """Floats of one data row; blank (or NaN) cells are occlusions and become NaN."""
    if len(cells) > width:
        if any(c.strip() for c in cells[width:]):
            raise DataFormatError(
                f"{len(cells)} cells, but the header has only {width} columns",
                path=path,
                row=line,
            )
        cells = cells[:width]
    try:
        row = [float(c) if c.strip() else math.nan for c in cells]
    except ValueError:
        for j, c in enumerate(cells):  # slow path, only to name the bad cell
            if c.strip():
                _parse_float(c.strip(), path=path, line=line, column=column_names[j])
        raise AssertionError("unreachable: a bad cell must have been reported") from None
    row.extend([math.nan] * (width - len(row)))
    return row


def _parse_take(path, reader, rows, header, *, length_units, y_up) -> MotiveTake:
    scale = _length_scale(header, length_units, path)
    space = header.get("Coordinate Space", "Global")
    if space.strip().lower() != "global":
        raise DataFormatError(
            f"Coordinate Space {space!r} is not supported; export in Global coordinates",
            path=path,
            row=1,
        )

    col_row = len(rows) - 1 if rows[-1][1][0] == "Frame" else None
    if col_row is None or len(rows[col_row][1]) < 2 or not rows[col_row][1][1].startswith("Time"):
        raise DataFormatError(
            "no column row starting with 'Frame,Time (Seconds)'", path=path
        )
    col_line, col_cells = rows[col_row]
    labelled: dict[str, list[str]] = {}
    category: list[str] | None = None
    for k in range(1, col_row):
        line, cells = rows[k]
        label = next((c for c in cells[:2] if c), "")
        if label in _HEADER_LABELS:
            labelled[label] = cells
        elif k == col_row - 1 and not cells[0] and len(cells) > 1 and not cells[1]:
            category = cells
        else:
            raise DataFormatError(
                f"unexpected header row starting {','.join(cells[:3])!r}; expected the "
                "Type, Name, ID (and optional Parent) rows and the category row",
                path=path,
                row=line,
            )
    for label in ("Type", "Name"):
        if label not in labelled:
            raise DataFormatError(f"no {label!r} header row above line {col_line}", path=path)
    if category is None:
        raise DataFormatError(
            f"no category row (Rotation/Position/...) right above line {col_line}", path=path
        )
    width = max(len(col_cells), *(len(c) for c in labelled.values()), len(category))

    def padded(cells):
        return list(cells) + [""] * (width - len(cells))

    types, names, cats, axes = (
        padded(labelled["Type"]), padded(labelled["Name"]), padded(category), padded(col_cells)
    )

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
            raise DataFormatError(
                f"duplicate column {column_names[-1]!r}", path=path, row=col_line
            )
        cols[(cat, axis)] = j

    # Stream the data: a long take has millions of cells.
    data_rows, lines = [], []
    for cells in reader:
        if any(c.strip() for c in cells):
            data_rows.append(_data_row(cells, width, reader.line_num, column_names, path))
            lines.append(reader.line_num)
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
    times = values[:, 1]
    steps = np.diff(times)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise DataFormatError(
            f"column 'Time (Seconds)': {times[i]!r} s does not come after {times[i - 1]!r} s",
            path=path,
            row=lines[i],
        )
    C = C_ZM if y_up else np.eye(3)
    R_C = _R_ZM if y_up else Rotation.identity()

    take = MotiveTake(
        path=path,
        header=header,
        frame_rate=_frame_rate(header, times, path),
        frames=values[:, 0].astype(np.int64),
        times=times,
        lines=np.asarray(lines),
    )
    for (kind, name), cols in groups.items():
        label = f"{kind} {name!r}"
        if kind in _SIX_DOF_TYPES:
            rot_axes = [a for (c, a) in cols if c == "Rotation"]
            if sorted(rot_axes) != ["W", "X", "Y", "Z"]:
                raise DataFormatError(
                    f"{label}: rotation columns {rot_axes} are not a quaternion X, Y, Z, W "
                    f"(Rotation Type {header.get('Rotation Type', '?')!r}); re-export with "
                    "Rotation Type = Quaternion",
                    path=path,
                    row=col_line,
                )
            idx = _position_columns(cols, label, path, col_line)
            idx += [cols[("Rotation", a)] for a in ("W", "X", "Y", "Z")]
            raw = values[:, idx]
            occluded = blank[:, idx].any(axis=1)
            out = np.full((len(times), 7), np.nan)
            ok = ~occluded
            out[ok, :3] = raw[ok, :3] * scale @ C.T
            q_M = raw[ok, 3:]
            zero = np.linalg.norm(q_M, axis=1) < 1e-12
            if zero.any():
                i = int(np.flatnonzero(ok)[np.flatnonzero(zero)[0]])
                raise DataFormatError(
                    f"{label}: zero quaternion, expected a rotation", path=path, row=lines[i]
                )
            R_M = Rotation.from_quat(q_M[:, [1, 2, 3, 0]])  # scipy's default is scalar-last
            out[ok, 3:] = (R_C * R_M).as_quat(scalar_first=True)
            (take.rigid_bodies if kind == "Rigid Body" else take.bones)[name] = out
            if ("Mean Marker Error", "") in cols and kind == "Rigid Body":
                take.mean_marker_error[name] = values[:, cols[("Mean Marker Error", "")]] * scale
        elif kind in _POSITION_TYPES:
            idx = _position_columns(cols, label, path, col_line)
            out = values[:, idx] * scale @ C.T
            out[blank[:, idx].any(axis=1)] = np.nan
            if kind == "Rigid Body Marker":
                take.rigid_body_markers[name] = out
                if ("Marker Quality", "") in cols:
                    take.marker_quality[name] = values[:, cols[("Marker Quality", "")]]
            elif kind == "Marker":
                take.markers[name] = out
        # Other asset types (e.g. force plates, trained markersets) are not used here.
    return take


def _position_columns(cols, label, path, line) -> list[int]:
    missing = [a for a in ("X", "Y", "Z") if ("Position", a) not in cols]
    if missing:
        raise DataFormatError(
            f"{label}: no Position {', '.join(missing)} column", path=path, row=line
        )
    return [cols[("Position", a)] for a in ("X", "Y", "Z")]


def _select(available: Mapping[str, np.ndarray], wanted, what: str, path) -> list[str]:
    if wanted is None:
        return sorted(available)
    if isinstance(wanted, str):
        wanted = [wanted]
    wanted = list(wanted)
    unknown = [n for n in wanted if n not in available]
    if unknown:
        raise InvalidInputError(
            f"{path}: no {what} named {unknown}; available {what}s: {sorted(available)}"
        )
    return wanted


def load_motive_csv(
    path,
    *,
    rigid_bodies: Iterable[str] | str | None = None,
    max_gap: float = 0.1,
    length_units: str | None = None,
    y_up: bool = True,
) -> dict[str, Trajectory]:
    """Load rigid-body pose trajectories from a Motive CSV export (Z-up, metres).

    Args:
        path: the exported ``.csv`` file.
        rigid_bodies: names to load (default: all rigid bodies).
        max_gap: longest occlusion to fill [s]; longer ones raise GapTooLongError.
        length_units, y_up: see :func:`read_motive_csv`.

    Occluded frames (any blank cell of the body) are dropped and the gaps filled at the
    export frame rate; a body's trajectory starts at its first tracked frame.
    """
    take = read_motive_csv(path, length_units=length_units, y_up=y_up)
    names = _select(take.rigid_bodies, rigid_bodies, "rigid body", take.path)
    return {name: take.rigid_body(name, max_gap=max_gap) for name in names}


def load_motive_markers(
    path,
    *,
    markers: Iterable[str] | str | None = None,
    kind: str = "Marker",
    max_gap: float = 0.1,
    length_units: str | None = None,
    y_up: bool = True,
) -> dict[str, Trajectory]:
    """Load position-only marker trajectories from a Motive CSV export (Z-up, metres).

    Args:
        markers: names to load (default: every marker of that kind that is ever tracked).
        kind: "Marker" (reconstructed markers, labeled or not) or "Rigid Body Marker"
            (where a rigid body expects its markers).
        max_gap: longest occlusion to fill [s].
    """
    take = read_motive_csv(path, length_units=length_units, y_up=y_up)
    table = take._marker_table(kind)
    if markers is None:
        names = [n for n in sorted(table) if not np.all(np.isnan(table[n]))]
    else:
        names = _select(table, markers, kind, take.path)
    return {name: take.marker(name, kind=kind, max_gap=max_gap) for name in names}


def load_demo_motive(
    path,
    *,
    human: str,
    robot: str,
    max_gap: float = 0.1,
    name: str | None = None,
    length_units: str | None = None,
    y_up: bool = True,
) -> CollaborativeDemo:
    """Load a collaborative demonstration from two rigid bodies of one Motive export.

    Args:
        human: rigid body of the partner who stays human.
        robot: rigid body of the partner the robot replaces.
        max_gap: longest occlusion to fill [s].
        name: the demo's name (default: the take name).

    The demo spans the frames where both bodies are tracked (after gap filling).
    """
    take = read_motive_csv(path, length_units=length_units, y_up=y_up)
    _select(take.rigid_bodies, [human, robot], "rigid body", take.path)
    h = take.rigid_body(human, max_gap=max_gap)
    r = take.rigid_body(robot, max_gap=max_gap)
    t0, t1 = max(h.times[0], r.times[0]), min(h.times[-1], r.times[-1])
    if t1 < t0:
        raise DataFormatError(
            f"rigid bodies {human!r} and {robot!r} are never tracked at the same time",
            path=take.path,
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
        return CollaborativeDemo(h, r, name=label, metadata=metadata)
    return CollaborativeDemo.aligned(h, r, rate_hz=take.frame_rate, name=label, metadata=metadata)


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
    path,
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
    rate = float(frame_rate)
    if not (np.isfinite(rate) and rate > 0):
        raise InvalidInputError(f"frame_rate must be positive [Hz], got {frame_rate!r}")
    scale = LENGTH_UNITS.get(str(length_units).lower())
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
    path = _check_writable(path, overwrite)

    everything = [("rigid body", n, t) for n, t in bodies.items()]
    everything += [("marker", n, t) for n, t in markers.items()]
    t_ref = min(t.times[0] for _, _, t in everything)
    index = {(w, n): _frame_indices(t, t_ref, rate, f"{w} {n!r}") for w, n, t in everything}
    num_frames = int(max(f[-1] for f in index.values())) + 1

    columns = []  # (type, name, id, category, axis)
    blocks = []  # (N_frames, k) arrays, NaN where not tracked
    for j, (name, traj) in enumerate(bodies.items(), start=1):
        p_M = traj.positions @ C_ZM / scale  # C^T p, row-wise
        R_M = _R_ZM.inv() * traj.rotations()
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
    with open(path, "w", newline="", encoding="utf-8") as f:
        f.write(buf.getvalue())
    return path
