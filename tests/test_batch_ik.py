"""Batched numpy IK: kinematics against Drake, and the same soft-IK optimum as Drake's."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JacobianWrtVariable,
    PrismaticJoint,
    ScrewJoint,
    SpatialInertia,
)
from pydrake.systems.framework import DiagramBuilder
from scipy.spatial.transform import Rotation

from drake_collab import IkConfig, InvalidInputError, Robot, solve_ik
from drake_collab.batch import KinematicChain, solve_batch, solve_trajectory_batch
from drake_collab.drake.robot import models_path, register_package
from drake_collab.exceptions import RobotModelError
from drake_collab.geometry.rotations import rotation_angle

SOFT = IkConfig(mode="soft")
ROBOTS = ["iiwa", "lwr"]


@pytest.fixture(scope="module")
def chains(iiwa, lwr):
    return {
        "iiwa": (iiwa, KinematicChain.from_robot(iiwa)),
        "lwr": (lwr, KinematicChain.from_robot(lwr)),
    }


# ------------------------------------------------------------------ plants
def _iiwa_on_table():
    """A user's cell: an iiwa on the table at a non-identity pose, an LWR posed beside it."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (table,) = parser.AddModels(url="package://drake_collab_models/cell/table.sdf")
    (iiwa,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    (lwr,) = parser.AddModels(url="package://drake_collab_models/kuka_lwr4/lwr4plus.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top", table))
    X_WB = RigidTransform(RollPitchYaw(0.05, -0.1, 2.2), [0.3, -0.2, 0.75])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa), X_WB)
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("lwr_link_0", lwr), RigidTransform([0, 1.5, 0])
    )
    plant.Finalize()
    diagram = builder.Build()
    context = plant.GetMyContextFromRoot(diagram.CreateDefaultContext())
    plant.SetPositions(context, lwr, [0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7])
    robot = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", plant_context=context, model_instance=iiwa
    )
    return robot


