"""Projected descent on θ = (x, y, yaw): steepest (the paper's) or BFGS, Armijo line search.

"Steepest" is measured in the metric of point displacements: a change δθ
moves the demonstration's points by J_i·δθ, and ‖δθ‖²_M = mean_i ‖J_i δθ‖²
is the mean squared displacement [m²]. Descending along −M⁻¹∇φ makes a metre
of x and a radian of yaw commensurate (a radian about an origin 3 m away
moves the points 3 m) and makes the path independent of where the
demonstration frame's origin happens to be. Step lengths and tolerances are
RMS displacements in metres. BFGS starts from that metric and learns the
curvature from the gradients it meets.
"""

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from drake_collab.results.history import RestartHistory
from drake_collab.schema.solvers import DescentConfig

if TYPE_CHECKING:  # (the optimizer imports this module; lbfgs shares the evaluator's contract)
    from drake_collab.cost.breakdown import CostBreakdown
    from drake_collab.geometry.placement import PlacementBounds
    from drake_collab.search.evaluator import Evaluator

__all__ = [
    "Stopped",
    "descend",
    "displacement_metric",
    "finite_difference_gradient",
]


def finite_difference_gradient(
    f: Callable[[np.ndarray], float], theta: npt.ArrayLike, steps: npt.ArrayLike
) -> tuple[np.ndarray, int]:
    """Central-difference gradient of f at θ; returns (gradient, evaluations made).

    Args:
        f: θ (3,) -> cost.
        theta: (x [m], y [m], yaw [rad]).
        steps: per-coordinate steps (m, m, rad).
    """
    theta = np.asarray(theta, dtype=float)
    grad = np.zeros_like(theta)
    for i, h in enumerate(np.asarray(steps, dtype=float)):
        e = np.zeros_like(theta)
        e[i] = h
        grad[i] = (f(theta + e) - f(theta - e)) / (2.0 * h)
    return grad, 2 * len(theta)


def displacement_metric(points_xy: np.ndarray, yaw: float) -> np.ndarray:
    """M (3, 3) with δθᵀ M δθ the mean squared displacement [m²] of ``points_xy`` (N, 2) [m].

    ``yaw`` [rad] is the placement's current yaw.

    A point p of the demonstration frame lands at Rz(yaw)·p + (x, y); its
    Jacobian with respect to θ is [I₂ | Rz(yaw)·(−p_y, p_x)].
    """
    c, s = np.cos(yaw), np.sin(yaw)
    lever = np.c_[-points_xy[:, 1], points_xy[:, 0]]
    a = lever @ np.array([[c, s], [-s, c]])
    M = np.eye(3)
    M[0, 2] = M[2, 0] = a[:, 0].mean()
    M[1, 2] = M[2, 1] = a[:, 1].mean()
    M[2, 2] = np.mean(np.sum(points_xy**2, axis=1))
    # A demonstration shrunk to its origin would not feel yaw at all.
    M[2, 2] += 1e-6
    return M


class Stopped(Exception):
    """The callback asked to stop; args: (RestartHistory, CostBreakdown) so far."""


def _bfgs_update(
    inverse_hessian: np.ndarray | None,
    previous: tuple[np.ndarray, np.ndarray] | None,
    theta: np.ndarray,
    grad: np.ndarray,
    M: np.ndarray,
    bounds: "PlacementBounds",
) -> np.ndarray | None:
    """The BFGS inverse-Hessian estimate after the step previous → θ (None: none yet)."""
    if previous is None:
        return inverse_hessian
    s = _step(previous[0], theta, bounds)
    y = grad - previous[1]
    sy = float(s @ y)
    if sy <= 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
        return inverse_hessian  # no positive curvature along the step: keep the estimate
    if inverse_hessian is None:
        # First estimate: the metric's inverse, scaled to the curvature met.
        H0 = np.linalg.inv(M)
        inverse_hessian = H0 * sy / float(y @ H0 @ y)
    rho = 1.0 / sy
    V = np.eye(3) - rho * np.outer(s, y)
    return V @ inverse_hessian @ V.T + rho * np.outer(s, s)


def _step(
    theta_from: npt.ArrayLike, theta_to: npt.ArrayLike, bounds: "PlacementBounds"
) -> np.ndarray:
    s = np.asarray(theta_to, float) - np.asarray(theta_from, float)
    if bounds.yaw_is_free:
        s[2] = np.remainder(s[2] + np.pi, 2 * np.pi) - np.pi
    return s


