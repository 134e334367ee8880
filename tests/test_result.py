"""PlacementResult files: every damage is a DataFormatError naming the file and the entry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from drake_collab import (
    CollaborativeDemo,
    DataFormatError,
    HumanWorkspaceModel,
    InvalidInputError,
    PlacementResult,
    Trajectory,
    optimize_placement,
)


@pytest.fixture(scope="module")
def saved(tmp_path_factory, iiwa):
    times = np.linspace(0.0, 1.0, 6)
    robot_part = Trajectory(times, np.c_[0.5 + 0.05 * times, 0.1 * times, 0.9 + 0 * times])
    human_part = Trajectory(times, np.c_[1.1 - 0.2 * times, 0.1 * times, 1.0 + 0 * times])
    demo = CollaborativeDemo(human_part, robot_part, name="tiny")
    rng = np.random.default_rng(0)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        rng.normal([1.1, 0.0, 1.0], 0.05, size=(200, 3))
    )
    result = optimize_placement(demo, model, robot=iiwa, restarts=2, max_iterations=3, workers=1,
                                progress=False)  # fmt: skip
    return result.save(tmp_path_factory.mktemp("result") / "r.npz")


def _entries(path):
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _damaged(saved, tmp_path, **changes):
    arrays = _entries(saved)
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    path = tmp_path / "damaged.npz"
    np.savez(path, **arrays)
    return path


def _meta(saved, **changes):
    meta = json.loads(str(_entries(saved)["meta"]))
    for key, value in changes.items():
        if value is None:
            del meta[key]
        else:
            meta[key] = value
    return np.array(json.dumps(meta))


def test_a_good_file_loads_with_its_scenario(saved):
    result = PlacementResult.load(saved)
    assert result.scenario is not None and result.scenario.restarts == 2
    assert result.q.shape == (6, 7) and len(result.history) == 2


def test_an_empty_or_truncated_file(saved, tmp_path):
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(DataFormatError, match="empty.npz"):
        PlacementResult.load(empty)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(saved.read_bytes()[:300])
    with pytest.raises(DataFormatError, match="cut.npz"):
        PlacementResult.load(cut)
    with pytest.raises(InvalidInputError, match="no such result"):
        PlacementResult.load(tmp_path / "missing.npz")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"meta": np.array("{not json")}, "not valid JSON"),
        ({"meta": np.array("[1, 2]")}, "JSON object"),
        ({"meta": np.arange(3.0)}, "meta"),
        ({"q": None}, "'q' is missing"),
        ({"q": np.zeros((6, 3))}, "'q' must have shape"),
        ({"q": np.full((6, 7), np.nan)}, "NaN"),
        ({"q": np.full((6, 7), 1e200)}, r"'q': frame 0, joint 0 is 1e\+200 rad"),
        ({"orientation_error": np.full(6, np.inf)}, "orientation_error"),
        ({"clearance": np.full(6, np.nan)}, "'clearance' holds NaN"),
        ({"robot_p": np.full((6, 3), 1e200)}, r"'robot_p': frame 0 is at \[1e\+200, "),
        ({"times": np.array("0, 1, 2")}, "'times'"),
        ({"velocity_limits": np.zeros(7)}, "velocity_limits"),
        ({"lower_limits": np.full(7, 5.0)}, "lower <= upper"),
        ({"reachable": np.ones(6)}, "reachable"),
        ({"scenario": np.array("weights: {accuracy: -1.0}")}, "accuracy"),
        ({"history_theta": np.zeros((2, 3))}, "history_theta"),
    ],
)
def test_damaged_entries_name_the_entry(saved, tmp_path, change, message):
    path = _damaged(saved, tmp_path, **change)
    with pytest.raises(DataFormatError, match=message) as info:
        PlacementResult.load(path)
    assert "damaged.npz" in str(info.value)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"best_restart": 7}, "out of range"),
        ({"best_restart": "0"}, "best_restart"),
        ({"joint_names": None}, "joint_names"),
        ({"theta": [0.0, 1.0]}, "theta"),
        ({"cost": {"total": 1.0}}, "cost"),
        ({"format": "something/else"}, "unknown result format"),
        ({"stop_reasons": ["a", "b", "c"], "coarse_iterates": [0, 0, 0]}, "restart 2"),
    ],
)
def test_damaged_records_name_the_field(saved, tmp_path, change, message):
    path = _damaged(saved, tmp_path, meta=_meta(saved, **change))
    with pytest.raises(DataFormatError, match=message):
        PlacementResult.load(path)


def test_save_never_overwrites_or_leaves_a_temporary(saved, tmp_path):
    result = PlacementResult.load(saved)
    path = result.save(tmp_path / "copy.npz")
    with pytest.raises(InvalidInputError, match="exists"):
        result.save(path)
    result.save(path, overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.npz"]
    with pytest.raises(InvalidInputError, match=".npz"):
        result.save(tmp_path / "r.json")


def test_retime_needs_a_robot_not_its_name(saved):
    result = PlacementResult.load(saved)
    with pytest.raises(InvalidInputError, match=r"got the name 'iiwa14': load it with "
                                                r"load_robot\('iiwa14'\)"):  # fmt: skip
        result.retime(robot="iiwa14")
