"""The KTH handover loader, the demo's extra bodies and its active segment."""

from __future__ import annotations

import pickle
import shutil
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, DataFormatError, InvalidInputError, Trajectory
from drake_collab.datasets import KTH_RATE_HZ, KTH_SEGMENTS, kth_handover
from drake_collab.exceptions import PlausibilityWarning
from drake_collab.io import load_demo, load_demo_npz, save_demo_npz
from drake_collab.workspace.plausibility import check_statures, estimated_statures

N = 60  # frames of the synthetic folder (0.5 s at 120 Hz)


def write_pose(path, positions, quaternions_xyzw):
    lines = ["x,y,z,q0,q1,q2,q3"]
    lines += [
        ",".join(f"{v:.12g}" for v in (*p, *q))
        for p, q in zip(positions, quaternions_xyzw, strict=True)
    ]
    path.write_text("\n".join(lines) + "\n")


# Where each segment of a 1.7 m person sits (x forward, y left, z up) [m]: arms hanging.
SEGMENT_AT = {
    "hip": (0, 0, 0.9), "ab": (0, 0, 1.05), "chest": (0, 0, 1.25), "neck": (0, 0, 1.45),
    "head": (0, 0, 1.55), "LShoulder": (0, 0.05, 1.42), "LUArm": (0, 0.18, 1.4),
    "LFArm": (0, 0.18, 1.12), "LHand": (0, 0.18, 0.88), "RShoulder": (0, -0.05, 1.42),
    "RUArm": (0, -0.18, 1.4), "RFArm": (0, -0.18, 1.12), "RHand": (0, -0.18, 0.88),
}  # fmt: skip


def kth_folder(tmp_path, frames=N):
    """A folder in the dataset's layout: two people's segments, each wobbling its own way."""
    folder = tmp_path / "handover_007"
    folder.mkdir(parents=True)
    t = np.arange(frames) / KTH_RATE_HZ
    yaw = Rotation.from_euler("z", 0.5 * t[:, None])
    for i, stem in enumerate(
        [f"{person}_{segment}" for person in ("giver", "taker") for segment in KTH_SEGMENTS]
        + ["baton"]
    ):
        side = -0.5 if stem.startswith("giver") else 0.5
        at = np.array(SEGMENT_AT.get(stem.partition("_")[2], (0, 0, 1.0)), dtype=float)
        wobble = 0.01 * np.sin(2 * np.pi * (1 + 0.2 * i) * t)  # no two bodies move alike
        p = at + np.column_stack([side + 0.1 * t, wobble, 0 * t])
        write_pose(folder / f"{stem}_pose_saved.csv", p, yaw.as_quat())  # scipy: (x, y, z, w)
    (folder / "Wrench_giver_saved.csv").write_text("Fx,Fy,Fz,Tx,Ty,Tz\n0,0,0,0,0,0\n")
    return folder


# -- the loader ---------------------------------------------------------------------------------


def test_layout_roles_and_bodies(tmp_path):
    folder = kth_folder(tmp_path)
    demo = kth_handover(folder)
    assert demo.num_frames == N
    np.testing.assert_allclose(demo.times, np.arange(N) / 120.0, atol=1e-15)
    assert sorted(demo.bodies) == sorted(
        [f"{p}/{s}" for p in ("giver", "taker") for s in KTH_SEGMENTS] + ["baton"]
    )
    np.testing.assert_array_equal(demo.robot.positions, demo.bodies["giver/RHand"].positions)
    np.testing.assert_array_equal(demo.human.positions, demo.bodies["taker/RHand"].positions)
    assert demo.metadata["robot_role"] == "giver" and demo.metadata["human_role"] == "taker"
    # q0..q3 are (x, y, z, w): a turn of 0.5 rad/s about z comes out as (w, x, y, z).
    expected = Rotation.from_euler("z", 0.5 * demo.times[:, None]).as_quat(scalar_first=True)
    np.testing.assert_allclose(demo.bodies["baton"].quaternions, expected, atol=1e-12)
    taker = kth_handover(folder, robot="taker")
    np.testing.assert_array_equal(taker.robot.positions, demo.human.positions)
    assert taker.metadata["robot_role"] == "taker"


