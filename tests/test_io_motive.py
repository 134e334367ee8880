"""Motive CSV: a hand-written export, conversions to Z-up metres, errors, round trips."""

import csv
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, DataFormatError, InvalidInputError, Trajectory
from drake_collab import synthetic as syn
from drake_collab.exceptions import DrakeCollabError, GapTooLongError, PlausibilityWarning
from drake_collab.io import (
    load_demo,
    load_demo_motive,
    load_motive_csv,
    load_motive_markers,
    read_motive_csv,
    save_motive_csv,
)

# A 100 Hz take as Motive exports it: one rigid body "Wrist" rotating about Motive's
# (vertical) Y axis by 22.5° per frame while moving, its rigid-body marker, and an
# unlabeled marker; millimetres; the wrist is occluded in frames 2 and 3 (file lines
# 10 and 11), the unlabeled marker from frame 2 on.
MOTIVE_MM = """\
Format Version,1.23,Take Name,Handover 001,Take Notes,,Capture Frame Rate,100.000000,Export Frame Rate,100.000000,Capture Start Time,2023-05-04 02.15.36.912 PM,Capture Start Frame,0,Total Frames in Take,6,Total Exported Frames,6,Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global

,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body Marker,Rigid Body Marker,Rigid Body Marker,Rigid Body Marker,Marker,Marker,Marker
,Name,Wrist,Wrist,Wrist,Wrist,Wrist,Wrist,Wrist,Wrist,Wrist:Marker1,Wrist:Marker1,Wrist:Marker1,Wrist:Marker1,Unlabeled 1000,Unlabeled 1000,Unlabeled 1000
,ID,1,1,1,1,1,1,1,1,1:1,1:1,1:1,1:1,5A3C2F11,5A3C2F11,5A3C2F11
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,Position,Position,Position,Marker Quality,Position,Position,Position
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,,X,Y,Z
0,0.000000,0.000000,0.000000,0.000000,1.000000,100.000000,200.000000,300.000000,0.210000,110.000000,210.000000,290.000000,0.987000,500.000000,0.000000,-250.000000
1,0.010000,0.000000,0.195090,0.000000,0.980785,110.000000,200.000000,295.000000,0.210000,110.000000,210.000000,290.000000,0.987000,502.000000,0.000000,-250.000000
2,0.020000,,,,,,,,,110.000000,210.000000,290.000000,0.987000,,,
3,0.030000,,,,,,,,,110.000000,210.000000,290.000000,0.987000,,,
4,0.040000,0.000000,0.707107,0.000000,0.707107,140.000000,200.000000,280.000000,0.210000,110.000000,210.000000,290.000000,0.987000,,,
5,0.050000,0.000000,0.831470,0.000000,0.555570,150.000000,200.000000,275.000000,0.210000,110.000000,210.000000,290.000000,0.987000,,,
"""  # noqa: E501

# The same kind of export in metres, two rigid bodies, the second one starting late.
MOTIVE_M = """\
Format Version,1.23,Take Name,Two,Capture Frame Rate,100.000000,Export Frame Rate,100.000000,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global

,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body
,Name,A,A,A,A,A,A,A,B,B,B,B,B,B,B
,ID,1,1,1,1,1,1,1,2,2,2,2,2,2,2
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Rotation,Rotation,Rotation,Rotation,Position,Position,Position
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,X,Y,Z,W,X,Y,Z
0,0.000000,0,0,0,1,0.100000,0.200000,0.300000,,,,,,,
1,0.010000,0,0,0,1,0.110000,0.200000,0.300000,0,0,0,1,1.000000,1.000000,1.000000
2,0.020000,0,0,0,1,0.120000,0.200000,0.300000,0,0,0,1,1.000000,1.010000,1.000000
3,0.030000,0,0,0,1,0.130000,0.200000,0.300000,0,0,0,1,1.000000,1.020000,1.000000
"""  # noqa: E501


