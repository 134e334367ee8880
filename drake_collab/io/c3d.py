"""C3D motion-capture files (marker positions), read in Python with numpy.

C3D stores 3-D points only, so every trajectory is position-only. Invalid points
(negative residual word or NaN coordinates, i.e. occlusions) are dropped and the
gaps filled up to ``max_gap`` like Motive occlusions.

The header, the parameter section and the point data are parsed here (Intel, DEC
and MIPS files; integer and floating-point data; analog samples are skipped), and
checked against each other and against the file's size, so a damaged file gives a
:class:`DataFormatError`. (``ezc3d``, which the tests use to write files and as a
reference reader, crashes the interpreter or loops forever on some damaged files.)

Axes: the vertical axis is the one ``POINT:Y_SCREEN`` names ("displayed bottom to
top", C3D specification). Vendors disagree on its sign — Vicon writes ``+Z`` and
Qualisys ``-Z`` for the same Z-up data (a y-down screen) — so only the axis letter
is used: a Z file is kept as is, a Y file is turned with C = Rx(+90°) (Motive's
convention, p_Z = (x, −z, y)), an X file with Ry(−90°). Without
``X_SCREEN``/``Y_SCREEN`` the file is taken as Z-up, with a warning. Pass
``y_up=True`` or ``y_up=False`` to decide yourself.
"""

from __future__ import annotations

import struct
import warnings
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.io._common import (
    C_ZM,
    OnLongGap,
    PathLike,
    check_flag,
    check_max_gap,
    check_not_a_bad_link,
    check_rate,
    check_regular_file,
    default_on_long_gap,
    filled_tracks,
    name_list,
    wanted_names,
)
from drake_collab.motion.trajectory import Trajectory
from drake_collab.workspace.plausibility import check_recording_scale

__all__ = ["C3D_UNITS", "load_c3d"]

