"""Plain CSV and NPZ files for trajectories, demonstrations and workspace recordings.

Formats (times [s], positions [m], quaternions (w, x, y, z)):

* Trajectory CSV: header exactly ``t,x,y,z,qw,qx,qy,qz`` (or ``t,x,y,z`` for
  position-only data), one sample per line.
* Demo CSV: one file, header ``part,t,x,y,z,qw,qx,qy,qz`` (or without the
  quaternion columns), ``part`` is ``human`` or ``robot``. A position-only part
  leaves its quaternion cells empty. The demo's name and metadata are not stored
  (the name defaults to the file's stem); use NPZ to keep them.
* Trajectory NPZ: keys ``t`` (N,), ``p`` (N, 3) and optionally ``q`` (N, 4).
* Demo NPZ: keys ``human_t``, ``human_p``, [``human_q``], ``robot_t``, ``robot_p``,
  [``robot_q``], ``name`` (string) and ``metadata`` (JSON string).
* Points (workspace recordings): CSV with header ``x,y`` or ``x,y,z``, or NPZ with
  key ``points`` of shape (N, 2) or (N, 3).

CSV numbers are written with 17 significant digits, so every file round-trips exactly.
Writers never replace an existing file unless called with ``overwrite=True``.
"""

from __future__ import annotations

import csv
import io as _io
import json
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_collab.demo import CollaborativeDemo
from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.trajectory import Trajectory

__all__ = [
    "load_demo",
    "load_demo_csv",
    "load_demo_npz",
    "load_points",
    "load_trajectory_csv",
    "load_trajectory_npz",
    "save_demo_csv",
    "save_demo_npz",
    "save_points",
    "save_trajectory_csv",
    "save_trajectory_npz",
]

POSE_HEADER = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
POSITION_HEADER = ("t", "x", "y", "z")
DEMO_PARTS = ("human", "robot")
_FMT = "%.17g"


# -- shared helpers (also used by the Motive and C3D modules) ---------------------------------


def _check_writable(path, overwrite: bool) -> Path:
    """Refuse to replace an existing file unless the caller asked for it."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise InvalidInputError(
            f"{path} already exists; pass overwrite=True to replace it"
        )
    if path.exists() and path.is_dir():
        raise InvalidInputError(f"{path} is a directory, not a file")
    return path


def _read_csv_rows(path) -> list[tuple[int, list[str]]]:
    """Return (1-based line number, stripped cells) for every non-blank CSV line."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = []
            for cells in reader:
                cells = [c.strip() for c in cells]
                if any(cells):
                    rows.append((reader.line_num, cells))
    except FileNotFoundError:
        raise
    except (UnicodeDecodeError, csv.Error) as e:
        raise DataFormatError(f"not a readable CSV text file ({e})", path=path) from None
    return rows


def _parse_float(cell: str, *, path, line: int, column: str) -> float:
    try:
        value = float(cell)
    except ValueError:
        raise DataFormatError(
            f"column {column!r}: expected a number, got {cell!r}", path=path, row=line
        ) from None
    if not np.isfinite(value):
        raise DataFormatError(
            f"column {column!r}: expected a finite number, got {cell!r}", path=path, row=line
        )
    return value