def write(tmp_path, text, name="take.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def Rz(deg):
    return Rotation.from_euler("z", deg, degrees=True)


RX90 = Rotation.from_euler("x", 90, degrees=True)  # C: Motive Y-up into our Z-up


# -- the hand-written export ------------------------------------------------------------------


def test_reads_z_up_metres_and_fills_the_occlusion(tmp_path):
    bodies = load_motive_csv(write(tmp_path, MOTIVE_MM), max_gap=0.05)
    assert list(bodies) == ["Wrist"]  # markers are never taken for rigid bodies
    wrist = bodies["Wrist"]
    np.testing.assert_allclose(wrist.times, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05], atol=1e-12)
    # Motive (x, y, z) mm → our (x, −z, y) m; frames 2 and 3 are linear fills.
    expected = [
        [0.100, -0.300, 0.2],
        [0.110, -0.295, 0.2],
        [0.120, -0.290, 0.2],
        [0.130, -0.285, 0.2],
        [0.140, -0.280, 0.2],
        [0.150, -0.275, 0.2],
    ]
    np.testing.assert_allclose(wrist.positions, expected, atol=1e-9)


def test_rotation_about_motive_y_becomes_rotation_about_our_z(tmp_path):
    wrist = load_motive_csv(write(tmp_path, MOTIVE_MM))["Wrist"]
    R = wrist.rotations()
    # Motive's identity becomes C = Rx(+90°): the body's own y axis points up (our z).
    assert (R[0] * RX90.inv()).magnitude() < 1e-6
    np.testing.assert_allclose(R[0].apply([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0], atol=1e-6)
    for k in range(6):  # includes the slerped frames 2 and 3
        relative = R[k] * R[0].inv()
        assert (relative * Rz(22.5 * k).inv()).magnitude() < 2e-6, k
    np.testing.assert_allclose(np.linalg.norm(wrist.quaternions, axis=1), 1.0)


def test_markers_are_kept_beside_the_rigid_bodies(tmp_path):
    path = write(tmp_path, MOTIVE_MM)
    take = read_motive_csv(path)
    assert list(take.rigid_bodies) == ["Wrist"]
    assert list(take.rigid_body_markers) == ["Wrist:Marker1"]
    assert list(take.markers) == ["Unlabeled 1000"]
    assert take.frame_rate == 100.0
    assert take.header["Take Name"] == "Handover 001"
    np.testing.assert_allclose(take.rigid_body_markers["Wrist:Marker1"][0], [0.11, -0.29, 0.21])
    np.testing.assert_allclose(take.marker_quality["Wrist:Marker1"], 0.987)
    assert take.mean_marker_error["Wrist"][0] == pytest.approx(0.21e-3)
    # Occluded rigid-body frames stay NaN in the raw take.
    assert np.isnan(take.rigid_bodies["Wrist"][2:4]).all()

    unlabeled = load_motive_markers(path)["Unlabeled 1000"]
    assert not unlabeled.has_orientation
    np.testing.assert_allclose(unlabeled.times, [0.0, 0.01])
    np.testing.assert_allclose(unlabeled.positions, [[0.5, 0.25, 0.0], [0.502, 0.25, 0.0]])
    rbm = load_motive_markers(path, kind="Rigid Body Marker")
    assert list(rbm) == ["Wrist:Marker1"] and rbm["Wrist:Marker1"].num_frames == 6


def test_optional_parent_row_is_found_by_its_label(tmp_path):
    lines = MOTIVE_MM.splitlines()
    parent = ",Parent" + "," * 15
    text = "\n".join(lines[:5] + [parent] + lines[5:]) + "\n"
    a = load_motive_csv(write(tmp_path, text, "parent.csv"))["Wrist"]
    b = load_motive_csv(write(tmp_path, MOTIVE_MM))["Wrist"]
    np.testing.assert_array_equal(a.positions, b.positions)


def test_metres_file_and_leading_occlusion(tmp_path):
    bodies = load_motive_csv(write(tmp_path, MOTIVE_M))
    np.testing.assert_allclose(bodies["A"].positions[0], [0.1, -0.3, 0.2])
    assert bodies["B"].times[0] == pytest.approx(0.01)  # B is first seen in frame 1
    np.testing.assert_allclose(bodies["B"].positions[-1], [1.0, -1.0, 1.02])


# -- errors -----------------------------------------------------------------------------------


def test_non_numeric_cell_names_file_line_and_column(tmp_path):
    path = write(tmp_path, MOTIVE_MM.replace("295.000000", "29x.5"))
    expected = "take.csv, row 9: column \"Rigid Body 'Wrist' Position Z\": expected a number"
    with pytest.raises(DataFormatError, match=expected) as info:
        load_motive_csv(path)
    assert info.value.row == 9 and info.value.path == path


def test_gap_longer_than_max_gap_names_body_and_span(tmp_path):
    path = write(tmp_path, MOTIVE_MM)
    with pytest.raises(GapTooLongError, match=r"rigid body 'Wrist'.*from t=0\.01 s to t=0\.04 s"):
        load_motive_csv(path, max_gap=0.02)


def test_unknown_length_unit(tmp_path):
    path = write(tmp_path, MOTIVE_MM.replace("Length Units,Millimeters", "Length Units,Inches"))
    with pytest.raises(DataFormatError, match="unknown Length Units 'Inches'"):
        load_motive_csv(path)


def test_unknown_rigid_body_lists_everything_in_the_file(tmp_path):
    expected = (
        r"no rigid body or bone named 'Elbow'; the file has rigid bodies: 'Wrist'; "
        r"skeleton bones: none; markers: 'Unlabeled 1000'"
    )
    with pytest.raises(InvalidInputError, match=expected):
        load_motive_csv(write(tmp_path, MOTIVE_MM), rigid_bodies=["Elbow"])
    with pytest.raises(InvalidInputError, match="rigid body, bone or marker named 'Elbow'"):
        load_demo_motive(write(tmp_path, MOTIVE_M, "m.csv"), human="A", robot="Elbow")


def test_odd_rotation_columns_skip_the_body_with_a_warning(tmp_path):
    text = MOTIVE_MM.replace("Rotation Type,Quaternion", "Rotation Type,XYZ").replace(
        "Frame,Time (Seconds),X,Y,Z,W,", "Frame,Time (Seconds),X,Y,Z,,"
    )
    path = write(tmp_path, text)
    with pytest.warns(UserWarning, match=r"'Wrist': its rotation columns \['', 'X', 'Y', 'Z'\]"):
        take = read_motive_csv(path)
    assert take.skipped.keys() == {"Wrist"} and list(take.markers) == ["Unlabeled 1000"]
    with pytest.warns(UserWarning), pytest.raises(DataFormatError, match="skipped: 'Wrist'"):
        load_motive_csv(path)


def test_not_a_motive_file(tmp_path):
    with pytest.raises(DataFormatError, match="Format Version"):
        read_motive_csv(write(tmp_path, "t,x,y,z\n0,1,2,3\n"))


def test_local_coordinates_are_refused(tmp_path):
    path = write(tmp_path, MOTIVE_MM.replace("Coordinate Space,Global", "Coordinate Space,Local"))
    with pytest.raises(DataFormatError, match="Coordinate Space 'Local'"):
        read_motive_csv(path)


# -- writing and round trips ------------------------------------------------------------------


def test_round_trip_with_occlusions_in_millimetres(tmp_path):
    demo = syn.handover(duration=1.0, rate_hz=120.0, seed=4)
    robot = syn.occlude(demo.robot, num_gaps=2, gap_frames=4, seed=2)
    path = save_motive_csv(
        tmp_path / "out.csv",
        {"giver": robot, "taker": demo.human},
        frame_rate=120.0,
        length_units="Millimeters",
        markers={"tip": demo.human.position_only()},
    )
    take = read_motive_csv(path)
    raw = take.rigid_bodies["giver"]
    assert np.isnan(raw[:, 0]).sum() == 8  # the occluded frames come back blank
    back = load_motive_csv(path, max_gap=0.05)
    np.testing.assert_allclose(back["taker"].positions, demo.human.positions, atol=1e-9)
    np.testing.assert_allclose(back["taker"].quaternions, demo.human.quaternions, atol=1e-8)
    np.testing.assert_allclose(back["taker"].times, demo.times, atol=1e-9)
    filled = robot.fill_gaps(0.05)
    np.testing.assert_allclose(back["giver"].positions, filled.positions, atol=1e-9)
    np.testing.assert_allclose(back["giver"].quaternions, filled.quaternions, atol=1e-8)
    markers = load_motive_markers(path)
    np.testing.assert_allclose(markers["tip"].positions, demo.human.positions, atol=1e-9)


def test_written_file_is_y_up_scalar_last(tmp_path):
    q = Rz(30).as_quat(scalar_first=True)
    traj = syn.line(start=[0.1, 0.2, 0.3], end=[0.1, 0.2, 0.3], duration=0.02, rate_hz=100.0)
    traj = type(traj)(traj.times, traj.positions, np.tile(q, (traj.num_frames, 1)))
    path = save_motive_csv(tmp_path / "yup.csv", {"W": traj}, frame_rate=100.0)
    rows = list(csv.reader(path.read_text().splitlines()))
    assert rows[0][0] == "Format Version" and rows[1] == []
    assert rows[2][:3] == ["", "Type", "Rigid Body"] and rows[6][:2] == ["Frame", "Time (Seconds)"]
    values = np.array(rows[7][2:9], dtype=float)
    # R_M = C^T R_Z: our Rz(30°) is Motive's Ry(30°)·C^T; Motive stores (x, y, z, w).
    R_M = Rotation.from_quat(values[:4])
    expected = Rotation.from_euler("y", 30, degrees=True) * RX90.inv()
    assert (R_M * expected.inv()).magnitude() < 1e-8
    np.testing.assert_allclose(values[4:], [0.1, 0.3, -0.2])  # our (x, y, z) → Motive (x, z, −y)


def test_writer_refuses_to_overwrite(tmp_path):
    path = write(tmp_path, MOTIVE_MM)
    wrist = load_motive_csv(path)["Wrist"]
    with pytest.raises(InvalidInputError, match="already exists"):
        save_motive_csv(path, {"Wrist": wrist}, frame_rate=100.0)
    assert path.read_text() == MOTIVE_MM
    save_motive_csv(path, {"Wrist": wrist}, frame_rate=100.0, overwrite=True)
    assert "Wrist" in read_motive_csv(path).rigid_bodies


def test_writer_needs_times_on_the_frame_grid(tmp_path):
    traj = syn.circle(duration=1.0, rate_hz=50.0)
    with pytest.raises(InvalidInputError, match="frame grid"):
        save_motive_csv(tmp_path / "x.csv", {"c": traj}, frame_rate=120.0)


# -- demonstrations ---------------------------------------------------------------------------


def test_load_demo_motive_spans_the_common_frames(tmp_path):
    path = write(tmp_path, MOTIVE_M)
    demo = load_demo_motive(path, human="B", robot="A")
    assert isinstance(demo, CollaborativeDemo) and demo.name == "Two"
    np.testing.assert_allclose(demo.times, [0.01, 0.02, 0.03])
    np.testing.assert_allclose(demo.robot.positions[:, 0], [0.11, 0.12, 0.13])
    np.testing.assert_allclose(demo.human.positions[:, 1], [-1.0, -1.0, -1.0])
    assert demo.metadata["robot_body"] == "A"
    via_dispatch = load_demo(path, human="B", robot="A")
    np.testing.assert_array_equal(via_dispatch.robot.positions, demo.robot.positions)
    with pytest.raises(InvalidInputError, match="human= and robot="):
        load_demo(path)


# -- exports from other Motive versions -------------------------------------------------------


def test_empty_label_cells_and_frame_time_row_are_found_by_shape(tmp_path):
    """Motive 1.21/1.22 write ``,,Rigid Body,...`` and ``Frame,Time``."""
    text = MOTIVE_MM
    for label in ("Type", "Name", "ID"):
        text = text.replace(f"\n,{label},", "\n,,")
    text = text.replace("Frame,Time (Seconds),", "Frame,Time,")
    a = load_motive_csv(write(tmp_path, text, "old.csv"))["Wrist"]
    b = load_motive_csv(write(tmp_path, MOTIVE_MM))["Wrist"]
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.quaternions, b.quaternions)


