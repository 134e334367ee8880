"""Retiming never fails on a reached path (issue 19): the uniform time scaling fallback.

Where Toppra finds no timing or its refinements do not converge, ``retime``
returns the uniform time scaling t = t0 + k·(s − t0) of the smooth path, k the
least factor keeping both limits (times UNIFORM_SAFETY); a path that no timing
within MAX_SLOWDOWN can follow raises RetimingError naming the joint.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial
from test_retime_extremes import jittery_c1_path

import drake_collab
import drake_collab.drake.retime as retime_module
from drake_collab import DrakeCollabError, InvalidInputError, RetimingError, Trajectory, synthetic
from drake_collab.drake.retime import (
    MAX_SLOWDOWN,
    UNIFORM_SAFETY,
    acceleration_limits_for,
    retime,
    smooth_and_retime,
)

RATE = 1000.0  # Hz: every check below samples the answer at least this densely


def sampled(trajectory, start: float, end: float, rate: float = RATE):
    """q̇, q̈ of a pydrake trajectory at ``rate`` [Hz] (its own EvalDerivative, one by one)."""
    t = np.linspace(start, end, int(math.ceil((end - start) * rate)) + 1)
    qd = np.array([trajectory.EvalDerivative(x, 1).ravel() for x in t])
    qdd = np.array([trajectory.EvalDerivative(x, 2).ravel() for x in t])
    return t, qd, qdd


def assert_inside(r, velocity, acceleration, rate: float = RATE, slack: float = 1e-6):
    t, qd, qdd = sampled(r.q, r.start_time, r.end_time, rate)
    assert len(t) >= 500 * r.duration
    assert np.all(np.abs(qd) <= np.asarray(velocity) * (1 + slack)), np.abs(qd).max(axis=0)
    assert np.all(np.abs(qdd) <= np.asarray(acceleration) * (1 + slack)), np.abs(qdd).max(axis=0)


def expected_factor(path, velocity, acceleration, num: int = 200_001) -> float:
    """max(maxⱼ peak|q'ⱼ|/vⱼ, √(maxⱼ peak|q''ⱼ|/aⱼ), 1) of the path, on a very fine grid."""
    s = np.linspace(path.start_time(), path.end_time(), num)
    d1 = np.abs(np.asarray(path.MakeDerivative(1).vector_values(s))).max(axis=1)
    d2 = np.abs(np.asarray(path.MakeDerivative(2).vector_values(s))).max(axis=1)
    return max(float(np.max(d1 / velocity)), math.sqrt(float(np.max(d2 / acceleration))), 1.0)


def arm_path(duration: float = 0.4, num: int = 25):
    """A two-joint rest-to-rest swing too fast for 1.5 rad/s, 8 rad/s² (C² spline)."""
    t = np.linspace(0.0, duration, num)
    q = synthetic.minimum_jerk(t / duration)[:, None] * np.array([1.2, -0.7])
    path = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        t, np.ascontiguousarray(q.T), np.zeros(2), np.zeros(2)
    )
    return t, path


VEL, ACC = np.array([1.5, 1.5]), np.array([8.0, 8.0])


def test_retiming_error_is_one_of_ours_and_public():
    assert issubclass(RetimingError, DrakeCollabError) and issubclass(RetimingError, RuntimeError)
    assert not issubclass(RetimingError, InvalidInputError)
    assert "RetimingError" in drake_collab.__all__ and drake_collab.RetimingError is RetimingError
    assert "RetimingError" in drake_collab.exceptions.__all__


