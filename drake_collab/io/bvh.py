"""BVH (Biovision Hierarchy) skeletons: every joint's world pose, in Z-up metres.

BVH is how most human motion travels (the CMU database's conversions, Xsens MVN,
Rokoko, Perception Neuron, Mixamo, Second Life). A file holds a skeleton and its
motion::

    HIERARCHY
    ROOT Hips
    {
        OFFSET 0 0 0
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Spine
        {
            OFFSET 0 9.5 0
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
                OFFSET 0 10 0
            }
        }
    }
    MOTION
    Frames: 2
    Frame Time: 0.0083333
    0 90 0 0 0 0 0 0 0
    ...

one line per frame with one number per channel, in the order the channels appear
in the hierarchy. The reading, as the BVH definition has it:

* A joint's rotation channels (any of ``Xrotation``, ``Yrotation``, ``Zrotation``,
  in degrees, in any order per joint) compose in the order listed, each about the
  axes the previous ones turned (intrinsic): ``Zrotation Xrotation Yrotation``
  with values (a, b, c) is R = Rz(a)·Rx(b)·Ry(c).
* Its world transform is its parent's world transform × a translation by
  ``OFFSET`` + (``Xposition``, ``Yposition``, ``Zposition``) (position channels
  missing from the joint are 0; usually only the root has them) × R.
* An ``End Site`` has no motion: it is no trajectory, but its ``OFFSET`` counts in
  the skeleton's height.

BVH's world is Y-up; ours is Z-up. With ``up="y"`` (the default) positions and
orientations are turned by C = Rx(+90°), the rotation Motive files get too:
p_Z = C·p = (x, −z, y) and R_Z = C·R, so every joint keeps its own axes (a joint at
the file's identity orientation has orientation C in our world). ``up="z"`` keeps
the file's axes. Quaternions come out as (w, x, y, z); frame k is at
t = k × ``Frame Time`` [s].

BVH says nothing about length units (centimetres are common, metres, inches and
odd units exist): pass ``length_unit`` ("m", "cm", "mm", "in", or metres per file
unit as a number), or ``length_unit="auto"`` to infer it from the skeleton's height
(:meth:`BvhTake.height`), which warns saying how it decided. Without one, the
reader refuses.

Damaged files (cut off, garbage numbers, a frame with the wrong number of values,
unbalanced braces, ...) raise :class:`~drake_collab.exceptions.DataFormatError`
naming the file and the line.
"""

from __future__ import annotations

import io as _io
import math
import os
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from drake_collab.exceptions import DataFormatError, InvalidInputError, PlausibilityWarning
from drake_collab.io._common import (
    C_ZM,
    PathLike,
    check_not_a_bad_link,
    check_rate,
    check_regular_file,
    checked_demo,
    length_scale,
    name_list,
    numeric_table,
    write_text,
)
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.segments import SEGMENTS, segment_key
from drake_collab.motion.trajectory import TIME_TOL, Trajectory
from drake_collab.workspace.plausibility import ARM_FRACTION, TYPICAL_HEIGHT

__all__ = [
    "BVH_CHANNELS",
    "BvhJoint",
    "BvhTake",
    "load_bvh",
    "load_demo_bvh",
    "read_bvh",
    "save_bvh",
]

BVH_CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CHANNELS = {c.lower(): c for c in BVH_CHANNELS}
_INCH = 0.0254
# length_unit="auto" tries these (metres per file unit) and keeps the one that makes the
# skeleton's height closest to a typical person's; none within this range is refused.
_AUTO_UNITS = (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("in", _INCH))
_AUTO_RANGE = (1.0, 2.5)
# The rest pose measures a height when its lowest point is this fraction of its extent
# below the root (legs hang below the hips); otherwise the arms do.
_LEGS_FRACTION = 0.3
_MAX_CHANNELS = 6
# Whole numbers in ASCII digits ("²".isdigit() is True, but int("²") fails).
_WHOLE = re.compile(r"[0-9]{1,18}")


@dataclass(frozen=True)
class BvhJoint:
    """One joint of a BVH hierarchy, as the file states it.

    Attributes:
        name: the joint's name (``ROOT``/``JOINT`` line).
        parent: the parent joint's name; None for a root.
        offset: ``OFFSET`` from the parent's origin, in the file's length unit.
        channels: the ``CHANNELS`` names in their order (of :data:`BVH_CHANNELS`).
        end_sites: the ``OFFSET`` of each ``End Site`` of this joint (file units).
    """

    name: str
    parent: str | None
    offset: tuple[float, float, float]
    channels: tuple[str, ...] = ()
    end_sites: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True, eq=False)
