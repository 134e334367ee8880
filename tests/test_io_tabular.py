"""Plain CSV / NPZ readers and writers: exact round trips and errors that say where."""

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_collab import CollaborativeDemo, DataFormatError, InvalidInputError, Trajectory
from drake_collab import synthetic as syn
from drake_collab.exceptions import DrakeCollabError, GapTooLongError, PlausibilityWarning
from drake_collab.io import (
    load_demo,
    load_demo_csv,
    load_demo_npz,
    load_points,
    load_pose_csv,
    load_trajectory_csv,
    load_trajectory_npz,
    save_demo_csv,
    save_demo_npz,
    save_motive_csv,
    save_points,
    save_trajectory_csv,
    save_trajectory_npz,
)


def pose_traj():
    return syn.handover(duration=1.0, rate_hz=60.0, seed=1).robot


def assert_same(a: Trajectory, b: Trajectory):
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.has_orientation == b.has_orientation
    if a.has_orientation:
        np.testing.assert_array_equal(a.quaternions, b.quaternions)


# -- round trips ------------------------------------------------------------------------------


@pytest.mark.parametrize("position_only", [False, True])
def test_trajectory_csv_round_trip_is_exact(tmp_path, position_only):
    traj = pose_traj().position_only() if position_only else pose_traj()
    path = save_trajectory_csv(tmp_path / "t.csv", traj)
    header = path.read_text().splitlines()[0]
    assert header == ("t,x,y,z" if position_only else "t,x,y,z,qw,qx,qy,qz")
    assert_same(load_trajectory_csv(path), traj)


@pytest.mark.parametrize("position_only", [False, True])
def test_trajectory_npz_round_trip_is_exact(tmp_path, position_only):
    traj = pose_traj().position_only() if position_only else pose_traj()
    path = save_trajectory_npz(tmp_path / "t.npz", traj)
    assert_same(load_trajectory_npz(path), traj)


def test_npz_is_written_at_the_given_path(tmp_path):
    path = save_trajectory_npz(tmp_path / "no_suffix", pose_traj())
    assert path.exists() and not (tmp_path / "no_suffix.npz").exists()


def test_demo_npz_round_trip_keeps_name_and_metadata(tmp_path):
    demo = syn.handover(duration=1.0, rate_hz=60.0, seed=2)
    back = load_demo_npz(save_demo_npz(tmp_path / "d.npz", demo))
    assert_same(back.human, demo.human)
    assert_same(back.robot, demo.robot)
    assert back.name == demo.name
    assert dict(back.metadata) == dict(demo.metadata)
    assert_same(load_demo(tmp_path / "d.npz").robot, demo.robot)


def test_demo_csv_round_trip_with_a_position_only_part(tmp_path):
    demo = syn.handover(duration=1.0, rate_hz=60.0, seed=2)
    mixed = CollaborativeDemo(demo.human, demo.robot.position_only())
    path = save_demo_csv(tmp_path / "take7.csv", mixed)
    assert path.read_text().splitlines()[0] == "part,t,x,y,z,qw,qx,qy,qz"
    back = load_demo_csv(path)
    assert_same(back.human, mixed.human)
    assert_same(back.robot, mixed.robot)
    assert back.name == "take7"
    assert_same(load_demo(path).human, mixed.human)


def test_demo_npz_rejects_non_json_metadata(tmp_path):
    demo = syn.handover(duration=1.0, rate_hz=30.0)
    bad = CollaborativeDemo(demo.human, demo.robot, metadata={"x": object()})
    with pytest.raises(InvalidInputError, match="JSON"):
        save_demo_npz(tmp_path / "d.npz", bad)
    assert not (tmp_path / "d.npz").exists()


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
@pytest.mark.parametrize("dims", [2, 3])
def test_points_round_trip(tmp_path, suffix, dims):
    pts = np.random.default_rng(0).normal(size=(50, dims))
    back = load_points(save_points(tmp_path / f"p{suffix}", pts))
    np.testing.assert_array_equal(back, pts)


def test_writers_refuse_to_overwrite(tmp_path):
    path = tmp_path / "t.csv"
    path.write_text("keep me")
    with pytest.raises(InvalidInputError, match="already exists; pass overwrite=True"):
        save_trajectory_csv(path, pose_traj())
    with pytest.raises(InvalidInputError, match="already exists"):
        save_points(path, np.zeros((3, 2)))
    assert path.read_text() == "keep me"
    save_trajectory_csv(path, pose_traj(), overwrite=True)
    assert_same(load_trajectory_csv(path), pose_traj())


