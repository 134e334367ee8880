"""θ and the whole joint path in one program (``search/path_program.py``): the constraints'
Jacobian against central differences, a known answer recovered from a perturbed start,
and the repair of a tool path's answer where the search's misses the joint step.

Kept small: ≤ 6 waypoints, one restart, a few iterations, one worker.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drake_collab import (
    CollaborativeDemo,
    ConfigError,
    HumanWorkspaceModel,
    Placement,
    PlacementCost,
    Scenario,
    Trajectory,
    optimize_placement,
)
from drake_collab.geometry.rotations import matrix_to_quaternion
from drake_collab.results.metadata import RunMetadata
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.solvers import placement_ik_config
from drake_collab.search.optimizer import _with_floor, default_bounds
from drake_collab.search.path_program import STEP_SLACK, PathProgram, repair_with_path_program
from drake_collab.synthetic import handover

STEP = 0.2  # [rad] B*'s bound between waypoints


def _walk(robot, num: int, seed: int, step: float = 0.15) -> np.ndarray:
    """A random joint path from the rest posture, each step uniform in ±``step`` [rad]."""
    rng = np.random.default_rng(seed)
    q = [robot.rest_posture.copy()]
    for _ in range(num - 1):
        q.append(np.clip(q[-1] + rng.uniform(-step, step, robot.num_joints),
                         robot.lower_limits, robot.upper_limits))  # fmt: skip
    return np.array(q)


def _tool_path(robot, q: np.ndarray) -> Trajectory:
    """The end effector's poses along q with the base at the origin (θ = 0 reaches it)."""
    poses = [robot.end_effector_pose(qi) for qi in q]
    return Trajectory(
        np.arange(len(q), dtype=float),
        np.array([X.translation() for X in poses]),
        matrix_to_quaternion(np.array([X.rotation().matrix() for X in poses])),
    )


def _scenario(**requirements) -> Scenario:
    """B*'s criteria: no joint margin, the joint step bounded, the floor kept clear."""
    scenario = Scenario(
        ik=replace(placement_ik_config(), joint_margin=0.0),
        requirements=RequirementsConfig(joint_margin=0.0, max_joint_step=STEP, **requirements),
    )
    _with_floor(scenario)
    return scenario


@pytest.fixture(scope="module")
def problem(iiwa):
    q = _walk(iiwa, 5, seed=3)
    path = _tool_path(iiwa, q)
    scenario = _scenario()
    cost = PlacementCost.for_scenario(
        scenario, robot=iiwa, demo=CollaborativeDemo.tool_path(path), workspace_model=None
    )
    bounds = default_bounds(iiwa, [cost.demo])
    return q, path, scenario, cost, PathProgram(cost, scenario, bounds)


def _check_theta_jacobian(program: PathProgram, theta: np.ndarray, q: np.ndarray) -> None:
    """d(constraints)/dθ against central differences."""
    _, d_theta, _ = program.constraints(theta, q)
    h = 1e-6
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        numeric = program.constraints(theta + e, q)[0] - program.constraints(theta - e, q)[0]
        np.testing.assert_allclose(d_theta[:, :, i], numeric / (2 * h), atol=1e-7)


def test_the_constraints_jacobian_matches_central_differences(problem):
    q, _, _, _, program = problem
    theta = np.array([0.1, -0.2, 0.4])
    q = q + 0.05
    _check_theta_jacobian(program, theta, q)
    _, _, d_q = program.constraints(theta, q)
    h = 1e-6
    frame = 2
    for j in range(q.shape[1]):
        e = np.zeros_like(q)
        e[frame, j] = h
        numeric = program.constraints(theta, q + e)[0] - program.constraints(theta, q - e)[0]
        np.testing.assert_allclose(d_q[frame, :, j], numeric[frame] / (2 * h), atol=1e-7)
        # Frame n's rows depend on q_n alone.
        others = np.delete(numeric, frame, axis=0)
        assert np.abs(others).max() < 1e-9
    # Rows: position (3), rotation (3 + its cosine), then the floor and the self clearance.
    assert program.rows == 7 + len(program.margins)
    assert [name for name, _ in program.margins] == ["cell", "self"]