def test_missing_file_and_unequal_lengths_are_named(tmp_path):
    folder = kth_folder(tmp_path)
    (folder / "taker_neck_pose_saved.csv").unlink()
    with pytest.raises(DataFormatError, match="missing taker_neck_pose_saved.csv"):
        kth_handover(folder)
    folder = kth_folder(tmp_path / "b")
    path = folder / "baton_pose_saved.csv"
    path.write_text("\n".join(path.read_text().splitlines()[:-3]) + "\n")
    with pytest.raises(DataFormatError, match="different numbers of frames"):
        kth_handover(folder)
    with pytest.raises(InvalidInputError, match="'giver' or 'taker'"):
        kth_handover(folder, robot="both")
    with pytest.raises(FileNotFoundError):
        kth_handover(tmp_path / "nowhere")


def test_bodies_survive_npz_and_every_operation(tmp_path):
    demo = kth_handover(kth_folder(tmp_path))
    back = load_demo_npz(save_demo_npz(tmp_path / "kth.npz", demo))
    assert list(back.bodies) == list(demo.bodies)
    for name, traj in demo.bodies.items():
        np.testing.assert_array_equal(back.bodies[name].positions, traj.positions)
        np.testing.assert_array_equal(back.bodies[name].quaternions, traj.quaternions)
    assert dict(back.metadata) == dict(demo.metadata)
    assert load_demo(tmp_path / "kth.npz", name="renamed").bodies.keys() == demo.bodies.keys()

    placed = demo.transformed([1.0, -2.0, np.pi / 2], z_offset=0.1)
    p, q = demo.bodies["baton"].positions, placed.bodies["baton"].positions
    np.testing.assert_allclose(q, np.column_stack([1.0 - p[:, 1], -2.0 + p[:, 0], p[:, 2] + 0.1]))
    trimmed = demo.trim(0.1, 0.3)
    assert all(b.num_frames == trimmed.num_frames for b in trimmed.bodies.values())
    coarse = demo.resample(30.0)
    np.testing.assert_allclose(coarse.bodies["taker/head"].times, coarse.times)
    at = demo.resample_at([0.05, 0.2])
    assert at.bodies["giver/hip"].num_frames == 2
    assert demo.smoothed(0.1).bodies.keys() == demo.bodies.keys()
    swapped = demo.swapped()
    assert (
        swapped.metadata["robot_role"] == "taker"
        and swapped.metadata["human_body"] == "giver/RHand"
    )
    assert swapped.bodies is not None and swapped.bodies.keys() == demo.bodies.keys()
    copy = pickle.loads(pickle.dumps(demo))
    np.testing.assert_array_equal(copy.bodies["baton"].positions, demo.bodies["baton"].positions)


def test_bodies_must_share_the_time_base():
    t = np.arange(5) / 10.0
    part = Trajectory(t, np.zeros((5, 3)) + [0, 0, 1])
    other = Trajectory(t, np.ones((5, 3)))
    demo = CollaborativeDemo(part, other)
    assert dict(demo.bodies) == {}  # the default: no bodies
    with pytest.raises(InvalidInputError, match=r"bodies\['late'\].*not on the demo's time base"):
        CollaborativeDemo(part, other, bodies={"late": part.shifted(0.01)})
    with pytest.raises(InvalidInputError, match="must be a Trajectory"):
        CollaborativeDemo(part, other, bodies={"x": np.zeros((5, 3))})
    # aligned() resamples the bodies onto its grid.
    fine = Trajectory(np.arange(9) / 20.0, np.ones((9, 3)))
    aligned = CollaborativeDemo.aligned(part, other, rate_hz=20.0, bodies={"fine": fine})
    np.testing.assert_allclose(aligned.bodies["fine"].times, aligned.times)


# -- the active segment -------------------------------------------------------------------------


def reach_demo(noise: float = 0.0005):
    """Two hands at rest for 2 s, a 1 s reach of the robot hand (peak 0.94 m/s), 2 s at rest."""
    rng = np.random.default_rng(3)
    t = np.arange(0, 5.0 + 1e-9, 1 / 120.0)
    s = np.clip((t - 2.0) / 1.0, 0.0, 1.0)
    x = 0.6 * (10 * s**3 - 15 * s**4 + 6 * s**5)  # minimum jerk, peak 1.875 * 0.6 m/s
    robot = np.column_stack([x, 0 * t, 1.0 + 0 * t]) + rng.normal(0, noise, (len(t), 3))
    human = np.column_stack([1.0 + 0 * t, 0 * t, 1.0 + 0 * t]) + rng.normal(0, noise, (len(t), 3))
    return CollaborativeDemo(Trajectory(t, human), Trajectory(t, robot))


