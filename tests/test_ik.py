"""Inverse kinematics on Drake: round trips, limits, unreachable targets, paths, solvers."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab import ConfigError, IkConfig, InvalidInputError, solve_ik, solve_trajectory_ik
from drake_collab.drake.ik import measure_path
from drake_collab.geometry.rotations import rotation_angle

TIGHT = IkConfig(position_tolerance=1e-5, orientation_tolerance=1e-4)


@pytest.mark.parametrize("name", ["iiwa", "lwr"])
def test_fk_ik_round_trip(name, request):
    robot = request.getfixturevalue(name)
    rng = np.random.default_rng(1)
    for q_true in robot.random_positions(rng, 15):
        target = robot.end_effector_pose(q_true)
        result = solve_ik(robot, target, config=TIGHT)
        assert result.success, (q_true, result)
        reached = robot.end_effector_pose(result.q)
        # Errors are FK-measured and match an independent FK of the answer.
        assert result.position_error == pytest.approx(
            np.linalg.norm(reached.translation() - target.translation()), abs=1e-12
        )
        assert result.position_error <= np.sqrt(3) * 1e-5 + 1e-7
        assert rotation_angle(reached.rotation(), target.rotation()) <= 1e-4 + 1e-7
        assert robot.within_limits(result.q).all()


def test_joint_limits_are_never_exceeded(iiwa):
    rng = np.random.default_rng(2)
    for mode in ("constrained", "soft"):
        config = IkConfig(mode=mode, attempts=1)
        for _ in range(6):
            p = rng.uniform(-1.5, 1.5, size=3)
            X = RigidTransform(RollPitchYaw(rng.uniform(-np.pi, np.pi, 3)), p)
            result = solve_ik(iiwa, X, config=config)
            assert iiwa.within_limits(result.q, tolerance=0.0).all()


def test_far_target_soft_gives_nearest_point_constrained_fails(iiwa):
    shoulder = iiwa.x_center
    reach = 0.42 + 0.40 + 0.126  # shoulder to flange, arm straight
    target = shoulder + np.array([2.0, 0.0, 0.0])
    soft = solve_ik(iiwa, target, config=IkConfig(mode="soft"))
    assert soft.position_error == pytest.approx(2.0 - reach, abs=0.01)
    assert not soft.success
    hard = solve_ik(iiwa, target, config=IkConfig(mode="constrained", attempts=2))
    assert not hard.success
    assert hard.position_error == pytest.approx(2.0 - reach, abs=0.01)


def test_trajectory_flags_constrained_fallback_never_success(iiwa):
    positions = np.array([[0.5, 0.0, 0.6], [3.0, 0.0, 0.6], [0.5, 0.05, 0.6]])
    result = solve_trajectory_ik(iiwa, positions, config=IkConfig(attempts=1))
    np.testing.assert_array_equal(result.success, [True, False, True])
    np.testing.assert_array_equal(result.fallback, [False, True, False])
    assert result.position_error[1] > 1.0
    assert np.isnan(result.orientation_error).all()


def _circle(num, center=(0.55, 0.0, 0.55), radius=0.15):
    s = np.linspace(0, 2 * np.pi, num)
    positions = np.c_[
        np.full(num, center[0]), center[1] + radius * np.cos(s), center[2] + radius * np.sin(s)
    ]
    # Flange pointing forward (+x), as a hand drawing on a wall would.
    R = RollPitchYaw(0.0, np.pi / 2, 0.0).ToRotationMatrix()
    quats = np.tile(R.ToQuaternion().wxyz(), (num, 1))
    return positions, quats


def test_smooth_path_has_no_joint_jumps(iiwa):
    positions, quats = _circle(200)
    config = IkConfig(mode="soft")
    result = solve_trajectory_ik(iiwa, positions, quats, config=config)
    assert result.success.all()
    assert np.abs(np.diff(result.q, axis=0)).max() < 0.2
    assert result.position_error.max() < 1e-4


def test_snopt_and_ipopt_agree_on_a_reachable_pose(iiwa):
    target = iiwa.end_effector_pose([0.1, 0.7, 0.2, -1.1, 0.1, 0.9, 0.3])
    answers = {}
    for solver in ("snopt", "ipopt"):
        result = solve_ik(iiwa, target, config=IkConfig(solver=solver))
        assert result.success, solver
        assert result.solver == solver.upper()
        answers[solver] = result
    assert answers["ipopt"].position_error < 2e-4


def test_trajectory_with_ipopt(lwr):
    positions, quats = _circle(5, center=(0.5, 0.0, 0.6), radius=0.1)
    result = solve_trajectory_ik(
        lwr, positions, quats, config=IkConfig(mode="soft", solver="ipopt")
    )
    assert result.solver == "IPOPT"
    assert result.success.all()


def test_reached_poses_are_forward_kinematics(lwr):
    positions, quats = _circle(4, center=(0.5, 0.0, 0.6), radius=0.1)
    result = solve_trajectory_ik(lwr, positions, quats, config=IkConfig(mode="soft"))
    for n in range(4):
        X = lwr.end_effector_pose(result.q[n])
        np.testing.assert_allclose(result.reached_positions[n], X.translation(), atol=1e-14)
        q = X.rotation().ToQuaternion().wxyz()
        assert abs(abs(np.dot(q, result.reached_quaternions[n])) - 1) < 1e-12


def test_a_path_measured_as_it_is_agrees_with_the_solver_that_made_it(lwr):
    positions, quats = _circle(4, center=(0.5, 0.0, 0.6), radius=0.1)
    positions[2] += [2.0, 0.0, 0.0]  # out of reach: the soft answer falls short
    solved = solve_trajectory_ik(lwr, positions, quats, config=IkConfig(attempts=1))
    measured = measure_path(lwr, solved.q, positions, quats, solver="mine")
    np.testing.assert_array_equal(measured.success, solved.success)
    np.testing.assert_array_equal(measured.success, [True, True, False, True])
    for field in ("position_error", "orientation_error", "reached_positions"):
        np.testing.assert_allclose(getattr(measured, field), getattr(solved, field), atol=1e-12)
    assert measured.solver == "mine" and not measured.fallback.any() and solved.fallback[2]
    # Position only: the orientation is neither judged nor reported.
    loose = measure_path(lwr, solved.q, positions, None)
    assert np.isnan(loose.orientation_error).all()
    with pytest.raises(InvalidInputError, match=r"q must be \(4, 7\)"):
        measure_path(lwr, solved.q[:3], positions, quats)


def test_bad_inputs_are_named(iiwa):
    with pytest.raises(InvalidInputError, match=r"shape \(N, 3\)"):
        solve_trajectory_ik(iiwa, np.zeros((4, 2)))
    bad = np.zeros((3, 3))
    bad[2, 1] = np.nan
    with pytest.raises(InvalidInputError, match="frame 2"):
        solve_trajectory_ik(iiwa, bad)
    with pytest.raises(InvalidInputError, match="frame 1 is not a valid rotation"):
        solve_trajectory_ik(iiwa, np.full((2, 3), 0.5), np.array([[1, 0, 0, 0], [0, 0, 0, 0.0]]))
    with pytest.raises(ConfigError, match="mode"):
        solve_ik(iiwa, np.zeros(3), config=IkConfig(mode="hard"))
    with pytest.raises(InvalidInputError, match="q_guess"):
        solve_ik(iiwa, np.zeros(3), q_guess=np.zeros(3))