def test_a_half_turn_is_not_taken_for_the_target_orientation(problem):
    q, _, _, _, program = problem
    at_target = program.constraints(np.zeros(3), q)[0]
    np.testing.assert_allclose(at_target[:, 6], 1.0, atol=1e-9)
    # Every target turned half a turn about z: R_err is a half-turn, whose
    # vee(skew) vanishes as at the target; only the cosine row (−1 < 0) refuses it.
    turned = program.constraints(np.array([0.0, 0.0, np.pi]), q)[0]
    assert np.abs(turned[:, 3:6]).max() < 1e-9
    np.testing.assert_allclose(turned[:, 6], -1.0, atol=1e-9)
    lower, _ = program._row_bounds()
    assert np.all(turned.ravel()[6 :: program.rows] < lower[6 :: program.rows])


def test_without_orientation_the_position_rows_jacobian_matches_central_differences(iiwa):
    q = _walk(iiwa, 3, seed=5)
    path = _tool_path(iiwa, q)
    untimed = Trajectory(path.times, path.positions)  # no orientations
    scenario = _scenario()
    cost = PlacementCost.for_scenario(
        scenario, robot=iiwa, demo=CollaborativeDemo.tool_path(untimed), workspace_model=None
    )
    program = PathProgram(cost, scenario, default_bounds(iiwa, [cost.demo]))
    assert program.rows == 3 + len(program.margins)
    _check_theta_jacobian(program, np.array([0.2, 0.1, -0.7]), q)