def test_toppra_with_no_timing_falls_back_to_the_uniform_scaling(monkeypatch):
    t, path = arm_path()
    toppra = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC)
    assert toppra.method == "toppra" and toppra.fallback_reason is None

    monkeypatch.setattr(retime_module, "_solve_toppra", lambda *args, **kwargs: None)
    rate = 40.0
    human_t = np.arange(0.0, t[-1] + 1e-9, 1.0 / rate)
    human = Trajectory(human_t, np.column_stack([human_t, np.sin(5 * human_t), 0 * human_t + 1]))
    r = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC, human=human)
    assert r.method == "uniform"
    assert "Toppra found no timing" in r.fallback_reason
    factor = max(expected_factor(path, VEL, ACC) * UNIFORM_SAFETY, 1.0)
    assert r.slowdown == pytest.approx(factor, rel=1e-6)
    assert r.duration == pytest.approx(factor * (t[-1] - t[0]))
    # Slower than Toppra's timing (which keeps the demo's pace where it can), inside the limits.
    assert r.slowdown >= toppra.slowdown - 1e-9
    assert_inside(r, VEL, ACC)
    assert np.all(r.velocity_ratio <= 1.0) and np.all(r.acceleration_ratio <= 1.0)
    assert r.exact_check and r.check_rate >= 500.0
    # The limiting one is at 1/UNIFORM_SAFETY (velocity) or 1/UNIFORM_SAFETY² (acceleration).
    assert max(r.velocity_ratio.max(), math.sqrt(r.acceleration_ratio.max())) == pytest.approx(
        1.0 / UNIFORM_SAFETY, rel=1e-6
    )
    # One clock for all: t = t0 + k·(s − t0), the frames and the partner on it.
    np.testing.assert_allclose(r.frame_times, t[0] + factor * (t - t[0]), rtol=1e-9, atol=1e-9)
    probe = np.linspace(r.start_time, r.end_time, 50)
    np.testing.assert_allclose(r.demo_time(probe), t[0] + (probe - t[0]) / factor, atol=1e-12)
    h = r.human
    assert h is not None and h.nominal_period == pytest.approx(1.0 / rate)
    assert h.times[-1] == pytest.approx(r.end_time)
    expected = human.resample_at(np.clip(r.demo_time(h.times), human_t[0], human_t[-1]))
    np.testing.assert_allclose(h.positions, expected.positions, atol=1e-12)
    np.testing.assert_allclose(
        np.asarray(r.q.vector_values(probe)),
        np.asarray(path.vector_values(r.demo_time(probe))),
        atol=1e-12,
    )


def test_refinements_that_do_not_converge_fall_back_to_the_uniform_scaling(monkeypatch):
    # A Toppra that ignores the tightened limits and keeps to 1.5× the given ones: every
    # check exceeds, so the refinements never converge (the failure reported on a KTH take).
    solve = retime_module._solve_toppra

    def loose(augmented, grid, velocity, acceleration, speed):
        return solve(augmented, grid, VEL * 1.5, ACC * 1.5, speed)

    monkeypatch.setattr(retime_module, "_solve_toppra", loose)
    t, path = arm_path()
    r = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC)
    assert r.method == "uniform"
    assert "still exceeds its limits after 6 refinements" in r.fallback_reason
    assert r.slowdown == pytest.approx(expected_factor(path, VEL, ACC) * UNIFORM_SAFETY, rel=1e-6)
    assert_inside(r, VEL, ACC, rate=2000.0)


def test_a_c1_path_whose_refinements_run_out_is_timed_uniformly():
    # No monkeypatch: a shape-preserving cubic through jittery answers (the IK answers'
    # fallback path), whose q'' jumps at every break; with no refinement allowed,
    # Toppra's grid-point limits leave it above them between grid points.
    t, path = jittery_c1_path()
    r = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC, max_refinements=0)
    assert r.method == "uniform", r.slowdown
    assert "after 0 refinements" in r.fallback_reason
    assert r.slowdown == pytest.approx(expected_factor(path, VEL, ACC) * UNIFORM_SAFETY, rel=1e-3)
    assert_inside(r, VEL, ACC)


