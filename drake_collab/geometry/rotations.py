"""Rotations in one place: quaternions ↔ matrices, the geodesic angle, Rz, angle wrapping.

Quaternions are (w, x, y, z), scalar first, as in Drake; rotation matrices R_AB
map B coordinates to A. Every array function is batched over leading axes:
quaternions (…, 4), matrices (…, 3, 3), angles (…).

The geodesic angle between two rotations is computed in the atan2 form
everywhere (:func:`rotation_angle`, :func:`quaternion_angle`,
:func:`matrix_angle`): θ = atan2(‖axis part‖, trace part) of the relative
rotation. It keeps full precision near 0 and near π, where the acos of the
trace or of a quaternion dot product loses half the digits (acos(1 − ε) ≈ √(2ε)).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from pydrake.math import RotationMatrix

from drake_collab.exceptions import InvalidInputError

__all__ = [
    "hamilton_product",
    "matrix_angle",
    "matrix_to_quaternion",
    "quaternion_angle",
    "quaternion_product",
    "quaternion_to_matrix",
    "rotation_angle",
    "rotation_vectors",
    "rz",
    "wrap_angle",
]

# A quaternion this close to unit norm is used as it is, so converting an
# already normalised one is bit-exact (the same rule as ``Trajectory``).
_UNIT_SLACK = 1e-14


def _quaternions(quaternions: npt.ArrayLike, name: str) -> np.ndarray:
    """(…, 4) finite, non-zero quaternions as floats; errors name the first bad row."""
    q = np.asarray(quaternions, dtype=float)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise InvalidInputError(f"{name} must have shape (..., 4) as (w, x, y, z), got {q.shape}")
    squared = np.einsum("...i,...i->...", q, q)
    bad = ~(np.isfinite(squared) & (squared > 1e-24))
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f" at index {index}" if index else ""
        raise InvalidInputError(
            f"{name}{where} is not a rotation: {q[index].tolist()} (zero or not finite)"
        )
    return q


def _matrices(R: npt.ArrayLike | RotationMatrix, name: str) -> np.ndarray:
    """(…, 3, 3) rotation matrices as floats (a Drake ``RotationMatrix`` becomes (3, 3))."""
    if isinstance(R, RotationMatrix):
        return np.asarray(R.matrix())
    M = np.asarray(R, dtype=float)
    if M.ndim < 2 or M.shape[-2:] != (3, 3):
        raise InvalidInputError(f"{name} must have shape (..., 3, 3), got {M.shape}")
    return M


def quaternion_to_matrix(quaternions: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices (…, 3, 3) of quaternions (…, 4) (w, x, y, z).

    Quaternions are normalised first (q and −q give the same matrix); rows
    already of unit norm (within 1e-14) are used as they are. The closed form
    of the unit quaternion agrees with scipy's and Drake's conversions to
    rounding (~1e-16).

    Raises:
        InvalidInputError: wrong shape, or a zero or non-finite quaternion.
    """
    q = _quaternions(quaternions, "quaternions")
    norms = np.linalg.norm(q, axis=-1, keepdims=True)
    off_unit = np.abs(norms - 1.0) > _UNIT_SLACK
    if off_unit.any():
        q = q / np.where(off_unit, norms, 1.0)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def matrix_to_quaternion(R: npt.ArrayLike | RotationMatrix) -> np.ndarray:
    """Unit quaternions (…, 4) (w, x, y, z) of rotation matrices (…, 3, 3).

    Shepperd's method: the largest of tr R and the diagonal picks the
    well-conditioned formula, as scipy's ``from_matrix`` does, so the sign is
    scipy's (that component positive; q and −q are the same rotation). For
    rotations only: unlike scipy, a matrix is not orthonormalised first (a
    non-rotation gives the quaternion of no particular rotation); a matrix that is
    not finite or whose determinant is not positive is refused. Measured: ~2× faster
    than scipy on 200 matrices, agreeing with it to ~1e-16.

    Raises:
        InvalidInputError: a matrix not finite, or with det ≤ 0 (a reflection).
    """
    M = _matrices(R, "R")
    with np.errstate(invalid="ignore"):  # (a NaN matrix: refused below)
        det = np.linalg.det(M)
    bad = ~(np.isfinite(det) & (det > 0))
    if np.any(bad):
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = f" at index {index}" if index else ""
        raise InvalidInputError(
            f"R{where} is not a rotation: det {float(det[index]):.3g} (not finite or ≤ 0)"
        )
    m = [[M[..., r, c] for c in range(3)] for r in range(3)]
    trace = m[0][0] + m[1][1] + m[2][2]
    # The four formulas, each well conditioned where its leading term is largest:
    # scipy's order of the decision (the diagonal first, then tr R) breaks ties.
    candidates = np.stack(
        [
            np.stack(
                [m[2][1] - m[1][2], 1 + 2 * m[0][0] - trace, m[1][0] + m[0][1], m[2][0] + m[0][2]],
                -1,
            ),
            np.stack(
                [m[0][2] - m[2][0], m[1][0] + m[0][1], 1 + 2 * m[1][1] - trace, m[2][1] + m[1][2]],
                -1,
            ),
            np.stack(
                [m[1][0] - m[0][1], m[2][0] + m[0][2], m[2][1] + m[1][2], 1 + 2 * m[2][2] - trace],
                -1,
            ),
            np.stack([1 + trace, m[2][1] - m[1][2], m[0][2] - m[2][0], m[1][0] - m[0][1]], -1),
        ],
        axis=-2,
    )
    choice = np.argmax(np.stack([m[0][0], m[1][1], m[2][2], trace], -1), axis=-1)
    q = np.take_along_axis(candidates, choice[..., None, None], axis=-2)[..., 0, :]
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_angle(R: npt.ArrayLike | RotationMatrix) -> np.ndarray:
    """Rotation angles [rad] in [0, π] of rotation matrices R (…, 3, 3): shape (…).

    θ = atan2(½‖vee(R − Rᵀ)‖, ½(tr R − 1)): the sine and cosine of θ, each
    taken where it is well conditioned.
    """
    A = _matrices(R, "R")
    s = np.sqrt(
        (A[..., 2, 1] - A[..., 1, 2]) ** 2
        + (A[..., 0, 2] - A[..., 2, 0]) ** 2
        + (A[..., 1, 0] - A[..., 0, 1]) ** 2
    )
    return np.arctan2(0.5 * s, 0.5 * (A[..., 0, 0] + A[..., 1, 1] + A[..., 2, 2] - 1.0))