# -- errors -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("time,x,y,z\n0,1,2,3\n", r"row 1: header 'time,x,y,z': expected exactly"),
        ("t,x,y,z\n0,1,2,3\n0.1,1,oops,3\n", r"row 3: column 'y': expected a number, got 'oops'"),
        ("t,x,y,z\n0,1,2,3\n0.1,1,2\n", r"row 3: expected 4 values"),
        ("t,x,y,z\n0,1,2,3\n0.1,1,,3\n", r"row 3: column 'y': empty cell"),
        ("t,x,y,z\n0,1,2,3\n0,1,2,3\n", r"row 3: column 't': times must be strictly increasing"),
        ("t,x,y,z\n0,1,nan,3\n", r"row 2: column 'y': expected a finite number"),
        ("t,x,y,z,qw,qx,qy,qz\n0,1,2,3,0,0,0,0\n", r"row 2: .*zero quaternion"),
        ("t,x,y,z\n", "no samples"),
    ],
)
def test_trajectory_csv_errors_name_file_line_and_column(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataFormatError, match="bad.csv") as info:
        load_trajectory_csv(path)
    assert info.match(match)


def test_npz_errors(tmp_path):
    path = tmp_path / "x.npz"
    np.savez(path, t=np.arange(3.0))
    with pytest.raises(DataFormatError, match=r"missing array 'p'"):
        load_trajectory_npz(path)
    np.savez(path, t=np.arange(3.0), p=np.zeros((3, 2)))
    with pytest.raises(DataFormatError, match=r"positions must have shape \(3, 3\)"):
        load_trajectory_npz(path)
    np.savez(path, points=np.array([{"a": 1}], dtype=object))
    with pytest.raises(DataFormatError, match="pickle"):
        load_points(path)
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(DataFormatError, match="junk.npz"):
        load_trajectory_npz(tmp_path / "junk.npz")


def test_demo_csv_errors(tmp_path):
    path = tmp_path / "d.csv"
    path.write_text("part,t,x,y,z\nhuman,0,1,2,3\nrobbot,0,1,2,3\n")
    with pytest.raises(DataFormatError, match=r"row 3: column 'part': expected 'human' or 'robot'"):
        load_demo_csv(path)
    path.write_text("part,t,x,y,z\nhuman,0,1,2,3\nhuman,0.1,1,2,3\nrobot,0,1,2,3\n")
    with pytest.raises(DataFormatError, match="not on one time base"):
        load_demo_csv(path)


