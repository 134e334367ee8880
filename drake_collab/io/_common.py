"""Helpers shared by every reader and writer in :mod:`drake_collab.io` (private).

This module imports no other module of ``drake_collab.io``: the format modules
(``tabular``, ``motive``, ``c3d``) import it, and ``formats`` imports them, so
there is no import cycle, not even inside a function.
"""

from __future__ import annotations

import contextlib
import csv
import io as _io
import os
import stat
import struct
import warnings
import zipfile
import zlib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from drake_collab._files import atomic_write
from drake_collab._paths import not_a_file
from drake_collab.exceptions import (
    DataFormatError,
    GapTooLongError,
    InvalidInputError,
    PlausibilityWarning,
    shown,
)
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import GAP_FACTOR, TIME_TOL, Trajectory
from drake_collab.workspace.plausibility import check_demo, check_recording, despiked_demo

PathLike = str | os.PathLike[str]
OnLongGap = Literal["raise", "drop"]

# Length units by every name the readers accept (Motive spells them out, C3D and CSV abbreviate).
LENGTH_UNITS: dict[str, float] = {
    "m": 1.0,
    "meters": 1.0,
    "metres": 1.0,
    "cm": 1e-2,
    "centimeters": 1e-2,
    "centimetres": 1e-2,
    "mm": 1e-3,
    "millimeters": 1e-3,
    "millimetres": 1e-3,
}
# C = Rx(+90°): a Y-up world (Motive's) into our Z-up world, p_Z = (x, −z, y).
C_ZM = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
R_ZM = Rotation.from_matrix(C_ZM)
# Mocap runs at up to a few kHz; a higher rate in a file is a corrupt number, and filling
# gaps at it would need absurd amounts of memory.
MAX_RATE_HZ = 1e5
# Quaternions with a norm below this (after scaling) are not rotations.
_MIN_QUATERNION_NORM = 1e-12


# -- numbers and tables -----------------------------------------------------------------------


def length_scale(units: str, *, path: PathLike | None = None, what: str = "length unit") -> float:
    """Metres per file unit for ``units`` (m, cm, mm, or Motive's Meters, ...)."""
    scale = LENGTH_UNITS.get(str(units).strip().lower())
    if scale is None:
        message = (
            f"unknown {what} {units!r}; expected one of m, cm, mm (or Meters, Centimeters, "
            "Millimeters)"
        )
        if path is None:
            raise InvalidInputError(message)
        raise DataFormatError(message, path=path)
    return scale


def parse_float(cell: str, *, path: PathLike, line: int, column: str) -> float:
    """One finite number from a CSV cell; errors name the file, line and column."""
    try:
        value = float(cell)
    except ValueError:
        raise DataFormatError(
            f"column {column!r}: expected a number, got {cell[:40]!r}", path=path, row=line
        ) from None
    if not np.isfinite(value):
        raise DataFormatError(
            f"column {column!r}: expected a finite number, got {cell[:40]!r}", path=path, row=line
        )
    return value


def check_not_a_bad_link(path: PathLike) -> None:
    """Refuse a symlink loop or a broken symlink by that name ("no such file" would mislead)."""
    reason = not_a_file(path)
    if reason is not None and "symlink" in reason:
        raise DataFormatError(reason, path=path)


@contextlib.contextmanager
def demo_checks_units() -> Iterator[None]:
    """Within: a reader's own unit warning is silent (the demo loader checks the demo instead).

    :func:`~drake_collab.io.load_demo` and ``load_demo_motive`` refuse a demo whose
    hands do not move like a person's (``check_plausible``), or the caller says the
    data are right; either way the reader's warning about the file would repeat it.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)
        yield


def ends_with_line_break(path: PathLike) -> bool:
    """Whether the file's last byte ends a line (True for an empty file)."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        if f.tell() == 0:
            return True
        f.seek(-1, os.SEEK_END)
        return f.read(1) in (b"\n", b"\r")


def _decimals(number: str) -> int:
    """Digits after the decimal point of a number's text (-1: no point)."""
    mantissa = number.lower().split("e", 1)[0]
    return len(mantissa.split(".", 1)[1]) if "." in mantissa else -1


