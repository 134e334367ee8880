"""Defects real recordings carry: copied tracks and speed spikes (found, and spikes repaired).

* Copied tracks: two bodies whose positions differ by a constant (zero for a byte
  copy of a file) and whose orientations, when both have one, by a constant
  rotation, to :data:`COPY_TOLERANCE`. Tracking noise (10 µm and more) keeps two
  real bodies apart even when they move together; bodies that do not move at all
  (less than :data:`MIN_MOTION`) are never called copies.
* Speed spikes: frame-to-frame steps faster than a limit (e.g. the hands at
  15–23 m/s at the end of a T-pose transition, a root that jumps for 50 frames
  when a skeleton solve fails). A run of fast steps that starts at the first
  frame or ends at the last is cut off (there is nothing on its other side to
  interpolate to); a run inside the take is interpolated across (linear in
  position, slerp in orientation) between its last good frame before and its
  first good frame after. Runs fewer than :data:`MERGE_STEPS` good steps apart are
  one run, and so are a jump away and a fast step back (the position returns to
  within half the jump) up to :data:`MAX_PLATEAU` later: the frames between are
  the glitch. Any other single fast step inside the take is a jump between two
  good stretches: no frame lies across it, so it is reported and left.
* Held frames: a frame that repeats the one before it exactly, in every coordinate
  of every track at once, inside a take that moves (runs of at most
  :data:`MAX_HELD` such frames). Tracking noise (10 µm and more) never repeats a
  body's pose to the last digit, let alone every body's: the system dropped the
  frame and the export filled it by holding the last one. The step after it then
  carries two frames' motion at twice the speed (the KTH sample holds 76 of its
  801 frames). :func:`held_frames` finds them; they are interpolated like a spike.

Units: s, m, m/s; frames are 0-based sample indices of the track.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from drake_collab.exceptions import InvalidInputError
from drake_collab.motion.trajectory import Trajectory

__all__ = [
    "COPY_TOLERANCE",
    "MAX_HELD",
    "MAX_PLATEAU",
    "MERGE_STEPS",
    "MIN_MOTION",
    "SPIKE_FLOOR",
    "Copy",
    "Spike",
    "copied_tracks",
    "demo_tracks",
    "held_frames",
    "repaired",
    "speed_spikes",
]

# Positions [m] (and orientations [rad]) that differ by a constant to within this are copies.
COPY_TOLERANCE = 1e-6
# A track that moves less than this [m] (largest side of its box) is never a copy.
MIN_MOTION = 1e-3
# A step shorter than this [m] is not a spike, however short its time step: at kHz
# rates a millimetre of jitter is metres per second.
SPIKE_FLOOR = 0.005
# Runs of fast steps with fewer good steps than this between them are one run.
MERGE_STEPS = 3
# A fast step that undoes the run before it (within this time [s]) ends that run.
MAX_PLATEAU = 2.0
# Longer runs of exact repeats than this [frames] are a body at rest (or a frozen
# export), not dropped frames.
MAX_HELD = 3


@dataclass(frozen=True)
class Copy:
    """Two tracks identical up to a constant: ``b`` = ``a`` + ``offset`` [m]."""

    a: str
    b: str
    offset: tuple[float, float, float]

    @property
    def exact(self) -> bool:
        """The positions are the same numbers (a byte copy), not just a constant apart."""
        return self.offset == (0.0, 0.0, 0.0)

    def describe(self) -> str:
        """E.g. "'giver/RHand' and 'giver/LHand' are identical"."""
        if self.exact:
            return f"{self.a!r} and {self.b!r} are identical"
        x, y, z = self.offset
        return (
            f"{self.a!r} and {self.b!r} are identical up to a constant offset "
            f"({x:.4g}, {y:.4g}, {z:.4g}) m"
        )


@dataclass(frozen=True)
class Spike:
    """A run of steps faster than the limit and the frames it makes suspect.

    Attributes:
        first, last: the suspect frames (inclusive, 0-based): for ``kind`` "start"
            frames 0..last, "end" first..N-1, "inside" the frames between the last
            good frame before (first - 1) and the first good one after (last + 1),
            "jump" the frame right after the one fast step (nothing to repair).
        kind: "start", "end", "inside", "jump" or "all" (every step is fast).
        peak: the fastest step [m/s].
    """

    first: int
    last: int
    kind: str
    peak: float


def speed_spikes(
    times: np.ndarray, positions: np.ndarray, max_speed: float, *, floor: float = SPIKE_FLOOR
) -> list[Spike]:
    """The runs of frame-to-frame steps faster than ``max_speed`` [m/s] (see the module).

    ``times`` (N,) [s] and ``positions`` (N, 3) [m] are one track's samples; steps
    shorter than ``floor`` [m] are never spikes.
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(positions, dtype=float)
    if len(t) < 2:
        return []
    distance = np.linalg.norm(np.diff(p, axis=0), axis=1)
    speed = distance / np.diff(t)
    fast = (speed > max_speed) & (distance > floor)
    steps = len(speed)
    runs: list[list[int]] = []
    for step in np.flatnonzero(fast).tolist():
        if runs and step - runs[-1][1] <= MERGE_STEPS:
            runs[-1][1] = step
        else:
            runs.append([step, step])
    # A jump away and a run back (a marker swap, a failed solve): the stretch between
    # them is the glitch.
    paired: list[list[int]] = []
    for run in runs:
        if paired and t[run[0]] - t[paired[-1][1] + 1] <= MAX_PLATEAU:
            out = p[paired[-1][1] + 1] - p[paired[-1][0]]
            back = p[run[1] + 1] - p[run[0]]
            if np.linalg.norm(out + back) < 0.5 * min(np.linalg.norm(out), np.linalg.norm(back)):
                paired[-1][1] = run[1]
                continue
        paired.append(run)
    runs = paired
    spikes = []
    for i, j in runs:
        peak = float(speed[i : j + 1].max())
        if i == 0 and j == steps - 1:
            spikes.append(Spike(0, steps, "all", peak))
        elif i == 0:
            spikes.append(Spike(0, j, "start", peak))
        elif j == steps - 1:
            spikes.append(Spike(i + 1, steps, "end", peak))
        elif j > i:
            spikes.append(Spike(i + 1, j, "inside", peak))
        else:
            spikes.append(Spike(i + 1, i + 1, "jump", peak))
    return spikes


