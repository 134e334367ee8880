"""Random restarts of the descent over θ = (x, y, yaw): :func:`optimize_placement`.

The paper's optimiser: random starts drawn uniformly in the bounds, a
projected descent from each (:mod:`drake_collab.descent`), the best restart
wins, every restart's path is kept. ``method="paper"`` evaluates φ with Drake's
IK from the rest posture and central finite differences, as the paper; the
default evaluates the same φ with the batched solver, its exact gradient,
BFGS directions and restarts in parallel processes.
"""

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from drake_collab.cost import CostBreakdown, CostWeights, PlacementCost
from drake_collab.demo import CollaborativeDemo
from drake_collab.descent import (
    DescentConfig,
    Stopped,
    descend,
    finite_difference_gradient,
)
from drake_collab.exceptions import ConfigError, DrakeCollabError, InvalidInputError
from drake_collab.ik import IkConfig
from drake_collab.placement import Placement, PlacementBounds
from drake_collab.result import PlacementResult, RestartHistory, warn_unreachable
from drake_collab.robot import Robot, load_robot

__all__ = ["default_bounds", "final_evaluation", "optimize_placement"]

METHODS = ("default", "paper")


def default_bounds(
    robot: Robot, demo: CollaborativeDemo, *, tool_offset=None
) -> PlacementBounds:
    """A square around the robot's base sized from its reach and the demo's extent.

    The reach is the shoulder-to-flange length plus the tool offset's ‖p_EH‖
    [m] (the targets are the tool frame H).
    """
    extent = float(np.max(np.linalg.norm(demo.robot.positions[:, :2], axis=1)))
    base = robot.workspace_center[:2]
    tool = 0.0 if tool_offset is None else float(np.linalg.norm(tool_offset.translation()))
    return PlacementBounds.around(reach=robot.reach() + tool, extent=extent, center=base)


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

    def __init__(self, cost: PlacementCost, method: str, *, warm: bool = False):
        self.cost = cost
        self.method = method
        self.warm = warm and method != "paper"
        self.rest = np.tile(cost.robot.rest_posture, (cost.num_frames, 1))
        self.q_accepted = None
        demo = cost.demo
        self.points_xy = np.vstack([demo.robot.positions[:, :2], demo.human.positions[:, :2]])

    def breakdown(self, theta) -> tuple[CostBreakdown, np.ndarray | None]:
        """φ(θ) and, where the method has it for free, dφ/dθ (else None)."""
        if self.method == "paper":
            return self.cost.evaluate(theta, q_init=self.rest, backend="drake"), None
        return self.cost.evaluate_with_gradient(theta, q_init=self.q_accepted)

    def accept(self, breakdown: CostBreakdown | None) -> None:
        """The descent moved to the θ of ``breakdown`` (None: a new restart)."""
        if self.warm:
            self.q_accepted = None if breakdown is None else breakdown.ik.q

    def bfgs(self, config: DescentConfig) -> bool:
        """Whether the descent uses BFGS directions ("auto": all but the paper's method)."""
        return config.direction == "bfgs" or (config.direction == "auto" and self.method != "paper")

    def descend(self, theta0, bounds, config, max_iterations, on_iteration):
        """One restart from θ0 (see :func:`drake_collab.descent.descend`)."""
        return descend(self, theta0, bounds, config, max_iterations, on_iteration,
                       bfgs=self.bfgs(config))

    def value(self, theta) -> float:
        return self.breakdown(theta)[0].total

    def gradient(self, theta, known, steps) -> np.ndarray:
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

    def refined_by(self, fine: "_Run") -> "_Run":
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


def _worker_count(workers, restarts: int, callback) -> int:
    if workers is not None and int(workers) < 1:
        raise InvalidInputError(f"workers must be >= 1, got {workers}")
    if callback is not None or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if workers is None:
        workers = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1)
        )
    return max(1, min(int(workers), restarts))


def _restarts_in_series(evaluator, starts, bounds, descent, max_iterations, callback, bar):
    runs = []
    for restart, theta0 in enumerate(starts):
        done = 0

        def on_iteration(iteration, theta, value, restart=restart):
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


def _worker(evaluator, jobs, bounds, descent, max_iterations, queue) -> None:
    """Run the restarts ``jobs`` [(index, θ0)] and send each outcome to ``queue``."""
    try:
        for index, theta0 in jobs:
            cost = evaluator.cost
            evaluations, solves = cost.evaluations, cost.frame_solves
            path, final = evaluator.descend(
                theta0, bounds, descent, max_iterations, lambda *args: True
            )
            run = _Run(path, final, cost.evaluations - evaluations, cost.frame_solves - solves)
            queue.put((index, run, None))
    except Exception:  # noqa: BLE001 - reported to the parent, which raises
        queue.put((-1, None, traceback.format_exc()))


