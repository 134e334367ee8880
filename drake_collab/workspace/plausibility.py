"""Is this data what a person's hands do, in metres? Checks that catch unit mix-ups.

A recording in millimetres read as metres, or a workspace cloud in millimetres
beside a demonstration in metres, gives numbers that look fine and are wrong
(a human term of +1186, wrists "reached" at 0.75 mm height). These checks
compare data with what a person's wrist can do; each returns the list of
problems it found (empty when the data are plausible), warns with a
:class:`PlausibilityWarning` naming them, or raises :class:`InvalidInputError`
with ``strict=True``. Data that really are unusual (a giant's cell, a
simulation in another scale) pass with the caller's ``check_plausible=False``.

The limits, all in metres (cell frame W or demonstration frame D, z up):

* a wrist's height: :data:`WRIST_HEIGHT_RANGE` (−0.5 … 2.5 m);
* a demonstration's extent (largest side of the box around both parts'
  positions): :data:`DEMO_EXTENT_RANGE` (1 cm … 5 m); the time between its
  frames (median, in seconds): :data:`FRAME_STEP_RANGE` (10 µs … 10 s);
* a workspace cloud's extent along every coordinate it uses:
  :data:`WORKSPACE_EXTENT_RANGE` (1 cm … 20 m);
* the workspace cloud and the demonstration on one scale: their characteristic
  lengths (see :func:`characteristic_length`) within a factor
  :data:`MAX_SCALE_RATIO` (20) of each other — millimetres against metres is
  a factor 1000, centimetres 100, inches 39;
* a whole recording as a file reader converted it (every body and marker
  together): its characteristic length within :data:`RECORDING_LENGTH_RANGE`
  (5 mm … 20 m) — a take in millimetres read as metres spans kilometres, one in
  metres read as millimetres a few millimetres (:func:`check_recording_scale`,
  which names the factor that would fix it).

Real recordings carry other defects, which the readers warn about
(:func:`check_recording`, a :class:`PlausibilityWarning` for each kind):

* wrists faster than :data:`MAX_WRIST_SPEED` (5 m/s) from one frame to the next
  (the KTH handovers peak at 2.5–2.7 m/s), named with their frames;
  :func:`despiked_demo` cuts such runs off at the start and end of a take and
  interpolates across them inside it (see :mod:`drake_collab.motion.defects`);
* wrists turning faster than :data:`MAX_WRIST_TURN` (20 rad/s, 1146°/s) from one
  frame to the next (the KTH sample's giver turns at 2050°/s over frames 305–306, a
  three-frame tracking glitch: no arm follows that at the recorded speed;
  ``CollaborativeDemo.smoothed`` does);
* held frames: frames that repeat the one before exactly in every track, which
  a system that drops frames and an export that holds the last one leave (the
  KTH sample holds 76 of its 801); :func:`despiked_demo` interpolates them;
* tracks identical to another's, or identical up to a constant offset (a file
  copied over another);
* a skeleton whose height is off for a person (:data:`PERSON_HEIGHT_RANGE`,
  1.4 … 2.1 m), named with the scale that would make it
  :data:`TYPICAL_HEIGHT` (1.7 m). A reader that knows the height passes it
  (a BVH skeleton's rest pose); otherwise it is estimated from the arms: upper
  arm + forearm (shoulder to elbow to wrist joint) is :data:`ARM_FRACTION`
  (0.30) of the height — the KTH sample's two people and the Motive 1.25
  skeleton in ``../shared/realdata`` have 0.48–0.50 m, so 1.61–1.65 m.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from drake_collab.exceptions import InvalidInputError, PlausibilityWarning, shown
from drake_collab.motion.defects import (
    copied_tracks,
    demo_tracks,
    held_frames,
    repaired,
    speed_spikes,
)
from drake_collab.motion.demo import MIN_FRAMES, CollaborativeDemo
from drake_collab.motion.segments import segment_key

__all__ = [
    "ARM_FRACTION",
    "DEMO_EXTENT_RANGE",
    "FRAME_STEP_RANGE",
    "MAX_SCALE_RATIO",
    "MAX_WRIST_SPEED",
    "MAX_WRIST_TURN",
    "PERSON_HEIGHT_RANGE",
    "TYPICAL_HEIGHT",
    "RECORDING_LENGTH_RANGE",
    "WORKSPACE_EXTENT_RANGE",
    "WRIST_HEIGHT_RANGE",
    "PlausibilityWarning",
    "characteristic_length",
    "check_copies",
    "check_demo",
    "check_held_frames",
    "check_recording",
    "check_recording_scale",
    "check_scale",
    "check_statures",
    "check_workspace_points",
    "check_wrist_speeds",
    "despiked_demo",
    "estimated_statures",
]

WRIST_HEIGHT_RANGE = (-0.5, 2.5)
DEMO_EXTENT_RANGE = (0.01, 5.0)
WORKSPACE_EXTENT_RANGE = (0.01, 20.0)
MAX_SCALE_RATIO = 20.0
MAX_WRIST_SPEED = 5.0
MAX_WRIST_TURN = 20.0  # [rad/s]
PERSON_HEIGHT_RANGE = (1.4, 2.1)
TYPICAL_HEIGHT = 1.7
ARM_FRACTION = 0.30
RECORDING_LENGTH_RANGE = (0.005, 20.0)
FRAME_STEP_RANGE = (1e-5, 10.0)
# Metres per unit of the units a recording may be in, to name the factor that fixes one.
_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}

_AXES = "xyz"
_DEFAULT_HINT = "pass check_plausible=False if the data really are like this"


def _report(problems: list[str], *, what: str, strict: bool, hint: str) -> list[str]:
    if problems:
        message = f"{what}: {'; '.join(problems)} (wrong units?); {hint}"
        if strict:
            raise InvalidInputError(message)
        warnings.warn(message, PlausibilityWarning, stacklevel=3)
    return problems


def _positions(name: str, value: npt.ArrayLike, *, width: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numeric positions [m]") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] not in width or len(arr) == 0:
        raise InvalidInputError(
            f"{name} must have shape (N, {' or '.join(map(str, width))}) [m], got {arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite")
    return arr


def _demo_positions(demo: Any) -> np.ndarray:
    """Both parts' positions (2N, 3) of a CollaborativeDemo, or an array as given."""
    if hasattr(demo, "human") and hasattr(demo, "robot"):
        return np.vstack([demo.human.positions, demo.robot.positions]).astype(float)
    return _positions("demo positions", demo, width=(3,))


