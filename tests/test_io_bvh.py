"""The BVH reader and writer: joint world poses against an independent FK, units, errors, fuzz."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from drake_collab.drake.clearance import partner_bodies, partner_geometry
from drake_collab.exceptions import (
    DataFormatError,
    DrakeCollabError,
    InvalidInputError,
    PlausibilityWarning,
)
from drake_collab.io import (
    BvhJoint,
    load_bvh,
    load_demo,
    load_demo_bvh,
    load_points,
    read_bvh,
    save_bvh,
)

RATE = 120.0
ROOT6 = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
ZXY = ("Zrotation", "Xrotation", "Yrotation")
YXZ = ("Yrotation", "Xrotation", "Zrotation")


def skeleton(prefix: str = "", scale: float = 1.0, names: dict[str, str] | None = None):
    """A 1.70 m person in centimetres, Y-up, T-pose; mixed channel orders on purpose."""
    names = names or {}

    def j(name, parent, offset, channels, ends=()):
        def label(n):
            return prefix + names.get(n, n)

        return BvhJoint(
            label(name),
            None if parent is None else label(parent),
            tuple(float(v) for v in scale * np.asarray(offset, float)),
            channels,
            tuple(tuple(float(v) for v in scale * np.asarray(e, float)) for e in ends),
        )

    return [
        j("Hips", None, (0, 0, 0), ROOT6),
        j("Spine", "Hips", (0, 10, 0), ("Yposition", *ZXY)),  # a position channel off the root
        j("Spine1", "Spine", (0, 15, 0), YXZ),
        j("Neck", "Spine1", (0, 20, 0), ZXY),
        j("Head", "Neck", (0, 10, 0), ("Xrotation",), ends=[(0, 18, 0)]),
        j("LeftShoulder", "Spine1", (5, 15, 0), YXZ),
        j("LeftArm", "LeftShoulder", (13, 0, 0), ZXY),
        j("LeftForeArm", "LeftArm", (27, 0, 0), ("Zrotation", "Yrotation")),
        j("LeftHand", "LeftForeArm", (25, 0, 0), ZXY, ends=[(8, 0, 0)]),
        j("RightShoulder", "Spine1", (-5, 15, 0), ZXY),
        j("RightArm", "RightShoulder", (-13, 0, 0), YXZ),
        j("RightForeArm", "RightArm", (-27, 0, 0), ZXY),
        j("RightHand", "RightForeArm", (-25, 0, 0), YXZ, ends=[(-8, 0, 0)]),
        j("LeftUpLeg", "Hips", (9, -5, 0), ZXY),
        j("LeftLeg", "LeftUpLeg", (0, -42, 0), ZXY),
        j("LeftFoot", "LeftLeg", (0, -42, 0), ZXY, ends=[(0, -8, 12)]),
        j("RightUpLeg", "Hips", (-9, -5, 0), ZXY),
        j("RightLeg", "RightUpLeg", (0, -42, 0), ZXY),
        j("RightFoot", "RightLeg", (0, -42, 0), ZXY, ends=[(0, -8, 12)]),
    ]


def motion(joints, n=120, x0=0.0, seed=0, amplitude=8.0, scale=1.0):
    """Channel values (file units, degrees): slow sways of every joint, the root walking."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    columns = []
    for joint in joints:
        for channel in joint.channels:
            if channel == "Xposition":
                columns.append(x0 + 10 * np.sin(t))
            elif channel == "Yposition":
                columns.append((95.0 * scale if joint.parent is None else 0.0) + np.sin(3 * t))
            elif channel == "Zposition":
                columns.append(5 * np.cos(t))
            else:
                f, phase = rng.uniform(0.2, 0.8), rng.uniform(0, 2 * np.pi)
                columns.append(amplitude * np.sin(2 * np.pi * f * t + phase))
    return np.column_stack(columns)


def write(path, joints=None, values=None, **kw):
    joints = skeleton() if joints is None else joints
    values = motion(joints, **kw) if values is None else values
    return save_bvh(path, joints, values, frame_time=1.0 / RATE, overwrite=True)


AXES = {
    "X": RotationMatrix.MakeXRotation,
    "Y": RotationMatrix.MakeYRotation,
    "Z": RotationMatrix.MakeZRotation,
}
# Y-up into Z-up: +90° about x.
X_ZY = RigidTransform(RotationMatrix.MakeXRotation(np.pi / 2), np.zeros(3))


