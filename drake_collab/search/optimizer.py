"""Random restarts of the descent over θ = (x, y, yaw): :func:`optimize_placement`.

The paper's optimiser: random starts drawn uniformly in the bounds, a
projected descent from each (:mod:`drake_collab.search.descent`), the best restart
wins, every restart's path is kept. ``method="paper"`` evaluates φ with Drake's
IK from the rest posture and central finite differences, as the paper; the
default evaluates the same φ with the batched solver, its exact gradient,
BFGS directions and restarts in parallel processes.
"""

from __future__ import annotations

import enum
import multiprocessing
import numbers
import os
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace
from typing import overload

import numpy as np
import numpy.typing as npt
from pydrake.common.schema import Transform
from pydrake.math import RigidTransform
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from drake_collab.cost.breakdown import CostBreakdown, check_finite, sum_breakdowns
from drake_collab.cost.placement_cost import PlacementCost, check_workspace_model
from drake_collab.cost.summed import SummedCost
from drake_collab.drake.clearance import cell_clearance, exempt_link_frames, human_clearance
from drake_collab.drake.robot import Robot, check_robot, load_robot
from drake_collab.exceptions import (
    ConfigError,
    DrakeCollabError,
    InvalidInputError,
    PlacementWarning,
    WorkerError,
)
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.geometry.transforms import rigid_transform
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.results.history import RestartHistory
from drake_collab.results.multi_take import MultiTakeResult
from drake_collab.results.placement_result import PlacementResult, warn_unreachable
from drake_collab.schema.batch_ik import BatchIkConfig
from drake_collab.schema.cell import Cell
from drake_collab.schema.scenario import BoundsConfig, Scenario
from drake_collab.schema.solvers import DescentConfig, IkConfig
from drake_collab.schema.weights import CostWeights
from drake_collab.search.callback import PlacementCallback
from drake_collab.search.descent import Stopped, descend, finite_difference_gradient
from drake_collab.search.lbfgs import descend_lbfgsb
from drake_collab.workspace import plausibility as plausibility
from drake_collab.workspace.density import WorkspaceDensity

__all__ = [
    "FROM_SCENARIO",
    "default_bounds",
    "final_evaluation",
    "optimize_placement",
    "resolve_scenario",
]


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
    base = robot.workspace_center[:2]
    tool = 0.0 if tool_offset is None else float(np.linalg.norm(tool_offset.translation()))
    return PlacementBounds.around(reach=robot.reach() + tool, extent=extent, center=base)


# The search runs on one take's cost or on several takes' summed cost.
AnyCost = PlacementCost | SummedCost


def _take_costs(cost: AnyCost) -> list[PlacementCost]:
    return list(cost.costs) if isinstance(cost, SummedCost) else [cost]


def _for_each_take(cost: AnyCost, build: Callable[[PlacementCost], PlacementCost]) -> AnyCost:
    """``build`` applied to the cost, or to every take's cost of a summed one."""
    if isinstance(cost, SummedCost):
        return SummedCost([build(c) for c in cost.costs], names=cost.names)
    return build(cost)


