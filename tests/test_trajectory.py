"""Trajectory: validation, sign continuity, interpolation, gap filling, transforms."""

import pickle

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from scipy.spatial.transform import Rotation

from drake_collab import InvalidInputError, Placement, Trajectory
from drake_collab.exceptions import GapTooLongError

OMEGA = np.array([0.3, -0.5, 0.8])  # constant angular velocity [rad/s]
R0 = Rotation.from_euler("xyz", [0.2, -0.4, 1.1])
A, B = np.array([0.4, -0.2, 1.0]), np.array([0.5, 0.25, -0.1])  # p(t) = A + B t


def exact_pose(t):
    """Linear positions and constant-angular-velocity orientations (world-frame ω)."""
    t = np.asarray(t, dtype=float)
    R = Rotation.from_rotvec(np.outer(t, OMEGA)) * R0
    return A + np.outer(t, B), R


def uniform(n=101, rate=100.0):
    t = np.arange(n) / rate
    p, R = exact_pose(t)
    return Trajectory(t, p, R.as_quat(scalar_first=True))


def rotation_error(R1, R2):
    return np.max((R1 * R2.inv()).magnitude())


# -- construction and validation ---------------------------------------------------------------


def test_arrays_are_copied_and_read_only():
    t = np.array([0.0, 0.1, 0.2])
    p = np.zeros((3, 3))
    traj = Trajectory(t, p)
    t[1] = 5.0
    p[0, 0] = 7.0
    assert traj.times[1] == 0.1 and traj.positions[0, 0] == 0.0
    with pytest.raises(ValueError):
        traj.positions[0, 0] = 1.0
    with pytest.raises(AttributeError):
        traj.times = t  # frozen


def test_pickle_round_trip_stays_read_only():
    traj = uniform(11)
    back = pickle.loads(pickle.dumps(traj))
    np.testing.assert_array_equal(back.quaternions, traj.quaternions)
    assert not back.positions.flags.writeable


def test_properties():
    traj = uniform(11, rate=10.0)
    assert traj.num_frames == 11
    assert traj.duration == pytest.approx(1.0)
    assert traj.has_orientation
    assert not Trajectory([0.0, 1.0], np.zeros((2, 3))).has_orientation


@pytest.mark.parametrize(
    ("times", "positions", "quats", "match"),
    [
        ([0.0, 0.1], np.zeros((3, 3)), None, r"positions must have shape \(2, 3\)"),
        ([0.0, 0.1, 0.2], np.zeros((3, 2)), None, r"positions must have shape \(3, 3\)"),
        ([0.0, 0.1, 0.2], [[0, 0, 0], [0, np.nan, 0], [0, 0, 0]], None, "row 1"),
        ([0.0, 0.1, np.inf], np.zeros((3, 3)), None, "times must be finite; row 2"),
        ([0.0, 0.2, 0.2], np.zeros((3, 3)), None, "strictly increasing; row 2"),
        ([0.0, 0.1], np.zeros((2, 3)), [[1, 0, 0, 0], [0, 0, 0, 0]], "row 1 has zero norm"),
        ([0.0, 0.1], np.zeros((2, 3)), [[1, 0, 0], [1, 0, 0]], r"shape \(2, 4\)"),
        ([0.0, 0.1], np.zeros((2, 3)), [[1, 0, 0, 0], [np.nan, 0, 0, 1]], "quaternions.*row 1"),
        ([], np.zeros((0, 3)), None, "at least one sample"),
    ],
)
def test_bad_input_names_the_row(times, positions, quats, match):
    with pytest.raises(InvalidInputError, match=match):
        Trajectory(times, positions, quats)


def test_quaternions_are_normalised():
    traj = Trajectory([0.0, 1.0], np.zeros((2, 3)), [[2.0, 0, 0, 0], [0, 0, 0, 3.0]])
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions, axis=1), 1.0)
    np.testing.assert_allclose(traj.quaternions[0], [1, 0, 0, 0])


def test_quaternion_signs_are_made_continuous():
    rng = np.random.default_rng(3)
    R = Rotation.from_rotvec(np.outer(np.linspace(0, 3, 40), [0, 0, 1.0]))
    q = R.as_quat(scalar_first=True) * rng.choice([-1.0, 1.0], size=(40, 1))
    traj = Trajectory(np.arange(40) * 0.1, np.zeros((40, 3)), q)
    dots = np.sum(traj.quaternions[1:] * traj.quaternions[:-1], axis=1)
    assert np.all(dots >= 0)
    # Same rotations as given: each stored quaternion is ± the input one.
    assert rotation_error(traj.rotations(), R) < 1e-12
    np.testing.assert_allclose(np.abs(np.sum(traj.quaternions * q, axis=1)), 1.0)


def test_rotations_needs_orientation():
    with pytest.raises(InvalidInputError, match="position-only"):
        Trajectory([0.0], np.zeros((1, 3))).rotations()


# -- interpolation ----------------------------------------------------------------------------