def test_the_fallback_at_rest_starts_and_ends_at_rest_inside_the_limits(monkeypatch):
    monkeypatch.setattr(retime_module, "_solve_toppra", lambda *args, **kwargs: None)
    t, path = arm_path()
    r = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC, at_rest=True)
    assert r.method == "uniform" and r.slowdown >= 1.5
    for end in (r.start_time, r.end_time):
        assert np.abs(r.q.EvalDerivative(end, 1)).max() == pytest.approx(0.0, abs=1e-12)
    _, slope, _ = sampled(r.time_map, r.start_time, r.end_time)
    assert slope.max() <= 1.0 + 1e-12  # never faster than the demonstration
    assert_inside(r, VEL, ACC)
    np.testing.assert_allclose(r.demo_time(r.frame_times), t, atol=1e-9)


def jump_path(jump: float = 2.0):
    """Joint "elbow" steps by ``jump`` rad within 1 ms at s = 0.5 s (a glitch in the answers)."""
    t = np.concatenate([np.linspace(0.0, 0.5, 26), np.linspace(0.501, 1.0, 25)])
    q = np.column_stack([0.2 * t, np.where(t > 0.5005, jump, 0.0)])
    return t, PiecewisePolynomial.CubicShapePreserving(t.tolist(), np.ascontiguousarray(q.T), False)


def test_a_jump_no_timing_can_follow_raises_retiming_error_naming_the_joint():
    t, path = jump_path()
    with pytest.raises(RetimingError) as info:
        retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC,
               joint_names=["shoulder", "elbow"])  # fmt: skip
    message = str(info.value)
    assert "joint elbow" in message and "shoulder" not in message
    assert re.search(r"at s = 0\.50\d* s of the demonstration", message), message
    needed = float(re.search(r"slowdown of ([0-9.e+]+) would be needed", message).group(1))
    assert needed > MAX_SLOWDOWN and f"MAX_SLOWDOWN = {MAX_SLOWDOWN:g}" in message
    assert re.search(r"\d+(\.\d+)?× its (velocity|acceleration) limit", message), message
    # Without names, the index; bad names are a bad argument.
    with pytest.raises(RetimingError, match="joint 1 "):
        retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC)
    with pytest.raises(InvalidInputError, match="joint_names must name the path's 2 joints"):
        retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC,
               joint_names=["elbow"])  # fmt: skip


def test_a_small_jump_is_slowed_uniformly_not_refused(monkeypatch):
    # The same glitch, 400× smaller: slow, but within MAX_SLOWDOWN.
    monkeypatch.setattr(retime_module, "_solve_toppra", lambda *args, **kwargs: None)
    t, path = jump_path(jump=0.005)
    r = retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC)
    assert r.method == "uniform" and 1.0 < r.slowdown <= MAX_SLOWDOWN
    assert_inside(r, VEL, ACC)


def test_non_finite_samples_raise_retiming_error():
    t = np.linspace(0.0, 1.0, 11)
    q = np.column_stack([t, t**2])
    q[6, 1] = np.nan
    path = PiecewisePolynomial.FirstOrderHold(t.tolist(), np.ascontiguousarray(q.T))
    with pytest.raises(RetimingError, match=r"joint b's position is nan at s = 0\.5"):
        retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=ACC,
               joint_names=["a", "b"])  # fmt: skip


def test_bad_arguments_stay_invalid_input(monkeypatch):
    monkeypatch.setattr(retime_module, "_solve_toppra", lambda *args, **kwargs: None)
    t, path = arm_path()
    with pytest.raises(InvalidInputError, match="velocity_limits: joint 1"):
        retime(path, demo_times=t, velocity_limits=[1.0, -1.0], acceleration_limits=ACC)
    with pytest.raises(InvalidInputError, match=r"acceleration_limits must have one value"):
        retime(path, demo_times=t, velocity_limits=VEL, acceleration_limits=[1.0] * 3)