class BvhTake:
    """One BVH file as written: its joints (depth first) and the channel values per frame.

    Attributes:
        path: the file read.
        joints: every joint, in the file's (depth-first) order.
        frame_time: ``Frame Time`` [s].
        values: (N, C) the channel values (file length unit, degrees), one column per
            channel in the order of ``joints`` and their ``channels``.
        lines: (N,) the 1-based file line of each frame (for error messages).
    """

    path: Path
    joints: tuple[BvhJoint, ...]
    frame_time: float
    values: np.ndarray
    lines: np.ndarray

    @property
    def num_frames(self) -> int:
        """N."""
        return int(self.values.shape[0])

    @property
    def frame_rate(self) -> float:
        """1 / ``Frame Time`` [Hz]."""
        return 1.0 / self.frame_time

    @property
    def times(self) -> np.ndarray:
        """(N,) k × ``Frame Time`` [s]."""
        return np.arange(self.num_frames) * self.frame_time

    @property
    def names(self) -> list[str]:
        """The joint names, in the file's order."""
        return [j.name for j in self.joints]

    def rest_pose(self) -> tuple[dict[str, np.ndarray], list[np.ndarray]]:
        """Joint origins (3,) and End Site points with every channel 0, in file units and axes."""
        origins: dict[str, np.ndarray] = {}
        ends = []
        for joint in self.joints:
            base = origins[joint.parent] if joint.parent is not None else np.zeros(3)
            origins[joint.name] = base + np.asarray(joint.offset, dtype=float)
            ends += [origins[joint.name] + np.asarray(e, dtype=float) for e in joint.end_sites]
        return origins, ends

    def height(self, up: str = "y") -> tuple[float, str] | None:
        """The skeleton's height in file units, and how it was measured (None: no way to).

        The extent of the rest pose (every channel 0: BVH skeletons stand in it, usually
        in a T-pose) along the up axis, End Sites included, when the skeleton has legs
        (its lowest point lies well below the root); otherwise (upper-body skeletons)
        upper arm + forearm / :data:`~drake_collab.workspace.plausibility.ARM_FRACTION`.
        """
        axis = _up_axis(up)
        origins, ends = self.rest_pose()
        points = np.array([*origins.values(), *ends])
        lo, hi = float(points[:, axis].min()), float(points[:, axis].max())
        root = float(origins[self.joints[0].name][axis])
        if hi > lo and root - lo >= _LEGS_FRACTION * (hi - lo):
            return hi - lo, "its rest pose's extent along the up axis"
        segments = _segments(self)
        arms = []
        for side in "LR":
            chain = [segments.get(f"{side}{s}") for s in ("UArm", "FArm", "Hand")]
            if all(c is not None for c in chain):
                u, f, h = (origins[str(c)] for c in chain)
                arms.append(float(np.linalg.norm(f - u) + np.linalg.norm(h - f)))
        if arms and np.mean(arms) > 0.0:
            arm = float(np.mean(arms))
            return arm / ARM_FRACTION, (
                f"estimated from its arms in the rest pose: upper arm + forearm {arm:.4g} "
                f"units, about {ARM_FRACTION:g} of a person's height"
            )
        return None

    def world_poses(
        self, *, scale: float = 1.0, up: str = "y"
    ) -> dict[str, tuple[np.ndarray, Rotation]]:
        """Every joint's world pose per frame: name → ((N, 3) positions [scale × file unit], R).

        The forward kinematics of the module docstring; ``up="y"`` turns the result
        into Z-up (C = Rx(+90°)).
        """
        axis = _up_axis(up)
        n = self.num_frames
        positions: dict[str, np.ndarray] = {}
        rotations: dict[str, np.ndarray] = {}  # (N, 3, 3) world rotation matrices
        column = 0
        with np.errstate(over="ignore", invalid="ignore"):  # absurd values are named below
            for joint in self.joints:
                block = self.values[:, column : column + len(joint.channels)]
                column += len(joint.channels)
                translation = np.tile(np.asarray(joint.offset, dtype=float), (n, 1))
                local = np.broadcast_to(np.eye(3), (n, 3, 3))
                for k, channel in enumerate(joint.channels):
                    if channel.endswith("position"):
                        translation[:, "XYZ".index(channel[0])] += block[:, k]
                    else:
                        # Each rotation about the axes the previous ones turned: R1·R2·R3.
                        local = local @ _axis_rotation(channel[0], block[:, k])
                if joint.parent is None:
                    positions[joint.name] = translation
                    rotations[joint.name] = np.array(local)
                else:
                    parent = rotations[joint.parent]
                    positions[joint.name] = positions[joint.parent] + np.einsum(
                        "nij,nj->ni", parent, translation
                    )
                    rotations[joint.name] = parent @ local
        C = C_ZM if axis == 1 else np.eye(3)
        out = {}
        for joint in self.joints:
            with np.errstate(over="ignore", invalid="ignore"):
                p = positions[joint.name] * scale @ C.T
            bad = ~np.all(np.isfinite(p), axis=1)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise DataFormatError(
                    f"joint {joint.name!r}: its position in this frame is beyond floating-point "
                    "range (absurd OFFSET or position values)",
                    path=self.path,
                    row=int(self.lines[i]),
                )
            out[joint.name] = (p, Rotation.from_matrix(C @ rotations[joint.name]))
        return out


# -- reading ------------------------------------------------------------------------------------


