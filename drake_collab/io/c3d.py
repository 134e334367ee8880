"""C3D motion-capture files (marker positions) through the optional ``ezc3d`` package.

C3D stores 3-D points only, so every trajectory is position-only. Invalid points
(negative residual or NaN coordinates, i.e. occlusions) are dropped and the gaps
filled up to ``max_gap`` like Motive occlusions. C3D files from most systems are
already Z-up; pass ``y_up=True`` for a Y-up file to apply the Motive conversion
C = Rx(+90°).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from drake_collab.exceptions import DataFormatError, GapTooLongError, InvalidInputError
from drake_collab.trajectory import Trajectory

__all__ = ["load_c3d"]

C3D_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}


def _import_ezc3d():
    try:
        import ezc3d
    except ImportError:
        raise ImportError(
            "reading C3D files needs the optional package ezc3d: "
            "pip install drake-collab[c3d]  (or: pip install ezc3d)"
        ) from None
    return ezc3d


def _parameter(params, group: str, name: str, path):
    try:
        return params[group][name]["value"]
    except KeyError:
        raise DataFormatError(f"missing parameter {group}:{name}", path=path) from None


def load_c3d(
    path,
    markers: Iterable[str] | str | None = None,
    *,
    max_gap: float = 0.1,
    y_up: bool = False,
) -> dict[str, Trajectory]:
    """Load marker trajectories [m] from a C3D file.

    Args:
        path: the ``.c3d`` file.
        markers: labels to load (default: every marker that is ever valid).
        max_gap: longest occlusion to fill [s]; longer ones raise GapTooLongError.
        y_up: the file is Y-up; convert to Z-up with p_Z = (x, −z, y).

    Times are k / POINT:RATE [s] from the first frame in the file; lengths are
    converted from POINT:UNITS (m, cm, mm) to metres.
    """
    from drake_collab.io.motive import C_ZM

    ezc3d = _import_ezc3d()
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such C3D file: {path}")
    try:
        c3d = ezc3d.c3d(str(path))
    except Exception as e:  # ezc3d raises bare RuntimeError/IOError on bad files
        raise DataFormatError(f"not a readable C3D file ({e})", path=path) from None
    params = c3d["parameters"]
    labels = [str(s).strip() for s in _parameter(params, "POINT", "LABELS", path)]
    if "LABELS2" in params["POINT"]:
        labels += [str(s).strip() for s in params["POINT"]["LABELS2"]["value"]]
    units_value = _parameter(params, "POINT", "UNITS", path)
    units = str(units_value[0] if len(units_value) else "").strip().lower()
    if units not in C3D_UNITS:
        raise DataFormatError(
            f"POINT:UNITS {units!r} is not a length unit we know; expected m, cm or mm",
            path=path,
        )
    rate = float(np.asarray(_parameter(params, "POINT", "RATE", path)).ravel()[0])
    if not (np.isfinite(rate) and rate > 0):
        raise DataFormatError(f"POINT:RATE must be positive, got {rate!r}", path=path)

    points = np.asarray(c3d["data"]["points"], dtype=float)  # (4, n_points, n_frames)
    residuals = np.asarray(c3d["data"]["meta_points"]["residuals"], dtype=float)
    n_points, n_frames = points.shape[1], points.shape[2]
    labels = labels[:n_points]
    if len(labels) < n_points:
        labels += [f"point{k}" for k in range(len(labels), n_points)]
    index = {name: k for k, name in enumerate(labels)}
    if markers is None:
        wanted = labels
    else:
        wanted = [markers] if isinstance(markers, str) else list(markers)
        unknown = [m for m in wanted if m not in index]
        if unknown:
            raise InvalidInputError(
                f"{path}: no marker named {unknown}; available markers: {labels}"
            )

    times = np.arange(n_frames) / rate
    scale = C3D_UNITS[units]
    C = C_ZM if y_up else np.eye(3)
    out = {}
    for name in wanted:
        k = index[name]
        p = points[:3, k, :].T * scale
        valid = np.all(np.isfinite(p), axis=1) & ~(residuals[0, k, :] < 0)
        if not valid.any():
            if markers is None:
                continue  # a marker that is never seen carries no data
            raise DataFormatError(f"marker {name!r} is never valid", path=path)
        traj = Trajectory(times[valid], p[valid] @ C.T)
        try:
            out[name] = traj.fill_gaps(max_gap, rate_hz=rate)
        except GapTooLongError as e:
            raise GapTooLongError(f"marker {name!r}: occlusion {e}", path=path) from None
    return out
