"""What the readers check on every file: its unit, its end, their flags, a C3D file's labels."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_datasets import kth_folder, write_pose
from test_io_c3d import positions_mm, write_c3d
from test_io_motive import MOTIVE_M

from drake_collab import DataFormatError, InvalidInputError, synthetic
from drake_collab.datasets import kth_handover
from drake_collab.exceptions import PlausibilityWarning
from drake_collab.io import (
    load_c3d,
    load_demo,
    load_demo_motive,
    load_pose_csv,
    read_motive_csv,
    save_demo_npz,
    save_trajectory_csv,
)
from drake_collab.workspace.plausibility import check_recording_scale, check_scale


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def pose_table(path, scale=1.0):
    """A wrist moving 0.5 m at 1 m height, its positions written times ``scale``."""
    t = np.linspace(0.0, 1.0, 21)
    p = np.column_stack([0.5 * t, 0.2 + 0 * t, 1.0 + 0 * t]) * scale
    rows = ["x,y,z"] + [f"{x:.6f},{y:.6f},{z:.6f}" for x, y, z in p]
    return write(path, "\n".join(rows) + "\n")


# ---------------------------------------------------------------- units
def test_a_pose_table_in_millimetres_read_as_metres_is_named_with_the_factor(tmp_path):
    path = pose_table(tmp_path / "wrist.csv", scale=1000.0)
    with pytest.warns(PlausibilityWarning, match=r"wrist\.csv: read as 'm', it spans 10\d\d m"
                                                 r".*a factor 0\.001 would make it 1\.\d+ m.*"
                                                 r"length_units="):  # fmt: skip
        load_pose_csv(path, rate_hz=20.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        traj = load_pose_csv(path, rate_hz=20.0, length_units="mm")
    np.testing.assert_allclose(traj.positions[-1], [0.5, 0.2, 1.0])


def test_a_pose_table_in_metres_read_as_millimetres_is_named_too(tmp_path):
    path = pose_table(tmp_path / "wrist.csv")
    with pytest.warns(PlausibilityWarning, match=r"read as 'mm', it spans only 1\.\d+ mm.*a factor "
                                                 r"1000 would make it"):  # fmt: skip
        load_pose_csv(path, rate_hz=20.0, length_units="mm")


def test_a_kth_folder_with_one_hand_file_in_millimetres_is_refused_naming_it(tmp_path):
    folder = kth_folder(tmp_path)
    hand = folder / "giver_RHand_pose_saved.csv"
    lines = hand.read_text().splitlines()
    rows = [np.array(line.split(","), dtype=float) for line in lines[1:]]
    write_pose(hand, [r[:3] * 1000.0 for r in rows], [r[3:] for r in rows])
    with pytest.raises(DataFormatError, match=r"giver_RHand_pose_saved\.csv: read as 'm', it spans "
                                              r".* m.*a factor 0\.001"):  # fmt: skip
        kth_handover(folder)


def test_a_motive_take_labelled_millimeters_that_holds_metres_is_named(tmp_path):
    path = write(tmp_path / "take.csv", MOTIVE_M.replace("Length Units,Meters", "Length Units,"
                                                         "Millimeters"))  # fmt: skip
    expected = r"read as 'Millimeters', it spans only 1\.\d+ mm.*factor 1000.*length_units="
    with pytest.warns(PlausibilityWarning, match=expected):
        read_motive_csv(path)
    # The demo loader refuses it (check_plausible), without repeating the reader's warning.
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        with pytest.raises(DataFormatError, match="the file says its lengths are in 'Millimeters'"):
            load_demo_motive(path, human="B", robot="A")


def test_a_c3d_file_whose_units_are_wrong_is_named(tmp_path):
    path = write_c3d(tmp_path / "w.c3d", positions_mm(), units="m")  # millimetre numbers, "m"
    with pytest.warns(PlausibilityWarning, match=r"w\.c3d: read as 'm', it spans 99\d\.\d m.*"
                                                 r"factor 0\.001.*POINT:UNITS"):  # fmt: skip
        load_c3d(path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_c3d(write_c3d(tmp_path / "ok.c3d", positions_mm(), units="mm"))


def test_the_recording_check_on_absurd_numbers_gives_a_message_not_a_traceback():
    rng = np.random.default_rng(0)
    p = rng.normal([1.0, 0.0, 1.0], 0.3, (50, 3))
    with pytest.warns(PlausibilityWarning, match=r"spans 1\.\d+e\+200 m"):
        assert len(check_recording_scale(p * 1e200, units="m")) == 1
    assert check_recording_scale(np.full((5, 3), np.nan), units="m") == []
    # check_scale divided by a length that overflowed: ZeroDivisionError before.
    with pytest.raises(InvalidInputError, match=r"1\.\d+e\+200 m, a factor 1e\+200 apart"):
        check_scale(p, p * 1e200, strict=True)
    with pytest.raises(InvalidInputError, match=r"a factor inf apart"):
        check_scale(p, np.zeros((4, 3)), strict=True)


# ---------------------------------------------------------------- the end of a file
def test_a_motive_file_cut_inside_its_last_number_is_refused_naming_the_row(tmp_path):
    cut = MOTIVE_M.rstrip("\n")[: -len("000")]  # "...,1.000000" -> "...,1.000"
    path = write(tmp_path / "take.csv", cut)
    with pytest.raises(DataFormatError, match=r"take\.csv, row 11: the file ends without a line "
                                              r"break inside this row.*'1\.000' has fewer decimals"
                                              r".*\(6\)"):  # fmt: skip
        read_motive_csv(path)
    # The same text with its line break, or whole but without one, reads.
    assert len(read_motive_csv(write(tmp_path / "a.csv", cut + "\n")).times) == 4
    assert len(read_motive_csv(write(tmp_path / "b.csv", MOTIVE_M.rstrip("\n"))).times) == 4


def test_a_pose_table_cut_inside_its_last_number_is_refused(tmp_path):
    text = pose_table(tmp_path / "w.csv").read_text().rstrip("\n")
    path = write(tmp_path / "cut.csv", text[:-4])  # "1.000000" -> "1.00"
    with pytest.raises(DataFormatError, match=r"cut\.csv, row 22: .*last number '1\.00'"):
        load_pose_csv(path, rate_hz=20.0)
    path = write(tmp_path / "cut2.csv", text[:-8])  # the last cell is gone: "...,0.200000,"
    with pytest.raises(DataFormatError, match=r"row 22: .*last cell is empty"):
        load_pose_csv(path, rate_hz=20.0)


def test_our_own_files_without_a_final_line_break_still_read(tmp_path):
    traj = synthetic.handover(seed=0).robot
    path = save_trajectory_csv(tmp_path / "t.csv", traj)
    path.write_text(path.read_text().rstrip("\n"))
    from drake_collab.io import load_trajectory_csv

    np.testing.assert_array_equal(load_trajectory_csv(path).positions, traj.positions)


# ---------------------------------------------------------------- flags and labels
def test_flags_must_be_booleans(tmp_path):
    c3d = write_c3d(tmp_path / "a.c3d")
    with pytest.raises(InvalidInputError, match=r"y_up must be True, False or None, got 'yes'"):
        load_c3d(c3d, y_up="yes")
    motive = write(tmp_path / "take.csv", MOTIVE_M)
    with pytest.raises(InvalidInputError, match=r"y_up must be True or False, got 'no'"):
        read_motive_csv(motive, y_up="no")
    with pytest.raises(InvalidInputError, match=r"check_plausible must be True or False, got 0"):
        load_demo_motive(motive, human="B", robot="A", check_plausible=0)
    with pytest.raises(InvalidInputError, match=r"check_plausible must be True or False"):
        load_demo(motive, human="B", robot="A", check_plausible="False")
    demo = synthetic.handover(seed=0)
    save_demo_npz(tmp_path / "d.npz", demo)
    with pytest.raises(InvalidInputError, match=r"overwrite must be True or False, got 'yes'"):
        save_demo_npz(tmp_path / "d.npz", demo, overwrite="yes")
    assert load_c3d(c3d, y_up=np.bool_(False))  # numpy's booleans are booleans


def test_two_c3d_points_with_one_label_are_refused_naming_both(tmp_path):
    path = write_c3d(tmp_path / "twice.c3d", labels=["RWRI", "RWRI"])
    with pytest.raises(DataFormatError, match=r"two points are labelled 'RWRI' \(points 0 and 1"):
        load_c3d(path)
    with pytest.raises(DataFormatError, match=r"points 0 and 1"):
        load_c3d(path, markers=["RWRI"])