def held_frames(tracks: Mapping[str, Trajectory]) -> np.ndarray:
    """(k,) the frames (0-based, ascending) that repeat the frame before exactly in every
    one of ``tracks`` (all of one length), in runs of at most :data:`MAX_HELD` frames
    with motion on both sides (see the module). Tracks that never move are left out of
    the comparison; with no moving track there are none."""
    moving = [t for t in tracks.values() if _moves(t)]
    if not moving:
        return np.zeros(0, dtype=int)
    n = moving[0].num_frames
    if any(t.num_frames != n for t in moving):
        raise InvalidInputError(
            "held frames are found across tracks of one length, got "
            + ", ".join(sorted({str(t.num_frames) for t in moving}))
            + " frames"
        )
    repeat = np.ones(max(n - 1, 0), dtype=bool)  # step k: frame k + 1 repeats frame k
    for track in moving:
        repeat &= np.all(np.diff(track.positions, axis=0) == 0.0, axis=1)
        if track.quaternions is not None:
            repeat &= np.all(np.diff(track.quaternions, axis=0) == 0.0, axis=1)
    held: list[int] = []
    k = 0
    while k < len(repeat):
        if not repeat[k]:
            k += 1
            continue
        end = k
        while end + 1 < len(repeat) and repeat[end + 1]:
            end += 1
        # Steps k..end repeat: frames k + 1 .. end + 1 are copies of frame k. A run at
        # either end of the take has no motion on that side: the body was at rest.
        if end - k + 1 <= MAX_HELD and k > 0 and end + 1 < len(repeat):
            held.extend(range(k + 1, end + 2))
        k = end + 1
    return np.asarray(held, dtype=int)


