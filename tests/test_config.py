"""Scenario: the one typed problem description, its YAML files, errors that name the file."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab import Cell, ConfigError, CostWeights, Placement, PlacementBounds
from drake_collab.schema.scenario import BoundsConfig, Scenario, load_scenario, save_scenario


def test_round_trip_and_partial_files(tmp_path):
    scenario = Scenario(
        weights=CostWeights(human=3.5, human_term="density"),
        restarts=4,
        bounds=BoundsConfig(x=[-1.0, 2.0]),
        tool_offset=Transform(RigidTransform([0.0, 0.0, 0.1])),
    )
    path = save_scenario(scenario, tmp_path / "s.yaml")
    loaded = load_scenario(path)
    assert loaded.to_yaml() == scenario.to_yaml()
    assert loaded.weights == scenario.weights and loaded.bounds == scenario.bounds
    partial = tmp_path / "partial.yaml"
    partial.write_text("weights: {human: 7.0}\nz_offset: 0.05\n")
    loaded = load_scenario(partial)
    assert loaded.weights.human == 7.0
    assert loaded.weights.accuracy == CostWeights().accuracy  # untouched defaults
    assert loaded.z_offset == 0.05 and loaded.bounds is None
    assert loaded.robot is not None and loaded.robot.name == "iiwa14"


def test_conversions_build_the_library_objects():
    X = RigidTransform(RollPitchYaw(0.0, np.pi / 2, 0.0), [0.0, 0.0, 0.1])
    scenario = Scenario(bounds=BoundsConfig(yaw=[-1.0, 1.0]), tool_offset=Transform(X))
    bounds = scenario.placement_bounds()
    assert bounds == PlacementBounds(yaw=(-1.0, 1.0))
    assert not bounds.yaw_is_free
    back = scenario.tool_offset_transform()
    np.testing.assert_allclose(back.translation(), [0, 0, 0.1])
    np.testing.assert_allclose(back.rotation().matrix() @ [0, 0, 1], [1, 0, 0], atol=1e-12)


def test_canonical_form_is_a_fixed_point_of_the_yaml_trip():
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.01, 0.02, 0.03])
    once = Scenario(tool_offset=Transform(X), z_offset=1 / 3, x_center=[0.1, 0.2, 1 / 7])
    canonical = once.canonical()
    assert canonical.to_yaml() == canonical.canonical().to_yaml()
    assert canonical.z_offset == 1 / 3 and canonical.x_center[2] == 1 / 7  # floats exactly
    np.testing.assert_allclose(
        canonical.tool_offset_transform().GetAsMatrix4(), X.GetAsMatrix4(), atol=1e-15
    )


def test_save_refuses_to_overwrite(tmp_path):
    path = save_scenario(Scenario(), tmp_path / "s.yaml")
    with pytest.raises(ConfigError, match="exists"):
        save_scenario(Scenario(restarts=2), path)
    assert load_scenario(path).restarts == Scenario().restarts
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.yaml"]  # no temporary left


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("weights: {acuracy: 1.0}\n", "acuracy"),
        ("bounds: {x: [1.0, -1.0]}\n", "lo < hi"),
        ("method: fastest\n", "method"),
        ("weights: {human_term: linear}\n", "human_term"),
        ("ik: {mode: hard}\n", "mode"),
        ("descent: {direction: newton}\n", "direction"),
        ("tool_offset: {translation: [0.0, 0.1]}\n", "translation"),
        ("seed: -1\n", "seed"),
        ("restarts: 0\n", "restarts"),
        ("restarts: many\n", "restarts"),
        ("weights: null\n", "weights"),
        ("weights: [1, 2]\n", "weights"),
        ("restarts: [8\n", "valid"),  # a YAML syntax error
        ("batch: {max_iterations: 0}\n", "max_iterations"),
        ("robot: {name: ur5}\n", "ur5"),
        ("x_center: [0.0, 0.0]\n", "x_center"),
        ("- 1\n- 2\n", "valid"),  # a list, not a mapping
    ],
)
def test_bad_values_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message) as info:
        load_scenario(path)
    assert "bad.yaml" in str(info.value)


def test_a_binary_file_is_named_as_such(tmp_path):
    path = tmp_path / "scenario.yaml"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(ConfigError, match="scenario.yaml"):
        load_scenario(path)


def test_missing_file():
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario("/nonexistent/scenario.yaml")


def test_search_settings_load(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("keyframes: null\nrefine: 1\nworkers: 1\nx_center: [0.1, 0.0, 0.4]\n")
    scenario = load_scenario(path)
    assert scenario.keyframes is None and scenario.refine == 1 and scenario.workers == 1
    assert scenario.x_center == [0.1, 0.0, 0.4]
    bad = tmp_path / "bad.yaml"
    bad.write_text("workers: 0\n")
    with pytest.raises(ConfigError, match="workers"):
        load_scenario(bad)


def test_pruning_loads_and_is_checked(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("prune_at: [3, 9]\n")
    assert load_scenario(path).prune_at == [3, 9]
    assert Scenario.from_yaml(Scenario(prune_at=[]).to_yaml()).prune_at == []
    assert Scenario().prune_at == []  # every restart descends unless asked
    assert Scenario().stage_starts == "both"
    assert Scenario.from_yaml(Scenario(stage_starts="cold").to_yaml()).stage_starts == "cold"
    with pytest.raises(
        ConfigError, match=r"stage_starts must be one of \('warm', 'cold', 'both'\), got 'hot'"
    ):
        Scenario(stage_starts="hot").validate()
    for bad in ([5, 5], [0], [15, 5], [2.5]):
        with pytest.raises(ConfigError, match="prune_at must be a list of increasing"):
            Scenario(prune_at=bad).validate()


def test_overrides_know_the_fields():
    assert Scenario().with_overrides(restarts=3).restarts == 3
    with pytest.raises(ConfigError, match="restart"):
        Scenario().with_overrides(restart=3)


def test_the_documented_example_loads(tmp_path):
    import drake_collab.schema.scenario as config

    path = tmp_path / "example.yaml"
    path.write_text(textwrap.dedent(config.__doc__.split("::")[1]))
    scenario = load_scenario(path)
    assert scenario.bounds.to_bounds().yaw_is_free
    X = scenario.tool_offset_transform()
    np.testing.assert_allclose(X.translation(), [0.0, 0.0, 0.05])
    np.testing.assert_allclose(X.rotation().ToRollPitchYaw().yaw_angle(), math.pi / 2)
    assert scenario.cell is not None and len(scenario.cell.tables) == 1


def test_no_keyframes_survives_the_trip_through_yaml():
    # Drake's writer leaves None out; read back, that would be the default 40.
    scenario = Scenario(keyframes=None)
    assert Scenario.from_yaml(scenario.to_yaml()).keyframes is None
    assert scenario.canonical().keyframes is None
    assert Scenario().canonical().keyframes == 40


def test_overrides_are_scenario_fields_checked_by_name():
    from drake_collab import Scenario

    base = Scenario(restarts=3, seed=2)
    assert base.with_overrides(restarts=5).restarts == 5
    # None keeps the scenario's value (an optional argument passed through) ...
    assert base.with_overrides(restarts=None, seed=None).restarts == 3
    # ... except keyframes, where None means no keyframe stage.
    assert base.with_overrides(keyframes=None).keyframes is None
    # The earlier keyword names of two fields, and values in the caller's types.
    from drake_collab import IkConfig, PlacementBounds

    assert base.with_overrides(ik_config=IkConfig(mode="soft")).ik.mode == "soft"
    bounds = PlacementBounds(x=(-1.0, 1.0), y=(-0.5, 0.5), yaw=(-1.0, 1.0))
    assert base.with_overrides(bounds=bounds).placement_bounds() == bounds
    assert base.with_overrides(starts=[Placement(0.1, 0.2, 0.3)]).starts == [[0.1, 0.2, 0.3]]
    assert base.with_overrides(seed=np.int64(7)).seed == 7
    with pytest.raises(ConfigError, match=r"no field 'restart' \(did you mean 'restarts'\?\)"):
        base.with_overrides(restart=2)
    with pytest.raises(ConfigError, match="given twice"):
        base.with_overrides(ik=IkConfig(mode="soft"), ik_config=IkConfig(mode="soft"))
    # A None alias is no second value, in either order.
    soft = IkConfig(mode="soft", position_weight=7.0)
    assert base.with_overrides(ik=soft, ik_config=None).ik.position_weight == 7.0
    assert base.with_overrides(ik_config=None, ik=soft).ik.position_weight == 7.0


def test_optimize_placement_names_an_unknown_override(iiwa):
    from drake_collab import HumanWorkspaceModel, optimize_placement, synthetic

    demo = synthetic.handover(seed=0)
    model = HumanWorkspaceModel(n_components=1, random_state=0)
    model.fit(synthetic.workspace_recording(Cell.table_left(), num_points=100, seed=0))
    with pytest.raises(ConfigError, match="no field 'max_iteration'"):
        optimize_placement(demo, model, robot=iiwa, max_iteration=3)


def test_a_robot_source_as_robot_sets_the_scenarios_robot(iiwa):
    from drake_collab import HumanWorkspaceModel, RobotSource, optimize_placement, synthetic

    demo = synthetic.handover(seed=0)
    demo = demo.resample_at(np.linspace(demo.times[0], demo.times[-1], 4))
    model = HumanWorkspaceModel(n_components=1, random_state=0)
    model.fit(synthetic.workspace_recording(Cell.table_left(), num_points=100, seed=0))
    result = optimize_placement(
        demo, model, robot=RobotSource(name="lwr4"), restarts=1, max_iterations=0,
        keyframes=None, workers=1, progress=False,
    )  # fmt: skip
    assert result.scenario.robot.name == "lwr4" and result.robot_name == "lwr4"
