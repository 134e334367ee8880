"""Scenario YAML: round trip through yaml_load_typed, defaults, errors that name the file."""

from __future__ import annotations

import numpy as np
import pytest

from drake_collab import ConfigError, CostWeights, PlacementBounds
from drake_collab.config import BoundsConfig, Scenario, ToolOffset, load_scenario, save_scenario


def test_round_trip_and_partial_files(tmp_path):
    scenario = Scenario(weights=CostWeights(human=3.5, human_term="density"), restarts=4,
                        bounds=BoundsConfig(x=[-1.0, 2.0]), tool_offset=ToolOffset(xyz=[0, 0, 0.1]))
    path = save_scenario(scenario, tmp_path / "s.yaml")
    assert load_scenario(path) == scenario
    partial = tmp_path / "partial.yaml"
    partial.write_text("weights: {human: 7.0}\nz_offset: 0.05\n")
    loaded = load_scenario(partial)
    assert loaded.weights.human == 7.0
    assert loaded.weights.accuracy == CostWeights().accuracy  # untouched defaults
    assert loaded.z_offset == 0.05 and loaded.bounds is None


def test_optimize_kwargs_build_the_library_objects():
    kwargs = Scenario(bounds=BoundsConfig(yaw=[-1.0, 1.0]),
                      tool_offset=ToolOffset(xyz=[0.0, 0.0, 0.1], rpy=[0.0, np.pi / 2, 0.0])
                      ).optimize_kwargs()
    assert kwargs["bounds"] == PlacementBounds(yaw=(-1.0, 1.0))
    assert not kwargs["bounds"].yaw_is_free
    X = kwargs["tool_offset"]
    np.testing.assert_allclose(X.translation(), [0, 0, 0.1])
    np.testing.assert_allclose(X.rotation().matrix() @ [0, 0, 1], [1, 0, 0], atol=1e-12)


def test_save_refuses_to_overwrite(tmp_path):
    path = save_scenario(Scenario(), tmp_path / "s.yaml")
    with pytest.raises(ConfigError, match="exists"):
        save_scenario(Scenario(restarts=2), path)
    assert load_scenario(path).restarts == Scenario().restarts


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("weights: {acuracy: 1.0}\n", "acuracy"),
        ("bounds: {x: [1.0, -1.0]}\n", "lo < hi"),
        ("method: fastest\n", "method"),
        ("weights: {human_term: linear}\n", "human_term"),
        ("ik: {mode: hard}\n", "mode"),
        ("descent: {direction: newton}\n", "direction"),
        ("tool_offset: {xyz: [0.0, 0.1]}\n", "tool_offset"),
    ],
)
def test_bad_values_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(path)
    assert "bad.yaml" in str(info.value)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario("/nonexistent/scenario.yaml")


def test_search_settings_reach_optimize_placement(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("keyframes: null\nrefine: 1\nworkers: 1\nx_center: [0.1, 0.0, 0.4]\n")
    kwargs = load_scenario(path).optimize_kwargs()
    assert kwargs["keyframes"] is None and kwargs["refine"] == 1 and kwargs["workers"] == 1
    assert kwargs["x_center"] == [0.1, 0.0, 0.4]
    bad = tmp_path / "bad.yaml"
    bad.write_text("workers: 0\n")
    with pytest.raises(ConfigError, match="workers"):
        load_scenario(bad)


def test_the_documented_example_loads(tmp_path):
    import textwrap

    import drake_collab.config as config

    path = tmp_path / "example.yaml"
    path.write_text(textwrap.dedent(config.__doc__.split("::")[1]))
    scenario = load_scenario(path)
    assert scenario.bounds.to_bounds().yaw_is_free
    assert scenario.tool_offset.xyz == [0.0, 0.0, 0.05]