def _restarts_in_processes(evaluator, starts, bounds, descent, max_iterations, workers, bar):
    """Restarts shared among forked processes (the robot's plant is never pickled)."""
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    jobs = [
        [(i, theta) for i, theta in enumerate(starts) if i % workers == k] for k in range(workers)
    ]
    processes = [
        context.Process(
            target=_worker,
            args=(evaluator, job, bounds, descent, max_iterations, queue),
            daemon=True,
        )
        for job in jobs
    ]
    for process in processes:
        process.start()
    runs: list[_Run | None] = [None] * len(starts)
    try:
        for _ in starts:
            index, run, error = queue.get()
            if error is not None:
                raise DrakeCollabError(f"a restart failed in a worker process:\n{error}")
            runs[index] = run
            bar.update(max_iterations)
    finally:
        for process in processes:
            if process.is_alive():
                process.terminate()
            process.join()
    return runs


def _restarts(evaluator, starts, bounds, descent, max_iterations, workers, callback, bar):
    if workers > 1:
        return _restarts_in_processes(
            evaluator, starts, bounds, descent, max_iterations, min(workers, len(starts)), bar
        )
    return _restarts_in_series(evaluator, starts, bounds, descent, max_iterations, callback, bar)


def _keyframe_cost(cost: PlacementCost, keyframes: int | None) -> PlacementCost | None:
    """φ on ``keyframes`` evenly spread frames, its frame sums scaled to all N frames.

    With N ≤ keyframes every frame is kept (the search stage then differs from
    the refinement only by its warm starts). None: no search stage.
    The human term depends only on the first frame, which is always kept.
    """
    demo = cost.demo
    if keyframes is None:
        return None
    if demo.num_frames <= int(keyframes):
        return cost
    index = np.unique(np.round(np.linspace(0, demo.num_frames - 1, int(keyframes))).astype(int))
    scale = demo.num_frames / len(index)
    w = cost.weights
    weights = replace(
        w,
        accuracy=w.accuracy * scale,
        orientation=w.orientation * scale,
        joints=w.joints * scale,
        workspace=w.workspace * scale,
    )
    return PlacementCost(
        cost.robot,
        demo.resample_at(demo.times[index]),
        cost.workspace_model,
        weights=weights,
        ik_config=cost.ik_config,
        tool_offset=cost.tool_offset,
        x_center=cost.x_center,
        z_offset=cost.z_offset,
    )


def final_evaluation(cost: PlacementCost, theta) -> CostBreakdown:
    """φ(θ) as every method reports it: Drake's IK polishing the batched path solve.

    The batched solver follows the path on one branch of the redundant arm's
    IK (the first frame from the rest posture); Drake's ``InverseKinematics``
    then re-solves every frame from that answer. The joint path is continuous,
    the numbers are Drake's, and they depend on θ alone, not on the method
    or the search that found θ.
    """
    path = cost.evaluate(theta, backend="batch").ik.q
    return cost.evaluate(theta, q_init=path, backend="drake")


