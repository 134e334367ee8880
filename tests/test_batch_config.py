"""BatchIkConfig: YAML, validation, and that the placement cost's batched solves obey it."""

from __future__ import annotations

import inspect
import math
from dataclasses import fields, replace

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from drake_collab import (
    BatchIkConfig,
    CollaborativeDemo,
    ConfigError,
    HumanWorkspaceModel,
    PlacementCost,
    Trajectory,
)
from drake_collab.batch import solve_batch, solve_path_batch, solve_trajectory_batch
from drake_collab.schema.solvers import placement_ik_config

THETA = (0.04, -0.03, 0.1)


def test_defaults_are_the_settings_the_cost_always_used():
    config = BatchIkConfig()
    assert config.validate() is config
    expected = dict(
        max_iterations=100,
        tolerance=1e-6,
        damping=1e-6,
        max_step=0.3,
        restarts=0,
        hessian="hybrid",
        max_jump=0.5,
        max_sweeps=8,
        # Frames on their own unless asked (the smooth path is an option).
        smoothness=0.0,
        step_bound=None,
        step_weight=1.0e3,
    )
    assert {f.name: getattr(config, f.name) for f in fields(config)} == expected


def test_yaml_round_trip():
    loaded = yaml_load_typed(
        schema=BatchIkConfig,
        data="max_iterations: 40\ntolerance: 1.0e-8\nmax_step: .inf\nhessian: exact\n",
    ).validate()
    assert loaded == BatchIkConfig(max_iterations=40, tolerance=1e-8, max_step=math.inf,
                                   hessian="exact")  # fmt: skip
    config = BatchIkConfig(damping=1e-3, restarts=4, max_jump=0.25, max_sweeps=2)
    assert yaml_load_typed(schema=BatchIkConfig, data=yaml_dump_typed(config)) == config
    smooth = BatchIkConfig(smoothness=0.1, step_bound=0.19, step_weight=50.0)
    assert yaml_load_typed(schema=BatchIkConfig, data=yaml_dump_typed(smooth)) == smooth
    assert smooth.smooth and BatchIkConfig(step_bound=0.2).smooth and not config.smooth
    assert yaml_load_typed(schema=BatchIkConfig, data="{}") == BatchIkConfig()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (dict(max_iterations=0), "max_iterations must be >= 1"),
        (dict(max_iterations=2.5), "max_iterations must be an integer"),
        (dict(restarts=True), "restarts must be an integer"),
        (dict(restarts=-1), "restarts must be >= 0"),
        (dict(max_sweeps=-2), "max_sweeps must be >= 0"),
        (dict(tolerance=0.0), "tolerance must be a finite number > 0"),
        (dict(tolerance=math.nan), "tolerance must be a finite number > 0"),
        (dict(damping=-1e-6), "damping must be a finite number > 0"),
        (dict(max_jump=math.inf), "max_jump must be a finite number > 0"),
        (dict(max_step=0.0), r"max_step must be > 0 \(inf for no limit\)"),
        (dict(max_step=math.nan), "max_step must be > 0"),
        (dict(hessian="newton"), "hessian must be one of hybrid, exact, gauss-newton"),
    ],
)
def test_invalid_settings_are_named(change, message):
    with pytest.raises(ConfigError, match="BatchIkConfig." + message):
        replace(BatchIkConfig(), **change).validate()


def test_numpy_numbers_are_accepted():
    config = BatchIkConfig(max_iterations=np.int64(20), tolerance=np.float32(1e-5))
    assert config.validate().solver_options()["max_iterations"] == 20


def test_options_are_the_solver_keywords():
    options = BatchIkConfig(max_step=math.inf).solver_options()
    assert options["max_step"] is None  # no trust region
    assert set(options) <= set(inspect.signature(solve_batch).parameters)
    assert set(BatchIkConfig().path_options()) <= set(
        inspect.signature(solve_path_batch).parameters
    )


