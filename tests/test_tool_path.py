"""Robot-only tool paths (issue 21): a Trajectory placed with no partner and no workspace model.

Kept small: ≤ 10 frames, 2 restarts, 25 iterations, one worker.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from drake_collab import (
    Cell,
    CollaborativeDemo,
    HumanWorkspaceModel,
    InvalidInputError,
    MultiTakeResult,
    Placement,
    PlacementBounds,
    PlacementCost,
    PlacementResult,
    PlacementWarning,
    Scenario,
    Table,
    Trajectory,
    load_robot,
    optimize_placement,
)
from drake_collab.cli.main import main
from drake_collab.geometry.rotations import matrix_to_quaternion
from drake_collab.io.tabular import load_trajectory_csv, save_trajectory_csv
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.robot_source import RobotSource

FAST = dict(restarts=2, max_iterations=25, workers=1, progress=False)
# Where a test is about how an unmet requirement is reported, not about the path program
# that tries to mend it: a short path out of reach gets up to 8 · path_starts starts
# (measured: 128 starts on the 2-frame floor path took 128 s of its 145 s).
FEW_STARTS = RequirementsConfig(path_starts=2)
ROBOTS_DIR = Path(
    os.environ.get("DRAKE_COLLAB_ROBOTS")
    or Path(__file__).resolve().parents[2] / "shared" / "robots"
)


def _rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _fk_path(robot, q_path: np.ndarray, theta: Placement, duration: float = 4.0) -> Trajectory:
    """The tool frame's poses along q_path, expressed in a task frame placed at θ."""
    poses = [robot.end_effector_pose(q) for q in q_path]
    p_W = np.array([X.translation() for X in poses])
    R_W = np.array([X.rotation().matrix() for X in poses])
    back = _rz(-theta.yaw)
    p_D = (p_W - [theta.x, theta.y, 0.0]) @ back.T
    q_D = matrix_to_quaternion(np.einsum("ij,njk->nik", back, R_W))
    return Trajectory(np.linspace(0.0, duration, len(q_path)), p_D, q_D)


def _iiwa_path(robot, num: int = 8) -> tuple[Trajectory, Placement]:
    theta_true = Placement(0.35, -0.25, 0.8)
    s = np.linspace(0.0, 1.0, num)[:, None]
    q_path = robot.rest_posture + 0.35 * np.sin(np.pi * s) * np.array(
        [1.0, 0.4, -0.5, 0.5, 0.3, -0.5, 0.2]
    )
    return _fk_path(robot, q_path, theta_true), theta_true


@pytest.fixture(scope="module")
def placed(iiwa):
    path, theta_true = _iiwa_path(iiwa)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlacementWarning)  # a reachable path: no warning
        result = optimize_placement(path, robot=iiwa, seed=1, **FAST)
    return path, theta_true, result, time.perf_counter() - start


def test_a_tool_path_from_fk_of_a_known_placement_is_followed(placed, iiwa):
    path, theta_true, result, _ = placed
    assert isinstance(result, PlacementResult)
    assert result.all_reached and result.feasible
    assert result.position_error.max() < 1e-3
    assert np.nanmax(result.orientation_error) < np.deg2rad(0.5)
    # θ is not unique for a redundant arm: the placed path is what must be right.
    # The FK of the answer is the placed path, and the placed path is the given
    # one moved rigidly in the floor plane, its z as given.
    reached = np.array([iiwa.end_effector_pose(q).translation() for q in result.q])
    placed_p = result.placed_demo.robot.positions
    np.testing.assert_allclose(reached, placed_p, atol=1e-3)
    np.testing.assert_allclose(placed_p[:, 2], path.positions[:, 2], atol=1e-12)
    moved = path.positions @ _rz(result.theta.yaw).T + [result.theta.x, result.theta.y, 0.0]
    np.testing.assert_allclose(placed_p, moved, atol=1e-9)
    # The known placement meets the requirements too (the answer is one of several).
    cost = PlacementCost.for_result(result, workspace_model=None, robot=iiwa)
    assert cost.evaluate(theta_true, backend="batch").ik.success.all()


def test_no_partner_is_measured_and_the_summary_says_so(placed):
    _, _, result, _ = placed
    records = {r.name: r for r in result.requirements}
    for name in ("partner clearance", "human comfort"):
        assert not records[name].measured and records[name].met
        assert records[name].worst == "no partner"
    assert records["cell clearance"].measured  # the floor
    assert records["self-collision"].measured
    assert result.cost.human == 0.0 and result.cost.comfort == 0.0
    assert result.human_clearance is None and np.isnan(result.human_comfort)
    assert result.scenario.cell.floor_obstacle is True
    assert not result.placed_demo.has_partner
    text = result.summary()
    assert "partner: none" in text and "no partner" in text
    assert result.retime().human is None