def _iiwa_on_a_rail():
    """An iiwa on a carriage that slides along a tilted rail: prismatic joint first."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    carriage = plant.AddRigidBody("carriage", SpatialInertia.SolidBoxWithMass(5, 0.3, 0.3, 0.1))
    (iiwa,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    rail_frame = plant.AddFrame(
        FixedOffsetFrame(
            "rail_frame",
            plant.world_frame(),
            RigidTransform(RollPitchYaw(0.0, 0.0, 0.4), [0.1, 0.2, 0.05]),
        )
    )
    plant.AddJoint(
        PrismaticJoint("rail", rail_frame, carriage.body_frame(), [1.0, 0.2, 0.1], -0.5, 1.5)
    )
    plant.WeldFrames(
        carriage.body_frame(),
        plant.GetFrameByName("iiwa_link_0", iiwa),
        RigidTransform(RollPitchYaw(0.0, 0.0, -0.3), [0.0, 0.0, 0.1]),
    )
    plant.Finalize()
    rest = [0.4, 0.0, 0.5, 0.0, -1.5, 0.0, 0.8, 0.0]
    return Robot.from_plant(plant, end_effector_frame="iiwa_link_ee", rest_posture=rest)


@pytest.fixture(scope="module")
def table_robot():
    robot = _iiwa_on_table()
    return robot, KinematicChain.from_robot(robot)


@pytest.fixture(scope="module")
def rail_robot():
    robot = _iiwa_on_a_rail()
    return robot, KinematicChain.from_robot(robot)


def _drake_jacobian(robot, q):
    robot.set_positions(q)
    plant = robot.plant
    J = plant.CalcJacobianSpatialVelocity(
        robot.context,
        JacobianWrtVariable.kQDot,
        robot.end_effector_frame,
        np.zeros(3),
        plant.world_frame(),
        plant.world_frame(),
    )
    return J[:, robot.position_indices]


def _check_kinematics(robot, chain, seed):
    rng = np.random.default_rng(seed)
    q = robot.random_positions(rng, 12)
    R, p = chain.forward_kinematics(q)
    for k in range(len(q)):
        X = robot.end_effector_pose(q[k])
        np.testing.assert_allclose(R[k], X.rotation().matrix(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(p[k], X.translation(), rtol=0, atol=1e-12)
    # Central differences of FK; the angular part from the rotation log.
    J = chain.jacobian(q)
    h = 1e-6
    for k in range(4):
        J_fd = np.zeros((6, robot.num_joints))
        for i in range(robot.num_joints):
            dq = np.zeros(robot.num_joints)
            dq[i] = h
            R_plus, p_plus = chain.forward_kinematics(q[k] + dq)
            R_minus, p_minus = chain.forward_kinematics(q[k] - dq)
            J_fd[:3, i] = Rotation.from_matrix(R_plus @ R_minus.T).as_rotvec() / (2 * h)
            J_fd[3:, i] = (p_plus - p_minus) / (2 * h)
        np.testing.assert_allclose(J[k], J_fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(J[k], _drake_jacobian(robot, q[k]), rtol=0, atol=1e-12)


# -------------------------------------------------------------- kinematics
@pytest.mark.parametrize("name", ROBOTS)
def test_fk_and_jacobian_match_drake(name, chains):
    robot, chain = chains[name]
    _check_kinematics(robot, chain, seed=1)
    assert chain.joint_names == robot.joint_names
    # One posture in, unbatched shapes out.
    R, p = chain.forward_kinematics(robot.rest_posture)
    assert R.shape == (3, 3) and p.shape == (3,)
    assert chain.jacobian(robot.rest_posture).shape == (6, 7)


def test_chain_inside_a_user_plant(table_robot):
    robot, chain = table_robot
    _check_kinematics(robot, chain, seed=2)
    # The base pose (table, yaw) is in X_WF₁; the other arm does not move it.
    assert not np.allclose(chain.R_base, np.eye(3))


def test_prismatic_joint_on_the_chain(rail_robot):
    robot, chain = rail_robot
    assert chain.num_joints == 8 and not chain.revolute[0] and chain.revolute[1:].all()
    _check_kinematics(robot, chain, seed=3)
    q_true = robot.rest_posture + np.r_[0.5, 0.3 * np.ones(7)]
    R, p = chain.forward_kinematics(q_true[None])
    result = solve_batch(chain, p, R, config=SOFT)
    assert result.success.all() and result.position_error.max() < 1e-5


def test_tool_offset_moves_the_controlled_frame(iiwa):
    X_EH = RigidTransform(RollPitchYaw(0.2, -0.4, 0.9), [0.02, -0.05, 0.15])
    chain = KinematicChain.from_robot(iiwa, tool_offset=X_EH)
    q = iiwa.random_positions(np.random.default_rng(8), 5)
    R, p = chain.forward_kinematics(q)
    for k in range(len(q)):
        X = iiwa.end_effector_pose(q[k]).multiply(X_EH)
        np.testing.assert_allclose(R[k], X.rotation().matrix(), atol=1e-12)
        np.testing.assert_allclose(p[k], X.translation(), atol=1e-12)


def test_other_joint_types_are_refused():
    plant = MultibodyPlant(0.0)
    body = plant.AddRigidBody("nut", SpatialInertia.SolidBoxWithMass(1, 0.1, 0.1, 0.1))
    plant.AddJoint(ScrewJoint("screw", plant.world_frame(), body.body_frame(), 0.01, 0.0))
    plant.Finalize()
    robot = Robot.from_plant(plant, end_effector_frame=body.body_frame())
    with pytest.raises(RobotModelError, match="'screw' is a screw joint.*revolute and prismatic"):
        KinematicChain.from_robot(robot)


# ------------------------------------------------------------------ solving
def _drake_objective(robot, q, p_target, R_target, config=SOFT):
    """Drake's own soft-IK program, its costs evaluated at q: the independent objective."""
    plant = robot.plant
    ik = InverseKinematics(plant, robot.context, with_joint_limits=True)
    world, ee = plant.world_frame(), robot.end_effector_frame
    ik.AddPositionCost(world, p_target, ee, np.zeros(3), config.position_weight * np.eye(3))
    if R_target is not None:
        ik.AddOrientationCost(
            world, RotationMatrix(R_target), ee, RotationMatrix(), 2.0 * config.orientation_weight
        )
    prog = ik.prog()
    prog.AddQuadraticErrorCost(
        config.rest_posture_weight * np.eye(robot.num_joints),
        robot.rest_posture,
        ik.q()[robot.position_indices],
    )
    x = robot.full_positions(q)
    return sum(float(prog.EvalBinding(b, x)[0]) for b in prog.GetAllCosts())


