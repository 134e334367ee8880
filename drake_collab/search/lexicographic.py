"""The requirements met in their order, then the preferences: the constrained search.

The weighted search (the restarts on φ, whose comfort wall, clearance and tempo
terms steer towards the requirements) gives candidates. Each is measured on
every requirement in its own units (:mod:`drake_collab.requirements`), and
candidates are ordered lexicographically: reach first, then safety, joints,
human, timing, then φ. Where no candidate meets a level, a *repair phase*
descends that level's shortfall alone (a squared hinge in its units: m, rad,
σ, ×; :mod:`drake_collab.cost.shortfall`) from the best candidates, with every
higher level held: a step that makes a higher level worse is refused (a
filter, not a weight, so a lower level never buys off a higher one). A level
no phase can meet ends the repairs: the answer meets the longest prefix found.
When a phase ran, a last one descends φ itself from the best candidate with
every level held at what it achieves, so the preferences choose among the
placements that meet what can be met.

Reach is repaired with the IK inside the plain joint limits (the margin comes
after reach in the order); the joints phase then descends the margin's
shortfall with those IK answers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from tqdm.auto import tqdm

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.cost.shortfall import (
    JointMarginShortfall,
    JointStepShortfall,
    TimingShortfall,
)
from drake_collab.cost.terms import CostTerm
from drake_collab.drake.ik import TrajectoryIkResult
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.requirements import (
    LEVELS,
    REQUIREMENTS,
    Measurements,
    Requirements,
    level_of,
    measure_requirements,
    segment_speed_ratio,
)
from drake_collab.results.history import RestartHistory
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.scenario import Scenario
from drake_collab.schema.weights import CostWeights
from drake_collab.search.evaluator import AnyCost, for_each_take, take_costs
from drake_collab.search.keyframes import relaxed_cost
from drake_collab.search.methods import CostEvaluator
from drake_collab.search.restarts import RestartRun, run_restarts

__all__ = ["Candidate", "ConstrainedSearch", "requirements_at", "take_measurements"]

# The phase objectives' scales: a millimetre of missed target, a millimetre inside a
# clearance margin, a degree inside the joint margin, a tenth of a σ, a percent of
# speed each weigh about 1, well above the descent's cost tolerance (1e-7).
_REACH = CostWeights()
_SAFETY_WEIGHT = 1.0e5  # [1/m²]
_JOINTS_WEIGHT = 1.0e4  # [1/rad²]
_HUMAN_WEIGHT = 1.0e2  # [1/σ²]
_TIMING_WEIGHT = 1.0e4
# A repair phase's path: (the restart it continues, its label, the run).
Continuation = tuple[int, str, RestartRun]

# Each phase aims a little inside its threshold, so that the answer meets it
# with the exact referee too.
_AIM = {"joints": np.deg2rad(0.5), "human": 0.05, "timing": 0.03}


def take_measurements(
    cost: PlacementCost, theta: Placement, ik: TrajectoryIkResult, config: RequirementsConfig
) -> Measurements:
    """One take's requirements' numbers at θ from a batched IK answer (capsule clearances)."""
    placed = cost.placed(theta)
    robot, q = cost.robot, ik.q
    cell, own, partner = cost.measured_clearances(placed, q)
    return Measurements(
        reached=np.asarray(ik.success, dtype=bool),
        position_error=np.asarray(ik.position_error, dtype=float),
        orientation_error=np.asarray(ik.orientation_error, dtype=float),
        position_tolerance=cost.ik_config.position_tolerance,
        orientation_tolerance=cost.ik_config.orientation_tolerance,
        joint_margin=np.minimum(q - robot.lower_limits, robot.upper_limits - q),
        joint_names=tuple(robot.joint_names),
        required_margin=config.joint_margin,
        cell=cell,
        self_collision=own,
        partner=partner,
        cell_margin=cost.clearance_config.cell_margin,
        partner_margin=cost.clearance_config.human_margin,
        comfort=cost.human_comfort(placed),
        comfort_limit=config.comfort_limit,
        speed_ratio=segment_speed_ratio(q, cost.demo.times, robot.velocity_limits),
        times=cost.demo.times,
        max_slowdown=config.max_slowdown,
        has_partner=cost.has_partner,
        joint_step=np.abs(np.diff(q, axis=0)),
        max_joint_step=config.max_joint_step,
        wrist_speed=cost.demo.robot.step_speeds(),
        wrist_turn=cost.demo.robot.step_turn_rates(),
    )


def requirements_at(
    cost: AnyCost, theta: np.ndarray, breakdown: CostBreakdown, config: RequirementsConfig
) -> Requirements:
    """The requirements at θ from a batched evaluation of ``cost`` (every take's)."""
    placement = Placement.from_array(np.asarray(theta, dtype=float))
    takes = take_costs(cost)
    parts = [breakdown] if breakdown.ik is not None else list(breakdown.parts)
    measured = []
    for take, part in zip(takes, parts, strict=True):
        assert part.ik is not None
        measured.append(measure_requirements(take_measurements(take, placement, part.ik, config)))
    if len(measured) == 1:
        return measured[0]
    return Requirements.combined(measured, [c.demo.name or f"take {k}" for k, c in
                                             enumerate(takes)])  # fmt: skip


@dataclass
class Candidate:
    """A placement the search found, measured: its requirements, then φ (the preferences)."""

    theta: np.ndarray
    requirements: Requirements
    preference: float
    relaxed: bool
    source: str
    run: int = -1  # the restart (or phase) whose path ended here

    def key(self) -> tuple[float, ...]:
        return (*self.requirements.key(), self.preference)

    def meets(self, level: int) -> bool:
        """Levels 1 … ``level`` all met."""
        return self.requirements.levels_met >= level


class _Gated(CostEvaluator):
    """φ of a phase, refused (+∞) wherever a held level falls short of its bound."""

    def __init__(self, cost: AnyCost, config: RequirementsConfig, bounds: tuple[float, ...]):
        # Cold, as the refinement: φ and the held measures depend on θ alone (warm
        # starts measured no faster here: 22.5 s against 22.2 s, 31 frames).
        super().__init__(cost, "default")
        self.config = config
        self.bounds = bounds

    def breakdown(self, theta: np.ndarray) -> tuple[CostBreakdown, np.ndarray | None]:
        breakdown, gradient = super().breakdown(theta)
        if self.bounds:
            short = requirements_at(self.cost, theta, breakdown, self.config).shortfalls()
            if any(s > b * (1 + 1e-9) for s, b in zip(short, self.bounds, strict=False)):
                refused = CostBreakdown(breakdown.terms, total=math.inf, ik=breakdown.ik,
                                        parts=breakdown.parts)  # fmt: skip
                return refused, gradient
        return breakdown, gradient


@dataclass
class Outcome:
    """What the constrained search chose, and what it found on the way."""

    best: Candidate
    pool: list[Candidate]
    exists: dict[str, bool | None]
    phases: list[str] = field(default_factory=list)
    # (restart, label, the phase's run) in the order they ran: each continues its restart
    # (or a fresh start's path, numbered after the restarts').
    runs: list[Continuation] = field(default_factory=list)
    fresh: list[RestartRun] = field(default_factory=list)
    evaluations: int = 0
    frame_solves: int = 0


class ConstrainedSearch:
    """The lexicographic search over θ (see the module docstring).

    Args:
        cost: the weighted φ the restarts descended (one take or a sum).
        scenario: the problem (its ``requirements``, ``descent``, ``max_iterations``).
        bounds: the search box.
        bar: the progress bar.
        attempt: which run of the search this is (0 first; the timing referee's second is
            1): the fresh starts of a later round are drawn anew.

    The phases' descents run in this process, one after another.
    """

    def __init__(
        self,
        cost: AnyCost,
        scenario: Scenario,
        bounds: PlacementBounds,
        *,
        bar: tqdm,
        attempt: int = 0,
    ) -> None:
        self.cost = cost
        self.attempt = attempt
        self.relaxed = for_each_take(cost, relaxed_cost)
        self.scenario = scenario
        self.config = scenario.requirements
        self.bounds = bounds
        self.bar = bar
        self._work = [0, 0]
        # The fresh starts' paths, numbered after the restarts' (``Outcome.fresh``).
        self.fresh: list[RestartRun] = []

    # ------------------------------------------------------------ measuring
    def _count(self, cost: AnyCost) -> tuple[int, int]:
        return cost.evaluations, cost.frame_solves

    def _counted(self, cost: AnyCost, before: tuple[int, int]) -> None:
        """Count the work done on ``cost`` since ``before`` (the weighted φ's own counts
        are the caller's)."""
        if cost is not self.cost:
            after = self._count(cost)
            self._work[0] += after[0] - before[0]
            self._work[1] += after[1] - before[1]

    def assess(self, theta: np.ndarray, *, relaxed: bool, source: str, run: int) -> Candidate:
        """θ measured with the weighted φ's batched IK (the plain limits where ``relaxed``)."""
        cost = self.relaxed if relaxed else self.cost
        before = self._count(cost)
        breakdown = CostEvaluator(cost, "default").breakdown(np.asarray(theta, dtype=float))[0]
        self._counted(cost, before)
        return Candidate(
            theta=np.asarray(theta, dtype=float).copy(),
            requirements=requirements_at(cost, theta, breakdown, self.config),
            preference=float(breakdown.total),
            relaxed=relaxed,
            source=source,
            run=run,
        )

    # ------------------------------------------------------------ the phases
    def _phase_cost(self, level: int, relaxed: bool) -> AnyCost:
        config = self.config

        def build(take: PlacementCost) -> PlacementCost:
            zero = CostWeights(
                accuracy=0.0, orientation=0.0, human=0.0, joints=0.0, workspace=0.0,
                comfort=0.0, tempo=0.0, clearance=0.0, human_term=take.weights.human_term,
            )  # fmt: skip
            terms: list[CostTerm] = []
            weights = zero
            name = LEVELS[level - 1] if level else "preferences"
            if name == "reach":
                weights = replace(zero, accuracy=_REACH.accuracy, orientation=_REACH.orientation)
            elif name == "safety":
                weights = replace(zero, clearance=_SAFETY_WEIGHT)
            elif name == "joints":
                margin = config.joint_margin + _AIM["joints"]
                terms = [JointMarginShortfall(take.robot, margin, weight=_JOINTS_WEIGHT)]
                if config.max_joint_step is not None:
                    bound = max(config.max_joint_step - _AIM["joints"], 0.5 * config.max_joint_step)
                    terms.append(JointStepShortfall(bound, weight=_JOINTS_WEIGHT))
            elif name == "human":
                radius = max(config.comfort_limit - _AIM["human"], 1e-3)
                weights = replace(zero, comfort=_HUMAN_WEIGHT, comfort_radius=radius)
            elif name == "timing":
                slowdown = max(config.max_slowdown * (1 - _AIM["timing"]), 1.0)
                terms = [TimingShortfall(take.robot, slowdown, weight=_TIMING_WEIGHT)]
            else:  # the preferences: φ itself
                weights, terms = take.weights, list(take.user_terms)
            ik = take.ik_config
            if relaxed:
                ik = replace(ik, joint_margin=0.0)
            return take.variant(weights=weights, ik_config=ik, terms=terms)

        return for_each_take(self.cost, build)

    def _descend(
        self, level: int, starts: list[Candidate], hold: int
    ) -> tuple[list[Candidate], list[Continuation]]:
        """Descend level ``level``'s shortfall (0: φ) from ``starts``, levels 1 … ``hold`` held.

        Each phase's path continues the restart its start came from.
        """
        found: list[Candidate] = []
        runs: list[Continuation] = []
        name = LEVELS[level - 1] if level else "preferences"
        for start in starts:
            relaxed = start.relaxed or name == "reach"
            cost = self._phase_cost(level, relaxed)
            before = self._count(cost)
            probe = CostEvaluator(cost, "default").breakdown(start.theta)[0]
            held = requirements_at(cost, start.theta, probe, self.config).shortfalls()[:hold]
            evaluator = _Gated(cost, self.config, held)
            self.bar.reset(total=self.scenario.max_iterations)
            (run,) = run_restarts(evaluator, [start.theta], self.bounds, self.scenario.descent,
                                  self.scenario.max_iterations, 1, None, self.bar)  # fmt: skip
            # (A run's own counts, from a worker, are summed with the restarts'.)
            self._counted(cost, before)
            runs.append((start.run, f"{name} phase", run))
            found.append(
                self.assess(run.history.thetas[-1], relaxed=relaxed, source=name, run=start.run)
            )
        return found, runs

    def _fresh_starts(
        self, level: int, *, first_run: int
    ) -> tuple[list[Candidate], list[Continuation]]:
        """``phase_starts`` random placements (seeded by the scenario's seed), each repaired
        level by level up to ``level``; their paths are new runs after the restarts'."""
        key = [self.scenario.seed, 19, level] + ([self.attempt] if self.attempt else [])
        rng = np.random.default_rng(key)
        found: list[Candidate] = []
        runs: list[Continuation] = []
        for _ in range(self.config.phase_starts):
            theta = self.bounds.sample(rng)
            index = first_run + len(self.fresh)
            candidate = self.assess(theta, relaxed=False, source="fresh start", run=index)
            history = RestartHistory(theta[None].copy(), np.array([candidate.preference]),
                                     "a fresh start of the repairs")  # fmt: skip
            self.fresh.append(RestartRun(history, CostBreakdown({}, total=candidate.preference)))
            found.append(candidate)
            for step in range(1, level + 1):
                if candidate.meets(step):
                    continue
                (candidate,), more = self._descend(step, [candidate], hold=step - 1)
                found.append(candidate)
                runs += more
                if not candidate.meets(step):
                    break
        return found, runs

    def _best(self, pool: list[Candidate], count: int) -> list[Candidate]:
        return sorted(pool, key=Candidate.key)[:count]

    def run(self, ends: dict[int, np.ndarray]) -> Outcome:
        """The answer among the restarts' end points (restart index → θ), repaired level
        by level."""
        pool = [self.assess(t, relaxed=False, source="search", run=i) for i, t in ends.items()]
        phases: list[str] = []
        runs: list[Continuation] = []
        reached_level = len(LEVELS)
        for level in range(1, len(LEVELS) + 1):
            if any(c.meets(level) for c in pool):
                continue
            name = LEVELS[level - 1]
            starts = self._best(pool, self.config.phase_starts)
            if name == "reach":
                # The joint margin comes after reach: first see whether the plain
                # limits reach every frame from where the restarts ended.
                pool += [self.assess(c.theta, relaxed=True, source="plain limits", run=c.run)
                         for c in starts]  # fmt: skip
                if any(c.meets(level) for c in pool):
                    continue
                starts = self._best(pool, self.config.phase_starts)
            found, phase_runs = self._descend(level, starts, hold=level - 1)
            pool += found
            runs += phase_runs
            phases.append(name)
            if not any(c.meets(level) for c in pool) and name == "safety":
                # The clearance penalty can be flat where safety fails (a link above a
                # table's interior: moving sideways does not change its distance), so
                # the descents from the candidates stay put. Fresh random starts, each
                # taken through the levels in order, look elsewhere. (The other levels'
                # shortfalls have a slope wherever they are unmet.)
                found, phase_runs = self._fresh_starts(level, first_run=len(ends))
                pool += found
                runs += phase_runs
                phases.append(f"{name} from fresh starts")
            if not any(c.meets(level) for c in pool):
                reached_level = level - 1
                break
        if phases:
            found, phase_runs = self._descend(0, self._best(pool, 1), hold=len(LEVELS))
            pool += found
            runs += phase_runs
            phases.append("preferences")
        best = self._best(pool, 1)[0]
        exists: dict[str, bool | None] = {}
        for name, _ in REQUIREMENTS:
            level = level_of(name)
            if level <= reached_level:
                exists[name] = True
            elif level == reached_level + 1:
                exists[name] = any(c.meets(level - 1) and c.requirements[name].met for c in pool)
            else:
                exists[name] = None
        return Outcome(best=best, pool=pool, exists=exists, phases=phases, runs=runs,
                       fresh=self.fresh,
                       evaluations=self._work[0], frame_solves=self._work[1])  # fmt: skip
