"""From what the restarts found to a result: Drake's final evaluation at θ*, exact clearances."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.drake.clearance import (
    cell_clearance,
    exempt_link_frames,
    human_clearance,
    self_clearance,
)
from drake_collab.drake.retime import Retiming
from drake_collab.drake.robot import Robot, load_robot
from drake_collab.exceptions import (
    DrakeCollabError,
    PlacementWarning,
)
from drake_collab.geometry.placement import Placement
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.requirements import Requirements
from drake_collab.requirements.measure import TOLERANCE
from drake_collab.results.metadata import RunMetadata
from drake_collab.results.placement_result import PlacementResult
from drake_collab.schema.scenario import Scenario
from drake_collab.search.evaluator import AnyCost
from drake_collab.search.referee import Retimed
from drake_collab.search.restarts import RestartRun

# A frame Drake's polish moved farther than this [rad] in some joint from the path's
# answer left the path's branch: the batched solver converges the same objective to
# 1e-6, so a polish moves a joint by far less unless it found another minimum.
BRANCH_TOLERANCE = 0.1


def final_evaluation(cost: PlacementCost, theta: Placement | npt.ArrayLike) -> CostBreakdown:
    """φ(θ) as every method reports it: Drake's IK polishing the batched path solve.

    The batched solver follows the path on one branch of the redundant arm's
    IK (the first frame from the rest posture); Drake's ``InverseKinematics``
    then re-solves every frame from that answer, on the same soft objective. A
    frame whose polish leaves the path's branch (a joint more than
    :data:`BRANCH_TOLERANCE` from the path's answer) is polished again with the
    path's answer as its rest posture (the objective's small posture cost), which
    keeps it there; with a smooth path (``batch.smoothness``, ``batch.step_bound``)
    every frame's rest posture is its smoothed answer, so Drake keeps the smoothed
    self-motion. The joint path is continuous, the numbers are Drake's, and they
    depend on θ alone, not on the method or the search that found θ.
    """
    path = cost.evaluate(theta, backend="batch").ik
    assert path is not None
    if cost.batch_config.smooth:
        return cost.evaluate(theta, q_init=path.q, backend="drake", q_rest=path.q)
    polished = cost.evaluate(theta, q_init=path.q, backend="drake")
    assert polished.ik is not None
    left = np.max(np.abs(polished.ik.q - path.q), axis=1) > BRANCH_TOLERANCE
    if not left.any():
        return polished
    # (Towards the robot's rest posture, SNOPT took frames 287–289 of the 120 Hz KTH
    # take onto another branch and back: iiwa_joint_1 25° in 8 ms, 36× its speed limit,
    # which the batched path did not do.)
    rest = np.tile(cost.robot.rest_posture, (len(path.q), 1))
    rest[left] = path.q[left]
    return cost.evaluate(theta, q_init=path.q, backend="drake", q_rest=rest)


@dataclass
class Found:
    """What the restarts found: θ*, each take's final φ there, and the work it took."""

    runs: list[RestartRun]
    best: int
    theta: Placement
    finals: list[CostBreakdown]
    margin_relaxed: bool
    evaluations: int
    frame_solves: int
    wall_time: float
    workers: int
    # Per requirement, whether the constrained search found a placement meeting it
    # with every higher one (None: not searched for); empty: not the constrained search.
    exists: dict[str, bool | None] = field(default_factory=dict)
    # The timing referee's retimings (the answer's record reuses the one at its θ and q).
    retimed: list[Retimed] = field(default_factory=list)


def final_evaluations(cost: AnyCost, theta: Placement) -> list[CostBreakdown]:
    """:func:`final_evaluation` of every take at θ, counted as the cost's own work."""
    if isinstance(cost, PlacementCost):
        return [final_evaluation(cost, theta)]
    # Two evaluations, as final_evaluation: the batched path, then Drake's polish.
    with cost.counting(evaluations=2):
        return [final_evaluation(c, theta) for c in cost.costs]


def frames_reached(finals: list[CostBreakdown]) -> int:
    """Frames reached, over every take."""
    return sum(int(f.ik.success.sum()) for f in finals if f.ik is not None)


def take_result(
    cost: PlacementCost,
    final: CostBreakdown,
    found: Found,
    *,
    take: int,
    robot: Robot,
    scenario: Scenario,
    with_cell: Robot | None,
    metadata: dict[str, Any],
) -> PlacementResult:
    """One take's :class:`PlacementResult` at the θ* the search found (``take``: its
    index among the takes)."""
    ik = final.ik
    assert ik is not None
    placed = cost.placed(found.theta)
    result = PlacementResult(
        theta=found.theta,
        cost=final,
        times=cost.demo.times.copy(),
        q=ik.q,
        position_error=ik.position_error,
        orientation_error=ik.orientation_error,
        reachable=ik.success.copy(),
        placed_demo=placed,
        history=[run.history for run in found.runs],
        best_restart=found.best,
        evaluations=found.evaluations,
        frame_solves=found.frame_solves,
        wall_time=found.wall_time,
        joint_names=list(robot.joint_names),
        lower_limits=robot.lower_limits.copy(),
        upper_limits=robot.upper_limits.copy(),
        velocity_limits=robot.velocity_limits.copy(),
        robot_name=robot.name,
        method=scenario.method,
        metadata=RunMetadata(
            workers=found.workers,
            joint_margin_relaxed=found.margin_relaxed,
            **metadata,
        ),  # fmt: skip
        scenario=scenario,
        human_comfort=cost.human_comfort(placed),
        **_exact_clearances(robot, with_cell, scenario, cost, placed, ik.q),  # type: ignore[arg-type]
    )
    known = next((r.retiming for r in found.retimed if r.is_for(take, found.theta, ik.q)), None)
    result.requirements = _timing_by_retiming(result, robot, known)
    if found.exists:
        result.requirements = result.requirements.with_exists(
            answer_exists(found.exists, result.requirements)
        )
    return result