# ------------------------------------------------------------------ real data
@pytest.fixture(scope="module")
def kth_placed(realdata, iiwa):
    """The KTH sample placed at default settings, 10 Hz, 2 restarts (a quick search)."""
    from drake_collab import Cell, HumanWorkspaceModel, optimize_placement
    from drake_collab.datasets import kth_handover

    folder = realdata / "kth_handover_sample"
    if not folder.is_dir():
        pytest.skip(f"no KTH handover sample at {folder}")
    take = kth_handover(folder, robot="giver").active_segment().smoothed(0.1)
    demo = take.resample(10.0)
    rng = np.random.default_rng(0)
    cloud = rng.normal(demo.human.positions[0], [0.08, 0.08, 0.05], size=(800, 3))
    model = HumanWorkspaceModel(random_state=0).fit(cloud)
    result = optimize_placement(demo, model, robot=iiwa, cell=Cell.table_left(), restarts=2,
                                seed=0, max_iterations=40, progress=False)  # fmt: skip
    return take, result


@pytest.mark.slow  # the 10 Hz placement: ~55 s on a loaded 2-core machine
def test_the_real_kth_take_is_retimed_inside_the_limits_at_default_settings(kth_placed, iiwa):
    _, result = kth_placed
    assert result.reachable.all()
    r = result.retime(robot=iiwa)
    assert r.method in ("toppra", "uniform")
    assert 1.0 <= r.slowdown <= MAX_SLOWDOWN
    assert_inside(r, iiwa.velocity_limits, acceleration_limits_for(iiwa))
    assert r.human is not None and r.human.times[-1] == pytest.approx(r.end_time)


@pytest.mark.slow  # the 10 Hz placement: ~55 s on a loaded 2-core machine
def test_the_real_kth_take_at_its_recorded_rate_is_timed_or_its_jump_named(kth_placed, iiwa):
    """The placement found at 10 Hz, the IK and the retiming at the take's own 120 Hz.

    At that placement the 120 Hz IK answers flip a branch (measured: iiwa_joint_7 by
    3.2 rad between two frames, iiwa_joint_1 at 326 rad/s at s = 4.21 s): the old
    code said "Toppra found no timing" (an InvalidInputError); no timing within
    MAX_SLOWDOWN exists (220×), and the RetimingError names the joint and the time.
    A path without such a jump must be timed inside the limits.
    """
    from drake_collab.batch import KinematicChain, solve_path_batch
    from drake_collab.schema.solvers import placement_ik_config

    take, result = kth_placed
    placed = take.transformed(result.theta)
    np.testing.assert_allclose(  # the same placement the search made
        placed.robot.resample_at(result.times).positions, result.placed_demo.robot.positions,
        atol=1e-6,
    )  # fmt: skip
    part = placed.robot
    ik = solve_path_batch(KinematicChain.from_robot(iiwa), part.positions, part.quaternions,
                          config=placement_ik_config())  # fmt: skip
    assert ik.success.all()
    steps = np.abs(np.diff(ik.q, axis=0))
    k, j = np.unravel_index(int(np.argmax(steps)), steps.shape)
    if steps[k, j] > 1.0:  # a branch flip within 1/120 s: no arm follows it
        with pytest.raises(RetimingError) as info:
            smooth_and_retime(part.times, ik.q, robot=iiwa, targets_p=part.positions,
                              targets_R=part.quaternions, human=placed.human)  # fmt: skip
        message = str(info.value)
        named = re.search(r"joint (\S+) (moves|accelerates)", message)
        assert named is not None, message
        joint = iiwa.joint_names.index(named.group(1))
        when = float(re.search(r"at s = ([0-9.]+) s", message).group(1))
        # The named joint is one that jumps (a flip moves several), at that jump.
        (flips,) = np.nonzero(steps.max(axis=1) > 1.0)
        near = flips[np.abs(part.times[flips] - when) <= 0.05]
        assert len(near) and steps[near, joint].max() > 0.5, message
        return
    r = smooth_and_retime(part.times, ik.q, robot=iiwa, targets_p=part.positions,
                          targets_R=part.quaternions, human=placed.human)  # fmt: skip
    assert 1.0 <= r.slowdown <= MAX_SLOWDOWN
    assert_inside(r, iiwa.velocity_limits, acceleration_limits_for(iiwa))
