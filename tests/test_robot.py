"""Robot: loading, from_plant, kinematics helpers and their errors."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.geometry import Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_collab import ConfigError, InvalidInputError, Robot, RobotSource, load_robot
from drake_collab.drake.robot import models_path, register_package
from drake_collab.exceptions import FrameNotFoundError, RobotModelError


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
    np.testing.assert_array_equal(plant.GetPositionsFromArray(lwr_instance, full), q_lwr)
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
        robot.end_effector_pose(q).GetAsMatrix4(),
        ours.end_effector_pose(q).GetAsMatrix4(),
        atol=1e-9,
    )


# ------------------------------------------------------------------ the diagram and geometry
def test_shipped_models_are_robot_diagrams_with_geometry(iiwa):
    from pydrake.planning import RobotDiagram

    assert isinstance(iiwa.diagram, RobotDiagram)
    assert iiwa.scene_graph is iiwa.diagram.scene_graph() and iiwa.plant is iiwa.diagram.plant()
    # The robot's plant context lives in its own diagram context.
    assert iiwa.plant.GetMyContextFromRoot(iiwa.diagram_context) is iiwa.context
    # The scene graph follows the robot's joints: the flange geometry's frame is where FK says.
    q = np.array([0.3, -0.4, 0.5, -1.2, 0.2, 0.7, -0.1])
    query = iiwa.query_object(q)
    link_7 = iiwa.plant.GetBodyByName("iiwa_link_7")
    frame_id = iiwa.plant.GetBodyFrameIdOrThrow(link_7.index())
    np.testing.assert_allclose(
        query.GetPoseInWorld(frame_id).GetAsMatrix4(),
        link_7.body_frame().CalcPoseInWorld(iiwa.context).GetAsMatrix4(),
        atol=1e-14,
    )
    assert query.inspector().NumGeometriesWithRole(Role.kProximity) > 0


def test_rest_posture_is_the_plants_default_positions(iiwa, lwr):
    for robot, rest in ((iiwa, [0, 0.5, 0, -1.5, 0, 0.8, 0]), (lwr, [0, -0.5, 0, 1.5, 0, -0.8, 0])):
        np.testing.assert_array_equal(robot.rest_posture, rest)
        defaults = robot.plant.GetPositions(robot.plant.CreateDefaultContext())
        np.testing.assert_array_equal(defaults[robot.position_indices], rest)
    assert [j.name() for j in iiwa.joints] == iiwa.joint_names


def test_a_users_defaults_are_clipped_inside_the_limits():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (instance,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", instance))
    plant.GetJointByName("iiwa_joint_2").set_default_angle(2.0)  # 0.09 rad inside its limit
    plant.GetJointByName("iiwa_joint_4").set_default_angle(-0.7)
    plant.Finalize()
    robot = Robot.from_plant(plant, end_effector_frame="iiwa_link_ee")
    limit = np.deg2rad(120.0)
    np.testing.assert_allclose(robot.rest_posture, [0, limit - 0.2 * limit, 0, -0.7, 0, 0, 0])
    assert robot.source is None


def test_acceleration_limits_of_the_shipped_models(iiwa, lwr):
    drake_values = [8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72]
    np.testing.assert_array_equal(iiwa.acceleration_limits, drake_values)
    np.testing.assert_array_equal(lwr.acceleration_limits, drake_values)
    # They are the plant's joint limits, not a side table.
    joint = iiwa.plant.GetJointByName("iiwa_joint_4")
    assert joint.acceleration_upper_limits()[0] == 11.36


def test_acceleration_limits_come_from_drakes_urdf(drake_models):
    robot = load_robot(
        "package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf",
        packages={"drake_models": drake_models},
    )
    # Drake's URDF carries drake:acceleration; ours are the same numbers.
    np.testing.assert_allclose(robot.acceleration_limits, load_robot("iiwa14").acceleration_limits)


def test_acceleration_limits_given_unknown_or_invalid():
    diagram, plant, iiwa_instance, _ = _cell_with_two_arms()
    unknown = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance
    )
    assert unknown.acceleration_limits is None
    given = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance,
        acceleration_limits=np.full(7, 5.0),
    )  # fmt: skip
    np.testing.assert_array_equal(given.acceleration_limits, np.full(7, 5.0))
    with pytest.raises(InvalidInputError, match=r"7 positive finite numbers \[rad/s²\]"):
        Robot.from_plant(
            plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance,
            acceleration_limits=[1.0, 2.0],
        )  # fmt: skip


def _tool_point_distance(robot, q, point):
    """Signed distance [m] from ``point`` to the robot's flange geometry, through its queries."""
    query = robot.query_object(q)
    inspector = query.inspector()
    link_7 = robot.plant.GetBodyByName("iiwa_link_7")
    ids = set(inspector.GetGeometries(robot.plant.GetBodyFrameIdOrThrow(link_7.index())))
    return min(d.distance for d in query.ComputeSignedDistanceToPoint(point) if d.id_G in ids)


