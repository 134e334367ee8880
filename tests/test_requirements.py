"""Requirements are constraints, met in their stated order, and every unmet one is said.

Known answers of the measures, the records' files, the lexicographic order,
the repair phases' shortfall terms against finite differences, and scenes
where two requirements conflict (built with Drake directly, as an outsider
would: tests/test_acceptance.py's handover), where the higher one must hold
and the lower one be reported.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from test_acceptance import _outsider_handover
from test_cost_terms import _problem

from drake_collab import (
    CollaborativeDemo,
    DataFormatError,
    HumanWorkspaceModel,
    PlacementCost,
    PlacementResult,
    PlacementWarning,
    Trajectory,
    optimize_placement,
)
from drake_collab.cost.shortfall import JointMarginShortfall, JointStepShortfall, TimingShortfall
from drake_collab.requirements import (
    LEVELS,
    REQUIREMENTS,
    Measurements,
    Requirements,
    level_of,
    measure_requirements,
)
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.search.descent import finite_difference_gradient
from drake_collab.search.roles import RoleResult, ranking_reason

WEIGHTED = RequirementsConfig(constrained=False)
FAST = dict(restarts=2, seed=0, max_iterations=25, workers=1, progress=False)


def _measurements(**changes) -> Measurements:
    n = 5
    base = dict(
        reached=np.ones(n, bool),
        position_error=np.full(n, 2e-4),
        orientation_error=np.full(n, 1e-3),
        position_tolerance=1e-3,
        orientation_tolerance=np.deg2rad(1.0),
        joint_margin=np.full((n, 2), np.deg2rad(30.0)),
        joint_names=("a", "b"),
        required_margin=np.deg2rad(10.0),
        cell=np.full(n, 0.2),
        self_collision=np.full(n, 0.05),
        partner=np.full(n, 0.3),
        cell_margin=0.05,
        partner_margin=0.10,
        comfort=1.0,
        comfort_limit=2.0,
        speed_ratio=np.full((n - 1, 2), 0.5),
        max_slowdown=1.5,
        times=0.1 * np.arange(n),
    )
    base.update(changes)
    return Measurements(**base)


def test_every_requirement_is_measured_in_its_units_with_its_worst_frames():
    good = measure_requirements(_measurements())
    assert [r.name for r in good] == [name for name, _ in REQUIREMENTS]
    assert good.feasible and good.levels_met == len(LEVELS) and not good.unmet
    cell = np.array([0.2, 0.03, 0.2, 0.01, 0.2])
    margin = np.full((5, 2), np.deg2rad(30.0))
    margin[2, 1] = np.deg2rad(4.0)
    speed = np.full((4, 2), 0.5)
    speed[3, 0] = 4.0  # the last segment needs 4× its duration: (3 + 4) / 4 = 1.75×
    bad = measure_requirements(
        _measurements(
            reached=np.array([True, False, True, True, False]),
            position_error=np.array([2e-4, 3e-3, 2e-4, 2e-4, 9e-3]),
            cell=cell,
            joint_margin=margin,
            comfort=2.5,
            speed_ratio=speed,
        )
    )
    reach = bad["reach"]
    assert (reach.achieved, reach.required, reach.shortfall) == (3.0, 5.0, 2.0)
    assert reach.frames == (4, 1)  # the worst first
    assert reach.excess == pytest.approx((3e-3 - 1e-3) + (9e-3 - 1e-3))
    clearance = bad["cell clearance"]
    assert clearance.achieved == pytest.approx(0.01) and clearance.frames == (3, 1)
    assert clearance.shortfall == pytest.approx(0.04) and not clearance.met
    joints = bad["joint margin"]
    assert joints.achieved == pytest.approx(4.0) and joints.shortfall == pytest.approx(6.0)
    assert joints.frames == (2,) and "b (frame 2)" in joints.worst
    assert bad["human comfort"].shortfall == pytest.approx(0.5)
    timing = bad["timing"]
    assert timing.achieved == pytest.approx(1.75) and timing.frames == (3,)
    assert timing.shortfall == pytest.approx(0.25) and "frames 3–4" in timing.worst
    assert bad["self-collision"].met and bad["partner clearance"].met
    assert bad.levels_met == 0
    assert bad.shortfalls() == pytest.approx((2.0, 0.04, 6.0, 0.5, 0.25))
    assert "NOT met at 2 frames (3, 1)" in clearance.describe()


def test_an_unmet_timing_says_what_the_demonstration_asked_where_the_arm_cannot_follow():
    speed = np.full((4, 2), 0.5)
    speed[1, 1] = 6.0  # segment 1 needs 6× its duration: (3 + 6) / 4 = 2.25×
    turn = np.deg2rad([30.0, 2050.0, 40.0, 60.0])  # [rad/s]
    timing = measure_requirements(
        _measurements(speed_ratio=speed, wrist_speed=np.array([0.1, 0.9, 0.2, 0.1]),
                      wrist_turn=turn)
    )["timing"]  # fmt: skip
    assert not timing.met and timing.frames == (1,)
    assert timing.worst == (
        "b at 600 % of its speed limit (frames 1–2, where the demonstration moves at "
        "0.9 m/s and turns at 2050°/s)"
    )
    # The recording's fastest turn elsewhere is named too; met, nothing is added.
    turn[3] = np.deg2rad(3000.0)
    elsewhere = measure_requirements(
        _measurements(speed_ratio=speed, wrist_speed=None, wrist_turn=turn)
    )["timing"]
    assert elsewhere.worst.endswith(
        "(frames 1–2, where the demonstration turns at 2050°/s; its fastest turn is 3000°/s "
        "(frames 3–4))"
    )
    met = measure_requirements(_measurements(wrist_speed=np.ones(4), wrist_turn=turn))["timing"]
    assert met.met and "demonstration" not in met.worst


def test_what_cannot_be_measured_counts_as_met_and_says_so():
    records = measure_requirements(_measurements(cell=None, partner=None, comfort=float("nan")))
    assert records.feasible
    assert not records["cell clearance"].measured
    assert "not measured (no cell)" in records["cell clearance"].describe()
    assert not records["human comfort"].measured


def test_a_higher_level_is_never_bought_off_by_a_lower_one():
    # One missed frame by a hair against a table crossed and the human far away.
    misses = measure_requirements(
        _measurements(reached=np.array([True, True, False, True, True]),
                      position_error=np.array([2e-4, 2e-4, 1.1e-3, 2e-4, 2e-4]))
    )  # fmt: skip
    unsafe = measure_requirements(_measurements(cell=np.full(5, -0.08), comfort=9.0))
    assert unsafe.key() < misses.key()
    worse_human = measure_requirements(_measurements(comfort=2.4))
    slow = measure_requirements(_measurements(speed_ratio=np.full((4, 2), 5.0)))
    assert slow.key() < worse_human.key()


def test_the_records_round_trip_through_json_and_damage_is_named():
    records = measure_requirements(_measurements(cell=np.array([0.2, 0.03, 0.2, 0.01, 0.2])))
    records = records.with_exists({"cell clearance": False, "reach": True})
    again = Requirements.from_json(json.loads(json.dumps(records.to_json())))
    assert list(again) == list(records)
    assert again["cell clearance"].exists is False and again["timing"].exists is None
    doc = records.to_json()
    doc[1]["met"] = "yes"
    with pytest.raises(DataFormatError, match="'cell clearance': 'met' must be true or false"):
        Requirements.from_json(doc)
    doc = records.to_json()
    doc[0]["name"] = "speed"
    with pytest.raises(DataFormatError, match="unknown requirement 'speed'"):
        Requirements.from_json(doc)
    with pytest.raises(DataFormatError, match="listed twice"):
        Requirements.from_json([records.to_json()[0]] * 2)


def test_the_config_refuses_what_is_not_a_requirement():
    from drake_collab import ConfigError

    with pytest.raises(ConfigError, match="max_slowdown must be a finite number >= 1"):
        RequirementsConfig(max_slowdown=0.5).validate()
    with pytest.raises(ConfigError, match="comfort_limit must be a finite number > 0"):
        RequirementsConfig(comfort_limit=0.0).validate()
    with pytest.raises(ConfigError, match="constrained must be true or false"):
        RequirementsConfig(constrained="yes").validate()  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"max_joint_step must be null or a finite number > 0"):
        RequirementsConfig(max_joint_step=0.0).validate()


def test_the_joint_step_bound_round_trips_through_a_scenario_file():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    from drake_collab import Scenario

    scenario = Scenario(requirements=RequirementsConfig(max_joint_step=0.2))
    loaded = yaml_load_typed(schema=Scenario, data=yaml_dump_typed(scenario))
    assert loaded.requirements.max_joint_step == 0.2
    default = yaml_load_typed(schema=Scenario, data="requirements: {joint_margin: 0.1}")
    assert default.requirements.max_joint_step is None


def test_the_joint_step_is_reported_and_required_only_where_asked():
    steps = np.full((4, 2), np.deg2rad(5.0))
    steps[2, 1] = np.deg2rad(14.0)  # frames 2–3, joint b
    steps[0, 0] = np.deg2rad(12.0)  # frames 0–1, joint a
    free = measure_requirements(_measurements(joint_step=steps))["joint step"]
    assert free.met and not free.measured and free.achieved == pytest.approx(14.0)
    assert free.describe() == "joint step: not required (largest 14.0°, b (frames 2–3))"
    bound = measure_requirements(_measurements(joint_step=steps, max_joint_step=np.deg2rad(10.0)))
    record = bound["joint step"]
    assert not record.met and record.measured and record.level == level_of("joint margin")
    assert record.frames == (2, 0)  # the segments beyond 10°, worst first
    assert record.shortfall == pytest.approx(4.0) and record.excess == pytest.approx(6.0)
    assert "joint step: 14.0° (required ≤ 10.0°), worst b (frames 2–3): NOT met" in (
        record.describe()
    )
    assert bound.levels_met == level_of("joint margin") - 1


@pytest.mark.parametrize("term", ["joints", "step", "timing"])
def test_the_repair_phases_shortfalls_have_exact_gradients(iiwa, term):
    demo, model = _problem(iiwa)
    shortfall = {
        "joints": lambda: JointMarginShortfall(iiwa, np.deg2rad(60.0), weight=10.0),
        "step": lambda: JointStepShortfall(0.002, weight=10.0),
        "timing": lambda: TimingShortfall(iiwa, 0.05, weight=10.0),
    }[term]()
    cost = PlacementCost(iiwa, demo, model, terms=[shortfall])
    theta = np.array([0.32, -0.22, 0.75])
    breakdown, grad = cost.evaluate_with_gradient(theta)
    assert breakdown[shortfall.name] > 0
    numeric, _ = finite_difference_gradient(
        lambda t: cost.evaluate_with_gradient(t)[0].total, theta, [1e-6, 1e-6, 1e-6]
    )
    np.testing.assert_allclose(grad, numeric, rtol=2e-4, atol=2e-3)


@pytest.fixture(scope="module")
def far_from_humans(iiwa):
    """Reach against the human: humans work 2.5 m beyond where the partner can stand."""
    demo, _, human_start = _outsider_handover(12)
    spot = np.random.default_rng(1).normal(human_start + [2.5, 0.0, 0.0], [0.08, 0.08, 0.04],
                                           size=(600, 3))  # fmt: skip
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(spot)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = optimize_placement(demo, model, robot=iiwa, **FAST)
    messages = [str(w.message) for w in caught if w.category is PlacementWarning]
    return result, messages, (demo, model)


def test_reach_holds_where_the_human_cannot_be_comfortable_and_that_is_said(far_from_humans):
    result, messages, _ = far_from_humans
    requirements = result.requirements
    assert requirements["reach"].met and result.reachable.all()
    assert result.position_error.max() <= 1e-3
    human = requirements["human comfort"]
    assert not human.met and human.achieved > 10.0 and human.exists is False
    assert not result.feasible and requirements.levels_met == 3
    (message,) = [m for m in messages if "'human comfort'" in m]
    assert "by 'outsider'" in message and "σ" in message
    assert "no placement found meets it together with the requirements above it" in message
    assert not any("out of reach" in m for m in messages)
    summary = result.summary().splitlines()
    assert summary[1].startswith("  requirements: 1 NOT met")
    assert "human comfort" in summary[8] and "NOT met" in summary[8]


def test_the_weighted_search_trades_reach_for_comfort(far_from_humans, iiwa):
    """The same problem, weights alone: the comfort wall buys frames off (what the order
    forbids), and the answer says the weighted search did not enforce them."""
    constrained, _, (demo, model) = far_from_humans
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        weighted = optimize_placement(demo, model, robot=iiwa, requirements=WEIGHTED, **FAST)
    assert not weighted.requirements["reach"].met
    assert weighted.requirements.key() > constrained.requirements.key()
    assert any("the weighted search does not enforce it" in str(w.message) for w in caught)


def test_a_take_out_of_reach_is_said_to_be_out_of_reach(iiwa):
    demo, model, _ = _outsider_handover(8)
    lifted = CollaborativeDemo(
        demo.human, Trajectory(demo.times, demo.robot.positions + [0.0, 0.0, 2.0]), name="lifted"
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = optimize_placement(lifted, model, robot=iiwa, check_plausible=False, **FAST)
    reach = result.requirements["reach"]
    assert not reach.met and reach.exists is False and reach.achieved < reach.required
    messages = [str(w.message) for w in caught]
    assert any("'reach' not met by 'lifted'" in m and "out of reach everywhere" in m
               for m in messages)  # fmt: skip
    # Below the first unmet level nothing is claimed either way.
    assert result.requirements["timing"].exists is None


def test_the_requirements_are_saved_with_the_result(far_from_humans, tmp_path):
    result, _, _ = far_from_humans
    loaded = PlacementResult.load(result.save(tmp_path / "r.npz"))
    assert list(loaded.requirements) == list(result.requirements)
    assert loaded.self_clearance is not None
    np.testing.assert_array_equal(loaded.self_clearance, result.self_clearance)
    # A file written before the records were: measured again from its arrays.
    measured = measure_requirements(result.measurements())
    assert [r.met for r in measured] == [r.met for r in result.requirements]


def test_roles_rank_on_the_requirements_and_say_why(far_from_humans, iiwa):
    far, _, _ = far_from_humans
    demo, model, _ = _outsider_handover(12)
    near = optimize_placement(demo, model, robot=iiwa, **FAST)
    assert near.requirements.levels_met > far.requirements.levels_met
    # The far answer costs less... by construction of this test its φ does not matter:
    a, b = RoleResult("recorded", "giver", far), RoleResult("swapped", "taker", near)
    first, second = sorted([a, b], key=RoleResult.key)
    assert first is b
    reason = ranking_reason(first, second)
    assert reason.startswith("taker wins on human comfort")


def test_a_table_under_the_handover_is_kept_clear_before_the_human_is_made_comfortable(iiwa):
    """Safety against the human: a table fills the floor in front of the robot, just under
    where the recorded path runs when the partner stands where humans work (the outsider's
    own placement, θ = (0.4 m, −0.3 m, 0.7 rad)). Weights alone keep the human comfortable
    with the arm on the table; the order keeps the arm clear and says the human gives."""
    from drake_collab import Cell, Placement
    from drake_collab.schema.cell import BoxObstacle

    demo, model, _ = _outsider_handover(12)
    path = demo.transformed(Placement(0.4, -0.3, 0.7)).robot.positions
    top = path[:, 2].min() - 0.02
    table = BoxObstacle(center=[0.8, 0.0, top - 0.02], size=[1.0, 1.6, 0.04], name="table")
    cell = Cell(boxes=[table])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = optimize_placement(demo, model, robot=iiwa, cell=cell, **FAST)
        weighted = optimize_placement(
            demo, model, robot=iiwa, cell=cell, requirements=WEIGHTED, **FAST
        )
    assert not weighted.requirements["cell clearance"].met  # the conflict is real
    assert weighted.requirements["human comfort"].met
    requirements = result.requirements
    assert requirements["reach"].met
    assert requirements["cell clearance"].met and result.clearance.min() >= 0.05 - 1e-4
    human = requirements["human comfort"]
    assert not human.met and human.exists is False
    messages = [str(w.message) for w in caught]
    assert any("'human comfort' not met" in m for m in messages)
    assert any("'cell clearance' not met" in m and "does not enforce it" in m for m in messages)
