"""Invariants that must hold for any input (hypothesis): round trips, ranges, idempotence."""

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from drake_collab import HumanWorkspaceModel, Placement, PlacementBounds, Trajectory
from drake_collab.geometry.rotations import wrap_angle

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

lengths = st.floats(-10.0, 10.0, allow_nan=False)  # positions in a cell [m]
angles = st.floats(-50.0, 50.0, allow_nan=False)  # yaw beyond ±π too [rad]
placements = st.builds(Placement, lengths, lengths, angles)


def nonzero_quaternions(n: int) -> st.SearchStrategy[np.ndarray]:
    """(n, 4) quaternions, not normalised, of length at least 1e-3."""
    return arrays(float, (n, 4), elements=st.floats(-1.0, 1.0)).filter(
        lambda q: bool(np.all(np.linalg.norm(q, axis=1) > 1e-3))
    )


@st.composite
def trajectories(draw: st.DrawFn) -> Trajectory:
    n = draw(st.integers(1, 12))
    steps = draw(arrays(float, n, elements=st.floats(1e-3, 1.0)))
    positions = draw(arrays(float, (n, 3), elements=lengths))
    quaternions = draw(st.one_of(st.none(), nonzero_quaternions(n)))
    return Trajectory(np.cumsum(steps), positions, quaternions)


def inverse(theta: Placement) -> Placement:
    """θ⁻¹: X_DW for X_WD = (Rz(yaw), (x, y, 0))."""
    c, s = math.cos(theta.yaw), math.sin(theta.yaw)
    return Placement(-(c * theta.x + s * theta.y), s * theta.x - c * theta.y, -theta.yaw)


def rotation_angle_between(a: Rotation, b: Rotation) -> float:
    return float(np.max((a * b.inv()).magnitude()))


# -- placements -------------------------------------------------------------------------------


@FAST
@given(traj=trajectories(), theta=placements, z_offset=st.floats(-2.0, 2.0))
def test_transformed_then_inverse_is_the_identity(traj, theta, z_offset):
    there = traj.transformed(theta, z_offset=z_offset)
    back = there.transformed(inverse(theta), z_offset=-z_offset)
    np.testing.assert_array_equal(back.times, traj.times)
    np.testing.assert_allclose(back.positions, traj.positions, rtol=0, atol=1e-11)
    if traj.has_orientation:
        assert rotation_angle_between(back.rotations(), traj.rotations()) < 1e-12
    else:
        assert back.quaternions is None


@FAST
@given(traj=trajectories(), theta=placements)
def test_transformed_keeps_heights_and_distances(traj, theta):
    there = traj.transformed(theta)
    np.testing.assert_allclose(there.positions[:, 2], traj.positions[:, 2], atol=1e-12)
    gaps = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    np.testing.assert_allclose(
        np.linalg.norm(np.diff(there.positions, axis=0), axis=1), gaps, atol=1e-11
    )


@FAST
@given(angle=st.floats(-1e9, 1e9, allow_nan=False))
def test_wrap_angle_lands_in_its_range_and_is_idempotent(angle):
    wrapped = wrap_angle(angle)
    assert -math.pi < wrapped <= math.pi  # the documented (−π, π]
    assert wrap_angle(wrapped) == wrapped
    turns = (angle - wrapped) / (2.0 * math.pi)
    assert abs(turns - round(turns)) < 1e-6  # moved by whole turns only


def test_wrap_angle_ends_of_the_range():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(3.0 * math.pi) == math.pi


@st.composite
def bounds(draw: st.DrawFn) -> PlacementBounds:
    def interval(lo_min: float, hi_max: float) -> tuple[float, float]:
        lo = draw(st.floats(lo_min, hi_max - 0.01))
        return lo, draw(st.floats(lo + 0.01, hi_max))

    yaw = (-math.pi, math.pi) if draw(st.booleans()) else interval(-3.0, 3.0)
    return PlacementBounds(x=interval(-5.0, 5.0), y=interval(-5.0, 5.0), yaw=yaw)


@FAST
@given(box=bounds(), theta=arrays(float, 3, elements=st.floats(-1e3, 1e3)))
def test_project_lands_inside_and_is_idempotent(box, theta):
    projected = box.project(theta)
    assert box.x[0] <= projected[0] <= box.x[1]
    assert box.y[0] <= projected[1] <= box.y[1]
    if box.yaw_is_free:
        assert -math.pi < projected[2] <= math.pi
    else:
        assert box.yaw[0] <= projected[2] <= box.yaw[1]
    np.testing.assert_array_equal(box.project(projected), projected)