class _Evaluator:
    """φ(θ) as each method computes it.

    * ``"paper"``: every evaluation builds and solves each frame's Drake
      ``InverseKinematics`` program from the rest posture.
    * ``"default"``: the batched solver of the same soft-IK objective along
      the path (the first frame from the rest posture, then every frame from
      its answer, as a robot following the path would), and the exact
      gradient by implicit differentiation of the IK answers (no extra
      solves) instead of six more evaluations for central differences.
    * ``warm=True`` (the default method's keyframe stage): every evaluation
      starts each frame from its answer at the last accepted θ. About 3× fewer
      solver iterations, but φ then depends on the path the descent took
      (frames can drift onto another branch of the redundant arm's IK while
      the demonstration is partly out of reach), so it only finds the basin:
      the refinement on all frames starts cold.
    """

    def __init__(self, cost: AnyCost, method: str, *, warm: bool = False):
        self.cost = cost
        self.method = method
        # A summed cost has no one IK answer to start from: it starts cold.
        self.warm = warm and method != "paper" and isinstance(cost, PlacementCost)
        takes = _take_costs(cost)
        # The paper's IK starts every frame from the rest posture.
        rest = [np.tile(cost.robot.rest_posture, (c.num_frames, 1)) for c in takes]
        self._from_rest: Callable[[np.ndarray], CostBreakdown]
        if isinstance(cost, SummedCost):
            summed = cost
            self._from_rest = lambda theta: summed.evaluate(theta, q_init=rest, backend="drake")
        else:
            one = cost
            self._from_rest = lambda theta: one.evaluate(theta, q_init=rest[0], backend="drake")
        self.q_accepted: np.ndarray | None = None
        # The descent's metric: how far every point of every take moves.
        self.points_xy = np.vstack(
            [
                np.vstack([c.demo.robot.positions[:, :2], c.demo.human.positions[:, :2]])
                for c in takes
            ]
        )

    def breakdown(self, theta: np.ndarray) -> tuple[CostBreakdown, np.ndarray | None]:
        """φ(θ) and, where the method has it for free, dφ/dθ (else None)."""
        if self.method == "paper":
            breakdown = self._from_rest(theta)
            gradient = None
        elif isinstance(self.cost, SummedCost):
            breakdown, gradient = self.cost.evaluate_with_gradient(theta)
        else:
            breakdown, gradient = self.cost.evaluate_with_gradient(theta, q_init=self.q_accepted)
        check_finite(breakdown, np.asarray(theta, dtype=float))
        return breakdown, gradient

    def accept(self, breakdown: CostBreakdown | None) -> None:
        """The descent moved to the θ of ``breakdown`` (None: a new restart)."""
        if self.warm:
            self.q_accepted = None if breakdown is None or breakdown.ik is None else breakdown.ik.q

    def direction(self, config: DescentConfig) -> str:
        """The descent's directions; ``"auto"``: steepest for the paper, BFGS otherwise."""
        if config.direction != "auto":
            return config.direction
        return "steepest" if self.method == "paper" else "bfgs"

    def descend(
        self,
        theta0: np.ndarray,
        bounds: PlacementBounds,
        config: DescentConfig,
        max_iterations: int,
        on_iteration: Callable[[int, np.ndarray, float], bool | None],
    ) -> tuple[RestartHistory, CostBreakdown]:
        """One restart from θ0 (see :func:`drake_collab.search.descent.descend`)."""
        direction = self.direction(config)
        if direction == "lbfgsb":
            return descend_lbfgsb(self, theta0, bounds, config, max_iterations, on_iteration)
        return descend(self, theta0, bounds, config, max_iterations, on_iteration,
                       bfgs=direction == "bfgs")  # fmt: skip

    def value(self, theta: np.ndarray) -> float:
        return self.breakdown(theta)[0].total

    def gradient(
        self, theta: np.ndarray, known: np.ndarray | None, steps: np.ndarray
    ) -> np.ndarray:
        if known is not None:
            return known
        return finite_difference_gradient(self.value, theta, steps)[0]


@dataclass
class _Run:
    """One restart's outcome, as a worker process sends it back."""

    history: RestartHistory
    final: CostBreakdown
    evaluations: int = 0
    frame_solves: int = 0

    @property
    def stopped(self) -> bool:
        return self.history.stop_reason == "callback"

    def refined_by(self, fine: _Run) -> _Run:
        """This keyframe run continued by its full-resolution refinement."""
        path = RestartHistory(
            np.vstack([self.history.thetas, fine.history.thetas[1:]]),
            np.concatenate([self.history.costs, fine.history.costs[1:]]),
            f"{self.history.stop_reason}; refined on all frames: {fine.history.stop_reason}",
            coarse_iterates=len(self.history.costs),
        )
        return _Run(
            path,
            fine.final,
            self.evaluations + fine.evaluations,
            self.frame_solves + fine.frame_solves,
        )


def _worker_count(workers: int | None, restarts: int, callback: object) -> int:
    if callback is not None or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if workers is None:
        workers = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1)
        )
    return max(1, min(int(workers), restarts))


def _restarts_in_series(
    evaluator: _Evaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    callback: PlacementCallback | None,
    bar: tqdm,
) -> list[_Run]:
    runs = []
    for restart, theta0 in enumerate(starts):
        done = 0

        def on_iteration(iteration: int, theta: np.ndarray, value: float,
                         restart: int = restart) -> bool | None:  # fmt: skip
            nonlocal done
            done += 1
            bar.update(1)
            bar.set_postfix(restart=restart + 1, cost=f"{value:.4g}")
            if callback is not None:
                return callback(restart, iteration, Placement.from_array(theta), value)
            return True

        try:
            path, final = evaluator.descend(theta0, bounds, descent, max_iterations, on_iteration)
        except Stopped as stop:
            runs.append(_Run(*stop.args))
            break
        bar.update(max_iterations - done)
        runs.append(_Run(path, final))
    return runs