def characteristic_length(workspace: Any) -> float:
    """One length [m] that says in which units ``workspace`` is: max(extent, RMS norm).

    Args:
        workspace: positions (N, 2|3) [m], or a fitted Gaussian mixture with
            ``weights_`` (K,), ``means_`` (K, d) [m], ``covariances_`` (K, d, d) [m²]
            (a :class:`~drake_collab.HumanWorkspaceModel`).

    The extent is the largest side of the box around the points (for a mixture:
    4 standard deviations of its total covariance, the ±2σ box); the RMS norm is
    the root-mean-square distance from the origin. Both scale with the unit; the
    maximum of the two is not fooled by a cloud far from the origin or one
    around it.
    """
    if hasattr(workspace, "means_") and hasattr(workspace, "covariances_"):
        weights = np.asarray(workspace.weights_, dtype=float)
        means = np.asarray(workspace.means_, dtype=float)
        covariances = np.asarray(workspace.covariances_, dtype=float)
        mean = weights @ means
        offsets = means - mean
        total = np.einsum("k,kij->ij", weights, covariances) + np.einsum(
            "k,ki,kj->ij", weights, offsets, offsets
        )
        extent = 4.0 * float(np.sqrt(np.max(np.diag(total))))
        rms = float(np.sqrt(mean @ mean + np.trace(total)))
        return max(extent, rms)
    points = _positions("workspace points", workspace, width=(2, 3))
    return _length_of(points)


