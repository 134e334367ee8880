"""Answers an engineer and the partner accept, on data the project's generators did not make.

A handover written the way an outsider would, with Drake directly: the robot's
part is forward kinematics of a smooth iiwa14 joint path (its joints keep
≥ 11° from their limits), the human reaches from across, the whole recording
sits at a placement the optimiser does not know, and humans work in one tight
spot (σ = 8 cm). The answer must reach every frame (≤ 1 mm, ≤ 1°), keep every
joint ≥ 10° inside its limits, start the human where humans work (≤ 2σ), and
come with a timing inside the arm's velocity and acceleration limits.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_collab import CollaborativeDemo, HumanWorkspaceModel, Trajectory, optimize_placement
from drake_collab.drake.robot import models_path, register_package

MARGIN = np.deg2rad(10.0)


def _drake_iiwa():
    """The shipped iiwa14 parsed by Drake alone (no drake_collab robot code)."""
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (model,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0"))
    plant.Finalize()
    return plant


def _outsider_handover(num: int = 30):
    plant = _drake_iiwa()
    context = plant.CreateDefaultContext()
    lo, hi = plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits()
    q_start = np.array([0.3, 0.6, -0.2, -1.6, 0.4, 0.9, 0.2])
    q_meet = np.array([-0.2, 0.9, 0.3, -1.1, -0.3, 0.6, -0.4])
    s = np.linspace(0.0, 1.0, num)
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum jerk
    q_path = q_start + np.outer(blend, q_meet - q_start)
    assert np.min(np.minimum(q_path - lo, hi - q_path)) > np.deg2rad(11.0)
    ee = plant.GetFrameByName("iiwa_link_ee")
    poses = []
    for q in q_path:
        plant.SetPositions(context, q)
        poses.append(ee.CalcPoseInWorld(context))
    p_robot = np.array([X.translation() for X in poses])
    quat_robot = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
    # The human starts 1.1 m in front, hand at 1 m height, and reaches the meeting point.
    human_start = np.array([1.15, -0.1, 1.0])
    p_human = human_start + np.outer(blend, p_robot[-1] + [0.05, 0.0, 0.0] - human_start)
    times = np.linspace(0.0, 2.0, num)
    # Record it all in a motion-capture frame at an unknown placement.
    X_WD = RigidTransform(RotationMatrix.MakeZRotation(0.7), [0.4, -0.3, 0.0])
    X_DW = X_WD.inverse()
    robot_D = np.array([X_DW.multiply(p) for p in p_robot])
    human_D = np.array([X_DW.multiply(p) for p in p_human])
    R_DW = X_DW.rotation()
    quat_D = np.array([
        (R_DW.multiply(RotationMatrix(_quat(q)))).ToQuaternion().wxyz() for q in quat_robot
    ])  # fmt: skip
    demo = CollaborativeDemo(
        Trajectory(times, human_D), Trajectory(times, robot_D, quat_D), name="outsider"
    )
    rng = np.random.default_rng(7)
    spot = rng.normal(human_start, [0.08, 0.08, 0.04], size=(600, 3))
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(spot)
    return demo, model, human_start


def _quat(wxyz):
    from pydrake.common.eigen_geometry import Quaternion

    return Quaternion(np.asarray(wxyz) / np.linalg.norm(wxyz))


@pytest.fixture(scope="module")
def outsider(iiwa):
    demo, model, human_start = _outsider_handover()
    result = optimize_placement(demo, model, robot=iiwa, restarts=4, seed=0, max_iterations=40,
                                progress=False)  # fmt: skip
    return demo, model, human_start, result


def test_every_frame_is_reached_with_every_joint_clear_of_its_limits(outsider):
    _, _, _, result = outsider
    assert result.reachable.all()
    assert result.position_error.max() <= 1e-3
    assert np.rad2deg(np.nanmax(result.orientation_error)) <= 1.0
    assert result.joint_margin.min() >= MARGIN - 1e-6
    assert not result.metadata["joint_margin_relaxed"]


def test_the_human_starts_where_humans_work(outsider):
    _, _, _, result = outsider
    assert result.human_comfort <= 2.0
    assert "where humans work" in result.summary()
    assert "joint margin: smallest" in result.summary()


def test_the_retimed_motion_is_inside_the_limits_and_keeps_the_handover_in_step(outsider, iiwa):
    _, _, _, result = outsider
    retiming = result.retime(robot=iiwa)
    t, q, qd, qdd = retiming.sample(1000.0)  # ≥ 500 Hz
    assert np.all(np.abs(qd) <= iiwa.velocity_limits * (1 + 1e-3))
    assert np.all(np.abs(qdd) <= retiming.acceleration_limits * (1 + 1e-3))
    assert retiming.slowdown >= 1.0 - 1e-9
    slope = np.diff(retiming.demo_time(t)) / np.diff(t)
    assert np.all(slope <= 1.0 + 1e-6)  # never faster than the demonstration
    # FK of the retimed path at the demonstrated frames lands on the placed path.
    frames = retiming.frame_times
    q_frames = np.array([retiming.q.value(tf).ravel() for tf in frames])
    reached = np.array([iiwa.end_effector_pose(qf).translation() for qf in q_frames])
    assert np.max(np.linalg.norm(reached - result.placed_demo.robot.positions, axis=1)) <= 1e-3
    # The partner is slowed the same way: the human at new time t is the placed
    # human at demonstration time time_map(t).
    human = retiming.human
    expected = result.placed_demo.human.resample_at(retiming.demo_time(human.times))
    np.testing.assert_allclose(human.positions, expected.positions, atol=1e-9)


def _check_requirements(result, robot):
    assert result.reachable.all()
    assert result.position_error.max() <= 1e-3
    assert np.rad2deg(np.nanmax(result.orientation_error)) <= 1.0
    assert result.joint_margin.min() >= MARGIN - 1e-6
    assert result.human_comfort <= 2.0
    retiming = result.retime(robot=robot)
    _, _, qd, qdd = retiming.sample(500.0)
    assert np.all(np.abs(qd) <= robot.velocity_limits * (1 + 1e-3))
    assert np.all(np.abs(qdd) <= retiming.acceleration_limits * (1 + 1e-3))
    return retiming


def test_make_demos_handover_meets_the_requirements(iiwa):
    from drake_collab import Cell, synthetic

    demo = synthetic.handover(seed=0).smoothed(0.1).resample(15.0)
    cell = Cell.table_left()
    model = HumanWorkspaceModel(random_state=0).fit(
        synthetic.workspace_recording(cell, num_points=1000, seed=0)
    )
    result = optimize_placement(demo, model, robot=iiwa, restarts=2, seed=0, cell=cell,
                                progress=False)  # fmt: skip
    retiming = _check_requirements(result, iiwa)
    assert retiming.slowdown >= 1.0 - 1e-9


@pytest.mark.slow
def test_the_real_kth_handover_places_in_both_cells_and_both_roles(realdata, iiwa):
    from drake_collab import Cell, CostWeights, synthetic
    from drake_collab.datasets import kth_handover
    from drake_collab.search.roles import optimize_roles

    take = kth_handover(realdata / "kth_handover_sample", robot="giver")
    demo = take.active_segment().smoothed(0.1).resample(10.0)
    for cell in (Cell.table_left(), Cell.table_right()):
        model = HumanWorkspaceModel(random_state=0).fit(
            synthetic.workspace_recording(cell, num_points=1000, seed=0)
        )
        ranked = optimize_roles(
            demo, model, robot=iiwa, cell=cell, restarts=2, seed=0, max_iterations=40,
            progress=False,
            # People hand over faster than a KUKA joint turns: the tempo term keeps
            # a timing Toppra can find (without it: none at 30 Hz, BUILD_NOTES).
            weights=CostWeights(tempo=1.0),
        )  # fmt: skip
        assert {answer.robot_part for answer in ranked} == {"giver", "taker"}
        for answer in ranked:
            _check_requirements(answer.result, iiwa)
            # The partner's 13 body segments as capsules, and the wrist sphere.
            clearance = answer.result.human_clearance
            assert clearance is not None and clearance.min() >= 0.10 - 2e-3, answer.robot_part


@pytest.fixture(scope="module")
def table_under_the_blind_optimum(iiwa):
    """A table just under the path the collision-blind optimum takes."""
    from dataclasses import replace

    from drake_collab import Cell, CostWeights
    from drake_collab.schema.cell import Table

    demo, model, _ = _outsider_handover()
    blind = optimize_placement(demo, model, robot=iiwa, restarts=3, seed=0, max_iterations=40,
                               weights=replace(CostWeights(), clearance=0.0),
                               progress=False)  # fmt: skip
    path = blind.placed_demo.robot.positions
    center = path[:, :2].mean(axis=0)
    table = Table(center=center.tolist(), size=[0.5, 0.4], height=float(path[:, 2].min()) + 0.01,
                  thickness=0.05)  # fmt: skip
    return demo, model, blind, Cell(tables=[table], work_spots=[])


def test_the_default_moves_off_a_table_the_blind_optimum_goes_through(
    table_under_the_blind_optimum, iiwa, tmp_path
):
    from drake_collab import PlacementBounds
    from drake_collab.report.site import write_report

    demo, model, blind, cell = table_under_the_blind_optimum
    aware = optimize_placement(demo, model, robot=iiwa, cell=cell, restarts=3, seed=0,
                               max_iterations=40, progress=False)  # fmt: skip
    assert aware.reachable.all()
    assert aware.clearance is not None and aware.clearance.min() >= 0.05 - 1e-3
    # The paper's method is collision-blind: near the blind optimum it drives the
    # arm through the table, and says so.
    t = blind.theta
    near = PlacementBounds(x=(t.x - 0.01, t.x + 0.01), y=(t.y - 0.01, t.y + 0.01),
                           yaw=(t.yaw - 0.01, t.yaw + 0.01))  # fmt: skip
    paper = optimize_placement(demo, model, robot=iiwa, cell=cell, method="paper", bounds=near,
                               restarts=1, max_iterations=2, progress=False)  # fmt: skip
    assert paper.clearance is not None and paper.clearance.min() < 0.0
    assert "below the 5 cm margin" in paper.summary()
    saved = paper.save(tmp_path / "paper.npz")
    index = write_report(saved, tmp_path / "report", robot=iiwa, landscape_resolution=3,
                         landscape_margin=0.1)  # fmt: skip
    assert (index.parent / "clearances.png").stat().st_size > 1000
    assert "clearances.png" in index.read_text(encoding="utf-8")