def test_a_perturbed_start_is_brought_onto_a_path_that_meets_every_constraint(problem, iiwa):
    q_true, path, scenario, cost, program = problem
    rng = np.random.default_rng(0)
    start = q_true + rng.uniform(-0.1, 0.1, q_true.shape)
    answer = program.solve(np.array([0.04, -0.03, 0.08]), start)
    assert answer.solved
    steps = np.abs(np.diff(answer.q, axis=0))
    assert steps.max() <= STEP - STEP_SLACK + 1e-6
    # Inside the limits exactly (B*'s referee allows 1e-9; SNOPT's bounds hold to 1e-6).
    assert np.all(answer.q >= iiwa.lower_limits) and np.all(answer.q <= iiwa.upper_limits)
    # Reach, by Drake's forward kinematics (not the program's chain).
    placed = cost.placed(Placement.from_array(answer.theta)).robot
    for k, qk in enumerate(answer.q):
        X = iiwa.end_effector_pose(qk)
        assert np.abs(X.translation() - placed.positions[k]).max() <= 1e-3
        w, x, y, z = placed.quaternions[k]
        R_T = np.array(
            [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
        )  # fmt: skip
        cos = (np.trace(R_T.T @ X.rotation().matrix()) - 1) / 2
        assert math.acos(min(1.0, cos)) <= scenario.ik.orientation_tolerance
    model = cost.clearance_model
    assert model.cell_clearance(answer.q).distance.min() >= scenario.clearance.cell_margin - 1e-6
    assert model.self_clearance(answer.q).distance.min() >= scenario.clearance.self_margin - 1e-6


def test_a_path_out_of_reach_everywhere_is_not_solved(problem, iiwa):
    q_true, path, scenario, _, _ = problem
    lifted = Trajectory(path.times, path.positions + [0.0, 0.0, 3.0], path.quaternions)
    cost = PlacementCost.for_scenario(
        scenario, robot=iiwa, demo=CollaborativeDemo.tool_path(lifted), workspace_model=None
    )
    program = PathProgram(cost, scenario, default_bounds(iiwa, [cost.demo]))
    assert not program.solve(np.zeros(3), q_true).solved


@pytest.fixture(scope="module")
def repaired(iiwa):
    # Each step up to 0.19 rad on every joint: at the search's answer the IK's own
    # path (one restart, two iterations) steps further.
    path = _tool_path(iiwa, _walk(iiwa, 6, seed=11, step=0.19))
    quick = dict(restarts=1, max_iterations=2, keyframes=None, workers=1, progress=False)
    off = optimize_placement(path, robot=iiwa, scenario=_scenario(path_starts=0), **quick)
    on = optimize_placement(path, robot=iiwa, scenario=_scenario(), **quick)
    return path, quick, off, on


def test_the_program_repairs_a_tool_path_whose_answer_steps_too_far(repaired):
    _, _, off, on = repaired
    records = {r.name: r for r in off.requirements}
    assert not all(records[n].met for n in ("reach", "joint step")), "the search alone met it"
    assert "path_program" not in off.metadata
    record = on.metadata["path_program"]
    assert record["won"] is not None and record["starts"] >= record["won"] + 1
    assert on.requirements.levels_met >= 3  # reach, safety, joints
    assert np.abs(np.diff(on.q, axis=0)).max() <= STEP
    assert on.all_reached
    # The record survives the result's JSON.
    assert RunMetadata.from_json(on.metadata.to_json()).path_program == record


def test_a_repaired_answer_reruns_exactly_from_its_scenario(repaired, iiwa):
    path, quick, _, on = repaired
    again = optimize_placement(path, robot=iiwa, scenario=on.scenario, **quick)
    assert again.theta == on.theta
    np.testing.assert_array_equal(again.q, on.q)


def test_an_answer_drakes_exact_distances_find_met_is_kept_and_its_record_mended(
    problem, monkeypatch
):
    from drake_collab.search import path_program  # noqa: PLC0415
    from drake_collab.search.answer import Found  # noqa: PLC0415

    q_true, _, scenario, cost, program = problem
    final = path_program.measured_at(cost, Placement(), q_true)
    exact = path_program._requirements(cost, Placement(), final, scenario.requirements,
                                       program.exact)  # fmt: skip
    assert exact.levels_met >= 3  # the generating path, by Drake: reach, safety, joints
    found = Found(runs=[], best=0, theta=Placement(), finals=[final], margin_relaxed=False,
                  evaluations=0, frame_solves=0, wall_time=1.0, workers=1,
                  exists={"self-collision": False})  # fmt: skip

    class ShortCapsules:  # what the capsules say where they run short of the links
        levels_met = 1

    monkeypatch.setattr(path_program, "requirements_at", lambda *args: ShortCapsules())
    kept, record = repair_with_path_program(cost, scenario, program.bounds, found)
    assert record is not None and record["starts"] == 0 and record["won"] is None
    assert kept.theta == found.theta and kept.finals == found.finals
    assert kept.exists["self-collision"] is True  # met, with every level above it
    assert kept.wall_time >= found.wall_time


def test_a_result_records_what_its_own_answer_meets_as_existing(problem, iiwa):
    # The search judges its candidates by the batched IK and can record "no placement
    # reaches every frame" where its answer, Drake's IK, does: the answer is one.
    from drake_collab.search import path_program  # noqa: PLC0415
    from drake_collab.search.answer import Found, take_result  # noqa: PLC0415

    q_true, _, scenario, cost, _ = problem
    final = path_program.measured_at(cost, Placement(), q_true)
    found = Found(runs=[], best=0, theta=Placement(), finals=[final], margin_relaxed=False,
                  evaluations=0, frame_solves=0, wall_time=1.0, workers=1,
                  exists={"reach": False, "joint step": None})  # fmt: skip
    result = take_result(cost, final, found, take=0, robot=iiwa, scenario=scenario,
                         with_cell=None, metadata={})  # fmt: skip
    reach = result.requirements["reach"]
    assert reach.met and reach.exists is True
    step = result.requirements["joint step"]
    assert step.exists is (True if step.met and result.requirements.levels_met >= 2 else None)


def test_a_demonstration_is_never_repaired_by_the_program(iiwa):
    demo = handover(duration=1.0, rate_hz=4.0, seed=0)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        np.random.default_rng(0).normal(0.0, 0.1, size=(50, 2))
    )
    scenario = _scenario()
    cost = PlacementCost.for_scenario(scenario, robot=iiwa, demo=demo, workspace_model=model)
    sentinel = object()
    found, record = repair_with_path_program(cost, scenario, None, sentinel)  # type: ignore[arg-type]
    assert found is sentinel and record is None


def test_a_shorter_path_gets_more_starts_for_the_same_frames_solved():
    from drake_collab.search.path_program import starts_for  # noqa: PLC0415

    assert [starts_for(16, n) for n in (64, 128, 32, 8, 6, 1)] == [16, 16, 32, 128, 128, 128]
    assert starts_for(0, 8) == 0  # no repair stays no repair


def test_a_shorter_path_chooses_its_first_posture_among_fewer():
    from drake_collab.search.path_program import FIRST_POSTURES, postures_for  # noqa: PLC0415

    assert [postures_for(n) for n in (64, 200, 32, 8, 2, 1)] == [
        FIRST_POSTURES, FIRST_POSTURES, FIRST_POSTURES // 2, FIRST_POSTURES // 8, 1, 1
    ]  # fmt: skip