def _axis_rotation(axis: str, degrees: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotations by ``degrees`` (N,) about the x, y or z axis."""
    a = np.radians(degrees)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((len(a), 3, 3))
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]  # the plane it turns, right-handed
    k = 3 - i - j
    R[:, k, k] = 1.0
    R[:, i, i] = c
    R[:, j, j] = c
    R[:, i, j] = -s
    R[:, j, i] = s
    return R


def _up_axis(up: str) -> int:
    value = str(up).strip().lower() if isinstance(up, str) else None
    if value not in ("y", "z"):
        raise InvalidInputError(
            f"up must be 'y' (BVH's usual Y-up world, turned into Z-up) or 'z' (already "
            f"Z-up), got {up!r}"
        )
    return 1 if value == "y" else 2


class _Tokens:
    """The hierarchy's tokens with their 1-based lines (braces are tokens of their own)."""

    def __init__(self, lines: list[str], path: Path) -> None:
        self.lines = lines
        self.path = path
        self.row = 0  # index into lines of the current line
        self.current: list[str] = []
        self.line = 0  # 1-based line of the token last returned

    def _fill(self) -> bool:
        while not self.current:
            if self.row >= len(self.lines):
                return False
            text = self.lines[self.row].replace("{", " { ").replace("}", " } ")
            self.current = text.split()
            self.row += 1
        return True

    def next(self, expected: str) -> str:
        if not self._fill():
            raise DataFormatError(
                f"the file ends inside the HIERARCHY, where {expected} was expected (was it "
                "cut off?)",
                path=self.path,
                row=len(self.lines),
            )
        self.line = self.row
        return self.current.pop(0)

    def rest_of_line(self) -> list[str]:
        """The remaining tokens of the current line, up to (not including) a ``{``."""
        out = []
        while self.current and self.current[0] != "{":
            out.append(self.current.pop(0))
        return out

    def fail(self, message: str) -> DataFormatError:
        return DataFormatError(message, path=self.path, row=self.line)

    def number(self, what: str) -> float:
        token = self.next(what)
        try:
            value = float(token)
        except ValueError:
            raise self.fail(f"{what}: expected a number, got {token[:40]!r}") from None
        if not math.isfinite(value):
            raise self.fail(f"{what}: expected a finite number, got {token[:40]!r}")
        return value


@dataclass
class _Open:
    """A ROOT/JOINT (or End Site) whose ``}`` has not been read yet."""

    name: str | None  # None: an End Site
    parent: str | None
    line: int
    offset: tuple[float, float, float] | None = None
    channels: tuple[str, ...] | None = None
    children: bool = False
    index: int = -1


def _hierarchy(tokens: _Tokens) -> tuple[list[BvhJoint], int]:  # noqa: C901 (one branch per keyword)
    """The joints (depth first) and the index of the line after ``MOTION``."""
    first = tokens.next("HIERARCHY")
    if first.upper() != "HIERARCHY":
        raise tokens.fail(f"not a BVH file: expected 'HIERARCHY' first, got {first[:40]!r}")
    joints: list[BvhJoint | None] = []
    end_sites: dict[str, list[tuple[float, float, float]]] = {}
    stack: list[_Open] = []
    seen: set[str] = set()
    while True:
        word = tokens.next("ROOT, JOINT, End Site, OFFSET, CHANNELS, '}' or MOTION")
        key = word.upper()
        top = stack[-1] if stack else None
        if key in ("ROOT", "JOINT"):
            if (key == "ROOT") != (top is None):
                where = "inside a joint" if top is not None else "outside every ROOT"
                raise tokens.fail(f"{word} {where}")
            if top is not None and top.name is None:
                raise tokens.fail("a JOINT inside an End Site")
            line = tokens.line
            words = tokens.rest_of_line()
            name = " ".join(words)
            if not name:
                raise tokens.fail(f"{word} without a name")
            if "}" in words:  # (the writer could not write it back: found by the fuzz test)
                raise tokens.fail(f"{word} {name[:40]!r}: a joint's name holds no braces")
            if name in seen:
                raise tokens.fail(f"a second joint named {name!r}")
            if top is not None:
                _check_started(top, tokens)
                top.children = True
            seen.add(name)
            opened = _Open(name, None if top is None else top.name, line, index=len(joints))
            joints.append(None)
            end_sites[name] = []
            if tokens.next("'{'") != "{":
                raise tokens.fail(f"expected '{{' after {word} {name}")
            stack.append(opened)
        elif key == "END":
            if top is None or top.name is None:
                raise tokens.fail("an End Site outside a joint")
            site = tokens.next("'Site'")
            if site.upper() != "SITE":
                raise tokens.fail(f"expected 'End Site', got 'End {site[:40]}'")
            _check_started(top, tokens)
            top.children = True
            if tokens.next("'{'") != "{":
                raise tokens.fail("expected '{' after End Site")
            stack.append(_Open(None, top.name, tokens.line))
        elif key == "OFFSET":
            if top is None:
                raise tokens.fail("OFFSET outside a joint")
            if top.offset is not None:
                raise tokens.fail("a second OFFSET in one joint")
            if top.children:
                raise tokens.fail("OFFSET after the joint's children: it comes first")
            top.offset = (
                tokens.number("OFFSET x"),
                tokens.number("OFFSET y"),
                tokens.number("OFFSET z"),
            )
        elif key == "CHANNELS":
            if top is None or top.name is None:
                raise tokens.fail("CHANNELS outside a joint")
            if top.channels is not None:
                raise tokens.fail("a second CHANNELS in one joint")
            if top.children:
                raise tokens.fail("CHANNELS after the joint's children: it comes first")
            line = tokens.line  # errors in the list name the CHANNELS line
            count_token = tokens.next("the number of channels")
            if not _WHOLE.fullmatch(count_token) or int(count_token) > _MAX_CHANNELS:
                raise tokens.fail(
                    f"CHANNELS: expected a channel count from 0 to {_MAX_CHANNELS}, got "
                    f"{count_token[:40]!r}"
                )
            channels = []
            for k in range(int(count_token)):
                token = tokens.next(f"channel {k + 1} of {count_token}")
                channel = _CHANNELS.get(token.lower())
                if channel is None:
                    raise DataFormatError(
                        f"CHANNELS {count_token}: channel {k + 1} is {token[:40]!r}, not one of "
                        f"{', '.join(BVH_CHANNELS)} (does the count match the names?)",
                        path=tokens.path,
                        row=line,
                    )
                if channel in channels:
                    raise DataFormatError(
                        f"CHANNELS: {channel} twice in one joint", path=tokens.path, row=line
                    )
                channels.append(channel)
            top.channels = tuple(channels)
        elif word == "}":
            if top is None:
                raise tokens.fail("'}' without a matching '{'")
            stack.pop()
            if top.offset is None:
                what = "End Site" if top.name is None else f"joint {top.name!r}"
                raise DataFormatError(f"{what} has no OFFSET", path=tokens.path, row=top.line)
            if top.name is None:
                assert top.parent is not None
                end_sites[top.parent].append(top.offset)
                continue
            if top.channels is None:
                raise DataFormatError(
                    f"joint {top.name!r} has no CHANNELS line", path=tokens.path, row=top.line
                )
            joints[top.index] = BvhJoint(
                top.name, top.parent, top.offset, top.channels, tuple(end_sites[top.name])
            )
        elif key == "MOTION":
            if top is not None:
                raise tokens.fail(
                    f"MOTION inside joint {top.name or 'End Site'!r} ({len(stack)} '{{' not closed)"
                )
            if tokens.current:
                raise tokens.fail(f"unexpected {tokens.current[0][:40]!r} after MOTION")
            break
        else:
            raise tokens.fail(
                f"unexpected {word[:40]!r}; expected ROOT, JOINT, End Site, OFFSET, CHANNELS, "
                "'}' or MOTION"
            )
    if not joints:
        raise tokens.fail("the HIERARCHY has no ROOT")
    done = [j for j in joints if j is not None]
    assert len(done) == len(joints)
    return done, tokens.row


def _check_started(top: _Open, tokens: _Tokens) -> None:
    """A joint's OFFSET and CHANNELS come before its children (their order is the data's)."""
    if top.offset is None or top.channels is None:
        missing = "OFFSET" if top.offset is None else "CHANNELS"
        raise tokens.fail(f"joint {top.name!r}: a child before its {missing} line")


_FRAMES = re.compile(r"frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"frame\s+time\s*:\s*(\S*)\s*$", re.IGNORECASE)


def _next_line(lines: list[str], start: int) -> int:
    """The index of the first non-blank line at or after ``start`` (len(lines) if none)."""
    i = start
    while i < len(lines) and not lines[i].strip():
        i += 1
    return i


def _motion_header(lines: list[str], start: int, path: Path) -> tuple[int, float, int]:
    """(frame count, frame time [s], index of the first data line)."""
    i = _next_line(lines, start)
    if i >= len(lines):
        raise DataFormatError(
            "the file ends after MOTION: no 'Frames:' line (was it cut off?)", path=path,
            row=len(lines),
        )  # fmt: skip
    match = _FRAMES.match(lines[i].strip())
    if match is None:
        raise DataFormatError(
            f"expected 'Frames: <count>' after MOTION, got {lines[i].strip()[:60]!r}",
            path=path,
            row=i + 1,
        )
    if not _WHOLE.fullmatch(match.group(1)):
        raise DataFormatError(
            f"Frames: expected a whole number of frames, got {match.group(1)[:40]!r}",
            path=path,
            row=i + 1,
        )
    count = int(match.group(1))
    j = _next_line(lines, i + 1)
    if j >= len(lines):
        raise DataFormatError(
            "the file ends after 'Frames:': no 'Frame Time:' line (was it cut off?)",
            path=path,
            row=len(lines),
        )
    match = _FRAME_TIME.match(lines[j].strip())
    if match is None:
        raise DataFormatError(
            f"expected 'Frame Time: <seconds>', got {lines[j].strip()[:60]!r}", path=path, row=j + 1
        )
    try:
        frame_time = float(match.group(1))
    except ValueError:
        raise DataFormatError(
            f"Frame Time: expected a number of seconds, got {match.group(1)[:40]!r}",
            path=path,
            row=j + 1,
        ) from None
    if not (math.isfinite(frame_time) and frame_time > 0.0):
        raise DataFormatError(
            f"Frame Time must be a positive number of seconds, got {match.group(1)[:40]!r}",
            path=path,
            row=j + 1,
        )
    check_rate(1.0 / frame_time, what="1 / Frame Time", path=path, row=j + 1)
    if count == 0:
        raise DataFormatError("Frames: 0, the file has no motion", path=path, row=i + 1)
    return count, frame_time, j + 1


def _text_lines(path: Path) -> list[str]:
    check_not_a_bad_link(path)  # a symlink loop is not "no such file"
    if not path.exists():
        raise FileNotFoundError(f"no such BVH file: {path}")
    if path.is_dir():
        raise DataFormatError("is a folder, not a BVH file", path=path)
    check_regular_file(path)  # a FIFO would block the read
    data = path.read_bytes()
    if not data.strip():
        raise DataFormatError(
            "empty file; expected a BVH file (HIERARCHY ... MOTION ...)", path=path
        )
    if b"\0" in data:
        raise DataFormatError("not a BVH text file (it holds NUL bytes)", path=path)
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")  # joint names of older exporters; numbers are ASCII
    # Only \n (and \r\n) end lines, so the line numbers are an editor's.
    return [line.rstrip("\r") for line in text.split("\n")]


def read_bvh(path: PathLike) -> BvhTake:
    """Read a BVH file as written: its hierarchy and its channel values (see :class:`BvhTake`).

    Every frame must have one value per channel and the file exactly the frames its
    ``Frames:`` line says; errors name the file and the line.
    """
    path = Path(path)
    lines = _text_lines(path)
    joints, after = _hierarchy(_Tokens(lines, path))
    count, frame_time, start = _motion_header(lines, after, path)
    columns = [f"{j.name} {c}" for j in joints for c in j.channels]
    if not columns:
        raise DataFormatError("the hierarchy has no channels: nothing moves", path=path)
    rows: list[list[str]] = []
    numbers: list[int] = []
    for i in range(start, len(lines)):
        cells = lines[i].split()
        if not cells:
            continue
        if len(rows) == count:
            raise DataFormatError(
                f"more frames than the {count} of the 'Frames:' line", path=path, row=i + 1
            )
        if len(cells) != len(columns):
            raise DataFormatError(
                f"frame {len(rows)}: {len(cells)} values, but the hierarchy has "
                f"{len(columns)} channels (was the line cut off, or a channel count changed?)",
                path=path,
                row=i + 1,
            )
        rows.append(cells)
        numbers.append(i + 1)
    if len(rows) < count:
        raise DataFormatError(
            f"the file ends after {len(rows)} of the {count} frames its 'Frames:' line says "
            "(was it cut off?)",
            path=path,
            row=numbers[-1] if numbers else len(lines),
        )
    try:
        # Python's float on a flat list: several times faster than numpy's string parsing.
        values = np.array([float(c) for row in rows for c in row]).reshape(len(rows), -1)
        ok = bool(np.all(np.isfinite(values)))
    except ValueError:
        ok = False
    if not ok:
        values, _ = numeric_table(rows, numbers, columns, path)  # names the bad cell
    values.setflags(write=False)
    lines_array = np.asarray(numbers)
    lines_array.setflags(write=False)
    return BvhTake(path, tuple(joints), frame_time, values, lines_array)


# -- units --------------------------------------------------------------------------------------


def _unit_label(scale: float) -> str:
    for name, value in _AUTO_UNITS:
        if scale == value:
            return repr(name)
    return f"{scale:g} m per unit"


def _length_unit(take: BvhTake, length_unit: str | float | None, up: str) -> float:
    """Metres per file unit, from the caller's ``length_unit`` (or inferred for "auto")."""
    options = (
        "'m', 'cm', 'mm', 'in', a number of metres per file unit, or 'auto' (infer it from "
        "the skeleton's height)"
    )
    if length_unit is None:
        raise InvalidInputError(
            f"{take.path}: a BVH file does not say its length unit: pass length_unit= (CLI: "
            f"--length-unit) ({options}; centimetres are common)"
        )
    if isinstance(length_unit, bool) or not isinstance(length_unit, str | int | float):
        raise InvalidInputError(f"length_unit must be {options}; got {length_unit!r}")
    if not isinstance(length_unit, str):
        scale = float(length_unit)
        if not (math.isfinite(scale) and scale > 0.0):
            raise InvalidInputError(
                f"length_unit as a number is metres per file unit: positive and finite, got "
                f"{length_unit!r}"
            )
        return scale
    unit = length_unit.strip().lower()
    if unit in ("in", "inch", "inches"):
        return _INCH
    if unit != "auto":
        try:
            return length_scale(unit, what="length_unit")
        except InvalidInputError:
            raise InvalidInputError(
                f"unknown length_unit {length_unit!r}; expected {options}"
            ) from None
    measured = take.height(up)
    if measured is None:
        raise DataFormatError(
            "length_unit='auto' cannot infer the unit: the skeleton has neither legs below its "
            "root nor arms (upper arm, forearm, hand) to measure its height by; pass "
            f"length_unit= ({options.rsplit(', or', 1)[0]})",
            path=take.path,
        )
    height, how = measured
    tried = {name: height * scale for name, scale in _AUTO_UNITS}
    # In logarithms: a subnormal height times a unit is 0.0, whose log does not exist.
    name, scale = min(
        _AUTO_UNITS, key=lambda u: abs(math.log(height) + math.log(u[1] / TYPICAL_HEIGHT))
    )
    others = ", ".join(f"as {n} {h:.3g} m" for n, h in tried.items() if n != name)
    lo, hi = _AUTO_RANGE
    if not lo <= tried[name] <= hi:
        raise DataFormatError(
            f"length_unit='auto' cannot infer the unit: the skeleton is {height:.4g} units tall "
            f"({how}), which is {tried[name]:.3g} m as {name} and {others}: none is a "
            f"person's height; pass length_unit= as the metres per file unit",
            path=take.path,
        )
    warnings.warn(
        f"{take.path}: length_unit='auto': the skeleton is {height:.4g} units tall ({how}), "
        f"so the unit is taken as {name} ({tried[name]:.3g} m; {others}); pass "
        f"length_unit={name!r} to say so",
        PlausibilityWarning,
        stacklevel=3,
    )
    return scale


def load_bvh(
    path: PathLike,
    *,
    length_unit: str | float | None = None,
    up: str = "y",
) -> dict[str, Trajectory]:
    """Every joint of a BVH file as a pose Trajectory (Z-up metres, (w, x, y, z)).

    Args:
        path: the ``.bvh`` file.
        length_unit: the file's length unit: "m", "cm", "mm", "in", a number of metres
            per file unit, or "auto" (inferred from the skeleton's height, with a
            :class:`~drake_collab.exceptions.PlausibilityWarning` saying how). Required:
            BVH files do not say.
        up: "y" (BVH's usual Y-up world, turned into Z-up with C = Rx(+90°)) or "z".

    Returns joint name → Trajectory, in the file's order; times k × Frame Time [s].
    End Sites have none. See the module docstring for the conventions.
    """
    take = read_bvh(path)
    _up_axis(up)
    scale = _length_unit(take, length_unit, up)
    return _trajectories(take, scale, up)


def _trajectories(take: BvhTake, scale: float, up: str) -> dict[str, Trajectory]:
    times = take.times
    out = {}
    for name, (p, R) in take.world_poses(scale=scale, up=up).items():
        out[name] = Trajectory(times, p, R.as_quat(scalar_first=True))
    return out


# -- skeletons as segments ----------------------------------------------------------------------


def _ancestors(take: BvhTake, name: str) -> list[str]:
    """``name``'s ancestors, nearest first."""
    parent = {j.name: j.parent for j in take.joints}
    out = []
    node = parent[name]
    while node is not None:
        out.append(node)
        node = parent[node]
    return out


def _proximal(take: BvhTake, candidates: list[str]) -> str | None:
    """The one candidate, or the nearest to the root when they lie on one chain; else None."""
    if len(candidates) == 1:
        return candidates[0]
    ordered = sorted(candidates, key=lambda c: len(_ancestors(take, c)))
    for a, b in zip(ordered, ordered[1:], strict=False):
        if a not in _ancestors(take, b):
            return None
    return ordered[0] if ordered else None


def _segments(take: BvhTake) -> dict[str, str]:
    """Canonical segment (:data:`~drake_collab.motion.segments.SEGMENTS`) → joint name.

    The names say the limbs, the neck and the head (through the aliases of
    :func:`~drake_collab.motion.segments.segment_key`; a segment named twice along
    one chain is its proximal joint). The trunk by names where they say it, else by
    the skeleton's shape: the hip is the root, the chest the joint where the two arms
    branch off, the ab the middle joint between them (Xsens' L5–L3–T12–T8, Rokoko's
    and Mixamo's Spine1–Spine2, ...).
    """
    named: dict[str, list[str]] = {}
    for joint in take.joints:
        key = segment_key(joint.name)
        if key is not None:
            named.setdefault(key[1], []).append(joint.name)
    out: dict[str, str] = {}
    for segment in SEGMENTS:
        if segment in named:
            chosen = _proximal(take, named[segment])
            out[segment] = chosen if chosen is not None else named[segment][0]
    named_joints = set(out.values())  # a joint is one segment: the one its name says
    if "hip" not in out and take.joints[0].name not in named_joints:
        out["hip"] = take.joints[0].name
    hip = out.get("hip")
    if hip is None:
        return out
    if "chest" not in out:
        arms = [
            next((out[f"{side}{s}"] for s in ("Shoulder", "UArm") if f"{side}{s}" in out), None)
            for side in "LR"
        ]
        if arms[0] is not None and arms[1] is not None:
            left = [arms[0], *_ancestors(take, arms[0])]
            common = next((a for a in [arms[1], *_ancestors(take, arms[1])] if a in left), None)
            if (
                common is not None
                and common not in named_joints
                and common != hip
                and hip in _ancestors(take, common)
            ):
                out["chest"] = common
    chest = out.get("chest")
    if "ab" in out and out["ab"] in (hip, chest):
        del out["ab"]
    if "ab" not in out and chest is not None and hip in _ancestors(take, chest):
        between = _ancestors(take, chest)
        between = list(reversed(between[: between.index(hip)]))  # hip (exclusive) to chest
        between = [j for j in between if j not in named_joints]
        if between:
            out["ab"] = between[(len(between) - 1) // 2]
    return out


def _joint(take: BvhTake, wanted: str | None, part: str) -> str:
    """The joint ``wanted`` names: itself, or the one its segment alias finds (default RHand)."""
    names = take.names
    if wanted is not None and not isinstance(wanted, str):
        raise InvalidInputError(f"{part}= must be a joint name, got {wanted!r}")
    if wanted is not None and wanted in names:
        return wanted
    key = segment_key(wanted) if wanted is not None else ("", "RHand")
    target = None if key is None else key[1]
    candidates = [n for n in names if (segment_key(n) or ("", ""))[1] == target]
    chosen = _proximal(take, candidates) if candidates else None
    if chosen is not None:
        return chosen
    asked = "the right wrist (default)" if wanted is None else repr(wanted)
    if candidates:
        raise InvalidInputError(
            f"{take.path}: {asked} could be any of the joints {name_list(candidates)}; pass "
            f"{part}= one of them"
        )
    alias = f" (segment {target}: e.g. RightHand, rHand, RightWrist)" if target else ""
    raise InvalidInputError(
        f"{take.path}: no joint named {asked}{alias}; the file has joints: "
        f"{name_list(names, limit=80)}"
    )


def load_demo_bvh(
    path: PathLike,
    partner_file: PathLike,
    *,
    robot: str | None = None,
    human: str | None = None,
    length_unit: str | float | None = None,
    up: str = "y",
    name: str | None = None,
    check_plausible: bool = True,
    despike: bool = False,
) -> CollaborativeDemo:
    """A collaborative demonstration from two BVH files, one per person, in one world frame.

    Args:
        path: the BVH of the person the robot replaces.
        partner_file: the BVH of the partner who stays human.
        robot: the joint of ``path`` that is the robot part: a joint name, or a segment
            name the aliases know (``"RHand"``, ``"LeftHand"``, ``"rWrist"``, ...); default:
            the right wrist (``RightHand``, ``rHand``, ``RightWrist``, ...).
        human: the same for ``partner_file``.
        length_unit: both files' length unit (see :func:`load_bvh`; "auto" infers each
            file's own).
        up: "y" (default) or "z", see :func:`load_bvh`.
        name: the demo's name (default "<robot file stem> + <partner file stem>").
        check_plausible: refuse hands that do not move like a person's in metres, and
            warn about speed spikes, copied tracks and skeletons of odd height (from
            the rest pose); False: "the data really are like this".
        despike: cut off the wrists' speed spikes at the start and end of the take and
            interpolate across those inside (in that person's bodies too), with a
            warning saying what was done.

    ``bodies`` holds both skeletons' upper-body segments as ``"<person>/<segment>"``
    (person: each file's stem; segments hip, ab, chest, neck, head, L/R Shoulder,
    UArm, FArm, Hand, see :data:`~drake_collab.motion.segments.SEGMENTS`), so the
    partner's capsules (:func:`~drake_collab.drake.clearance.partner_geometry`) come
    from the human file; ``metadata`` says the roles (``robot_role``,
    ``human_role``: the persons), the joints (``robot_joint``, ``human_joint``) and
    which joint each segment is (``segments``). Files of different frame times or
    lengths are resampled on the faster rate over their common span.
    """
    paths = (Path(path), Path(partner_file))
    if paths[0].exists() and paths[1].exists() and paths[0].samefile(paths[1]):
        raise InvalidInputError(
            f"{paths[0]} is both the robot person's and the partner's file: a BVH file holds "
            "one person; pass the other person's file as the partner"
        )
    takes = [read_bvh(p) for p in paths]
    _up_axis(up)
    scales = [_length_unit(take, length_unit, up) for take in takes]
    joints = [_joint(takes[0], robot, "robot"), _joint(takes[1], human, "human")]
    persons = [p.stem for p in paths]
    if persons[0] == persons[1]:
        persons = ["robot_person", "human_person"]
    parts, bodies, segment_joints, statures = [], {}, {}, {}
    for take, scale, joint, person in zip(takes, scales, joints, persons, strict=True):
        tracks = _trajectories(take, scale, up)
        parts.append(tracks[joint])
        segments = _segments(take)
        segment_joints[person] = segments
        bodies.update({f"{person}/{s}": tracks[j] for s, j in segments.items()})
        height = take.height(up)
        if height is not None:
            statures[person] = (height[0] * scale, height[1])
    metadata: dict[str, object] = {
        "source": os.fspath(paths[0]),
        "partner_source": os.fspath(paths[1]),
        "format": "bvh",
        "robot_role": persons[0],
        "human_role": persons[1],
        "robot_joint": joints[0],
        "human_joint": joints[1],
        "length_unit": scales[0] if scales[0] == scales[1] else scales,
        "up": up,
        "frame_rate": takes[0].frame_rate,
        "segments": segment_joints,
    }
    for part, person, joint in (("robot", persons[0], joints[0]), ("human", persons[1], joints[1])):
        segment = next((s for s, j in segment_joints[person].items() if j == joint), None)
        if segment is not None:
            metadata[f"{part}_body"] = f"{person}/{segment}"
    label = f"{persons[0]} + {persons[1]}" if name is None else name
    source = f"{paths[0]} + {paths[1].name}"
    robot_part, human_part = parts
    try:
        if (
            robot_part.num_frames == human_part.num_frames
            and abs(takes[0].frame_time - takes[1].frame_time) * takes[0].num_frames <= TIME_TOL
        ):
            demo = CollaborativeDemo(
                human_part, robot_part, name=label, metadata=metadata, bodies=bodies
            )
        else:
            demo = CollaborativeDemo.aligned(
                human_part,
                robot_part,
                rate_hz=max(t.frame_rate for t in takes),
                name=label,
                metadata=metadata,
                bodies=bodies,
            )
    except InvalidInputError as e:
        raise DataFormatError(str(e), path=source) from None
    # BVH files say nothing: the unit is the caller's (or the inference's).
    units = " and ".join(sorted({_unit_label(s) for s in scales})) + " (length_unit)"
    return checked_demo(
        demo,
        path=source,
        units=units,
        check_plausible=check_plausible,
        despike=despike,
        statures=statures,
        unit_argument="length_unit",
    )


# -- writing ------------------------------------------------------------------------------------


def _check_joints(joints: Sequence[BvhJoint]) -> list[BvhJoint]:
    joints = list(joints)
    if not joints:
        raise InvalidInputError("save_bvh needs at least one joint")
    children: dict[str | None, list[str]] = {}
    seen: set[str] = set()
    for joint in joints:
        if not isinstance(joint, BvhJoint):
            raise InvalidInputError(f"joints must be BvhJoint, got {type(joint).__name__}")
        if (
            not isinstance(joint.name, str)
            or not joint.name.strip()
            or joint.name != joint.name.strip()
            or any(c in joint.name for c in "{}\r\n")
        ):
            raise InvalidInputError(
                f"joint names must be non-empty, without braces, line breaks or surrounding "
                f"spaces; got {joint.name!r}"
            )
        if joint.name in seen:
            raise InvalidInputError(f"two joints are named {joint.name!r}")
        if joint.parent is not None and joint.parent not in seen:
            raise InvalidInputError(
                f"joint {joint.name!r}: its parent {joint.parent!r} must come before it"
            )
        for channel in joint.channels:
            if channel not in BVH_CHANNELS:
                raise InvalidInputError(
                    f"joint {joint.name!r}: unknown channel {channel!r}; expected "
                    f"{', '.join(BVH_CHANNELS)}"
                )
        if len(set(joint.channels)) != len(joint.channels):
            raise InvalidInputError(f"joint {joint.name!r}: a channel twice")
        for point in (joint.offset, *joint.end_sites):
            if np.shape(point) != (3,) or not np.all(np.isfinite(np.asarray(point, float))):
                raise InvalidInputError(
                    f"joint {joint.name!r}: offsets must be 3 finite numbers, got {point!r}"
                )
        seen.add(joint.name)
        children.setdefault(joint.parent, []).append(joint.name)
    # The data's columns follow the file's depth-first order, so the list must be in it.
    order: list[str] = []
    stack = list(reversed(children.get(None, [])))
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed(children.get(node, [])))
    if order != [j.name for j in joints]:
        raise InvalidInputError(
            "list the joints depth first, each joint's children (and their descendants) "
            f"right after it, as BVH writes them: {order}"
        )
    return joints


def save_bvh(
    path: PathLike,
    joints: Sequence[BvhJoint],
    values: np.ndarray,
    *,
    frame_time: float,
    overwrite: bool = False,
) -> Path:
    """Write a BVH file: the hierarchy of ``joints`` and one line of ``values`` per frame.

    Args:
        joints: the skeleton depth first (as :attr:`BvhTake.joints`); offsets in the
            unit the file is to have.
        values: (N, C) channel values (file length unit, degrees), one column per
            channel in the order of ``joints`` and their ``channels``.
        frame_time: seconds per frame.
        overwrite: replace an existing file.

    Numbers are written with 17 significant digits, so :func:`read_bvh` reads back the
    same ones. (Our own writer: the tests build files with it, and demos made here
    can be looked at in BVH viewers and Blender.)
    """
    joints = _check_joints(joints)
    width = sum(len(j.channels) for j in joints)
    try:
        table = np.array(values, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("values must be numeric, shape (N, channels)") from None
    if table.ndim != 2 or table.shape[1] != width or len(table) == 0:
        raise InvalidInputError(
            f"values must have shape (N, {width}) with N >= 1 (one column per channel), got "
            f"{table.shape}"
        )
    if not np.all(np.isfinite(table)):
        raise InvalidInputError("values must be finite")
    if isinstance(frame_time, bool) or not isinstance(frame_time, int | float):
        raise InvalidInputError(f"frame_time must be a number of seconds, got {frame_time!r}")
    if not (math.isfinite(frame_time) and frame_time > 0.0):
        raise InvalidInputError(f"frame_time must be positive and finite [s], got {frame_time!r}")
    check_rate(1.0 / frame_time, what="1 / frame_time", path=None)

    def number(v: float) -> str:
        return f"{v:.17g}"

    buf = _io.StringIO()
    buf.write("HIERARCHY\n")
    depth: dict[str | None, int] = {None: -1}
    open_joints: list[BvhJoint] = []
    by_name = {j.name: j for j in joints}

    def close(until: str | None) -> None:
        while open_joints and open_joints[-1].name != until:
            done = open_joints.pop()
            pad = "\t" * (depth[done.name] + 1)
            for end in done.end_sites:
                buf.write(f"{pad}End Site\n{pad}{{\n{pad}\tOFFSET {' '.join(map(number, end))}\n")
                buf.write(f"{pad}}}\n")
            buf.write("\t" * depth[done.name] + "}\n")

    for joint in joints:
        close(joint.parent)
        depth[joint.name] = depth[joint.parent] + 1
        pad = "\t" * depth[joint.name]
        buf.write(f"{pad}{'ROOT' if joint.parent is None else 'JOINT'} {joint.name}\n{pad}{{\n")
        buf.write(f"{pad}\tOFFSET {' '.join(map(number, joint.offset))}\n")
        buf.write(f"{pad}\tCHANNELS {len(joint.channels)}")
        buf.write("".join(f" {c}" for c in joint.channels) + "\n")
        open_joints.append(by_name[joint.name])
    close(None)
    buf.write(f"MOTION\nFrames: {len(table)}\nFrame Time: {number(float(frame_time))}\n")
    for row in table:
        buf.write(" ".join(map(number, row)) + "\n")
    return write_text(path, buf.getvalue(), overwrite=overwrite)
