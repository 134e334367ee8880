"""The timing requirement's referee inside the search: where the estimate met and Toppra did not.

The constrained search measures timing by the frames' velocity-limited estimate
(:func:`~drake_collab.requirements.measure.velocity_slowdown`): cheap, but blind
to the acceleration limits. The answer's record is the retiming's own slowdown
(Toppra on the smoothed joint path, with those limits), as reach is refereed by
Drake's IK. On the 120 Hz KTH take the two differ by 9 % (1.41× against 1.54×):
the search stopped at an estimate inside the 1.5× bound whose retiming is not.
:func:`timing_undershoot` measures that ratio at the answer; the search then runs
once more with the estimate's bound divided by it (:func:`tightened`), and keeps
the new answer only where its retiming is faster and it meets at least as many
of the higher levels as the first one did.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.drake.retime import Retiming
from drake_collab.exceptions import DrakeCollabError
from drake_collab.geometry.placement import Placement
from drake_collab.requirements.measure import TOLERANCE, segment_speed_ratio, velocity_slowdown
from drake_collab.results.placement_result import retime_placed
from drake_collab.schema.scenario import Scenario
from drake_collab.search.evaluator import AnyCost, take_costs

__all__ = ["Retimed", "retimed_slowdowns", "tightened", "timing_undershoot"]

# At most this many times the estimate's bound is tightened (the ratio measured at
# the answer can be far off elsewhere: a branch flip that Toppra cannot smooth).
MAX_UNDERSHOOT = 1.5


@dataclass(frozen=True, eq=False)
class Retimed:
    """One take's retiming at θ from the joint path q (N, n) [rad]: the answer's record
    reuses it where its θ and q are these (the same call: measured, a third of the time
    the search of problem (b) spent after its restarts)."""

    take: int
    theta: Placement
    q: np.ndarray
    retiming: Retiming

    def is_for(self, take: int, theta: Placement, q: np.ndarray) -> bool:
        return (
            take == self.take
            and np.array_equal(theta.to_array(), self.theta.to_array())
            and np.array_equal(q, self.q)
        )


def retimed_slowdowns(
    cost: AnyCost,
    theta: Placement,
    finals: list[CostBreakdown],
    scenario: Scenario,
    memo: list[Retimed] | None = None,
) -> list[float | None]:
    """Each take's retimed slowdown at θ from its final IK answer (None: not retimed),
    as :meth:`~drake_collab.PlacementResult.retime` would find it; each retiming is
    added to ``memo`` where one is given."""
    out: list[float | None] = []
    for k, (take, final) in enumerate(zip(take_costs(cost), finals, strict=True)):
        assert final.ik is not None
        placed = take.placed(theta)
        try:
            retiming = retime_placed(placed.times, final.ik.q, placed, robot=take.robot,
                                     scenario=scenario)  # fmt: skip
        except DrakeCollabError:
            out.append(None)  # the answer's record says why; nothing to calibrate by
            continue
        if memo is not None:
            memo.append(Retimed(k, theta, final.ik.q.copy(), retiming))
        out.append(float(retiming.slowdown))
    return out


def timing_undershoot(
    cost: AnyCost,
    theta: Placement,
    finals: list[CostBreakdown],
    scenario: Scenario,
    memo: list[Retimed] | None = None,
) -> tuple[float, list[float | None]] | None:
    """(ratio, slowdowns): the largest retimed slowdown over its velocity-limited
    estimate (≥ 1) among the takes whose estimate meets ``max_slowdown`` and whose
    retiming does not, and every take's retimed slowdown; None when there is none.
    The retimings made are added to ``memo`` where one is given."""
    bound = scenario.requirements.max_slowdown * (1 + TOLERANCE["x"])
    estimates = []
    for take, final in zip(take_costs(cost), finals, strict=True):
        assert final.ik is not None
        with np.errstate(invalid="ignore", over="ignore"):
            speed = segment_speed_ratio(final.ik.q, take.demo.times, take.robot.velocity_limits)
        estimates.append(velocity_slowdown(np.nan_to_num(speed, nan=0.0), take.demo.times))
    if all(estimate > bound for estimate in estimates):
        return None  # the search knows the timing is unmet: no retiming needed to say so
    slowdowns = retimed_slowdowns(cost, theta, finals, scenario, memo)
    ratio = None
    for estimate, slowdown in zip(estimates, slowdowns, strict=True):
        if slowdown is not None and estimate <= bound < slowdown:
            ratio = max(ratio or 1.0, slowdown / estimate)
    return None if ratio is None else (min(ratio, MAX_UNDERSHOOT), slowdowns)


def tightened(scenario: Scenario, ratio: float) -> Scenario:
    """The scenario whose timing bound for the search's estimate is ``max_slowdown /
    ratio`` (never below 1)."""
    config = scenario.requirements
    return replace(
        scenario,
        requirements=replace(config, max_slowdown=max(1.0, config.max_slowdown / ratio)),
    )
