"""CollaborativeDemo and Placement: time base, alignment, placing a demo in the cell."""

import pickle

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, InvalidInputError, Placement, Trajectory
from drake_collab.workspace.plausibility import PlausibilityWarning, check_demo


def linear(t, a, b, quats=True):
    t = np.asarray(t, dtype=float)
    p = np.asarray(a) + np.outer(t, b)
    q = Rotation.from_rotvec(np.outer(t, [0, 0, 0.5])).as_quat(scalar_first=True) if quats else None
    return Trajectory(t, p, q)


def simple_demo():
    t = np.arange(11) / 10.0
    return CollaborativeDemo(
        linear(t, [1.0, 0.0, 0.9], [0.1, 0.0, 0.0]),
        linear(t, [0.0, 0.5, 1.1], [0.0, -0.1, 0.05]),
        name="take",
        metadata={"subject": "A", "nested": {"k": [1, 2]}},
    )


# -- Placement --------------------------------------------------------------------------------


def test_placement_array_round_trip():
    theta = Placement(0.4, -1.2, 2.5)
    np.testing.assert_array_equal(theta.to_array(), [0.4, -1.2, 2.5])
    assert Placement.from_array(theta.to_array()) == theta


@pytest.mark.parametrize(
    ("value", "match"),
    [([1.0, 2.0], r"shape \(3,\)"), ([1.0, np.nan, 0.0], "finite"), ("abc", "numeric")],
)
def test_placement_from_array_validates(value, match):
    with pytest.raises(InvalidInputError, match=match):
        Placement.from_array(value)


def test_placement_rejects_non_finite_field():
    with pytest.raises(InvalidInputError, match="yaw must be finite"):
        Placement(0.0, 0.0, np.inf)