def optimize_placement(
    demo: CollaborativeDemo,
    workspace_model,
    robot: Robot | None = None,
    *,
    weights: CostWeights | None = None,
    bounds: PlacementBounds | None = None,
    restarts: int = 8,
    seed: int = 0,
    ik_config: IkConfig | None = None,
    tool_offset=None,
    z_offset: float = 0.0,
    x_center=None,
    max_iterations: int = 100,
    descent: DescentConfig | None = None,
    method: str = "default",
    workers: int | None = None,
    keyframes: int | None = 40,
    refine: int = 2,
    callback: Callable | None = None,
    progress: bool = True,
) -> PlacementResult:
    """Find the placement θ* = (x, y, yaw) of ``demo`` that minimises φ(θ).

    Args:
        demo: the human–human demonstration (its ``robot`` part is the arm's).
        workspace_model: a fitted :class:`~drake_collab.HumanWorkspaceModel` of
            where humans work in the cell.
        robot: the robot (default ``load_robot("iiwa14")``); a ``Robot.from_plant``
            robot works the same.
        weights: the cost's α's (default ``CostWeights()``).
        bounds: the search box (default :func:`default_bounds`).
        restarts: number of random starts, drawn uniformly in the bounds.
        seed: seed of those starts; the same seed gives the same result.
        ik_config: soft-IK settings (default :func:`~drake_collab.placement_ik_config`).
        tool_offset: X_EH, the demonstrated wrist frame in the end-effector frame.
        z_offset: fixed height [m] added to the demonstration.
        x_center: workspace centre p_W [m] (default: the robot's shoulder).
        max_iterations: descent iterations per restart at most.
        descent: finite-difference and line-search settings.
        method: ``"default"`` (batched soft IK along the path, exact gradients,
            BFGS directions, keyframes then all frames, parallel restarts) or
            ``"paper"`` (every evaluation builds and solves every frame's Drake IK
            program from the rest posture; central differences; steepest
            descent). Both minimise the same φ and report
            :func:`final_evaluation` at θ*.
        workers: processes the restarts are shared among (default: the number
            of cores, at most the number of restarts); 1 runs in this process.
            Needs the ``fork`` start method (Linux); elsewhere runs serially.
        keyframes: default method only: the restarts descend, warm-started, on
            φ evaluated on this many evenly spread frames (frame sums scaled to
            all frames; every frame if there are fewer), then the ``refine`` best
            continue cold on every frame, so θ* is a local optimum of the full
            φ. None: every restart descends cold on every frame.
        refine: how many keyframe restarts are finished on every frame.
        callback: ``callback(restart, iteration, theta: Placement, cost: float)``;
            returning False stops the whole run (the best so far is returned).
            A callback runs the restarts in this process (workers = 1).
        progress: show a progress bar over restarts × iterations.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
    if keyframes is not None and int(keyframes) < 2 or int(refine) < 1:
        raise InvalidInputError(
            f"keyframes must be >= 2 (or None) and refine >= 1, got {keyframes}, {refine}"
        )
    if int(restarts) < 1 or int(max_iterations) < 0:
        raise InvalidInputError(
            f"restarts must be >= 1 and max_iterations >= 0, got {restarts}, {max_iterations}"
        )
    descent = (descent or DescentConfig()).validate()
    robot = robot if robot is not None else load_robot("iiwa14")
    cost = PlacementCost(
        robot,
        demo,
        workspace_model,
        weights=weights,
        ik_config=ik_config,
        tool_offset=tool_offset,
        x_center=x_center,
        z_offset=z_offset,
    )
    bounds = bounds or default_bounds(robot, demo, tool_offset=cost.tool_offset)
    rng = np.random.default_rng(seed)
    starts = [bounds.sample(rng) for _ in range(int(restarts))]
    workers = _worker_count(workers, len(starts), callback)
    coarse = _keyframe_cost(cost, keyframes) if method != "paper" else None
    started = time.perf_counter()
    bar = tqdm(
        total=len(starts) * max_iterations,
        disable=not progress,
        desc="placement",
        unit="it",
        leave=False,
    )
    # The batched solver works on many tiny (7×7) systems: BLAS threads only
    # add overhead there (measured 2–5× slower), and worker processes are the
    # parallelism that pays.
    limits = threadpool_limits(limits=1)
    try:
        search = _Evaluator(coarse or cost, method, warm=coarse is not None)
        runs = _restarts(search, starts, bounds, descent, max_iterations, workers, callback, bar)
        if coarse is not None and not any(run.stopped for run in runs):
            # Finish the most promising restarts on every frame: θ* is a local
            # optimum of the full-resolution φ, whatever the keyframes said.
            ranked = [int(i) for i in np.argsort([run.final.total for run in runs])[:refine]]
            bar.reset(total=len(ranked) * max_iterations)
            fine = _restarts(
                _Evaluator(cost, method),
                [runs[i].history.thetas[-1] for i in ranked],
                bounds,
                descent,
                max_iterations,
                workers,
                None,
                bar,
            )
            for i, run in zip(ranked, fine, strict=True):
                runs[i] = runs[i].refined_by(run)
            candidates = list(ranked)
        else:
            candidates = list(range(len(runs)))
    finally:
        bar.close()
        limits.restore_original_limits()
    history = [run.history for run in runs]
    best = min(candidates, key=lambda i: runs[i].final.total)
    theta = Placement.from_array(history[best].thetas[-1])
    best_cost = final_evaluation(cost, theta)
    # (With few frames the search stage runs on `cost` itself: count it once.)
    separate = coarse is not None and coarse is not cost
    coarse_work = (coarse.evaluations, coarse.frame_solves) if separate else (0, 0)
    evaluations = cost.evaluations + coarse_work[0] + sum(run.evaluations for run in runs)
    frame_solves = cost.frame_solves + coarse_work[1] + sum(run.frame_solves for run in runs)
    wall_time = time.perf_counter() - started
    ik = best_cost.ik
    result = PlacementResult(
        theta=theta,
        cost=best_cost,
        times=demo.times.copy(),
        q=ik.q,
        position_error=ik.position_error,
        orientation_error=ik.orientation_error,
        reachable=ik.success.copy(),
        placed_demo=cost.placed(theta),
        history=history,
        best_restart=best,
        evaluations=evaluations,
        frame_solves=frame_solves,
        wall_time=wall_time,
        joint_names=list(robot.joint_names),
        lower_limits=robot.lower_limits.copy(),
        upper_limits=robot.upper_limits.copy(),
        velocity_limits=robot.velocity_limits.copy(),
        robot_name=robot.name,
        method=method,
        metadata={
            "seed": int(seed),
            "restarts": int(restarts),
            "workers": workers,
            # What it takes to evaluate the same φ again (plots, reports).
            "weights": asdict(cost.weights),
            "ik_config": asdict(cost.ik_config),
            "z_offset": cost.z_offset,
            "x_center": cost.x_center.tolist(),
            "tool_offset": None
            if cost.tool_offset is None
            else cost.tool_offset.GetAsMatrix4().tolist(),
        },
    )
    warn_unreachable(result)
    return result