def test_points_errors(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("x,y,w\n1,2,3\n")
    with pytest.raises(DataFormatError, match=r"row 1: header 'x,y,w': expected exactly 'x,y'"):
        load_points(path)
    path.write_text("x,y\n1,2\n3,four\n")
    with pytest.raises(DataFormatError, match=r"row 3: column 'y'"):
        load_points(path)
    with pytest.raises(InvalidInputError, match=r"shape \(N, 2\) or \(N, 3\)"):
        save_points(tmp_path / "q.csv", np.zeros((4, 4)))


def test_load_demo_unknown_extension(tmp_path):
    with pytest.raises(DataFormatError, match="unknown demonstration file type '.txt'"):
        load_demo(tmp_path / "demo.txt")


# -- damaged and odd files ----------------------------------------------------------------------


@pytest.mark.parametrize("reader", [load_demo_npz, load_demo, load_points, load_trajectory_npz])
def test_empty_or_truncated_npz_names_the_file(tmp_path, reader):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(DataFormatError, match=r"empty\.npz: empty file"):
        reader(empty)
    whole = save_demo_npz(tmp_path / "whole.npz", syn.handover(duration=0.2, rate_hz=30.0))
    cut = tmp_path / "cut.npz"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(DataFormatError, match=r"cut\.npz: not a readable NPZ file"):
        reader(cut)


def test_a_damaged_npz_member_is_caught_by_its_checksum(tmp_path):
    path = save_points(tmp_path / "p.npz", np.ones((20, 3)))
    blob = bytearray(path.read_bytes())
    blob[blob.index(b"descr") + 12] ^= 0x01  # one bit of the array header
    path.write_bytes(bytes(blob))
    with pytest.raises(DataFormatError, match="damaged NPZ archive"):
        load_points(path)


def test_npz_members_of_the_wrong_kind(tmp_path):
    path = tmp_path / "s.npz"
    np.savez(path, t=np.array(["a", "b"]), p=np.zeros((2, 3)))
    with pytest.raises(DataFormatError, match=r"array 't' must hold real numbers"):
        load_trajectory_npz(path)
    np.savez(path, t=np.arange(2.0), p=np.zeros((2, 3)) + 1j)
    with pytest.raises(DataFormatError, match=r"array 'p' must hold real numbers"):
        load_trajectory_npz(path)
    demo = syn.handover(duration=0.2, rate_hz=30.0)
    arrays = {f"{k}_{a}": getattr(getattr(demo, k), f) for k in ("human", "robot")
              for a, f in (("t", "times"), ("p", "positions"))}  # fmt: skip
    np.savez(path, metadata=np.array("[1, 2]"), **arrays)
    with pytest.raises(DataFormatError, match="must hold a JSON object"):
        load_demo_npz(path)
    np.savez(path, metadata=np.array("{not json"), **arrays)
    with pytest.raises(DataFormatError, match="not valid JSON"):
        load_demo_npz(path)


def test_quaternions_with_huge_entries_are_normalised_not_zeroed(tmp_path):
    path = tmp_path / "q.csv"
    path.write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,1,1e200,0,0,1e200\n0.1,0,0,1,0,3e-5,4e-5,0\n")
    traj = load_trajectory_csv(path)
    s = np.sqrt(0.5)
    np.testing.assert_allclose(traj.quaternions, [[s, 0, 0, s], [0, 0.6, 0.8, 0]], atol=1e-15)
    for zero in ("0,0,0,0", "1e-200,0,0,0"):
        path.write_text(f"t,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n0.1,0,0,1,{zero}\n")
        with pytest.raises(DataFormatError, match="row 3: .*zero quaternion"):
            load_trajectory_csv(path)


def test_writers_are_atomic_and_leave_nothing_behind(tmp_path):
    traj = pose_traj()
    save_trajectory_csv(tmp_path / "a.csv", traj)
    save_trajectory_npz(tmp_path / "a.npz", traj)
    save_demo_npz(tmp_path / "d.npz", syn.handover(duration=0.2, rate_hz=30.0))
    with pytest.raises(InvalidInputError, match="already exists"):
        save_trajectory_npz(tmp_path / "a.npz", traj)
    with pytest.raises(InvalidInputError, match="is a folder"):
        save_points(tmp_path, np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="must be a Trajectory"):
        save_trajectory_csv(tmp_path / "b.csv", traj.positions)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "a.npz", "d.npz"]
    # A missing parent folder is created.
    assert save_points(tmp_path / "new" / "p.csv", np.zeros((2, 2))).exists()


# -- pose tables (other datasets) -------------------------------------------------------------


def test_pose_table_without_times_scalar_last(tmp_path):
    """The KTH layout: x,y,z,q0..q3 with q = (x, y, z, w), no time column."""
    path = tmp_path / "hand.csv"
    path.write_text("x,y,z,q0,q1,q2,q3\n0.1,0.2,0.9,0,0,0.6,0.8\n0.2,0.2,0.9,0,0,0,1\n")
    traj = load_pose_csv(path, rate_hz=120.0, quaternion_order="xyzw")
    np.testing.assert_allclose(traj.times, [0.0, 1 / 120.0])
    np.testing.assert_allclose(traj.positions[1], [0.2, 0.2, 0.9])
    np.testing.assert_allclose(traj.quaternions, [[0.8, 0, 0, 0.6], [1, 0, 0, 0]])
    scalar_first = load_pose_csv(path, rate_hz=120.0)  # the default reads q0 as w
    np.testing.assert_allclose(scalar_first.quaternions[1], [0, 0, 0, 1])
    with pytest.raises(InvalidInputError, match="rate_hz= .* or time_column="):
        load_pose_csv(path)