def drake_fk(joints, row, scale, y_up=True):
    """Independent forward kinematics with Drake: X_W = X_W,parent · T(offset + p) · R1 R2 R3."""
    poses, column = {}, 0
    for joint in joints:
        values = row[column : column + len(joint.channels)]
        column += len(joint.channels)
        p = np.array(joint.offset, dtype=float)
        R = RotationMatrix()
        for channel, value in zip(joint.channels, values, strict=True):
            if channel.endswith("position"):
                p["XYZ".index(channel[0])] += value
            else:
                R = R @ AXES[channel[0]](np.radians(value))
        local = RigidTransform(p) @ RigidTransform(R, np.zeros(3))
        poses[joint.name] = local if joint.parent is None else poses[joint.parent] @ local
    up = X_ZY if y_up else RigidTransform()
    return {
        name: (scale * (up @ X).translation(), (up @ X).rotation().matrix())
        for name, X in poses.items()
    }


def rotation_matrix(q_wxyz):
    return RotationMatrix(Quaternion(np.asarray(q_wxyz) / np.linalg.norm(q_wxyz))).matrix()


# -- the reading ----------------------------------------------------------------------------------


@pytest.mark.parametrize("y_up", [True, False])
def test_joint_world_poses_match_an_independent_fk(tmp_path, y_up):
    joints = skeleton()
    values = motion(joints, amplitude=40.0)
    path = write(tmp_path / "a.bvh", joints, values)
    tracks = load_bvh(path, length_unit="cm", up="y" if y_up else "z")
    assert list(tracks) == [j.name for j in joints]  # End Sites have no track
    for frame in (0, 37, 119):
        expected = drake_fk(joints, values[frame], 0.01, y_up=y_up)
        for name, (p, R) in expected.items():
            track = tracks[name]
            assert track.times[frame] == pytest.approx(frame / RATE, abs=1e-12)
            np.testing.assert_allclose(track.positions[frame], p, atol=1e-12)
            np.testing.assert_allclose(rotation_matrix(track.quaternions[frame]), R, atol=1e-12)


def test_known_answers_for_axes_and_channel_order(tmp_path):
    # Channels "Zrotation Xrotation" at (90°, 90°): R = Rz(90°)·Rx(90°), and a child 10 cm
    # along the parent's x ends up along the file's y (the reversed order would put it on z).
    root = BvhJoint("root", None, (0.0, 0.0, 0.0), ("Zrotation", "Xrotation"))
    child = BvhJoint("child", "root", (10.0, 0.0, 0.0), ())
    path = save_bvh(tmp_path / "k.bvh", [root, child], np.array([[90.0, 90.0]]), frame_time=0.01)
    as_is = load_bvh(path, length_unit="cm", up="z")
    np.testing.assert_allclose(as_is["child"].positions[0], [0.0, 0.1, 0.0], atol=1e-15)
    # Y-up into Z-up: (x, y, z) -> (x, -z, y), so the file's +y is our +z.
    turned = load_bvh(path, length_unit="cm")
    np.testing.assert_allclose(turned["child"].positions[0], [0.0, 0.0, 0.1], atol=1e-15)
    # Orientations turn alike: the root's x axis Rz(90)Rx(90)·x = file y = our z.
    R = rotation_matrix(turned["root"].quaternions[0])
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
    # A standing skeleton's head (1.5 m up the file's y) is 1.5 m up our z.
    head = load_bvh(write(tmp_path / "s.bvh", n=2), length_unit="cm")["Head"]
    assert head.positions[0, 2] == pytest.approx(0.95 + 0.01 + 0.55, abs=0.02)


def test_written_files_read_back_exactly(tmp_path):
    joints = skeleton(prefix="mixamorig:")
    values = motion(joints) + 1e-9 * np.pi  # digits that need all 17
    take = read_bvh(write(tmp_path / "rt.bvh", joints, values))
    assert take.joints == tuple(joints)
    np.testing.assert_array_equal(take.values, values)
    assert take.frame_rate == pytest.approx(RATE, rel=1e-15) and take.num_frames == 120
    assert take.lines[0] == 1 + sum(1 for _ in open(tmp_path / "rt.bvh")) - 120
    with pytest.raises(InvalidInputError, match="already exists"):
        save_bvh(tmp_path / "rt.bvh", joints, values, frame_time=1 / RATE)


