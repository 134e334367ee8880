"""PlacementResult.metadata is a RunMetadata: its JSON round trip, old files, unknown keys."""

from __future__ import annotations

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest

from drake_collab import (
    CollaborativeDemo,
    DataFormatError,
    HumanWorkspaceModel,
    PlacementResult,
    Trajectory,
    optimize_placement,
)
from drake_collab.results.metadata import RunMetadata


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
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = optimize_placement(
            demo, model, robot=iiwa, restarts=1, max_iterations=2, workers=1, progress=False
        )
    return result.save(tmp_path_factory.mktemp("metadata") / "r.npz")


def _with_metadata(saved, tmp_path, metadata: object):
    """``saved`` with its JSON record's metadata replaced, as another writer would leave it."""
    with np.load(saved, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["metadata"] = metadata
    arrays["meta"] = np.array(json.dumps(meta))
    path = tmp_path / "edited.npz"
    np.savez(path, **arrays)
    return path


def _raw_metadata(path) -> object:
    with np.load(path, allow_pickle=False) as data:
        return json.loads(str(data["meta"]))["metadata"]


def test_the_optimiser_fills_it_and_the_file_holds_the_same_json_as_before(saved):
    result = PlacementResult.load(saved)
    assert isinstance(result.metadata, RunMetadata)
    assert result.metadata.workers == 1 and result.metadata.joint_margin_relaxed is not None
    assert result.metadata.multi_take is None and result.metadata.sweep is None
    # The keys a result always wrote, in the order it wrote them.
    raw = _raw_metadata(saved)
    assert list(raw) == ["workers", "joint_margin_relaxed"]
    assert raw == result.metadata.to_json()
    # Read as a mapping, as the bare dict was.
    assert result.metadata["workers"] == 1 and result.metadata.get("sweep") is None
    assert dict(result.metadata) == raw and "sweep" not in result.metadata


def test_json_round_trip_with_every_key(saved, tmp_path):
    full = RunMetadata(
        workers=2,
        joint_margin_relaxed=True,
        multi_take={"index": 0, "count": 2, "cost": {"total": 1.0}, "best_restart": 0},
        sweep={"format": "drake_collab.sweep/1", "job": "a", "row": {"name": "a"}},
    )
    assert RunMetadata.from_json(full.to_json()) == full
    assert RunMetadata.from_json(json.loads(json.dumps(full.to_json()))) == full
    assert list(full.to_json()) == ["workers", "joint_margin_relaxed", "multi_take", "sweep"]
    assert RunMetadata().to_json() == {} and RunMetadata.from_json({}) == RunMetadata()
    result = replace(PlacementResult.load(saved), metadata=full)
    again = PlacementResult.load(result.save(tmp_path / "full.npz"))
    assert again.metadata == full


def test_an_old_file_with_a_plain_dict_loads(saved, tmp_path):
    # What an older drake_collab wrote for a sweep's job: the same keys, a plain object.
    old = {"workers": 1, "joint_margin_relaxed": False, "sweep": {"job": "take0", "row": {}}}
    result = PlacementResult.load(_with_metadata(saved, tmp_path, old))
    assert result.metadata == RunMetadata(
        workers=1, joint_margin_relaxed=False, sweep={"job": "take0", "row": {}}
    )
    assert result.metadata.to_json() == old


def test_a_plain_mapping_given_to_the_constructor_is_read_as_json(saved):
    result = PlacementResult.load(saved)
    built = replace(result, metadata={"workers": 3})
    assert built.metadata == RunMetadata(workers=3)


@pytest.mark.parametrize(
    ("metadata", "message"),
    [
        ({"workers": 1, "colour": "red"}, r"unknown keys \['colour'\]"),
        ({"workers": "1"}, "'metadata.workers' must be an integer"),
        ({"workers": True}, "'metadata.workers' must be an integer"),
        ({"joint_margin_relaxed": 1}, "'metadata.joint_margin_relaxed' must be true or false"),
        ({"sweep": [1, 2]}, "'metadata.sweep' must be a JSON object"),
        ([1, 2], "'metadata' must be a JSON object"),
    ],
)
def test_unknown_keys_and_bad_values_are_refused_naming_the_file(
    saved, tmp_path, metadata, message
):
    with pytest.raises(DataFormatError, match=message) as info:
        PlacementResult.load(_with_metadata(saved, tmp_path, metadata))
    assert "edited.npz" in str(info.value)