def _moves(traj: Trajectory) -> bool:
    return bool(np.max(np.ptp(traj.positions, axis=0)) >= MIN_MOTION)


def _copy(a: Trajectory, b: Trajectory) -> tuple[float, float, float] | None:
    """The constant offset b − a [m] when ``b`` is ``a`` moved by a constant, else None."""
    if a.num_frames != b.num_frames:
        return None
    d = b.positions - a.positions
    offset = d[0]
    if np.max(np.abs(d - offset)) > COPY_TOLERANCE:
        return None
    if a.quaternions is not None and b.quaternions is not None:
        relative = a.rotations().inv() * b.rotations()
        if np.max((relative * relative[0].inv()).magnitude()) > COPY_TOLERANCE:
            return None
    return (float(offset[0]), float(offset[1]), float(offset[2]))


def copied_tracks(tracks: Mapping[str, Trajectory]) -> list[Copy]:
    """Every pair of tracks (on the same frames) identical up to a constant, in input order."""
    moving = [(name, traj) for name, traj in tracks.items() if _moves(traj)]
    found = []
    for k, (name_a, a) in enumerate(moving):
        start = a.positions - a.positions[0]
        for name_b, b in moving[k + 1 :]:
            if b.num_frames != a.num_frames:
                continue
            # The cheap test first: the motions from the first frame on must agree.
            if np.max(np.abs(b.positions - b.positions[0] - start)) > 2 * COPY_TOLERANCE:
                continue
            offset = _copy(a, b)
            if offset is not None:
                found.append(Copy(name_a, name_b, offset))
    return found


def _same(a: Trajectory, b: Trajectory) -> bool:
    if a is b:
        return True
    if a.num_frames != b.num_frames or not np.array_equal(a.positions, b.positions):
        return False
    if a.quaternions is None or b.quaternions is None:
        return a.quaternions is None and b.quaternions is None
    return bool(np.array_equal(a.quaternions, b.quaternions))


def demo_tracks(demo: object) -> tuple[dict[str, Trajectory], dict[str, str]]:
    """A demo's tracks by name, each once, and which of them are its two parts.

    Returns (name → Trajectory, part → name). A part that is one of the demo's
    bodies (the KTH robot part is the body ``"giver/RHand"``) goes by that body's
    name; otherwise by the name the metadata gives it (``robot_body``, e.g. a Motive
    rigid body, or ``robot_marker``), else ``"human"`` or ``"robot"``.
    """
    bodies: Mapping[str, Trajectory] = getattr(demo, "bodies", None) or {}
    metadata: Mapping[str, object] = getattr(demo, "metadata", None) or {}
    tracks = dict(bodies)
    parts = {}
    for part in ("human", "robot"):
        traj: Trajectory = getattr(demo, part)
        named = metadata.get(f"{part}_body", metadata.get(f"{part}_marker"))
        if isinstance(named, str) and named in bodies and _same(traj, bodies[named]):
            parts[part] = named
            continue
        same = [name for name, body in bodies.items() if _same(traj, body)]
        if len(same) == 1:
            parts[part] = same[0]
            continue
        label = named if isinstance(named, str) and named and named not in tracks else part
        parts[part] = label
        tracks[label] = traj
    return tracks, parts


def repaired(traj: Trajectory, suspect: np.ndarray) -> Trajectory:
    """``traj`` with the ``suspect`` frames (a boolean mask) interpolated from the others."""
    good = ~np.asarray(suspect, dtype=bool)
    if good.all():
        return traj
    if good.sum() < 2 or not good[0] or not good[-1]:
        raise InvalidInputError(
            "interpolating across frames needs a good frame before and after them"
        )
    q = None if traj.quaternions is None else traj.quaternions[good]
    return Trajectory(traj.times[good], traj.positions[good], q).resample_at(traj.times)
