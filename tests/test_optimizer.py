"""Placement optimisation: the paper's acceptance cases, kept small (≤ 40 frames, ≤ 3 restarts)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from drake_collab import (
    Cell,
    CollaborativeDemo,
    ConfigError,
    CostWeights,
    HumanWorkspaceModel,
    InvalidInputError,
    Placement,
    PlacementBounds,
    PlacementCost,
    PlacementResult,
    PlacementWarning,
    Trajectory,
    optimize_placement,
    synthetic,
)
from drake_collab.exceptions import NotFittedError
from drake_collab.search.descent import finite_difference_gradient

FAST = dict(restarts=2, max_iterations=25, progress=False)


def _to_demo_frame(points_W, theta: Placement):
    """Inverse of the placement: p_D = Rz(−yaw)·(p_W − (x, y, 0))."""
    c, s = np.cos(theta.yaw), np.sin(theta.yaw)
    d = points_W - [theta.x, theta.y, 0.0]
    return np.c_[c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]]


def _recovery_problem(robot, num=30):
    """A robot part from FK of a smooth joint path, expressed in a demo frame at a known θ."""
    theta_true = Placement(0.35, -0.25, 0.8)
    s = np.linspace(0, 1, num)[:, None]
    q_path = robot.rest_posture + 0.35 * np.sin(np.pi * s) * np.array(
        [1.0, 0.4, -0.5, 0.5, 0.3, -0.5, 0.2]
    )
    p_W = np.array([robot.end_effector_pose(q).translation() for q in q_path])
    times = np.linspace(0.0, 1.5, num)
    human_start_W = np.array([1.05, 0.15, 1.0])
    human_W = human_start_W + np.linspace(0, 1, num)[:, None] * (p_W[num // 2] - human_start_W)
    demo = CollaborativeDemo(
        Trajectory(times, _to_demo_frame(human_W, theta_true)),
        Trajectory(times, _to_demo_frame(p_W, theta_true)),
        name="recovery",
    )
    rng = np.random.default_rng(3)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        rng.normal(human_start_W[:2], 0.06, size=(300, 2))
    )
    return demo, model, human_start_W


@pytest.fixture(scope="module")
def recovery(iiwa):
    demo, model, human_start = _recovery_problem(iiwa)
    weights = CostWeights(human=2.0, human_term="log_density")
    result = optimize_placement(demo, model, robot=iiwa, weights=weights, seed=1, **FAST)
    return demo, model, human_start, weights, result


def test_recovery_reaches_every_frame_and_puts_the_human_where_humans_work(recovery):
    _, model, human_start, _, result = recovery
    assert result.reachable.all()
    assert result.position_error.max() < 5e-3
    x_star = result.placed_demo.human.positions[0]
    assert np.linalg.norm(x_star[:2] - model.means_[0]) < 0.10


def test_result_views_and_round_trip(recovery, tmp_path):
    demo, _, _, _, result = recovery
    assert result.q.shape == (demo.num_frames, 7)
    assert len(result.history) == 2
    for path in result.history:
        # Descent never goes up, within the keyframe stage and within the refinement.
        k = path.coarse_iterates or len(path.costs)
        assert np.all(np.diff(path.costs[:k]) <= 1e-12)
        assert np.all(np.diff(path.costs[k:]) <= 1e-12)
    assert result.cost.total == pytest.approx(min(h.final_cost for h in result.history))
    traj = result.joint_trajectory()
    assert isinstance(traj, PiecewisePolynomial)
    np.testing.assert_allclose(traj.value(result.times[7]).ravel(), result.q[7], atol=1e-12)
    check = result.velocity_check()
    manual = np.abs(np.gradient(result.q, result.times, axis=0)) / result.velocity_limits
    np.testing.assert_allclose(check.max_ratio, manual.max(axis=0))
    path = result.save(tmp_path / "result.npz")
    loaded = PlacementResult.load(path)
    assert loaded.theta == result.theta
    np.testing.assert_array_equal(loaded.q, result.q)
    assert loaded.cost.as_dict() == result.cost.as_dict()
    assert [h.stop_reason for h in loaded.history] == [h.stop_reason for h in result.history]
    np.testing.assert_array_equal(
        loaded.placed_demo.robot.positions, result.placed_demo.robot.positions
    )
    with pytest.raises(InvalidInputError, match="exists"):
        result.save(path)
    assert "theta*" in result.summary()


def test_finite_difference_gradient_matches_a_brute_force_difference(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=8)
    cost = PlacementCost(iiwa, demo, model, weights=CostWeights(human_term="log_density"))
    theta = np.array([0.3, -0.2, 0.7])
    steps = np.array([1e-3, 1e-3, 1e-3])
    grad, count = finite_difference_gradient(cost, theta, steps)
    assert count == 6
    # Brute force: a least-squares slope through 9 points on each axis.
    for i in range(3):
        offsets = np.linspace(-4e-3, 4e-3, 9)
        values = []
        for d in offsets:
            t = theta.copy()
            t[i] += d
            values.append(cost(t))
        slope = np.polyfit(offsets, values, 2)[1]
        assert grad[i] == pytest.approx(slope, rel=2e-2, abs=1e-3 * max(1.0, abs(slope)))


@pytest.mark.slow
def test_workspace_adaptation_puts_the_human_on_the_free_side(iiwa):
    demo = synthetic.handover(rate_hz=15.0, seed=0)
    for cell in (Cell.table_left(), Cell.table_right()):
        points = synthetic.workspace_recording(cell, num_points=800, seed=0)
        model = HumanWorkspaceModel(random_state=0).fit(points)
        result = optimize_placement(
            demo, model, robot=iiwa, restarts=3, seed=0, max_iterations=30, progress=False
        )
        x_star = result.placed_demo.human.positions[0]
        table_y = cell.tables[0].center[1]
        assert result.reachable.all(), cell.name
        assert cell.is_free(x_star[:2]), (cell.name, x_star)
        # Where humans work in this cell (inside a component's 2σ ellipse), and
        # not beyond the table's near edge.
        assert result.human_comfort <= 2.0, (cell.name, result.human_comfort)
        near_edge = abs(table_y) - 0.5 * cell.tables[0].size[1]
        assert np.sign(table_y) * x_star[1] < near_edge, (cell.name, x_star)
        assert result.joint_margin.min() >= np.deg2rad(10.0) - 1e-6, cell.name


@pytest.mark.slow
def test_circle_from_three_places_maps_to_one_robot_motion(iiwa):
    """The paper's 4.2.1: where the person drew the circle does not matter."""
    placed_paths = []
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        np.random.default_rng(0).normal([1.0, 0.0], 0.05, size=(300, 2))
    )
    for center, heading in (
        ((2.0, 1.0, 1.0), 0.3),
        ((-1.5, 0.5, 1.0), 2.0),
        ((0.2, -3.0, 1.0), -1.2),
    ):
        circle = synthetic.circle(
            center=center, radius=0.12, heading=heading, duration=3.0, rate_hz=8.0
        )
        # The demonstrator stands 0.45 m behind the circle's plane.
        back = np.array([np.cos(heading), np.sin(heading), 0.0])
        body = Trajectory(
            circle.times, np.tile(np.array(center) - 0.45 * back, (circle.num_frames, 1))
        )
        demo = CollaborativeDemo(body, circle)
        weights = CostWeights(human=2.0, human_term="log_density")
        result = optimize_placement(
            demo, model, robot=iiwa, weights=weights, restarts=3, seed=0, progress=False
        )
        assert result.reachable.all()
        assert result.joint_margin.min() >= np.deg2rad(10.0) - 1e-6
        assert result.human_comfort <= 2.0
        placed_paths.append(result.placed_demo.robot.positions)
    for other in placed_paths[1:]:
        assert np.abs(other - placed_paths[0]).max() < 0.01


