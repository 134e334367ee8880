"""Held frames and fast turns: found with their frames, held frames interpolated."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from drake_collab import CollaborativeDemo, InvalidInputError, Trajectory
from drake_collab.exceptions import PlausibilityWarning
from drake_collab.motion.defects import MAX_HELD, held_frames
from drake_collab.workspace.plausibility import (
    check_held_frames,
    check_wrist_speeds,
    despiked_demo,
)

RATE = 100.0  # [Hz]


def _track(n: int, seed: int, *, turn: float = 1.0) -> Trajectory:
    """A noisy reach (10 µm noise) turning at ``turn`` [rad/s] about z."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    p = np.c_[0.3 * t, 0.1 * np.sin(t), 1.0 + 0.0 * t] + 1e-5 * rng.standard_normal((n, 3))
    q = Rotation.from_rotvec(np.c_[0 * t, 0 * t, turn * t]).as_quat(scalar_first=True)
    return Trajectory(t, p, q)


def _holding(track: Trajectory, frames: list[int]) -> Trajectory:
    p, q = track.positions.copy(), track.quaternions.copy()
    for k in sorted(frames):
        p[k], q[k] = p[k - 1], q[k - 1]
    return Trajectory(track.times, p, q)


def _demo(human: Trajectory, robot: Trajectory) -> CollaborativeDemo:
    return CollaborativeDemo(human, robot, name="held")


def test_frames_repeated_in_every_track_are_found_and_only_those():
    human, robot = _track(60, 0), _track(60, 1)
    held = [5, 17, 18, 40]
    found = held_frames({"h": _holding(human, held), "r": _holding(robot, held)})
    assert found.tolist() == held
    # Repeated in one track only: tracking noise kept the other moving, nothing was dropped.
    assert held_frames({"h": _holding(human, held), "r": robot}).tolist() == []
    # A run longer than MAX_HELD is a body at rest; runs at the ends have nothing on one side.
    rest = list(range(20, 21 + MAX_HELD))
    assert held_frames({"h": _holding(human, rest), "r": _holding(robot, rest)}).tolist() == []
    ends = [1, 2, 30, 59]
    assert held_frames({"h": _holding(human, ends), "r": _holding(robot, ends)}).tolist() == [30]
    # A track that never moves does not count, and with none moving there are none.
    still = Trajectory(human.times, np.zeros((60, 3)))
    assert held_frames({"h": _holding(human, held), "s": still}).tolist() == held
    assert held_frames({"s": still}).tolist() == []
    with pytest.raises(InvalidInputError, match="tracks of one length, got 50, 60 frames"):
        held_frames({"h": human, "r": _track(50, 2)})


def test_held_frames_are_named_and_despike_interpolates_them():
    human, robot = _track(60, 0), _track(60, 1)
    held = [5, 17, 18, 40]
    demo = _demo(_holding(human, held), _holding(robot, held))
    said = (r"'held': 4 of 60 frames \(6.7 %\) repeat the frame before exactly in every "
            r"track \(frames 5, 17, 18, 40\).*despike=True")  # fmt: skip
    with pytest.warns(PlausibilityWarning, match=said):
        assert len(check_held_frames(demo)) == 1
    with pytest.warns(PlausibilityWarning, match=r"despiked: 4 held frames"):
        fixed = despiked_demo(demo)
    assert held_frames({"h": fixed.human, "r": fixed.robot}).tolist() == []
    # Interpolated from their neighbours: back on the (nearly straight) line, to the noise.
    for part, truth in ((fixed.human, human), (fixed.robot, robot)):
        assert np.max(np.abs(part.positions - truth.positions)) < 1e-4
        angle = (part.rotations() * truth.rotations().inv()).magnitude()
        assert np.max(angle) < 1e-9
        keep = np.setdiff1d(np.arange(60), held)
        assert np.array_equal(part.positions[keep], truth.positions[keep])
    assert fixed.metadata["despiked"][0].startswith("4 held frames")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert check_held_frames(_demo(human, robot)) == []


def test_step_rates_of_a_known_motion():
    track = _track(50, 0, turn=2.0)
    assert track.step_turn_rates() == pytest.approx(np.full(49, 2.0), rel=1e-9)
    still = Trajectory(track.times, track.positions * 0.0, track.quaternions)
    assert still.step_speeds() == pytest.approx(np.zeros(49), abs=1e-12)
    assert track.position_only().step_turn_rates() is None
    single = Trajectory([0.0], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.0, 0.0]])
    assert single.step_turn_rates().shape == (0,)


def test_a_wrist_turning_faster_than_a_person_can_is_named_with_its_frames():
    human, robot = _track(60, 0), _track(60, 1)
    q = robot.quaternions.copy()
    # Frames 30–32 turned 15° away about x (a marker-fit glitch), then back.
    glitch = Rotation.from_rotvec([np.deg2rad(15.0), 0.0, 0.0])
    q[30:33] = (glitch * Rotation.from_quat(q[30:33], scalar_first=True)).as_quat(scalar_first=True)
    demo = _demo(human, Trajectory(robot.times, robot.positions, q))
    with pytest.warns(PlausibilityWarning) as caught:
        problems = check_wrist_speeds(demo)
    assert len(problems) == 1 and len(caught) == 1
    message = str(caught[0].message)
    assert "the robot wrist turns faster than 1146°/s (20 rad/s)" in message
    assert "frames 29–30 (t = 0.29–0.3 s) at 15" in message and "frames 32–33" in message
    assert "CollaborativeDemo.smoothed" in message and "human wrist" not in message
    # A lower limit catches the human's 1 rad/s; a bad limit is refused by name.
    with pytest.warns(PlausibilityWarning, match="the human wrist turns faster than 29°/s"):
        check_wrist_speeds(demo, max_turn=0.5)
    with pytest.raises(InvalidInputError, match=r"max_turn must be positive and finite \[rad/s\]"):
        check_wrist_speeds(demo, max_turn=0.0)