def descend(
    evaluator: "Evaluator",
    theta0: npt.ArrayLike,
    bounds: "PlacementBounds",
    config: DescentConfig,
    max_iterations: int,
    on_iteration: Callable[[int, np.ndarray, float], bool | None],
    *,
    bfgs: bool,
) -> "tuple[RestartHistory, CostBreakdown]":
    """One restart of projected descent (steepest or BFGS) with Armijo backtracking.

    ``theta0`` = (x [m], y [m], yaw [rad]) is the start, projected into ``bounds``.
    ``evaluator.breakdown(θ)`` gives (CostBreakdown, gradient or None),
    ``evaluator.accept(breakdown)`` is told each accepted iterate (None first),
    ``evaluator.gradient(θ, known, steps)`` the gradient (central differences
    where none is known), ``evaluator.points_xy`` the points of the metric.
    ``on_iteration(iteration, θ, cost)`` returning False stops the descent
    (raises :class:`Stopped`). Returns (RestartHistory, final CostBreakdown).
    """
    theta = bounds.project(theta0)
    evaluator.accept(None)
    current, current_grad = evaluator.breakdown(theta)
    evaluator.accept(current)
    thetas, costs = [theta.copy()], [current.total]
    step = config.initial_step
    reason = "max_iterations"
    inverse_hessian = None
    previous = None  # (θ, ∇φ) of the last iterate, for the BFGS update
    for iteration in range(max_iterations):
        grad = evaluator.gradient(theta, current_grad, config.steps)
        norm = float(np.linalg.norm(grad))
        if not np.isfinite(norm):
            reason = "non-finite gradient"
            break
        if norm == 0.0:
            reason = "zero gradient"
            break
        M = displacement_metric(evaluator.points_xy, theta[2])
        if bfgs:
            inverse_hessian = _bfgs_update(inverse_hessian, previous, theta, grad, M, bounds)
        direction = None if inverse_hessian is None else -inverse_hessian @ grad
        if direction is None or grad @ direction >= 0:
            inverse_hessian = None  # none yet, or lost its way: start again from the metric
            direction = -np.linalg.solve(M, grad)
        previous = (theta.copy(), grad.copy())
        length = float(np.sqrt(direction @ M @ direction))
        # Steepest descent has no natural step length; BFGS has one (1) once
        # it has learned the curvature.
        alpha = step / length if inverse_hessian is None else min(1.0, 4 * step / length)
        accepted = None
        for _ in range(config.max_backtracks):
            trial_theta = bounds.project(theta + alpha * direction)
            delta = _step(theta, trial_theta, bounds)
            moved = float(np.sqrt(delta @ M @ delta))
            if moved < config.step_tolerance:
                break
            trial, trial_grad = evaluator.breakdown(trial_theta)
            if trial.total <= current.total + config.armijo * float(grad @ delta):
                accepted = (trial_theta, trial, trial_grad, delta)
                break
            alpha *= 0.5
        if accepted is None and inverse_hessian is not None:
            # The curvature learned elsewhere (say, far out of reach, where φ
            # is a steep bowl) can shrink the step to nothing here: forget it
            # and try the metric's steepest descent before giving up.
            inverse_hessian, previous = None, None
            step = config.initial_step
            continue
        if accepted is None:
            reason = "step below tolerance"
            break
        trial_theta, trial, trial_grad, delta = accepted
        decrease = current.total - trial.total
        theta, current, current_grad = trial_theta, trial, trial_grad
        evaluator.accept(current)
        thetas.append(theta.copy())
        costs.append(current.total)
        # Try twice the accepted step next time: the step adapts both ways.
        step = max(2.0 * moved, 10 * config.step_tolerance)
        if on_iteration(iteration, theta, current.total) is False:
            raise Stopped(RestartHistory(np.array(thetas), np.array(costs), "callback"), current)
        if moved < config.step_tolerance:
            reason = "step below tolerance"
            break
        if decrease <= config.cost_tolerance * max(1.0, abs(costs[-2])):
            reason = "cost change below tolerance"
            break
    return RestartHistory(np.array(thetas), np.array(costs), reason), current
