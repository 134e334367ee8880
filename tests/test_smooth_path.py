"""The smooth path IK: frames solved together, a bound on every joint's step, exact coupled
gradients through the placement cost, and Drake's polish keeping the smoothed self-motion."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drake_collab import BatchIkConfig, CollaborativeDemo, ConfigError, Trajectory, load_robot
from drake_collab.batch import KinematicChain, PathCoupling, solve_path_batch, solve_smooth_path
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.schema.solvers import placement_ik_config
from drake_collab.search.answer import final_evaluation

FRAMES = 10


@pytest.fixture(scope="module")
def iiwa():
    return load_robot("iiwa14")


@pytest.fixture(scope="module")
def walk(iiwa):
    """A random joint walk (steps ≤ 0.2 rad a joint) and the tool path its FK draws."""
    rng = np.random.default_rng(3)
    lo, hi = iiwa.lower_limits + 0.3, iiwa.upper_limits - 0.3
    q = [np.clip(iiwa.rest_posture + rng.uniform(-0.4, 0.4, iiwa.num_joints), lo, hi)]
    for _ in range(FRAMES - 1):
        q.append(np.clip(q[-1] + rng.uniform(-0.2, 0.2, iiwa.num_joints), lo, hi))
    q = np.array(q)
    poses = [iiwa.end_effector_pose(qn) for qn in q]
    positions = np.array([X.translation() for X in poses])
    quats = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
    return q, Trajectory(np.arange(FRAMES, dtype=float), positions, quats)


@pytest.fixture(scope="module")
def chain(iiwa):
    return KinematicChain.from_robot(iiwa)


def _config():
    return replace(placement_ik_config(), joint_margin=0.0)


def test_no_coupling_leaves_converged_frames_where_they_are(chain, walk):
    _, path = walk
    per_frame = solve_path_batch(chain, path.positions, path.quaternions, config=_config(),
                                 tolerance=1e-10)  # fmt: skip
    same = solve_smooth_path(chain, path.positions, path.quaternions, q0=per_frame.q,
                             smoothness=0.0, config=_config(), tolerance=1e-10)  # fmt: skip
    np.testing.assert_allclose(same.q, per_frame.q, atol=1e-5)
    assert same.success.all()


def test_smoothness_shortens_the_joint_path_and_still_reaches(chain, walk):
    q_walk, path = walk
    per_frame = solve_path_batch(chain, path.positions, path.quaternions, config=_config())
    smooth = solve_smooth_path(chain, path.positions, path.quaternions, q0=per_frame.q,
                               smoothness=0.1, config=_config())  # fmt: skip
    length = lambda q: float(np.sum(np.diff(q, axis=0) ** 2))  # noqa: E731
    # Shorter (Σ‖Δq‖² [rad²]) than the frames on their own and than the walk that drew it.
    assert length(smooth.q) < length(per_frame.q) and length(smooth.q) < length(q_walk)
    assert smooth.success.all()
    # The price: a fraction of the tolerances (1 mm, 1°).
    assert smooth.position_error.max() < 5e-4 and np.rad2deg(smooth.orientation_error.max()) < 0.5


def test_the_step_bound_holds_where_the_path_allows_it(chain, walk):
    q_walk, path = walk
    bound = 0.19
    answer = solve_smooth_path(chain, path.positions, path.quaternions, q0=q_walk,
                               smoothness=0.1, step_bound=bound, step_weight=1.0e3,
                               config=_config())  # fmt: skip
    assert np.abs(np.diff(answer.q, axis=0)).max() <= bound + 0.005
    assert answer.success.all()


def test_the_coupled_gradient_matches_finite_differences(iiwa, walk, monkeypatch):
    _, path = walk
    demo = CollaborativeDemo.tool_path(path)
    cost = PlacementCost(iiwa, demo, None, ik_config=_config(),
                         batch_config=BatchIkConfig(smoothness=0.1, tolerance=1e-11))  # fmt: skip
    theta = np.array([0.04, -0.03, 0.08])
    breakdown, gradient = cost.evaluate_with_gradient(theta)
    assert breakdown.ik is not None and breakdown.ik.success.all()
    h = 1e-5
    numeric = np.zeros(3)
    for k in range(3):
        step = np.zeros(3)
        step[k] = h
        plus = cost.evaluate_with_gradient(theta + step)[0].total
        minus = cost.evaluate_with_gradient(theta - step)[0].total
        numeric[k] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(gradient, numeric, rtol=2e-3, atol=2e-3 * np.abs(numeric).max())
    # The coupling matters: the per-frame sensitivities alone miss the numbers.
    monkeypatch.setattr(PathCoupling, "apply", lambda self, dq: dq)
    uncoupled = cost.evaluate_with_gradient(theta)[1]
    assert np.abs(uncoupled - numeric).max() > 10 * np.abs(gradient - numeric).max()


def test_drakes_polish_keeps_the_smoothed_self_motion(iiwa, walk):
    _, path = walk
    demo = CollaborativeDemo.tool_path(path)
    cost = PlacementCost(iiwa, demo, None, ik_config=_config(),
                         batch_config=BatchIkConfig(smoothness=0.1))  # fmt: skip
    batch = cost.evaluate([0.0, 0.0, 0.0], backend="batch").ik
    polished = final_evaluation(cost, [0.0, 0.0, 0.0]).ik
    assert batch is not None and polished is not None and polished.success.all()
    assert np.abs(polished.q - batch.q).max() < 1e-2
    # Without the per-frame rest postures Drake pulls every frame towards the robot's.
    drifted = cost.evaluate([0.0, 0.0, 0.0], q_init=batch.q, backend="drake").ik
    assert drifted is not None
    assert np.abs(drifted.q - batch.q).max() > 10 * np.abs(polished.q - batch.q).max()


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("smoothness", -1.0, "smoothness must be a finite number >= 0"),
        ("smoothness", float("nan"), "smoothness must be a finite number >= 0"),
        ("step_bound", 0.0, "step_bound must be null or a finite number > 0"),
        ("step_weight", 0.0, "step_weight must be a finite number > 0"),
    ],
)
def test_bad_settings_are_refused(field, value, words):
    with pytest.raises(ConfigError, match=words):
        BatchIkConfig(**{field: value}).validate()


def test_a_bad_rest_path_is_refused(iiwa, walk):
    from drake_collab import InvalidInputError, solve_trajectory_ik

    _, path = walk
    with pytest.raises(InvalidInputError, match=r"q_rest must be \(10, 7\)"):
        solve_trajectory_ik(iiwa, path.positions, path.quaternions, q_rest=np.zeros((3, 7)))
