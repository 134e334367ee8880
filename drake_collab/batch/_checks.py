"""Input checks shared by the batched solver's entry points (targets, per-frame postures)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from drake_collab.drake.ik import check_positions
from drake_collab.exceptions import InvalidInputError


def check_targets(
    p_targets: npt.ArrayLike, R_targets: npt.ArrayLike | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validated (B, 3) target positions [m] and (B, 3, 3) rotations or None."""
    p = check_positions(p_targets, name="p_targets", rows="B")
    if R_targets is None:
        return p, None
    R = np.asarray(R_targets, dtype=float)
    if R.shape != (p.shape[0], 3, 3):
        raise InvalidInputError(
            f"R_targets must have shape ({p.shape[0]}, 3, 3) or be None, got {R.shape}"
        )
    with np.errstate(invalid="ignore"):
        off = np.abs(np.matmul(R.transpose(0, 2, 1), R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(np.where(np.isfinite(R), R, 0.0))
    bad = np.flatnonzero(~(off < 1e-6) | ~(det > 0))
    if len(bad):
        raise InvalidInputError(f"R_targets: frame {bad[0]} is not a rotation matrix")
    return p, R


def as_batch(x: npt.ArrayLike, B: int, n: int, what: str) -> np.ndarray:
    """``x`` (n,) or (B, n) [rad or m] as a finite (B, n) array (one row broadcast)."""
    x = np.asarray(x, dtype=float)
    if x.shape == (n,):
        x = np.broadcast_to(x, (B, n))
    if x.shape != (B, n):
        raise InvalidInputError(f"{what} must have shape ({B}, {n}) or ({n},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InvalidInputError(f"{what} contains NaN or infinite values")
    return x