C3D_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}
_BLOCK = 512
_KEY = 0x50
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}
# Ry(−90°): an X-up file into Z-up.
_C_ZX = np.array([[0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
_UP_ROTATIONS = {"Z": np.eye(3), "Y": C_ZM, "X": _C_ZX}
# A C3D file bigger than this is not a marker recording we can hold in memory.
_MAX_VALUES = 2_000_000_000 // 4


# -- the header and parameter section, parsed in Python ---------------------------------------


@dataclass
class _C3dLayout:
    processor: str
    points: int
    analog_per_frame: int
    first_frame: int
    last_frame: int
    scale: float
    data_start: int
    rate: float
    parameters: dict[tuple[str, str], Any] = field(default_factory=dict)

    long_frames: int | None = None

    @property
    def frames(self) -> int:
        if self.long_frames is not None:
            return self.long_frames
        return self.last_frame - self.first_frame + 1


def _dec_floats(raw: bytes) -> np.ndarray:
    """DEC (VAX F) floats, as a C3D file from a DEC processor stores them."""
    words = np.frombuffer(raw, dtype="<u2").reshape(-1, 2)[:, ::-1]
    # Swapped 16-bit words read as IEEE are 4 times the value (the VAX exponent bias).
    return np.ascontiguousarray(words).view("<f4").ravel().astype(float) / 4.0


def _dec_to_ieee(raw: bytes) -> float:
    return float(_dec_floats(raw)[0])


class _Reader:
    def __init__(self, data: bytes, path: Path, processor: str) -> None:
        self.data, self.path, self.processor = data, path, processor
        self.endian = ">" if processor == "mips" else "<"

    def fail(self, message: str) -> DataFormatError:
        return DataFormatError(f"not a readable C3D file: {message}", path=self.path)

    def need(self, offset: int, size: int, what: str) -> bytes:
        if offset < 0 or offset + size > len(self.data):
            raise self.fail(
                f"the file ends inside its {what} (byte {offset + size} of {len(self.data)})"
            )
        return self.data[offset : offset + size]

    def int8(self, offset: int, what: str) -> int:
        return struct.unpack("b", self.need(offset, 1, what))[0]

    def uint8(self, offset: int, what: str) -> int:
        return self.need(offset, 1, what)[0]

    def int16(self, offset: int, what: str) -> int:
        return struct.unpack(self.endian + "h", self.need(offset, 2, what))[0]

    def uint16(self, offset: int, what: str) -> int:
        return struct.unpack(self.endian + "H", self.need(offset, 2, what))[0]

    def float32(self, offset: int, what: str) -> float:
        raw = self.need(offset, 4, what)
        if self.processor == "dec":
            return _dec_to_ieee(raw)
        return struct.unpack(self.endian + "f", raw)[0]


def _parameter_value(r: _Reader, kind: int, dims: list[int], offset: int, what: str) -> Any:
    count = int(np.prod(dims)) if dims else 1
    if kind == -1:
        raw = r.need(offset, count, what)
        if not dims:
            return [raw.decode("latin-1").strip()]
        length = dims[0]
        return (
            [raw[i : i + length].decode("latin-1").strip() for i in range(0, count, length)]
            if length
            else []
        )
    size = abs(kind)
    raw = r.need(offset, count * size, what)
    if kind == 1:
        return np.frombuffer(raw, dtype=np.int8).astype(float)
    if kind == 2:
        return np.frombuffer(raw, dtype=r.endian + "i2").astype(float)
    if r.processor == "dec":
        return _dec_floats(raw)
    return np.frombuffer(raw, dtype=r.endian + "f4").astype(float)


def _parse_layout(data: bytes, path: Path) -> _C3dLayout:  # noqa: C901 (one flat check per C3D header field)
    """Parse and cross-check the header and every parameter of a C3D file."""
    if len(data) < 2 * _BLOCK:
        raise DataFormatError(
            f"not a C3D file: {len(data)} bytes, less than a header and a parameter block",
            path=path,
        )
    param_block, key = data[0], data[1]
    if key != _KEY or param_block < 2:
        raise DataFormatError("not a C3D file (no C3D key in its first bytes)", path=path)
    start = (param_block - 1) * _BLOCK
    if start + 4 > len(data):
        raise DataFormatError("not a readable C3D file: no parameter section", path=path)
    n_blocks, processor_code = data[start + 2], data[start + 3]
    processor = _PROCESSORS.get(processor_code)
    if processor is None:
        raise DataFormatError(
            f"not a readable C3D file: unknown processor type {processor_code}", path=path
        )
    r = _Reader(data, path, processor)
    end = start + max(n_blocks, 1) * _BLOCK
    if end > len(data):
        raise r.fail(f"its parameter section ({n_blocks} blocks) runs past the end of the file")

    groups: dict[int, str] = {}
    raw_params: list[tuple[int, str, Any]] = []
    offset = start + 4
    while offset + 2 <= end:
        name_length = abs(r.int8(offset, "parameter section"))
        group_id = r.int8(offset + 1, "parameter section")
        if name_length == 0:
            break
        name = r.need(offset + 2, name_length, "parameter names").decode("latin-1").strip().upper()
        pointer_at = offset + 2 + name_length
        step = r.int16(pointer_at, "parameter section")
        body = pointer_at + 2
        if group_id < 0:
            groups[-group_id] = name
        elif group_id > 0:
            kind = r.int8(body, f"parameter {name}")
            if kind not in (-1, 1, 2, 4):
                raise r.fail(f"parameter {name} has data type {kind}, expected -1, 1, 2 or 4")
            ndims = r.uint8(body + 1, f"parameter {name}")
            if ndims > 7:
                raise r.fail(f"parameter {name} has {ndims} dimensions (at most 7)")
            dims = [r.uint8(body + 2 + i, f"parameter {name}") for i in range(ndims)]
            value_at = body + 2 + ndims
            count = int(np.prod(dims)) if dims else 1
            if value_at + count * abs(kind) > end:
                raise r.fail(f"parameter {name} runs past the parameter section")
            raw_params.append((group_id, name, _parameter_value(r, kind, dims, value_at, name)))
        if step == 0:
            break
        if step < 0 or pointer_at + step <= offset:
            raise r.fail(f"parameter section entry {name!r} points backwards")
        offset = pointer_at + step
    parameters = {}
    for group_id, name, value in raw_params:
        if group_id not in groups:
            raise r.fail(f"parameter {name} belongs to group {group_id}, which is not defined")
        parameters[(groups[group_id], name)] = value

    layout = _C3dLayout(
        processor=processor,
        points=r.uint16(2, "header"),
        analog_per_frame=r.uint16(4, "header"),
        first_frame=r.uint16(6, "header"),
        last_frame=r.uint16(8, "header"),
        scale=r.float32(12, "header"),
        data_start=r.uint16(16, "header"),
        rate=r.float32(20, "header"),
        parameters=parameters,
    )
    _check_layout(layout, r, end)
    return layout


def _number(layout: _C3dLayout, group: str, name: str) -> float | None:
    value = layout.parameters.get((group, name))
    if value is None or isinstance(value, list) or len(value) == 0:
        return None
    return float(value[0])


def _check_layout(layout: _C3dLayout, r: _Reader, parameter_end: int) -> None:
    """The header, the parameters and the file size must describe the same data."""
    if not np.isfinite(layout.scale) or layout.scale == 0.0:
        raise r.fail(f"its header scale factor is {layout.scale!r}")
    used = _number(layout, "POINT", "USED")
    if used is not None and int(used) % 65536 != layout.points:
        raise r.fail(f"POINT:USED is {int(used)} but the header says {layout.points} points")
    start = _number(layout, "POINT", "DATA_START")
    if start is not None and int(start) % 65536 != layout.data_start:
        raise r.fail(f"POINT:DATA_START is {int(start)} but the header says {layout.data_start}")
    frames = _number(layout, "POINT", "FRAMES")
    if frames is not None and 65535 < frames < 2**31:
        layout.long_frames = int(frames)  # more frames than the header's 16 bits can say
    elif layout.last_frame < layout.first_frame:
        raise r.fail(
            f"last frame {layout.last_frame} comes before first frame {layout.first_frame}"
        )
    elif frames is not None and frames >= 0 and int(frames) % 65536 != layout.frames % 65536:
        raise r.fail(f"POINT:FRAMES is {int(frames)} but the header says {layout.frames} frames")
    data_at = (layout.data_start - 1) * _BLOCK
    if data_at < parameter_end:
        raise r.fail("its data start inside the header or the parameter section")
    if layout.analog_per_frame:
        analog_used = _number(layout, "ANALOG", "USED")
        if analog_used is None or analog_used <= 0 or layout.analog_per_frame % int(analog_used):
            raise r.fail(
                f"{layout.analog_per_frame} analog samples per frame do not fit ANALOG:USED "
                f"{analog_used}"
            )
    per_frame = 4 * layout.points + layout.analog_per_frame
    size = 4 if layout.scale < 0 else 2
    if per_frame * layout.frames > _MAX_VALUES:
        raise r.fail(f"{layout.frames} frames of {per_frame} values are too many to read")
    needed = data_at + per_frame * size * layout.frames
    if needed > len(r.data):
        raise r.fail(
            f"{layout.frames} frames of {layout.points} points need {needed} bytes, but the "
            f"file has {len(r.data)} (is it cut off?)"
        )
    labels = layout.parameters.get(("POINT", "LABELS"))
    if layout.points and not isinstance(labels, list):
        raise r.fail("no POINT:LABELS")


def _point_data(layout: _C3dLayout, data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """The 3-D points (frames, points, 3) in file units and their invalid mask (frames, points).

    Integer files store each coordinate as int16 times the header's scale factor;
    floating-point files (negative scale) as float32. The fourth word of each point
    holds the camera mask and the residual; a negative word marks an invalid point.
    """
    n, m = layout.frames, layout.points
    per_frame = 4 * m + layout.analog_per_frame
    offset = (layout.data_start - 1) * _BLOCK
    endian = ">" if layout.processor == "mips" else "<"
    if layout.scale < 0:
        size = 4 * per_frame * n
        raw = data[offset : offset + size]
        if layout.processor == "dec":
            values = _dec_floats(raw)
        else:
            values = np.frombuffer(raw, dtype=endian + "f4").astype(float)
        words = values.reshape(n, per_frame)[:, : 4 * m].reshape(n, m, 4)
        xyz = words[..., :3]
    else:
        ints = np.frombuffer(data, dtype=endian + "i2", count=per_frame * n, offset=offset)
        words = ints.reshape(n, per_frame)[:, : 4 * m].reshape(n, m, 4).astype(float)
        xyz = words[..., :3] * layout.scale
    with np.errstate(invalid="ignore"):
        invalid = ~(words[..., 3] >= 0)  # NaN residual words are invalid too
    return xyz, invalid


# -- loading ----------------------------------------------------------------------------------


def _labels(layout: _C3dLayout) -> list[str]:
    labels: list[str] = []
    for key in ("LABELS", *(f"LABELS{k}" for k in range(2, 100))):
        value = layout.parameters.get(("POINT", key))
        if not isinstance(value, list):
            break
        labels += value
    labels = labels[: layout.points]
    labels += [f"point{k}" for k in range(len(labels), layout.points)]
    return labels


def _up_rotation(layout: _C3dLayout, y_up: bool | None, path: Path) -> np.ndarray:
    if y_up is True:
        return C_ZM
    if y_up is False:
        return np.eye(3)
    screen = layout.parameters.get(("POINT", "Y_SCREEN"))
    letter = screen[0].strip().lstrip("+-").upper() if isinstance(screen, list) and screen else ""
    if letter in _UP_ROTATIONS:
        return _UP_ROTATIONS[letter]
    warnings.warn(
        f"{path}: no POINT:X_SCREEN/Y_SCREEN to say which axis is up; taking the file as "
        "Z-up (pass y_up=True or y_up=False to say so)",
        UserWarning,
        stacklevel=3,
    )
    return np.eye(3)


def _check_unique(labels: list[str], wanted: Iterable[str], path: Path) -> None:
    """Refuse a wanted label that two points share: one would shadow the other."""
    wanted = set(wanted)
    first: dict[str, int] = {}
    for k, label in enumerate(labels):
        if label in first and label in wanted:
            raise DataFormatError(
                f"two points are labelled {label!r} (points {first[label]} and {k} of "
                "POINT:LABELS): which one is meant? Relabel one in the capture software",
                path=path,
            )
        first.setdefault(label, k)


def load_c3d(
    path: PathLike,
    markers: Iterable[str] | str | None = None,
    *,
    max_gap: float = 0.1,
    on_long_gap: OnLongGap | None = None,
    y_up: bool | None = None,
) -> dict[str, Trajectory]:
    """Load marker trajectories [m] (Z-up) from a C3D file.

    Args:
        path: the ``.c3d`` file.
        markers: labels to load (default: every marker that is ever valid).
        max_gap: longest occlusion to fill [s], measured as the time between the valid
            samples on either side.
        on_long_gap: what a longer occlusion does: "raise" (GapTooLongError) or "drop"
            (the marker is left out; one warning lists all dropped markers). Default:
            "drop" when loading every marker, "raise" for markers named in ``markers``.
        y_up: None (default) reads the vertical axis from POINT:Y_SCREEN (see the
            module docstring); True converts a Y-up file with p_Z = (x, −z, y); False
            keeps the file's axes.

    Times are k / POINT:RATE [s] from the first frame in the file; lengths are
    converted from POINT:UNITS (m, cm, mm) to metres.
    """
    path = Path(path)
    check_not_a_bad_link(path)
    if not path.exists():
        raise FileNotFoundError(f"no such C3D file: {path}")
    if path.is_dir():
        raise DataFormatError("is a folder, not a C3D file", path=path)
    check_regular_file(path)
    max_gap = check_max_gap(max_gap)
    y_up = check_flag(y_up, "y_up", allow_none=True)
    names = wanted_names(markers)
    policy = default_on_long_gap(on_long_gap, names)
    data = path.read_bytes()
    layout = _parse_layout(data, path)
    labels = _labels(layout)
    units_value = layout.parameters.get(("POINT", "UNITS"))
    if not isinstance(units_value, list) or not units_value:
        raise DataFormatError("missing parameter POINT:UNITS (the length unit)", path=path)
    units = units_value[0].strip().lower()
    if units not in C3D_UNITS:
        raise DataFormatError(
            f"POINT:UNITS {units[:20]!r} is not a length unit we know; expected m, cm or mm",
            path=path,
        )
    rate_value = _number(layout, "POINT", "RATE")
    if rate_value is None:
        raise DataFormatError("missing parameter POINT:RATE (the frame rate)", path=path)
    rate = check_rate(rate_value, what="POINT:RATE", path=path)
    index = {name: k for k, name in reversed(list(enumerate(labels)))}
    if names is None:
        wanted = labels
    else:
        unknown = [m for m in names if m not in index]
        if unknown:
            raise InvalidInputError(
                f"{path}: no marker named {', '.join(repr(m) for m in unknown)}; the file has "
                f"markers: {name_list(labels, limit=60)}"
            )
        wanted = names
    _check_unique(labels, wanted, path)
    R = _up_rotation(layout, y_up, path)
    xyz, invalid_points = _point_data(layout, data)  # (frames, points, 3), (frames, points)
    times = np.arange(layout.frames) / rate
    scale = C3D_UNITS[units]
    tracks = {}
    for name in dict.fromkeys(wanted):
        k = index[name]
        p = xyz[:, k, :] * scale @ R.T
        invalid = ~np.all(np.isfinite(p), axis=1) | invalid_points[:, k]
        if invalid.all():
            if names is None:
                continue  # a marker that is never seen carries no data
            raise DataFormatError(f"marker {name!r} is never valid", path=path)
        p[invalid] = np.nan
        tracks[name] = (p, None)
    if tracks:
        check_recording_scale(
            np.vstack([p for p, _ in tracks.values()]),
            units=units,
            what=str(path),
            hint="the file's POINT:UNITS may be wrong: scale the positions by that factor",
        )
    return filled_tracks(
        tracks, times, rate_hz=rate, max_gap=max_gap, on_long_gap=policy, kind="marker", path=path
    )