EULER = """\
Format Version,1.23,Take Name,E,Export Frame Rate,100.000000,Rotation Type,{order},Length Units,Meters,Coordinate Space,Global

,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Marker,Marker,Marker
,Name,Hand,Hand,Hand,Hand,Hand,Hand,M1,M1,M1
,ID,1,1,1,1,1,1,2,2,2
,,Rotation,Rotation,Rotation,Position,Position,Position,Position,Position,Position
Frame,Time (Seconds),X,Y,Z,X,Y,Z,X,Y,Z
0,0.000000,90,90,0,0.1,0.2,0.3,1,2,3
1,0.010000,30,0,0,0.1,0.2,0.3,1,2,3
"""  # noqa: E501


def _rx(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def test_euler_angles_with_a_known_order(tmp_path):
    hand = load_motive_csv(write(tmp_path, EULER.format(order="XYZ")))["Hand"]
    R = hand.rotations().as_matrix()
    C = RX90.as_matrix()
    # Rotation Type XYZ: R_M = Rx(X)·Ry(Y)·Rz(Z) (intrinsic), then R = C·R_M.
    np.testing.assert_allclose(R[0], C @ _rx(90) @ _ry(90), atol=1e-12)
    np.testing.assert_allclose(R[1], C @ _rx(30), atol=1e-12)
    # The order changes the answer: YXZ composes Ry(90)·Rx(90).
    hand = load_motive_csv(write(tmp_path, EULER.format(order="YXZ"), "yxz.csv"))["Hand"]
    np.testing.assert_allclose(hand.rotations().as_matrix()[0], C @ _ry(90) @ _rx(90), atol=1e-12)


def test_euler_without_an_order_skips_the_body_and_keeps_the_markers(tmp_path):
    text = EULER.format(order="XYZ").replace("Rotation Type,XYZ,", "")
    path = write(tmp_path, text)
    with pytest.warns(UserWarning, match=r"skipped 1 bodies: 'Hand'.*does not say in which order"):
        take = read_motive_csv(path)
    assert not take.rigid_bodies and "Hand" in take.skipped
    np.testing.assert_allclose(load_motive_markers(path)["M1"].positions[0], [1, -3, 2])
    with (
        pytest.warns(UserWarning),
        pytest.raises(DataFormatError, match="'Hand' could not be read"),
    ):
        load_demo_motive(path, human="M1", robot="Hand")
    # rotation_type= says what the header does not.
    hand = load_motive_csv(path, rotation_type="XYZ")["Hand"]
    np.testing.assert_allclose(
        hand.rotations().as_matrix()[1], RX90.as_matrix() @ _rx(30), atol=1e-12
    )
    with pytest.raises(InvalidInputError, match="rotation_type must be"):
        read_motive_csv(path, rotation_type="XYY")


SKELETON = """\
Format Version,1.25,Take Name,S,Export Frame Rate,100,Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global,,,,,,,,,,,,,,,,,,
,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,,
,Type,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone,Bone Marker,Bone Marker,Bone Marker,Marker,Marker,Marker,,,,
,Name,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:RHand,S:RHand,S:RHand,S:RHand,S:RHand,S:RHand,S:RHand,S:RHandOut,S:RHandOut,S:RHandOut,S:Nose,S:Nose,S:Nose,,,,
,ID,1,1,1,1,1,1,1,2,2,2,2,2,2,2,3,3,3,4,4,4,,,,
,Parent,Root,Root,Root,Root,Root,Root,Root,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:Hip,S:RHand,S:RHand,S:RHand,,,,,,,
,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Position,Position,Position,Position,Position,Position,,,,
Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,X,Y,Z,W,X,Y,Z,X,Y,Z,X,Y,Z,,,,
0,0,0,0,0,1,0,900,0,0,0,0,1,300,1000,-100,320,1000,-100,0,1600,0,,,,
1,0.01,0,0,0,1,0,900,0,0,0,0,1,310,1000,-100,330,1000,-100,0,1600,0,,,,
2,0.02,0,0,0,1,0,900,0,0,0,0,1,320,1000,-100,340,1000,-100,0,1600,0,,,,
"""  # noqa: E501


def test_skeleton_bones_are_bodies_and_bone_markers_are_kept(tmp_path):
    path = write(tmp_path, SKELETON)
    take = read_motive_csv(path)
    assert sorted(take.bones) == ["S:Hip", "S:RHand"] and not take.rigid_bodies
    np.testing.assert_allclose(take.bone_markers["S:RHandOut"][0], [0.32, 0.1, 1.0])
    bones = load_motive_csv(path)
    assert list(bones) == ["S:Hip", "S:RHand"]
    np.testing.assert_allclose(bones["S:RHand"].positions[:, 0], [0.30, 0.31, 0.32])
    assert bones["S:Hip"].positions[0, 2] == pytest.approx(0.9)
    rhand_out = load_motive_markers(path, kind="Bone Marker")["S:RHandOut"]
    np.testing.assert_allclose(rhand_out.positions[:, 0], [0.32, 0.33, 0.34])
    demo = load_demo_motive(path, human="S:Nose", robot="S:RHand", check_plausible=False)
    assert demo.robot.has_orientation and not demo.human.has_orientation
    assert demo.metadata["robot_body"] == "S:RHand"


def test_the_same_body_twice_is_refused(tmp_path):
    path = write(tmp_path, MOTIVE_M)
    with pytest.raises(InvalidInputError, match="both name the body 'A'"):
        load_demo_motive(path, human="A", robot="A")
    with pytest.raises(InvalidInputError, match="both name the body 'A'"):
        load_demo(path, human="A", robot="A")


def test_markers_only_file_points_to_load_motive_markers(tmp_path):
    text = """\
Format Version,1.23,Take Name,M,Export Frame Rate,100,Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global

,Type,Marker,Marker,Marker
,Name,Unlabeled 1,Unlabeled 1,Unlabeled 1
,ID,1,1,1
,,Position,Position,Position
Frame,Time (Seconds),X,Y,Z
0,0,1,2,3
1,0.01,1,2,3
"""  # noqa: E501
    path = write(tmp_path, text)
    with pytest.raises(
        DataFormatError, match=r"only 1 markers \('Unlabeled 1'\).*load_motive_markers"
    ):
        load_motive_csv(path)
    assert list(load_motive_markers(path)) == ["Unlabeled 1"]


def test_export_without_data_columns_says_so(tmp_path):
    header = MOTIVE_M.splitlines()[0]
    for text in (
        f"{header}\n\n,Type\n,Name\n,ID\n,\nFrame,Time (Seconds)\n0,0.000000\n1,0.010000\n",
        f"{header}\n\nFrame,Time (Seconds)\n0,0.000000\n",
    ):
        with pytest.raises(DataFormatError, match=r"no data columns \(only Frame and Time\)"):
            read_motive_csv(write(tmp_path, text, "empty.csv"))


def test_error_per_marker_is_the_mean_marker_error(tmp_path):
    text = MOTIVE_MM.replace("Mean Marker Error", "Error Per Marker")
    take = read_motive_csv(write(tmp_path, text))
    assert take.mean_marker_error["Wrist"][0] == pytest.approx(0.21e-3)


def test_legacy_format_is_named(tmp_path):
    text = 'comment,"OptiTrack Export Data"\nrighthanded\ninfo,version,1.1\ninfo,framecount,2\n'
    with pytest.raises(
        DataFormatError, match=r"row 1: this is the legacy OptiTrack .* format 1\.1"
    ):
        load_motive_csv(write(tmp_path, text))


def test_a_row_cut_off_is_an_error_naming_it_not_an_occlusion(tmp_path):
    cut = MOTIVE_M[: MOTIVE_M.rindex(",1.020000")]  # the last line stops inside B's position
    path = write(tmp_path, cut)
    with pytest.raises(DataFormatError, match=r"row 11: only 14 of the header's 16 cells"):
        load_demo_motive(path, human="B", robot="A")


def test_header_rate_must_match_the_time_column(tmp_path):
    text = MOTIVE_M.replace("Export Frame Rate,100.000000", "Export Frame Rate,120.000000")
    with pytest.raises(DataFormatError, match=r"'Export Frame Rate' 120 Hz does not match"):
        read_motive_csv(write(tmp_path, text))


def test_gap_message_says_max_gap_is_the_time_between_valid_samples(tmp_path):
    path = write(tmp_path, MOTIVE_MM)
    # Frames 2 and 3 are missing: the valid samples around them are 0.03 s apart.
    with pytest.raises(GapTooLongError, match=r"time between its valid samples there is 0\.03 s"):
        load_motive_csv(path, max_gap=0.029)
    assert load_motive_csv(path, max_gap=0.03)["Wrist"].num_frames == 6


def test_markers_with_long_gaps_drop_or_raise(tmp_path):
    demo = syn.handover(duration=0.5, rate_hz=100.0, seed=1)
    holey = syn.occlude(demo.human.position_only(), num_gaps=1, gap_frames=20, seed=1)
    markers = {"ok": demo.robot.position_only(), "holey1": holey, "holey2": holey}
    path = save_motive_csv(tmp_path / "m.csv", {}, frame_rate=100.0, markers=markers)
    with pytest.warns(UserWarning, match=r"left out 2 marker\(s\).*holey1, holey2") as record:
        loaded = load_motive_markers(path, max_gap=0.1)
    assert len(record) == 1 and list(loaded) == ["ok"]
    with pytest.raises(GapTooLongError, match="marker 'holey1'"):
        load_motive_markers(path, max_gap=0.1, on_long_gap="raise")
    # Markers named by the caller raise by default: a dropped one would be a surprise.
    with pytest.raises(GapTooLongError, match="marker 'holey2'"):
        load_motive_markers(path, markers=["ok", "holey2"], max_gap=0.1)
    with pytest.raises(InvalidInputError, match="on_long_gap must be"):
        load_motive_markers(path, on_long_gap="skip")


def test_millimetre_label_on_metre_data_is_refused_with_a_way_out(tmp_path):
    """Wrists at 0.2 mm height: the label says Millimeters, the numbers are metres."""
    path = write(tmp_path, MOTIVE_M.replace("Length Units,Meters", "Length Units,Millimeters"))
    with pytest.raises(DataFormatError, match=r"'Millimeters'.*check_plausible=False"):
        load_demo_motive(path, human="B", robot="A")
    demo = load_demo_motive(path, human="B", robot="A", check_plausible=False)
    assert demo.robot.positions[0, 2] == pytest.approx(0.2e-3)
    fixed = load_demo_motive(path, human="B", robot="A", length_units="Meters")
    assert fixed.robot.positions[0, 2] == pytest.approx(0.2)


def test_huge_quaternion_entries_are_normalised_not_zeroed(tmp_path):
    lines = MOTIVE_M.splitlines()
    cells = lines[7].split(",")
    cells[2:6] = ["0", "0", "1e200", "1e200"]  # 90° about Motive z, scaled by 1e200 * sqrt(2)
    path = write(tmp_path, "\n".join(lines[:7] + [",".join(cells)] + lines[8:]) + "\n")
    a = load_motive_csv(path)["A"]
    expected = RX90 * Rotation.from_euler("z", 90, degrees=True)
    assert (a.rotations()[0] * expected.inv()).magnitude() < 1e-12


# -- properties ---------------------------------------------------------------------------------

ROUND_TRIPS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@st.composite
def pose_trajectories(draw, rate=100.0):
    n = draw(st.integers(2, 12))
    start = draw(st.integers(0, 50))
    p = draw(st.lists(st.tuples(*[st.floats(-3, 3, allow_nan=False)] * 3), min_size=n, max_size=n))
    q = draw(
        st.lists(
            st.tuples(*[st.floats(-1, 1, allow_nan=False)] * 4).filter(
                lambda v: np.linalg.norm(v) > 0.1
            ),
            min_size=n,
            max_size=n,
        )
    )
    return Trajectory((start + np.arange(n)) / rate, np.array(p), np.array(q))


@ROUND_TRIPS
@given(
    bodies=st.dictionaries(st.sampled_from(["A", "B b", "c:1"]), pose_trajectories(), min_size=1),
    units=st.sampled_from(["Meters", "Centimeters", "Millimeters"]),
)
def test_round_trip_property(tmp_path, bodies, units):
    path = save_motive_csv(
        tmp_path / "rt.csv", bodies, frame_rate=100.0, length_units=units, overwrite=True
    )
    back = load_motive_csv(path, max_gap=1.0)
    scale = {"Meters": 1.0, "Centimeters": 1e-2, "Millimeters": 1e-3}[units]
    for name, traj in bodies.items():
        got = back[name].resample_at(traj.times)
        np.testing.assert_allclose(got.positions, traj.positions, atol=1e-9 / scale * 2)
        angle = (got.rotations() * traj.rotations().inv()).magnitude()
        assert np.max(angle) < 1e-7


def _mutations(data: bytes):
    return st.one_of(
        st.binary(max_size=400),
        st.integers(0, len(data)).map(lambda k: data[:k]),
        st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(0, 255)), max_size=8).map(
            lambda edits: _edited(data, edits)
        ),
        st.lists(
            st.tuples(
                st.integers(0, len(data) - 1), st.sampled_from(list(b"0123456789,.-eE\nnN "))
            ),
            min_size=1,
            max_size=6,
        ).map(lambda edits: _edited(data, edits)),
    )


