"""Real files from other labs' systems (../shared/realdata): what each loads to, with the defaults.

The numbers checked here (bodies, frames, rates, heights, motions) are the ones the
folder's README gives for each file; they are read from the files, never copied.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, DataFormatError
from drake_collab.exceptions import GapTooLongError
from drake_collab.io import (
    load_c3d,
    load_demo,
    load_demo_motive,
    load_motive_csv,
    load_motive_markers,
    load_points,
    read_motive_csv,
)

HMV = "motive-1.21_hmv-s16_sample_optitrack_take.csv"
RBM = "motive-1.22_rigid-body-motion_optitrack.csv"
ERNESTO = "motive-1.23_parse_optitrack_csv_test.csv"
CHISEL = "motive-1.23_diffusion_policy_cam_cap_079.csv"
MARKERS_ONLY = "motive-1.23_file-converter_test_markers_enabled.csv"
GAGA = "motive-1.25_gaga_example_skeleton.csv"
LEGACY = "optitrack-1.1_olin_mocap_v1.1.csv"
VICON = "c3d_ezc3d_Vicon.c3d"
QUALISYS = "c3d_ezc3d_Qualisys.c3d"


def on_grid(times: np.ndarray, rate: float, tol: float = 1e-5) -> bool:
    """Every time is t0 + k / rate for consecutive k (to ``tol`` s: files round the times)."""
    k = np.arange(len(times))
    return bool(np.max(np.abs(times - times[0] - k / rate)) < tol)


def test_every_file_is_covered(realdata):
    covered = {HMV, RBM, ERNESTO, CHISEL, MARKERS_ONLY, GAGA, LEGACY, VICON, QUALISYS}
    files = {p.name for p in realdata.iterdir() if p.is_file() and p.name != "README.md"}
    assert files == covered


# -- Motive 1.21: empty label cells, Frame,Time, Error Per Marker ------------------------------


def test_motive_1_21_with_empty_label_cells(realdata):
    take = read_motive_csv(realdata / HMV)
    assert len(take.times) == 250 and take.frame_rate == 120.0
    assert list(take.rigid_bodies) == ["Rigid Body 1"]
    assert sorted(take.rigid_body_markers) == ["Rigid Body 1_1", "Rigid Body 1_2", "Rigid Body 1_3"]
    assert sorted(take.marker_quality) == sorted(take.rigid_body_markers)
    assert len(take.markers) == 9  # 3 labeled, 6 unlabeled (3 of them never seen)
    # "Error Per Marker" is read as the mean marker error [m]: a few micrometres.
    error = take.mean_marker_error["Rigid Body 1"]
    assert error.shape == (250,) and 0 < np.median(error) < 1e-4
    body = load_motive_csv(realdata / HMV)["Rigid Body 1"]
    assert body.num_frames == 250 and on_grid(body.times, 120.0, tol=1e-6)
    # Static on the floor: about 2 cm high in our Z-up world, and it does not move.
    assert np.median(body.positions[:, 2]) == pytest.approx(0.019, abs=0.003)
    assert np.ptp(body.positions, axis=0).max() < 0.002


# -- Motive 1.22: no Length Units, Euler rotations ---------------------------------------------


def test_motive_1_22_without_length_units_keeps_its_clear_error(realdata):
    with pytest.raises(DataFormatError, match="no 'Length Units'; pass length_units="):
        read_motive_csv(realdata / RBM)


def test_motive_1_22_euler_bodies_are_skipped_by_name_and_markers_load(realdata):
    path = realdata / RBM
    with pytest.warns(UserWarning, match=r"'RigidBody 01'.*Euler.*'RigidBody 02'"):
        take = read_motive_csv(path, length_units="Centimeters")
    assert take.frame_rate == 60.0 and len(take.times) == 227  # exported at 60 of 240 Hz
    assert set(take.skipped) == {"RigidBody 01", "RigidBody 02"} and not take.rigid_bodies
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # loading markers says nothing about the bodies
        markers = load_motive_markers(path, length_units="Centimeters")
    assert len(markers) == 11
    with pytest.warns(UserWarning), pytest.raises(DataFormatError, match="skipped.*RigidBody 01"):
        load_motive_csv(path, length_units="Centimeters")


def test_motive_1_22_euler_order_read_as_intrinsic_keeps_markers_fixed(realdata):
    """Known answer for the Euler convention: a body's markers do not move in the body."""
    path = realdata / RBM
    bodies = load_motive_csv(path, length_units="Centimeters", rotation_type="XYZ")
    markers = load_motive_markers(path, length_units="Centimeters")
    body = bodies["RigidBody 01"]
    assert body.num_frames == 227
    # A head-height tracker (1.56 m) whose 4 markers sit 3–8 cm from its centre.
    assert np.median(body.positions[:, 2]) == pytest.approx(1.557, abs=0.01)

    def marker_spread(body):
        spreads = []
        for k in range(1, 5):
            marker = markers[f"RigidBody 01:Marker{k}"]
            local = body.rotations().inv().apply(marker.positions - body.positions)
            assert 0.03 < np.linalg.norm(local.mean(axis=0)) < 0.09
            spreads.append(np.max(np.linalg.norm(local - local.mean(axis=0), axis=1)))
        return max(spreads)

    assert marker_spread(body) < 1e-4  # 0.1 mm over a 1° wobble
    # Another order (or the extrinsic reading, which is the reversed order) moves them.
    other = load_motive_csv(path, length_units="Centimeters", rotation_type="ZYX")
    assert marker_spread(other["RigidBody 01"]) > 5 * marker_spread(body)


