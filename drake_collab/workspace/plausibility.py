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
  metres read as millimetres a few millimetres (:func:`check_recording`, which
  names the factor that would fix it).
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

from drake_collab.exceptions import InvalidInputError, PlausibilityWarning, shown

__all__ = [
    "DEMO_EXTENT_RANGE",
    "FRAME_STEP_RANGE",
    "MAX_SCALE_RATIO",
    "RECORDING_LENGTH_RANGE",
    "WORKSPACE_EXTENT_RANGE",
    "WRIST_HEIGHT_RANGE",
    "PlausibilityWarning",
    "characteristic_length",
    "check_demo",
    "check_recording",
    "check_scale",
    "check_workspace_points",
]

WRIST_HEIGHT_RANGE = (-0.5, 2.5)
DEMO_EXTENT_RANGE = (0.01, 5.0)
WORKSPACE_EXTENT_RANGE = (0.01, 20.0)
MAX_SCALE_RATIO = 20.0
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


def check_recording(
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