def test_placement_to_transform():
    x, y, yaw = 0.7, -0.3, 0.9
    X_WD = Placement(x, y, yaw).to_transform()
    c, s = np.cos(yaw), np.sin(yaw)
    np.testing.assert_allclose(
        X_WD.rotation().matrix(), [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15
    )
    np.testing.assert_allclose(X_WD.translation(), [x, y, 0.0])


# -- construction -----------------------------------------------------------------------------


def test_parts_must_share_times():
    t = np.arange(11) / 10.0
    with pytest.raises(InvalidInputError, match=r"CollaborativeDemo\.aligned"):
        CollaborativeDemo(linear(t, [0, 0, 0], [1, 0, 0]), linear(t + 0.001, [0, 0, 0], [1, 0, 0]))
    with pytest.raises(InvalidInputError, match="not on one time base"):
        CollaborativeDemo(linear(t, [0, 0, 0], [1, 0, 0]), linear(t[:5], [0, 0, 0], [1, 0, 0]))


def test_parts_must_be_trajectories():
    t = np.arange(3) / 10.0
    with pytest.raises(InvalidInputError, match="robot must be a Trajectory"):
        CollaborativeDemo(linear(t, [0, 0, 0], [1, 0, 0]), np.zeros((3, 3)))


def test_metadata_is_a_read_only_copy():
    meta = {"subject": "A"}
    demo = CollaborativeDemo(simple_demo().human, simple_demo().robot, metadata=meta)
    meta["subject"] = "B"
    assert demo.metadata["subject"] == "A"
    with pytest.raises(TypeError):
        demo.metadata["subject"] = "C"


def test_pickle_round_trip():
    demo = simple_demo()
    back = pickle.loads(pickle.dumps(demo))
    np.testing.assert_array_equal(back.robot.positions, demo.robot.positions)
    assert back.name == "take" and back.metadata["nested"] == {"k": [1, 2]}


def test_properties():
    demo = simple_demo()
    assert demo.num_frames == 11
    assert demo.duration == pytest.approx(1.0)
    np.testing.assert_array_equal(demo.times, np.arange(11) / 10.0)


# -- alignment, resampling, trimming ----------------------------------------------------------


def test_aligned_resamples_on_the_overlap():
    human = linear(np.arange(201) / 100.0, [0, 0, 1], [0.2, 0.1, 0.0])  # [0, 2] s at 100 Hz
    robot = linear(0.5 + np.arange(301) / 120.0, [1, 0, 1], [0.0, -0.3, 0.1])  # [0.5, 3] s
    demo = CollaborativeDemo.aligned(human, robot, name="x")
    assert demo.times[0] == pytest.approx(0.5) and demo.times[-1] == pytest.approx(2.0)
    np.testing.assert_allclose(np.diff(demo.times), 1 / 120.0)  # the higher rate by default
    t = demo.times
    np.testing.assert_allclose(demo.human.positions, [0, 0, 1] + np.outer(t, [0.2, 0.1, 0]))
    np.testing.assert_allclose(demo.robot.positions, [1, 0, 1] + np.outer(t, [0, -0.3, 0.1]))
    assert demo.name == "x"

    at_50 = CollaborativeDemo.aligned(human, robot, rate_hz=50.0)
    np.testing.assert_allclose(at_50.times, 0.5 + np.arange(76) / 50.0)


def test_aligned_without_overlap_fails():
    a = linear(np.arange(10) / 10.0, [0, 0, 0], [1, 0, 0])
    with pytest.raises(InvalidInputError, match="do not overlap"):
        CollaborativeDemo.aligned(a, a.shifted(5.0))


def test_resample_and_trim_keep_name_and_metadata():
    demo = simple_demo()
    r = demo.resample(25.0)
    np.testing.assert_allclose(r.times, np.arange(26) / 25.0, atol=1e-12)
    np.testing.assert_allclose(r.human.positions[:, 0], 1.0 + 0.1 * r.times)
    tr = demo.trim(0.2, 0.6)
    np.testing.assert_allclose(tr.times, [0.2, 0.3, 0.4, 0.5, 0.6])
    assert r.name == tr.name == "take" and tr.metadata["nested"] == {"k": [1, 2]}


def test_swapped():
    demo = simple_demo()
    s = demo.swapped()
    np.testing.assert_array_equal(s.human.positions, demo.robot.positions)
    np.testing.assert_array_equal(s.robot.positions, demo.human.positions)


# -- placing ----------------------------------------------------------------------------------


def test_transformed_yaw_quarter_turn_hand_computed():
    t = [0.0, 1.0]
    part = Trajectory(t, [[1.0, 0.0, 0.8], [0.0, 0.0, 1.3]], [[1, 0, 0, 0], [1, 0, 0, 0]])
    demo = CollaborativeDemo(part, part)
    x0, y0 = 2.0, -1.0
    placed = demo.transformed(Placement(x0, y0, np.pi / 2))
    # (1, 0, z) → (x0, y0 + 1, z); the demo origin (0, 0, z) → (x0, y0, z).
    expected = [[x0, y0 + 1, 0.8], [x0, y0, 1.3]]
    np.testing.assert_allclose(placed.human.positions, expected, atol=1e-12)
    R = placed.robot.rotations()
    np.testing.assert_allclose(R.as_matrix()[0], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)


def test_transformed_rotates_orientations_and_keeps_heights():
    demo = simple_demo()
    theta = np.array([0.3, -0.2, -2.0])
    placed = demo.transformed(theta, z_offset=0.1)
    Rz = Rotation.from_euler("z", -2.0)
    for part in ("human", "robot"):
        before, after = getattr(demo, part), getattr(placed, part)
        expected = Rz.apply(np.array(before.positions)) + [0.3, -0.2, 0.1]  # scipy wants writable
        np.testing.assert_allclose(after.positions, expected, atol=1e-12)
        err = (after.rotations() * (Rz * before.rotations()).inv()).magnitude()
        assert np.max(err) < 1e-12
    np.testing.assert_allclose(placed.times, demo.times)
    assert placed.name == demo.name


def test_transformed_rejects_bad_theta():
    with pytest.raises(InvalidInputError, match=r"shape \(3,\)"):
        simple_demo().transformed([1.0, 2.0])


def test_smoothed_smooths_both_parts_alike():
    from drake_collab import synthetic

    demo = synthetic.handover(rate_hz=50.0, seed=3)
    smooth = demo.smoothed(0.1)
    np.testing.assert_array_equal(smooth.robot.positions, demo.robot.smoothed(0.1).positions)
    np.testing.assert_array_equal(smooth.human.quaternions, demo.human.smoothed(0.1).quaternions)
    assert smooth.name == demo.name


# -- what a demonstration must be -------------------------------------------------------------


def test_a_one_frame_demo_is_refused_up_front():
    part = Trajectory([0.5], [[0.4, 0.0, 1.0]], [[1, 0, 0, 0]])
    with pytest.raises(InvalidInputError, match=r"at least 2 frames .* got 1 at t = 0.5 s"):
        CollaborativeDemo(part, part)
    with pytest.raises(InvalidInputError, match="at least 2 frames"):
        simple_demo().resample_at([0.3])
    with pytest.raises(InvalidInputError, match="at least 2 frames"):
        simple_demo().trim(0.3, 0.3)
    assert simple_demo().trim(0.3, 0.4).num_frames == 2


def _scaled(demo, factor):
    return CollaborativeDemo(
        Trajectory(demo.times, demo.human.positions * factor, demo.human.quaternions),
        Trajectory(demo.times, demo.robot.positions * factor, demo.robot.quaternions),
        name=demo.name,
    )


def test_a_plausible_demo_passes_silently():
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_demo(simple_demo()) == []


@pytest.mark.parametrize(
    ("factor", "match"),
    [
        (1000.0, r"'take': wrist heights span \[900, 1150\] m.*more than a person"),
        (1e-3, r"'take': .*move over only 0.0011 m"),
    ],
)
def test_implausible_units_warn_or_raise(factor, match):
    demo = _scaled(simple_demo(), factor)  # millimetres read as metres, or the reverse
    with pytest.warns(PlausibilityWarning, match=match + ".*check_plausible=False"):
        problems = check_demo(demo)
    assert problems
    with pytest.raises(InvalidInputError, match=match):
        check_demo(demo, strict=True)


def test_heights_are_checked_where_the_demo_is_placed():
    demo = simple_demo()  # wrists at 0.9-1.15 m
    assert check_demo(demo, z_offset=1.3) == []
    with pytest.warns(PlausibilityWarning, match=r"heights span \[-0.6, -0.35\] m"):
        check_demo(demo, z_offset=-1.5)
    high = demo.human.positions.max(axis=0)
    assert check_demo(np.vstack([demo.human.positions, high + [0, 0, 1.0]])) == []