def test_a_result_file_says_there_is_no_partner_and_round_trips(placed, tmp_path):
    _, _, result, _ = placed
    out = result.save(tmp_path / "path.npz")
    with np.load(out) as data:
        assert json.loads(str(data["meta"]))["partner"] is False
        assert "human_p" not in data.files
    loaded = PlacementResult.load(out)
    assert not loaded.placed_demo.has_partner
    np.testing.assert_array_equal(loaded.q, result.q)
    np.testing.assert_array_equal(
        loaded.placed_demo.robot.positions, result.placed_demo.robot.positions
    )
    assert [(r.name, r.met, r.measured) for r in loaded.requirements] == [
        (r.name, r.met, r.measured) for r in result.requirements
    ]
    assert loaded.scenario.cell.floor_obstacle is True
    assert loaded.summary() == result.summary()


def test_a_path_out_of_reach_is_said_so(iiwa):
    path, _ = _iiwa_path(iiwa, num=4)
    far = Trajectory(path.times, path.positions + [0.0, 0.0, 3.0], path.quaternions)
    bounds = PlacementBounds(x=(-0.5, 0.5), y=(-0.5, 0.5))
    with pytest.warns(PlacementWarning, match="'reach'.*out of reach everywhere"):
        result = optimize_placement(far, robot=iiwa, bounds=bounds, **FAST)
    assert not result.reachable.any()
    # No placement reaches it: the repair gets no extra starts for a short path.
    record = result.metadata.get("path_program")
    assert record is None or record["starts"] <= RequirementsConfig().path_starts


def test_a_tool_path_with_a_workspace_model_is_refused(iiwa):
    path, _ = _iiwa_path(iiwa, num=3)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        np.random.default_rng(0).normal(0.0, 0.1, size=(50, 2))
    )
    with pytest.raises(InvalidInputError, match="a tool path has no partner"):
        optimize_placement(path, model, robot=iiwa, **FAST)
    with pytest.raises(InvalidInputError, match="a tool path has no partner"):
        PlacementCost(iiwa, CollaborativeDemo.tool_path(path), model)
    demo = CollaborativeDemo(path, path)
    with pytest.raises(InvalidInputError, match="mix demonstrations and tool paths"):
        optimize_placement([demo, path], model, robot=iiwa, **FAST)
    with pytest.raises(InvalidInputError, match="no roles to swap"):
        CollaborativeDemo.tool_path(path).swapped()


def test_the_floor_is_a_requirement_that_can_fail(iiwa):
    # A straight line 2 cm above the floor, the tool pointing down: the flange's
    # link reaches below 5 cm wherever the robot stands.
    n = 2
    positions = np.c_[np.linspace(0.5, 0.6, n), np.zeros(n), np.full(n, 0.02)]
    down = np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))
    low = Trajectory(np.arange(n) * 1.0, positions, down)
    bounds = PlacementBounds(x=(-0.3, 0.3), y=(-0.3, 0.3))
    quick = {**FAST, "max_iterations": 10, "requirements": FEW_STARTS}
    with pytest.warns(PlacementWarning, match="'cell clearance' not met"):
        result = optimize_placement(low, robot=iiwa, bounds=bounds, **quick)
    records = {r.name: r for r in result.requirements}
    assert not records["cell clearance"].met
    # The exact referee (Drake's SceneGraph) measured the floor too.
    assert result.clearance is not None and result.clearance.min() < 0.05
    # The cell says otherwise: no floor, nothing to keep clear of.
    no_floor = Scenario(cell=Cell(work_spots=[], floor_obstacle=False))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlacementWarning)
        free = optimize_placement(low, robot=iiwa, scenario=no_floor, bounds=bounds, **quick)
    assert {r.name: r for r in free.requirements}["cell clearance"].met
    assert free.scenario.cell.floor_obstacle is False


def test_the_floor_obstacle_is_geometry_and_round_trips(tmp_path):
    cell = Cell(tables=[Table(center=[0.7, 0.0])], work_spots=[], floor_obstacle=True)
    floor = [s for s in cell.shapes() if s.kind == "floor"]
    assert len(floor) == 1
    top = floor[0].X_WG.translation()[2] + 0.5 * floor[0].shape.height()
    assert top == pytest.approx(0.0)
    sdf = tmp_path / "cell.sdf"
    sdf.write_text(cell.to_sdf())
    again = Cell.from_sdf(sdf)
    assert again.floor_obstacle is True and len(again.tables) == 1 and not again.boxes
    scenario = Scenario(cell=cell)
    assert Scenario.from_yaml(scenario.to_yaml()).cell.floor_obstacle is True
    # Demonstrations keep the cell as it was: no floor unless asked for.
    assert Cell().floor_obstacle is None
    assert not any(s.kind == "floor" for s in Cell().shapes())