def test_same_seed_same_result_and_several_seeds_valid(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=10)
    runs = [
        optimize_placement(
            demo, model, robot=iiwa, seed=s, restarts=1, max_iterations=8, progress=False
        )
        for s in (5, 5, 6, 7)
    ]
    np.testing.assert_array_equal(runs[0].theta.to_array(), runs[1].theta.to_array())
    assert runs[0].cost.total == runs[1].cost.total
    for run in runs:
        assert np.isfinite(run.cost.total)
        assert np.all(run.history[0].costs[1:] <= run.history[0].costs[:-1])


def test_callback_can_stop_the_run(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=6)
    seen = []

    def callback(restart, iteration, theta, cost):
        seen.append((restart, iteration, theta, cost))
        return len(seen) < 2

    result = optimize_placement(
        demo, model, robot=iiwa, restarts=3, callback=callback, progress=False
    )
    assert len(seen) == 2
    assert len(result.history) == 1
    assert result.history[0].stop_reason == "callback"
    assert isinstance(seen[0][2], Placement)


def test_out_of_reach_everywhere_says_so(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=5)
    far = CollaborativeDemo(demo.human, Trajectory(demo.times, demo.robot.positions + [0, 0, 3.0]))
    bounds = PlacementBounds(x=(-0.5, 0.5), y=(-0.5, 0.5))
    with pytest.warns(PlacementWarning, match="out of reach"):
        result = optimize_placement(
            far, model, robot=iiwa, bounds=bounds, restarts=1, max_iterations=3, progress=False
        )
    assert not result.reachable.any()
    assert np.isfinite(result.cost.total)


