"""Settings files read strictly: no key twice, no absurd nesting, an empty file is the defaults."""

from __future__ import annotations

import os

import pytest

from drake_collab import Cell, ConfigError, Scenario, load_scenario
from drake_collab.schema.scenario import MAX_YAML_DEPTH, load_typed_yaml


def write(tmp_path, text, name="scenario.yaml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_key_given_twice_is_refused_with_both_lines(tmp_path):
    # A YAML reader keeps the last one silently: `restarts: 1` would have been lost.
    path = write(tmp_path, "restarts: 1\nseed: 3\nrestarts: 2\n")
    with pytest.raises(ConfigError, match=r"scenario\.yaml: key 'restarts' appears twice, on lines "
                                          r"1 and 3"):  # fmt: skip
        load_scenario(path)


@pytest.mark.parametrize(
    "text, key, inside, lines",
    [
        ("batch:\n  tolerance: 1.0e-6\n  max_iterations: 5\n  tolerance: 1.0e-5\n",
         "tolerance", "batch", "2 and 4"),
        ("weights: {accuracy: 1.0, human: 2.0, accuracy: 3.0}\n", "accuracy", "weights", "1 and 1"),
        ("cell:\n  tables:\n  - {center: [0, 1], size: [1, 1]}\n  - center: [1, 1]\n"
         "    height: 0.7\n    center: [2, 2]\n", "center", r"cell\.tables\[1\]", "4 and 6"),
    ],
)  # fmt: skip
def test_a_key_given_twice_at_any_depth_is_named_with_where_it_is(text, key, inside, lines):
    with pytest.raises(ConfigError, match=rf"key '{key}' \(in '{inside}'\) appears twice, on "
                                          rf"lines {lines}"):  # fmt: skip
        Scenario.from_yaml(text, source="s.yaml")


def test_equal_keys_in_different_mappings_are_fine():
    text = "batch: {tolerance: 1.0e-6}\nik: {tolerance: 0.001}\n"
    with pytest.raises(ConfigError) as err:  # `ik` has no `tolerance`: Drake says so, not us
        Scenario.from_yaml(text)
    assert "appears twice" not in str(err.value)
    scenario = Scenario.from_yaml("cell:\n  tables:\n  - {center: [0, 1]}\n  - {center: [1, 2]}\n")
    assert [t.center for t in scenario.cell.tables] == [[0.0, 1.0], [1.0, 2.0]]


def test_a_file_nested_thousands_deep_is_refused_not_a_recursion_error(tmp_path):
    path = write(tmp_path, "starts: " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match=rf"scenario\.yaml, line 1: nested more than "
                                          rf"{MAX_YAML_DEPTH} levels deep"):  # fmt: skip
        load_scenario(path)
    deep_map = "".join("  " * i + f"k{i}:\n" for i in range(3000))
    with pytest.raises(ConfigError, match="nested more than"):
        Scenario.from_yaml(deep_map)


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n# and another\n", "---\n", "~\n"])
def test_an_empty_or_comment_only_file_is_the_default_scenario(tmp_path, text):
    # The docs say every field is optional; Drake's reader fails on "no document at all".
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.to_yaml() == Scenario().to_yaml()
    cell = load_typed_yaml(write(tmp_path, text, "cell.yaml"), Cell, what="cell file")
    assert cell == Cell()


def test_a_scenario_that_is_a_symlink_loop_says_so(tmp_path):
    path = tmp_path / "loop.yaml"
    os.symlink(path, path)
    with pytest.raises(ConfigError, match=r"loop\.yaml: not a readable scenario file: a symlink "
                                          r"loop"):  # fmt: skip
        load_scenario(path)


def test_an_empty_sweep_file_says_what_it_lacks(tmp_path):
    from drake_collab.sweep import load_sweep

    with pytest.raises(ConfigError, match=r"sweep\.yaml: the sweep has no jobs") as err:
        load_sweep(write(tmp_path, "# to do\n", "sweep.yaml"))
    assert "NoneType" not in str(err.value)
