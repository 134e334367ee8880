"""Rigid transforms a user gives us (a tool offset X_EH), checked to be rigid.

Drake's ``RigidTransform(matrix)`` does not check its argument in a release build:
``np.diag([2, 2, 2, 1])`` becomes a "rotation" that scales by 2, and a bottom row
``[1, 1, 1, 1]`` is dropped without a word. :func:`rigid_transform` refuses both,
and a translation no tool has.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix

from drake_collab.exceptions import InvalidInputError

__all__ = ["MAX_TOOL_OFFSET", "ROTATION_TOLERANCE", "rigid_transform"]

# A tool offset (the demonstrated wrist frame H in the end-effector frame E) is
# centimetres to decimetres; one longer than this [m] is a wrong number.
MAX_TOOL_OFFSET = 5.0
# |RᵀR − I| and |det R − 1| allowed (rounding of a matrix typed or computed elsewhere).
ROTATION_TOLERANCE = 1e-6


def rigid_transform(
    value: RigidTransform | npt.ArrayLike,
    *,
    what: str = "tool_offset",
    max_translation: float | None = MAX_TOOL_OFFSET,
) -> RigidTransform:
    """``value`` (a ``RigidTransform`` or a 4×4 homogeneous matrix) as a checked RigidTransform.

    Args:
        value: the transform; its rotation must be orthonormal with det +1 (to
            :data:`ROTATION_TOLERANCE`), its bottom row [0, 0, 0, 1], all finite.
        what: its name in messages.
        max_translation: the longest translation accepted [m] (None: any finite one).

    Raises:
        InvalidInputError: naming what is wrong and the number.
    """
    if isinstance(value, RigidTransform):
        matrix = np.asarray(value.GetAsMatrix4(), dtype=float)
    else:
        try:
            matrix = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"{what} must be a RigidTransform or a 4×4 homogeneous matrix, got "
                f"{type(value).__name__}"
            ) from None
        if matrix.shape != (4, 4):
            raise InvalidInputError(
                f"{what} must be a RigidTransform or a 4×4 homogeneous matrix, got shape "
                f"{matrix.shape}"
            )
    if not np.all(np.isfinite(matrix)):
        raise InvalidInputError(f"{what} must be finite, got {matrix.tolist()}")
    bottom = matrix[3]
    if np.max(np.abs(bottom - [0.0, 0.0, 0.0, 1.0])) > ROTATION_TOLERANCE:
        raise InvalidInputError(
            f"{what}: the bottom row of a rigid transform is [0, 0, 0, 1], got "
            f"[{', '.join(f'{v:g}' for v in bottom)}]"
        )
    R = matrix[:3, :3]
    orthogonality = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if orthogonality > ROTATION_TOLERANCE:
        raise InvalidInputError(
            f"{what}: its rotation part is not orthonormal (|RᵀR − I| up to {orthogonality:.3g}; "
            f"the singular values are {', '.join(f'{s:.6g}' for s in np.linalg.svd(R)[1])}): a "
            "rigid transform neither scales nor shears"
        )
    if np.linalg.det(R) < 0:
        raise InvalidInputError(
            f"{what}: its rotation part has det −1 (a reflection, not a rotation)"
        )
    p = matrix[:3, 3]
    biggest = float(np.max(np.abs(p)))
    length = biggest * float(np.linalg.norm(p / biggest)) if biggest > 0 else 0.0  # no overflow
    if max_translation is not None and length > max_translation:
        raise InvalidInputError(
            f"{what}: translation [{', '.join(f'{v:g}' for v in p)}] m is {length:.4g} m long; "
            f"a tool offset is at most {max_translation:g} m (lengths are in metres)"
        )
    return RigidTransform(RotationMatrix(R), p)
