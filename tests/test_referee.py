"""The timing requirement refereed inside the search: the estimate's bound tightened by
the ratio the retiming measures where the estimate met and Toppra did not."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from drake_collab import Cell, HumanWorkspaceModel, Placement, PlacementCost, Scenario, synthetic
from drake_collab.requirements.measure import segment_speed_ratio, velocity_slowdown
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.search.answer import final_evaluations
from drake_collab.search.referee import (
    MAX_UNDERSHOOT,
    retimed_slowdowns,
    tightened,
    timing_undershoot,
)


def test_the_bound_is_tightened_by_the_ratio_and_never_below_one():
    scenario = Scenario(requirements=RequirementsConfig(max_slowdown=1.5))
    assert tightened(scenario, 1.2).requirements.max_slowdown == pytest.approx(1.25)
    assert tightened(scenario, 2.0).requirements.max_slowdown == 1.0
    assert scenario.requirements.max_slowdown == 1.5  # the caller's scenario is kept


def test_the_undershoot_is_the_retimings_slowdown_over_the_estimate_where_only_it_fails(iiwa):
    # Unsmoothed at 60 Hz: the noise asks for accelerations the velocity estimate ignores.
    demo = synthetic.handover(seed=0).resample(60.0)
    cell = Cell.table_left()
    model = HumanWorkspaceModel(random_state=0).fit(
        synthetic.workspace_recording(cell, num_points=300, seed=0)
    )
    scenario = Scenario(cell=cell).canonical()
    cost = PlacementCost.for_scenario(scenario, robot=iiwa, demo=demo, workspace_model=model)
    theta = Placement(0.35, -0.3, np.deg2rad(-45.0))
    finals = final_evaluations(cost, theta)
    (retimed,) = retimed_slowdowns(cost, theta, finals, scenario)
    q = finals[0].ik.q
    estimate = velocity_slowdown(segment_speed_ratio(q, demo.times, iiwa.velocity_limits),
                                 demo.times)  # fmt: skip
    assert retimed is not None and retimed >= 1.0
    assert retimed > 1.2 * estimate  # the referee is slower than the estimate says
    low, high = estimate, retimed

    def bounded(max_slowdown):
        return replace(scenario, requirements=replace(scenario.requirements,
                                                      max_slowdown=max_slowdown))  # fmt: skip

    # The estimate meets a bound between the two and the retiming does not: the ratio
    # (capped: far beyond the answer it says little), and the slowdowns themselves.
    ratio, slowdowns = timing_undershoot(cost, theta, finals, bounded(0.5 * (low + high)))
    assert ratio == pytest.approx(min(retimed / estimate, MAX_UNDERSHOOT))
    assert slowdowns == [pytest.approx(retimed)]
    # Both meet it, or both fail (the search knows): nothing to referee.
    assert timing_undershoot(cost, theta, finals, bounded(1.01 * high)) is None
    assert timing_undershoot(cost, theta, finals, bounded(max(1.0, 0.99 * low))) is None


def test_the_answers_record_reuses_the_referees_retiming_at_its_placement(iiwa, monkeypatch):
    # The referee retimes the answer's own joint path at its own θ; the answer's timing
    # record is that retiming (one Toppra run fewer), the same as a fresh one.
    import drake_collab.results.placement_result as placement_result  # noqa: PLC0415
    import drake_collab.search.referee as referee  # noqa: PLC0415
    from drake_collab import optimize_placement  # noqa: PLC0415

    calls = {"referee": 0, "record": 0}
    original = placement_result.retime_placed

    def counted(by):
        def call(*args, **kwargs):
            calls[by] += 1
            return original(*args, **kwargs)

        return call

    monkeypatch.setattr(referee, "retime_placed", counted("referee"))
    monkeypatch.setattr(placement_result, "retime_placed", counted("record"))
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(10.0)
    cell = Cell.table_left()
    model = HumanWorkspaceModel(random_state=0).fit(
        synthetic.workspace_recording(cell, num_points=300, seed=0)
    )
    result = optimize_placement(demo, model, robot=iiwa, cell=cell, restarts=1, seed=0,
                                max_iterations=10, keyframes=None, progress=False)  # fmt: skip
    # The record took the referee's over (however often the search itself retimed).
    assert calls["referee"] >= 1 and calls["record"] == 0
    timing = result.requirements["timing"]
    assert timing.achieved == pytest.approx(result.retime(robot=iiwa).slowdown, rel=0, abs=0)
    # A θ or a q not the referee's own is not taken for it.
    known = referee.Retimed(0, result.theta, result.q.copy(), result.retime(robot=iiwa))
    assert known.is_for(0, result.theta, result.q)
    assert not known.is_for(1, result.theta, result.q)
    assert not known.is_for(0, Placement(result.theta.x + 1e-9, result.theta.y, result.theta.yaw),
                            result.q)  # fmt: skip
    assert not known.is_for(0, result.theta, result.q + 1e-12)
