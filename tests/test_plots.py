"""Figures of results: every plot writes a real PNG; the landscape is φ itself (a tiny problem)."""

from __future__ import annotations

import matplotlib.image as mpimg
import matplotlib.pyplot as plt
import numpy as np
import pytest

from drake_collab import (
    Cell,
    CollaborativeDemo,
    HumanWorkspaceModel,
    InvalidInputError,
    Placement,
    PlacementCost,
    Trajectory,
    optimize_placement,
)
from drake_collab.report import plots


def small_problem(robot, num=15):
    """A robot part from FK of a smooth joint path, in a demo frame at a known θ; its model."""
    theta = Placement(0.35, -0.25, 0.8)
    s = np.linspace(0, 1, num)[:, None]
    q_path = robot.rest_posture + 0.35 * np.sin(np.pi * s) * np.array(
        [1.0, 0.4, -0.5, 0.5, 0.3, -0.5, 0.2]
    )
    p_W = np.array([robot.end_effector_pose(q).translation() for q in q_path])
    human_start = np.array([1.05, 0.15, 1.0])
    human_W = human_start + s * (p_W[num // 2] - human_start)
    c, si = np.cos(theta.yaw), np.sin(theta.yaw)

    def to_demo(p):
        d = p - [theta.x, theta.y, 0.0]
        return np.c_[c * d[:, 0] + si * d[:, 1], -si * d[:, 0] + c * d[:, 1], d[:, 2]]

    times = np.linspace(0.0, 1.5, num)
    demo = CollaborativeDemo(
        Trajectory(times, to_demo(human_W)), Trajectory(times, to_demo(p_W)), name="small"
    )
    points = np.random.default_rng(3).normal(human_start[:2], 0.06, size=(300, 2))
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(points)
    return demo, model, points


@pytest.fixture(scope="module")
def problem(iiwa):
    demo, model, points = small_problem(iiwa)
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=2, max_iterations=5, seed=1, progress=False
    )
    return result, model, points


@pytest.fixture(scope="module")
def landscape(problem, iiwa, tmp_path_factory):
    result, model, _ = problem
    cost = PlacementCost.for_result(result, robot=iiwa, workspace_model=model)
    path = tmp_path_factory.mktemp("landscape") / "landscape.png"
    fig = plots.plot_cost_landscape(cost, result, resolution=5, margin=0.3, path=path)
    return fig, cost, path


def assert_real_png(path):
    assert path.is_file() and path.stat().st_size > 1000
    pixels = mpimg.imread(path)
    assert pixels.ndim == 3 and np.ptp(pixels[..., :3]) > 0.1, "the image is uniform"


@pytest.mark.parametrize(
    "name", ["workspace", "convergence", "joints", "errors", "placements", "tracking"]
)
def test_every_plot_writes_a_png_with_content(name, problem, tmp_path):
    result, model, points = problem
    path = tmp_path / f"{name}.png"
    cells = {"left": Cell.table_left(), "right": Cell.table_right()}
    draw = {
        "workspace": lambda: plots.plot_workspace_model(
            model, points=points, cell=cells["left"], path=path
        ),
        "convergence": lambda: plots.plot_convergence(result, path=path),
        "joints": lambda: plots.plot_joint_trajectories(result, path=path),
        "errors": lambda: plots.plot_result_errors(result, path=path),
        "placements": lambda: plots.plot_placements(
            {"left": result, "right": result}, cells=cells, path=path
        ),
        "tracking": lambda: plots.plot_tracking_errors(
            result.times, result.position_error, title="t", path=path
        ),
    }[name]
    fig = draw()
    assert isinstance(fig, plt.Figure)
    assert_real_png(path)


def test_landscape_png_and_grid_is_the_cost(landscape, problem):
    fig, cost, path = landscape
    result = problem[0]
    assert_real_png(path)
    grid = fig.cost_grid
    assert grid.total.shape == (5, 5) and grid.yaw == result.theta.yaw
    # Two off-centre nodes are exactly what the cost says there.
    for i, j in [(0, 4), (3, 1)]:
        value = cost.evaluate((grid.x[j], grid.y[i], grid.yaw), backend="batch").total
        assert grid.total[i, j] == pytest.approx(value, rel=1e-9)
    # θ* is the centre node (odd resolution); its batched φ is the reported (Drake-polished) one.
    i, j = grid.center
    assert (grid.x[j], grid.y[i]) == (result.theta.x, result.theta.y)
    assert grid.total[i, j] == pytest.approx(result.cost.total, rel=1e-3)


def test_convergence_has_one_line_per_restart_and_marks_the_best(problem):
    result = problem[0]
    fig = plots.plot_convergence(result)
    ax = fig.axes[0]
    restart_lines = [line for line in ax.lines if line.get_label().startswith("restart")]
    assert len(restart_lines) == len(result.history) == 2
    best = [line for line in restart_lines if "(best)" in line.get_label()]
    assert len(best) == 1
    assert np.array_equal(best[0].get_ydata(), result.history[result.best_restart].costs)
    assert ax.get_yscale() in ("log", "symlog")
    plt.close(fig)


def test_joint_plot_one_row_per_joint_with_units(problem):
    result = problem[0]
    fig = plots.plot_joint_trajectories(result)
    assert len(fig.axes) == 2 * len(result.joint_names)
    assert "[deg]" in fig.axes[0].get_ylabel() and "[deg/s]" in fig.axes[1].get_ylabel()
    plt.close(fig)
    fig = plots.plot_joint_trajectories(result, degrees=False)
    assert "[rad/s]" in fig.axes[1].get_ylabel()
    plt.close(fig)


def test_drawing_on_a_given_axes_leaves_the_figure_open(problem, tmp_path):
    result, model, _ = problem
    fig, ax = plt.subplots()
    assert plots.plot_workspace_model(model, ax=ax, path=tmp_path / "w.png") is fig
    assert plt.fignum_exists(fig.number)
    assert plots.plot_convergence(result, ax=ax) is fig
    plt.close(fig)


def test_bad_arguments_are_refused(problem, iiwa):
    result, model, _ = problem
    cost = PlacementCost.for_result(result, robot=iiwa, workspace_model=model)
    with pytest.raises(InvalidInputError, match="resolution"):
        plots.cost_grid(cost, result.theta, resolution=1)
    with pytest.raises(InvalidInputError, match="margin"):
        plots.cost_grid(cost, result.theta, margin=0.0)
    with pytest.raises(InvalidInputError, match="non-empty"):
        plots.plot_placements({})
    with pytest.raises(InvalidInputError, match="one per result"):
        plots.plot_placements({"a": result}, cells=[Cell(), Cell()])
