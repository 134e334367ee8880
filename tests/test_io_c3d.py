"""C3D: units, occlusions, selection, axes, processor formats; damaged files never crash.

The files are built here byte by byte from the C3D specification (``c3d_bytes``);
where ezc3d is installed it reads the same files as a reference.
"""

from __future__ import annotations

import struct
import sys
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_collab import DataFormatError, InvalidInputError
from drake_collab.exceptions import DrakeCollabError, GapTooLongError, PlausibilityWarning
from drake_collab.io import load_c3d, load_demo, load_points

RATE = 100.0
N = 30
LABELS = ["LWRI", "RWRI"]


def positions_mm():
    """Two markers moving linearly (mm): (N, 2, 3)."""
    t = np.arange(N) / RATE
    a = np.column_stack([100 + 500 * t, 200 - 100 * t, 1000 + 0 * t])
    b = np.column_stack([-300 + 0 * t, 50 + 200 * t, 900 + 100 * t])
    return np.stack([a, b], axis=1)


def c3d_bytes(
    positions,
    *,
    labels=LABELS,
    rate=RATE,
    units="mm",
    processor="intel",
    integer=False,
    scale=0.1,
    invalid=(),
    screen=("+X", "+Z"),
    analog_per_frame=0,
):
    """A C3D file per the specification; positions (frames, points, 3) in file units.

    ``invalid`` lists (frame, point) pairs written with a negative residual word;
    ``screen`` is (X_SCREEN, Y_SCREEN) or None.
    """
    n, m, _ = positions.shape
    e = ">" if processor == "mips" else "<"

    def i16(v):
        return struct.pack(e + "h", int(v))

    def f32(v):
        if processor == "dec":  # VAX F: 4 times the IEEE value, 16-bit words swapped
            raw = struct.pack("<f", float(v) * 4.0)
            return raw[2:4] + raw[0:2]
        return struct.pack(e + "f", float(v))

    def param(gid, name, kind, dims, data):
        body = struct.pack("b", kind) + bytes([len(dims)]) + bytes(dims) + data + b"\x00"
        return bytes([len(name), gid]) + name.encode() + i16(2 + len(body)) + body

    def group(gid, name):
        return bytes([len(name), 256 - gid]) + name.encode() + i16(3) + b"\x00"

    def text(gid, name, values):
        width = max(len(v) for v in values)
        data = b"".join(v.ljust(width).encode() for v in values)
        return param(gid, name, -1, [width, len(values)], data)

    point_scale = scale if integer else -abs(scale)
    records = [group(1, "POINT"), group(2, "ANALOG")]
    records += [param(1, "USED", 2, [], i16(m)), param(1, "SCALE", 4, [], f32(point_scale))]
    records += [param(1, "RATE", 4, [], f32(rate)), param(1, "FRAMES", 2, [], i16(n))]
    records += [text(1, "LABELS", labels), text(1, "UNITS", [units])]
    if screen is not None:
        records += [text(1, "X_SCREEN", [screen[0]]), text(1, "Y_SCREEN", [screen[1]])]
    records += [param(2, "USED", 2, [], i16(1 if analog_per_frame else 0))]
    blocks = (4 + len(b"".join(records)) + 40 + 511) // 512
    data_start = 2 + blocks
    records.insert(2, param(1, "DATA_START", 2, [], i16(data_start)))
    header = bytearray(512)
    header[0:2] = bytes([2, 0x50])
    header[2:4] = i16(m)
    header[4:6] = i16(analog_per_frame)
    header[6:8] = i16(1)
    header[8:10] = i16(n)
    header[12:16] = f32(point_scale)
    header[16:18] = i16(data_start)
    header[18:20] = i16(analog_per_frame)
    header[20:24] = f32(rate)
    code = {"intel": 84, "dec": 85, "mips": 86}[processor]
    section = (bytes([1, 0x50, blocks, code]) + b"".join(records)).ljust(blocks * 512, b"\0")
    bad = set(invalid)
    data = bytearray()
    for k in range(n):
        for j in range(m):
            if integer:
                data += b"".join(i16(round(v / scale)) for v in positions[k, j])
                data += i16(-1 if (k, j) in bad else 3)
            else:
                data += b"".join(f32(v) for v in positions[k, j])
                data += f32(-1.0 if (k, j) in bad else 0.5)
        data += (i16(7) if integer else f32(7.0)) * analog_per_frame
    return bytes(header) + section + bytes(data)


def write_c3d(path, positions=None, **kwargs):
    path.write_bytes(c3d_bytes(positions_mm() if positions is None else positions, **kwargs))
    return path


# -- reading -----------------------------------------------------------------------------------