def test_the_writer_refuses_what_it_cannot_write(tmp_path):
    joints = skeleton()
    values = motion(joints, n=3)
    cases = [
        ([joints[1], joints[0], *joints[2:]], values, "parent 'Hips' must come before"),
        ([*joints, joints[-1]], values, "two joints are named"),
        ([BvhJoint("a b\n", None, (0, 0, 0), ())], np.zeros((1, 0)), "line breaks"),
        ([BvhJoint("r", None, (0, 0, 0), ("Wrotation",))], np.zeros((1, 1)), "unknown channel"),
        (joints, values[:, :-1], "shape"),
        (joints, values * np.nan, "finite"),
        # Hips' children must come right after it, with their descendants: not depth first.
        ([joints[0], joints[13], *joints[1:13], *joints[14:]], values, "depth first"),
    ]
    for js, vs, match in cases:
        with pytest.raises(InvalidInputError, match=match):
            save_bvh(tmp_path / "w.bvh", js, vs, frame_time=0.01)
    with pytest.raises(InvalidInputError, match="frame_time"):
        save_bvh(tmp_path / "w.bvh", joints, values, frame_time=0.0)


# -- units ----------------------------------------------------------------------------------------


def test_units_are_stated_or_refused(tmp_path):
    path = write(tmp_path / "u.bvh", n=3)
    with pytest.raises(InvalidInputError, match="does not say its length unit.*length_unit="):
        load_bvh(path)
    cm = load_bvh(path, length_unit="cm")["Head"].positions
    for unit, factor in (("m", 100.0), ("mm", 0.1), ("in", 2.54), (0.01, 1.0), ("Centimeters", 1)):
        np.testing.assert_allclose(
            load_bvh(path, length_unit=unit)["Head"].positions, cm * factor, rtol=1e-14
        )
    for bad, match in (("furlong", "unknown length_unit 'furlong'"), (-1.0, "positive"),
                       (True, "length_unit must be"), (float("nan"), "positive")):  # fmt: skip
        with pytest.raises(InvalidInputError, match=match):
            load_bvh(path, length_unit=bad)


@pytest.mark.parametrize(
    ("scale", "unit"), [(1.0, "cm"), (0.01, "m"), (10.0, "mm"), (1 / 2.54, "in"), (0.7, "cm")]
)
def test_auto_units_say_how_they_were_inferred(tmp_path, scale, unit):
    joints = skeleton(scale=scale)
    path = write(tmp_path / "a.bvh", joints, motion(joints, n=3, scale=scale))
    with pytest.warns(PlausibilityWarning, match=rf"length_unit='auto'.*tall \(its rest pose.*"
                      rf"taken as {unit} .*length_unit='{unit}'"):  # fmt: skip
        tracks = load_bvh(path, length_unit="auto")
    expected = load_bvh(path, length_unit=unit)
    np.testing.assert_array_equal(tracks["Head"].positions, expected["Head"].positions)


def test_auto_units_refuse_a_skeleton_of_no_known_unit(tmp_path):
    # About 30 units tall (like some conversions of the CMU database): 0.76 m in inches.
    joints = skeleton(scale=30 / 170)
    path = write(tmp_path / "odd.bvh", joints, motion(joints, n=3, scale=30 / 170))
    with pytest.raises(DataFormatError, match=r"odd.bvh: length_unit='auto' cannot infer.*30 "
                       r"units tall.*none is a person's height"):  # fmt: skip
        load_bvh(path, length_unit="auto")
    # Upper-body skeletons are measured by their arms.
    upper = [j for j in skeleton() if "Leg" not in j.name and "Foot" not in j.name]
    path = write(tmp_path / "upper.bvh", upper, motion(upper, n=3))
    with pytest.warns(PlausibilityWarning, match="estimated from its arms.*taken as cm"):
        load_bvh(path, length_unit="auto")


# -- damaged files: DataFormatError naming the file and the line ---------------------------------


def _damage(text: str, old: str, new: str, count: int = 1) -> str:
    assert old in text, old
    return text.replace(old, new, count)


def _line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.split("\n"), start=1) if needle in line)


def _last_line_of(text: str, needle: str) -> int:
    return [i for i, line in enumerate(text.split("\n"), start=1) if needle in line][-1]


def _first_value(text: str, frame: int) -> str:
    """The first number of a frame's line, with the line break before it."""
    return "\n" + text.split("MOTION\n")[1].split("\n")[2 + frame].split()[0] + " "


def _line(needle: str, after: int = 0):
    return lambda broken: _line_of(broken, needle) + after


def _last(broken: str) -> int:
    return len(broken.rstrip("\n").split("\n"))