def _length_of(points: np.ndarray) -> float:
    """max(extent, RMS norm) [m] of finite points (N, d), without overflow (1e200 m stays 1e200)."""
    biggest = float(np.max(np.abs(points))) if points.size else 0.0
    if biggest == 0.0:
        return 0.0
    scaled = points / biggest
    extent = float(np.max(np.ptp(scaled, axis=0)))
    rms = float(np.sqrt(np.mean(np.sum(scaled * scaled, axis=1))))
    return biggest * max(extent, rms)


def check_workspace_points(
    points: npt.ArrayLike, *, strict: bool = False, hint: str = _DEFAULT_HINT
) -> list[str]:
    """Check that hand positions (N, 2|3) [m] spread like a person's in a cell.

    Every coordinate's extent must lie in :data:`WORKSPACE_EXTENT_RANGE`
    (1 cm … 20 m). Returns the problems found; warns
    (:class:`PlausibilityWarning`) or, with ``strict``, raises
    :class:`InvalidInputError`. ``hint`` ends the message: how to say "I mean it".
    """
    P = _positions("workspace points", points, width=(2, 3))
    lo, hi = WORKSPACE_EXTENT_RANGE
    problems = []
    for axis, extent in zip(_AXES, np.ptp(P, axis=0), strict=False):
        if extent > hi:
            problems.append(f"they spread {extent:.4g} m along {axis}, more than a cell ({hi} m)")
        elif extent < lo:
            problems.append(f"they spread only {extent:.3g} m along {axis} (less than {lo} m)")
    return _report(problems, what="workspace points", strict=strict, hint=hint)


def check_demo(
    demo: Any,
    *,
    z_offset: float = 0.0,
    strict: bool = False,
    hint: str = _DEFAULT_HINT,
) -> list[str]:
    """Check that a demonstration's wrists move like a person's, in metres.

    Args:
        demo: a :class:`~drake_collab.CollaborativeDemo` (both parts are checked)
            or positions (N, 3) [m].
        z_offset: added to every height before the check [m], as in
            ``demo.transformed(theta, z_offset=...)``.
        strict: raise :class:`InvalidInputError` instead of warning.
        hint: ends the message: how to say "I mean it".

    Heights must lie in :data:`WRIST_HEIGHT_RANGE` (−0.5 … 2.5 m), the largest
    side of the box around all positions in :data:`DEMO_EXTENT_RANGE`
    (1 cm … 5 m), and a demo's median frame step in :data:`FRAME_STEP_RANGE`
    (10 µs … 10 s). Returns the problems found.
    """
    p = _demo_positions(demo)
    if not np.isfinite(z_offset):
        raise InvalidInputError(f"z_offset must be finite [m], got {shown(z_offset)}")
    heights = p[:, 2] + float(z_offset)
    problems = []
    lo, hi = WRIST_HEIGHT_RANGE
    if heights.min() < lo or heights.max() > hi:
        problems.append(
            f"wrist heights span [{heights.min():.4g}, {heights.max():.4g}] m, "
            f"outside a person's [{lo}, {hi}] m"
        )
    extent = float(np.max(np.ptp(p, axis=0)))
    lo, hi = DEMO_EXTENT_RANGE
    if extent > hi:
        problems.append(f"the wrists move over {extent:.4g} m, more than a person does ({hi} m)")
    elif extent < lo:
        problems.append(f"the wrists move over only {extent:.3g} m (less than {lo} m)")
    times = getattr(demo, "times", None)
    if times is not None and len(times) > 1:
        step = float(np.median(np.diff(np.asarray(times, dtype=float))))
        lo, hi = FRAME_STEP_RANGE
        if not lo <= step <= hi:
            problems.append(
                f"its frames are {step:.3g} s apart (median), outside [{lo:g}, {hi:g}] s: are "
                "its times in seconds?"
            )
    name = getattr(demo, "name", "")
    what = f"demonstration {name!r}" if name else "demonstration"
    return _report(problems, what=what, strict=strict, hint=hint)