@FAST
@given(box=bounds(), data=st.data())
def test_project_leaves_points_inside_alone(box, data):
    inside = np.array(
        [data.draw(st.floats(*box.x)), data.draw(st.floats(*box.y)), data.draw(st.floats(*box.yaw))]
    )
    expected = inside.copy()
    if box.yaw_is_free:
        expected[2] = wrap_angle(inside[2])
    np.testing.assert_array_equal(box.project(inside), expected)


@FAST
@given(theta=placements)
def test_placement_array_round_trip(theta):
    assert Placement.from_array(theta.to_array()) == theta
    np.testing.assert_array_equal(Placement.coerce(theta.to_array()).to_array(), theta.to_array())


# -- orientations -----------------------------------------------------------------------------


@FAST
@given(data=st.data(), n=st.integers(2, 20))
def test_sign_continuity_keeps_every_rotation(data, n):
    q = data.draw(nonzero_quaternions(n))
    traj = Trajectory(np.arange(n, dtype=float), np.zeros((n, 3)), q)
    stored = traj.quaternions
    np.testing.assert_allclose(np.linalg.norm(stored, axis=1), 1.0, rtol=1e-14)
    # (≥ −1e-12: a dot product of ±1e-17 is a tie the code may break either way)
    assert np.all(np.sum(stored[1:] * stored[:-1], axis=1) >= -1e-12)
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(np.abs(np.sum(stored * unit, axis=1)), 1.0, rtol=1e-12)
    assert rotation_angle_between(traj.rotations(), Rotation.from_quat(q, scalar_first=True)) < 1e-9


@FAST
@given(
    q=nonzero_quaternions(1),
    exponent=st.floats(-9.0, 308.0),
    sign=st.sampled_from([-1.0, 1.0]),
)
def test_a_quaternion_of_any_length_is_the_same_rotation(q, exponent, sign):
    scaled = q * sign * 10.0**exponent / np.max(np.abs(q))
    traj = Trajectory([0.0], np.zeros((1, 3)), scaled)
    expected = Rotation.from_quat(q, scalar_first=True)
    assert rotation_angle_between(traj.rotations(), expected) < 1e-9


# -- the workspace model ----------------------------------------------------------------------


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_components=st.sampled_from([1, 2, "auto"]),
    covariance_type=st.sampled_from(["full", "tied", "diag", "spherical"]),
    dims=st.sampled_from(["xy", "xyz"]),
)
def test_workspace_model_json_round_trip_gives_the_same_log_density(
    seed, n_components, covariance_type, dims
):
    rng = np.random.default_rng(seed)
    centres = rng.uniform([-1.0, -1.0, 0.8], [1.0, 1.0, 1.3], (2, 3))
    points = np.vstack([rng.normal(c, rng.uniform(0.03, 0.2), (60, 3)) for c in centres])
    model = HumanWorkspaceModel(
        n_components=n_components,
        covariance_type=covariance_type,
        dims=dims,
        max_components=3,
        random_state=int(seed % 1000),
    ).fit(points)
    queries = rng.uniform([-3.0, -3.0, 0.0], [3.0, 3.0, 2.0], (25, 3))
    with tempfile.TemporaryDirectory() as folder:
        loaded = HumanWorkspaceModel.load(model.save(Path(folder) / "model.json"))
    assert loaded.get_params() == model.get_params()
    np.testing.assert_array_equal(loaded.log_density(queries), model.log_density(queries))
    np.testing.assert_array_equal(
        loaded.log_density_gradient(queries), model.log_density_gradient(queries)
    )


_MODEL: list[HumanWorkspaceModel] = []


def _small_model() -> HumanWorkspaceModel:
    # Fitted once for all examples (a fixture would be reset by hypothesis' health check).
    if not _MODEL:
        rng = np.random.default_rng(7)
        points = np.vstack([rng.normal([0.5, 0.0, 1.0], 0.1, (80, 3)),
                            rng.normal([-0.4, 0.6, 1.1], 0.05, (80, 3))])  # fmt: skip
        _MODEL.append(HumanWorkspaceModel(n_components=2, random_state=0).fit(points))
    return _MODEL[0]


@settings(max_examples=30, deadline=None)
@given(query=arrays(float, (4, 3), elements=st.floats(allow_nan=False, allow_infinity=False)))
def test_workspace_log_density_is_finite_for_any_finite_query(query):
    model = _small_model()
    assert np.all(np.isfinite(model.log_density(query)))
    assert np.all(np.isfinite(model.log_density_gradient(query)))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_workspace_log_density_refuses_non_finite_queries(bad):
    from drake_collab import InvalidInputError

    with pytest.raises(InvalidInputError, match="NaN|infinity"):
        _small_model().log_density([[0.0, bad, 1.0]])