# What a worker process needs for every restart it runs. It is set once per
# process by the pool's initializer and inherited through fork (never
# pickled: a MultibodyPlant cannot be); the parent never reads it.
_WORKER_JOB: tuple[_Evaluator, PlacementBounds, DescentConfig, int] | None = None


def _start_worker(
    evaluator: _Evaluator, bounds: PlacementBounds, descent: DescentConfig, max_iterations: int
) -> None:
    global _WORKER_JOB
    _WORKER_JOB = (evaluator, bounds, descent, max_iterations)


def _run_restart(theta0: np.ndarray) -> _Run:
    """One restart in a worker process; its work is counted and sent back with it."""
    assert _WORKER_JOB is not None, "the worker's initializer did not run"
    evaluator, bounds, descent, max_iterations = _WORKER_JOB
    cost = evaluator.cost
    evaluations, solves = cost.evaluations, cost.frame_solves
    path, final = evaluator.descend(theta0, bounds, descent, max_iterations, lambda *args: True)
    return _Run(path, final, cost.evaluations - evaluations, cost.frame_solves - solves)


def _restarts_in_processes(
    evaluator: _Evaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    bar: tqdm,
) -> list[_Run]:
    """Restarts shared among forked processes, each taken by the next free worker.

    A worker killed by the operating system (out of memory, a crash in native
    code) breaks the pool: that is an error here, never a hang.
    """
    context = multiprocessing.get_context("fork")
    runs: list[_Run | None] = [None] * len(starts)
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=_start_worker,
        initargs=(evaluator, bounds, descent, max_iterations),
    ) as pool:
        futures = {pool.submit(_run_restart, theta): i for i, theta in enumerate(starts)}
        try:
            for future in as_completed(futures):
                runs[futures[future]] = future.result()
                bar.update(max_iterations)
        except BrokenProcessPool as err:
            raise WorkerError(
                "a worker process died while running the restarts (killed by the operating "
                "system, e.g. out of memory, or crashed in native code); rerun with "
                "workers=1 to run them in this process"
            ) from err
        except DrakeCollabError:
            raise
        except Exception as err:  # noqa: BLE001 - any failure inside a worker
            raise WorkerError(f"a restart failed in a worker process: {err!r}") from err
        finally:
            for future in futures:
                future.cancel()
    assert all(run is not None for run in runs)
    return runs  # type: ignore[return-value]


def _restarts(
    evaluator: _Evaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    callback: PlacementCallback | None,
    bar: tqdm,
) -> list[_Run]:
    if workers > 1 and len(starts) > 1:
        return _restarts_in_processes(
            evaluator, starts, bounds, descent, max_iterations, min(workers, len(starts)), bar
        )
    return _restarts_in_series(evaluator, starts, bounds, descent, max_iterations, callback, bar)


def _keyframe_cost(cost: AnyCost, keyframes: int | None) -> AnyCost | None:
    """φ on ``keyframes`` evenly spread frames, its frame sums scaled to all N frames.

    With N ≤ keyframes every frame is kept (the search stage then differs from
    the refinement only by its warm starts). None: no search stage.
    The human term depends only on the first frame, which is always kept.
    A summed cost: each take on its own keyframes.
    """
    if keyframes is None:
        return None
    count = int(keyframes)
    return _for_each_take(cost, lambda take: _keyframes_of(take, count))


def _keyframes_of(cost: PlacementCost, keyframes: int) -> PlacementCost:
    demo = cost.demo
    if demo.num_frames <= keyframes:
        return cost
    index = np.unique(np.round(np.linspace(0, demo.num_frames - 1, keyframes)).astype(int))
    scale = demo.num_frames / len(index)
    w = cost.weights
    weights = replace(
        w,
        accuracy=w.accuracy * scale,
        orientation=w.orientation * scale,
        joints=w.joints * scale,
        workspace=w.workspace * scale,
        tempo=w.tempo * scale,
        clearance=w.clearance * scale,
    )
    return PlacementCost(
        cost.robot,
        demo.resample_at(demo.times[index]),
        cost.workspace_model,
        weights=weights,
        ik_config=cost.ik_config,
        batch_config=cost.batch_config,
        tool_offset=cost.tool_offset,
        x_center=cost.x_center,
        z_offset=cost.z_offset,
        cell=cost.cell,
        clearance=cost.clearance_config,
    )