def test_bad_inputs(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=5)
    with pytest.raises(InvalidInputError, match="time"):
        CollaborativeDemo(demo.human, demo.robot.resample(7.0))
    with pytest.raises(NotFittedError):
        optimize_placement(demo, HumanWorkspaceModel(), robot=iiwa, progress=False)
    with pytest.raises(InvalidInputError):
        Trajectory(demo.times, np.where(np.arange(15).reshape(5, 3) == 4, np.nan, 1.0))
    with pytest.raises(InvalidInputError, match="finite"):
        PlacementCost(iiwa, demo, model).evaluate(Placement(0, 0, 0).to_array() * np.nan)
    with pytest.raises(ConfigError, match="method"):
        optimize_placement(demo, model, robot=iiwa, method="fastest", progress=False)
    with pytest.raises(InvalidInputError, match="restarts"):
        optimize_placement(demo, model, robot=iiwa, restarts=0, progress=False)
    with pytest.raises(ConfigError, match="seed"):
        optimize_placement(demo, model, robot=iiwa, seed=-1, progress=False)
    with pytest.raises(InvalidInputError, match="2 frames"):
        optimize_placement(demo.resample_at(demo.times[:1]), model, robot=iiwa, progress=False)
    with pytest.raises(InvalidInputError, match="log_density"):
        optimize_placement(demo, object(), robot=iiwa, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(InvalidInputError, match="lo < hi"):
            PlacementBounds(x=(1.0, -1.0))


def test_cost_for_result_reproduces_the_reported_cost(recovery, iiwa, tmp_path):
    from drake_collab.search.answer import final_evaluation

    _, model, _, _, result = recovery
    loaded = PlacementResult.load(result.save(tmp_path / "r.npz"))
    cost = PlacementCost.for_result(loaded, robot=iiwa, workspace_model=model)
    again = final_evaluation(cost, loaded.theta)
    assert again.total == pytest.approx(result.cost.total, rel=1e-9, abs=1e-9)
    np.testing.assert_allclose(
        cost.placed(loaded.theta).robot.positions, result.placed_demo.robot.positions, atol=1e-12
    )


@pytest.mark.slow
def test_keyframe_search_refines_on_all_frames_and_saves(iiwa, tmp_path):
    demo, model, _ = _recovery_problem(iiwa, num=70)  # ≥ 1.5 × 40 keyframes
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=3, seed=0, max_iterations=30, progress=False
    )
    refined = [h for h in result.history if h.coarse_iterates]
    assert len(refined) == 2  # the two best keyframe restarts
    assert result.history[result.best_restart].coarse_iterates > 0
    assert result.reachable.all()
    loaded = PlacementResult.load(result.save(tmp_path / "r.npz"))
    assert loaded.best_restart == result.best_restart
    assert [h.coarse_iterates for h in loaded.history] == [
        h.coarse_iterates for h in result.history
    ]


def test_work_is_counted_once_and_numpy_settings_save(iiwa, tmp_path):
    from drake_collab import IkConfig
    from drake_collab.schema.solvers import placement_ik_config

    demo, model, _ = _recovery_problem(iiwa, num=8)
    calls = []
    weights = CostWeights(accuracy=np.float32(1e6), human=np.int64(2), human_term="log_density")
    ik = placement_ik_config()
    ik.position_weight = np.float32(1e4)
    original = PlacementCost.evaluate_with_gradient

    def counted(self, *args, **kwargs):
        calls.append(1)
        return original(self, *args, **kwargs)

    PlacementCost.evaluate_with_gradient = counted
    try:
        result = optimize_placement(
            demo,
            model,
            robot=iiwa,
            weights=weights,
            ik_config=ik,
            restarts=1,
            max_iterations=4,
            workers=1,
            progress=False,
        )
    finally:
        PlacementCost.evaluate_with_gradient = original
    # The searches' evaluations plus the final evaluation's two (batched path + Drake).
    assert result.evaluations == len(calls) + 2
    assert isinstance(ik, IkConfig)
    loaded = PlacementResult.load(result.save(tmp_path / "r.npz"))
    assert loaded.scenario.ik.position_weight == pytest.approx(1e4)
    assert loaded.scenario.weights.human == 2.0


