"""Plain CSV / NPZ readers and writers: exact round trips and errors that say where."""

import numpy as np
import pytest

from drake_collab import CollaborativeDemo, DataFormatError, InvalidInputError, Trajectory
from drake_collab import synthetic as syn
from drake_collab.io import (
    load_demo,
    load_demo_csv,
    load_demo_npz,
    load_points,
    load_trajectory_csv,
    load_trajectory_npz,
    save_demo_csv,
    save_demo_npz,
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