def test_several_tool_paths_get_one_placement(iiwa):
    path, _ = _iiwa_path(iiwa, num=4)
    half = Trajectory(path.times[:2], path.positions[:2], path.quaternions[:2])
    result = optimize_placement([path, half], robot=iiwa, **FAST)
    assert isinstance(result, MultiTakeResult)
    assert all(not take.placed_demo.has_partner for take in result.takes)
    assert result.all_reached


def test_the_ur10e_follows_a_tool_path(tmp_path):
    urdf = ROBOTS_DIR / "ur10e" / "ur10e.urdf"
    if not urdf.is_file():
        pytest.skip(f"vendor robots not found at {ROBOTS_DIR} (DRAKE_COLLAB_ROBOTS)")
    robot = load_robot(RobotSource(name="ur10e", url=str(urdf), end_effector="tool0"))
    q_bent = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])
    s = np.linspace(0.0, 1.0, 6)[:, None]
    q_path = q_bent + 0.3 * np.sin(np.pi * s) * np.array([1.0, 0.4, -0.5, 0.5, 0.3, -0.5])
    path = _fk_path(robot, q_path, Placement(0.3, -0.2, 0.6))
    start = time.perf_counter()
    result = optimize_placement(path, robot=robot, seed=1, **FAST)
    assert time.perf_counter() - start < 30.0
    assert result.all_reached
    assert result.position_error.max() < 1e-3
    assert {r.name: r for r in result.requirements}["cell clearance"].measured


def _seam_csv(path: Path, *, timed: bool = True) -> None:
    n = 4
    positions = np.c_[np.linspace(0.45, 0.65, n), np.full(n, 0.1), np.full(n, 0.5)]
    trajectory = Trajectory(np.arange(n) * 0.5, positions, np.tile([0.0, 1.0, 0.0, 0.0], (n, 1)))
    save_trajectory_csv(path, trajectory)
    if not timed:
        lines = path.read_text().splitlines()
        path.write_text("\n".join(line.split(",", 1)[1] for line in lines) + "\n")


def test_an_untimed_csv_gets_samples_one_second_apart(tmp_path):
    _seam_csv(tmp_path / "seam.csv", timed=False)
    path = load_trajectory_csv(tmp_path / "seam.csv", untimed_period=1.0)
    np.testing.assert_array_equal(path.times, [0.0, 1.0, 2.0, 3.0])
    assert path.has_orientation


def test_cli_optimize_places_a_tool_path_next_to_a_table(tmp_path, capsys):
    _seam_csv(tmp_path / "seam.csv")
    (tmp_path / "cell.yaml").write_text(
        "tables: [{center: [0.0, -0.9], size: [0.8, 0.6], height: 0.4}]\nwork_spots: []\n"
    )
    out = tmp_path / "out" / "seam.npz"
    args = ["optimize", "--path", str(tmp_path / "seam.csv"), "--robot", "iiwa14",
            "--cell", str(tmp_path / "cell.yaml"), "--restarts", "2", "--quiet",
            "--out", str(out)]  # fmt: skip
    config = tmp_path / "fast.yaml"
    config.write_text("max_iterations: 20\nworkers: 1\n")
    assert main([*args, "--config", str(config)]) == 0
    printed = capsys.readouterr().out
    assert "partner: none" in printed
    result = PlacementResult.load(out)
    assert not result.placed_demo.has_partner
    assert result.scenario.cell.floor_obstacle is True and len(result.scenario.cell.tables) == 1
    assert (tmp_path / "out" / "seam_joints.csv").is_file()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--demo", "{f}/demo.npz"], "--path and --demo both given"),
        (["--workspace", "{f}/points.csv"], "a tool path has no partner"),
        (["--cell", "{f}/cell.txt"], "expected a cell YAML"),
    ],
)
def test_cli_refuses_a_path_with_demo_options(tmp_path, capsys, extra, message):
    _seam_csv(tmp_path / "seam.csv")
    args = [a.replace("{f}", str(tmp_path)) for a in extra]
    code = main(["optimize", "--path", str(tmp_path / "seam.csv"), *args, "--quiet",
                 "--out", str(tmp_path / "r.npz")])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_the_report_of_a_tool_path_skips_the_partner_figures(placed, tmp_path):
    from drake_collab.report.site import write_report

    _, _, result, _ = placed
    saved = result.save(tmp_path / "path.npz")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no figure or scene fails
        write_report(saved, tmp_path / "report", landscape_resolution=4)
    manifest = json.loads((tmp_path / "report" / "report.json").read_text())
    assert "workspace.png" not in manifest["files"]
    assert {"placement.png", "landscape.png", "scene.html"} <= set(manifest["files"])
    assert any("no partner" in note for note in manifest["notes"])