# -- Motive 1.23 ---------------------------------------------------------------------------------


def test_motive_1_23_robot_near_the_floor_with_one_occluded_frame(realdata):
    path = realdata / ERNESTO
    take = read_motive_csv(path)
    assert len(take.times) == 499 and take.frame_rate == 120.0
    assert list(take.rigid_bodies) == ["ernesto_body"]
    assert len(take.rigid_body_markers) == 4 and len(take.markers) == 4
    assert "ernesto_body" in take.mean_marker_error
    assert np.isnan(take.rigid_bodies["ernesto_body"]).any(axis=1).sum() == 1
    body = load_motive_csv(path)["ernesto_body"]
    assert body.num_frames == 499 and on_grid(body.times, 120.0, tol=1e-6)  # the frame is filled
    assert np.median(body.positions[:, 2]) == pytest.approx(0.05, abs=0.01)


def test_motive_1_23_chisel_task_with_dropped_frames(realdata):
    path = realdata / CHISEL
    take = read_motive_csv(path)
    assert len(take.times) == 1366 and take.frame_rate == 240.0
    assert sorted(take.rigid_bodies) == ["RigidBody", "chisel_july10", "gripper_july10"]
    assert len(take.markers) == 33
    for raw in take.rigid_bodies.values():
        assert np.isnan(raw).any(axis=1).sum() == 11  # dropped frames, at most 3 in a row
    bodies = load_motive_csv(path)
    for body in bodies.values():
        assert body.num_frames == 1366 and on_grid(body.times, 240.0, tol=1e-6)
    for name, travel, turn in (("chisel_july10", 0.52, 26.0), ("gripper_july10", 0.17, 74.0)):
        body = bodies[name]
        assert np.ptp(body.positions, axis=0).max() == pytest.approx(travel, abs=0.01)
        R = body.rotations()
        assert np.degrees((R * R[0].inv()).magnitude()).max() == pytest.approx(turn, abs=1.0)
    with pytest.warns(UserWarning, match=r"left out 1 marker.*gripper_july10:Marker1"):
        markers = load_motive_markers(path)
    assert len(markers) == 32
    with pytest.raises(GapTooLongError, match="time between its valid samples there is 0.1"):
        load_motive_markers(path, on_long_gap="raise")


