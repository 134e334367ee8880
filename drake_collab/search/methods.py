"""φ(θ) as each method computes it: :class:`CostEvaluator`."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drake_collab.cost.breakdown import CostBreakdown, check_finite
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.cost.summed import SummedCost
from drake_collab.geometry.placement import PlacementBounds
from drake_collab.results.history import RestartHistory
from drake_collab.schema.solvers import DescentConfig
from drake_collab.search.descent import descend, finite_difference_gradient
from drake_collab.search.evaluator import AnyCost, take_costs
from drake_collab.search.lbfgs import descend_lbfgsb


class CostEvaluator:
    """φ(θ) as each method computes it.

    * ``"paper"``: every evaluation builds and solves each frame's Drake
      ``InverseKinematics`` program from the rest posture.
    * ``"default"``: the batched solver of the same soft-IK objective along
      the path (the first frame from the rest posture, then every frame from
      its answer, as a robot following the path would), and the exact
      gradient by implicit differentiation of the IK answers (no extra
      solves) instead of six more evaluations for central differences.
    * ``warm=True`` (the default method's keyframe stage): every evaluation
      starts each frame from its answer at the last accepted θ. About 3× fewer
      solver iterations, but φ then depends on the path the descent took
      (frames can drift onto another branch of the redundant arm's IK while
      the demonstration is partly out of reach), so it only finds the basin:
      the refinement on all frames starts cold.
    """

    def __init__(self, cost: AnyCost, method: str, *, warm: bool = False):
        self.cost = cost
        self.method = method
        # A summed cost has no one IK answer to start from: it starts cold.
        self.warm = warm and method != "paper" and isinstance(cost, PlacementCost)
        takes = take_costs(cost)
        # The paper's IK starts every frame from the rest posture.
        rest = [np.tile(cost.robot.rest_posture, (c.num_frames, 1)) for c in takes]
        self._from_rest: Callable[[np.ndarray], CostBreakdown]
        if isinstance(cost, SummedCost):
            summed = cost
            self._from_rest = lambda theta: summed.evaluate(theta, q_init=rest, backend="drake")
        else:
            one = cost
            self._from_rest = lambda theta: one.evaluate(theta, q_init=rest[0], backend="drake")
        self.q_accepted: np.ndarray | None = None
        # The descent's metric: how far every point of every take moves.
        self.points_xy = np.vstack(
            [
                np.vstack([c.demo.robot.positions[:, :2], c.demo.human.positions[:, :2]])
                if c.demo.has_partner
                else c.demo.robot.positions[:, :2]  # a tool path: its stand-in adds nothing
                for c in takes
            ]
        )

    def breakdown(self, theta: np.ndarray) -> tuple[CostBreakdown, np.ndarray | None]:
        """φ(θ) and, where the method has it for free, dφ/dθ (else None)."""
        if self.method == "paper":
            breakdown = self._from_rest(theta)
            gradient = None
        elif isinstance(self.cost, SummedCost):
            breakdown, gradient = self.cost.evaluate_with_gradient(theta)
        else:
            breakdown, gradient = self.cost.evaluate_with_gradient(theta, q_init=self.q_accepted)
        check_finite(breakdown, np.asarray(theta, dtype=float))
        return breakdown, gradient

    def accept(self, breakdown: CostBreakdown | None) -> None:
        """The descent moved to the θ of ``breakdown`` (None: a new restart)."""
        if self.warm:
            self.q_accepted = None if breakdown is None or breakdown.ik is None else breakdown.ik.q

    def direction(self, config: DescentConfig) -> str:
        """The descent's directions; ``"auto"``: steepest for the paper, BFGS otherwise."""
        if config.direction != "auto":
            return config.direction
        return "steepest" if self.method == "paper" else "bfgs"

    def descend(
        self,
        theta0: np.ndarray,
        bounds: PlacementBounds,
        config: DescentConfig,
        max_iterations: int,
        on_iteration: Callable[[int, np.ndarray, float], bool | None],
    ) -> tuple[RestartHistory, CostBreakdown]:
        """One restart from θ0 (see :func:`drake_collab.search.descent.descend`)."""
        direction = self.direction(config)
        if direction == "lbfgsb":
            return descend_lbfgsb(self, theta0, bounds, config, max_iterations, on_iteration)
        return descend(self, theta0, bounds, config, max_iterations, on_iteration,
                       bfgs=direction == "bfgs")  # fmt: skip

    def value(self, theta: np.ndarray) -> float:
        return self.breakdown(theta)[0].total

    def gradient(
        self, theta: np.ndarray, known: np.ndarray | None, steps: np.ndarray
    ) -> np.ndarray:
        if known is not None:
            return known
        return finite_difference_gradient(self.value, theta, steps)[0]
