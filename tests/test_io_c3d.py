"""C3D through ezc3d: units, occlusions, selection; files written with ezc3d itself."""

import sys

import numpy as np
import pytest

from drake_collab import DataFormatError, GapTooLongError, InvalidInputError
from drake_collab.io import load_c3d, load_demo

RATE = 100.0
N = 30


def positions_mm():
    """Two markers moving linearly (mm): (N, 2, 3)."""
    t = np.arange(N) / RATE
    a = np.column_stack([100 + 500 * t, 200 - 100 * t, 1000 + 0 * t])
    b = np.column_stack([-300 + 0 * t, 50 + 200 * t, 900 + 100 * t])
    return np.stack([a, b], axis=1)


def write_c3d(path, *, units="mm", scale=1.0, occluded=(), nan_frames=()):
    ezc3d = pytest.importorskip("ezc3d", reason="ezc3d (optional extra 'c3d') is not installed")
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = ("LWRI", "RWRI")
    c3d["parameters"]["POINT"]["UNITS"]["value"] = [units]
    pts = np.ones((4, 2, N))
    pts[:3] = np.transpose(positions_mm(), (2, 1, 0)) * scale
    residuals = np.zeros((1, 2, N))
    for k in occluded:
        residuals[0, 1, k] = -1.0  # invalid point
    for k in nan_frames:
        pts[:3, 0, k] = np.nan
    c3d["data"]["points"] = pts
    c3d["data"]["meta_points"]["residuals"] = residuals
    c3d.write(str(path))
    return path


def test_millimetres_become_metres(tmp_path):
    markers = load_c3d(write_c3d(tmp_path / "a.c3d"))
    assert sorted(markers) == ["LWRI", "RWRI"]
    lwri = markers["LWRI"]
    assert not lwri.has_orientation
    np.testing.assert_allclose(lwri.times, np.arange(N) / RATE, atol=1e-12)
    np.testing.assert_allclose(lwri.positions, positions_mm()[:, 0] / 1000.0, atol=1e-6)


def test_metre_files_are_not_scaled(tmp_path):
    lwri = load_c3d(write_c3d(tmp_path / "m.c3d", units="m", scale=1e-3), markers="LWRI")["LWRI"]
    np.testing.assert_allclose(lwri.positions, positions_mm()[:, 0] / 1000.0, atol=1e-6)


def test_invalid_points_are_dropped_and_filled(tmp_path):
    path = write_c3d(tmp_path / "g.c3d", occluded=range(10, 15), nan_frames=(20, 21))
    markers = load_c3d(path, max_gap=0.1)
    for k, name in enumerate(["LWRI", "RWRI"]):
        np.testing.assert_allclose(markers[name].times, np.arange(N) / RATE, atol=1e-12)
        # The motion is linear, so the fill reproduces the hidden frames.
        np.testing.assert_allclose(markers[name].positions, positions_mm()[:, k] / 1e3, atol=1e-6)
    with pytest.raises(GapTooLongError, match=r"marker 'RWRI'.*t=0\.09 s to t=0\.15 s"):
        load_c3d(path, max_gap=0.03)


def test_y_up_conversion(tmp_path):
    z_up = load_c3d(write_c3d(tmp_path / "a.c3d"))["LWRI"].positions
    y_up = load_c3d(tmp_path / "a.c3d", y_up=True)["LWRI"].positions
    np.testing.assert_allclose(y_up, np.column_stack([z_up[:, 0], -z_up[:, 2], z_up[:, 1]]))


def test_unknown_marker_and_unit(tmp_path):
    path = write_c3d(tmp_path / "a.c3d")
    with pytest.raises(InvalidInputError, match=r"no marker named \['NOSE'\].*LWRI"):
        load_c3d(path, markers=["NOSE"])
    with pytest.raises(DataFormatError, match="POINT:UNITS 'furlong'"):
        load_c3d(write_c3d(tmp_path / "u.c3d", units="furlong"))


def test_load_demo_from_two_markers(tmp_path):
    demo = load_demo(write_c3d(tmp_path / "d.c3d"), human="LWRI", robot="RWRI")
    assert demo.num_frames == N and demo.name == "d"
    np.testing.assert_allclose(demo.robot.positions, positions_mm()[:, 1] / 1e3, atol=1e-6)


def test_missing_ezc3d_says_how_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ezc3d", None)  # makes `import ezc3d` fail
    with pytest.raises(ImportError, match=r"pip install drake-collab\[c3d\]"):
        load_c3d(tmp_path / "any.c3d")