def test_motive_1_23_markers_only(realdata):
    path = realdata / MARKERS_ONLY
    with pytest.raises(DataFormatError, match=r"only 18 markers.*load_motive_markers"):
        load_motive_csv(path)
    markers = load_motive_markers(path)
    assert len(markers) == 18
    take = read_motive_csv(path)
    assert take.frame_rate == 360.0 and len(take.times) == 1353
    # The times are rounded to 1 ms; over the take they advance at 360 Hz.
    assert take.times[-1] == pytest.approx(1352 / 360.0, abs=1e-3)
    # Millimetres became metres: a marker 2.66 m from the origin, not 2660 m.
    assert np.max(np.abs(markers["Unlabeled 1036"].positions)) < 4.0


# -- Motive 1.25: a skeleton -------------------------------------------------------------------


def test_motive_1_25_skeleton_bones_are_bodies(realdata):
    path = realdata / GAGA
    take = read_motive_csv(path)
    assert len(take.times) == 32 and take.frame_rate == 120.0  # an excerpt of 17263 frames
    assert len(take.bones) == 51 and not take.rigid_bodies
    assert len(take.bone_markers) == 54 and len(take.markers) == 82
    bones = load_motive_csv(path)
    assert len(bones) == 51 and {"763:763", "763:RHand", "763:LHand"} <= set(bones)
    heights = {name: float(np.median(bones[f"763:{name}"].positions[:, 2])) for name in
               ("763", "Head", "RHand", "LFoot")}  # fmt: skip
    assert 0.7 < heights["763"] < 1.0 < heights["Head"] < 1.9  # hips below the head
    assert heights["LFoot"] < 0.2 and 0.5 < heights["RHand"] < 1.6
    demo = load_demo_motive(path, human="763:LHand", robot="763:RHand")
    assert isinstance(demo, CollaborativeDemo) and demo.num_frames == 32
    assert demo.robot.has_orientation
    via_dispatch = load_demo(path, human="763:LHand", robot="763:RHand")
    np.testing.assert_array_equal(via_dispatch.robot.positions, demo.robot.positions)
    hand_points = load_points(path, body="763:RHand")
    np.testing.assert_array_equal(hand_points, bones["763:RHand"].positions)


def test_legacy_optitrack_1_1_is_named(realdata):
    for reader in (read_motive_csv, load_motive_csv, load_motive_markers):
        with pytest.raises(DataFormatError, match=r"legacy OptiTrack CSV export format 1\.1"):
            reader(realdata / LEGACY)
    with pytest.raises(DataFormatError, match="legacy OptiTrack"):
        load_demo(realdata / LEGACY)


# -- C3D ---------------------------------------------------------------------------------------


def test_vicon_c3d_drops_the_long_occlusions_with_one_warning(realdata):
    path = realdata / VICON
    with pytest.warns(UserWarning, match=r"left out 6 marker\(s\).*Daphnee:STERr") as record:
        markers = load_c3d(path)
    assert len([w for w in record if "left out" in str(w.message)]) == 1
    assert len(markers) == 45
    wrist = markers["Daphnee:WRIST"]
    assert wrist.num_frames == 580 and on_grid(wrist.times, 100.0, tol=1e-9)
    # X_SCREEN +X, Y_SCREEN +Z: already Z-up; a seated subject's wrist, a box on a table.
    assert np.median(wrist.positions[:, 2]) == pytest.approx(0.69, abs=0.03)
    assert np.median(markers["boite:avant_gauche"].positions[:, 2]) == pytest.approx(0.95, abs=0.02)
    with pytest.raises(GapTooLongError, match="Daphnee:STERr"):
        load_c3d(path, on_long_gap="raise")
    demo = load_demo(path, human="boite:avant_gauche", robot="Daphnee:WRIST")
    assert demo.num_frames == 580 and not demo.robot.has_orientation