def check_scale(
    workspace: Any,
    demo: Any,
    *,
    max_ratio: float = MAX_SCALE_RATIO,
    strict: bool = False,
    hint: str = _DEFAULT_HINT,
) -> list[str]:
    """Check that a workspace cloud (or model) and a demonstration are in the same units.

    Args:
        workspace: hand positions (N, 2|3) [m] or a fitted mixture
            (:class:`~drake_collab.HumanWorkspaceModel`).
        demo: a :class:`~drake_collab.CollaborativeDemo` or positions (N, 3) [m].
        max_ratio: the largest accepted ratio of the two characteristic lengths
            (:func:`characteristic_length`), either way round.
        strict: raise :class:`InvalidInputError` instead of warning.
        hint: ends the message: how to say "I mean it".

    Returns the problems found (at most one). A density of the user's own without
    ``means_`` and ``covariances_`` (or one not fitted yet) is not checked.
    """
    max_ratio = float(max_ratio)
    if not (np.isfinite(max_ratio) and max_ratio > 1.0):
        raise InvalidInputError(f"max_ratio must be a finite number > 1, got {shown(max_ratio)}")
    if hasattr(workspace, "log_density") and not hasattr(workspace, "means_"):
        return []
    length_ws = characteristic_length(workspace)
    length_demo = characteristic_length(_demo_positions(demo))
    problems = []
    small, large = sorted((length_ws, length_demo))
    # The factor between them; inf when one is 0 or their ratio overflows (1e200 m).
    with np.errstate(over="ignore", divide="ignore"):
        factor = float(np.float64(large) / np.float64(small)) if small > 0 else np.inf
    if not factor <= max_ratio:
        problems.append(
            f"the workspace's characteristic length is {length_ws:.4g} m and the "
            f"demonstration's {length_demo:.4g} m, a factor {factor:.3g} "
            f"apart (more than {max_ratio:g}): are both in metres?"
        )
    return _report(problems, what="workspace and demonstration scales", strict=strict, hint=hint)


# -- defects of real recordings -----------------------------------------------------------------

_DESPIKE_HINT = (
    "pass despike=True (CLI: --despike) to cut such runs off at the start or end of the take "
    "and interpolate across those inside it, or check_plausible=False if the hands really "
    "move like this"
)
_TURN_HINT = (
    "smooth the take (CollaborativeDemo.smoothed, e.g. over 0.1 s) before placing a robot "
    "for it, or pass check_plausible=False if the hands really turn like this"
)
_HELD_HINT = (
    "pass despike=True (CLI: --despike) to interpolate them, or smooth the take "
    "(CollaborativeDemo.smoothed); check_plausible=False if the poses really repeat"
)


def _warn(problems: list[str], *, what: str, strict: bool, hint: str) -> list[str]:
    if problems:
        message = f"{what}: {'; '.join(problems)}; {hint}"
        if strict:
            raise InvalidInputError(message)
        warnings.warn(message, PlausibilityWarning, stacklevel=3)
    return problems


def _what(demo: Any, source: str | None) -> str:
    name = getattr(demo, "name", "")
    label = f"demonstration {name!r}" if name else "demonstration"
    return f"{source}: {label}" if source else label


def _frames(times: np.ndarray, first: int, last: int) -> str:
    if first == last:
        return f"frame {first} (t = {times[first]:.4g} s)"
    return f"frames {first}–{last} (t = {times[first]:.4g}–{times[last]:.4g} s)"


def _part_label(demo: Any, part: str) -> str:
    metadata = getattr(demo, "metadata", None) or {}
    body = metadata.get(f"{part}_body", metadata.get(f"{part}_marker"))
    return f"the {part} wrist ({body!r})" if isinstance(body, str) and body else f"the {part} wrist"


def _first_eight(items: list[str], what: str) -> str:
    """The first eight of ``items``, joined, and how many more ``what`` there are."""
    more = f" and {len(items) - 8} more {what}" if len(items) > 8 else ""
    return ", ".join(items[:8]) + more


