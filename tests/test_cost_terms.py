"""The open cost: a user's CostTerm is summed into φ, differentiated, searched, recorded by name."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from drake_collab import (
    CollaborativeDemo,
    CostTerm,
    HumanWorkspaceModel,
    InvalidInputError,
    Placement,
    PlacementCost,
    PlacementResult,
    Trajectory,
    optimize_placement,
)
from drake_collab.cost.breakdown import BUILTIN_TERMS, CostBreakdown
from drake_collab.cost.terms import CostContext
from drake_collab.search.descent import finite_difference_gradient

THETA_TRUE = Placement(0.35, -0.25, 0.8)


def _problem(robot, num=12):
    """A robot part from FK of a joint path, in a demo frame at a known θ (as test_optimizer)."""
    s = np.linspace(0, 1, num)[:, None]
    q_path = robot.rest_posture + 0.3 * np.sin(np.pi * s) * np.array(
        [1.0, 0.4, -0.5, 0.5, 0.3, -0.5, 0.2]
    )
    p_W = np.array([robot.end_effector_pose(q).translation() for q in q_path])
    c, s_ = np.cos(THETA_TRUE.yaw), np.sin(THETA_TRUE.yaw)

    def to_demo(points):
        d = points - [THETA_TRUE.x, THETA_TRUE.y, 0.0]
        return np.c_[c * d[:, 0] + s_ * d[:, 1], -s_ * d[:, 0] + c * d[:, 1], d[:, 2]]

    times = np.linspace(0.0, 1.2, num)
    human_W = np.array([1.05, 0.15, 1.0]) + np.zeros((num, 3))
    demo = CollaborativeDemo(Trajectory(times, to_demo(human_W)), Trajectory(times, to_demo(p_W)))
    rng = np.random.default_rng(3)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        rng.normal([1.05, 0.15], 0.06, size=(300, 2))
    )
    return demo, model


@dataclass
class PullTowards:
    """k·‖(x, y) − target‖² [k in 1/m²]: a term of θ alone."""

    target: tuple[float, float]
    k: float
    name: str = "pull"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        d = np.array([context.theta.x - self.target[0], context.theta.y - self.target[1]])
        return self.k * float(d @ d), np.array([2 * self.k * d[0], 2 * self.k * d[1], 0.0])


@dataclass
class ElbowSquared:
    """k·Σ_n q_n,4² [k in 1/rad²]: a term of the joint path, chained through dq/dθ."""

    k: float = 10.0
    name: str = "elbow"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        q = context.q[:, 3]
        value = self.k * float(q @ q)
        if not context.with_gradient:
            return value, np.zeros(3)
        return value, 2 * self.k * np.einsum("n,nj->j", q, context.dq[:, 3, :])


def test_the_builtin_and_user_terms_are_cost_terms():
    assert isinstance(PullTowards((0.0, 0.0), 1.0), CostTerm)
    breakdown = CostBreakdown({"accuracy": 1.0, "pull": 2.0})
    assert list(breakdown)[: len(BUILTIN_TERMS)] == list(BUILTIN_TERMS)
    assert breakdown["pull"] == breakdown.pull == 2.0
    assert breakdown.total == 3.0 and breakdown["total"] == 3.0
    assert breakdown.as_dict()["pull"] == 2.0
    with pytest.raises(AttributeError, match="no term 'nothing'"):
        _ = breakdown.nothing


def test_a_user_term_is_in_phi_and_its_gradient_matches_finite_differences(iiwa):
    demo, model = _problem(iiwa)
    plain = PlacementCost(iiwa, demo, model)
    cost = PlacementCost(iiwa, demo, model, terms=[PullTowards((0.3, -0.2), 50.0), ElbowSquared()])
    theta = np.array([0.32, -0.22, 0.75])
    with_terms, grad = cost.evaluate_with_gradient(theta)
    without, grad_plain = plain.evaluate_with_gradient(theta)
    assert list(with_terms)[-2:] == ["pull", "elbow"]
    for name in BUILTIN_TERMS:
        assert with_terms[name] == without[name]
    assert with_terms.total == pytest.approx(without.total + with_terms.pull + with_terms.elbow)
    assert with_terms.pull == pytest.approx(50.0 * (0.02**2 + 0.02**2))
    # The whole cost's exact gradient, user terms included, against central differences
    # of the same batched evaluation.
    numeric, _ = finite_difference_gradient(
        lambda t: cost.evaluate_with_gradient(t)[0].total, theta, [1e-6, 1e-6, 1e-6]
    )
    np.testing.assert_allclose(grad, numeric, rtol=2e-4, atol=2e-3)
    assert not np.allclose(grad, grad_plain)


def test_a_term_of_theta_alone_moves_the_answer_to_it(iiwa, tmp_path):
    demo, model = _problem(iiwa)
    options = dict(restarts=1, seed=0, max_iterations=40, keyframes=None, workers=1)
    free = optimize_placement(demo, model, robot=iiwa, progress=False, **options)
    target = (THETA_TRUE.x + 0.06, THETA_TRUE.y + 0.04)
    pulled = optimize_placement(
        demo, model, robot=iiwa, terms=[PullTowards(target, 1e9)], progress=False, **options
    )

    def off(result):
        return float(np.hypot(result.theta.x - target[0], result.theta.y - target[1]))

    assert off(free) > 0.05  # the free answer is where the demonstration fits
    assert off(pulled) < 0.01  # the pull wins
    assert "pull" in pulled.cost and "pull" not in free.cost.terms
    # Recorded by name in the result's file.
    loaded = PlacementResult.load(pulled.save(tmp_path / "pulled.npz"))
    assert loaded.cost["pull"] == pulled.cost["pull"]
    assert loaded.cost.total == pulled.cost.total


def test_bad_user_terms_are_refused_by_name(iiwa):
    demo, model = _problem(iiwa, num=4)
    with pytest.raises(InvalidInputError, match=r"terms\[0\]"):
        PlacementCost(iiwa, demo, model, terms=[object()])  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match="'accuracy' is taken"):
        PlacementCost(iiwa, demo, model, terms=[PullTowards((0, 0), 1.0, name="accuracy")])
    with pytest.raises(InvalidInputError, match="'pull' is taken"):
        PlacementCost(iiwa, demo, model, terms=[PullTowards((0, 0), 1.0), PullTowards((1, 1), 1.0)])
    with pytest.raises(InvalidInputError, match="identifier"):
        PlacementCost(iiwa, demo, model, terms=[PullTowards((0, 0), 1.0, name="two words")])
    with pytest.raises(InvalidInputError, match="sequence of CostTerm"):
        PlacementCost(iiwa, demo, model, terms=PullTowards((0, 0), 1.0))  # type: ignore[arg-type]


def test_the_orientation_terms_rotation_vectors_are_scipys():
    # log(R_reached R_targetᵀ) from the quaternions, whatever their signs, near no
    # rotation and near a half turn as well as in general.
    from scipy.spatial.transform import Rotation  # noqa: PLC0415

    from drake_collab.geometry.rotations import rotation_vectors  # noqa: PLC0415

    rng = np.random.default_rng(12)
    target = Rotation.random(60, random_state=13)
    turns = np.concatenate([
        rng.normal(size=(20, 3)),
        1e-10 * rng.normal(size=(10, 3)),
        np.zeros((2, 3)),
        (np.pi - 1e-7) * np.eye(3)[rng.integers(0, 3, 28)],
    ])  # fmt: skip
    reached = Rotation.from_rotvec(turns) * target
    q_reached = reached.as_quat(scalar_first=True) * rng.choice([-1.0, 1.0], (60, 1))
    got = rotation_vectors(q_reached, target.as_quat(scalar_first=True))
    np.testing.assert_allclose(got, (reached * target.inv()).as_rotvec(), rtol=0, atol=1e-12)