def test_qualisys_c3d_is_z_up_whatever_the_sign_of_y_screen(realdata):
    markers = load_c3d(realdata / QUALISYS)
    assert len(markers) == 55
    assert all(m.num_frames == 340 for m in markers.values())
    head = np.median(markers["L_HDF"].positions[:, 2])
    foot = np.median(markers["L_FM1"].positions[:, 2])
    assert foot == pytest.approx(0.026, abs=0.01) and head == pytest.approx(1.46, abs=0.02)
    assert on_grid(markers["R_HM2"].times, 200.0, tol=1e-9)


@pytest.mark.parametrize("name", [VICON, QUALISYS])
def test_c3d_points_match_ezc3d(realdata, name):
    ezc3d = pytest.importorskip("ezc3d", reason="ezc3d (the reference reader) is not installed")
    c3d = ezc3d.c3d(str(realdata / name))
    points = np.asarray(c3d["data"]["points"])[:3] / 1000.0  # mm → m
    invalid = np.asarray(c3d["data"]["meta_points"]["residuals"])[0] < 0
    labels = c3d["parameters"]["POINT"]["LABELS"]["value"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ours = load_c3d(realdata / name, max_gap=10.0)
    for k, label in enumerate(labels):
        valid = ~invalid[k]
        track = ours[label]
        at = np.searchsorted(
            track.times, np.flatnonzero(valid) / c3d["header"]["points"]["frame_rate"]
        )
        np.testing.assert_allclose(track.positions[at], points[:, k, valid].T, atol=1e-12)


def test_every_real_file_loads_with_the_defaults_or_names_its_problem(realdata):
    """The acceptance list: each file loads as what it is, or raises DataFormatError."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert load_motive_csv(realdata / HMV)
        assert load_motive_csv(realdata / ERNESTO)
        assert load_motive_csv(realdata / CHISEL)
        assert load_motive_markers(realdata / MARKERS_ONLY)
        assert load_motive_csv(realdata / GAGA)
        assert load_c3d(realdata / VICON) and load_c3d(realdata / QUALISYS)
    for name, problem in ((RBM, "Length Units"), (LEGACY, "legacy")):
        with pytest.raises(DataFormatError, match=problem):
            read_motive_csv(realdata / name)


def test_kth_sample_holds_two_upper_bodies_and_a_baton(realdata):
    from drake_collab.datasets import KTH_SEGMENTS, kth_handover

    demo = kth_handover(realdata / "kth_handover_sample")
    assert demo.num_frames == 801 and on_grid(demo.times, 120.0, tol=1e-12)
    assert len(demo.bodies) == 27
    for person, side in (("giver", -1.0), ("taker", 1.0)):
        hip = demo.bodies[f"{person}/hip"]
        assert np.all((hip.positions[:, 2] > 0.85) & (hip.positions[:, 2] < 0.92))
        assert 0.4 < side * np.median(hip.positions[:, 0]) < 0.8  # facing each other along x
        hand = demo.bodies[f"{person}/RHand"]
        assert 0.1 < side * np.median(hand.positions[:, 0]) < 0.6
        # Read as (x, y, z, w), the hips (nearly) only turn about the vertical; read as
        # (w, x, y, z), they would lie on their side.
        up = Rotation.from_quat(hip.quaternions, scalar_first=True).apply([0, 0, 1])
        assert np.degrees(np.arccos(np.min(up[:, 2]))) < 12.0
        file_order = hip.quaternions[:, [1, 2, 3, 0]]  # q0..q3 as written
        wrong = Rotation.from_quat(file_order, scalar_first=True).apply([0, 0, 1])
        assert np.degrees(np.arccos(np.max(wrong[:, 2]))) > 60.0
        for segment in KTH_SEGMENTS:
            assert demo.bodies[f"{person}/{segment}"].num_frames == 801
    # The right hands move fastest at about 2.5 m/s (frame to frame).
    steps = np.linalg.norm(np.diff(demo.robot.positions, axis=0), axis=1) * 120.0
    assert steps.max() == pytest.approx(2.5, abs=0.1)


def test_no_real_take_warns_of_defects_it_does_not_have(realdata):
    """Speeds, turns, held frames, copies and heights: every real demo loads without a
    PlausibilityWarning but for the two defects the KTH sample has (next test)."""
    from drake_collab.datasets import kth_handover
    from drake_collab.exceptions import PlausibilityWarning
    from drake_collab.workspace.plausibility import estimated_statures

    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        for name, human, robot in (
            (CHISEL, "chisel_july10", "gripper_july10"),
            (GAGA, "763:LHand", "763:RHand"),
            (VICON, "boite:avant_gauche", "Daphnee:WRIST"),
            (QUALISYS, "L_HM2", "R_HM2"),
        ):
            assert load_demo(realdata / name, human=human, robot=robot).num_frames > 30
    for role in ("giver", "taker"):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", PlausibilityWarning)
            demo = kth_handover(realdata / "kth_handover_sample", robot=role)
        said = " ".join(str(w.message) for w in caught)
        assert len(caught) == 2, said
        assert "turns faster than" in said and "repeat the frame before exactly" in said
    # The heights the arms give: 1.61 m and 1.65 m for the KTH pair, 1.65 m for the skeleton.
    heights = {p: h for p, (h, _) in estimated_statures(demo.bodies).items()}
    assert heights == pytest.approx({"giver": 1.61, "taker": 1.65}, abs=0.01)
    take = read_motive_csv(realdata / GAGA)
    bones = estimated_statures({name: bone[:, :3] for name, bone in take.bones.items()})
    assert bones["763"][0] == pytest.approx(1.65, abs=0.01)


def test_the_kth_sample_holds_dropped_frames_and_turns_the_wrist_in_a_glitch(realdata):
    """Its two defects, named with their frames: 76 frames repeat the frame before in all
    27 tracks at once, and the giver's wrist turns 9–18° away and back over frames
    303–305 (2050°/s). ``despike=True`` interpolates the held frames (the steps after
    them were twice as fast); the glitch is left to smoothing, which removes it."""
    from drake_collab.datasets import kth_handover
    from drake_collab.exceptions import PlausibilityWarning
    from drake_collab.motion.defects import demo_tracks, held_frames

    folder = realdata / "kth_handover_sample"
    with pytest.warns(PlausibilityWarning) as caught:
        raw = kth_handover(folder)
    said = " ".join(str(w.message) for w in caught)
    assert re.search(
        r"the robot wrist \('giver/RHand'\) turns faster than 1146°/s \(20 rad/s\)"
        r".* in frames 305–306 \(t = 2.542–2.55 s\) at 2050°/s",
        said,
    ), said
    assert "76 of 801 frames (9.5 %) repeat the frame before exactly in every track " in said
    held = held_frames(demo_tracks(raw)[0])
    assert len(held) == 76 and held[0] == 8
    for k in held:  # each repeats the frame before in every track
        assert np.array_equal(raw.robot.positions[k], raw.robot.positions[k - 1])
        baton = raw.bodies["baton"].positions
        assert np.array_equal(baton[k], baton[k - 1])
    with pytest.warns(PlausibilityWarning, match=r"despiked: 76 held frames .*: interpolated"):
        repaired = kth_handover(folder, despike=True)
    assert repaired.num_frames == 801
    assert len(held_frames(demo_tracks(repaired)[0])) == 0
    good = np.setdiff1d(np.arange(801), held)
    assert np.array_equal(repaired.robot.positions[good], raw.robot.positions[good])
    assert np.array_equal(repaired.bodies["taker/head"].positions[good],
                          raw.bodies["taker/head"].positions[good])  # fmt: skip
    # The steps after the held frames carried two frames' motion: the fastest was 2.48 m/s.
    assert raw.robot.step_speeds().max() == pytest.approx(2.48, abs=0.01)
    assert repaired.robot.step_speeds().max() < 0.7 * raw.robot.step_speeds().max()
    # The glitch is one fast turn, which smoothing over 0.1 s takes out.
    assert np.rad2deg(repaired.robot.step_turn_rates().max()) == pytest.approx(2050, abs=1)
    assert np.rad2deg(raw.smoothed(0.1).robot.step_turn_rates().max()) < 600.0
