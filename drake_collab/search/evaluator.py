"""What a descent asks of the cost it descends: the evaluator protocol."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from drake_collab.cost.breakdown import CostBreakdown

__all__ = ["Evaluator"]


class Evaluator(Protocol):
    """φ at θ (with its exact gradient where the evaluator has one), and the points that move.

    ``points_xy`` (M, 2) [m] are the demonstration's points whose displacements
    measure a step; ``accept`` is told the breakdown of every accepted step;
    ``gradient`` completes a missing gradient (finite differences of ``steps``).
    """

    points_xy: np.ndarray

    def breakdown(self, theta: np.ndarray) -> tuple[CostBreakdown, np.ndarray | None]: ...

    def accept(self, breakdown: CostBreakdown | None) -> None: ...

    def gradient(
        self, theta: np.ndarray, known: np.ndarray | None, steps: np.ndarray
    ) -> np.ndarray: ...