def final_evaluation(cost: PlacementCost, theta: Placement | npt.ArrayLike) -> CostBreakdown:
    """φ(θ) as every method reports it: Drake's IK polishing the batched path solve.

    The batched solver follows the path on one branch of the redundant arm's
    IK (the first frame from the rest posture); Drake's ``InverseKinematics``
    then re-solves every frame from that answer. The joint path is continuous,
    the numbers are Drake's, and they depend on θ alone, not on the method
    or the search that found θ.
    """
    path = cost.evaluate(theta, backend="batch").ik
    assert path is not None
    return cost.evaluate(theta, q_init=path.q, backend="drake")


class _FromScenario(enum.Enum):
    """Marks a keyword argument of :func:`optimize_placement` the caller did not give."""

    VALUE = 0


FROM_SCENARIO = _FromScenario.VALUE


def _as_transform(tool_offset: object) -> Transform:
    """A user's X_EH (RigidTransform, 4×4 array or schema Transform) as a schema Transform."""
    if isinstance(tool_offset, Transform):
        return tool_offset
    return Transform(rigid_transform(tool_offset))


def _takes(demo: object, demos: object) -> list[CollaborativeDemo]:
    """The demonstrations to place: ``demo`` alone, or every one of ``demos``."""
    if demos is None:
        if demo is None:
            raise InvalidInputError(
                "no demonstration given: pass demo, or demos=[...] for one placement of "
                "several takes"
            )
        takes = [demo]
    elif demo is not None:
        raise InvalidInputError("pass demo or demos=[...], not both")
    elif isinstance(demos, CollaborativeDemo) or not isinstance(demos, list | tuple):
        raise InvalidInputError(
            f"demos must be a list of CollaborativeDemo, got {type(demos).__name__}"
        )
    elif not demos:
        raise InvalidInputError("demos is empty: give at least one demonstration")
    else:
        takes = list(demos)
    for k, take in enumerate(takes):
        label = "demo" if demos is None else f"demos[{k}]"
        if not isinstance(take, CollaborativeDemo):
            raise InvalidInputError(
                f"{label} must be a CollaborativeDemo, got {type(take).__name__}"
            )
        if take.num_frames < 2:
            raise InvalidInputError(
                f"{label} '{take.name or 'demo'}' has {take.num_frames} frame: a placement "
                "needs a path of at least 2 frames"
            )
    return takes  # type: ignore[return-value]


def _check_inputs(workspace_model: object, callback: object) -> None:
    check_workspace_model(workspace_model)
    if callback is not None and not callable(callback):
        raise InvalidInputError(f"callback must be callable, got {type(callback).__name__}")


def _as_starts(starts: object) -> list[list[float]]:
    """Placements or (x, y, yaw) triples as the scenario's ``starts`` list."""
    if isinstance(starts, np.ndarray) and starts.ndim == 2:
        starts = list(starts)
    elif isinstance(starts, Placement | np.ndarray) or not isinstance(starts, list | tuple):
        starts = [starts]
    out = []
    for k, start in enumerate(starts):
        values = start.to_array() if isinstance(start, Placement) else start
        try:
            theta = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as err:
            raise InvalidInputError(f"starts[{k}] is not (x, y, yaw): {start!r}") from err
        if theta.shape != (3,) or not np.all(np.isfinite(theta)):
            raise InvalidInputError(
                f"starts[{k}] must be a Placement or 3 finite numbers (x [m], y [m], yaw [rad]), "
                f"got {start!r}"
            )
        out.append(theta.tolist())
    return out