def check_wrist_speeds(
    demo: Any,
    *,
    max_speed: float = MAX_WRIST_SPEED,
    max_turn: float = MAX_WRIST_TURN,
    strict: bool = False,
    hint: str = _DESPIKE_HINT,
    source: str | None = None,
) -> list[str]:
    """Check that neither wrist of a demonstration moves faster than ``max_speed`` [m/s]
    or turns faster than ``max_turn`` [rad/s].

    Speeds are frame-to-frame steps (see :func:`~drake_collab.motion.defects.speed_spikes`);
    each run of fast steps is named with its frames (0-based) and times [s], and so is
    each fast turn (position-only data have none). Returns the problems found; warns
    (:class:`PlausibilityWarning`) or, with ``strict``, raises
    :class:`InvalidInputError`. ``source`` (e.g. the file) starts the message.
    """
    limit = float(max_speed)
    if not (np.isfinite(limit) and limit > 0.0):
        raise InvalidInputError(f"max_speed must be positive and finite [m/s], got {max_speed!r}")
    turn_limit = float(max_turn)
    if not (np.isfinite(turn_limit) and turn_limit > 0.0):
        raise InvalidInputError(f"max_turn must be positive and finite [rad/s], got {max_turn!r}")
    problems = []
    turns = []
    t = demo.times
    for part in ("robot", "human"):
        spikes = speed_spikes(t, getattr(demo, part).positions, limit)
        if spikes:
            runs = _first_eight(
                [f"{_frames(t, s.first, s.last)} up to {s.peak:.3g} m/s" for s in spikes], "runs"
            )
            problems.append(
                f"{_part_label(demo, part)} moves faster than {limit:g} m/s, which people's "
                f"wrists hardly do, in {runs}"
            )
        rate = getattr(demo, part).step_turn_rates()
        fast: list[int] = [] if rate is None else np.flatnonzero(rate > turn_limit).tolist()
        if rate is not None and fast:
            steps = _first_eight(
                [f"{_frames(t, k, k + 1)} at {np.rad2deg(rate[k]):.0f}°/s"
                 for k in sorted(fast, key=lambda k: -rate[k])], "steps"
            )  # fmt: skip
            turns.append(
                f"{_part_label(demo, part)} turns faster than {np.rad2deg(turn_limit):.0f}°/s "
                f"({turn_limit:g} rad/s), which people's wrists hardly do (a tracking "
                f"glitch), in {steps}"
            )
    said = _warn(problems, what=_what(demo, source), strict=strict, hint=hint)
    return said + _warn(turns, what=_what(demo, source), strict=strict, hint=_TURN_HINT)


def check_held_frames(
    demo: Any,
    *,
    strict: bool = False,
    hint: str = _HELD_HINT,
    source: str | None = None,
) -> list[str]:
    """Check that no frame of a demonstration repeats the one before exactly in every
    track (its parts and bodies): dropped frames an export filled by holding the last
    (see :func:`~drake_collab.motion.defects.held_frames`). Returns the problems found."""
    tracks, _ = demo_tracks(demo)
    n = demo.num_frames
    held = held_frames({name: track for name, track in tracks.items() if track.num_frames == n})
    if not len(held):
        return []
    listed = ", ".join(str(int(k)) for k in held[:12]) + (", …" if len(held) > 12 else "")
    problem = (
        f"{len(held)} of {n} frames ({100 * len(held) / n:.1f} %) repeat the frame before "
        f"exactly in every track (frames {listed}): frames the recording dropped and its "
        "export held, so the step after each moves two frames' worth at twice the speed"
    )
    return _warn([problem], what=_what(demo, source), strict=strict, hint=hint)


