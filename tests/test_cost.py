"""The placement cost: each term against a hand computation, invariances, errors."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab import (
    CollaborativeDemo,
    ConfigError,
    CostWeights,
    HumanWorkspaceModel,
    IkConfig,
    InvalidInputError,
    Placement,
    PlacementCost,
    Trajectory,
)
from drake_collab.cost.builtin import joint_limit_term
from drake_collab.exceptions import NotFittedError
from drake_collab.geometry.rotations import quaternion_angle


def _reachable_demo(robot, num=12, tool_offset=None):
    """A robot part made by FK of a smooth joint path, a human part beside it."""
    s = np.linspace(0, 1, num)[:, None]
    q_path = robot.rest_posture + 0.3 * np.sin(np.pi * s) * np.array(
        [1, 0.5, -0.5, 0.4, 0.3, -0.6, 0.2]
    )
    X_EH = tool_offset or RigidTransform()
    poses = [robot.end_effector_pose(q).multiply(X_EH) for q in q_path]
    times = np.linspace(0, 1.1, num)
    robot_part = Trajectory(
        times,
        np.array([X.translation() for X in poses]),
        np.array([X.rotation().ToQuaternion().wxyz() for X in poses]),
    )
    human_part = Trajectory(times, robot_part.positions + [0.6, 0.1, 0.0])
    return CollaborativeDemo(human_part, robot_part, name="fk"), q_path


@pytest.fixture(scope="module")
def workspace_model():
    rng = np.random.default_rng(0)
    points = rng.normal([1.1, 0.1], 0.08, size=(400, 2))
    return HumanWorkspaceModel(n_components=1, random_state=0).fit(points)


def test_terms_match_a_hand_computation(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa)
    weights = CostWeights(
        accuracy=3e3,
        orientation=7.0,
        human=2.0,
        joints=0.3,
        workspace=0.9,
        human_term="density",
        tempo=1.0,
    )
    cost = PlacementCost(iiwa, demo, workspace_model, weights=weights)
    theta = Placement(0.05, -0.03, 0.1)
    b = cost.evaluate(theta)
    placed = demo.transformed(theta)
    reached = [iiwa.end_effector_pose(q) for q in b.ik.q]
    p_reached = np.array([X.translation() for X in reached])
    q_reached = np.array([X.rotation().ToQuaternion().wxyz() for X in reached])
    angles = quaternion_angle(placed.robot.quaternions, q_reached)
    assert b.accuracy == pytest.approx(3e3 * np.sum((placed.robot.positions - p_reached) ** 2))
    assert b.orientation == pytest.approx(7.0 * np.sum(angles**2))
    x_star = placed.human.positions[0]
    assert b.human == pytest.approx(-2.0 * workspace_model.density(x_star[None])[0])
    lo, hi = iiwa.lower_limits, iiwa.upper_limits
    omega = (hi - lo) / 2
    delta = np.minimum(b.ik.q - lo, hi - b.ik.q)
    assert b.joints == pytest.approx(0.3 * np.sum(((omega - delta) / omega) ** 2))
    center = iiwa.x_center
    assert b.workspace == pytest.approx(0.9 * np.sum((placed.robot.positions - center) ** 2))
    d = workspace_model.mahalanobis(x_star[None])[0]
    assert d > 1.8 and b.comfort == pytest.approx(1e4 * (d - 1.8) ** 2)
    speed = np.gradient(b.ik.q, placed.times, axis=0, edge_order=1)
    speed[1:-1] = (b.ik.q[2:] - b.ik.q[:-2]) / (placed.times[2:] - placed.times[:-2])[:, None]
    excess = np.maximum(np.abs(speed) / iiwa.velocity_limits - 1.0, 0.0)
    assert b.tempo == pytest.approx(np.sum(excess**2))
    assert b.total == pytest.approx(
        b.accuracy + b.orientation + b.human + b.joints + b.workspace + b.comfort + b.tempo
    )


def test_the_comfort_wall_is_zero_where_humans_work_and_paper_weights_drop_it(
    iiwa, workspace_model
):
    demo, _ = _reachable_demo(iiwa, num=4)
    cost = PlacementCost(iiwa, demo, workspace_model)
    x_star = demo.human.positions[0]
    mean = workspace_model.means_[0]
    # Move the demo so the human starts on the mixture's mean: inside, no wall.
    inside = Placement(mean[0] - x_star[0], mean[1] - x_star[1], 0.0)
    assert cost.evaluate(inside, backend="batch").comfort == 0.0
    assert cost.human_comfort(cost.placed(inside)) == pytest.approx(0.0, abs=1e-9)
    paper = PlacementCost(iiwa, demo, workspace_model, weights=CostWeights.paper())
    assert paper.evaluate(Placement(), backend="batch").comfort == 0.0
    assert CostWeights.paper().human_term == "density"


def test_log_density_term(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa, num=3)
    weights = CostWeights(human=1.5, human_term="log_density")
    b = PlacementCost(iiwa, demo, workspace_model, weights=weights).evaluate(Placement())
    x_star = demo.human.positions[0]
    assert b.human == pytest.approx(-1.5 * workspace_model.log_density(x_star[None])[0])


def test_joint_limit_term_is_zero_at_mid_range_and_one_per_joint_at_a_limit(lwr):
    mid = 0.5 * (lwr.lower_limits + lwr.upper_limits)
    np.testing.assert_allclose(joint_limit_term(lwr, mid[None]), [0.0], atol=1e-15)
    at_limits = np.vstack([lwr.upper_limits, lwr.lower_limits])
    np.testing.assert_allclose(joint_limit_term(lwr, at_limits), [7.0, 7.0])
    half_way = mid + 0.5 * (lwr.upper_limits - mid)
    np.testing.assert_allclose(joint_limit_term(lwr, half_way[None]), [7 * 0.25])


def test_fk_demo_is_reached_at_its_true_placement(iiwa, workspace_model):
    demo, q_path = _reachable_demo(iiwa)
    b = PlacementCost(iiwa, demo, workspace_model).evaluate(Placement())
    assert b.ik.success.all()
    assert b.ik.position_error.max() < 1e-4
    # At θ = 0 the IK may pick another posture of the redundant arm, never a worse pose.
    assert b.accuracy < 1e-3


def test_cost_is_invariant_to_pre_placing_the_demo(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa, num=6)
    theta = Placement(0.1, -0.05, 0.2)
    moved = demo.transformed(theta)
    a = PlacementCost(iiwa, demo, workspace_model).evaluate(theta)
    b = PlacementCost(iiwa, moved, workspace_model).evaluate(Placement())
    for name in ("total", "accuracy", "orientation", "human", "joints", "workspace"):
        assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-9, abs=1e-12), name


def test_tool_offset_is_applied_before_comparing(iiwa, workspace_model):
    X_EH = RigidTransform(RollPitchYaw(0.3, -0.2, 0.5), [0.0, 0.02, 0.1])
    demo, _ = _reachable_demo(iiwa, num=5, tool_offset=X_EH)
    with_offset = PlacementCost(iiwa, demo, workspace_model, tool_offset=X_EH).evaluate(Placement())
    without = PlacementCost(iiwa, demo, workspace_model).evaluate(Placement())
    assert with_offset.ik.position_error.max() < 1e-4
    assert with_offset.ik.orientation_error.max() < 1e-3
    # With the offset the flange E stays |p_EH| away from the wrist target H;
    # without it, E itself goes to the target.
    p_E = np.array([iiwa.end_effector_pose(q).translation() for q in with_offset.ik.q])
    distances = np.linalg.norm(p_E - demo.robot.positions, axis=1)
    np.testing.assert_allclose(distances, np.linalg.norm(X_EH.translation()), atol=1e-4)
    p_E = np.array([iiwa.end_effector_pose(q).translation() for q in without.ik.q])
    assert np.linalg.norm(p_E - demo.robot.positions, axis=1).max() < 1e-4


def test_z_offset_raises_the_demo(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa, num=3)
    cost = PlacementCost(iiwa, demo, workspace_model, z_offset=0.05)
    placed = cost.placed(Placement())
    np.testing.assert_allclose(placed.robot.positions[:, 2], demo.robot.positions[:, 2] + 0.05)


def test_position_only_demo_has_no_orientation_term(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa, num=3)
    position_only = CollaborativeDemo(demo.human, demo.robot.position_only())
    b = PlacementCost(iiwa, position_only, workspace_model).evaluate(Placement())
    assert b.orientation == 0.0
    assert np.isnan(b.ik.orientation_error).all()


def test_errors(iiwa, workspace_model):
    demo, _ = _reachable_demo(iiwa, num=3)
    with pytest.raises(NotFittedError, match="fit"):
        PlacementCost(iiwa, demo, HumanWorkspaceModel())
    with pytest.raises(ConfigError, match="soft"):
        PlacementCost(iiwa, demo, workspace_model, ik_config=IkConfig(mode="constrained"))
    with pytest.raises(ConfigError, match="CostWeights.accuracy"):
        PlacementCost(iiwa, demo, workspace_model, weights=CostWeights(accuracy=-1.0))
    with pytest.raises(ConfigError, match="human_term"):
        PlacementCost(iiwa, demo, workspace_model, weights=CostWeights(human_term="linear"))
    cost = PlacementCost(iiwa, demo, workspace_model)
    with pytest.raises(InvalidInputError, match="finite"):
        cost.evaluate([0.0, np.nan, 0.0])
    with pytest.raises(InvalidInputError, match="shape"):
        cost.evaluate([0.0, 0.0])
    with pytest.raises(InvalidInputError, match="CollaborativeDemo"):
        PlacementCost(iiwa, demo.robot, workspace_model)


@pytest.mark.parametrize(
    ("human_term", "extra"),
    [("log_density", {}), ("density", {}), ("log_density", {"tempo": 20.0, "comfort": 50.0})],
)
def test_exact_gradient_matches_central_differences(iiwa, human_term, extra):
    from drake_collab import Cell, synthetic
    from drake_collab.search.descent import finite_difference_gradient

    demo = synthetic.handover(seed=0).smoothed(0.1).resample(10.0)
    cell = Cell.table_left()
    model = HumanWorkspaceModel(random_state=0).fit(
        synthetic.workspace_recording(cell, num_points=600, seed=0)
    )
    cost = PlacementCost(iiwa, demo, model, weights=CostWeights(human_term=human_term, **extra))
    if extra:  # the terms beyond the paper are active where the gradient is checked
        assert cost.evaluate([0.3, -0.05, -0.2], backend="batch").tempo > 0
        assert cost.evaluate([1.2, 0.4, 2.0], backend="batch").comfort > 0
    # Reachable, partly reachable, out of reach.
    for theta in ([0.3, -0.05, -0.2], [0.5, 0.3, 1.0], [1.2, 0.4, 2.0]):
        theta = np.array(theta)
        breakdown, grad = cost.evaluate_with_gradient(theta)
        assert breakdown.total == pytest.approx(cost.evaluate(theta, backend="batch").total)

        def phi(t):
            return cost.evaluate(t, backend="batch").total

        fd, _ = finite_difference_gradient(phi, theta, [1e-5, 1e-5, 1e-5])
        np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-6 * max(1.0, np.abs(fd).max()))
