"""Error messages: plain numbers (no ``np.float64(0.2)``), no tracebacks on absurd numbers."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

import drake_collab
from drake_collab import InvalidInputError, Trajectory, synthetic
from drake_collab.drake.retime import retime, smooth_joint_path
from drake_collab.exceptions import PlausibilityWarning, shown
from drake_collab.io import load_pose_csv
from drake_collab.workspace.plausibility import check_demo

PACKAGE = Path(drake_collab.__file__).parent

# Expressions that hold numpy numbers (array elements, times, rates) wherever they appear.
NUMERIC = re.compile(
    r"^(t|times|t_new|frames|lower|upper|limits|q|q_given|values|p)\[|\.times\[|"
    r"^(rate_hz|rate|max_gap|check_rate|grid_step|z_offset|dt|t0|t1|window_s|frame_rate)$"
)


def test_shown_gives_numbers_as_written_and_everything_else_as_repr():
    assert shown(np.float64(0.2)) == "0.2" and shown(np.int64(3)) == "3"
    assert shown(np.array([1.0, 2.5])) == "[1.0, 2.5]" and shown(np.bool_(True)) == "True"
    assert shown([np.float64(1.0), "a"]) == "[1.0, 'a']" and shown((np.int32(1),)) == "(1,)"
    assert shown("yes") == "'yes'" and shown(None) == "None" and shown(0.1) == "0.1"


def test_no_message_formats_a_numpy_number_with_its_repr():
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FormattedValue) and node.conversion == ord("r"):
                expr = ast.unparse(node.value)
                if NUMERIC.search(expr):
                    offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: {{{expr}!r}}")
    assert offenders == [], "use shown(...) for numbers in messages:\n" + "\n".join(offenders)


def test_messages_about_numpy_times_and_rates_show_plain_numbers(tmp_path, iiwa):
    t = np.array([0.0, 0.2, 0.2])
    with pytest.raises(InvalidInputError, match=r"row 2 \(t=0\.2 s\)") as err:
        Trajectory(t, np.zeros((3, 3)))
    assert "np." not in str(err.value)
    path = tmp_path / "p.csv"
    path.write_text("t,x,y,z\n0.0,0,0,1\n0.2,0,0,1\n0.2,0,0,1\n")
    with pytest.raises(InvalidInputError, match=r"0\.2 s does not come after 0\.2 s") as err:
        load_pose_csv(path, time_column="t")
    assert "np." not in str(err.value)
    times = np.linspace(0.0, 1.0, 5)
    q = np.tile(iiwa.rest_posture, (5, 1))
    p = np.array([iiwa.end_effector_pose(row).translation() for row in q])
    path_q = smooth_joint_path(times, q, robot=iiwa, targets_p=p)
    with pytest.raises(InvalidInputError, match=r"check_rate must be >= 500 Hz, got 0\.2$"):
        retime(path_q, demo_times=times, velocity_limits=iiwa.velocity_limits,
               acceleration_limits=np.full(7, 5.0), check_rate=np.float64(0.2))  # fmt: skip


def test_a_demonstration_whose_times_are_not_seconds_is_named():
    demo = synthetic.handover(seed=0).resample(10.0)
    slow = demo.__class__(
        Trajectory(demo.human.times * 1e200, demo.human.positions),
        Trajectory(demo.robot.times * 1e200, demo.robot.positions),
    )
    with pytest.warns(PlausibilityWarning, match=r"frames are 1e\+199 s apart \(median\)"):
        check_demo(slow)
    assert check_demo(demo) == []


def test_retiming_times_a_googol_apart_is_refused_not_an_overflow(iiwa):
    times = np.linspace(0.0, 1.0, 5) * 1e200
    q = np.tile(iiwa.rest_posture, (5, 1))
    p = np.array([iiwa.end_effector_pose(row).translation() for row in q])
    with pytest.raises(InvalidInputError, match=r"times span 1e\+200 s, more than 1e\+06 s"):
        smooth_joint_path(times, q, robot=iiwa, targets_p=p)