def _cut_number(cells: Sequence[str], earlier: Iterable[Sequence[str]], width: int) -> str | None:
    """Why a whole last row (no line break after it) looks cut inside its last number, or None.

    Its last cell is no number, or blank where the rows before have numbers, or
    has fewer decimals than every number of its column in those rows (a writer
    gives a column one format: Motive 6 decimals). A row with fewer cells than
    the header is the readers' own error.
    """
    if len(cells) < width:
        return None
    j = width - 1
    before = [row[j].strip() for row in earlier if len(row) > j and row[j].strip()]
    if not before:
        return None
    got = cells[j].strip()
    if not got:
        return "its last cell is empty where the rows above hold numbers"
    try:
        float(got)
    except ValueError:
        return f"its last cell {got[:40]!r} is not a number"
    fewest = min(_decimals(b) for b in before)
    if _decimals(got) < fewest:
        return (
            f"its last number {got!r} has fewer decimals than every number of that column "
            f"above ({fewest})"
        )
    return None


# Rows before the last one compared with it (see check_last_row).
CUT_ROW_CONTEXT = 50


def check_last_row(
    path: PathLike, row: tuple[int, Sequence[str]], earlier: Iterable[Sequence[str]], width: int
) -> None:
    """Refuse ``row``, the file's last, when the end of the file cut it inside a number.

    A file that does not end with a line break may have been cut in the middle of
    its last number (an interrupted export or copy): ``0.123456`` read as
    ``0.12`` would be a silently wrong sample. As a short row is refused (the
    readers' rule), so is such a row, naming it; a last row that looks whole
    (its last number as long as the rows above) is read.
    """
    line, cells = row
    reason = _cut_number(cells, earlier, width)
    if reason is None or ends_with_line_break(path):
        return
    raise DataFormatError(
        f"the file ends without a line break inside this row, which looks cut off ({reason}); "
        "was the file cut off? Delete the row to read the rest",
        path=path,
        row=line,
    )