@pytest.mark.parametrize("with_diagram", [True, False])
def test_from_plant_queries_the_users_scene_graph_without_touching_their_contexts(with_diagram):
    diagram, plant, iiwa_instance, lwr_instance = _cell_with_two_arms()
    scene_graph = next(s for s in diagram.GetSystems() if isinstance(s, SceneGraph))
    root = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(root)
    q_lwr = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6, -0.7])
    plant.SetPositions(plant_context, lwr_instance, q_lwr)
    before = root.Clone()
    robot = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", plant_context=plant_context,
        model_instance=iiwa_instance, scene_graph=scene_graph,
        diagram=diagram if with_diagram else None,
    )  # fmt: skip
    assert robot.scene_graph is scene_graph
    assert (robot.diagram is diagram) == with_diagram
    # A point carried by the flange, 0.3 m out along iiwa_link_ee's x axis (out of the
    # flange), keeps its distance to the flange's geometry at every q; a point fixed in
    # the world does not, since the geometry follows the robot's joints.
    p_E = np.array([0.3, 0.0, 0.0])
    q = np.array([0.2, 0.6, -0.1, -1.3, 0.3, 0.5, 0.2])
    q_other = q + np.array([0.5, -0.3, 0.2, 0.4, -0.6, 0.3, 1.0])
    carried = _tool_point_distance(robot, q, robot.end_effector_pose(q) @ p_E)
    assert 0.0 < carried <= 0.3 + 1e-12
    again = _tool_point_distance(robot, q_other, robot.end_effector_pose(q_other) @ p_E)
    assert again == pytest.approx(carried, abs=1e-12)
    fixed = robot.end_effector_pose(q) @ p_E
    assert _tool_point_distance(robot, q_other, fixed) > carried + 0.1
    # The other arm's positions come from the user's context, in the query too.
    lwr_7 = plant.GetBodyByName("lwr_link_7")
    shown = robot.query_object().GetPoseInWorld(plant.GetBodyFrameIdOrThrow(lwr_7.index()))
    expected = plant.EvalBodyPoseInWorld(plant_context, lwr_7)
    np.testing.assert_allclose(shown.GetAsMatrix4(), expected.GetAsMatrix4(), atol=1e-14)
    # The user's whole diagram context is unchanged: plant state and scene graph.
    np.testing.assert_array_equal(
        root.get_continuous_state_vector().CopyToVector(),
        before.get_continuous_state_vector().CopyToVector(),
    )
    np.testing.assert_array_equal(plant.GetPositions(plant_context, iiwa_instance), np.zeros(7))
    # Their scene graph still shows their configuration (the iiwa at q = 0), not ours.
    users_query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(root))
    iiwa_7 = plant.GetBodyByName("iiwa_link_7")
    np.testing.assert_array_equal(
        users_query.GetPoseInWorld(plant.GetBodyFrameIdOrThrow(iiwa_7.index())).GetAsMatrix4(),
        plant.EvalBodyPoseInWorld(plant.GetMyContextFromRoot(before), iiwa_7).GetAsMatrix4(),
    )