def resolve_scenario(
    scenario: Scenario | None = None,
    **overrides: object,
) -> Scenario:
    """``scenario`` (default ``Scenario()``) with the given overrides, validated, canonical.

    Overrides use :func:`optimize_placement`'s keyword names; a value of None
    (or :data:`FROM_SCENARIO` for ``keyframes``) keeps the scenario's own.
    """
    base = Scenario() if scenario is None else scenario
    if not isinstance(base, Scenario):
        raise InvalidInputError(f"scenario must be a Scenario, got {type(base).__name__}")
    names = {"ik_config": "ik", "batch_config": "batch"}
    given: dict[str, object] = {}
    for name, value in overrides.items():
        if value is None or value is FROM_SCENARIO:
            continue
        if name == "bounds":
            if not isinstance(value, PlacementBounds):
                raise InvalidInputError(
                    f"bounds must be a PlacementBounds, got {type(value).__name__}"
                )
            value = BoundsConfig.from_bounds(value)
        elif name == "tool_offset":
            value = _as_transform(value)
        elif name == "x_center":
            center = np.asarray(value, dtype=float)
            if center.shape != (3,) or not np.all(np.isfinite(center)):
                raise InvalidInputError(f"x_center must be 3 finite numbers [m], got {value!r}")
            value = center.tolist()
        elif name == "starts":
            value = _as_starts(value)
        elif name in ("z_offset",):
            value = float(value)  # type: ignore[arg-type]
        elif name in ("restarts", "seed", "max_iterations", "workers", "keyframes", "refine"):
            if isinstance(value, numbers.Integral) and not isinstance(value, bool):
                value = int(value)
        given[names.get(name, name)] = value
    if overrides.get("keyframes", FROM_SCENARIO) is None:
        given["keyframes"] = None
    try:
        return base.with_overrides(**given).canonical()
    except ConfigError as err:
        raise ConfigError(str(err).removeprefix("scenario: ")) from err


@overload
def optimize_placement(
    demo: CollaborativeDemo,
    workspace_model: WorkspaceDensity,
    robot: Robot | None = None,
    *,
    demos: None = None,
    scenario: Scenario | None = None,
    weights: CostWeights | None = None,
    bounds: PlacementBounds | None = None,
    restarts: int | None = None,
    seed: int | None = None,
    ik_config: IkConfig | None = None,
    batch_config: BatchIkConfig | None = None,
    tool_offset: RigidTransform | np.ndarray | Transform | None = None,
    z_offset: float | None = None,
    x_center: npt.ArrayLike | None = None,
    max_iterations: int | None = None,
    descent: DescentConfig | None = None,
    method: str | None = None,
    workers: int | None = None,
    keyframes: int | None | _FromScenario = FROM_SCENARIO,
    refine: int | None = None,
    starts: Sequence[Placement | npt.ArrayLike] | None = None,
    cell: Cell | None = None,
    callback: PlacementCallback | None = None,
    progress: bool = True,
    check_plausible: bool = True,
) -> PlacementResult: ...


@overload
def optimize_placement(
    demo: None = None,
    workspace_model: WorkspaceDensity | None = None,
    robot: Robot | None = None,
    *,
    demos: Sequence[CollaborativeDemo],
    scenario: Scenario | None = None,
    weights: CostWeights | None = None,
    bounds: PlacementBounds | None = None,
    restarts: int | None = None,
    seed: int | None = None,
    ik_config: IkConfig | None = None,
    batch_config: BatchIkConfig | None = None,
    tool_offset: RigidTransform | np.ndarray | Transform | None = None,
    z_offset: float | None = None,
    x_center: npt.ArrayLike | None = None,
    max_iterations: int | None = None,
    descent: DescentConfig | None = None,
    method: str | None = None,
    workers: int | None = None,
    keyframes: int | None | _FromScenario = FROM_SCENARIO,
    refine: int | None = None,
    starts: Sequence[Placement | npt.ArrayLike] | None = None,
    cell: Cell | None = None,
    callback: PlacementCallback | None = None,
    progress: bool = True,
    check_plausible: bool = True,
) -> MultiTakeResult: ...