# (damage, message, the line it names)
DAMAGES = {
    "a garbage number": (
        lambda t: _damage(t, _first_value(t, 0), "\nabc "),
        r"column 'Hips Xposition': expected a number, got 'abc'",
        _line("abc"),
    ),
    "an infinite value": (
        lambda t: _damage(t, _first_value(t, 1), "\ninf "),
        r"column 'Hips Xposition': expected a finite number, got 'inf'",
        _line("inf "),
    ),
    "a channel count that does not match its names": (
        lambda t: _damage(t, "CHANNELS 2 Zrotation Yrotation", "CHANNELS 3 Zrotation Yrotation"),
        r"CHANNELS 3: channel 3 is 'JOINT', not one of .*does the count match",
        _line("CHANNELS 3 Zrotation Yrotation"),
    ),
    "a count too small": (
        lambda t: _damage(t, "CHANNELS 1 Xrotation", "CHANNELS 0 Xrotation"),
        r"unexpected 'Xrotation'",
        _line("CHANNELS 0 Xrotation"),
    ),
    "a frame with a value missing": (
        lambda t: t.replace(t.split("\n")[-3], " ".join(t.split("\n")[-3].split()[:-1])),
        r"frame 118: 57 values, but the hierarchy has 58 channels",
        lambda broken: _last(broken) - 1,
    ),
    "a file cut in a frame": (
        lambda t: t[: t.rindex(" ")],
        r"frame 119: 57 values, but the hierarchy has 58 channels \(was the line cut off",
        _last,
    ),
    "a file cut between frames": (
        lambda t: t[: t.rindex("\n", 0, len(t) - 1)],
        r"the file ends after 119 of the 120 frames its 'Frames:' line says",
        _last,
    ),
    "a file cut in the hierarchy": (
        lambda t: t[: t.index("JOINT RightArm")],
        r"the file ends inside the HIERARCHY, where .* was expected",
        _last,
    ),
    "an extra frame": (
        lambda t: t + t.split("\n")[-2] + "\n",
        r"more frames than the 120 of the 'Frames:' line",
        _last,
    ),
    "an unknown channel": (
        lambda t: _damage(t, "CHANNELS 1 Xrotation", "CHANNELS 1 Wrotation"),
        r"channel 1 is 'Wrotation', not one of Xposition",
        _line("Wrotation"),
    ),
    "a joint named twice": (
        lambda t: _damage(t, "JOINT RightHand", "JOINT LeftHand"),
        r"a second joint named 'LeftHand'",
        lambda broken: _last_line_of(broken, "JOINT LeftHand"),
    ),
    "an OFFSET with two numbers": (
        lambda t: _damage(t, "OFFSET 0 18 0", "OFFSET 0 18"),
        r"OFFSET z: expected a number, got '}'",
        _line("OFFSET 0 18", after=1),
    ),
    "a brace too many": (
        lambda t: _damage(t, "MOTION", "}\nMOTION"),
        r"'}' without a matching '{'",
        lambda broken: _line_of(broken, "MOTION") - 1,
    ),
    "a brace missing": (
        lambda t: t.replace("}\nMOTION", "MOTION"),
        r"MOTION inside joint 'Hips'",
        _line("MOTION"),
    ),
    "a frame time of zero": (
        lambda t: t.replace(t.split("\n")[_line_of(t, "Frame Time") - 1], "Frame Time: 0"),
        r"Frame Time must be a positive number of seconds, got '0'",
        _line("Frame Time"),
    ),
    "a frame time that is no number": (
        lambda t: t.replace(t.split("\n")[_line_of(t, "Frame Time") - 1], "Frame Time: soon"),
        r"Frame Time: expected a number of seconds, got 'soon'",
        _line("Frame Time"),
    ),
    "frames not a count": (
        lambda t: _damage(t, "Frames: 120", "Frames: 1.2e2"),
        r"Frames: expected a whole number of frames, got '1.2e2'",
        _line("Frames:"),
    ),
    "no frames": (
        lambda t: t.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.01\n",
        r"Frames: 0, the file has no motion",
        _line("Frames:"),
    ),
    "a CSV file": (
        lambda t: "x,y,z\n1,2,3\n",
        r"not a BVH file: expected 'HIERARCHY' first, got 'x,y,z'",
        _line("x,y,z"),
    ),
    "a JOINT outside the ROOT": (
        lambda t: t.replace("HIERARCHY\nROOT", "HIERARCHY\nJOINT"),
        r"JOINT outside every ROOT",
        _line("JOINT Hips"),
    ),
    "a brace in a joint's name": (
        lambda t: _damage(t, "JOINT RightHand", "JOINT } RightHand"),
        r"JOINT '} RightHand': a joint's name holds no braces",
        _line("JOINT } RightHand"),
    ),
    "a channel twice": (
        lambda t: _damage(t, "CHANNELS 2 Zrotation Yrotation", "CHANNELS 2 Zrotation Zrotation"),
        r"CHANNELS: Zrotation twice in one joint",
        _line("CHANNELS 2 Zrotation Zrotation"),
    ),
}