def _folded_path(robot, frames=4):
    """A tool path from FK of a posture that folds the iiwa onto itself (Drake: ~11 cm deep)."""
    q0 = np.array([0.0, -2.094, 0.0, 2.094, 0.0, 0.8, 0.0])
    qs = np.array([q0 + [0, 0, 0, 0, 0, 0, a] for a in np.linspace(0.0, 0.6, frames)])
    poses = [robot.end_effector_pose(q) for q in qs]
    return qs, Trajectory(
        np.linspace(0.0, 3.0, frames),
        np.array([X.translation() for X in poses]),
        np.array([X.rotation().ToQuaternion().wxyz() for X in poses]),
    )


def test_self_collision_is_refused_where_the_placement_can_avoid_it_and_said_where_not(iiwa):
    from drake_collab.batch.clearance import ClearanceApproximation
    from drake_collab.drake.clearance import self_clearance

    qs, path = _folded_path(iiwa)
    searched = ClearanceApproximation(iiwa).self_pair_bodies  # the pairs reported
    assert self_clearance(iiwa, qs, pairs=searched).max() < -0.05  # the solution folds the arm
    options = dict(restarts=2, max_iterations=25, workers=1, progress=False, seed=0,
                   cell=Cell(floor_obstacle=False))  # fmt: skip
    free = optimize_placement(path, robot=iiwa, **options)
    assert free.requirements["reach"].met and free.requirements["self-collision"].met
    assert free.self_clearance is not None and free.self_clearance.min() >= 0.0
    # Reported on the pairs the search keeps clear (three or more joints apart).
    np.testing.assert_array_equal(free.self_clearance, self_clearance(iiwa, free.q, pairs=searched))
    # Pinned at the recorded base placement, only folded solutions reach the path: reach
    # comes first, and the self-collision is reported, by Drake's exact check.
    pinned = PlacementBounds(x=(-0.01, 0.01), y=(-0.01, 0.01), yaw=(-0.01, 0.01))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        folded = optimize_placement(path, robot=iiwa, bounds=pinned, requirements=FEW_STARTS,
                                    **options)  # fmt: skip
    record = folded.requirements["self-collision"]
    assert folded.requirements["reach"].met
    assert not record.met and record.achieved < 0 and record.exists is False
    assert folded.self_clearance.min() == pytest.approx(record.achieved)
    assert any("'self-collision' not met" in str(w.message) for w in caught)
    assert not any("no cell clearance reported" in str(w.message) for w in caught)


def _walk_path(robot, frames: int, step: float, seed: int) -> Trajectory:
    """FK of a random joint walk from the rest posture, each joint ≤ ``step`` [rad] a frame."""
    rng = np.random.default_rng(seed)
    q = [robot.rest_posture]
    for _ in range(frames - 1):
        q.append(np.clip(q[-1] + rng.uniform(-step, step, robot.num_joints),
                         robot.lower_limits + 0.2, robot.upper_limits - 0.2))  # fmt: skip
    return _fk_path(robot, np.array(q), Placement(0.0, 0.0, 0.0), duration=float(frames))


def test_a_joint_step_bound_is_a_requirement_met_where_the_path_allows_it(iiwa):
    path = _walk_path(iiwa, 8, 0.15, seed=5)
    bound = 0.2
    requirements = RequirementsConfig(max_joint_step=bound)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlacementWarning)  # every requirement met: no warning
        result = optimize_placement(path, robot=iiwa, seed=0, requirements=requirements, **FAST)
    record = result.requirements["joint step"]
    assert record.measured and record.met and result.feasible
    assert np.abs(np.diff(result.q, axis=0)).max() <= bound + 1e-3
    assert record.achieved == pytest.approx(np.rad2deg(np.abs(np.diff(result.q, axis=0)).max()))
    # Saved and loaded with the scenario: the bound is still required.
    assert result.scenario is not None and result.scenario.requirements.max_joint_step == bound


def test_a_joint_step_bound_the_path_cannot_meet_is_said_with_its_frames(iiwa):
    from drake_collab.schema.requirements import RequirementsConfig

    path = _walk_path(iiwa, 4, 0.15, seed=6)
    tiny = RequirementsConfig(max_joint_step=0.01, path_starts=FEW_STARTS.path_starts)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = optimize_placement(path, robot=iiwa, seed=0, restarts=1, max_iterations=10,
                                    workers=1, progress=False, requirements=tiny)  # fmt: skip
    record = result.requirements["joint step"]
    assert not record.met and record.frames and record.shortfall > 0
    assert result.requirements["reach"].met  # a higher level is not given up for it
    messages = [str(w.message) for w in caught if w.category is PlacementWarning]
    (message,) = [m for m in messages if "'joint step'" in m]
    assert "required ≤ 0.6°" in message and "NOT met" in message