def test_path_starts_is_checked():
    with pytest.raises(ConfigError, match=r"requirements.path_starts must be an integer >= 0"):
        RequirementsConfig(path_starts=-1).validate()
    scenario = Scenario(requirements=RequirementsConfig(path_starts=3))
    assert Scenario.from_yaml(scenario.to_yaml()).requirements.path_starts == 3


def test_the_exact_clearances_are_drakes_own_and_their_gradient_matches_central_differences(
    problem,
):
    from drake_collab.drake.clearance import cell_clearance  # noqa: PLC0415
    from drake_collab.search.answer import robot_with_cell  # noqa: PLC0415

    q_true, _, scenario, cost, program = problem
    exact = program.exact
    assert exact is not None and exact.measures_cell and exact.measures_self
    q = q_true.copy()
    q[:, 1] += 0.6  # the arm bent down towards the floor
    cell, d_cell, own, d_own = exact.evaluate(q, smoothing=1e-9)
    with_cell, _ = robot_with_cell(cost.robot, scenario)
    drake = cell_clearance(with_cell, q)
    near = drake < exact.max_distance
    assert near.any()
    np.testing.assert_allclose(cell[near], drake[near], atol=1e-9)
    # Smoothed, as the program uses it: gradients against central differences (a step
    # well above the convex-mesh distance's own noise, ~1e-7 m).
    h = 1e-3
    _, d_cell, _, d_own = exact.evaluate(q, smoothing=0.002)
    for j in range(q.shape[1]):
        e = np.zeros_like(q)
        e[:, j] = h
        plus, _, plus_own, _ = exact.evaluate(q + e, smoothing=0.002)
        minus, _, minus_own, _ = exact.evaluate(q - e, smoothing=0.002)
        np.testing.assert_allclose(d_cell[:, j], (plus - minus) / (2 * h), atol=2e-3)
        np.testing.assert_allclose(d_own[:, j], (plus_own - minus_own) / (2 * h), atol=2e-3)
    assert np.abs(d_cell).max() > 0.05  # the floor pulls on the bent arm


def test_the_violation_is_zero_where_solved_and_counts_each_excess_in_its_tolerance(problem):
    q_true, _, _, _, program = problem
    start = q_true + np.random.default_rng(0).uniform(-0.1, 0.1, q_true.shape)  # (as above)
    theta0 = np.array([0.04, -0.03, 0.08])
    answer = program.solve(theta0, start)
    assert answer.solved
    before = program.violation(answer.theta, answer.q)
    assert before <= 1e-3  # (SNOPT's tolerances)
    assert program.violation(theta0, start) > 1.0
    # Frame 2's target 1 cm along its own x: its first position row moves by −1 cm, and
    # the violation grows by that row's excess over its bound, in units of the bound.
    v0 = program.constraints(answer.theta, answer.q)[0][2, 0]
    b = program.position_bound
    saved = program.p_D
    program.p_D = saved.copy()
    program.p_D[2] += program.R_D[2] @ np.array([0.01, 0.0, 0.0])
    try:
        moved = program.violation(answer.theta, answer.q)
    finally:
        program.p_D = saved
    # (That row's own excess before, if SNOPT left one within its tolerance, is replaced.)
    expected = before - max(abs(v0) - b, 0.0) / b + (abs(v0 - 0.01) - b) / b
    assert moved == pytest.approx(expected, rel=1e-9, abs=1e-9)