@pytest.mark.parametrize("processor", ["intel", "dec", "mips"])
@pytest.mark.parametrize("integer", [False, True])
def test_every_processor_and_number_format(tmp_path, processor, integer):
    path = write_c3d(tmp_path / "a.c3d", processor=processor, integer=integer, analog_per_frame=3)
    markers = load_c3d(path)
    assert sorted(markers) == LABELS
    lwri = markers["LWRI"]
    assert not lwri.has_orientation
    np.testing.assert_allclose(lwri.times, np.arange(N) / RATE, atol=1e-12)
    # float32 (or int16 × 0.1 mm) precision, in metres
    np.testing.assert_allclose(lwri.positions, positions_mm()[:, 0] / 1000.0, atol=1e-7)


@pytest.mark.parametrize("processor", ["intel", "dec"])
@pytest.mark.parametrize("integer", [False, True])
def test_ezc3d_reads_the_same_numbers(tmp_path, processor, integer):
    ezc3d = pytest.importorskip("ezc3d", reason="ezc3d (the reference reader) is not installed")
    path = write_c3d(tmp_path / "r.c3d", processor=processor, integer=integer, invalid=[(4, 1)])
    c3d = ezc3d.c3d(str(path))
    reference = np.transpose(np.asarray(c3d["data"]["points"])[:3], (2, 1, 0)) / 1000.0
    invalid = np.asarray(c3d["data"]["meta_points"]["residuals"])[0].T < 0
    assert np.argwhere(invalid).tolist() == [[4, 1]]
    ours = load_c3d(path)
    np.testing.assert_allclose(ours["LWRI"].positions, reference[:, 0], atol=1e-12)
    np.testing.assert_allclose(
        np.delete(ours["RWRI"].positions, 4, 0), np.delete(reference[:, 1], 4, 0)
    )


def test_a_file_written_by_ezc3d(tmp_path):
    ezc3d = pytest.importorskip("ezc3d", reason="ezc3d is not installed")
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(LABELS)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, 2, N))
    pts[:3] = np.transpose(positions_mm(), (2, 1, 0))
    c3d["data"]["points"] = pts
    c3d.write(str(tmp_path / "e.c3d"))
    with pytest.warns(UserWarning, match="no POINT:X_SCREEN/Y_SCREEN"):
        markers = load_c3d(tmp_path / "e.c3d")
    np.testing.assert_allclose(markers["RWRI"].positions, positions_mm()[:, 1] / 1e3, atol=1e-6)


def test_metre_files_are_not_scaled(tmp_path):
    path = write_c3d(tmp_path / "m.c3d", positions_mm() / 1000.0, units="m")
    lwri = load_c3d(path, markers="LWRI")["LWRI"]
    np.testing.assert_allclose(lwri.positions, positions_mm()[:, 0] / 1000.0, atol=1e-7)


def test_invalid_points_are_dropped_and_filled(tmp_path):
    nan = positions_mm()
    nan[20:22, 0] = np.nan
    invalid = [(k, 1) for k in range(10, 15)]
    markers = load_c3d(write_c3d(tmp_path / "g.c3d", nan, invalid=invalid), max_gap=0.1)
    for k, name in enumerate(LABELS):
        np.testing.assert_allclose(markers[name].times, np.arange(N) / RATE, atol=1e-12)
        # The motion is linear, so the fill reproduces the hidden frames.
        np.testing.assert_allclose(markers[name].positions, positions_mm()[:, k] / 1e3, atol=1e-6)
    message = r"marker 'RWRI': occluded from t=0\.09 s to t=0\.15 s \(5 missing frames\)"
    with pytest.raises(GapTooLongError, match=message):
        load_c3d(tmp_path / "g.c3d", max_gap=0.03, on_long_gap="raise")
    with pytest.warns(UserWarning, match=r"left out 1 marker\(s\).*: RWRI"):
        assert list(load_c3d(tmp_path / "g.c3d", max_gap=0.03)) == ["LWRI"]
    # Markers named by the caller raise by default.
    with pytest.raises(GapTooLongError, match="RWRI"):
        load_c3d(tmp_path / "g.c3d", markers=LABELS, max_gap=0.03)


@pytest.mark.parametrize(
    ("screen", "expected"),
    [
        (("+X", "+Z"), lambda p: p),
        (("-X", "-Z"), lambda p: p),  # Qualisys writes this for Z-up data: the sign is not used
        (("+X", "+Y"), lambda p: np.column_stack([p[:, 0], -p[:, 2], p[:, 1]])),
        (("+Y", "+X"), lambda p: np.column_stack([-p[:, 2], p[:, 1], p[:, 0]])),
    ],
)
def test_the_vertical_axis_comes_from_y_screen(tmp_path, screen, expected):
    path = write_c3d(tmp_path / "s.c3d", screen=screen)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lwri = load_c3d(path)["LWRI"].positions
    np.testing.assert_allclose(lwri, expected(positions_mm()[:, 0] / 1e3), atol=1e-7)


