"""φ summed over several takes of one task: the cost of one layout that serves them all.

A cell designer places the robot once, then every take of the task is
performed in it. The placement that serves them all minimises
Φ(θ) = Σ_k φ_k(θ), each φ_k a :class:`~drake_collab.PlacementCost` of take k
(its own demonstration, the same robot, workspace model and settings). Φ's
gradient is the sum of the takes' exact gradients.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence

import numpy as np
import numpy.typing as npt

from drake_collab.cost.breakdown import CostBreakdown, check_finite, sum_breakdowns
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.drake.robot import Robot
from drake_collab.exceptions import InvalidInputError
from drake_collab.geometry.placement import Placement
from drake_collab.schema.choices import Backend

__all__ = ["SummedCost"]

# A seed per take, as each take's PlacementCost takes it (see PlacementCost.solve_ik).
Seeds = Sequence[np.ndarray | None] | None


class SummedCost:
    """Φ(θ) = Σ_k φ_k(θ) over the takes' costs.

    Args:
        costs: one :class:`~drake_collab.PlacementCost` per take (at least
            one), all of the same robot.
        names: each take's name for error messages (default: the demo's name,
            else ``take k``).

    ``evaluations`` counts evaluations of Φ (each of every take); ``frame_solves``
    the IK frame solves of every take made through this summed cost.
    """

    def __init__(self, costs: Sequence[PlacementCost], *, names: Sequence[str] | None = None):
        self.costs = list(costs)
        if not self.costs:
            raise InvalidInputError("a summed cost needs at least one take")
        if not all(isinstance(c, PlacementCost) for c in self.costs):
            raise InvalidInputError("every take's cost must be a PlacementCost")
        self.robot: Robot = self.costs[0].robot
        if any(c.robot is not self.robot for c in self.costs):
            raise InvalidInputError("the takes' costs must share one robot")
        if names is None:
            names = [c.demo.name or f"take {k}" for k, c in enumerate(self.costs)]
        if len(names) != len(self.costs):
            raise InvalidInputError(f"{len(names)} names for {len(self.costs)} takes")
        self.names = list(names)
        self.evaluations = 0
        # Its own count (the takes' costs may also serve another summed cost).
        self.frame_solves = 0

    @contextlib.contextmanager
    def counting(self, evaluations: int = 1) -> Iterator[None]:
        """Count the work done inside as ``evaluations`` of Φ and the takes' IK frame solves."""
        before = sum(c.frame_solves for c in self.costs)
        try:
            yield
        finally:
            self.evaluations += evaluations
            self.frame_solves += sum(c.frame_solves for c in self.costs) - before

    @property
    def num_frames(self) -> int:
        """Frames over all takes."""
        return sum(c.num_frames for c in self.costs)

    def _seeds(self, q_init: Seeds) -> list[np.ndarray | None]:
        if q_init is None:
            return [None] * len(self.costs)
        if len(q_init) != len(self.costs):
            raise InvalidInputError(f"{len(q_init)} IK seeds for {len(self.costs)} takes")
        return list(q_init)

    def breakdowns(
        self, theta: Placement | npt.ArrayLike, *, q_init: Seeds = None, backend: Backend = "drake"
    ) -> list[CostBreakdown]:
        """Each take's φ_k(θ) and its terms (see :meth:`PlacementCost.evaluate`)."""
        theta = Placement.coerce(theta)
        parts = []
        with self.counting():
            for cost, seed, name in zip(self.costs, self._seeds(q_init), self.names, strict=True):
                part = cost.evaluate(theta, q_init=seed, backend=backend)
                check_finite(part, theta.to_array(), take=name)
                parts.append(part)
        return parts

    def evaluate(
        self, theta: Placement | npt.ArrayLike, *, q_init: Seeds = None, backend: Backend = "drake"
    ) -> CostBreakdown:
        """Φ(θ), term by term summed over takes (``ik`` None).

        Args:
            theta: Placement or (x [m], y [m], yaw [rad]).
            q_init: one IK seed per take, (n,) or (N_k, n) [rad], or None (the rest posture).
            backend: ``"drake"`` or ``"batch"``.
        """
        return sum_breakdowns(self.breakdowns(theta, q_init=q_init, backend=backend))

    def evaluate_with_gradient(
        self, theta: Placement | npt.ArrayLike, *, q_init: Seeds = None
    ) -> tuple[CostBreakdown, np.ndarray]:
        """Φ(θ) by the batched solver and dΦ/dθ (3,) [1/m, 1/m, 1/rad], the takes' sum."""
        theta = Placement.coerce(theta)
        parts = []
        gradient = np.zeros(3)
        with self.counting():
            for cost, seed, name in zip(self.costs, self._seeds(q_init), self.names, strict=True):
                part, grad = cost.evaluate_with_gradient(theta, q_init=seed)
                check_finite(part, theta.to_array(), take=name)
                parts.append(part)
                gradient += grad
        return sum_breakdowns(parts), gradient

    def __call__(self, theta: Placement | npt.ArrayLike) -> float:
        return self.evaluate(theta).total
