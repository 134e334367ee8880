"""The projected descent on θ = (x, y, yaw), on functions with known minima."""

from __future__ import annotations

import numpy as np
import pytest

from drake_collab import DescentConfig, PlacementBounds
from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.geometry.rotations import wrap_angle
from drake_collab.search.descent import descend

# Points of the displacement metric: a unit square around the demo origin.
SQUARE = np.array([[0.5, 0.5], [-0.5, 0.5], [-0.5, -0.5], [0.5, -0.5]])


class Function:
    """φ(θ) with its exact gradient, in the form the descent evaluates."""

    def __init__(self, value, gradient, *, wrap_yaw=False):
        self.value, self.grad, self.points_xy = value, gradient, SQUARE
        self.evaluations = 0

    def breakdown(self, theta):
        self.evaluations += 1
        total = float(self.value(np.asarray(theta, float)))
        return CostBreakdown({"accuracy": total}), self.grad(np.asarray(theta, float))

    def accept(self, breakdown):
        pass

    def gradient(self, theta, known, steps):
        return known


def bowl(center, curvature):
    A = np.diag(curvature)

    def value(t):
        d = t - center
        d[2] = wrap_angle(d[2])
        return d @ A @ d

    def gradient(t):
        d = t - center
        d[2] = wrap_angle(d[2])
        return 2 * A @ d

    return Function(value, gradient)


def run(function, theta0, *, bfgs, bounds=None, iterations=200, **config):
    settings = DescentConfig(**({"step_tolerance": 1e-7, "cost_tolerance": 0.0} | config))
    return descend(function, np.asarray(theta0, float), bounds or PlacementBounds(),
                   settings.validate(), iterations, lambda *a: True, bfgs=bfgs)  # fmt: skip


@pytest.mark.parametrize("bfgs", [False, True])
def test_a_quadratic_bowl_is_descended_to_its_minimum(bfgs):
    center = np.array([0.4, -0.3, 0.7])
    history, final = run(bowl(center, [1.0, 4.0, 0.5]), [-1.0, 1.0, -1.5], bfgs=bfgs)
    np.testing.assert_allclose(history.thetas[-1], center, atol=1e-3)
    assert final.total < 1e-6
    assert np.all(np.diff(history.costs) <= 0)  # every accepted step decreases φ


def test_bfgs_needs_far_fewer_steps_than_steepest_descent_in_a_long_valley():
    center = np.array([0.2, 0.1, 0.0])
    steepest, _ = run(bowl(center, [1.0, 100.0, 1.0]), [-1.0, 0.6, 0.5], bfgs=False)
    quasi_newton, _ = run(bowl(center, [1.0, 100.0, 1.0]), [-1.0, 0.6, 0.5], bfgs=True)
    np.testing.assert_allclose(quasi_newton.thetas[-1], center, atol=1e-3)
    assert len(quasi_newton.costs) < len(steepest.costs) / 2


def test_free_yaw_is_crossed_across_plus_minus_pi_the_short_way():
    # Minimum just below +π; start just above −π: 0.15 rad apart across the cut.
    center = np.array([0.0, 0.0, np.pi - 0.05])
    history, _ = run(bowl(center, [1.0, 1.0, 1.0]), [0.0, 0.0, -np.pi + 0.1], bfgs=True)
    assert abs(wrap_angle(history.thetas[-1, 2] - center[2])) < 1e-3
    yaws = history.thetas[:, 2]
    assert np.all(np.abs(yaws) > np.pi - 0.2)  # never went the long way through 0
    assert np.all((yaws > -np.pi) & (yaws <= np.pi))  # wrapped into (−π, π]


def test_a_hard_yaw_bound_is_respected():
    center = np.array([0.0, 0.0, 1.0])
    bounds = PlacementBounds(yaw=(-0.5, 0.5))
    history, _ = run(bowl(center, [1.0, 1.0, 1.0]), [0.0, 0.0, 0.0], bfgs=True, bounds=bounds)
    assert np.all(history.thetas[:, 2] <= 0.5 + 1e-12)
    assert history.thetas[-1, 2] == pytest.approx(0.5, abs=1e-6)