@pytest.fixture(scope="module")
def cost_inputs(iiwa):
    s = np.linspace(0.0, 1.0, 12)[:, None]
    q_path = iiwa.rest_posture + 0.3 * np.sin(np.pi * s) * np.array(
        [1, 0.5, -0.5, 0.4, 0.3, -0.6, 0.2]
    )
    poses = [iiwa.end_effector_pose(q) for q in q_path]
    times = np.linspace(0.0, 1.1, len(poses))
    robot_part = Trajectory(
        times,
        np.array([X.translation() for X in poses]),
        np.array([X.rotation().ToQuaternion().wxyz() for X in poses]),
    )
    demo = CollaborativeDemo(Trajectory(times, robot_part.positions + [0.6, 0.1, 0.0]), robot_part)
    rng = np.random.default_rng(0)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        rng.normal([1.1, 0.1], 0.08, size=(300, 2))
    )
    return demo, model


def _direct_path_solve(cost: PlacementCost, **options):
    placed = cost.placed(THETA).robot
    return solve_path_batch(cost.chain, placed.positions, placed.quaternions,
                            config=cost.ik_config, **options)  # fmt: skip


def test_the_cost_solves_with_its_batch_config(iiwa, cost_inputs):
    demo, model = cost_inputs
    default = PlacementCost(iiwa, demo, model)
    answer = default.evaluate(THETA, backend="batch").ik
    # The historical settings: every solver default but the 1e-6 step tolerance.
    historical = _direct_path_solve(default, tolerance=1e-6)
    np.testing.assert_array_equal(answer.q, historical.q)
    # A coarse setting reaches the solver: the same answers as a direct call, not the default's.
    coarse = BatchIkConfig(max_iterations=2, tolerance=1e-3, max_step=0.05)
    cost = PlacementCost(iiwa, demo, model, batch_config=coarse)
    answer_coarse = cost.evaluate(THETA, backend="batch").ik
    direct = _direct_path_solve(cost, **coarse.path_options())
    np.testing.assert_array_equal(answer_coarse.q, direct.q)
    assert np.abs(answer_coarse.q - answer.q).max() > 1e-6
    breakdown, _ = cost.evaluate_with_gradient(THETA)
    np.testing.assert_array_equal(breakdown.ik.q, direct.q)
    # One seed per frame: solve_trajectory_batch with the same settings.
    seeds = np.tile(iiwa.rest_posture, (demo.num_frames, 1))
    per_frame = cost.evaluate(THETA, q_init=seeds, backend="batch").ik
    placed = cost.placed(THETA).robot
    direct = solve_trajectory_batch(cost.chain, placed.positions, placed.quaternions, q0=seeds,
                                    config=cost.ik_config, neighbour_sweeps=0,
                                    **coarse.solver_options())  # fmt: skip
    np.testing.assert_array_equal(per_frame.q, direct.q)


def test_drake_solver_settings_do_not_change_the_batched_solves(iiwa, cost_inputs):
    demo, model = cost_inputs
    drake_only = replace(placement_ik_config(), max_iterations=1, solver_tolerance=1e-2)
    cost = PlacementCost(iiwa, demo, model, ik_config=drake_only)
    default = PlacementCost(iiwa, demo, model)
    np.testing.assert_array_equal(
        cost.evaluate(THETA, backend="batch").ik.q, default.evaluate(THETA, backend="batch").ik.q
    )


def test_the_cost_refuses_a_wrong_batch_config(iiwa, cost_inputs):
    demo, model = cost_inputs
    with pytest.raises(ConfigError, match="batch_config must be a BatchIkConfig, got dict"):
        PlacementCost(iiwa, demo, model, batch_config={"max_iterations": 10})
    with pytest.raises(ConfigError, match="BatchIkConfig.tolerance"):
        PlacementCost(iiwa, demo, model, batch_config=BatchIkConfig(tolerance=-1.0))
