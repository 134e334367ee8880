"""Motive CSV: a hand-written export, conversions to Z-up metres, errors, round trips."""

import csv

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, DataFormatError, GapTooLongError, InvalidInputError
from drake_collab import synthetic as syn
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


def test_unknown_rigid_body_lists_the_available_ones(tmp_path):
    with pytest.raises(InvalidInputError, match=r"no rigid body named \['Elbow'\].*\['Wrist'\]"):
        load_motive_csv(write(tmp_path, MOTIVE_MM), rigid_bodies=["Elbow"])


def test_euler_export_is_refused(tmp_path):
    text = MOTIVE_MM.replace("Rotation Type,Quaternion", "Rotation Type,XYZ").replace(
        "Frame,Time (Seconds),X,Y,Z,W,", "Frame,Time (Seconds),X,Y,Z,,"
    )
    with pytest.raises(DataFormatError, match="Rotation Type 'XYZ'.*Quaternion"):
        load_motive_csv(write(tmp_path, text))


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