def test_the_later_starts_try_random_postures_at_the_nearest_unsolved_end(iiwa):
    from drake_collab.geometry.placement import PlacementBounds  # noqa: PLC0415
    from drake_collab.search.path_program import FIRST_POSTURES, _LaterStarts  # noqa: PLC0415

    bounds = PlacementBounds(x=(-1.0, 1.0), y=(-0.5, 0.5), yaw=(-1.0, 1.0))
    ends = [np.array([0.3, 0.1, 0.2]), np.array([-0.2, 0.0, -0.1])]
    later = _LaterStarts(iiwa, bounds, ends, seed=0)  # (FIRST_POSTURES at a time)
    starts = [later.next() for _ in range(4)]
    # Before any unsolved answer: a θ in the bounds, then the search's ends in turn.
    for theta, firsts in starts[0::2]:
        assert firsts is None
        assert np.all(theta >= bounds.lower) and np.all(theta <= bounds.upper)
    assert [theta.tolist() for theta, _ in starts[1::2]] == [e.tolist() for e in ends]
    for _, firsts in starts[1::2]:
        assert firsts is not None and firsts.shape == (FIRST_POSTURES, iiwa.num_joints)
        assert np.all(firsts >= iiwa.lower_limits) and np.all(firsts <= iiwa.upper_limits)
    later.unsolved(np.array([0.5, 0.2, 0.3]), 4.0)
    later.unsolved(np.array([2.0, 0.1, 0.0]), 1.5)  # the nearest; projected into the bounds
    later.unsolved(np.array([0.0, 0.0, 0.0]), 9.0)
    later.unsolved(np.array([0.1, 0.1, 0.1]), float("nan"))  # not a measure: ignored
    later.next()  # (a θ in the bounds)
    theta, firsts = later.next()
    np.testing.assert_allclose(theta, [1.0, 0.1, 0.0])
    assert firsts is not None
    # The same seed draws the same starts.
    again = _LaterStarts(iiwa, bounds, ends, seed=0)
    np.testing.assert_array_equal(again.next()[0], starts[0][0])


def test_a_later_start_keeps_the_first_posture_whose_path_is_nearest(problem, iiwa):
    from drake_collab.search.path_program import _nearest_path  # noqa: PLC0415

    q_true, _, _, cost, program = problem
    rng = np.random.default_rng(4)
    firsts = np.vstack([iiwa.random_positions(rng, 3), q_true[:1]])
    chosen = _nearest_path(cost, program, np.zeros(3), firsts)
    violations = [
        program.violation(np.zeros(3), cost.evaluate(np.zeros(3), q_init=f, backend="batch").ik.q)
        for f in firsts
    ]
    assert program.violation(np.zeros(3), chosen) == pytest.approx(min(violations))
    assert chosen.shape == q_true.shape


def test_the_repair_feeds_every_unsolved_answer_to_the_later_starts(problem, monkeypatch):
    from drake_collab.search import path_program  # noqa: PLC0415
    from drake_collab.search.answer import Found  # noqa: PLC0415
    from drake_collab.search.path_program import ProgramAnswer  # noqa: PLC0415

    q_true, _, scenario, cost, program = problem
    scenario = replace(scenario, requirements=replace(scenario.requirements, path_starts=6))
    wrong = Placement(x=0.3)  # the generating path 0.3 m off: no frame reached
    final = path_program.measured_at(cost, wrong, q_true)
    found = Found(runs=[], best=0, theta=wrong, finals=[final], margin_relaxed=False,
                  evaluations=0, frame_solves=0, wall_time=1.0, workers=1,
                  exists={})  # fmt: skip
    # SNOPT replaced: start i ends unsolved at ends[i], with violations[i].
    ends = [np.array([0.01 * i, -0.02 * i, 0.1 * i]) for i in range(6)]
    measures = [5.0, 2.0, 7.0, 1.0, 3.0, 9.0]
    violations = {tuple(np.round(e, 9)): v for e, v in zip(ends, measures, strict=True)}
    started: list[np.ndarray] = []

    def solve(self, theta0, q0):
        started.append(np.asarray(theta0, dtype=float))
        return ProgramAnswer(theta=ends[len(started) - 1], q=np.asarray(q0), solved=False,
                             seconds=0.0)  # fmt: skip

    def violation(self, theta, q):
        return violations.get(tuple(np.round(np.asarray(theta, dtype=float), 9)), 1e9)

    monkeypatch.setattr(path_program.PathProgram, "solve", solve)
    monkeypatch.setattr(path_program.PathProgram, "violation", violation)
    kept, record = repair_with_path_program(cost, scenario, program.bounds, found)
    assert record is not None and record["starts"] == 6 and record["won"] is None
    assert kept.theta == found.theta
    # The answer with its own path, then with the rest posture's; then in turn a θ in
    # the bounds and the nearest unsolved end so far: after ends 0–2, end 1 (2.0); after
    # ends 3–4, end 3 (1.0).
    np.testing.assert_array_equal(started[0], wrong.to_array())
    np.testing.assert_array_equal(started[1], wrong.to_array())
    np.testing.assert_allclose(started[3], ends[1])
    np.testing.assert_allclose(started[5], ends[3])
    for k in (2, 4):
        assert np.all(started[k] >= program.bounds.lower)
        assert np.all(started[k] <= program.bounds.upper)