def test_active_segment_trims_the_standing_still():
    demo = reach_demo()
    active = demo.active_segment(speed_threshold=0.5, margin=0.25)
    # The minimum-jerk speed exceeds 0.5 m/s for s in [0.226, 0.774] of the reach.
    assert active.times[0] == pytest.approx(2.226 - 0.25, abs=0.02)
    assert active.times[-1] == pytest.approx(2.774 + 0.25, abs=0.02)
    # Frame-to-frame jitter (0.5 mm, about 0.1 m/s as finite differences) is not motion.
    still = reach_demo(noise=0.0005).trim(0.0, 1.9)
    with pytest.raises(InvalidInputError, match="neither hand moves faster"):
        still.active_segment(speed_threshold=0.2)
    with pytest.raises(InvalidInputError, match="margin"):
        demo.active_segment(margin=-1.0)
    # A margin longer than the rest keeps the whole take.
    whole = demo.active_segment(margin=10.0)
    assert whole.num_frames == demo.num_frames


def test_active_segment_of_the_kth_sample(realdata):
    demo = kth_handover(realdata / "kth_handover_sample")
    active = demo.active_segment()
    t0, t1 = active.times[0], active.times[-1]
    assert 1.7 < t0 < 2.2 and 4.5 < t1 < 5.0  # about 2 s at rest before and after
    assert 2.0 < active.duration < 3.2
    # The hands come closest (the exchange, ≈ 3.5 s) inside the active part.
    gap = np.linalg.norm(demo.human.positions - demo.robot.positions, axis=1)
    assert t0 < demo.times[np.argmin(gap)] < t1
    assert all(b.num_frames == active.num_frames for b in active.bodies.values())
    assert active.metadata["robot_role"] == "giver"


# -- defects of real recordings ------------------------------------------------------------------


def test_right_hand_files_copied_from_the_left_ones_are_named(tmp_path):
    """An early version of the KTH sample: every *_RHand file a byte copy of *_LHand."""
    folder = kth_folder(tmp_path)
    for person in ("giver", "taker"):
        shutil.copy(
            folder / f"{person}_LHand_pose_saved.csv", folder / f"{person}_RHand_pose_saved.csv"
        )
    with pytest.warns(
        PlausibilityWarning,
        match=r"copies: 'giver/LHand' and 'giver/RHand' are identical; 'taker/LHand' and "
        r"'taker/RHand' are identical \(the human and robot parts among them\)",
    ):
        demo = kth_handover(folder)
    hint = r"; the hand tracks are copies \('giver/LHand' and 'giver/RHand' are identical; "
    with pytest.raises(InvalidInputError, match=r"neither hand moves faster .*" + hint):
        demo.active_segment()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kth_handover(folder, check_plausible=False)


def test_active_segment_says_why_the_hands_do_not_move():
    # Hands that hardly move: the threshold.
    still = reach_demo().trim(0.0, 1.9)
    with pytest.raises(InvalidInputError, match="fastest: .* lower the threshold$"):
        still.active_segment()
    # Metres read as millimetres: a reach of 0.6 mm.
    tiny = reach_demo(noise=0.0)
    tiny = CollaborativeDemo(
        Trajectory(tiny.times, tiny.human.positions * 1e-3),
        Trajectory(tiny.times, tiny.robot.positions * 1e-3),
    )
    with pytest.raises(InvalidInputError, match=r"the hands span only 0.001 m: check the units"):
        tiny.active_segment()
    # Frozen tracks.
    t = np.arange(10) / 10.0
    frozen = CollaborativeDemo(Trajectory(t, np.ones((10, 3))), Trajectory(t, np.zeros((10, 3))))
    with pytest.raises(InvalidInputError, match="the hand tracks never change"):
        frozen.active_segment()


def test_statures_from_the_arms(realdata):
    demo = kth_handover(realdata / "kth_handover_sample")
    heights = estimated_statures(demo.bodies)
    assert sorted(heights) == ["giver", "taker"]
    for height, how in heights.values():
        assert 1.55 < height < 1.7 and "upper arm + forearm" in how
    # A skeleton at 0.7 of that size is named, with the factor that would fix it.
    small = {name: traj.positions * 0.7 for name, traj in demo.bodies.items()}
    with pytest.warns(PlausibilityWarning, match=r"skeleton 'giver' is 1.1\d m tall \(estimated "
                      r"from its arms.*scaled by 1.4\d it would be 1.7 m"):  # fmt: skip
        check_statures(estimated_statures(small))