def check_copies(
    demo: Any,
    *,
    strict: bool = False,
    hint: str = "was a file copied over another? pass check_plausible=False if this is right",
    source: str | None = None,
) -> list[str]:
    """Check that no two tracks of a demonstration (its parts and bodies) are copies.

    Copies are tracks identical, or identical up to a constant offset (see
    :func:`~drake_collab.motion.defects.copied_tracks`). Returns the problems found.
    """
    tracks, parts = demo_tracks(demo)
    copies = copied_tracks(tracks)
    if not copies:
        return []
    # Tracks that are all copies of each other are one group, named once.
    group = {name: name for c in copies for name in (c.a, c.b)}

    def root(name: str) -> str:
        while group[name] != name:
            name = group[name]
        return name

    for c in copies:
        group[root(c.b)] = root(c.a)
    groups: dict[str, list[str]] = {}
    for name in tracks:
        if name in group:
            groups.setdefault(root(name), []).append(name)
    said = []
    for members in groups.values():
        if len(members) == 2:
            said.append(next(c for c in copies if {c.a, c.b} == set(members)).describe())
        else:
            said.append(
                f"{len(members)} tracks are identical up to constant offsets: "
                + ", ".join(repr(m) for m in members[:8])
                + (f" and {len(members) - 8} more" if len(members) > 8 else "")
            )
    named = {name: part for part, name in parts.items()}
    involved = sorted({named[n] for n in group if n in named})
    which = f" (the {' and '.join(involved)} part{'s' if len(involved) > 1 else ''} among them)"
    problem = "tracks that are copies: " + "; ".join(said) + (which if involved else "")
    return _warn([problem], what=_what(demo, source), strict=strict, hint=hint)


def estimated_statures(
    bodies: Mapping[str, Any],
) -> dict[str, tuple[float, str]]:
    """Each person's height [m] estimated from their arm segments, with how it was estimated.

    Args:
        bodies: name → Trajectory or (N, 3) positions [m] (NaN rows are occlusions);
            names as :func:`~drake_collab.motion.segments.segment_key` reads them
            (``"giver/RUArm"``, ``"763:RFArm"``, ...).

    Returns person → (height, how), for each person with an upper arm, forearm and
    hand on one side: height = (upper arm + forearm) / :data:`ARM_FRACTION`, the
    lengths the median distances between consecutive segment origins (the mean of
    both sides when both are there).
    """
    people: dict[str, dict[str, np.ndarray]] = {}
    for name, value in bodies.items():
        key = segment_key(name)
        if key is None:
            continue
        positions = getattr(value, "positions", value)
        people.setdefault(key[0], {}).setdefault(key[1], np.asarray(positions, dtype=float))
    out = {}
    for person, segments in people.items():
        arms = []
        for side in "LR":
            names = [f"{side}{s}" for s in ("UArm", "FArm", "Hand")]
            if any(n not in segments for n in names):
                continue
            u, f, h = (segments[n] for n in names)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: never tracked together
                length = float(
                    np.nanmedian(np.linalg.norm(f - u, axis=1))
                    + np.nanmedian(np.linalg.norm(h - f, axis=1))
                )
            if np.isfinite(length):
                arms.append(length)
        if arms:
            arm = float(np.mean(arms))
            out[person] = (
                arm / ARM_FRACTION,
                f"estimated from its arms: upper arm + forearm {arm:.3g} m, about "
                f"{ARM_FRACTION:g} of a person's height",
            )
    return out


def check_statures(
    statures: Mapping[str, tuple[float, str]],
    *,
    strict: bool = False,
    hint: str = "wrong units? pass check_plausible=False if the skeleton really is this size",
    source: str | None = None,
    what: str = "skeleton",
) -> list[str]:
    """Check that each skeleton's height [m] is a person's (:data:`PERSON_HEIGHT_RANGE`).

    Args:
        statures: person → (height [m], how it was measured), e.g. from
            :func:`estimated_statures`.
        what: what the persons are called in the message.

    Each problem names the factor that would make the skeleton :data:`TYPICAL_HEIGHT`
    tall (e.g. a skeleton retargeted at 0.7 of adult size: × 1.43).
    """
    lo, hi = PERSON_HEIGHT_RANGE
    problems = []
    for person, (height, how) in statures.items():
        if not (np.isfinite(height) and height > 0.0):
            continue
        if not lo <= height <= hi:
            label = f"{what} {person!r}" if person else what
            problems.append(
                f"{label} is {height:.3g} m tall ({how}), outside a person's {lo:g}–{hi:g} m: "
                f"scaled by {TYPICAL_HEIGHT / height:.3g} it would be {TYPICAL_HEIGHT:g} m"
            )
    label = source if source else "recording"
    return _warn(problems, what=label, strict=strict, hint=hint)