def test_tool_offset_may_be_a_4x4_array(iiwa):
    from pydrake.math import RigidTransform

    demo, model, _ = _recovery_problem(iiwa, num=6)
    X = RigidTransform([0.0, 0.0, 0.05])
    result = optimize_placement(
        demo,
        model,
        robot=iiwa,
        tool_offset=X.GetAsMatrix4(),
        restarts=1,
        max_iterations=3,
        progress=False,
    )
    np.testing.assert_allclose(
        result.scenario.tool_offset_transform().GetAsMatrix4(), X.GetAsMatrix4()
    )


def test_a_yaml_pi_still_means_free_yaw():
    assert PlacementBounds(yaw=(-3.14159, 3.14159)).yaw_is_free
    assert not PlacementBounds(yaw=(-3.0, 3.0)).yaw_is_free


def test_a_saved_result_reruns_to_the_same_theta_bit_for_bit(iiwa, tmp_path):
    from drake_collab import Scenario

    demo, model, _ = _recovery_problem(iiwa, num=10)
    scenario = Scenario(restarts=2, max_iterations=6, seed=5, workers=1)
    first = optimize_placement(demo, model, robot=iiwa, scenario=scenario, progress=False)
    loaded = PlacementResult.load(first.save(tmp_path / "r.npz"))
    assert loaded.scenario.to_yaml() == first.scenario.to_yaml()
    assert loaded.scenario.seed == 5 and loaded.scenario.restarts == 2
    again = optimize_placement(demo, model, scenario=loaded.scenario, progress=False)
    assert again.theta.to_array().tobytes() == first.theta.to_array().tobytes()
    assert again.cost.total == first.cost.total


class _LogDensity:
    """A user's own workspace model (no sklearn): an isotropic Gaussian, or a broken one."""

    def __init__(self, center, sigma=0.1, *, broken=False, kill_in_child=False):
        self.center, self.sigma = np.asarray(center, float), sigma
        self.broken, self.kill_in_child = broken, kill_in_child
        import os

        self.parent = os.getpid()

    def log_density(self, points):
        import os
        import signal

        if self.kill_in_child and os.getpid() != self.parent:
            os.kill(os.getpid(), signal.SIGKILL)
        d2 = np.sum((np.asarray(points) - self.center) ** 2, axis=1) / self.sigma**2
        return np.full(len(d2), np.nan) if self.broken else -0.5 * d2

    def density(self, points):
        return np.exp(self.log_density(points))

    def log_density_gradient(self, points):
        return -(np.asarray(points) - self.center) / self.sigma**2


def test_any_object_with_the_three_methods_is_a_workspace_model(iiwa):
    demo, _, human_start = _recovery_problem(iiwa, num=8)
    result = optimize_placement(
        demo, _LogDensity(human_start), robot=iiwa, restarts=1, max_iterations=10, progress=False
    )
    assert np.isfinite(result.cost.total)


def test_a_non_finite_cost_stops_the_search_naming_the_term(iiwa):
    from drake_collab.exceptions import NonFiniteCostError

    demo, _, human_start = _recovery_problem(iiwa, num=6)
    with pytest.raises(NonFiniteCostError, match="human"):
        optimize_placement(
            demo,
            _LogDensity(human_start, broken=True),
            robot=iiwa,
            restarts=1,
            max_iterations=3,
            progress=False,
        )


def test_a_worker_killed_by_the_os_raises_instead_of_hanging(iiwa):
    import multiprocessing

    from drake_collab.exceptions import WorkerError

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("worker processes need the fork start method")
    demo, _, human_start = _recovery_problem(iiwa, num=6)
    model = _LogDensity(human_start, kill_in_child=True)
    with pytest.raises(WorkerError, match="died"):
        optimize_placement(
            demo,
            model,
            robot=iiwa,
            restarts=2,
            workers=2,
            max_iterations=3,
            keyframes=None,
            progress=False,
        )