def _numeric_table(
    rows: Sequence[Sequence[str]],
    lines: Sequence[int],
    columns: Sequence[str],
    path,
    *,
    allow_blank: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Convert string cells to floats; return (values, blank mask).

    Every non-blank cell must be a finite number; errors name the file, line and column.
    Blank cells become NaN when ``allow_blank`` and are an error otherwise.
    """
    width = len(columns)
    if not rows:
        return np.zeros((0, width)), np.zeros((0, width), dtype=bool)
    cells = np.asarray(rows, dtype=str)
    blank = cells == ""
    if blank.any() and not allow_blank:
        r, c = np.argwhere(blank)[0]
        raise DataFormatError(
            f"column {columns[c]!r}: empty cell, expected a number", path=path, row=lines[r]
        )
    filled = np.where(blank, "0", cells)
    try:
        values = filled.astype(float)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        # Slow path, only to say exactly which cell is wrong.
        for r, row in enumerate(rows):
            for c, cell in enumerate(row):
                if cell != "":
                    _parse_float(cell, path=path, line=lines[r], column=columns[c])
        raise AssertionError("unreachable: a bad cell must have been reported")  # pragma: no cover
    values[blank] = np.nan
    return values, blank


def _trajectory_from_columns(t, p, q, *, path, lines) -> Trajectory:
    """Validate times and quaternions with line numbers, then build the Trajectory."""
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        i = int(np.flatnonzero(steps <= 0.0)[0]) + 1
        raise DataFormatError(
            f"column 't': times must be strictly increasing, {t[i]!r} s does not come "
            f"after {t[i - 1]!r} s",
            path=path,
            row=lines[i],
        )
    if q is not None:
        bad = np.linalg.norm(q, axis=1) < 1e-12
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DataFormatError(
                "columns 'qw,qx,qy,qz': zero quaternion, expected a rotation",
                path=path,
                row=lines[i],
            )
    try:
        return Trajectory(t, p, q)
    except InvalidInputError as e:  # pragma: no cover - the checks above should catch it
        raise DataFormatError(str(e), path=path) from None


def _write_text(path: Path, text: str) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        f.write(text)


def _table_text(header: Sequence[str], values: np.ndarray, prefix: Sequence[str] = ()) -> str:
    buf = _io.StringIO()
    buf.write(",".join(header) + "\n")
    for i, row in enumerate(values):
        cells = [] if not prefix else [prefix[i]]
        cells += ["" if np.isnan(v) else _FMT % v for v in row]
        buf.write(",".join(cells) + "\n")
    return buf.getvalue()


def _trajectory_values(traj: Trajectory, with_q: bool) -> np.ndarray:
    cols = [traj.times[:, None], traj.positions]
    if with_q:
        q = traj.quaternions if traj.has_orientation else np.full((traj.num_frames, 4), np.nan)
        cols.append(q)
    return np.hstack(cols)


def _load_npz(path) -> dict[str, np.ndarray]:
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except (ValueError, OSError, zipfile.BadZipFile) as e:
        raise DataFormatError(f"not a readable NPZ file without pickles ({e})", path=path) from None


def _require(data: dict, key: str, path) -> np.ndarray:
    if key not in data:
        raise DataFormatError(
            f"missing array {key!r}; the file holds {sorted(data)}", path=path
        )
    return data[key]


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    # Through a file object: np.savez would append ".npz" to a path that lacks it.
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _npz_trajectory(data: dict, prefix: str, path) -> Trajectory:
    t = _require(data, prefix + "t", path)
    p = _require(data, prefix + "p", path)
    q = data.get(prefix + "q")
    try:
        return Trajectory(t, p, q)
    except InvalidInputError as e:
        raise DataFormatError(f"arrays {prefix}t/{prefix}p/{prefix}q: {e}", path=path) from None


# -- trajectories -----------------------------------------------------------------------------


def save_trajectory_csv(path, trajectory: Trajectory, *, overwrite: bool = False) -> Path:
    """Write ``trajectory`` as CSV ``t,x,y,z,qw,qx,qy,qz`` (or ``t,x,y,z``); return the path."""
    path = _check_writable(path, overwrite)
    header = POSE_HEADER if trajectory.has_orientation else POSITION_HEADER
    values = _trajectory_values(trajectory, trajectory.has_orientation)
    _write_text(path, _table_text(header, values))
    return path


def load_trajectory_csv(path) -> Trajectory:
    """Read a CSV written by :func:`save_trajectory_csv` (times [s], metres, (w, x, y, z))."""
    rows = _read_csv_rows(path)
    if not rows:
        raise DataFormatError("empty file; expected header 't,x,y,z[,qw,qx,qy,qz]'", path=path)
    line, header = rows[0]
    if tuple(header) not in (POSE_HEADER, POSITION_HEADER):
        raise DataFormatError(
            f"header {','.join(header)!r}: expected exactly "
            f"{','.join(POSE_HEADER)!r} or {','.join(POSITION_HEADER)!r}",
            path=path,
            row=line,
        )
    body = rows[1:]
    if not body:
        raise DataFormatError("no samples after the header", path=path)
    for line, cells in body:
        if len(cells) != len(header):
            raise DataFormatError(
                f"expected {len(header)} values ({','.join(header)}), got {len(cells)}",
                path=path,
                row=line,
            )
    lines = [line for line, _ in body]
    values, _ = _numeric_table([c for _, c in body], lines, header, path)
    q = values[:, 4:8] if len(header) == 8 else None
    return _trajectory_from_columns(values[:, 0], values[:, 1:4], q, path=path, lines=lines)


def save_trajectory_npz(path, trajectory: Trajectory, *, overwrite: bool = False) -> Path:
    """Write ``trajectory`` as NPZ with keys ``t``, ``p`` and (if present) ``q``."""
    path = _check_writable(path, overwrite)
    arrays = {"t": trajectory.times, "p": trajectory.positions}
    if trajectory.has_orientation:
        arrays["q"] = trajectory.quaternions
    _save_npz(path, arrays)
    return path


def load_trajectory_npz(path) -> Trajectory:
    """Read an NPZ written by :func:`save_trajectory_npz` (no pickles are loaded)."""
    return _npz_trajectory(_load_npz(path), "", path)


# -- demonstrations ---------------------------------------------------------------------------


def save_demo_npz(path, demo: CollaborativeDemo, *, overwrite: bool = False) -> Path:
    """Write ``demo`` as NPZ: both parts, its name and its metadata (as a JSON string)."""
    try:
        meta = json.dumps(dict(demo.metadata), sort_keys=True)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(
            f"demo metadata must be JSON-serialisable to save it: {e}"
        ) from None
    path = _check_writable(path, overwrite)
    arrays = {"name": np.array(demo.name), "metadata": np.array(meta)}
    for part in DEMO_PARTS:
        traj = getattr(demo, part)
        arrays[f"{part}_t"] = traj.times
        arrays[f"{part}_p"] = traj.positions
        if traj.has_orientation:
            arrays[f"{part}_q"] = traj.quaternions
    _save_npz(path, arrays)
    return path


def load_demo_npz(path) -> CollaborativeDemo:
    """Read an NPZ written by :func:`save_demo_npz`."""
    data = _load_npz(path)
    human = _npz_trajectory(data, "human_", path)
    robot = _npz_trajectory(data, "robot_", path)
    name = str(data["name"]) if "name" in data else ""
    metadata = {}
    if "metadata" in data:
        try:
            metadata = json.loads(str(data["metadata"]))
        except json.JSONDecodeError as e:
            raise DataFormatError(f"array 'metadata' is not valid JSON ({e})", path=path) from None
        if not isinstance(metadata, dict):
            raise DataFormatError("array 'metadata' must hold a JSON object", path=path)
    try:
        return CollaborativeDemo(human, robot, name=name, metadata=metadata)
    except InvalidInputError as e:
        raise DataFormatError(str(e), path=path) from None


def save_demo_csv(path, demo: CollaborativeDemo, *, overwrite: bool = False) -> Path:
    """Write ``demo`` as one CSV with a ``part`` column (``human`` rows, then ``robot`` rows)."""
    path = _check_writable(path, overwrite)
    with_q = demo.human.has_orientation or demo.robot.has_orientation
    header = ("part",) + (POSE_HEADER if with_q else POSITION_HEADER)
    values = np.vstack([_trajectory_values(getattr(demo, p), with_q) for p in DEMO_PARTS])
    parts = [p for p in DEMO_PARTS for _ in range(getattr(demo, p).num_frames)]
    _write_text(path, _table_text(header, values, prefix=parts))
    return path


def load_demo_csv(path, *, name: str | None = None) -> CollaborativeDemo:
    """Read a CSV written by :func:`save_demo_csv`; ``name`` defaults to the file's stem."""
    rows = _read_csv_rows(path)
    expected = [("part",) + POSE_HEADER, ("part",) + POSITION_HEADER]
    if not rows or tuple(rows[0][1]) not in expected:
        got = ",".join(rows[0][1]) if rows else ""
        raise DataFormatError(
            f"header {got!r}: expected exactly {','.join(expected[0])!r} or "
            f"{','.join(expected[1])!r}",
            path=path,
            row=rows[0][0] if rows else None,
        )
    header = rows[0][1]
    parts: dict[str, list[tuple[int, list[str]]]] = {p: [] for p in DEMO_PARTS}
    for line, cells in rows[1:]:
        if len(cells) != len(header):
            raise DataFormatError(
                f"expected {len(header)} values ({','.join(header)}), got {len(cells)}",
                path=path,
                row=line,
            )
        if cells[0] not in parts:
            raise DataFormatError(
                f"column 'part': expected 'human' or 'robot', got {cells[0]!r}",
                path=path,
                row=line,
            )
        parts[cells[0]].append((line, cells[1:]))
    trajectories = {}
    for part, body in parts.items():
        if not body:
            raise DataFormatError(f"no rows for part {part!r}", path=path)
        lines = [line for line, _ in body]
        values, blank = _numeric_table(
            [c for _, c in body], lines, header[1:], path, allow_blank=True
        )
        if blank[:, :4].any():
            r, c = np.argwhere(blank[:, :4])[0]
            raise DataFormatError(
                f"column {header[1 + c]!r}: empty cell, expected a number",
                path=path,
                row=lines[r],
            )
        q = None
        if len(header) == 9:
            qblank = blank[:, 4:]
            if qblank.all():
                q = None  # this part is position-only
            elif qblank.any():
                r = int(np.flatnonzero(qblank.any(axis=1))[0])
                raise DataFormatError(
                    f"part {part!r}: quaternion cells must be all filled or all empty",
                    path=path,
                    row=lines[r],
                )
            else:
                q = values[:, 4:]
        trajectories[part] = _trajectory_from_columns(
            values[:, 0], values[:, 1:4], q, path=path, lines=lines
        )
    try:
        return CollaborativeDemo(
            trajectories["human"],
            trajectories["robot"],
            name=Path(path).stem if name is None else name,
        )
    except InvalidInputError as e:
        raise DataFormatError(str(e), path=path) from None


def load_demo(
    path,
    *,
    human: str | None = None,
    robot: str | None = None,
    max_gap: float = 0.1,
    name: str | None = None,
) -> CollaborativeDemo:
    """Load a demonstration, choosing the reader from the file.

    ``.npz`` → :func:`load_demo_npz`; ``.csv`` → a Motive export (detected by its
    ``Format Version`` first line; needs ``human`` and ``robot`` rigid-body names) or
    :func:`load_demo_csv`; ``.c3d`` → the ``human`` and ``robot`` markers, aligned.
    ``max_gap`` [s] is the longest occlusion filled in Motive and C3D files.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        demo = load_demo_npz(path)
        return demo if name is None else CollaborativeDemo(
            demo.human, demo.robot, name=name, metadata=demo.metadata
        )
    if suffix == ".csv":
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            first = f.readline()
        if first.startswith("Format Version"):
            from drake_collab.io.motive import load_demo_motive

            if human is None or robot is None:
                raise InvalidInputError(
                    f"{path} is a Motive export: pass human= and robot= rigid-body names"
                )
            return load_demo_motive(path, human=human, robot=robot, max_gap=max_gap, name=name)
        return load_demo_csv(path, name=name)
    if suffix == ".c3d":
        from drake_collab.io.c3d import load_c3d

        if human is None or robot is None:
            raise InvalidInputError(f"{path} is a C3D file: pass human= and robot= marker names")
        markers = load_c3d(path, markers=[human, robot], max_gap=max_gap)
        return CollaborativeDemo.aligned(
            markers[human],
            markers[robot],
            name=path.stem if name is None else name,
            metadata={"source": os.fspath(path), "human_marker": human, "robot_marker": robot},
        )
    raise DataFormatError(
        f"unknown demonstration file type {path.suffix!r}; expected .npz, .csv or .c3d",
        path=path,
    )


# -- workspace recordings ---------------------------------------------------------------------


def save_points(path, points, *, overwrite: bool = False) -> Path:
    """Write points (N, 2) or (N, 3) [m] as CSV ``x,y[,z]`` or NPZ key ``points`` (by suffix)."""
    arr = np.asarray(points, dtype=float)
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise InvalidInputError(f"points must have shape (N, 2) or (N, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError("points must be finite")
    path = _check_writable(path, overwrite)
    if path.suffix.lower() == ".npz":
        _save_npz(path, {"points": arr})
    else:
        _write_text(path, _table_text(("x", "y", "z")[: arr.shape[1]], arr))
    return path


def load_points(path) -> np.ndarray:
    """Read a workspace recording: CSV ``x,y[,z]`` or NPZ key ``points``; (N, 2|3) [m]."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        arr = _require(_load_npz(path), "points", path)
        if arr.ndim != 2 or arr.shape[1] not in (2, 3) or not np.issubdtype(arr.dtype, np.number):
            raise DataFormatError(
                f"array 'points' must be numeric with shape (N, 2) or (N, 3), got "
                f"{arr.dtype} {arr.shape}",
                path=path,
            )
        arr = arr.astype(float)
        if not np.all(np.isfinite(arr)):
            i = int(np.flatnonzero(~np.all(np.isfinite(arr), axis=1))[0])
            raise DataFormatError(f"array 'points': row {i} is not finite", path=path)
        return arr
    rows = _read_csv_rows(path)
    if not rows or tuple(rows[0][1]) not in (("x", "y"), ("x", "y", "z")):
        got = ",".join(rows[0][1]) if rows else ""
        raise DataFormatError(
            f"header {got!r}: expected exactly 'x,y' or 'x,y,z'",
            path=path,
            row=rows[0][0] if rows else None,
        )
    header = rows[0][1]
    for line, cells in rows[1:]:
        if len(cells) != len(header):
            raise DataFormatError(
                f"expected {len(header)} values ({','.join(header)}), got {len(cells)}",
                path=path,
                row=line,
            )
    values, _ = _numeric_table(
        [c for _, c in rows[1:]], [line for line, _ in rows[1:]], header, path
    )
    return values.reshape(-1, len(header))