@pytest.mark.parametrize("case", sorted(DAMAGES))
def test_damaged_files_name_the_file_and_the_line(tmp_path, case):
    text = write(tmp_path / "good.bvh").read_text()
    damage, match, where = DAMAGES[case]
    broken = damage(text)
    path = tmp_path / "broken.bvh"
    path.write_text(broken)
    with pytest.raises(DataFormatError, match=match) as caught:
        read_bvh(path)
    assert str(caught.value).startswith(f"{path}, row {where(broken)}: "), str(caught.value)


def test_empty_missing_and_binary_files(tmp_path):
    (tmp_path / "empty.bvh").write_text("  \n")
    with pytest.raises(DataFormatError, match="empty file"):
        read_bvh(tmp_path / "empty.bvh")
    with pytest.raises(FileNotFoundError):
        read_bvh(tmp_path / "missing.bvh")
    with pytest.raises(DataFormatError, match="is a folder"):
        read_bvh(tmp_path)
    (tmp_path / "bin.bvh").write_bytes(b"HIERARCHY\x00\x01")
    with pytest.raises(DataFormatError, match="NUL bytes"):
        read_bvh(tmp_path / "bin.bvh")
    # A FIFO would block the read, a symlink loop is no missing file: both named.
    os.mkfifo(tmp_path / "pipe.bvh")
    with pytest.raises(DataFormatError, match="FIFO"):
        read_bvh(tmp_path / "pipe.bvh")
    os.symlink(tmp_path / "loop.bvh", tmp_path / "loop.bvh")
    with pytest.raises(DrakeCollabError, match="symlink loop"):
        read_bvh(tmp_path / "loop.bvh")


def test_huge_offsets_are_named_not_infinite(tmp_path):
    text = write(tmp_path / "a.bvh", n=2).read_text()
    path = tmp_path / "huge.bvh"
    path.write_text(text.replace("OFFSET 0 10 0", "OFFSET 0 1e308 0"))  # the spine and the head
    take = read_bvh(path)  # the numbers are finite ...
    with pytest.raises(DataFormatError, match="beyond floating-point range") as caught:
        load_bvh(path, length_unit="m")  # ... their sums are not
    assert caught.value.row == int(take.lines[0])


# -- fuzzing ------------------------------------------------------------------------------------

FUZZ = settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
SMALL = skeleton()[:5] + skeleton()[9:13]  # hips, spine, neck, head and the right arm
_BASE = None


def _base_text() -> str:
    import tempfile
    from pathlib import Path

    global _BASE
    if _BASE is None:
        with tempfile.TemporaryDirectory() as folder:
            _BASE = write(Path(folder) / "b.bvh", SMALL, motion(SMALL, n=4)).read_text()
    return _BASE


def _mutations(text: str):
    data = text.encode()
    tokens = text.split(" ")
    return st.one_of(
        st.binary(max_size=300),
        st.integers(0, len(data)).map(lambda k: data[:k]),
        st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(0, 255)), max_size=8).map(
            lambda edits: _edited(data, edits)
        ),
        st.lists(
            st.tuples(st.integers(0, len(data) - 1), st.sampled_from(list(b"0123456789.-eE{}\n "))),
            min_size=1,
            max_size=6,
        ).map(lambda edits: _edited(data, edits)),
        # Whole words replaced: garbage numbers, channel names and counts in the wrong places.
        st.lists(
            st.tuples(
                st.integers(0, len(tokens) - 1),
                st.sampled_from(
                    [
                        "nan",
                        "1e999",
                        "x",
                        "7",
                        "Zrotation",
                        "{",
                        "}",
                        "JOINT",
                        "End",
                        "-0",
                        "\n",
                        "MOTION",
                        "Frames:",
                        "CHANNELS",
                    ]
                ),
            ),  # fmt: skip
            min_size=1,
            max_size=4,
        ).map(lambda edits: _replaced(tokens, edits)),
    )


def _edited(data: bytes, edits) -> bytes:
    out = bytearray(data)
    for at, value in edits:
        out[at] = value
    return bytes(out)


def _replaced(tokens: list[str], edits) -> bytes:
    out = list(tokens)
    for at, word in edits:
        out[at] = word
    return " ".join(out).encode()