def rotation_angle(
    R_a: npt.ArrayLike | RotationMatrix, R_b: npt.ArrayLike | RotationMatrix
) -> float | np.ndarray:
    """Geodesic angle [rad] in [0, π] between rotations R_a and R_b, accurate near 0 and π.

    Args:
        R_a, R_b: Drake ``RotationMatrix`` objects or arrays (3, 3) or (…, 3, 3)
            (broadcast against each other).

    Returns:
        The angle of R_aᵀ R_b (:func:`matrix_angle`): a float for two single
        rotations, else an array of the broadcast batch shape.
    """
    A = np.matmul(np.swapaxes(_matrices(R_a, "R_a"), -1, -2), _matrices(R_b, "R_b"))
    angle = matrix_angle(A)
    return float(angle) if angle.ndim == 0 else angle


def quaternion_angle(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> np.ndarray:
    """Geodesic angle [rad] in [0, π] between quaternions q_a and q_b (…, 4) (w, x, y, z).

    θ = 2·atan2(‖v‖, |w|) of the relative quaternion (w, v) = q_a* ⊗ q_b, so
    accurate near 0 and π; independent of the quaternions' signs and norms
    (both scale w and v alike). Inputs broadcast against each other.

    Raises:
        InvalidInputError: wrong shape, or a zero or non-finite quaternion.
    """
    aw, ax, ay, az = np.moveaxis(_quaternions(q_a, "q_a"), -1, 0)
    bw, bx, by, bz = np.moveaxis(_quaternions(q_b, "q_b"), -1, 0)
    w = aw * bw + ax * bx + ay * by + az * bz
    # v = w_a v_b − w_b v_a − v_a × v_b
    vx = aw * bx - bw * ax - (ay * bz - az * by)
    vy = aw * by - bw * ay - (az * bx - ax * bz)
    vz = aw * bz - bw * az - (ax * by - ay * bx)
    return 2.0 * np.arctan2(np.sqrt(vx * vx + vy * vy + vz * vz), np.abs(w))


def quaternion_product(q_a: npt.ArrayLike, q_b: npt.ArrayLike) -> np.ndarray:
    """Hamilton products q_a ⊗ q_b (…, 4) (w, x, y, z): the rotation R_a·R_b.

    No normalisation: the product of unit quaternions is unit to rounding. Inputs
    broadcast against each other (one rotation applied to a batch, say).

    Raises:
        InvalidInputError: wrong shape, or a zero or non-finite quaternion.
    """
    return hamilton_product(_quaternions(q_a, "q_a"), _quaternions(q_b, "q_b"))


def hamilton_product(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """:func:`quaternion_product` of float arrays known to hold quaternions, unchecked."""
    aw, ax, ay, az = q_a[..., 0], q_a[..., 1], q_a[..., 2], q_a[..., 3]
    bw, bx, by, bz = q_b[..., 0], q_b[..., 1], q_b[..., 2], q_b[..., 3]
    out = np.empty(np.broadcast_shapes(q_a.shape, q_b.shape))
    out[..., 0] = aw * bw - ax * bx - ay * by - az * bz
    out[..., 1] = aw * bx + ax * bw + ay * bz - az * by
    out[..., 2] = aw * by - ax * bz + ay * bw + az * bx
    out[..., 3] = aw * bz + ax * by - ay * bx + az * bw
    return out


def rotation_vectors(q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray:
    """log(R_a R_bᵀ) (N, 3) [rad] in the world frame, of unit quaternions (N, 4) (w, x, y, z).

    The vector part v and scalar w of q_a ⊗ q_b*, turned 2·atan2(‖v‖, |w|) about v
    (w ≥ 0 taken: the angle in [0, π], as :func:`quaternion_angle`). scipy's
    ``as_rotvec`` of the same to rounding, near no rotation and a half turn too, at a
    tenth of its time (measured on 200). Unchecked: for quaternions known to be unit.
    """
    conjugate = q_b * np.array([1.0, -1.0, -1.0, -1.0])
    relative = hamilton_product(q_a, conjugate)
    w, v = relative[:, 0], relative[:, 1:]
    norm = np.sqrt(np.einsum("ij,ij->i", v, v))
    angle = 2.0 * np.arctan2(norm, np.abs(w))
    # angle/‖v‖ → 2/|w| as v → 0 (no rotation: no direction needed).
    scale = np.where(norm > 0.0, angle / np.where(norm > 0.0, norm, 1.0), 2.0 / np.abs(w))
    return (np.where(w < 0.0, -scale, scale))[:, None] * v


def rz(yaw: npt.ArrayLike) -> np.ndarray:
    """Rotation matrices about z by ``yaw`` [rad]: (3, 3) for a scalar, (…, 3, 3) for (…)."""
    yaw = np.asarray(yaw, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return R


def wrap_angle(angle: float) -> float:
    """``angle`` [rad] wrapped to (−π, π]."""
    wrapped = math.remainder(float(angle), 2 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped
