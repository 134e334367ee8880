"""Gradient descent with random restarts over θ = (x, y, yaw): :func:`optimize_placement`.

The paper's optimiser: from random starts drawn uniformly in the bounds,
steepest descent on φ(θ) with central finite-difference gradients, an Armijo
backtracking line search, θ projected into the bounds (yaw wrapped). The best
restart wins; every restart's path is kept.

"Steepest" is measured in the metric of point displacements: a change δθ
moves the demonstration's points by J_i·δθ, and ‖δθ‖²_M = mean_i ‖J_i δθ‖²
is the mean squared displacement [m²]. Descending along −M⁻¹∇φ makes a metre
of x and a radian of yaw commensurate (a radian about an origin 3 m away
moves the points 3 m) and makes the path independent of where the
demonstration frame's origin happens to be. Step lengths and tolerances are
RMS displacements in metres.
"""

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from drake_collab.cost import CostBreakdown, CostWeights, PlacementCost
from drake_collab.demo import CollaborativeDemo
from drake_collab.exceptions import ConfigError, DrakeCollabError, InvalidInputError
from drake_collab.ik import IkConfig
from drake_collab.placement import Placement, PlacementBounds
from drake_collab.result import PlacementResult, RestartHistory, warn_unreachable
from drake_collab.robot import Robot, load_robot

__all__ = [
    "DescentConfig",
    "default_bounds",
    "displacement_metric",
    "final_evaluation",
    "finite_difference_gradient",
    "optimize_placement",
]

METHODS = ("default", "paper")
DIRECTIONS = ("auto", "steepest", "bfgs")


@dataclass
class DescentConfig:
    """Settings of the gradient descent (loadable with ``yaml_load_typed``).

    Attributes:
        fd_step_xy: central-difference step in x and y [m].
        fd_step_yaw: central-difference step in yaw [rad].
        initial_step: RMS point displacement of a restart's first trial step [m].
        armijo: sufficient-decrease constant c in f(θ⁺) ≤ f(θ) + c·∇f·(θ⁺ − θ).
        max_backtracks: step halvings before the line search gives up.
        step_tolerance: stop when a step moves the points by less than this (RMS) [m].
        cost_tolerance: stop when |f(θ) − f(θ⁺)| ≤ cost_tolerance·max(1, |f(θ)|).
        direction: ``"steepest"`` (the paper's gradient descent, in the
            displacement metric) or ``"bfgs"`` (quasi-Newton: the metric is
            learned from the gradients met, which crosses the long curved
            valleys of φ in tens of steps instead of hundreds). ``"auto"``:
            steepest for ``method="paper"``, BFGS otherwise.
    """

    fd_step_xy: float = 1e-3
    fd_step_yaw: float = 1e-3
    initial_step: float = 0.1
    armijo: float = 1e-4
    max_backtracks: int = 12
    step_tolerance: float = 1e-4
    cost_tolerance: float = 1e-7
    direction: str = "auto"

    def validate(self) -> "DescentConfig":
        for name in ("fd_step_xy", "fd_step_yaw", "initial_step", "step_tolerance"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"DescentConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if not 0 < self.armijo < 1:
            raise ConfigError(f"DescentConfig.armijo must be in (0, 1), got {self.armijo!r}")
        if self.max_backtracks < 1 or self.cost_tolerance < 0:
            raise ConfigError("DescentConfig.max_backtracks must be >= 1, cost_tolerance >= 0")
        if self.direction not in DIRECTIONS:
            raise ConfigError(
                f"DescentConfig.direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        return self

    @property
    def steps(self) -> np.ndarray:
        return np.array([self.fd_step_xy, self.fd_step_xy, self.fd_step_yaw])


def finite_difference_gradient(
    f: Callable[[np.ndarray], float], theta, steps
) -> tuple[np.ndarray, int]:
    """Central-difference gradient of f at θ; returns (gradient, evaluations made).

    Args:
        f: θ (3,) -> cost.
        theta: (x [m], y [m], yaw [rad]).
        steps: per-coordinate steps (m, m, rad).
    """
    theta = np.asarray(theta, dtype=float)
    grad = np.zeros_like(theta)
    for i, h in enumerate(np.asarray(steps, dtype=float)):
        e = np.zeros_like(theta)
        e[i] = h
        grad[i] = (f(theta + e) - f(theta - e)) / (2.0 * h)
    return grad, 2 * len(theta)


def displacement_metric(points_xy: np.ndarray, yaw: float) -> np.ndarray:
    """M (3, 3) with δθᵀ M δθ the mean squared displacement [m²] of ``points_xy``.

    A point p of the demonstration frame lands at Rz(yaw)·p + (x, y); its
    Jacobian with respect to θ is [I₂ | Rz(yaw)·(−p_y, p_x)].
    """
    c, s = np.cos(yaw), np.sin(yaw)
    lever = np.c_[-points_xy[:, 1], points_xy[:, 0]]
    a = lever @ np.array([[c, s], [-s, c]])
    M = np.eye(3)
    M[0, 2] = M[2, 0] = a[:, 0].mean()
    M[1, 2] = M[2, 1] = a[:, 1].mean()
    M[2, 2] = np.mean(np.sum(points_xy**2, axis=1))
    # A demonstration shrunk to its origin would not feel yaw at all.
    M[2, 2] += 1e-6
    return M


def default_bounds(
    robot: Robot, demo: CollaborativeDemo, *, z_offset: float = 0.0
) -> PlacementBounds:
    """A square around the robot's base sized from its reach and the demo's extent."""
    extent = float(np.max(np.linalg.norm(demo.robot.positions[:, :2], axis=1)))
    base = robot.workspace_center[:2]
    return PlacementBounds.around(reach=robot.reach(), extent=extent, center=base)


class _Evaluator:
    """φ(θ) as each method computes it.

    * ``"paper"``: every evaluation builds and solves each frame's Drake
      ``InverseKinematics`` program from the rest posture.
    * ``"default"``: the batched solver of the same soft-IK objective along
      the path (the first frame from the rest posture, each block of frames
      from the answer before it, as a robot following the path would), and
      the exact gradient by implicit differentiation of the IK answers (no
      extra solves) instead of six more evaluations for central differences.

    Both make φ a function of θ alone. (Warm starts from the answers at a
    nearby θ were measured 2× faster per evaluation, but they make φ depend
    on the path the descent took: frames settle on other branches of the
    redundant arm's IK, and restarts that should meet stop centimetres apart.)
    """

    def __init__(self, cost: PlacementCost, method: str):
        self.cost = cost
        self.method = method
        self.backend = "drake" if method == "paper" else "batch"
        self.rest = np.tile(cost.robot.rest_posture, (cost.num_frames, 1))
        demo = cost.demo
        self.points_xy = np.vstack([demo.robot.positions[:, :2], demo.human.positions[:, :2]])

    def breakdown(self, theta) -> tuple[CostBreakdown, np.ndarray | None]:
        """φ(θ) and, where the method has it for free, dφ/dθ (else None)."""
        if self.method == "paper":
            return self.cost.evaluate(theta, q_init=self.rest, backend="drake"), None
        return self.cost.evaluate_with_gradient(theta)

    def value(self, theta) -> float:
        return self.breakdown(theta)[0].total

    def gradient(self, theta, known, steps) -> np.ndarray:
        if known is not None:
            return known
        return finite_difference_gradient(self.value, theta, steps)[0]


class _Stop(Exception):
    """The user's callback asked to stop."""


def _bfgs_update(inverse_hessian, previous, theta, grad, M, bounds):
    """The BFGS inverse-Hessian estimate after the step previous → θ (None: none yet)."""
    if previous is None:
        return inverse_hessian
    s = _step(previous[0], theta, bounds)
    y = grad - previous[1]
    sy = float(s @ y)
    if sy <= 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
        return inverse_hessian  # no positive curvature along the step: keep the estimate
    if inverse_hessian is None:
        # First estimate: the metric's inverse, scaled to the curvature met.
        H0 = np.linalg.inv(M)
        inverse_hessian = H0 * sy / float(y @ H0 @ y)
    rho = 1.0 / sy
    V = np.eye(3) - rho * np.outer(s, y)
    return V @ inverse_hessian @ V.T + rho * np.outer(s, s)


def _step(theta_from, theta_to, bounds) -> np.ndarray:
    s = np.asarray(theta_to, float) - np.asarray(theta_from, float)
    if bounds.yaw_is_free:
        s[2] = np.remainder(s[2] + np.pi, 2 * np.pi) - np.pi
    return s


def _descend(evaluator, theta0, bounds, config, max_iterations, on_iteration):
    """One restart of projected descent (steepest or BFGS) with Armijo backtracking."""
    bfgs = config.direction == "bfgs" or (
        config.direction == "auto" and evaluator.method != "paper"
    )
    theta = bounds.project(theta0)
    current, current_grad = evaluator.breakdown(theta)
    thetas, costs = [theta.copy()], [current.total]
    step = config.initial_step
    reason = "max_iterations"
    inverse_hessian = None
    previous = None  # (θ, ∇φ) of the last iterate, for the BFGS update
    for iteration in range(max_iterations):
        grad = evaluator.gradient(theta, current_grad, config.steps)
        norm = float(np.linalg.norm(grad))
        if not np.isfinite(norm):
            reason = "non-finite gradient"
            break
        if norm == 0.0:
            reason = "zero gradient"
            break
        M = displacement_metric(evaluator.points_xy, theta[2])
        if bfgs:
            inverse_hessian = _bfgs_update(inverse_hessian, previous, theta, grad, M, bounds)
        direction = None if inverse_hessian is None else -inverse_hessian @ grad
        if direction is None or grad @ direction >= 0:
            inverse_hessian = None  # none yet, or lost its way: start again from the metric
            direction = -np.linalg.solve(M, grad)
        previous = (theta.copy(), grad.copy())
        length = float(np.sqrt(direction @ M @ direction))
        # Steepest descent has no natural step length; BFGS has one (1) once
        # it has learned the curvature.
        alpha = step / length if inverse_hessian is None else min(1.0, 4 * step / length)
        accepted = None
        for _ in range(config.max_backtracks):
            trial_theta = bounds.project(theta + alpha * direction)
            delta = _step(theta, trial_theta, bounds)
            moved = float(np.sqrt(delta @ M @ delta))
            if moved < config.step_tolerance:
                break
            trial, trial_grad = evaluator.breakdown(trial_theta)
            if trial.total <= current.total + config.armijo * float(grad @ delta):
                accepted = (trial_theta, trial, trial_grad, delta)
                break
            alpha *= 0.5
        if accepted is None and inverse_hessian is not None:
            # The curvature learned elsewhere (say, far out of reach, where φ
            # is a steep bowl) can shrink the step to nothing here: forget it
            # and try the metric's steepest descent before giving up.
            inverse_hessian, previous = None, None
            step = config.initial_step
            continue
        if accepted is None:
            reason = "step below tolerance"
            break
        trial_theta, trial, trial_grad, delta = accepted
        decrease = current.total - trial.total
        theta, current, current_grad = trial_theta, trial, trial_grad
        thetas.append(theta.copy())
        costs.append(current.total)
        # Try twice the accepted step next time: the step adapts both ways.
        step = max(2.0 * moved, 10 * config.step_tolerance)
        if on_iteration(iteration, theta, current.total) is False:
            raise _Stop(RestartHistory(np.array(thetas), np.array(costs), "callback"), current)
        if moved < config.step_tolerance:
            reason = "step below tolerance"
            break
        if decrease <= config.cost_tolerance * max(1.0, abs(costs[-2])):
            reason = "cost change below tolerance"
            break
    return RestartHistory(np.array(thetas), np.array(costs), reason), current


@dataclass
class _Run:
    """One restart's outcome, as a worker process sends it back."""

    history: RestartHistory
    final: CostBreakdown
    evaluations: int = 0
    frame_solves: int = 0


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
            path, final = _descend(evaluator, theta0, bounds, descent, max_iterations, on_iteration)
        except _Stop as stop:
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
            path, final = _descend(
                evaluator, theta0, bounds, descent, max_iterations, lambda *args: True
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
        method: ``"default"`` (batched soft IK warm-started from the current
            iterate, Drake polishing the answer at θ*) or ``"paper"`` (every
            evaluation builds and solves every frame's Drake IK program from the
            rest posture). Both minimise the same φ.
        workers: processes the restarts are shared among (default: the number
            of cores, at most the number of restarts); 1 runs in this process.
            Needs the ``fork`` start method (Linux); elsewhere runs serially.
        callback: ``callback(restart, iteration, theta: Placement, cost: float)``;
            returning False stops the whole run (the best so far is returned).
            A callback runs the restarts in this process (workers = 1).
        progress: show a progress bar over restarts × iterations.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}, got {method!r}")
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
    bounds = bounds or default_bounds(robot, demo, z_offset=z_offset)
    rng = np.random.default_rng(seed)
    starts = [bounds.sample(rng) for _ in range(int(restarts))]
    evaluator = _Evaluator(cost, method)
    workers = _worker_count(workers, len(starts), callback)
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
        if workers > 1:
            runs = _restarts_in_processes(
                evaluator, starts, bounds, descent, max_iterations, workers, bar
            )
        else:
            runs = _restarts_in_series(
                evaluator, starts, bounds, descent, max_iterations, callback, bar
            )
    finally:
        bar.close()
        limits.restore_original_limits()
    history = [run.history for run in runs]
    best = int(np.argmin([run.final.total for run in runs]))
    theta = Placement.from_array(history[best].thetas[-1])
    best_cost = final_evaluation(cost, theta)
    evaluations = cost.evaluations + sum(run.evaluations for run in runs)
    frame_solves = cost.frame_solves + sum(run.frame_solves for run in runs)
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
            "tool_offset": None if tool_offset is None else tool_offset.GetAsMatrix4().tolist(),
        },
    )
    warn_unreachable(result)
    return result
