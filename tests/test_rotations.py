"""geometry.rotations: conversions against Drake, the geodesic angle near 0 and π, Rz, wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis, Quaternion
from pydrake.math import RotationMatrix
from scipy.spatial.transform import Rotation

import drake_collab
from drake_collab import InvalidInputError
from drake_collab.geometry.rotations import (
    matrix_angle,
    matrix_to_quaternion,
    quaternion_angle,
    quaternion_product,
    quaternion_to_matrix,
    rotation_angle,
    rz,
    wrap_angle,
)


def _unit_quaternions(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    q = rng.normal(size=shape + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _axis_angle(axis: np.ndarray, angle: float) -> RotationMatrix:
    return RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis)))


def test_quaternion_to_matrix_matches_drake_batched():
    rng = np.random.default_rng(0)
    q = _unit_quaternions(rng, (2, 5))
    R = quaternion_to_matrix(q)
    assert R.shape == (2, 5, 3, 3)
    for i in range(2):
        for j in range(5):
            expected = RotationMatrix(Quaternion(q[i, j])).matrix()
            np.testing.assert_allclose(R[i, j], expected, rtol=0, atol=1e-15)
    # q and −q are one rotation; the norm does not matter.
    np.testing.assert_allclose(quaternion_to_matrix(-q), R, rtol=0, atol=0)
    np.testing.assert_allclose(quaternion_to_matrix(3.5 * q), R, rtol=0, atol=1e-15)
    # One quaternion in, one matrix out.
    assert quaternion_to_matrix(q[0, 0]).shape == (3, 3)


def test_round_trips_between_quaternions_and_matrices():
    rng = np.random.default_rng(1)
    q = _unit_quaternions(rng, (50,))
    back = matrix_to_quaternion(quaternion_to_matrix(q))
    sign = np.sign(np.sum(back * q, axis=1, keepdims=True))
    np.testing.assert_allclose(sign * back, q, rtol=0, atol=1e-15)
    R = quaternion_to_matrix(q)
    np.testing.assert_allclose(quaternion_to_matrix(matrix_to_quaternion(R)), R, atol=1e-15)
    # A Drake RotationMatrix is accepted and gives Drake's quaternion (up to sign).
    R_drake = _axis_angle(np.array([1.0, -2.0, 0.5]), 2.2)
    mine = matrix_to_quaternion(R_drake)
    theirs = R_drake.ToQuaternion().wxyz()
    np.testing.assert_allclose(np.sign(mine @ theirs) * mine, theirs, atol=1e-15)
    assert matrix_to_quaternion(R.reshape(5, 10, 3, 3)).shape == (5, 10, 4)


def test_bad_quaternions_and_matrices_are_named():
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    q[2] = 0.0
    with pytest.raises(InvalidInputError, match=r"quaternions at index \(2,\) is not a rotation"):
        quaternion_to_matrix(q)
    q[2] = [np.nan, 0, 0, 1]
    with pytest.raises(InvalidInputError, match="not a rotation"):
        quaternion_angle(q, q)
    with pytest.raises(InvalidInputError, match=r"shape \(\.\.\., 4\)"):
        quaternion_to_matrix(np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match=r"R_b must have shape \(\.\.\., 3, 3\)"):
        rotation_angle(np.eye(3), np.eye(4))


def test_angle_known_answers():
    axis = np.array([0.3, -0.5, 0.8])
    for angle in (0.0, 0.1, 1.0, 2.5, math.pi):
        R_a = _axis_angle(np.array([1.0, 2.0, 3.0]), 0.7)
        R_b = R_a.multiply(_axis_angle(axis, angle))
        value = rotation_angle(R_a, R_b)
        assert isinstance(value, float)
        assert value == pytest.approx(angle, abs=1e-15)
        assert rotation_angle(R_b, R_a) == pytest.approx(angle, abs=1e-15)
        q_a, q_b = R_a.ToQuaternion().wxyz(), R_b.ToQuaternion().wxyz()
        assert quaternion_angle(q_a, q_b) == pytest.approx(angle, abs=2e-15)
        assert matrix_angle(R_a.inverse().multiply(R_b)) == pytest.approx(angle, abs=1e-15)
    # The shorter way round: a turn by 3π/2 is a turn by π/2.
    assert rotation_angle(np.eye(3), rz(1.5 * math.pi)) == pytest.approx(0.5 * math.pi, abs=1e-15)


@pytest.mark.parametrize("angle", [1e-5, 1e-9, 1e-12])
def test_angle_near_zero_where_acos_fails(angle):
    axis = np.array([0.2, 0.9, -0.4])
    axis /= np.linalg.norm(axis)
    q = np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    # The acos form loses digits in cos(θ/2) ≈ 1: 1e4 times the error allowed
    # below (so this case would catch it).
    assert abs(2 * math.acos(min(1.0, q[0])) - angle) > 1e-8 * angle
    assert quaternion_angle(identity, q) == pytest.approx(angle, rel=1e-12)
    R = rz(angle)
    assert abs(math.acos(0.5 * (np.trace(R) - 1.0)) - angle) > 1e-8 * angle
    assert rotation_angle(np.eye(3), R) == pytest.approx(angle, rel=1e-12)
    # Between two general rotations: accurate to rounding in absolute terms.
    rng = np.random.default_rng(2)
    q_a = _unit_quaternions(rng, (20,))
    R_a = quaternion_to_matrix(q_a)
    R_b = R_a @ quaternion_to_matrix(q)
    np.testing.assert_allclose(rotation_angle(R_a, R_b), angle, rtol=0, atol=2e-15)


@pytest.mark.parametrize("gap", [1e-5, 1e-9, 1e-12])
def test_angle_near_pi_where_acos_fails(gap):
    angle = math.pi - gap
    axis = np.array([0.6, -0.3, 0.74])
    axis /= np.linalg.norm(axis)
    q = np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    assert quaternion_angle(identity, q) == pytest.approx(angle, abs=1e-15)
    R = quaternion_to_matrix(q)
    cos = 0.5 * (np.trace(R) - 1.0)
    assert abs(math.acos(max(-1.0, cos)) - angle) > 1e-13  # 10 times what is allowed below
    assert abs(rotation_angle(np.eye(3), R) - angle) < 1e-14


def test_angles_are_batched_and_agree():
    rng = np.random.default_rng(3)
    q_a, q_b = _unit_quaternions(rng, (4, 6)), _unit_quaternions(rng, (4, 6))
    R_a, R_b = quaternion_to_matrix(q_a), quaternion_to_matrix(q_b)
    from_matrices = rotation_angle(R_a, R_b)
    assert from_matrices.shape == (4, 6)
    np.testing.assert_allclose(quaternion_angle(q_a, q_b), from_matrices, rtol=0, atol=1e-14)
    # Signs and norms of the quaternions do not matter; the angle is symmetric.
    np.testing.assert_allclose(quaternion_angle(-2.0 * q_a, q_b), from_matrices, atol=1e-14)
    np.testing.assert_allclose(rotation_angle(R_b, R_a), from_matrices, rtol=0, atol=1e-14)
    # One rotation against a batch broadcasts.
    np.testing.assert_allclose(
        rotation_angle(np.eye(3), R_b[0]), matrix_angle(R_b[0]), rtol=0, atol=1e-15
    )
    np.testing.assert_allclose(
        quaternion_angle(np.array([1.0, 0, 0, 0]), q_b[0]), matrix_angle(R_b[0]), atol=1e-14
    )
    assert np.all((from_matrices >= 0) & (from_matrices <= math.pi))


def test_rz():
    np.testing.assert_allclose(rz(0.5 * math.pi) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-16)
    for a, b in ((0.3, 1.1), (-2.0, 2.9), (3.0, 3.0)):
        np.testing.assert_allclose(rz(a) @ rz(b), rz(a + b), rtol=0, atol=1e-15)
        np.testing.assert_allclose(rz(a), RotationMatrix.MakeZRotation(a).matrix(), atol=1e-16)
        assert rotation_angle(rz(a), rz(b)) == pytest.approx(abs(wrap_angle(b - a)), abs=1e-14)
    yaws = np.array([[0.1, -0.2, 3.0], [1.0, 2.0, -3.0]])
    R = rz(yaws)
    assert R.shape == (2, 3, 3, 3)
    for index in np.ndindex(yaws.shape):
        np.testing.assert_array_equal(R[index], rz(yaws[index]))
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-15
    )


def test_wrap_angle_and_the_public_names():
    assert wrap_angle(1.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(7.0) == pytest.approx(7.0 - 2 * math.pi)
    assert wrap_angle(-0.25) == -0.25
    # The geometry package exports this module's names.
    assert drake_collab.geometry.wrap_angle is wrap_angle
    assert drake_collab.geometry.rotation_angle is rotation_angle
    assert drake_collab.geometry.quaternion_angle is quaternion_angle


def test_matrix_to_quaternion_picks_scipys_sign_near_every_formulas_edge():
    # Shepperd's method picks one of four formulas per matrix; each must agree with
    # scipy's (the sign included) where it is chosen: about x, y, z by nearly π (a
    # diagonal entry the largest), near the identity (the trace), and in general.
    rng = np.random.default_rng(4)
    R = [Rotation.random(300, random_state=5).as_matrix(), np.eye(3)[None]]
    for axis in np.eye(3):
        for angle in (np.pi, np.pi - 1e-9, np.pi - 0.3, 1e-12):
            R.append(
                Rotation.from_rotvec(angle * (axis + 1e-3 * rng.normal(size=3))).as_matrix()[None]
            )
    R = np.concatenate(R)
    np.testing.assert_allclose(
        matrix_to_quaternion(R),
        Rotation.from_matrix(R).as_quat(scalar_first=True),
        rtol=0,
        atol=1e-15,
    )


def test_quaternion_product_composes_rotations_as_matrices_do():
    rng = np.random.default_rng(6)
    a, b = _unit_quaternions(rng, (40,)), _unit_quaternions(rng, (40,))
    np.testing.assert_allclose(
        quaternion_to_matrix(quaternion_product(a, b)),
        quaternion_to_matrix(a) @ quaternion_to_matrix(b), rtol=0, atol=1e-15,
    )  # fmt: skip
    # One rotation applied to a batch broadcasts; a zero quaternion is refused.
    np.testing.assert_allclose(
        quaternion_product(a[0], b), quaternion_product(np.tile(a[0], (40, 1)), b)
    )
    with pytest.raises(InvalidInputError, match="q_b is not a rotation"):
        quaternion_product(a, np.zeros(4))


def test_matrix_to_quaternion_refuses_what_is_no_rotation():
    with pytest.raises(InvalidInputError, match=r"R is not a rotation: det -1"):
        matrix_to_quaternion(np.diag([1.0, 1.0, -1.0]))  # a reflection
    with pytest.raises(InvalidInputError, match=r"R at index \(1,\) is not a rotation: det nan"):
        matrix_to_quaternion(np.stack([np.eye(3), np.full((3, 3), np.nan)]))