@FUZZ
@given(data=st.data())
def test_readers_never_raise_anything_but_our_errors(tmp_path, data):
    base = _base_text()
    blob = data.draw(_mutations(base))
    path = tmp_path / "fuzz.bvh"
    path.write_bytes(blob)
    partner = tmp_path / "partner.bvh"
    if not partner.exists():
        partner.write_text(base)
    for reader in (
        read_bvh,
        lambda p: load_bvh(p, length_unit="cm"),
        lambda p: load_bvh(p, length_unit="auto"),
        lambda p: load_demo(p, partner_file=partner, length_unit="cm", despike=True),
    ):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                reader(path)
        except DrakeCollabError:
            pass
    # Whatever was read is what the file says: writing it again gives the same numbers.
    try:
        take = read_bvh(path)
    except DataFormatError:
        return
    again = read_bvh(
        save_bvh(tmp_path / "again.bvh", take.joints, take.values, frame_time=take.frame_time,
                 overwrite=True)
    )  # fmt: skip
    np.testing.assert_array_equal(again.values, take.values)
    assert again.joints == take.joints


# -- two people, one file each -------------------------------------------------------------------


def two_people(tmp_path, robot_names=None, human_names=None, **kw):
    robot = skeleton(names=robot_names)
    human = skeleton(names=human_names)
    a = write(tmp_path / "alice.bvh", robot, motion(robot, x0=-50.0, seed=1, **kw))
    b = write(tmp_path / "bob.bvh", human, motion(human, x0=50.0, seed=2, **kw))
    return a, b