def _edited(data: bytes, edits) -> bytes:
    out = bytearray(data)
    for at, value in edits:
        out[at] = value
    return bytes(out)


@FUZZ
@given(data=st.data())
def test_readers_never_raise_anything_but_our_errors(tmp_path, data):
    text = SKELETON if data.draw(st.booleans()) else MOTIVE_MM
    blob = data.draw(_mutations(text.encode()))
    path = tmp_path / "fuzz.csv"
    path.write_bytes(blob)
    for reader in (
        read_motive_csv,
        load_motive_csv,
        load_motive_markers,
        lambda p: load_demo_motive(p, human="S:Hip", robot="S:RHand"),
        lambda p: load_demo(p, human="Wrist", robot="Unlabeled 1000"),
    ):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                reader(path)
        except DrakeCollabError:
            pass


# -- defects of real recordings -------------------------------------------------------------------


def _two_bodies(t, a, b):
    q = np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
    return {"A": Trajectory(t, a, q), "B": Trajectory(t, b, q)}


def test_speed_spikes_are_named_and_despike_interpolates_across_them(tmp_path):
    t = np.arange(60) / 100.0
    a = np.column_stack([0.3 + 0.2 * t, 0.1 + 0 * t, 1.0 + 0 * t])
    a[30:33, 2] += 0.3  # three frames 30 cm off (a marker swap): 30 m/s out and back
    b = np.column_stack([1.0 - 0.2 * t, 0.2 * np.sin(3 * t), 1.1 + 0 * t])
    path = save_motive_csv(tmp_path / "s.csv", _two_bodies(t, a, b), frame_rate=100.0)
    with pytest.warns(
        PlausibilityWarning,
        match=r"the robot wrist \('A'\) moves faster than 5 m/s.* in frames 30–32 \(t = "
        r"0.3–0.32 s\) up to 30 m/s; pass despike=True",
    ):
        demo = load_demo_motive(path, human="B", robot="A")
    assert demo.robot.positions[31, 2] == pytest.approx(1.3)  # warned, not changed
    with pytest.warns(PlausibilityWarning, match=r"despiked: .*frames 30–32.*interpolated"):
        fixed = load_demo_motive(path, human="B", robot="A", despike=True)
    np.testing.assert_allclose(fixed.robot.positions[:, 2], 1.0, atol=1e-8)
    assert fixed.num_frames == 60 and "frames 30–32" in fixed.metadata["despiked"][0]
    with pytest.warns(PlausibilityWarning, match="despiked"):  # said even when not checking
        via_dispatch = load_demo(path, human="B", robot="A", despike=True, check_plausible=False)
    np.testing.assert_array_equal(via_dispatch.robot.positions, fixed.robot.positions)


def test_a_body_copied_over_another_is_named(tmp_path):
    t = np.arange(60) / 100.0
    b = np.column_stack([1.0 - 0.2 * t, 0.2 * np.sin(3 * t), 1.1 + 0 * t])
    path = save_motive_csv(tmp_path / "c.csv", _two_bodies(t, b + [0.5, 0, 0], b), frame_rate=100.0)
    with pytest.warns(
        PlausibilityWarning,
        match=r"copies: 'B' and 'A' are identical up to a constant offset \(0.5, 0, 0\) m \(the "
        r"human and robot parts among them\); was a file copied over another\?",
    ):
        load_demo_motive(path, human="B", robot="A")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_demo_motive(path, human="B", robot="A", check_plausible=False)
