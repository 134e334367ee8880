"""The retiming is checked at the exact extremes of its speeds and accelerations, not on a grid."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from drake_collab import InvalidInputError, synthetic
from drake_collab.drake.retime import (
    _exact_peaks,
    _sampled_peaks,
    _uniform_times,
    acceleration_limits_for,
    retime,
    smooth_and_retime,
    smooth_joint_path,
)

A, B, H, V0 = 0.4995, 0.5005, 0.001, 0.1  # a 1 ms burst of jerk in a straight line


def burst_path() -> PiecewisePolynomial:
    """q(s): a line at V0 [rad/s], except on [A, B], where q'' rises from 0 to 1 rad/s².

    q''' = 1000 there: the acceleration peak (1 rad/s² at s = B from the left) is
    narrower than the 1 ms between the samples of a 1 kHz check.
    """
    k = 1.0 / H  # q''' [rad/s³]
    q_b, v_b = V0 * H + k * H**3 / 6.0, V0 + k * H**2 / 2.0
    breaks = [0.0, A, B, 1.0]
    values = [-V0 * A, 0.0, q_b, q_b + v_b * (1.0 - B)]
    slopes = [V0, V0, v_b, v_b]
    return PiecewisePolynomial.CubicHermite(breaks, np.array([values]), np.array([slopes]))


def dense_peaks(path, time_map, num=200_001):
    """max |q̇|, |q̈| of path(time_map(t)) on a very fine grid (vectorised chain rule)."""
    t = np.linspace(time_map.start_time(), time_map.end_time(), num)
    s = np.asarray(time_map.vector_values(t))[0]
    sd = np.asarray(time_map.MakeDerivative(1).vector_values(t))[0]
    sdd = np.asarray(time_map.MakeDerivative(2).vector_values(t))[0]
    d1 = np.asarray(path.MakeDerivative(1).vector_values(s))
    d2 = np.asarray(path.MakeDerivative(2).vector_values(s))
    return np.abs(d1 * sd).max(axis=1), np.abs(d2 * sd**2 + d1 * sdd).max(axis=1)


def test_a_peak_between_the_samples_of_a_1khz_check_is_found_with_its_time():
    path = burst_path()
    identity = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.array([[0.0, 1.0]]))
    peaks = _exact_peaks(path, identity)
    assert peaks is not None
    assert peaks.acceleration[0] == pytest.approx(1.0, rel=1e-9)
    assert peaks.acceleration_time[0] == pytest.approx(B, abs=1e-9)
    assert peaks.velocity[0] == pytest.approx(V0 + 0.5 * H, rel=1e-9)
    # The 1 kHz grid sees half of it: the samples at 0.500 s and 0.501 s straddle the peak.
    sampled = _sampled_peaks(path, _uniform_times(0.0, 1.0, 1000.0))
    assert sampled.acceleration[0] == pytest.approx(0.5, rel=1e-6)


def test_retime_keeps_a_limit_the_grid_would_have_let_it_exceed():
    path = burst_path()
    r = retime(path, demo_times=np.linspace(0.0, 1.0, 11), velocity_limits=[10.0],
               acceleration_limits=[0.8])  # fmt: skip
    assert r.exact_check
    assert r.acceleration_ratio[0] <= 1.0 + 1e-6
    _, accel = dense_peaks(r.path, r.time_map)
    assert accel[0] <= 0.8 * (1.0 + 1e-6)
    assert r.slowdown > 1.0  # the burst had to be slowed


def test_exact_peaks_match_a_fine_grid_on_a_retimed_arm_motion(iiwa):
    t = np.linspace(0.0, 0.5, 41)
    q = iiwa.rest_posture + synthetic.minimum_jerk(t / 0.5)[:, None] * np.array(
        [0.6, -0.3, 0.4, 0.5, -0.5, 0.4, 0.6]
    )
    poses = [iiwa.end_effector_pose(row) for row in q]
    p = np.array([X.translation() for X in poses])
    R = np.array([X.rotation().matrix() for X in poses])
    path = smooth_joint_path(t, q, robot=iiwa, targets_p=p, targets_R=R)
    accel = acceleration_limits_for(iiwa)
    r = retime(path, demo_times=t, velocity_limits=iiwa.velocity_limits, acceleration_limits=accel)
    peaks = _exact_peaks(r.path, r.time_map)
    v, a = dense_peaks(r.path, r.time_map)
    # Never below a fine grid (the grid's points are points of the motion), and close to it.
    assert np.all(peaks.velocity >= v * (1 - 1e-12)) and np.all(
        peaks.acceleration >= a * (1 - 1e-12)
    )
    np.testing.assert_allclose(peaks.velocity, v, rtol=1e-5)
    np.testing.assert_allclose(peaks.acceleration, a, rtol=1e-3)
    np.testing.assert_allclose(r.velocity_ratio, peaks.velocity / iiwa.velocity_limits)
    assert np.all(r.acceleration_ratio <= 1.0 + 1e-6)
    assert np.all(
        (r.peak_acceleration_times >= r.start_time) & (r.peak_acceleration_times <= r.end_time)
    )


def jittery_c1_path() -> tuple[np.ndarray, PiecewisePolynomial]:
    """Times (121,) [s] and a shape-preserving cubic through jittery 2-joint answers [rad]
    (smooth_and_retime's fallback path): its q'' jumps at every break."""
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 1.0, 121)
    q = 0.5 * synthetic.minimum_jerk(t)[:, None] * np.array([1.0, -0.5]) + rng.normal(
        0.0, 1e-3, (121, 2)
    )
    return t, PiecewisePolynomial.CubicShapePreserving(t.tolist(), np.ascontiguousarray(q.T), False)


def test_a_c1_path_is_retimed_inside_its_limits_at_every_break():
    # A shape-preserving cubic through jittery answers (smooth_and_retime's fallback):
    # its q'' jumps at every break, which a grid check misses (1.06× its limit here before).
    t, path = jittery_c1_path()
    r = retime(path, demo_times=t, velocity_limits=[1.5, 1.5], acceleration_limits=[8.0, 8.0])
    _, accel = dense_peaks(r.path, r.time_map, num=400_001)
    assert np.all(accel <= 8.0 * (1 + 1e-6))
    assert np.all(r.acceleration_ratio <= 1 + 1e-6)


def test_retime_needs_a_robot_and_says_how_to_get_one():
    expected = r"robot must be a Robot, got the name 'iiwa14': load it with load_robot\('iiwa14'\)"
    with pytest.raises(InvalidInputError, match=expected):
        smooth_and_retime([0.0, 1.0], np.zeros((2, 7)), robot="iiwa14", targets_p=np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match=r"load_robot\('lwr4'\)"):
        acceleration_limits_for("lwr4")