def check_recording(
    demo: Any,
    *,
    statures: Mapping[str, tuple[float, str]] | None = None,
    max_speed: float = MAX_WRIST_SPEED,
    max_turn: float = MAX_WRIST_TURN,
    source: str | None = None,
) -> list[str]:
    """The checks of a freshly read recording, each kind one warning; returns all problems.

    Wrist speeds and turns (:func:`check_wrist_speeds`), held frames
    (:func:`check_held_frames`), copied tracks (:func:`check_copies`)
    and heights (:func:`check_statures`): those in ``statures`` (person → (height
    [m], how), from a reader that measures them) and, for every other person in the
    demo's bodies, :func:`estimated_statures`.
    """
    problems = check_wrist_speeds(demo, max_speed=max_speed, max_turn=max_turn, source=source)
    problems += check_held_frames(demo, source=source)
    problems += check_copies(demo, source=source)
    heights = dict(estimated_statures(getattr(demo, "bodies", None) or {}))
    heights.update(statures or {})
    problems += check_statures(heights, source=_what(demo, source))
    return problems


def _mark_held(demo: CollaborativeDemo, suspect: dict[str, np.ndarray]) -> list[str]:
    """Mark the demo's held frames suspect in both parts and every body (the system
    dropped the whole frame); what was marked, as a note."""
    n = demo.num_frames
    tracks, _ = demo_tracks(demo)
    held = held_frames({name: track for name, track in tracks.items() if track.num_frames == n})
    if not len(held):
        return []
    for name in ["human", "robot", *(b for b in demo.bodies if demo.bodies[b].num_frames == n)]:
        suspect.setdefault(name, np.zeros(n, dtype=bool))[held] = True
    listed = ", ".join(str(int(k)) for k in held[:12]) + (", …" if len(held) > 12 else "")
    return [
        f"{len(held)} held frames (each repeating the frame before in every track: "
        f"frames {listed}): interpolated in both parts and every body"
    ]


def despiked_demo(
    demo: CollaborativeDemo,
    *,
    max_speed: float = MAX_WRIST_SPEED,
    source: str | None = None,
) -> CollaborativeDemo:
    """The demo with its wrists' speed spikes and its held frames repaired, and one
    warning saying what was done.

    Each wrist's runs of steps faster than ``max_speed`` [m/s] (see
    :mod:`drake_collab.motion.defects`): a run at the start or end of the take is cut
    off (the whole demo is trimmed); a run inside is interpolated across in the part
    and in the bodies of the same person (``"<role>/..."`` with the role from
    ``metadata["<part>_role"]``), since a failed solve moves the whole skeleton. A
    single fast step between two good stretches is named and left. What was done is
    also stored as ``metadata["despiked"]`` (a list of sentences). Held frames
    (:func:`~drake_collab.motion.defects.held_frames`) are interpolated in both parts
    and every body. Raises
    InvalidInputError when fewer than two frames would be left.
    """
    limit = float(max_speed)
    if not (np.isfinite(limit) and limit > 0.0):
        raise InvalidInputError(f"max_speed must be positive and finite [m/s], got {max_speed!r}")
    t = demo.times
    n = demo.num_frames
    metadata = dict(demo.metadata or {})
    first, last = 0, n - 1
    suspect: dict[str, np.ndarray] = {}
    notes = []
    for part in ("robot", "human"):
        role = metadata.get(f"{part}_role")
        people = [b for b in demo.bodies if isinstance(role, str) and b.startswith(f"{role}/")]
        for spike in speed_spikes(t, getattr(demo, part).positions, limit):
            where = f"{_part_label(demo, part)}, {_frames(t, spike.first, spike.last)}"
            where += f" up to {spike.peak:.3g} m/s"
            if spike.kind == "all":
                raise InvalidInputError(
                    f"{_what(demo, source)}: {where}: every step is faster than {limit:g} m/s, "
                    "nothing to keep"
                )
            if spike.kind == "start":
                first = max(first, spike.last + 1)
                notes.append(f"{where}: cut off (at the start of the take)")
            elif spike.kind == "end":
                last = min(last, spike.first - 1)
                notes.append(f"{where}: cut off (at the end of the take)")
            elif spike.kind == "inside":
                for name in [part, *people]:
                    mask = suspect.setdefault(name, np.zeros(n, dtype=bool))
                    mask[spike.first : spike.last + 1] = True
                extra = f" and {len(people)} bodies of {role!r}" if people else ""
                notes.append(f"{where}: interpolated across in the {part} part{extra}")
            else:
                notes.append(
                    f"{where}: one fast step between two good stretches, left as it is "
                    "(nothing to interpolate across)"
                )
    notes += _mark_held(demo, suspect)
    if not notes:
        return demo
    if last - first + 1 < MIN_FRAMES:
        raise InvalidInputError(
            f"{_what(demo, source)}: despiking would leave {max(last - first + 1, 0)} frames: "
            + "; ".join(notes)
        )
    parts = {p: getattr(demo, p) for p in ("human", "robot")}
    bodies = dict(demo.bodies)
    for name, mask in suspect.items():
        if name in parts:
            parts[name] = repaired(parts[name], mask)
        else:
            bodies[name] = repaired(bodies[name], mask)
    metadata["despiked"] = [*list(metadata.get("despiked") or []), *notes]
    out = dataclasses.replace(
        demo, human=parts["human"], robot=parts["robot"], bodies=bodies, metadata=metadata
    )
    if first > 0 or last < n - 1:
        out = out.trim(float(t[first]), float(t[last]))
    warnings.warn(
        f"{_what(demo, source)}: despiked: " + "; ".join(notes), PlausibilityWarning, stacklevel=2
    )
    return out