def test_from_plant_refuses_a_scene_graph_that_is_not_the_plants(iiwa):
    diagram, plant, iiwa_instance, _ = _cell_with_two_arms()
    with pytest.raises(RobotModelError, match="not registered with this scene graph"):
        Robot.from_plant(
            plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance,
            scene_graph=iiwa.scene_graph,
        )  # fmt: skip
    with pytest.raises(RobotModelError, match="not a subsystem of the given diagram"):
        Robot.from_plant(
            plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance,
            diagram=iiwa.diagram,
        )  # fmt: skip
    bare = Robot.from_plant(plant, end_effector_frame="iiwa_link_ee", model_instance=iiwa_instance)
    with pytest.raises(RobotModelError, match="no SceneGraph.*scene_graph="):
        bare.query_object()


def test_a_robot_loaded_in_a_cell_sees_the_cell():
    from drake_collab import Cell
    from drake_collab.schema.cell import CELL_MODEL_NAME, Pedestal

    cell = Cell.table_left()
    cell.pedestal = Pedestal(height=0.5)
    robot = load_robot("iiwa14", cell=cell)
    assert robot.cell is cell
    query = robot.query_object(robot.rest_posture)
    inspector = query.inspector()
    instance = robot.plant.GetModelInstanceByName(CELL_MODEL_NAME)

    def owner(geometry_id):
        return robot.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id)).model_instance()

    pairs = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=10.0)
    with_cell = [p for p in pairs if instance in (owner(p.id_A), owner(p.id_B))]
    assert with_cell and all(p.distance > 0 for p in with_cell)  # the rest posture is clear
    # The base stands on the pedestal: that contact is filtered, the moving links are not.
    names = {inspector.GetName(p.id_A) + " " + inspector.GetName(p.id_B) for p in with_cell}
    assert any("pedestal" in n and "link_2" in n for n in names)
    link_0 = robot.plant.GetBodyFrameIdOrThrow(robot.plant.GetBodyByName("iiwa_link_0").index())
    base_ids = set(inspector.GetGeometries(link_0))
    assert not any({p.id_A, p.id_B} & base_ids for p in with_cell)


# ------------------------------------------------------------------ the source
def test_a_loaded_robot_knows_its_source_and_rebuilds_from_it(iiwa, lwr):
    assert iiwa.source == RobotSource(name="iiwa14")
    assert lwr.source == RobotSource(name="lwr4")
    again = load_robot(lwr.source)
    assert again.name == "lwr4" and again.joint_names == lwr.joint_names
    q = np.array([0.3, -0.4, 0.5, 1.2, 0.2, -0.7, -0.1])
    np.testing.assert_array_equal(
        again.end_effector_pose(q).GetAsMatrix4(), lwr.end_effector_pose(q).GetAsMatrix4()
    )


def test_robot_source_yaml_round_trip_and_a_file_source(tmp_path):
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    source = yaml_load_typed(schema=RobotSource, data="{name: lwr4}").validate()
    assert source == RobotSource(name="lwr4")
    url = "package://drake_collab_models/kuka_iiwa14/iiwa14.urdf"
    robot = load_robot(url, end_effector="iiwa_link_7", packages={"spare": str(tmp_path)})
    assert robot.source == RobotSource(
        name="iiwa14", url=url, packages={"spare": str(tmp_path)}, end_effector="iiwa_link_7"
    )
    text = yaml_dump_typed(robot.source)
    back = yaml_load_typed(schema=RobotSource, data=text).validate()
    assert back == robot.source
    rebuilt = load_robot(back)
    assert rebuilt.end_effector_frame.name() == "iiwa_link_7"
    # A user's URL brings the URL's defaults, not the shipped model's rest posture.
    np.testing.assert_array_equal(rebuilt.rest_posture, np.zeros(7))


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"name": "ur5"}, r"'ur5' is not a shipped model \(iiwa14, lwr4\).*robot.url"),
        ({"name": ""}, "robot.name must be a non-empty string"),
        ({"name": "arm", "url": "arm.txt"}, "neither a package:// URL nor a model file"),
        ({"packages": {"a": 3}}, "robot.packages must map package names to folders"),
        ({"end_effector": ""}, "robot.end_effector must be a frame name or null"),
    ],
)
def test_robot_source_validation_names_the_field(fields, message):
    with pytest.raises(ConfigError, match=message):
        RobotSource(**fields).validate()