def test_resample_at_is_exact_on_linear_and_constant_angular_velocity():
    traj = uniform(21, rate=10.0)
    t = np.sort(np.random.default_rng(0).uniform(0.0, 2.0, 57))
    out = traj.resample_at(t)
    p, R = exact_pose(t)
    np.testing.assert_allclose(out.positions, p, atol=1e-12)
    assert rotation_error(out.rotations(), R) < 1e-10


def test_resample_grid_and_values():
    traj = uniform(101, rate=100.0)
    out = traj.resample(30.0)
    np.testing.assert_allclose(out.times, np.arange(31) / 30.0, atol=1e-12)
    p, R = exact_pose(out.times)
    np.testing.assert_allclose(out.positions, p, atol=1e-12)
    assert rotation_error(out.rotations(), R) < 1e-10


def test_resample_at_refuses_to_extrapolate():
    with pytest.raises(InvalidInputError, match="outside the recorded span"):
        uniform(11).resample_at([0.05, 0.2])


def test_resample_rejects_bad_rate():
    with pytest.raises(InvalidInputError, match="rate_hz"):
        uniform(11).resample(0.0)


# -- gap filling ------------------------------------------------------------------------------


def test_fill_gaps_is_exact_on_linear_and_slerp_data():
    full = uniform(101, rate=100.0)
    keep = np.ones(101, dtype=bool)
    keep[10:15] = False  # 5 missing frames: a step of 0.06 s
    keep[60:62] = False
    gappy = full._select(keep)
    filled = gappy.fill_gaps(0.1)
    np.testing.assert_allclose(filled.times, full.times, atol=1e-12)
    np.testing.assert_allclose(filled.positions, full.positions, atol=1e-12)
    assert rotation_error(filled.rotations(), full.rotations()) < 1e-10


def test_fill_gaps_with_explicit_rate_when_most_steps_are_gaps():
    t = np.array([0.0, 0.04, 0.08, 0.09, 0.13])  # recorded at 100 Hz, heavily occluded
    p, R = exact_pose(t)
    filled = Trajectory(t, p, R.as_quat(scalar_first=True)).fill_gaps(0.05, rate_hz=100.0)
    np.testing.assert_allclose(filled.times, np.arange(14) / 100.0, atol=1e-12)
    p_full, _ = exact_pose(filled.times)
    np.testing.assert_allclose(filled.positions, p_full, atol=1e-12)


def test_fill_gaps_leaves_jitter_alone():
    t = np.array([0.0, 0.01, 0.0213, 0.03, 0.04])  # 1.3 periods is jitter, not a gap
    traj = Trajectory(t, np.zeros((5, 3)))
    assert traj.fill_gaps(0.1).num_frames == 5


def test_fill_gaps_raises_on_long_gap_with_time_span():
    full = uniform(101, rate=100.0)
    keep = np.ones(101, dtype=bool)
    keep[10:30] = False  # samples 9 (t=0.09) and 30 (t=0.30) border the gap
    with pytest.raises(GapTooLongError, match=r"gap of 0\.21 s from t=0\.09 s to t=0\.3 s"):
        full._select(keep).fill_gaps(0.1)


def test_fill_gaps_position_only():
    t = np.array([0.0, 0.1, 0.2, 0.5, 0.6])
    traj = Trajectory(t, np.outer(t, [1.0, 2.0, 3.0])).fill_gaps(0.5)
    np.testing.assert_allclose(traj.times, np.arange(7) / 10.0, atol=1e-12)
    np.testing.assert_allclose(traj.positions, np.outer(traj.times, [1.0, 2.0, 3.0]))


# -- trim, smoothing --------------------------------------------------------------------------


def test_trim():
    traj = uniform(101).trim(0.2, 0.5)
    np.testing.assert_allclose(traj.times, np.arange(20, 51) / 100.0)
    with pytest.raises(InvalidInputError, match="keeps no sample"):
        uniform(11).trim(5.0, 6.0)


def test_smoothed_keeps_cubics_and_reduces_noise():
    t = np.arange(200) / 100.0
    cubic = np.column_stack([t**3, 1 - t**2, 0.5 * t])
    traj = Trajectory(t, cubic)
    np.testing.assert_allclose(traj.smoothed(0.11).positions, cubic, atol=1e-9)

    clean = np.column_stack([np.sin(3 * t), np.cos(2 * t), t])
    noisy = clean + np.random.default_rng(1).normal(0, 0.01, clean.shape)
    out = Trajectory(t, noisy).smoothed(0.15).positions
    assert np.sqrt(np.mean((out - clean) ** 2)) < 0.5 * np.sqrt(np.mean((noisy - clean) ** 2))


def test_smoothed_needs_uniform_sampling():
    t = np.array([0.0, 0.01, 0.02, 0.05, 0.06, 0.07, 0.08])
    with pytest.raises(InvalidInputError, match="uniformly sampled"):
        Trajectory(t, np.zeros((7, 3))).smoothed(0.03)


# -- transforms -------------------------------------------------------------------------------


