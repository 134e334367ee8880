"""The open cost: a term of φ(θ) (:class:`CostTerm`) and what it sees (:class:`CostContext`)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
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
        jacobian: (N, 6, n) the end effector's spatial Jacobian at the answers
            (angular rows first) [rad/rad, m/rad], with the gradient; else None.
        reached_rotations: (N, 3, 3) R_WE reached, with the gradient; else None.
    """

    theta: Placement
    placed: CollaborativeDemo
    ik: TrajectoryIkResult
    dq_dtheta: np.ndarray | None
    times: np.ndarray
    jacobian: np.ndarray | None = None
    reached_rotations: np.ndarray | None = None

    @property
    def q(self) -> np.ndarray:
        """(N, n) the IK answers [rad]."""
        return self.ik.q

    @property
    def dq(self) -> np.ndarray:
        """(N, n, 3) dq/dθ; only where :attr:`with_gradient` (a term asks only then)."""
        if self.dq_dtheta is None:
            raise ValueError(
                "this context has no sensitivities: the cost is evaluated without dφ/dθ"
            )
        return self.dq_dtheta

    @property
    def with_gradient(self) -> bool:
        """Whether the caller wants dφ/dθ (the sensitivities are there)."""
        return self.dq_dtheta is not None

    @property
    def origin(self) -> np.ndarray:
        """(3,) the placement's origin in the world [m]: the point yaw turns about."""
        return np.array([self.theta.x, self.theta.y, 0.0])

    @cached_property
    def dtargets_dtheta(self) -> np.ndarray:
        """(N, 3, 3) d p*/dθ of the robot's placed targets: translation columns, ẑ × (p* − o)."""
        origin = self.origin
        targets = self.placed.robot.positions
        dp = np.zeros((len(targets), 3, 3))
        dp[:, 0, 0] = dp[:, 1, 1] = 1.0
        dp[:, 0, 2] = -(targets[:, 1] - origin[1])
        dp[:, 1, 2] = targets[:, 0] - origin[0]
        return dp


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