def answer_exists(
    exists: dict[str, bool | None], measured: Requirements, *, up_to: int | None = None
) -> dict[str, bool | None]:
    """The search's record of which requirements some placement meets, with every one
    the answer ``measured`` meets with each higher level met too (the answer is such a
    placement; the search's own record can miss it: it judges its candidates by the
    batched IK, the answer is Drake's); ``up_to``: only requirements of that level or
    higher."""
    exists = dict(exists)
    for r in measured:
        if r.met and r.level <= measured.levels_met + 1 and (up_to is None or r.level <= up_to):
            exists[r.name] = True
    return exists


def _timing_by_retiming(
    result: PlacementResult, robot: Robot, known: Retiming | None = None
) -> Requirements:
    """The timing requirement refereed by the retiming itself (Toppra, or its uniform
    fallback, with the acceleration limits), as reach is by Drake's IK; where the path
    cannot be retimed, the search's velocity-only measure stays, and says why.
    ``known``: ``result.retime(robot=robot)`` already made (by the search's referee)."""
    records = result.requirements
    timing = records["timing"]
    try:
        retiming = known if known is not None else result.retime(robot=robot)
    except DrakeCollabError as err:
        note = f"the frames' velocity-limited estimate: not retimed ({str(err).splitlines()[0]})"
        return Requirements([replace(r, worst=f"{r.worst}; {note}") if r is timing else r
                             for r in records])  # fmt: skip
    slowdown = float(retiming.slowdown)
    met = slowdown <= timing.required * (1 + TOLERANCE["x"])
    how = "Toppra" if retiming.method == "toppra" else "a uniform time scaling"
    refereed = replace(
        timing,
        achieved=slowdown,
        met=met,
        frames=() if met else timing.frames,
        shortfall=0.0 if met else slowdown - timing.required,
        excess=0.0 if met else slowdown - timing.required,
        worst=f"(retimed by {how}; the frames' velocity-limited estimate "
        f"{timing.achieved:.2f}×, worst {timing.worst})",
    )
    return Requirements([refereed if r is timing else r for r in records])


def robot_with_cell(robot: Robot, scenario: Scenario) -> tuple[Robot | None, str | None]:
    """The robot in a diagram that holds the cell's geometry (None: no cell), or why not.

    The cell's geometry must be in the robot's diagram: a robot rebuilt from
    its source with the cell, or a user's plant that already holds it.
    """
    if robot.scene_graph is None or scenario.cell is None or not scenario.cell.shapes():
        return None, None  # (a cell with nothing in it: nothing to keep clear of)
    source = getattr(robot, "source", None)
    try:
        return (load_robot(source, cell=scenario.cell) if source is not None else robot), None
    except DrakeCollabError as err:
        return None, str(err)


def _exact_clearances(
    robot: Robot,
    with_cell: Robot | None,
    scenario: Scenario,
    cost: PlacementCost,
    placed: CollaborativeDemo,
    q: np.ndarray,
) -> dict[str, np.ndarray | None]:
    """The reported clearances [m] per frame, by Drake's SceneGraph (None: not measurable)."""
    config = scenario.clearance
    out: dict[str, np.ndarray | None] = {
        "clearance": None,
        "human_clearance": None,
        "self_clearance": None,
    }
    if robot.scene_graph is None:
        return out
    if scenario.clearance.self_collision:
        # On the pairs the search keeps clear (ClearanceApproximation.self_pair_bodies:
        # links three or more joints apart, as B*); where the search checks none, on
        # every pair Drake's filters leave (measured, not taken as met).
        model = cost.clearance_model
        pairs = None if model is None else model.self_pair_bodies
        out["self_clearance"] = self_clearance(robot, q, pairs=pairs or None)
    if with_cell is not None:
        try:
            out["clearance"] = cell_clearance(with_cell, q)
        except DrakeCollabError as err:
            # stacklevel: the caller of optimize_placement (via take_result).
            warnings.warn(f"no cell clearance reported: {err}", PlacementWarning, stacklevel=4)
    if not cost.has_partner:
        return out  # a tool path: no partner to measure
    bodies = None
    if cost.partner_bodies is not None:
        bodies = {name: placed.bodies[name] for name in cost.partner_bodies}
    out["human_clearance"] = human_clearance(
        robot,
        q,
        human=placed.human,
        bodies=bodies,
        hand_radius=config.hand_radius,
        exempt_frames=exempt_link_frames(robot, config.exempt_links),
        in_zone=cost.in_zone,
    )
    return out