def read_csv_rows(path: PathLike) -> list[tuple[int, list[str]]]:
    """(1-based line number, stripped cells) for every non-blank line of a CSV text file.

    A last line that the file's end cut inside a number is refused
    (:func:`check_last_row`).
    """
    path = Path(path)
    check_not_a_bad_link(path)
    check_regular_file(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            reader = csv.reader(f)
            rows = []
            for cells in reader:
                stripped = [c.strip() for c in cells]
                if any(stripped):
                    rows.append((reader.line_num, stripped))
    except IsADirectoryError:
        raise DataFormatError("is a folder, not a CSV file", path=path) from None
    except (UnicodeDecodeError, csv.Error) as e:
        raise DataFormatError(f"not a readable CSV text file ({e})", path=path) from None
    if len(rows) > 2:
        width = len(rows[0][1])
        earlier = [cells for _, cells in rows[max(1, len(rows) - 1 - CUT_ROW_CONTEXT) : -1]]
        check_last_row(path, rows[-1], earlier, width)
    return rows


def numeric_table(
    rows: Sequence[Sequence[str]],
    lines: Sequence[int],
    columns: Sequence[str],
    path: PathLike,
    *,
    allow_blank: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Floats of equal-length string rows; returns (values, blank mask).

    Every non-blank cell must be a finite number; errors name the file, line and
    column. Blank cells become NaN when ``allow_blank`` and are an error otherwise.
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
    values: np.ndarray | None
    try:
        values = filled.astype(float)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        # Slow path, only to say exactly which cell is wrong.
        for r, row in enumerate(rows):
            for c, cell in enumerate(row):
                if cell != "":
                    parse_float(cell, path=path, line=lines[r], column=columns[c])
        raise AssertionError("unreachable: a bad cell must have been reported")  # pragma: no cover
    values[blank] = np.nan
    return values, blank


def check_increasing(
    times: np.ndarray, *, path: PathLike, lines: Sequence[int], column: str
) -> None:
    """Raise, naming the row, unless ``times`` [s] are strictly increasing."""
    steps = np.diff(times)
    if np.any(~(steps > 0.0)):
        i = int(np.flatnonzero(~(steps > 0.0))[0]) + 1
        raise DataFormatError(
            f"column {column!r}: times must be strictly increasing, {shown(times[i])} s does not "
            f"come after {shown(times[i - 1])} s",
            path=path,
            row=lines[i],
        )


def unit_quaternions(
    q: np.ndarray,
    *,
    path: PathLike,
    lines: Sequence[int] | None = None,
    columns: str = "quaternion",
) -> np.ndarray:
    """(N, 4) quaternions scaled to unit norm without overflow; zero ones are refused.

    Each row is divided by its largest magnitude before its norm is taken, so rows
    with entries near 1e200 (or 1e-200) normalise correctly instead of overflowing
    to zeros. The component order is kept.
    """
    q = np.asarray(q, dtype=float)
    bad = ~np.all(np.isfinite(q), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataFormatError(
            f"{columns}: not a finite number", path=path, row=None if lines is None else lines[i]
        )
    biggest = np.max(np.abs(q), axis=1) if len(q) else np.zeros(0)
    zero = biggest == 0.0
    scaled = q / np.where(zero, 1.0, biggest)[:, None]
    norms = np.linalg.norm(scaled, axis=1)
    tiny = zero | (biggest * norms < _MIN_QUATERNION_NORM)
    if tiny.any():
        i = int(np.flatnonzero(tiny)[0])
        raise DataFormatError(
            f"{columns}: zero quaternion, expected a rotation",
            path=path,
            row=None if lines is None else lines[i],
        )
    unit = scaled / norms[:, None]
    # Rows that already have unit norm are kept bit for bit, so files round-trip exactly.
    with np.errstate(over="ignore"):
        direct = np.linalg.norm(q, axis=1)
    keep = np.abs(direct - 1.0) <= 1e-14
    unit[keep] = q[keep]
    return unit


def check_flag(value: object, name: str, *, allow_none: bool = False) -> bool | None:
    """``value`` as a bool, refused unless it is True or False (or None when allowed).

    ``y_up="yes"`` (or ``"no"``, which is truthy) would otherwise be taken as True.
    """
    if value is None and allow_none:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    allowed = "True, False or None" if allow_none else "True or False"
    raise InvalidInputError(
        f"{name} must be {allowed}, got {shown(value)} ({type(value).__name__})"
    )


def check_rate(
    rate: float | str, *, what: str, path: PathLike | None, row: int | None = None
) -> float:
    """``rate`` [Hz] as a float, refused unless finite and in (0, MAX_RATE_HZ]."""
    try:
        value = float(rate)
    except (TypeError, ValueError):
        raise DataFormatError(
            f"{what} must be a number [Hz], got {shown(rate)}", path=path, row=row
        ) from None
    if not (np.isfinite(value) and 0.0 < value <= MAX_RATE_HZ):
        raise DataFormatError(
            f"{what} must be a positive rate of at most {MAX_RATE_HZ:g} Hz, got {shown(value)}",
            path=path,
            row=row,
        )
    return value


# -- occlusions -------------------------------------------------------------------------------


def check_gaps(
    times: np.ndarray,
    valid: np.ndarray,
    *,
    rate_hz: float,
    max_gap: float,
    label: str,
    path: PathLike,
) -> None:
    """Raise GapTooLongError for the first occlusion that ``max_gap`` [s] cannot bridge.

    ``max_gap`` is the time between two valid samples: a run of k missing frames at
    rate r is a gap of (k + 1) / r seconds.
    """
    t = times[valid]
    if len(t) < 2:
        return
    steps = np.diff(t)
    long = (steps > GAP_FACTOR / rate_hz) & (steps > max_gap + TIME_TOL)
    if long.any():
        i = int(np.flatnonzero(long)[0])
        missing = int(round(steps[i] * rate_hz)) - 1
        raise GapTooLongError(
            f"{label}: occluded from t={t[i]:.6g} s to t={t[i + 1]:.6g} s ({missing} missing "
            f"frames); the time between its valid samples there is {steps[i]:.6g} s, longer "
            f"than max_gap={max_gap:.6g} s (max_gap is the longest time between two valid "
            "samples that is filled)",
            path=path,
        )


def check_max_gap(max_gap: float) -> float:
    """``max_gap`` [s] as a float, refused unless finite and non-negative."""
    try:
        value = float(max_gap)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"max_gap must be a number of seconds, got {shown(max_gap)}"
        ) from None
    if not (np.isfinite(value) and value >= 0.0):
        raise InvalidInputError(f"max_gap must be finite and >= 0 [s], got {shown(max_gap)}")
    return value


def filled_track(
    times: np.ndarray,
    positions: np.ndarray,
    quaternions: np.ndarray | None,
    *,
    rate_hz: float,
    max_gap: float,
    label: str,
    path: PathLike,
) -> Trajectory:
    """A Trajectory of the valid (non-NaN) rows, its occlusions of up to ``max_gap`` filled.

    The track starts at its first valid sample and ends at its last; filled samples
    lie on the file's frame grid (linear in position, slerp in orientation).
    """
    columns = [positions] if quaternions is None else [positions, quaternions]
    valid = ~np.any(np.isnan(np.hstack(columns)), axis=1)
    if not valid.any():
        raise DataFormatError(f"{label} is never tracked", path=path)
    check_gaps(times, valid, rate_hz=rate_hz, max_gap=max_gap, label=label, path=path)
    q = None
    if quaternions is not None:
        q = unit_quaternions(quaternions[valid], path=path, columns=f"{label} rotation")
    try:
        track = Trajectory(times[valid], positions[valid], q)
        return track.fill_gaps(max_gap, rate_hz=rate_hz)
    except GapTooLongError:  # pragma: no cover - check_gaps has the same rule and runs first
        raise
    except InvalidInputError as e:
        raise DataFormatError(f"{label}: {e}", path=path) from None


def filled_tracks(
    tracks: Mapping[str, tuple[np.ndarray, np.ndarray | None]],
    times: np.ndarray,
    *,
    rate_hz: float,
    max_gap: float,
    on_long_gap: OnLongGap,
    kind: str,
    path: PathLike,
) -> dict[str, Trajectory]:
    """Fill every track (name → (positions, quaternions or None)); drop or raise on long gaps.

    With ``on_long_gap="drop"`` the tracks that cannot be filled are left out with
    one warning that lists all of them.
    """
    if on_long_gap not in ("raise", "drop"):
        raise InvalidInputError(f"on_long_gap must be 'raise' or 'drop', got {on_long_gap!r}")
    out: dict[str, Trajectory] = {}
    dropped: list[str] = []
    for name, (p, q) in tracks.items():
        try:
            out[name] = filled_track(
                times, p, q, rate_hz=rate_hz, max_gap=max_gap, label=f"{kind} {name!r}", path=path
            )
        except GapTooLongError:
            if on_long_gap == "raise":
                raise
            dropped.append(name)
    if dropped:
        warnings.warn(
            f"{path}: left out {len(dropped)} {kind}(s) with occlusions longer than "
            f"max_gap={max_gap:g} s (time between valid samples): {', '.join(dropped)}",
            UserWarning,
            stacklevel=3,
        )
    return out


def default_on_long_gap(on_long_gap: OnLongGap | None, names: object) -> OnLongGap:
    """None means "drop" when loading everything and "raise" for markers named by the caller."""
    if on_long_gap is None:
        return "drop" if names is None else "raise"
    return on_long_gap


# -- selecting by name ------------------------------------------------------------------------


def wanted_names(wanted: Iterable[str] | str | None) -> list[str] | None:
    """The caller's selection as a list (a single name is one name, not its letters)."""
    if wanted is None:
        return None
    if isinstance(wanted, str):
        return [wanted]
    names = list(wanted)
    for name in names:
        if not isinstance(name, str):
            raise InvalidInputError(f"names must be strings, got {name!r}")
    return names


def name_list(names: Iterable[str], *, limit: int = 30) -> str:
    """A readable, bounded list of names for an error message."""
    names = sorted(names)
    if not names:
        return "none"
    shown = ", ".join(repr(n) for n in names[:limit])
    return shown if len(names) <= limit else f"{shown} and {len(names) - limit} more"


def check_different_bodies(human: str, robot: str, *, what: str) -> None:
    """The two parts of a demonstration are two different bodies."""
    if human == robot:
        raise InvalidInputError(
            f"human= and robot= both name the {what} {human!r}: the two parts of a "
            "demonstration must be two different bodies"
        )


# -- plausibility -----------------------------------------------------------------------------


def checked_demo(
    demo: CollaborativeDemo,
    *,
    path: PathLike,
    units: str | None,
    check_plausible: bool,
    despike: bool,
    statures: Mapping[str, tuple[float, str]] | None = None,
    unit_argument: str = "length_units",
) -> CollaborativeDemo:
    """A reader's last step: despike when asked, then the plausibility checks.

    Args:
        units: what the file says its lengths are in (for the hint of the unit check,
            which raises); None skips that check (the project's own files).
        check_plausible: False skips every check ("the data really are like this").
        despike: repair the wrists' speed spikes
            (:func:`~drake_collab.workspace.plausibility.despiked_demo`).
        statures: person → (height [m], how it was measured), for readers that
            measure it (BVH); the other persons' are estimated from their arms.
        unit_argument: the reader's argument that overrides the unit (for the hint).

    The unit check raises DataFormatError naming the file; speed spikes, copied
    tracks and odd heights are PlausibilityWarnings naming it.
    """
    if check_flag(despike, "despike"):
        try:
            demo = despiked_demo(demo, source=os.fspath(path))
        except InvalidInputError as e:
            raise DataFormatError(str(e)) from None
    if not check_plausible:
        return demo
    if units is not None:
        hint = (
            f"the file says its lengths are in {units}: pass {unit_argument}= if that is "
            "wrong, or check_plausible=False if the data really are like this"
        )
        try:
            check_demo(demo, strict=True, hint=hint)
        except InvalidInputError as e:
            raise DataFormatError(str(e), path=path) from None
    check_recording(demo, statures=statures, source=os.fspath(path))
    return demo


# -- files ------------------------------------------------------------------------------------


def check_regular_file(path: PathLike) -> None:
    """Refuse, by name, a path that is not a regular file (a FIFO would block the reader).

    A missing path and a folder are left to the reader (which names them).
    """
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        kind = "a named pipe (FIFO)" if stat.S_ISFIFO(mode) else "a device or socket"
        raise DataFormatError(f"is {kind}, not a regular file; give the file itself", path=path)


def sniff_first_line(path: PathLike) -> str:
    """The first line of a text file (BOM removed; undecodable bytes replaced)."""
    check_regular_file(path)
    try:
        with open(path, encoding="utf-8-sig", errors="replace") as f:
            return f.readline(4096)
    except IsADirectoryError:
        raise DataFormatError("is a folder, not a file", path=path) from None


# Legacy OptiTrack (Arena / Tracking Tools, format 1.1) rows start with these words.
LEGACY_OPTITRACK_ROWS = ("comment", "info", "righthanded", "lefthanded", "rigidbody", "frame")


def looks_like_motive(first_line: str) -> bool:
    """True for a Motive CSV export or the legacy OptiTrack format (refused by the reader)."""
    first = first_line.split(",", 1)[0].strip().strip('"').lower()
    return first == "format version" or first in LEGACY_OPTITRACK_ROWS


def load_npz(path: PathLike) -> dict[str, np.ndarray]:
    """Every array of an NPZ file (no pickles); any damage is a DataFormatError naming the file."""
    path = Path(path)
    check_not_a_bad_link(path)
    if path.is_dir():
        raise DataFormatError("is a folder, not an NPZ file", path=path)
    check_regular_file(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.stat().st_size == 0:
        raise DataFormatError("empty file; expected an NPZ archive", path=path)
    try:
        # The CRCs first: numpy would otherwise trust a damaged array header (and, e.g.,
        # allocate the shape it claims) before the archive notices the damage.
        with zipfile.ZipFile(path) as archive:
            damaged = archive.testzip()
        if damaged is not None:
            raise DataFormatError(f"damaged NPZ archive (member {damaged!r})", path=path)
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except DataFormatError:
        raise
    except (
        ValueError,
        OSError,
        EOFError,
        KeyError,
        IndexError,
        TypeError,
        MemoryError,
        NotImplementedError,
        UnicodeDecodeError,
        SyntaxError,
        struct.error,
        zlib.error,
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
    ) as e:
        raise DataFormatError(
            f"not a readable NPZ file without pickles ({type(e).__name__}: {str(e)[:200]})",
            path=path,
        ) from None


def require(data: Mapping[str, np.ndarray], key: str, path: PathLike) -> np.ndarray:
    """``data[key]``, or a DataFormatError that lists what the file holds."""
    if key not in data:
        raise DataFormatError(f"missing array {key!r}; the file holds {sorted(data)}", path=path)
    return data[key]


def numeric_array(value: np.ndarray, *, name: str, path: PathLike) -> np.ndarray:
    """A real-number array from an NPZ member (strings, booleans, complex numbers refused)."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise DataFormatError(
            f"array {name!r} must hold real numbers, got dtype {arr.dtype}", path=path
        )
    return arr.astype(float)


def save_npz(path: PathLike, arrays: Mapping[str, np.ndarray], *, overwrite: bool = False) -> Path:
    """Write ``arrays`` as an NPZ at exactly ``path`` (atomically; no ``.npz`` appended)."""
    overwrite = bool(check_flag(overwrite, "overwrite"))

    def write(tmp: Path) -> None:
        # Through a file object: np.savez would append ".npz" to a path that lacks it.
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)  # type: ignore[arg-type]  # numpy's stub types **kwds badly

    return atomic_write(path, write, overwrite=overwrite)


def write_text(path: PathLike, text: str, *, overwrite: bool = False) -> Path:
    """Write UTF-8 ``text`` at ``path`` atomically, refusing to replace a file unless told."""
    overwrite = bool(check_flag(overwrite, "overwrite"))

    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            f.write(text)

    return atomic_write(path, write, overwrite=overwrite)


def table_text(
    header: Sequence[str], values: np.ndarray, prefix: Sequence[str] = (), fmt: str = "%.17g"
) -> str:
    """CSV text: a header line, then one line per row (NaN cells left blank)."""
    buf = _io.StringIO()
    buf.write(",".join(header) + "\n")
    for i, row in enumerate(values):
        cells = [] if not prefix else [prefix[i]]
        cells += ["" if np.isnan(v) else fmt % v for v in row]
        buf.write(",".join(cells) + "\n")
    return buf.getvalue()