def optimize_placement(
    demo: CollaborativeDemo | None = None,
    workspace_model: WorkspaceDensity | None = None,
    robot: Robot | None = None,
    *,
    demos: Sequence[CollaborativeDemo] | None = None,
    scenario: Scenario | None = None,
    weights: CostWeights | None = None,
    bounds: PlacementBounds | None = None,
    restarts: int | None = None,
    seed: int | None = None,
    ik_config: IkConfig | None = None,
    batch_config: BatchIkConfig | None = None,
    tool_offset: RigidTransform | np.ndarray | Transform | None = None,
    z_offset: float | None = None,
    x_center: npt.ArrayLike | None = None,
    max_iterations: int | None = None,
    descent: DescentConfig | None = None,
    method: str | None = None,
    workers: int | None = None,
    keyframes: int | None | _FromScenario = FROM_SCENARIO,
    refine: int | None = None,
    starts: Sequence[Placement | npt.ArrayLike] | None = None,
    cell: Cell | None = None,
    callback: PlacementCallback | None = None,
    progress: bool = True,
    check_plausible: bool = True,
) -> PlacementResult | MultiTakeResult:
    """Find the placement θ* = (x, y, yaw) of ``demo`` that minimises φ(θ).

    With ``demos=[...]`` instead (several takes of one task): the one θ* that
    minimises Φ(θ) = Σ_k φ_k(θ), a layout that serves every take
    (:class:`~drake_collab.cost.summed.SummedCost`); the answer is a
    :class:`~drake_collab.MultiTakeResult` with each take measured at θ*.

    The problem is ``scenario`` (default ``Scenario()``: the iiwa14, default
    weights, 8 restarts, seed 0); every keyword argument below that is given
    (not None) overrides the scenario's field of the same meaning. Everything
    is checked before the search starts; the result carries the scenario as
    solved (``result.scenario``), and running it again gives the same θ* to
    the bit.

    Args:
        demo: the human–human demonstration (its ``robot`` part is the arm's),
            at least 2 frames, positions [m].
        workspace_model: (required) where humans work in the cell: a fitted
            :class:`~drake_collab.HumanWorkspaceModel` or any object with
            ``density``, ``log_density`` and ``log_density_gradient`` of (M, 3)
            positions [m] (:class:`~drake_collab.workspace.density.WorkspaceDensity`).
        demos: several demonstrations (takes) placed together, in place of
            ``demo``; each as ``demo``, lengths may differ. Keyframes then start
            cold (no one IK answer to start the takes from).
        robot: the robot; default: ``load_robot(scenario.robot)`` (the iiwa14). A
            ``Robot.from_plant`` robot works the same (the scenario then
            records no robot source).
        scenario: the problem's settings (:class:`~drake_collab.Scenario`).
        weights: the cost's α's (:class:`~drake_collab.CostWeights`).
        bounds: the search box, x, y [m], yaw [rad] (default:
            :func:`default_bounds`).
        restarts: number of random starts, drawn uniformly in the bounds (≥ 1).
        seed: seed of those starts (an integer ≥ 0); the same seed gives the same result.
        ik_config: the soft-IK objective (weights [1/m², 1/rad²], tolerances [m, rad]).
        batch_config: the batched solver's settings (iterations, tolerance [rad]).
        tool_offset: X_EH, the demonstrated wrist frame H in the end-effector frame E
            (a ``RigidTransform``, a 4×4 array [m] or a ``schema.Transform``).
        z_offset: fixed height [m] added to the demonstration.
        x_center: workspace centre p_W [m] (default: the robot's shoulder).
        max_iterations: descent iterations per restart at most.
        descent: the descent's step and line-search settings.
        method: ``"default"`` (batched soft IK along the path, exact gradients,
            BFGS directions, keyframes then all frames, parallel restarts) or
            ``"paper"`` (every evaluation builds and solves every frame's Drake IK
            program from the rest posture; central differences; steepest
            descent). Both minimise the same φ and report
            :func:`final_evaluation` at θ*.
        workers: processes the restarts are shared among (default: the number
            of cores, at most the number of restarts); 1 runs in this process.
            Needs the ``fork`` start method (Linux); elsewhere runs serially.
            A worker that dies raises :class:`~drake_collab.exceptions.WorkerError`.
        keyframes: default method only: the restarts descend, warm-started, on
            φ evaluated on this many evenly spread frames (frame sums scaled to
            all frames; every frame if there are fewer), then the ``refine`` best
            continue cold on every frame, so θ* is a local optimum of the full
            φ. None: every restart descends cold on every frame.
        refine: how many keyframe restarts are finished on every frame.
        starts: placements to start from besides the random restarts, each a
            Placement or (x [m], y [m], yaw [rad]) inside the bounds (say, each
            take's own θ* for ``demos=[...]``); each is finished on every frame.
        cell: the robot's surroundings (:class:`~drake_collab.Cell`), recorded in
            the scenario.
        callback: ``callback(restart, iteration, theta: Placement, cost: float)``;
            returning False stops the whole run (the best so far is returned).
            A callback runs the restarts in this process (workers = 1).
        progress: show a progress bar over restarts × iterations.
        check_plausible: check the inputs look like people's wrists in metres
            (heights, extents: a warning) and that the workspace model and the
            demonstration are on one scale (within ×20, else an error: mm beside
            m, say). False: "I mean it", no check.
    """
    takes = _takes(demo, demos)
    _check_inputs(workspace_model, callback)
    assert workspace_model is not None  # checked above
    scenario = resolve_scenario(
        scenario,
        weights=weights,
        bounds=bounds,
        restarts=restarts,
        seed=seed,
        ik_config=ik_config,
        batch_config=batch_config,
        tool_offset=tool_offset,
        z_offset=z_offset,
        x_center=x_center,
        max_iterations=max_iterations,
        descent=descent,
        method=method,
        workers=workers,
        keyframes=keyframes,
        refine=refine,
        starts=starts,
        cell=cell,
    )
    if check_plausible:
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
    cost: AnyCost = costs[0] if demos is None else SummedCost(costs)
    found = _search(cost, scenario, search_bounds, callback=callback, progress=progress)
    with_cell, cell_error = _robot_with_cell(robot, scenario)
    if cell_error is not None:
        warnings.warn(f"no cell clearance reported: {cell_error}", PlacementWarning, stacklevel=2)
    summed = sum_breakdowns(found.finals)
    results = []
    for k, (take_cost, final) in enumerate(zip(costs, found.finals, strict=True)):
        tie = {} if demos is None else MultiTakeResult.take_metadata(
            k, len(costs), summed, found.best
        )  # fmt: skip
        results.append(
            _take_result(
                take_cost,
                final,
                found,
                robot=robot,
                scenario=scenario,
                with_cell=with_cell,
                metadata=tie,
            )  # fmt: skip
        )
    for result in results:
        warn_unreachable(result)
    if found.margin_relaxed:
        worst = np.min([r.joint_margin.min(axis=0) for r in results], axis=0)
        j = int(np.argmin(worst))
        warnings.warn(
            f"no placement found reaches every frame with every joint "
            f"{np.rad2deg(scenario.ik.joint_margin):.0f}° inside its limits; the answer uses "
            f"the plain limits (smallest margin {np.rad2deg(worst[j]):.1f}° at "
            f"{results[0].joint_names[j]})",
            PlacementWarning,
            stacklevel=2,
        )
    if demos is None:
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