def test_transformed_by_placement_hand_computed():
    traj = Trajectory([0.0, 1.0], [[1.0, 0.0, 0.7], [0.0, 2.0, 1.2]], [[1, 0, 0, 0]] * 2)
    out = traj.transformed(Placement(0.5, -1.0, np.pi / 2))
    # Rz(90°) maps (1, 0) to (0, 1) and (0, 2) to (-2, 0); then shift by (0.5, -1).
    np.testing.assert_allclose(out.positions, [[0.5, 0.0, 0.7], [-1.5, -1.0, 1.2]], atol=1e-12)
    expected = Rotation.from_euler("z", np.pi / 2)
    assert rotation_error(out.rotations(), expected) < 1e-12


def test_transformed_accepts_array_and_rigid_transform():
    traj = uniform(11)
    by_array = traj.transformed(np.array([0.3, 0.1, -0.4]), z_offset=0.05)
    X = RigidTransform(RollPitchYaw(0, 0, -0.4), [0.3, 0.1, 0.05])
    by_X = traj.transformed(X)
    np.testing.assert_allclose(by_array.positions, by_X.positions, atol=1e-12)
    np.testing.assert_allclose(by_array.quaternions, by_X.quaternions, atol=1e-12)
    # Heights only move by z_offset.
    np.testing.assert_allclose(by_array.positions[:, 2], traj.positions[:, 2] + 0.05)


def test_transformed_composes_each_sample_as_drake_does():
    # The transform's own quaternion product, pose by pose against Drake's
    # RigidTransform products X · X_WB (a roll and a pitch too, not only yaw).
    traj = Trajectory(
        np.linspace(0.0, 1.0, 30),
        np.random.default_rng(2).normal(size=(30, 3)),
        Rotation.random(30, random_state=3).as_quat(scalar_first=True),
    )
    X = RigidTransform(RollPitchYaw(0.3, -1.1, 2.4), [0.2, -0.4, 0.9])
    out = traj.transformed(X)
    for n in range(30):
        X_WB = RigidTransform(Quaternion(traj.quaternions[n]), traj.positions[n])
        expected = X.multiply(X_WB)
        np.testing.assert_allclose(out.positions[n], expected.translation(), atol=1e-15)
        got = RotationMatrix(Quaternion(out.quaternions[n])).matrix()
        np.testing.assert_allclose(got, expected.rotation().matrix(), atol=1e-15)
    # The samples stay read-only, unit and sign-continuous; the times are the same.
    assert not out.positions.flags.writeable and not out.quaternions.flags.writeable
    np.testing.assert_allclose(np.linalg.norm(out.quaternions, axis=1), 1.0, rtol=0, atol=1e-15)
    assert np.all(np.sum(out.quaternions[1:] * out.quaternions[:-1], axis=1) >= 0.0)
    np.testing.assert_array_equal(out.times, traj.times)


def test_a_transform_that_overflows_says_which_row():
    traj = Trajectory([0.0, 1.0], [[0.0, 0.0, 0.0], [1.7e308, 1.7e308, 0.0]])
    with pytest.raises(InvalidInputError, match="positions must be finite; row 1"):
        traj.transformed(RigidTransform(RollPitchYaw(0.0, 0.0, 0.7), [0.0, 0.0, 0.0]))


def test_smoothed_orientations_reduce_noise_and_keep_a_steady_turn():
    from scipy.spatial.transform import Rotation

    t = np.linspace(0.0, 2.0, 201)
    truth = Rotation.from_euler("z", 0.8 * t[:, None])  # a steady turn, 0.8 rad/s
    rng = np.random.default_rng(4)
    noise = Rotation.from_rotvec(rng.normal(0.0, 0.01, size=(len(t), 3)))
    noisy = Trajectory(t, np.zeros((len(t), 3)), (noise * truth).as_quat(scalar_first=True))
    smooth = noisy.smoothed(0.15)
    err_noisy = (noisy.rotations() * truth.inv()).magnitude()
    err_smooth = (smooth.rotations() * truth.inv()).magnitude()
    assert err_smooth.mean() < 0.5 * err_noisy.mean()
    np.testing.assert_allclose(np.linalg.norm(smooth.quaternions, axis=1), 1.0, atol=1e-12)
    exact = Trajectory(t, np.zeros((len(t), 3)), truth.as_quat(scalar_first=True)).smoothed(0.15)
    assert (exact.rotations() * truth.inv()).magnitude().max() < 1e-4


@pytest.mark.parametrize("scale", [1e200, -1e300, np.finfo(float).max, 1e-100])
def test_quaternions_of_any_finite_length_keep_their_rotation(scale):
    q = R0.as_quat(scalar_first=True)
    if abs(scale) < 1e-12:  # a length below 1e-12 is no rotation
        with pytest.raises(InvalidInputError, match="row 1 has zero norm"):
            Trajectory([0.0, 1.0], np.zeros((2, 3)), [q, q * scale])
        return
    traj = Trajectory([0.0, 1.0], np.zeros((2, 3)), [q, q * scale])
    np.testing.assert_allclose(np.linalg.norm(traj.quaternions, axis=1), 1.0, rtol=1e-15)
    assert rotation_error(traj.rotations(), Rotation.concatenate([R0, R0])) < 1e-12