def test_pose_table_with_times_units_columns_and_occlusions(tmp_path):
    path = tmp_path / "wrist.csv"
    path.write_text(
        "stamp,px,py,pz,w,i,j,k\n"
        "0.00,100,0,900,1,0,0,0\n"
        "0.01,110,0,900,1,0,0,0\n"
        "0.02,nan,nan,nan,nan,nan,nan,nan\n"
        "0.03,130,0,900,1,0,0,0\n"
    )
    traj = load_pose_csv(
        path, time_column="stamp", columns=("px", "py", "pz", "w", "i", "j", "k"), length_units="mm"
    )
    np.testing.assert_allclose(traj.times, [0, 0.01, 0.02, 0.03], atol=1e-12)
    np.testing.assert_allclose(traj.positions[:, 0], [0.10, 0.11, 0.12, 0.13])  # filled
    with pytest.raises(GapTooLongError, match="time between its valid samples"):
        load_pose_csv(
            path, time_column="stamp", columns=("px", "py", "pz"), max_gap=0.015, length_units="mm"
        )
    with pytest.raises(DataFormatError, match="no column 'x' in the header"):
        load_pose_csv(path, rate_hz=100.0)
    position_only = load_pose_csv(
        path, time_column="stamp", columns=("px", "py", "pz"), length_units="mm"
    )
    assert not position_only.has_orientation
    with pytest.raises(InvalidInputError, match="unknown length unit 'feet'"):
        load_pose_csv(path, time_column="stamp", columns=("px", "py", "pz"), length_units="feet")


# -- the dispatcher -----------------------------------------------------------------------------


def test_load_demo_and_points_choose_the_reader(tmp_path):
    demo = syn.handover(duration=0.5, rate_hz=60.0, seed=3)
    motive = save_motive_csv(
        tmp_path / "take.csv", {"giver": demo.robot, "taker": demo.human}, frame_rate=60.0
    )
    from_motive = load_demo(motive, human="taker", robot="giver")
    np.testing.assert_allclose(from_motive.robot.positions, demo.robot.positions, atol=1e-9)
    assert from_motive.metadata["format"] == "motive"
    with pytest.raises(InvalidInputError, match="is a Motive export: pass human= and robot="):
        load_demo(motive)
    points = load_points(motive, body="giver")
    np.testing.assert_allclose(points, demo.robot.positions, atol=1e-9)
    plain = save_demo_csv(tmp_path / "plain.csv", demo)
    assert load_demo(plain).num_frames == demo.num_frames
    with pytest.raises(FileNotFoundError):
        load_demo(tmp_path / "missing.csv")


# -- properties ---------------------------------------------------------------------------------

PROPERTY = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
finite = st.floats(-1e6, 1e6, allow_nan=False, allow_subnormal=False)


@st.composite
def trajectories(draw, n=None, with_q=None):
    n = draw(st.integers(1, 8)) if n is None else n
    steps = draw(st.lists(st.floats(1e-3, 10.0), min_size=n - 1, max_size=n - 1))
    t = draw(st.floats(-100, 100)) + np.concatenate([[0.0], np.cumsum(steps)])
    p = np.array(draw(st.lists(st.tuples(finite, finite, finite), min_size=n, max_size=n)))
    with_q = draw(st.booleans()) if with_q is None else with_q
    q = None
    if with_q:
        rows = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda v: np.linalg.norm(v) > 1e-3)
        q = np.array(draw(st.lists(rows, min_size=n, max_size=n)))
    return Trajectory(t, p, q)


@PROPERTY
@given(traj=trajectories())
def test_trajectory_round_trips_are_exact(tmp_path, traj):
    assert_same(
        load_trajectory_csv(save_trajectory_csv(tmp_path / "t.csv", traj, overwrite=True)), traj
    )
    assert_same(
        load_trajectory_npz(save_trajectory_npz(tmp_path / "t.npz", traj, overwrite=True)), traj
    )


@st.composite
def demos(draw):
    n = draw(st.integers(2, 6))
    human = draw(trajectories(n=n))
    robot = draw(trajectories(n=n))
    robot = Trajectory(human.times, robot.positions, robot.quaternions)
    names = draw(st.lists(st.text(min_size=1, max_size=8), max_size=3, unique=True))
    bodies = {}
    for name in names:
        body = draw(trajectories(n=n))
        bodies[name] = Trajectory(human.times, body.positions, body.quaternions)
    meta = draw(
        st.dictionaries(st.text(max_size=5), st.integers() | st.text(max_size=5), max_size=3)
    )
    return CollaborativeDemo(
        human, robot, name=draw(st.text(max_size=10)), metadata=meta, bodies=bodies
    )


@PROPERTY
@given(demo=demos())
def test_demo_round_trips(tmp_path, demo):
    back = load_demo_npz(save_demo_npz(tmp_path / "d.npz", demo, overwrite=True))
    assert_same(back.human, demo.human)
    assert_same(back.robot, demo.robot)
    assert back.name == demo.name and dict(back.metadata) == dict(demo.metadata)
    assert list(back.bodies) == list(demo.bodies)
    for name, body in demo.bodies.items():
        assert_same(back.bodies[name], body)
    csv_back = load_demo_csv(save_demo_csv(tmp_path / "d.csv", demo, overwrite=True))
    assert_same(csv_back.human, demo.human)
    assert_same(csv_back.robot, demo.robot)


