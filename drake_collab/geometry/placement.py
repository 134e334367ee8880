"""The rigid floor-plane placement θ = (x, y, yaw) of a demonstration in the robot's cell.

A placement maps the demonstration frame D into the world frame W of the cell:
``X_WD = (Rz(yaw), (x, y, 0))``. Heights are never changed by a placement.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix

from drake_collab.exceptions import InvalidInputError, shown
from drake_collab.geometry.rotations import rz, wrap_angle

# wrap_angle lives in drake_collab.geometry.rotations; re-exported for existing imports.
__all__ = ["Placement", "PlacementBounds", "wrap_angle"]


@dataclass(frozen=True)
class Placement:
    """A floor-plane placement of the demonstration frame D in the world W.

    Args:
        x: translation of D's origin along W's x axis [m].
        y: translation of D's origin along W's y axis [m].
        yaw: rotation of D about W's z axis [rad].
    """

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    def __post_init__(self) -> None:
        for field in ("x", "y", "yaw"):
            value = getattr(self, field)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise InvalidInputError(
                    f"Placement.{field} must be a real number, got {shown(value)}"
                ) from None
            if not math.isfinite(value):
                raise InvalidInputError(f"Placement.{field} must be finite, got {shown(value)}")
            # Frozen dataclass: bypass __setattr__ to store the coerced float.
            object.__setattr__(self, field, value)

    def to_array(self) -> np.ndarray:
        """Return θ = (x [m], y [m], yaw [rad]) as a new (3,) float array."""
        return np.array([self.x, self.y, self.yaw], dtype=float)

    @classmethod
    def from_array(cls, a: npt.ArrayLike) -> Placement:
        """Build a placement from θ = (x [m], y [m], yaw [rad]), any length-3 array-like."""
        try:
            arr = np.asarray(a, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(
                f"placement must be numeric (x, y, yaw), got {shown(a)}"
            ) from None
        if arr.shape != (3,):
            raise InvalidInputError(
                f"placement must have shape (3,) = (x, y, yaw), got shape {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"placement must be finite, got {arr.tolist()}")
        return cls(float(arr[0]), float(arr[1]), float(arr[2]))

    @classmethod
    def coerce(cls, theta: Placement | npt.ArrayLike) -> Placement:
        """Return ``theta`` as a Placement: a Placement passes through, an array (3,) converts.

        ``theta``: a Placement or (x [m], y [m], yaw [rad]).
        """
        if isinstance(theta, Placement):
            return theta
        return cls.from_array(theta)

    def to_transform(self) -> RigidTransform:
        """Return X_WD = (Rz(yaw), (x, y, 0)), the pose of the demo frame D in the world W."""
        return RigidTransform(RotationMatrix(rz(self.yaw)), np.array([self.x, self.y, 0.0]))


def _interval(name: str, value: Iterable[float]) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"PlacementBounds.{name} must be a pair (lo, hi), got {shown(value)}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise InvalidInputError(
            f"PlacementBounds.{name} must be finite with lo < hi, got ({lo}, {hi})"
        )
    return lo, hi


@dataclass(frozen=True)
class PlacementBounds:
    """The search box of θ: x and y [m], yaw [rad].

    A yaw interval that spans the whole circle (width ≥ 2π) means yaw is free
    and is wrapped to (−π, π]; a narrower one is a hard bound.
    """

    x: tuple[float, float] = (-1.5, 1.5)
    y: tuple[float, float] = (-1.5, 1.5)
    yaw: tuple[float, float] = (-math.pi, math.pi)

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            object.__setattr__(self, name, _interval(name, getattr(self, name)))

    @property
    def yaw_is_free(self) -> bool:
        # 1e-4 rad of slack: a YAML file's "3.14159" still means the whole circle.
        return self.yaw[1] - self.yaw[0] >= 2 * math.pi - 1e-4

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.x[0], self.y[0], self.yaw[0]])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.x[1], self.y[1], self.yaw[1]])

    def project(self, theta: npt.ArrayLike) -> np.ndarray:
        """θ = (x [m], y [m], yaw [rad]) clipped into the box, yaw wrapped to (−π, π] when free."""
        theta = np.array(theta, dtype=float)
        theta[0] = min(max(theta[0], self.x[0]), self.x[1])
        theta[1] = min(max(theta[1], self.y[0]), self.y[1])
        if self.yaw_is_free:
            theta[2] = wrap_angle(theta[2])
        else:
            theta[2] = min(max(theta[2], self.yaw[0]), self.yaw[1])
        return theta

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """A θ drawn uniformly in the box."""
        return rng.uniform(self.lower, self.upper)

    @classmethod
    def around(
        cls, *, reach: float, extent: float, center: Iterable[float] = (0.0, 0.0)
    ) -> PlacementBounds:
        """A square of half-width ``reach + extent`` [m] around ``center`` (x, y) [m], yaw free.

        Any placement whose robot part can be reached at all lies inside: a
        point at distance ≤ ``extent`` from the demonstration origin lands
        within ``reach`` of the robot only if ‖(x, y) − center‖ ≤ reach + extent.
        """
        half = float(reach) + float(extent)
        cx, cy = (float(c) for c in center)
        return cls(x=(cx - half, cx + half), y=(cy - half, cy + half))