@pytest.mark.parametrize("name", ROBOTS)
def test_round_trip_from_the_rest_posture(name, chains):
    robot, chain = chains[name]
    rng = np.random.default_rng(4)
    q_true = robot.random_positions(rng, 300)
    R, p = chain.forward_kinematics(q_true)
    result = solve_batch(chain, p, R, config=SOFT)
    rate = result.success.mean()
    print(f"{name}: {100 * rate:.1f} % reached from the rest posture")
    assert rate > 0.8
    assert robot.within_limits(result.q, tolerance=0.0).all()
    # Errors are FK-measured: an independent FK of the answer gives the same.
    for k in range(0, 300, 37):
        X = robot.end_effector_pose(result.q[k])
        assert result.position_error[k] == pytest.approx(
            np.linalg.norm(X.translation() - p[k]), abs=1e-12
        )
        assert result.orientation_error[k] == pytest.approx(
            rotation_angle(RotationMatrix(R[k]), X.rotation()), abs=1e-9
        )
    restarted = solve_batch(chain, p, R, config=SOFT, restarts=10)
    assert restarted.success.mean() > 0.97
    assert restarted.success[result.success].all()
    assert robot.within_limits(restarted.q, tolerance=0.0).all()


def _path(robot, frames=200, offset=0.0):
    s = np.linspace(0.0, 1.0, frames)[:, None]
    return (
        robot.rest_posture
        + offset
        + 0.4 * np.sin(2 * np.pi * s * np.array([1, 0.5, 1, 0.7, 1, 0.8, 1]))
    )


@pytest.mark.parametrize("name", ROBOTS)
def test_smooth_path_reaches_every_frame(name, chains):
    robot, chain = chains[name]
    R, p = chain.forward_kinematics(_path(robot))
    quats = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]  # (w, x, y, z)
    result = solve_trajectory_batch(chain, p, quats, config=SOFT)
    assert result.position_error.max() < 1e-5
    assert result.success.all() and result.converged.all()
    assert np.abs(np.diff(result.q, axis=0)).max() < 0.2
    # Warm start: a path shifted by 0.02 rad per joint, seeded with these answers.
    R2, p2 = chain.forward_kinematics(_path(robot, offset=0.02))
    warm = solve_batch(chain, p2, R2, result.q, config=SOFT)
    assert warm.position_error.max() < 1e-5 and warm.success.all()
    # A regression guard on speed that no loaded machine can flake.
    assert warm.iterations.mean() < 8


@pytest.mark.parametrize("name", ROBOTS)
def test_same_optimum_as_drake_soft_ik(name, chains):
    robot, chain = chains[name]
    rng = np.random.default_rng(5)
    q_true = np.clip(
        robot.rest_posture + rng.uniform(-0.8, 0.8, (8, 7)), robot.lower_limits, robot.upper_limits
    )
    R, p = chain.forward_kinematics(q_true)
    result = solve_batch(chain, p, R, config=SOFT)
    for k in range(len(q_true)):
        drake = solve_ik(robot, RigidTransform(RotationMatrix(R[k]), p[k]), config=SOFT)
        reached = robot.end_effector_pose(drake.q).translation()
        np.testing.assert_allclose(result.reached_positions[k], reached, atol=1e-4)
        f_drake = _drake_objective(robot, drake.q, p[k], R[k])
        # The objective is ~1e-4 (the rest-posture term): agree to 1e-6 of it.
        assert result.objective[k] == pytest.approx(f_drake, rel=1e-6, abs=1e-12)
        assert result.objective[k] <= f_drake * (1 + 1e-9)