def test_two_files_are_a_demo_with_both_skeletons_as_bodies(tmp_path):
    a, b = two_people(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a plausible take says nothing
        demo = load_demo(a, partner_file=b, length_unit="cm")
    np.testing.assert_array_equal(
        demo.robot.positions, load_bvh(a, length_unit="cm")["RightHand"].positions
    )
    np.testing.assert_array_equal(
        demo.human.positions, load_bvh(b, length_unit="cm")["RightHand"].positions
    )
    assert demo.num_frames == 120 and demo.robot.has_orientation
    meta = demo.metadata
    assert (meta["robot_role"], meta["human_role"]) == ("alice", "bob")
    assert (meta["robot_joint"], meta["human_joint"]) == ("RightHand", "RightHand")
    assert meta["robot_body"] == "alice/RHand" and meta["length_unit"] == 0.01
    # The segments by name, and the trunk by the skeleton's shape: the arms branch at Spine1.
    assert meta["segments"]["bob"] == {
        "hip": "Hips", "ab": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head",
        "LShoulder": "LeftShoulder", "LUArm": "LeftArm", "LFArm": "LeftForeArm",
        "LHand": "LeftHand", "RShoulder": "RightShoulder", "RUArm": "RightArm",
        "RFArm": "RightForeArm", "RHand": "RightHand",
    }  # fmt: skip
    assert len(demo.bodies) == 26
    # The partner's capsules come from the human file's segments.
    geometry = partner_geometry(demo.human, bodies=partner_bodies(demo.bodies, "bob"))
    assert len(geometry.capsule_names) == 13 and "bob/chest-neck" in geometry.capsule_names
    head = geometry.capsule_ends[0, geometry.capsule_names.index("bob/head-tip")]
    np.testing.assert_allclose(head[0], demo.bodies["bob/head"].positions[0])
    # The roles swap with the demo.
    assert demo.swapped().metadata["human_role"] == "alice"


@pytest.mark.parametrize(
    ("names", "robot"),
    [
        ({"RightHand": "rHand", "RightForeArm": "rForeArm", "RightArm": "rShldr",
          "RightShoulder": "rCollar"}, None),  # Poser / Second Life
        ({"RightHand": "mixamorig:RightHand"}, None),
        ({"RightHand": "RightWrist"}, "RightWrist"),
        ({}, "RHand"),
        ({}, "right_hand"),
    ],
)  # fmt: skip
def test_the_wrists_are_found_by_their_aliases(tmp_path, names, robot):
    a, b = two_people(tmp_path, robot_names=names)
    demo = load_demo_bvh(a, b, robot=robot, length_unit="cm")
    expected = names.get("RightHand", "RightHand")
    assert demo.metadata["robot_joint"] == expected
    assert demo.metadata["segments"]["alice"]["RUArm"] == names.get("RightArm", "RightArm")


def test_wrists_that_cannot_be_found_are_named(tmp_path):
    a, b = two_people(tmp_path, robot_names={"RightHand": "Paw"})
    with pytest.raises(InvalidInputError, match=r"no joint named the right wrist.*'Paw'"):
        load_demo_bvh(a, b, length_unit="cm")
    assert load_demo_bvh(a, b, robot="Paw", length_unit="cm").metadata["robot_joint"] == "Paw"
    with pytest.raises(InvalidInputError, match="no joint named 'Tail'"):
        load_demo_bvh(a, b, robot="Paw", human="Tail", length_unit="cm")
    # Two right hands on different branches: which one is meant is the caller's to say.
    joints = skeleton(names={"LeftHand": "RightHand2"})
    joints = [
        BvhJoint("RHand" if j.name == "RightHand2" else j.name, j.parent, j.offset, j.channels,
                 j.end_sites)
        for j in joints
    ]  # fmt: skip
    odd = write(tmp_path / "odd.bvh", joints, motion(joints))
    with pytest.raises(InvalidInputError, match=r"could be any of the joints 'RHand', 'RightHand'"):
        load_demo_bvh(odd, b, length_unit="cm")


def test_load_demo_needs_both_files_and_a_unit(tmp_path):
    a, b = two_people(tmp_path)
    with pytest.raises(InvalidInputError, match="holds one person: pass partner_file="):
        load_demo(a, length_unit="cm")
    with pytest.raises(InvalidInputError, match="does not say its length unit"):
        load_demo(a, partner_file=b)
    with pytest.raises(InvalidInputError, match="both the robot person's and the partner's"):
        load_demo(a, partner_file=a, length_unit="cm")
    with pytest.raises(InvalidInputError, match="partner_file= is for BVH files"):
        load_demo(tmp_path / "demo.npz", partner_file=b)
    points = load_points(a, body="RightHand", length_unit="cm")
    np.testing.assert_array_equal(points, load_bvh(a, length_unit="cm")["RightHand"].positions)


def test_files_of_different_rates_are_resampled_on_the_faster(tmp_path):
    robot = skeleton()
    a = write(tmp_path / "a.bvh", robot, motion(robot, x0=-50.0))
    human = skeleton()
    values = motion(human, n=50, x0=50.0)
    b = save_bvh(tmp_path / "b.bvh", human, values, frame_time=1 / 60.0)
    demo = load_demo_bvh(a, b, length_unit="cm")
    assert demo.num_frames == int(49 / 60 * RATE) + 1  # the common span at 120 Hz
    assert all(body.num_frames == demo.num_frames for body in demo.bodies.values())


# -- defects of real recordings ------------------------------------------------------------------


def test_a_skeleton_at_0_7_of_adult_size_is_named_with_the_scale_that_fixes_it(tmp_path):
    small = skeleton(scale=0.7)
    a, b = two_people(tmp_path)
    a = write(tmp_path / "child.bvh", small, motion(small, x0=-50.0, scale=0.7))
    with pytest.warns(PlausibilityWarning, match=r"skeleton 'child' is 1.19 m tall \(its rest "
                      r"pose's extent.*1.4–2.1 m: scaled by 1.43 it would be 1.7 m"):  # fmt: skip
        load_demo(a, partner_file=b, length_unit="cm")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_demo(a, partner_file=b, length_unit="cm", check_plausible=False)


def _spiky_take(tmp_path):
    """The robot person's first frames whip the hands (T-pose end); the partner's root jumps."""
    a, b = two_people(tmp_path)
    robot, human = read_bvh(a), read_bvh(b)
    values = robot.values.copy()
    values[:5, 0] += [60.0, 48.0, 36.0, 24.0, 12.0]  # the root comes in at 12 cm a frame
    a = save_bvh(tmp_path / "alice.bvh", robot.joints, values, frame_time=1 / RATE, overwrite=True)
    values = human.values.copy()
    values[40:90, 0] += 6.0 + np.arange(50) * 6.0  # the root drifts 6 cm a frame: 7.2 m/s
    b = save_bvh(tmp_path / "bob.bvh", human.joints, values, frame_time=1 / RATE, overwrite=True)
    return a, b


def test_wrist_speed_spikes_are_named_with_their_frames(tmp_path):
    a, b = _spiky_take(tmp_path)
    with pytest.warns(PlausibilityWarning) as record:
        demo = load_demo(a, partner_file=b, length_unit="cm")
    message = " ".join(str(w.message) for w in record)
    assert "the robot wrist ('alice/RHand') moves faster than 5 m/s" in message
    assert "frames 0–4 (t = 0–0.03333 s) up to 14.2 m/s" in message
    assert "the human wrist ('bob/RHand') moves faster than 5 m/s" in message
    assert "frames 40–89" in message and "despike=True" in message
    assert demo.num_frames == 120  # only a warning: the data are as the files say


def test_despike_must_be_a_flag(tmp_path):
    a, b = two_people(tmp_path)
    with pytest.raises(DrakeCollabError, match="despike"):
        load_demo(a, partner_file=b, length_unit="cm", despike="no")  # type: ignore[arg-type]


def test_despike_cuts_the_start_and_interpolates_inside(tmp_path):
    a, b = _spiky_take(tmp_path)
    clean = load_demo_bvh(*two_people(tmp_path / "clean"), length_unit="cm")
    with pytest.warns(PlausibilityWarning, match="despiked") as record:
        demo = load_demo(a, partner_file=b, length_unit="cm", despike=True)
    said = [str(w.message) for w in record if "despiked" in str(w.message)][0]
    assert "frames 0–4" in said and "cut off (at the start of the take)" in said
    assert "frames 40–89" in said and "interpolated across in the human part and 13 bodies" in said
    assert list(demo.metadata["despiked"]) and demo.times[0] == pytest.approx(5 / RATE)
    steps = np.linalg.norm(np.diff(demo.human.positions, axis=0), axis=1) * RATE
    assert steps.max() < 5.0
    # Across the glitch, the partner's joints lie between their poses before and after it.
    for name in ("human", "bob/hip"):
        track = demo.human if name == "human" else demo.bodies[name]
        before, after = clean.bodies["bob/RHand" if name == "human" else name].positions[[39, 90]]
        k = 65 - 5  # frame 65 of the file is frame 60 of the despiked demo
        expected = before + (after - before) * (65 - 39) / (90 - 39)
        np.testing.assert_allclose(track.positions[k], expected, atol=1e-12)


def test_a_pose_trajectory_written_as_a_one_joint_file_reads_back(tmp_path):
    """Our Z-up poses → a Y-up BVH in cm (angles from scipy's own Euler decomposition) → back."""
    from scipy.spatial.transform import Rotation

    from drake_collab import synthetic

    wrist = synthetic.handover(seed=0).resample(30.0).robot
    C = X_ZY.rotation().matrix()  # Y-up file → our Z-up
    R_file = Rotation.from_matrix(C.T) * wrist.rotations()
    values = np.column_stack([100.0 * wrist.positions @ C, R_file.as_euler("YXZ", degrees=True)])
    joint = BvhJoint(
        "RightHand", None, (0.0, 0.0, 0.0), ("Xposition", "Yposition", "Zposition", *YXZ)
    )
    path = save_bvh(tmp_path / "w.bvh", [joint], values, frame_time=1 / 30.0)
    back = load_bvh(path, length_unit="cm")["RightHand"]
    np.testing.assert_allclose(back.positions, wrist.positions, atol=1e-12)
    angle = (back.rotations() * wrist.rotations().inv()).magnitude()
    assert angle.max() < 1e-12


@pytest.mark.parametrize(
    ("name", "key"),
    [
        ("taker/RFArm", ("taker", "RFArm")),
        ("763:RHand", ("763", "RHand")),
        ("alice/mixamorig:RightForeArm", ("alice", "RFArm")),
        ("rCollar", ("", "RShoulder")),
        ("rShldr", ("", "RUArm")),
        ("LeftUpperArm", ("", "LUArm")),
        ("RightWrist", ("", "RHand")),
        ("rhumerus", ("", "RUArm")),
        ("Hips", ("", "hip")),
        ("RightHandIndex1", None),
        ("RightUpLeg", None),
        ("baton", None),
    ],
)
def test_segment_aliases_know_bvh_names(name, key):
    from drake_collab.motion.segments import segment_key

    assert segment_key(name) == key


def test_the_trunk_comes_from_the_skeleton_where_names_do_not_say_it(tmp_path):
    """Xsens MVN's spine, Pelvis–L5–L3–T12–T8: the arms branch at T8 (chest), L3 is the ab."""
    chain = ["Pelvis", "L5", "L3", "T12", "T8"]
    joints = [BvhJoint("Pelvis", None, (0.0, 0.0, 0.0), ROOT6)]
    joints += [BvhJoint(b, a, (0.0, 8.0, 0.0), ZXY) for a, b in zip(chain, chain[1:], strict=False)]
    joints += [
        BvhJoint("Neck", "T8", (0.0, 15.0, 0.0), ZXY),
        BvhJoint("Head", "Neck", (0.0, 10.0, 0.0), ZXY),
    ]
    for side, sign in (("Right", -1.0), ("Left", 1.0)):
        parent = "T8"
        for limb, offset in (("Shoulder", 5), ("UpperArm", 13), ("ForeArm", 27), ("Hand", 25)):
            joints.append(BvhJoint(side + limb, parent, (sign * offset, 0.0, 0.0), ZXY))
            parent = side + limb
    robot = write(tmp_path / "xsens.bvh", joints, motion(joints, n=3))
    demo = load_demo_bvh(
        robot, write(tmp_path / "b.bvh", n=3), length_unit="cm", check_plausible=False
    )
    segments = demo.metadata["segments"]["xsens"]
    assert (segments["hip"], segments["ab"], segments["chest"]) == ("Pelvis", "L3", "T8")
    assert segments["RUArm"] == "RightUpperArm" and segments["RHand"] == "RightHand"