@dataclass
class _Found:
    """What the restarts found: θ*, each take's final φ there, and the work it took."""

    runs: list[_Run]
    best: int
    theta: Placement
    finals: list[CostBreakdown]
    margin_relaxed: bool
    evaluations: int
    frame_solves: int
    wall_time: float
    workers: int


def _final_evaluations(cost: AnyCost, theta: Placement) -> list[CostBreakdown]:
    """:func:`final_evaluation` of every take at θ, counted as the cost's own work."""
    if isinstance(cost, PlacementCost):
        return [final_evaluation(cost, theta)]
    # Two evaluations, as final_evaluation: the batched path, then Drake's polish.
    with cost.counting(evaluations=2):
        return [final_evaluation(c, theta) for c in cost.costs]


def _reached(finals: list[CostBreakdown]) -> int:
    """Frames reached, over every take."""
    return sum(int(f.ik.success.sum()) for f in finals if f.ik is not None)


def _search(
    cost: AnyCost,
    scenario: Scenario,
    bounds: PlacementBounds,
    *,
    callback: PlacementCallback | None,
    progress: bool,
) -> _Found:
    """The restarts, the refinement on every frame and the joint-margin fallback."""
    method = scenario.method
    rng = np.random.default_rng(scenario.seed)
    starts = [bounds.sample(rng) for _ in range(scenario.restarts)]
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
    worker_count = _worker_count(scenario.workers, len(starts), callback)
    coarse = _keyframe_cost(cost, scenario.keyframes) if method != "paper" else None
    frames = sum(c.num_frames for c in _take_costs(cost))
    started = time.perf_counter()
    bar = tqdm(
        total=len(starts) * max_iterations,
        disable=not progress,
        desc="placement",
        unit="it",
        leave=False,
    )
    relaxed_work = (0, 0)
    # The batched solver works on many tiny (7×7) systems: BLAS threads only
    # add overhead there (measured 2–5× slower), and worker processes are the
    # parallelism that pays.
    limits = threadpool_limits(limits=1)
    try:
        search = _Evaluator(coarse or cost, method, warm=coarse is not None)
        # A start the caller gave skips the keyframe stage: it descends on every
        # frame from where it is, so θ* is never worse than it (descent never
        # goes up).
        staged = starts[: len(starts) - len(given)] if coarse is not None else starts
        runs = _restarts(search, staged, bounds, scenario.descent, max_iterations, worker_count,
                         callback, bar)  # fmt: skip
        if coarse is not None and not any(run.stopped for run in runs):
            # Finish the most promising restarts on every frame: θ* is a local
            # optimum of the full-resolution φ, whatever the keyframes said.
            ranked = [
                int(i) for i in np.argsort([run.final.total for run in runs])[: scenario.refine]
            ]
            bar.reset(total=(len(ranked) + len(given)) * max_iterations)
            fine = _restarts(
                _Evaluator(cost, method),
                [runs[i].history.thetas[-1] for i in ranked] + [starts[i] for i in given],
                bounds,
                scenario.descent,
                max_iterations,
                worker_count,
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
        finals = _final_evaluations(cost, theta)
        margin_relaxed = False
        stopped = any(run.stopped for run in runs)  # the callback said stop: stop
        if (
            not stopped
            and method != "paper"
            and scenario.ik.joint_margin > 0
            and _reached(finals) < frames
        ):
            # Reaching every frame comes before the joint margin: when no
            # placement found reaches them all inside the margin, finish the
            # best restarts with IK inside the plain limits.
            loose = _for_each_take(cost, _relaxed_cost)
            ranked = sorted(candidates, key=lambda i: runs[i].final.total)[: scenario.refine]
            bar.reset(total=len(ranked) * max_iterations)
            fine = _restarts(_Evaluator(loose, method),
                             [runs[i].history.thetas[-1] for i in ranked], bounds,
                             scenario.descent, max_iterations, worker_count, None, bar)  # fmt: skip
            k = min(range(len(fine)), key=lambda k: fine[k].final.total)
            loose_theta = Placement.from_array(fine[k].history.thetas[-1])
            loose_finals = _final_evaluations(loose, loose_theta)
            if _reached(loose_finals) > _reached(finals):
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
    return _Found(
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
        workers=worker_count,
    )  # fmt: skip


def _take_result(
    cost: PlacementCost,
    final: CostBreakdown,
    found: _Found,
    *,
    robot: Robot,
    scenario: Scenario,
    with_cell: Robot | None,
    metadata: dict,
) -> PlacementResult:
    """One take's :class:`PlacementResult` at the θ* the search found."""
    ik = final.ik
    assert ik is not None
    placed = cost.placed(found.theta)
    return PlacementResult(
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
        metadata={
            "workers": found.workers,
            "joint_margin_relaxed": found.margin_relaxed,
            **metadata,
        },  # fmt: skip
        scenario=scenario,
        human_comfort=cost.human_comfort(placed),
        **_exact_clearances(robot, with_cell, scenario, cost, placed, ik.q),
    )


def _robot_with_cell(robot: Robot, scenario: Scenario) -> tuple[Robot | None, str | None]:
    """The robot in a diagram that holds the cell's geometry (None: no cell), or why not.

    The cell's geometry must be in the robot's diagram: a robot rebuilt from
    its source with the cell, or a user's plant that already holds it.
    """
    if robot.scene_graph is None or scenario.cell is None:
        return None, None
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
    out: dict[str, np.ndarray | None] = {"clearance": None, "human_clearance": None}
    if robot.scene_graph is None:
        return out
    if with_cell is not None:
        try:
            out["clearance"] = cell_clearance(with_cell, q)
        except DrakeCollabError as err:
            # stacklevel: the caller of optimize_placement (via _take_result).
            warnings.warn(f"no cell clearance reported: {err}", PlacementWarning, stacklevel=4)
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


def _relaxed_cost(cost: PlacementCost) -> PlacementCost:
    """The same φ with the IK answers inside the plain joint limits (no margin)."""
    return PlacementCost(
        cost.robot,
        cost.demo,
        cost.workspace_model,
        weights=cost.weights,
        ik_config=replace(cost.ik_config, joint_margin=0.0),
        batch_config=cost.batch_config,
        tool_offset=cost.tool_offset,
        x_center=cost.x_center,
        z_offset=cost.z_offset,
        cell=cost.cell,
        clearance=cost.clearance_config,
    )