def test_unreachable_targets_give_the_nearest_point(iiwa, chains):
    _, chain = chains["iiwa"]
    reach = 0.42 + 0.40 + 0.126  # shoulder to flange, arm straight
    directions = np.array([[1.0, 0, 0], [0, -1.0, 0], [0.6, 0.6, 0.5]])
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    targets = iiwa.x_center + 2.0 * directions
    result = solve_batch(chain, targets, None, config=SOFT)
    assert result.converged.all()
    np.testing.assert_allclose(result.position_error, 2.0 - reach, atol=0.01)
    assert not result.success.any()
    for k, target in enumerate(targets):
        drake = solve_ik(iiwa, target, config=SOFT)
        assert result.position_error[k] == pytest.approx(drake.position_error, abs=0.01)
    # With an orientation too: the same compromise as Drake's soft IK.
    R_target = RollPitchYaw(0.3, -0.5, 1.0).ToRotationMatrix()
    target = iiwa.x_center + np.array([0.5, 1.5, 0.8])
    batched = solve_batch(chain, target[None], R_target.matrix()[None], config=SOFT)
    drake = solve_ik(iiwa, RigidTransform(R_target, target), config=SOFT)
    f_drake = _drake_objective(iiwa, drake.q, target, R_target.matrix())
    # Up to the rest-posture term (~1e-4): the stretched arm has twin optima.
    assert batched.objective[0] == pytest.approx(f_drake, rel=1e-5)
    assert batched.position_error[0] == pytest.approx(drake.position_error, abs=1e-4)
    assert batched.orientation_error[0] == pytest.approx(drake.orientation_error, abs=1e-3)


def test_answers_stay_inside_the_limits(chains):
    robot, chain = chains["iiwa"]
    rng = np.random.default_rng(6)
    num = 60
    targets = rng.uniform(-1.5, 1.5, (num, 3)) + robot.x_center
    R = Rotation.random(num, random_state=6).as_matrix()
    # Seeds far outside the limits are clipped in before the first step.
    q0 = rng.uniform(-6, 6, (num, 7))
    result = solve_batch(chain, targets, R, q0, config=SOFT, max_iterations=40)
    assert robot.within_limits(result.q, tolerance=0.0).all()
    assert np.all(np.isfinite(result.objective))


@pytest.mark.parametrize("name", ROBOTS)
def test_reported_objective_is_drakes_cost(name, chains, table_robot):
    robot, chain = table_robot if name == "iiwa" else chains[name]
    rng = np.random.default_rng(7)
    q_true = robot.random_positions(rng, 5)
    R, p = chain.forward_kinematics(q_true)
    p = p + rng.normal(scale=0.3, size=p.shape)  # some targets out of reach
    config = IkConfig(
        mode="soft", position_weight=30.0, orientation_weight=2.0, rest_posture_weight=1e-3
    )
    for R_targets in (R, None):
        result = solve_batch(chain, p, R_targets, config=config, max_iterations=15)
        for k in range(len(p)):
            f = _drake_objective(
                robot, result.q[k], p[k], None if R_targets is None else R_targets[k], config
            )
            assert result.objective[k] == pytest.approx(f, rel=1e-11, abs=1e-15)
        if R_targets is None:
            assert np.isnan(result.orientation_error).all()


def test_position_only_and_trajectory_inputs(chains):
    robot, chain = chains["lwr"]
    R, p = chain.forward_kinematics(_path(robot, frames=20))
    only = solve_batch(chain, p, R, config=IkConfig(mode="soft", position_only=True))
    assert np.isnan(only.orientation_error).all() and only.position_error.max() < 1e-5
    quats = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    traj = solve_trajectory_batch(chain, p, 2.0 * quats, q0=robot.rest_posture, config=SOFT)
    np.testing.assert_allclose(traj.reached_rotations, R, atol=1e-3)
    assert traj.num_frames == 20


def test_bad_inputs_are_named(chains):
    robot, chain = chains["iiwa"]
    with pytest.raises(InvalidInputError, match=r"p_targets must have shape \(B, 3\)"):
        solve_batch(chain, np.zeros((4, 2)))
    bad = np.zeros((3, 3))
    bad[2, 1] = np.nan
    with pytest.raises(InvalidInputError, match="frame 2 is not finite"):
        solve_batch(chain, bad)
    R = np.tile(np.eye(3), (2, 1, 1))
    R[1] *= 2.0
    with pytest.raises(InvalidInputError, match="frame 1 is not a rotation"):
        solve_batch(chain, np.zeros((2, 3)), R)
    with pytest.raises(InvalidInputError, match=r"q0 must have shape \(2, 7\) or \(7,\)"):
        solve_batch(chain, np.zeros((2, 3)), None, np.zeros(6))
    with pytest.raises(InvalidInputError, match=r"q must have shape \(B, 7\)"):
        chain.forward_kinematics(np.zeros((3, 6)))
    with pytest.raises(InvalidInputError, match="frame 1 is not a valid rotation"):
        solve_trajectory_batch(chain, np.zeros((2, 3)), np.array([[1, 0, 0, 0], [0, 0, 0, 0.0]]))
