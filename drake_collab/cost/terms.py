"""The open cost: a term of φ(θ) (:class:`CostTerm`) and what it sees (:class:`CostContext`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from drake_collab.drake.ik import TrajectoryIkResult
from drake_collab.geometry.placement import Placement
from drake_collab.motion.demo import CollaborativeDemo

__all__ = ["CostContext", "CostTerm"]


@dataclass(frozen=True)
class CostContext:
    """What a cost term sees at one placement θ.

    Attributes:
        theta: the placement θ = (x [m], y [m], yaw [rad]).
        placed: the demonstration moved by θ: ``placed.robot`` holds the robot's
            targets (world positions [m], quaternions (w, x, y, z)), ``placed.human``
            the partner's part.
        ik: the soft-IK answer for the placed targets (``ik.q`` (N, n) [rad], the
            reached poses by forward kinematics).
        dq_dtheta: (N, n, 3) sensitivities dq/dθ [rad/m, rad/m, rad/rad] of the IK
            answers, or None where the cost is evaluated without a gradient.
        times: (N,) the demonstration's time stamps [s].
    """

    theta: Placement
    placed: CollaborativeDemo
    ik: TrajectoryIkResult
    dq_dtheta: np.ndarray | None
    times: np.ndarray

    @property
    def q(self) -> np.ndarray:
        """(N, n) the IK answers [rad]."""
        return self.ik.q

    @property
    def with_gradient(self) -> bool:
        """Whether the caller wants dφ/dθ (the sensitivities are there)."""
        return self.dq_dtheta is not None

    @property
    def origin(self) -> np.ndarray:
        """(3,) the placement's origin in the world [m]: the point yaw turns about."""
        return np.array([self.theta.x, self.theta.y, 0.0])


@runtime_checkable
class CostTerm(Protocol):
    """One term of the placement cost φ(θ).

    ``evaluate`` returns the term's value and its gradient dφ/dθ (3,)
    [1/m, 1/m, 1/rad] (zeros, or anything, where ``context.with_gradient`` is
    False: it is then not used). A term of θ alone ignores ``context.ik``; a term
    of the joint path chains its d/dq with ``context.dq_dtheta``.
    """

    name: str

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]: ...