def test_without_screen_axes_the_file_is_taken_as_z_up_with_a_warning(tmp_path):
    path = write_c3d(tmp_path / "n.c3d", screen=None)
    with pytest.warns(UserWarning, match="no POINT:X_SCREEN/Y_SCREEN.*Z-up"):
        z_up = load_c3d(path)["LWRI"].positions
    np.testing.assert_allclose(z_up, positions_mm()[:, 0] / 1e3, atol=1e-7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # saying so silences the warning
        y_up = load_c3d(path, y_up=True)["LWRI"].positions
        assert np.array_equal(load_c3d(path, y_up=False)["LWRI"].positions, z_up)
    np.testing.assert_allclose(y_up, np.column_stack([z_up[:, 0], -z_up[:, 2], z_up[:, 1]]))


def test_unknown_marker_and_unit(tmp_path):
    path = write_c3d(tmp_path / "a.c3d")
    with pytest.raises(InvalidInputError, match=r"no marker named 'NOSE'.*'LWRI'"):
        load_c3d(path, markers=["NOSE"])
    with pytest.raises(DataFormatError, match="POINT:UNITS 'fu'"):
        load_c3d(write_c3d(tmp_path / "u.c3d", units="fu"))


def test_load_demo_and_points_from_markers(tmp_path):
    path = write_c3d(tmp_path / "d.c3d")
    demo = load_demo(path, human="LWRI", robot="RWRI")
    assert demo.num_frames == N and demo.name == "d"
    np.testing.assert_allclose(demo.robot.positions, positions_mm()[:, 1] / 1e3, atol=1e-6)
    assert demo.metadata["robot_marker"] == "RWRI"
    with pytest.raises(InvalidInputError, match="both name the marker 'LWRI'"):
        load_demo(path, human="LWRI", robot="LWRI")
    np.testing.assert_allclose(
        load_points(path, body="LWRI"), positions_mm()[:, 0] / 1e3, atol=1e-6
    )


def test_millimetre_label_on_metre_data_is_refused(tmp_path):
    path = write_c3d(tmp_path / "w.c3d", positions_mm() / 1000.0, units="mm")
    with pytest.raises(DataFormatError, match="check_plausible=False"):
        load_demo(path, human="LWRI", robot="RWRI")
    assert load_demo(path, human="LWRI", robot="RWRI", check_plausible=False).num_frames == N


def test_no_optional_package_is_needed(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ezc3d", None)  # makes `import ezc3d` fail
    assert sorted(load_c3d(write_c3d(tmp_path / "x.c3d"))) == LABELS


@pytest.mark.parametrize(
    ("damage", "match"),
    [
        (lambda b: b[:700], "less than a header and a parameter block"),
        (lambda b: b[:515] + b"\x63" + b[516:], "unknown processor type 99"),
        (lambda b: b[: len(b) - 10], r"need \d+ bytes, but the file has \d+ \(is it cut off\?\)"),
        (lambda b: b"\x02\x51" + b[2:], "no C3D key"),
        (lambda b: b"", "not a C3D file"),
    ],
)
def test_damaged_files_are_named(tmp_path, damage, match):
    path = tmp_path / "bad.c3d"
    path.write_bytes(damage(c3d_bytes(positions_mm())))
    with pytest.raises(DataFormatError, match=match):
        load_c3d(path)


VALID = c3d_bytes(positions_mm()[:6], invalid=[(2, 1)], analog_per_frame=1)
VALID_INT = c3d_bytes(positions_mm()[:6], integer=True, processor="dec")


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_whatever_the_bytes_only_our_errors(tmp_path, data):
    base = data.draw(st.sampled_from([VALID, VALID_INT]))
    blob = data.draw(
        st.one_of(
            st.binary(max_size=2048),
            st.integers(0, len(base)).map(lambda k: base[:k]),
            st.lists(
                st.tuples(st.integers(0, len(base) - 1), st.integers(0, 255)), max_size=10
            ).map(lambda edits: bytes(_edit(base, edits))),
        )
    )
    path = tmp_path / "fuzz.c3d"
    path.write_bytes(blob)
    for reader in (load_c3d, lambda p: load_demo(p, human="LWRI", robot="RWRI")):
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                reader(path)
        except DrakeCollabError:
            pass


def _edit(data: bytes, edits) -> bytearray:
    out = bytearray(data)
    for at, value in edits:
        out[at] = value
    return out


def test_a_marker_speed_spike_is_named_and_can_be_despiked(tmp_path):
    positions = positions_mm()
    positions[10:12, 1, 2] += 200.0  # two frames 20 cm off: 20 m/s out and back
    path = write_c3d(tmp_path / "s.c3d", positions)
    with pytest.warns(
        PlausibilityWarning,
        match=r"the robot wrist \('RWRI'\) moves faster than 5 m/s.*frames 10–11 \(t = 0.1–0.11",
    ):
        load_demo(path, human="LWRI", robot="RWRI")
    with pytest.warns(PlausibilityWarning, match=r"despiked: the robot wrist \('RWRI'\)"):
        fixed = load_demo(path, human="LWRI", robot="RWRI", despike=True)
    np.testing.assert_allclose(fixed.robot.positions, positions_mm()[:, 1] / 1e3, atol=1e-6)