def test_the_search_stage_sets_aside_the_worse_half_of_the_restarts(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=8)
    seen: list[tuple[int, int, float]] = []

    def callback(restart, iteration, theta, cost):
        seen.append((restart, iteration, cost))
        return True

    result = optimize_placement(demo, model, robot=iiwa, restarts=4, refine=2, prune_at=[2],
                                max_iterations=6, callback=callback, progress=False)  # fmt: skip
    aside = [
        k for k, h in enumerate(result.history) if "set aside at 2 iterations" in h.stop_reason
    ]
    # The worse half of those still descending at 2 iterations, never below `refine`.
    going = [k for k, h in enumerate(result.history) if k not in aside]
    assert len(aside) <= 2 and len(going) >= 2
    for k in aside:
        history = result.history[k]
        assert len(history.costs) == 3  # the start and its two iterates, no more
        # Every restart that went on was at least as good at that point.
        for j in going:
            if len(result.history[j].costs) > 3:
                assert result.history[j].costs[2] <= history.costs[2]
    # The callback is told each restart by its own number, in the later round too: the
    # second round (where the numbers start again from a lower one) has only those going on.
    numbers = [restart for restart, _, _ in seen]
    assert set(numbers) == set(range(4))
    boundary = next(k for k in range(1, len(numbers)) if numbers[k] < numbers[k - 1])
    assert set(numbers[boundary:]) <= set(going)


def test_no_pruning_keeps_every_restart_descending(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=8)
    result = optimize_placement(demo, model, robot=iiwa, restarts=3, prune_at=[],
                                max_iterations=4, progress=False)  # fmt: skip
    assert not any("set aside" in h.stop_reason for h in result.history)


def test_the_refinement_finishes_the_best_of_each_kind_of_start_in_turn():
    from drake_collab.search.optimizer import most_promising, stage_warmth

    assert stage_warmth("both", 5) == [True, False, True, False, True]
    assert stage_warmth("warm", 2) == [True, True] and stage_warmth("cold", 2) == [False, False]
    totals = [5.0, 1.0, 3.0, 0.5, 2.0, 4.0]
    both = stage_warmth("both", 6)
    # Cold's best (0.5, restart 3) is the lowest: it goes first, then warm's (2.0, restart 4).
    assert most_promising(totals, both, 2) == [3, 4]
    assert most_promising(totals, both, 3) == [3, 4, 1]
    assert most_promising(totals, both, 9) == [3, 4, 1, 2, 5, 0]
    # One kind: the lowest totals.
    assert most_promising(totals, [False] * 6, 2) == [3, 1]


def test_both_kinds_of_start_are_each_the_restart_they_would_be_alone(iiwa):
    """Restarts are independent: under "both" restart 0 descends as under "warm" and
    restart 1 as under "cold", and the two kinds do differ."""
    demo, model, _ = _recovery_problem(iiwa, num=8)
    runs = {
        kind: optimize_placement(demo, model, robot=iiwa, restarts=2, max_iterations=3,
                                 workers=1, stage_starts=kind, progress=False).history
        for kind in ("warm", "cold", "both")
    }  # fmt: skip

    def stage(history):
        return history.thetas[: history.coarse_iterates]

    assert np.array_equal(stage(runs["both"][0]), stage(runs["warm"][0]))
    assert np.array_equal(stage(runs["both"][1]), stage(runs["cold"][1]))
    assert not np.array_equal(stage(runs["warm"][1]), stage(runs["cold"][1]))


def test_successive_halving_halves_each_kind_of_start_among_its_own(iiwa):
    demo, model, _ = _recovery_problem(iiwa, num=8)
    result = optimize_placement(demo, model, robot=iiwa, restarts=4, refine=1, prune_at=[2],
                                max_iterations=6, stage_starts="both", workers=1,
                                progress=False)  # fmt: skip
    aside = {k for k, h in enumerate(result.history) if "set aside at 2" in h.stop_reason}
    # Two warm (0, 2) and two cold (1, 3): at most one of each set aside, never a kind.
    assert len({k % 2 for k in aside}) == len(aside) <= 2
    assert {k % 2 for k in range(4) if k not in aside} == {0, 1}
