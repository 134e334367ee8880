"""Random restarts of the descent over θ = (x, y, yaw): :func:`optimize_placement`.

The paper's optimiser: random starts drawn uniformly in the bounds, a
projected descent from each (:mod:`drake_collab.search.descent`), the best restart
wins, every restart's path is kept. ``method="paper"`` evaluates φ with Drake's
IK from the rest posture and central finite differences, as the paper; the
default evaluates the same φ with the batched solver, its exact gradient,
BFGS directions and restarts in parallel processes.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, overload

import numpy as np
from pydrake.math import RigidTransform
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from drake_collab.cost.breakdown import sum_breakdowns
from drake_collab.cost.placement_cost import PlacementCost, check_terms, check_workspace_model
from drake_collab.cost.summed import SummedCost
from drake_collab.cost.terms import CostTerm
from drake_collab.drake.robot import Robot, check_robot, load_robot
from drake_collab.exceptions import (
    ConfigError,
    InvalidInputError,
    PlacementWarning,
)
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import Trajectory
from drake_collab.requirements import level_of
from drake_collab.results.multi_take import MultiTakeResult
from drake_collab.results.placement_result import PlacementResult, warn_requirements
from drake_collab.schema.cell import Cell
from drake_collab.schema.robot_source import RobotSource
from drake_collab.schema.scenario import Scenario
from drake_collab.search.answer import (
    Found,
    final_evaluations,
    frames_reached,
    robot_with_cell,
    take_result,
)
from drake_collab.search.callback import PlacementCallback
from drake_collab.search.evaluator import AnyCost, for_each_take, take_costs
from drake_collab.search.keyframes import keyframe_cost, relaxed_cost
from drake_collab.search.lexicographic import ConstrainedSearch
from drake_collab.search.methods import CostEvaluator
from drake_collab.search.path_program import repair_with_path_program
from drake_collab.search.referee import (
    Retimed,
    retimed_slowdowns,
    tightened,
    timing_undershoot,
)
from drake_collab.search.restarts import (
    pruned_restarts,
    random_starts,
    run_restarts,
    worker_count,
)
from drake_collab.workspace import plausibility
from drake_collab.workspace.density import WorkspaceDensity

__all__ = ["default_bounds", "optimize_placement"]


def default_bounds(
    robot: Robot,
    demo: CollaborativeDemo | Sequence[CollaborativeDemo],
    *,
    tool_offset: RigidTransform | None = None,
) -> PlacementBounds:
    """A square around the robot's base sized from its reach and the demo's extent.

    The reach is the shoulder-to-flange length plus the tool offset's ‖p_EH‖
    [m] (the targets are the tool frame H). Several demos (takes): the square
    fits the widest.
    """
    demos = [demo] if isinstance(demo, CollaborativeDemo) else list(demo)
    extent = max(float(np.max(np.linalg.norm(d.robot.positions[:, :2], axis=1))) for d in demos)
    base = robot.x_center[:2]
    tool = 0.0 if tool_offset is None else float(np.linalg.norm(tool_offset.translation()))
    return PlacementBounds.around(reach=robot.reach() + tool, extent=extent, center=base)


def _as_take(item: object) -> object:
    """A tool path (a Trajectory) as a demo with no partner; anything else as it is."""
    if isinstance(item, Trajectory):
        return CollaborativeDemo.tool_path(item)
    return item


def _takes(demo_or_demos: object) -> tuple[list[CollaborativeDemo], bool]:
    """The demonstrations (or tool paths) to place, and whether several were given (a list)."""
    if isinstance(demo_or_demos, CollaborativeDemo | Trajectory):
        takes, several = [_as_take(demo_or_demos)], False
    elif isinstance(demo_or_demos, list | tuple):
        if not demo_or_demos:
            raise InvalidInputError("the list of takes is empty: give at least one demonstration")
        takes, several = [_as_take(item) for item in demo_or_demos], True
    elif demo_or_demos is None:
        raise InvalidInputError(
            "no demonstration given: pass a CollaborativeDemo (or a tool path, a Trajectory), "
            "or a list of them for one placement of several takes"
        )
    else:
        raise InvalidInputError(
            "demo_or_demos must be a CollaborativeDemo or a list of them (or a tool path, a "
            f"Trajectory, or a list of those), got {type(demo_or_demos).__name__}"
        )
    for k, take in enumerate(takes):
        label = f"demos[{k}]" if several else "demo"
        if not isinstance(take, CollaborativeDemo):
            raise InvalidInputError(
                f"{label} must be a CollaborativeDemo or a tool path (Trajectory), got "
                f"{type(take).__name__}"
            )
        if take.num_frames < 2:
            raise InvalidInputError(
                f"{label} '{take.name or 'demo'}' has {take.num_frames} frame: a placement "
                "needs a path of at least 2 frames"
            )
    checked = [take for take in takes if isinstance(take, CollaborativeDemo)]
    partnered = {take.has_partner for take in checked}
    if len(partnered) > 1:
        raise InvalidInputError(
            "the takes mix demonstrations and tool paths: place them separately (a tool path "
            "has no partner, a demonstration needs a workspace model)"
        )
    return checked, several


def _with_floor(scenario: Scenario) -> None:
    """A tool path keeps off the floor unless the cell says otherwise (floor_obstacle False)."""
    cell = scenario.cell
    if cell is None:
        scenario.cell = Cell(work_spots=[], floor_obstacle=True, name="floor")
    elif cell.floor_obstacle is None:
        scenario.cell = replace(cell, floor_obstacle=True)


def _check_inputs(workspace_model: object, callback: object, *, partner: bool) -> None:
    check_workspace_model(workspace_model, partner=partner)
    if callback is not None and not callable(callback):
        raise InvalidInputError(f"callback must be callable, got {type(callback).__name__}")


def _problem(
    scenario: Scenario | Robot | None,
    robot: Robot | RobotSource | None,
    overrides: dict[str, Any],
) -> tuple[Scenario, Robot | None]:
    """The scenario with the overrides applied (validated, canonical), and the robot given."""
    if isinstance(scenario, Robot):
        # optimize_placement(demo, model, robot): the robot's old place, still understood.
        if robot is not None:
            raise InvalidInputError("a Robot given twice: as the third argument and as robot=")
        scenario, robot = None, scenario
    if isinstance(robot, RobotSource):
        # The scenario's robot field by its own name: the robot is then loaded from it.
        if "robot" in overrides:
            raise InvalidInputError("robot given twice")
        overrides = {**overrides, "robot": robot}
        robot = None
    base = Scenario() if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario, got {type(base).__name__}")
    try:
        return base.with_overrides(**overrides).canonical(), robot
    except ConfigError as err:
        raise ConfigError(str(err).removeprefix("scenario: ")) from err


@overload
def optimize_placement(
    demo_or_demos: CollaborativeDemo | Trajectory,
    workspace_model: WorkspaceDensity | None = None,
    scenario: Scenario | Robot | None = None,
    *,
    robot: Robot | RobotSource | None = None,
    terms: Sequence[CostTerm] = (),
    callback: PlacementCallback | None = None,
    progress: bool = True,
    **overrides: Any,
) -> PlacementResult: ...


@overload
def optimize_placement(
    demo_or_demos: Sequence[CollaborativeDemo] | Sequence[Trajectory],
    workspace_model: WorkspaceDensity | None = None,
    scenario: Scenario | Robot | None = None,
    *,
    robot: Robot | RobotSource | None = None,
    terms: Sequence[CostTerm] = (),
    callback: PlacementCallback | None = None,
    progress: bool = True,
    **overrides: Any,
) -> MultiTakeResult: ...


def optimize_placement(
    demo_or_demos: CollaborativeDemo
    | Trajectory
    | Sequence[CollaborativeDemo]
    | Sequence[Trajectory]
    | None = None,
    workspace_model: WorkspaceDensity | None = None,
    scenario: Scenario | Robot | None = None,
    *,
    robot: Robot | RobotSource | None = None,
    terms: Sequence[CostTerm] = (),
    callback: PlacementCallback | None = None,
    progress: bool = True,
    **overrides: Any,
) -> PlacementResult | MultiTakeResult:
    """Find the placement θ* = (x, y, yaw) of a demonstration that minimises φ(θ).

    Given a list of takes of one task instead: the one θ* that minimises
    Φ(θ) = Σ_k φ_k(θ), a layout that serves every take
    (:class:`~drake_collab.cost.summed.SummedCost`); the answer is a
    :class:`~drake_collab.MultiTakeResult` with each take measured at θ*.

    The problem is ``scenario`` (default ``Scenario()``: the iiwa14, default
    weights, 8 restarts, seed 0) with ``overrides`` applied: any field of
    :class:`~drake_collab.Scenario` by name (``restarts=4, seed=1, cell=...,
    weights=...``; the rules are on :meth:`Scenario.with_overrides`). Everything is
    checked before the search starts; the result carries the scenario as solved
    (``result.scenario``), and running it again gives the same θ* to the bit.

    A robot-only task (welding, gluing, inspection, pick-and-place): pass the
    tool path as a :class:`~drake_collab.Trajectory` (or a list of them: several
    paths, one placement) and no workspace model. There is no partner: no human
    or comfort term, no partner clearance, "human comfort" and "partner
    clearance" recorded as not measured ("no partner"); everything else (reach,
    the cell, self-collision, joint margins, timing, the constrained search,
    retiming) works as for a demonstration. The path's z stays as given (plus
    ``z_offset``, 0 by default), its times are the task's timing (a path with no
    timing of its own: give it uniform times, the CLI's 1 s apart), and no
    plausibility check is made (a tool path is not a person's wrist). The floor
    is an obstacle for a tool path unless the cell says otherwise
    (``Cell(floor_obstacle=False)``): every link but the base keeps
    ``clearance.cell_margin`` (5 cm) above it; no cell given: a cell of the floor alone.

    Args:
        demo_or_demos: the human–human demonstration (its ``robot`` part is the
            arm's), at least 2 frames, positions [m]; or a list of them (takes);
            or a tool path (:class:`~drake_collab.Trajectory`, positions [m],
            orientations optional) or a list of tool paths.
        workspace_model: (required for a demonstration; None for a tool path,
            which has no partner) where humans work in the cell: a fitted
            :class:`~drake_collab.HumanWorkspaceModel` or any object with
            ``density``, ``log_density`` and ``log_density_gradient`` of (M, 3)
            positions [m] (:class:`~drake_collab.workspace.density.WorkspaceDensity`).
        scenario: the problem (:class:`~drake_collab.Scenario`). A
            :class:`~drake_collab.Robot` here is taken as ``robot=`` (the
            argument's place in earlier releases).
        robot: the robot; default: ``load_robot(scenario.robot)`` (the iiwa14). A
            ``Robot.from_plant`` robot works the same (the scenario then records
            no robot source).
        terms: cost terms of the user's own (:class:`~drake_collab.CostTerm`),
            added to φ; each result's breakdown records them by name.
        callback: ``callback(restart, iteration, theta: Placement, cost: float)``;
            returning False stops the whole run (the best so far is returned).
            A callback runs the restarts in this process (workers = 1).
        progress: show a progress bar over restarts × iterations.
        **overrides: Scenario fields, see :class:`~drake_collab.Scenario`.
    """
    if "demos" in overrides:
        raise InvalidInputError(
            "pass several takes as the first argument: optimize_placement([take_a, take_b], "
            "model, ...), not demos=[...]"
        )
    takes, several = _takes(demo_or_demos)
    partner = takes[0].has_partner
    _check_inputs(workspace_model, callback, partner=partner)
    scenario, robot = _problem(scenario, robot, overrides)
    user_terms = check_terms(terms)
    if not partner:
        _with_floor(scenario)
    elif scenario.check_plausible:
        assert workspace_model is not None  # checked above
        hint = "pass check_plausible=False (CLI: --no-plausibility-check) if it really is so"
        for take in takes:
            plausibility.check_demo(take, z_offset=scenario.z_offset, hint=hint)
            plausibility.check_scale(workspace_model, take, strict=True, hint=hint)
    if robot is None:
        if scenario.robot is None:
            raise ConfigError(
                "the scenario names no robot (it was solved for a robot built in code): pass robot="
            )
        robot = load_robot(scenario.robot)
    elif not isinstance(robot, Robot):
        check_robot(robot)  # says how to get one
    else:
        scenario.robot = getattr(robot, "source", None)
    if scenario.method == "paper" and scenario.ik.joint_margin != 0:
        # The paper's IK knows only the joint limits.
        scenario.ik = replace(scenario.ik, joint_margin=0.0)
    costs = [
        PlacementCost.for_scenario(
            scenario,
            robot=robot,
            demo=take,
            workspace_model=workspace_model,
            collision_blind=scenario.method == "paper",
            terms=user_terms,
        )  # fmt: skip
        for take in takes
    ]
    if scenario.method != "paper" and robot.scene_graph is None and scenario.weights.clearance > 0:
        warnings.warn(
            f"robot '{robot.name}' has no SceneGraph, so no collision geometry: the placement "
            "does not keep clear of the cell or the partner (pass scene_graph= to "
            "Robot.from_plant)",
            PlacementWarning,
            stacklevel=2,
        )
    search_bounds = scenario.placement_bounds() or default_bounds(
        robot, takes, tool_offset=costs[0].tool_offset
    )
    cost: AnyCost = SummedCost(costs) if several else costs[0]
    found = _search(cost, scenario, search_bounds, callback=callback, progress=progress)
    found, program = _repaired(costs, scenario, search_bounds, found)
    with_cell, cell_error = robot_with_cell(robot, scenario)
    if cell_error is not None:
        warnings.warn(f"no cell clearance reported: {cell_error}", PlacementWarning, stacklevel=2)
    summed = sum_breakdowns(found.finals)
    results = []
    for k, (take_cost, final) in enumerate(zip(costs, found.finals, strict=True)):
        tie = {} if not several else MultiTakeResult.take_metadata(
            k, len(costs), summed, found.best
        )  # fmt: skip
        if program is not None:
            tie["path_program"] = program
        results.append(
            take_result(
                take_cost,
                final,
                found,
                take=k,
                robot=robot,
                scenario=scenario,
                with_cell=with_cell,
                metadata=tie,
            )  # fmt: skip
        )
    for result in results:
        warn_requirements(result)
    if not several:
        return results[0]
    return MultiTakeResult(
        theta=found.theta,
        cost=summed,
        takes=results,
        history=results[0].history,
        best_restart=found.best,
        evaluations=found.evaluations,
        frame_solves=found.frame_solves,
        wall_time=found.wall_time,
        scenario=scenario,
    )


def _repaired(
    costs: list[PlacementCost], scenario: Scenario, bounds: PlacementBounds, found: Found
) -> tuple[Found, dict[str, Any] | None]:
    """A tool path's answer that misses reach, safety or the joints: θ and the joint
    path solved together, those requirements as constraints (path_program.py); the
    program's record (None: not run)."""
    if (
        len(costs) > 1
        or scenario.method == "paper"
        or not scenario.requirements.constrained
        or any(run.stopped for run in found.runs)
    ):
        return found, None
    return repair_with_path_program(costs[0], scenario, bounds, found)


def stage_warmth(stage_starts: str, restarts: int) -> list[bool]:
    """Which restarts' search stage starts its IK warm (``Scenario.stage_starts``):
    all, none, or every other from the first ("both")."""
    if stage_starts == "both":
        return [k % 2 == 0 for k in range(restarts)]
    return [stage_starts == "warm"] * restarts


def most_promising(totals: list[float], warm: list[bool], count: int) -> list[int]:
    """The ``count`` restarts to finish on every frame: the lowest search-stage φ
    (``totals``) of each kind of start (warm, cold) in turn, the kind with the lowest
    first. A warm φ depends on the descent's path and a cold one on θ alone, so
    neither kind ranks the other's basins: each keeps its best."""
    kinds = [sorted((i for i in range(len(totals)) if warm[i] == flag), key=lambda i: totals[i])
             for flag in (True, False)]  # fmt: skip
    kinds = sorted((kind for kind in kinds if kind), key=lambda kind: totals[kind[0]])
    chosen: list[int] = []
    while len(chosen) < min(count, len(totals)):
        for kind in kinds:
            if kind and len(chosen) < count:
                chosen.append(kind.pop(0))
    return chosen


def _search(
    cost: AnyCost,
    scenario: Scenario,
    bounds: PlacementBounds,
    *,
    callback: PlacementCallback | None,
    progress: bool,
) -> Found:
    """The restarts, the refinement on every frame and the joint-margin fallback."""
    method = scenario.method
    starts = random_starts(bounds, scenario.restarts, scenario.seed)
    # The given starts come after the random ones (whose draws they leave as they were).
    given = list(range(len(starts), len(starts) + len(scenario.starts)))
    for k, start in enumerate(scenario.starts):
        theta0 = np.asarray(start, dtype=float)
        projected = bounds.project(theta0)  # a free yaw is wrapped, never clipped
        if not np.allclose(projected[:2], theta0[:2], rtol=0.0, atol=1e-12) or (
            not bounds.yaw_is_free and not np.isclose(projected[2], theta0[2], rtol=0.0)
        ):
            raise InvalidInputError(
                f"starts[{k}] = {np.round(theta0, 4).tolist()} is outside the search bounds "
                f"(x {bounds.lower[0]:.3g}..{bounds.upper[0]:.3g} m, y {bounds.lower[1]:.3g}.."
                f"{bounds.upper[1]:.3g} m, yaw {bounds.lower[2]:.3g}..{bounds.upper[2]:.3g} rad)"
            )
        starts.append(projected)
    max_iterations = scenario.max_iterations
    workers = worker_count(scenario.workers, len(starts), callback)
    coarse = keyframe_cost(cost, scenario.keyframes) if method != "paper" else None
    frames = sum(c.num_frames for c in take_costs(cost))
    started = time.perf_counter()
    bar = tqdm(
        total=len(starts) * max_iterations,
        disable=not progress,
        desc="placement",
        unit="it",
        leave=False,
    )
    relaxed_work = (0, 0)
    retimed: list[Retimed] = []  # the referee's retimings, for the answer's record
    # The batched solver works on many tiny (7×7) systems: BLAS threads only
    # add overhead there (measured 2–5× slower), and worker processes are the
    # parallelism that pays.
    limits = threadpool_limits(limits=1)
    try:
        # A start the caller gave skips the keyframe stage: it descends on every
        # frame from where it is, so θ* is never worse than it (descent never
        # goes up).
        staged = starts[: len(starts) - len(given)] if coarse is not None else starts
        warm = stage_warmth(scenario.stage_starts if coarse is not None else "cold", len(staged))
        evaluators = {flag: CostEvaluator(coarse or cost, method, warm=flag) for flag in set(warm)}
        search = [evaluators[flag] for flag in warm]
        warm = [evaluator.warm for evaluator in search]  # (a sum of takes starts cold)
        # The search stage, by successive halving where ``prune_at`` asks for it (restarts
        # far behind after a few iterations set aside, their end points still candidates);
        # the paper's algorithm never prunes.
        prune_at = scenario.prune_at if coarse is not None else []
        runs = pruned_restarts(search, staged, bounds, scenario.descent, max_iterations,
                               workers, callback, bar, prune_at=prune_at,
                               keep=scenario.refine, kinds=warm)  # fmt: skip
        if coarse is not None and not any(run.stopped for run in runs):
            # Finish the most promising restarts on every frame: θ* is a local
            # optimum of the full-resolution φ, whatever the keyframes said.
            ranked = most_promising([run.final.total for run in runs], warm, scenario.refine)
            bar.reset(total=(len(ranked) + len(given)) * max_iterations)
            fine = run_restarts(
                CostEvaluator(cost, method),
                [runs[i].history.thetas[-1] for i in ranked] + [starts[i] for i in given],
                bounds,
                scenario.descent,
                max_iterations,
                workers,
                None,
                bar,
            )
            for i, run in zip(ranked, fine, strict=False):
                runs[i] = runs[i].refined_by(run)
            runs += fine[len(ranked) :]
            candidates = list(ranked) + given
        else:
            candidates = list(range(len(runs)))
        best = min(candidates, key=lambda i: runs[i].final.total)
        theta = Placement.from_array(runs[best].history.thetas[-1])
        margin_relaxed = False
        exists: dict[str, bool | None] = {}
        stopped = any(run.stopped for run in runs)  # the callback said stop: stop
        if not stopped and method != "paper" and scenario.requirements.constrained:
            # The requirements in their order, then the preferences.
            constrained = ConstrainedSearch(cost, scenario, bounds, bar=bar)
            # Every restart's end point is a candidate (those not finished on every
            # frame too: a restart the keyframes ranked low may be the one that is safe).
            ends = {i: runs[i].history.thetas[-1] for i in range(len(runs))}
            outcome = constrained.run(ends)
            runs += outcome.fresh
            for index, label, more in outcome.runs:
                runs[index] = runs[index].continued_by(more, label)
            chosen = outcome.best
            best, theta, margin_relaxed = (
                chosen.run,
                Placement.from_array(chosen.theta),
                chosen.relaxed,
            )
            exists = outcome.exists
            relaxed_work = (outcome.evaluations, outcome.frame_solves)
            finals = final_evaluations(constrained.relaxed if chosen.relaxed else cost, theta)
            undershoot = timing_undershoot(cost, theta, finals, scenario, retimed)
            if undershoot is not None:
                # The estimate met the timing where Toppra does not: once more, with the
                # estimate's bound tightened by the ratio measured here (referee.py).
                ratio, slowdowns = undershoot
                again = ConstrainedSearch(cost, tightened(scenario, ratio), bounds, bar=bar,
                                          attempt=1)  # fmt: skip
                second = again.run({i: runs[i].history.thetas[-1] for i in range(len(runs))})
                other = Placement.from_array(second.best.theta)
                other_finals = final_evaluations(
                    again.relaxed if second.best.relaxed else cost, other
                )
                other_slowdowns = retimed_slowdowns(cost, other, other_finals, scenario, retimed)
                above = level_of("timing") - 1
                relaxed_work = (relaxed_work[0] + second.evaluations,
                                relaxed_work[1] + second.frame_solves)  # fmt: skip
                faster = [s for s in other_slowdowns if s is not None]
                if (
                    len(faster) == len(other_slowdowns)
                    and max(faster) < max((s for s in slowdowns if s is not None), default=np.inf)
                    and min(second.best.requirements.levels_met, above)
                    >= min(chosen.requirements.levels_met, above)
                ):
                    # (The second round's end points were every run's: its indices are
                    # the runs', its fresh starts numbered after them.)
                    runs += second.fresh
                    for index, label, more in second.runs:
                        runs[index] = runs[index].continued_by(more, f"{label} (timing refereed)")
                    best = second.best.run
                    theta, margin_relaxed, finals = other, second.best.relaxed, other_finals
                    # (``exists`` stays the first round's: the second measured its timing
                    # against the tightened bound, and the levels above it the same way.)
        else:
            finals = final_evaluations(cost, theta)
        if (
            not stopped
            and method != "paper"
            and not scenario.requirements.constrained
            and scenario.ik.joint_margin > 0
            and frames_reached(finals) < frames
        ):
            # (The weighted search alone.) Reaching every frame comes before the
            # joint margin: when no placement found reaches them all inside the
            # margin, finish the best restarts with IK inside the plain limits.
            loose = for_each_take(cost, relaxed_cost)
            ranked = sorted(candidates, key=lambda i: runs[i].final.total)[: scenario.refine]
            bar.reset(total=len(ranked) * max_iterations)
            fine = run_restarts(CostEvaluator(loose, method),
                             [runs[i].history.thetas[-1] for i in ranked], bounds,
                             scenario.descent, max_iterations, workers, None, bar)  # fmt: skip
            k = min(range(len(fine)), key=lambda k: fine[k].final.total)
            loose_theta = Placement.from_array(fine[k].history.thetas[-1])
            loose_finals = final_evaluations(loose, loose_theta)
            if frames_reached(loose_finals) > frames_reached(finals):
                for i, run in zip(ranked, fine, strict=True):
                    runs[i] = runs[i].refined_by(run)
                best, theta, finals, margin_relaxed = ranked[k], loose_theta, loose_finals, True
                relaxed_work = (loose.evaluations, loose.frame_solves)
    finally:
        bar.close()
        limits.restore_original_limits()
    # (With few frames the search stage runs on `cost` itself: count it once.)
    separate = coarse is not None and coarse is not cost
    coarse_work = (
        (coarse.evaluations, coarse.frame_solves) if separate and coarse is not None else (0, 0)
    )
    return Found(
        runs=runs,
        best=best,
        theta=theta,
        finals=finals,
        margin_relaxed=margin_relaxed,
        evaluations=cost.evaluations + coarse_work[0] + relaxed_work[0]
        + sum(run.evaluations for run in runs),
        frame_solves=cost.frame_solves + coarse_work[1] + relaxed_work[1]
        + sum(run.frame_solves for run in runs),
        wall_time=time.perf_counter() - started,
        workers=workers,
        exists=exists,
        retimed=retimed,
    )  # fmt: skip