def check_recording_scale(
    positions: npt.ArrayLike,
    *,
    units: str,
    what: str = "recording",
    strict: bool = False,
    hint: str = "",
) -> list[str]:
    """Check that a recording's positions, in metres from ``units``, have a person's scale.

    Args:
        positions: (N, 3) positions [m] after the reader's unit conversion, every
            body and marker of the file together; NaN rows (occlusions) are ignored.
        units: the unit the file declared (``"m"``, ``"cm"``, ``"mm"``, or its own
            spelling such as Motive's ``"Millimeters"``), for the message.
        what: the recording's name in the message (a file name, say).
        strict: raise :class:`InvalidInputError` instead of warning.
        hint: ends the message: how to give the right unit.

    The characteristic length (:func:`characteristic_length`: the larger of the
    extent and the RMS distance from the origin) must lie in
    :data:`RECORDING_LENGTH_RANGE` (5 mm … 20 m). Outside it, the message
    names the length and the factor to the nearest plausible unit (0.001:
    millimetres read as metres; 1000: metres read as millimetres). Returns the
    problems found (at most one).
    """
    arr = np.asarray(positions, dtype=float).reshape(-1, 3)
    arr = arr[np.all(np.isfinite(arr), axis=1)]
    if len(arr) == 0:
        return []
    length = _length_of(arr)
    lo, hi = RECORDING_LENGTH_RANGE
    if lo <= length <= hi:
        return []
    if length > hi:
        said = f"spans {length:.4g} m"
        limit = f"more than any capture volume ({hi:g} m)"
    else:
        said = f"spans only {length * 1e3:.3g} mm"
        limit = f"less than a person's hand moves ({lo * 1e3:g} mm)"
    problem = f"read as {units!r}, it {said}, {limit}"
    factor = _fixing_factor(length)
    if factor is not None:
        problem += f"; a factor {factor:g} would make it {length * factor:.3g} m"
    return _report([problem], what=what, strict=strict, hint=hint or _DEFAULT_HINT)


def _fixing_factor(length: float) -> float | None:
    """The ratio of two units (m, cm, mm) that brings ``length`` [m] nearest 1 m, if plausible."""
    if not (np.isfinite(length) and length > 0):
        return None
    lo, hi = RECORDING_LENGTH_RANGE
    ratios = {a / b for a in _UNITS.values() for b in _UNITS.values() if a != b}
    plausible = [r for r in ratios if lo <= length * r <= hi]
    if not plausible:
        return None
    return min(plausible, key=lambda r: abs(np.log(length * r)))
