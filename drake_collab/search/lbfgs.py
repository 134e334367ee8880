"""One restart by scipy's L-BFGS-B, in coordinates where the displacement metric is the identity.

The descent of :mod:`drake_collab.search.descent` measures steps by how far they move
the demonstration's points: δθᵀ M δθ is their mean squared displacement [m²].
Written for the points' centroid c (in the demonstration frame) instead of the
frame's origin, and with yaw scaled by the points' RMS radius ρ about c,

    u = (x + (Rz(yaw) c)_x,  y + (Rz(yaw) c)_y,  ρ·yaw)     [m, m, m]

the metric is exactly the identity: a unit step in any coordinate moves the
points by one metre RMS. A quasi-Newton method started with the identity
(scipy's L-BFGS-B) is then started in the right metric, and its box bounds are
bounds on where the centroid lands (the search box is a heuristic region
anyway: where the demonstration can be reached at all).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.geometry.placement import PlacementBounds, wrap_angle
from drake_collab.results.history import RestartHistory
from drake_collab.schema.solvers import DescentConfig
from drake_collab.search.descent import Stopped
from drake_collab.search.evaluator import Evaluator

__all__ = ["CentroidCoordinates", "descend_lbfgsb"]


class CentroidCoordinates:
    """θ = (x [m], y [m], yaw [rad]) ↔ u = (centroid x [m], centroid y [m], ρ·yaw [m])."""

    def __init__(self, points_xy: np.ndarray):
        points = np.asarray(points_xy, dtype=float)
        self.centroid = points.mean(axis=0)
        # A demonstration shrunk to a point would not feel yaw: keep ρ > 0.
        self.radius = float(np.sqrt(np.mean(np.sum((points - self.centroid) ** 2, axis=1))))
        self.radius = max(self.radius, 1e-3)

    def _lever(self, yaw: float) -> np.ndarray:
        c, s = np.cos(yaw), np.sin(yaw)
        return np.array([c * self.centroid[0] - s * self.centroid[1],
                         s * self.centroid[0] + c * self.centroid[1]])  # fmt: skip

    def to_u(self, theta: np.ndarray) -> np.ndarray:
        lever = self._lever(theta[2])
        return np.array([theta[0] + lever[0], theta[1] + lever[1], self.radius * theta[2]])

    def to_theta(self, u: np.ndarray) -> np.ndarray:
        yaw = u[2] / self.radius
        lever = self._lever(yaw)
        return np.array([u[0] - lever[0], u[1] - lever[1], yaw])

    def gradient_in_u(self, theta: np.ndarray, grad_theta: np.ndarray) -> np.ndarray:
        """dφ/du from dφ/dθ (chain rule through θ(u))."""
        yaw = theta[2]
        c, s = np.cos(yaw), np.sin(yaw)
        # θ(u): x = u0 − lever_x(yaw), y = u1 − lever_y(yaw), yaw = u2/ρ.
        d_lever = np.array([-s * self.centroid[0] - c * self.centroid[1],
                            c * self.centroid[0] - s * self.centroid[1]])  # fmt: skip
        g = np.empty(3)
        g[0], g[1] = grad_theta[0], grad_theta[1]
        g[2] = grad_theta[2] - grad_theta[0] * d_lever[0] - grad_theta[1] * d_lever[1]
        g[2] /= self.radius
        return g


def descend_lbfgsb(
    evaluator: Evaluator,
    theta0: np.ndarray,
    bounds: PlacementBounds,
    config: DescentConfig,
    max_iterations: int,
    on_iteration: Callable[[int, np.ndarray, float], bool | None],
) -> tuple[RestartHistory, CostBreakdown]:
    """One restart from θ0 by L-BFGS-B (contract: :func:`~drake_collab.search.descent.descend`).

    Stops when an iteration moves the points by less than
    ``config.step_tolerance`` [m] RMS, or lowers φ by less than
    ``config.cost_tolerance`` relative, or after ``max_iterations``.
    """
    coords = CentroidCoordinates(evaluator.points_xy)
    theta0 = bounds.project(theta0)
    if max_iterations < 1:
        evaluator.accept(None)
        start, _ = evaluator.breakdown(theta0)
        return RestartHistory(theta0[None].copy(), np.array([start.total]), "max_iterations"), start
    u0 = coords.to_u(theta0)
    # Bounds on the centroid, as wide as the box is around the frame origin.
    box: list[tuple[float | None, float | None]] = [
        (bounds.x[0], bounds.x[1]),
        (bounds.y[0], bounds.y[1]),
    ]
    if bounds.yaw_is_free:
        box.append((None, None))
    else:
        box.append((coords.radius * bounds.yaw[0], coords.radius * bounds.yaw[1]))
    cache: dict[bytes, tuple[CostBreakdown, np.ndarray]] = {}

    def theta_of(u: np.ndarray) -> np.ndarray:
        theta = coords.to_theta(u)
        if bounds.yaw_is_free:
            theta[2] = wrap_angle(theta[2])
        return theta

    def fun(u: np.ndarray) -> tuple[float, np.ndarray]:
        key = np.asarray(u, dtype=float).tobytes()
        if key not in cache:
            theta = theta_of(u)
            breakdown, known = evaluator.breakdown(theta)
            grad = evaluator.gradient(theta, known, config.steps)
            cache.clear()  # only the latest point is ever asked for again
            cache[key] = (breakdown, coords.gradient_in_u(theta, grad))
        breakdown, grad_u = cache[key]
        if not np.isfinite(breakdown.total) or not np.all(np.isfinite(grad_u)):
            raise _NonFinite(breakdown)
        return breakdown.total, grad_u

    evaluator.accept(None)
    fun(u0)
    current = cache[u0.tobytes()][0]
    evaluator.accept(current)
    thetas, costs = [theta0.copy()], [current.total]
    state = {"iteration": 0, "u": u0.copy(), "current": current}

    def callback(intermediate_result: object) -> None:
        u = np.array(getattr(intermediate_result, "x"), dtype=np.float64)  # noqa: B009
        value, _ = fun(u)
        breakdown = cache[u.tobytes()][0]
        evaluator.accept(breakdown)
        theta = theta_of(u)
        thetas.append(theta.copy())
        costs.append(value)
        moved = float(np.linalg.norm(u - state["u"]))  # identity metric: RMS metres
        state["u"], state["current"] = u.copy(), breakdown
        iteration = state["iteration"]
        state["iteration"] = iteration + 1
        if on_iteration(iteration, theta, value) is False:
            raise Stopped(RestartHistory(np.array(thetas), np.array(costs), "callback"), breakdown)
        if moved < config.step_tolerance:
            raise StopIteration  # scipy ≥ 1.11 ends the run cleanly

    reason = "max_iterations"
    try:
        answer = minimize(
            fun,
            u0,
            jac=True,
            method="L-BFGS-B",
            bounds=box,
            callback=callback,
            options={
                "maxiter": int(max_iterations),
                "ftol": max(config.cost_tolerance, 1e-15),
                "gtol": 0.0,
                "maxls": config.max_backtracks * 2,
            },
        )
        if answer.nit < max_iterations:
            reason = "step below tolerance" if answer.status == 99 else str(answer.message)
    except _NonFinite:
        reason = "non-finite cost or gradient"
    final = state["current"]
    assert isinstance(final, CostBreakdown)
    return RestartHistory(np.array(thetas), np.array(costs), reason), final


class _NonFinite(Exception):
    def __init__(self, breakdown: CostBreakdown):
        super().__init__("non-finite cost")
        self.breakdown = breakdown
