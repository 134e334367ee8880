"""What a descent asks of the cost it descends (the evaluator protocol); one cost or a sum."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.cost.summed import SummedCost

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


# The search runs on one take's cost or on several takes' summed cost.
AnyCost = PlacementCost | SummedCost


def take_costs(cost: AnyCost) -> list[PlacementCost]:
    return list(cost.costs) if isinstance(cost, SummedCost) else [cost]


def for_each_take(cost: AnyCost, build: Callable[[PlacementCost], PlacementCost]) -> AnyCost:
    """``build`` applied to the cost, or to every take's cost of a summed one."""
    if isinstance(cost, SummedCost):
        return SummedCost([build(c) for c in cost.costs], names=cost.names)
    return build(cost)
