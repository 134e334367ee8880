"""Robot: loading, from_plant, kinematics helpers and their errors."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_collab import (
    FrameNotFoundError,
    InvalidInputError,
    Robot,
    RobotModelError,
    load_robot,
    models_path,
    register_package,
)


def test_shipped_models_load_with_their_defaults(iiwa, lwr):
    assert iiwa.num_joints == 7 and lwr.num_joints == 7
    assert iiwa.end_effector_frame.name() == "iiwa_link_ee"
    assert lwr.end_effector_frame.name() == "lwr_link_ee"
    assert iiwa.joint_names == [f"iiwa_joint_{k}" for k in range(1, 8)]
    np.testing.assert_allclose(np.rad2deg(iiwa.upper_limits), [170, 120, 170, 120, 170, 120, 175])
    np.testing.assert_allclose(
        np.rad2deg(iiwa.velocity_limits), [85, 85, 100, 75, 130, 135, 135], rtol=1e-6
    )
    # The shoulder lies on joint 2's axis, 0.36 m above the base.
    np.testing.assert_allclose(iiwa.workspace_center, [0, 0, 0.36], atol=1e-12)
    np.testing.assert_allclose(lwr.workspace_center, [0, 0, 0.3105], atol=1e-12)


@pytest.mark.parametrize("name", ["iiwa14", "lwr4"])
def test_rest_posture_is_inside_limits_and_not_singular(name, request):
    robot = request.getfixturevalue("iiwa" if name == "iiwa14" else "lwr")
    q = robot.rest_posture
    assert np.all(q > robot.lower_limits + 0.2) and np.all(q < robot.upper_limits - 0.2)
    # Non-singular: the 6x7 spatial Jacobian has full rank with margin.
    J = _jacobian(robot, q)
    assert np.linalg.svd(J, compute_uv=False).min() > 0.05


def _jacobian(robot, q):
    from pydrake.multibody.tree import JacobianWrtVariable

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


def test_end_effector_pose_matches_plant(iiwa):
    q = np.array([0.3, -0.4, 0.5, -1.2, 0.2, 0.7, -0.1])
    X = iiwa.end_effector_pose(q)
    context = iiwa.plant.CreateDefaultContext()
    iiwa.plant.SetPositions(context, q)
    X_ref = iiwa.plant.CalcRelativeTransform(
        context, iiwa.plant.world_frame(), iiwa.end_effector_frame
    )
    np.testing.assert_allclose(X.GetAsMatrix4(), X_ref.GetAsMatrix4(), atol=1e-14)


def test_unknown_model_name_lists_the_names():
    with pytest.raises(RobotModelError, match=r"unknown robot 'ur5'.*iiwa14, lwr4"):
        load_robot("ur5")


def test_missing_model_file_is_named(tmp_path):
    with pytest.raises(RobotModelError, match="not found.*nothing.urdf"):
        load_robot(tmp_path / "nothing.urdf", end_effector="x")


def test_end_effector_not_found_lists_frames():
    with pytest.raises(FrameNotFoundError, match=r"'tool0' not found.*iiwa_link_7"):
        load_robot("iiwa14", end_effector="tool0")


def test_plant_not_finalized_is_refused():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    with pytest.raises(RobotModelError, match="not finalized.*Finalize"):
        Robot.from_plant(plant, end_effector_frame="iiwa_link_ee")


def test_floating_base_is_refused():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    plant.Finalize()
    with pytest.raises(RobotModelError, match="floating"):
        Robot.from_plant(plant, end_effector_frame="iiwa_link_ee")


def test_wrong_length_q_says_what_was_expected(iiwa):
    with pytest.raises(InvalidInputError, match=r"7 joint values.*iiwa_joint_1.*shape \(6,\)"):
        iiwa.end_effector_pose(np.zeros(6))
    with pytest.raises(InvalidInputError, match="NaN"):
        iiwa.end_effector_pose(np.full(7, np.nan))


def _cell_with_two_arms():
    """A user's diagram: an iiwa on a table, an LWR beside it, a free box."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (table,) = parser.AddModels(url="package://drake_collab_models/cell/table.sdf")
    (iiwa,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    (lwr,) = parser.AddModels(url="package://drake_collab_models/kuka_lwr4/lwr4plus.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("__model__", table))
    X_WB = RigidTransform([0.0, 0.0, 0.75])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa), X_WB)
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("lwr_link_0", lwr), RigidTransform([0, 1.5, 0])
    )
    plant.Finalize()
    diagram = builder.Build()
    return diagram, plant, iiwa, lwr


def test_from_plant_moves_only_the_robot_joints():
    from drake_collab import IkConfig, solve_ik

    diagram, plant, iiwa_instance, lwr_instance = _cell_with_two_arms()
    root = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(root)
    q_lwr = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7])
    plant.SetPositions(plant_context, lwr_instance, q_lwr)
    robot = Robot.from_plant(
        plant,
        end_effector_frame="iiwa_link_ee",
        plant_context=plant_context,
        model_instance=iiwa_instance,
    )
    assert robot.num_joints == 7
    assert robot.joint_names[0] == "iiwa_joint_1"
    assert robot.name == plant.GetModelInstanceName(iiwa_instance)
    # Base on the table: the shoulder is 0.36 m above the table top.
    np.testing.assert_allclose(robot.workspace_center, [0, 0, 0.75 + 0.36], atol=1e-12)
    target = robot.end_effector_pose([0.2, 0.6, -0.1, -1.3, 0.3, 0.5, 0.2])
    result = solve_ik(robot, target, config=IkConfig())
    assert result.success
    full = robot.full_positions(result.q)
    np.testing.assert_array_equal(
        plant.GetPositionsFromArray(lwr_instance, full), q_lwr
    )
    # The caller's context is never written to.
    np.testing.assert_array_equal(plant.GetPositions(plant_context, iiwa_instance), np.zeros(7))


def test_drake_reference_model_loads_by_url(drake_models):
    robot = load_robot(
        "package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf",
        packages={"drake_models": drake_models},
    )
    ours = load_robot("iiwa14")
    q = ours.rest_posture
    np.testing.assert_allclose(
        robot.end_effector_pose(q).GetAsMatrix4(), ours.end_effector_pose(q).GetAsMatrix4(),
        atol=1e-9,
    )