def point_lists(d):
    return st.lists(st.tuples(*[finite] * d), min_size=1, max_size=20)


@PROPERTY
@given(points=st.integers(2, 3).flatmap(point_lists), suffix=st.sampled_from([".csv", ".npz"]))
def test_points_round_trip_property(tmp_path, points, suffix):
    pts = np.array(points)
    back = load_points(save_points(tmp_path / f"p{suffix}", pts, overwrite=True))
    np.testing.assert_array_equal(back, pts)


def _files(tmp_path):
    demo = syn.handover(duration=0.2, rate_hz=30.0, seed=5)
    return {
        "t.csv": (save_trajectory_csv(tmp_path / "t.csv", demo.robot), [load_trajectory_csv]),
        "t.npz": (save_trajectory_npz(tmp_path / "t.npz", demo.robot), [load_trajectory_npz]),
        "d.csv": (save_demo_csv(tmp_path / "d.csv", demo), [load_demo_csv, load_demo]),
        "d.npz": (save_demo_npz(tmp_path / "d.npz", demo), [load_demo_npz, load_demo]),
        "p.csv": (save_points(tmp_path / "p.csv", demo.robot.positions), [load_points]),
        "p.npz": (save_points(tmp_path / "p.npz", demo.robot.positions), [load_points]),
        "pose.csv": (
            save_points(tmp_path / "pose.csv", np.ones((4, 3))),
            [lambda p: load_pose_csv(p, rate_hz=120.0, quaternion_order="xyzw")],
        ),
    }


@FUZZ
@given(data=st.data())
def test_whatever_the_bytes_only_our_errors(tmp_path_factory, data):
    tmp_path = tmp_path_factory.mktemp("fuzz")
    files = _files(tmp_path)
    name = data.draw(st.sampled_from(sorted(files)))
    original, readers = files[name]
    base = original.read_bytes()
    blob = data.draw(
        st.one_of(
            st.binary(max_size=500),
            st.integers(0, len(base)).map(lambda k: base[:k]),
            st.lists(st.tuples(st.integers(0, len(base) - 1), st.integers(0, 255)), max_size=8).map(
                lambda edits: _edited(base, edits)
            ),
            st.lists(
                st.tuples(
                    st.integers(0, len(base) - 1), st.sampled_from(list(b"0123456789,.-e\nn"))
                ),
                min_size=1,
                max_size=6,
            ).map(lambda edits: _edited(base, edits)),
        )
    )
    target = tmp_path / f"fuzzed_{name}"
    target.write_bytes(blob)
    for reader in readers:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # fuzzed numbers are often implausible
                reader(target)
        except DrakeCollabError:
            pass


def _edited(data: bytes, edits) -> bytes:
    out = bytearray(data)
    for at, value in edits:
        out[at] = value
    return bytes(out)


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_our_own_demo_files_are_checked_for_spikes_and_copies(tmp_path, suffix):
    demo = syn.handover(seed=0)
    p = demo.human.positions.copy()
    p[100, 0] += 0.5  # one frame half a metre off
    spiky = CollaborativeDemo(Trajectory(demo.times, p, demo.human.quaternions), demo.robot)
    save = save_demo_csv if suffix == ".csv" else save_demo_npz
    path = save(tmp_path / f"d{suffix}", spiky)
    with pytest.warns(PlausibilityWarning, match=r"the human wrist moves faster than 5 m/s.* "
                      r"frame 100 \(t = 0.8333 s\) up to 60.4 m/s"):  # fmt: skip
        load_demo(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the format's own reader reads, load_demo checks
        (load_demo_csv if suffix == ".csv" else load_demo_npz)(path)
    with pytest.warns(PlausibilityWarning, match="despiked"):
        fixed = load_demo(path, despike=True)
    np.testing.assert_allclose(fixed.human.positions[100], demo.human.positions[100], atol=5e-3)
    # The robot part a copy of the human part, moved by 10 cm: named.
    copied = CollaborativeDemo(demo.human, demo.human.transformed([0.1, 0.0, 0.0]))
    path = save(tmp_path / f"c{suffix}", copied)
    with pytest.warns(PlausibilityWarning, match=r"'human' and 'robot' are identical up to a "
                      r"constant offset \(0.1, 0, 0\) m"):  # fmt: skip
        load_demo(path)