def test_bfgs_falls_back_to_the_metric_when_its_curvature_no_longer_fits():
    # A steep bowl outside the unit circle and a shallow one inside (1e4 × less
    # curvature): the curvature BFGS learns outside shrinks its steps to nothing
    # inside; the descent must forget it and still reach the minimum.
    def value(t):
        r2 = t[0] ** 2 + t[1] ** 2
        return (r2 if r2 <= 1 else 1 + 1e4 * (r2 - 1)) + t[2] ** 2

    def gradient(t):
        r2 = t[0] ** 2 + t[1] ** 2
        scale = 1.0 if r2 <= 1 else 1e4
        return np.array([2 * scale * t[0], 2 * scale * t[1], 2 * t[2]])

    history, final = run(Function(value, gradient), [1.4, -1.2, 0.3], bfgs=True, iterations=300)
    assert final.total < 1e-5
    np.testing.assert_allclose(history.thetas[-1], 0.0, atol=3e-3)


def test_a_non_finite_gradient_stops_the_descent_with_a_reason():
    function = Function(lambda t: float(t @ t), lambda t: np.full(3, np.nan))
    history, _ = run(function, [0.5, 0.5, 0.5], bfgs=True)
    assert history.stop_reason == "non-finite gradient" and len(history.costs) == 1


def test_lbfgsb_in_centroid_coordinates_reaches_a_bowls_minimum():
    from drake_collab.search.lbfgs import descend_lbfgsb

    center = np.array([0.4, -0.3, 0.7])
    function = bowl(center, [1.0, 4.0, 0.5])
    settings = DescentConfig(step_tolerance=1e-8, cost_tolerance=0.0).validate()
    history, final = descend_lbfgsb(function, np.array([-1.0, 1.0, -1.5]), PlacementBounds(),
                                    settings, 100, lambda *a: True)  # fmt: skip
    np.testing.assert_allclose(history.thetas[-1], center, atol=1e-4)
    assert final.total < 1e-7


def test_lbfgsb_crosses_plus_minus_pi_and_keeps_hard_bounds():
    from drake_collab.search.lbfgs import descend_lbfgsb

    settings = DescentConfig(step_tolerance=1e-8, cost_tolerance=0.0).validate()
    center = np.array([0.0, 0.0, np.pi - 0.05])
    history, _ = descend_lbfgsb(bowl(center, [1.0, 1.0, 1.0]), np.array([0.0, 0.0, -np.pi + 0.1]),
                                PlacementBounds(), settings, 100, lambda *a: True)  # fmt: skip
    assert abs(wrap_angle(history.thetas[-1, 2] - center[2])) < 1e-4
    assert np.all(np.abs(history.thetas[:, 2]) > np.pi - 0.2)
    bounded = PlacementBounds(x=(-1.0, 1.0), y=(-1.0, 1.0), yaw=(-0.5, 0.5))
    history, _ = descend_lbfgsb(bowl(np.array([0.0, 0.0, 1.0]), [1.0, 1.0, 1.0]), np.zeros(3),
                                bounded, settings, 100, lambda *a: True)  # fmt: skip
    assert history.thetas[-1, 2] == pytest.approx(0.5, abs=1e-6)


def test_centroid_coordinates_round_trip_and_chain_rule():
    from drake_collab.search.lbfgs import CentroidCoordinates

    rng = np.random.default_rng(0)
    coords = CentroidCoordinates(rng.normal([2.0, -1.0], 0.4, size=(50, 2)))
    theta = np.array([0.3, -0.2, 0.9])
    np.testing.assert_allclose(coords.to_theta(coords.to_u(theta)), theta, atol=1e-12)
    # dφ/du by the chain rule matches central differences of φ(θ(u)).
    value = bowl(np.array([0.1, 0.2, 0.3]), [1.0, 2.0, 3.0]).value
    grad_theta = bowl(np.array([0.1, 0.2, 0.3]), [1.0, 2.0, 3.0]).grad(theta)
    u = coords.to_u(theta)
    numeric = np.array([
        (value(coords.to_theta(u + e)) - value(coords.to_theta(u - e))) / 2e-6
        for e in np.eye(3) * 1e-6
    ])  # fmt: skip
    np.testing.assert_allclose(coords.gradient_in_u(theta, grad_theta), numeric, rtol=1e-6)
