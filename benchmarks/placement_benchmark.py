"""Placement benchmark (issue 23): like with like, the product, and a strong Drake-only pipeline.

Reference problem: a 200-frame handover (``synthetic.handover``, seed 0,
smoothed over 0.1 s), the human workspace model fitted to 2000 points of the
table-left cell, the iiwa14, 8 restarts, seed 0, at most 100 iterations.

Columns (``--columns a b c k``, all by default):

* (a) **like with like**: ``method="paper"`` against the default algorithm on
  exactly the paper's problem: ``CostWeights.paper()`` (the paper's density,
  no comfort wall, no tempo, no clearance term), ``ik.joint_margin = 0``, no
  cell, collision-blind, ``requirements.constrained = False``. The default runs
  before and after the paper run (the machine is shared): its time is the mean.
  A third row runs the default with ``prune_at=[5, 15]`` (successive halving
  of the restarts, opt-in).
* (b) **the product**: the default with every requirement on: the 10° joint
  margin, ``Cell.table_left()``, self-collision and partner clearance, the
  comfort wall, the tempo term (α_tempo = 1) and the constrained search; its
  requirements table is printed.
* (c) **the strong Drake-only pipeline** on problem (a), on Drake's public API
  alone: per frame one ``InverseKinematics`` program (the placement's soft-IK
  objective) built once, its target moved by the pose of a ``FixedOffsetFrame``
  in that program's own context, SNOPT warm-started from that frame's previous
  answer; scipy's L-BFGS-B over θ with central finite differences; the same
  random starts as (a); restarts on up to ``--workers`` forked processes.
* (k) **the real take**: the whole KTH handover sample (801 frames at its
  recorded 120 Hz, the giver replaced by the robot, as ``kth_handover`` reads
  it), the table-left cell's workspace model, every requirement on as in (b),
  run three times: the take as read with the tempo term (α_tempo = 1; row
  ``kth_raw``), then the take smoothed over 0.1 s (``CollaborativeDemo.smoothed``:
  the recording's held frames and a 3-frame wrist glitch demand more than any arm's
  joint speeds) with the tempo term (``kth``) and without it (``kth_no_tempo``),
  for the tempo's price as a ratio of search times. Each prints its time in Drake
  IK solves' worth, the frames reached, its requirements and whether its
  retiming passes (``result.retime``). Skipped when the sample is absent.

Every final cost on problem (a) is the same final evaluation at θ*
(``final_evaluation``: Drake's IK polishing the batched path solve), made here
by one cost object for the three columns. One Drake IK solve (a single-frame
soft ``InverseKinematics`` of the iiwa14 built and solved by SNOPT from the
rest posture, median over ``--ik-samples`` reachable targets) is timed in the
same run, and every column's time is also given in those solves' worth.
``--scaling`` adds how the default's time grows with frames (50–800) and
restarts (1–16) on problem (a). The last line is one JSON object.

    python benchmarks/placement_benchmark.py                 # full size (the paper run takes long)
    python benchmarks/placement_benchmark.py --scaling       # ... with the scaling sections
    python benchmarks/placement_benchmark.py --quick         # a small version (minutes on 2 cores)
    python benchmarks/placement_benchmark.py --columns a c --frames 30 --restarts 2 \\
        --max-iterations 10 --workers 1                     # a smoke run of two columns
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import resource
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame
from pydrake.solvers import (
    ChooseBestSolver,
    MakeSolver,
    MathematicalProgram,
    SnoptSolver,
    SolverInterface,
    SolverOptions,
)
from pydrake.systems.framework import Context
from scipy.optimize import minimize

from drake_collab import (
    Cell,
    CollaborativeDemo,
    CostWeights,
    DescentConfig,
    HumanWorkspaceModel,
    IkConfig,
    Placement,
    PlacementBounds,
    PlacementCost,
    PlacementResult,
    PlacementWarning,
    Robot,
    Scenario,
    load_robot,
    optimize_placement,
    synthetic,
)
from drake_collab.drake.ik import TrajectoryIkResult
from drake_collab.drake.robot import models_path
from drake_collab.exceptions import DrakeCollabError
from drake_collab.schema.choices import Method
from drake_collab.search.answer import final_evaluation
from drake_collab.search.optimizer import default_bounds
from drake_collab.search.restarts import random_starts

COLUMNS = ("a", "b", "c", "k")
PRUNE_AT = [5, 15]  # column (a)'s opt-in row: Scenario.prune_at
# Column (k)'s Savitzky–Golay window [s] (cubic, 13 samples at 120 Hz): the sample holds
# 76 of its 801 frames (a dropped frame repeated) and turns the giver's wrist 9–18° away
# and back over frames 303–305 (2050°/s), which no arm follows at the recorded speed.
KTH_SMOOTHING = 0.1
# The KTH sample beside the project (as the tests read it), or $DRAKE_COLLAB_KTH.
KTH = Path(
    os.environ.get(
        "DRAKE_COLLAB_KTH",
        Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "kth_handover_sample",
    )
)
# The shipped iiwa14 (the model ``load_robot("iiwa14")`` reads), parsed by Drake's own Parser.
IIWA14_PACKAGE = "drake_collab_models"
IIWA14_URL = f"package://{IIWA14_PACKAGE}/kuka_iiwa14/iiwa14.urdf"
IIWA14_BASE = "base"
IIWA14_EE = "iiwa_link_ee"


# --------------------------------------------------------------------------- the problems
def reference_problem(frames: int) -> tuple[CollaborativeDemo, HumanWorkspaceModel]:
    """The handover resampled to ``frames`` frames, and the workspace model of the cell."""
    demo = synthetic.handover(seed=0).smoothed(0.1)
    demo = demo.resample_at(np.linspace(demo.times[0], demo.times[-1], frames))
    points = synthetic.workspace_recording(Cell.table_left(), num_points=2000, seed=0)
    model = HumanWorkspaceModel(random_state=0).fit(points)
    return demo, model


def paper_problem(
    method: Method, *, restarts: int, max_iterations: int, workers: int | None
) -> Scenario:
    """Problem (a): the paper's φ exactly, for ``method`` ("paper" or "default").

    No joint margin (``ik.joint_margin`` 0 [rad]), no cell, collision-blind
    (α_clear 0, no partner clearance, no self-collision), the weighted search alone.
    """
    base = Scenario()
    return Scenario(
        weights=CostWeights.paper(),
        ik=replace(base.ik, joint_margin=0.0),
        cell=None,
        clearance=replace(base.clearance, human=False, self_collision=False),
        requirements=replace(base.requirements, constrained=False),
        method=method,
        restarts=restarts,
        seed=0,
        max_iterations=max_iterations,
        workers=workers,
    )


def product_problem(*, restarts: int, max_iterations: int, workers: int | None) -> Scenario:
    """Problem (b): every requirement on (margins, the table-left cell, self-collision,
    partner clearance, comfort, tempo α_tempo = 1, the constrained search)."""
    base = Scenario()
    return Scenario(
        weights=replace(base.weights, tempo=1.0),
        cell=Cell.table_left(),
        restarts=restarts,
        seed=0,
        max_iterations=max_iterations,
        workers=workers,
    )


def kth_problem(folder: Path) -> tuple[CollaborativeDemo, HumanWorkspaceModel]:
    """Column (k)'s take: the whole KTH sample at its recorded rate (the giver is the
    robot), and the workspace model of the table-left cell (as problem (b))."""
    from drake_collab.datasets import kth_handover

    take = kth_handover(folder)
    points = synthetic.workspace_recording(Cell.table_left(), num_points=2000, seed=0)
    return take, HumanWorkspaceModel(random_state=0).fit(points)


def restart_starts(
    robot: Robot, demo: CollaborativeDemo, restarts: int, seed: int
) -> tuple[PlacementBounds, list[np.ndarray]]:
    """The search bounds and the random starts θ0 (x [m], y [m], yaw [rad]) that
    ``optimize_placement`` draws for ``restarts`` and ``seed`` (no bounds or starts given)."""
    bounds = default_bounds(robot, demo)
    return bounds, random_starts(bounds, restarts, seed)


def run(
    demo: CollaborativeDemo, model: HumanWorkspaceModel, robot: Robot, scenario: Scenario
) -> tuple[PlacementResult, float]:
    """One ``optimize_placement`` and its wall time [s] (its PlacementWarnings silenced)."""
    start = time.perf_counter()
    with warnings.catch_warnings():
        # The unmet requirements problem (a) does not ask for (and (b)'s, in its table).
        warnings.simplefilter("ignore", PlacementWarning)
        result = optimize_placement(demo, model, scenario, robot=robot, progress=False)
    return result, time.perf_counter() - start


def describe(label: str, result: PlacementResult, seconds: float, unit: float) -> None:
    """One line: time [s and Drake IK solves of ``unit`` s], work, θ*, cost, accuracy."""
    t = result.theta
    print(
        f"{label:8s} {seconds:9.2f} s = {seconds / unit:9.0f} IK solves  "
        f"{result.frame_solves:9d} frame solves  {result.evaluations:6d} evaluations  "
        f"theta* = ({t.x:+.4f} m, {t.y:+.4f} m, {np.rad2deg(t.yaw):+8.3f} deg)  "
        f"cost {result.cost.total:.6g}  max error {1e3 * result.position_error.max():.3f} mm  "
        f"reached {int(result.reachable.sum())}/{len(result.reachable)}"
    )


# --------------------------------------------------------------------------- Drake only
class DrakePathIk:
    """The placement's soft IK of a whole path on Drake's own API, one program per frame.

    Each frame's ``InverseKinematics`` is built once on its own plant context; its
    target is the pose of the ``FixedOffsetFrame`` "target" (welded to the world)
    in that context, so moving a target is ``SetPoseInParentFrame``, no rebuild.
    The objective is the placement cost's soft IK: ``position_weight``·‖p − p*‖²,
    ``2·orientation_weight``·(1 − cos angle), ``rest_posture_weight``·‖q − q_rest‖²,
    joint limits as bounds; the solver is SNOPT (else Drake's choice) with the
    config's iteration limit and tolerance.

    Args:
        config: the soft-IK settings (weights, tolerances [m, rad], solver settings).
        rest_posture: q_rest (7,) [rad].
        frames: programs to build (frames of the path).
        orientation: whether the targets have orientations.
    """

    def __init__(
        self, config: IkConfig, rest_posture: np.ndarray, frames: int, *, orientation: bool
    ) -> None:
        plant = MultibodyPlant(time_step=0.0)
        parser = Parser(plant)
        parser.package_map().Add(IIWA14_PACKAGE, str(models_path()))
        parser.AddModelsFromUrl(IIWA14_URL)
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(IIWA14_BASE), RigidTransform())
        self.target = plant.AddFrame(
            FixedOffsetFrame("target", plant.world_frame(), RigidTransform())
        )
        plant.Finalize()
        self.plant = plant
        self.ee = plant.GetFrameByName(IIWA14_EE)
        self.config = config
        self.orientation = orientation
        self.rest = np.asarray(rest_posture, dtype=float)
        self.lower = plant.GetPositionLowerLimits()
        self.upper = plant.GetPositionUpperLimits()
        self.fk_context = plant.CreateDefaultContext()
        snopt = SnoptSolver()
        self.solver: SolverInterface
        self.options = SolverOptions()
        self.programs = [self.program() for _ in range(frames)]
        if snopt.available() and snopt.enabled():
            self.solver = snopt
            sid = snopt.solver_id()
            self.options.SetOption(sid, "Major iterations limit", int(config.max_iterations))
            self.options.SetOption(
                sid, "Major optimality tolerance", float(config.solver_tolerance)
            )
            self.options.SetOption(
                sid, "Major feasibility tolerance", float(config.solver_tolerance)
            )
        else:
            self.solver = MakeSolver(ChooseBestSolver(self.programs[0][1].prog()))
        self.solves = 0

    def program(self) -> tuple[Context, InverseKinematics]:
        """A new context and the soft-IK program on it (its target: the context's "target")."""
        cfg = self.config
        context = self.plant.CreateDefaultContext()
        ik = InverseKinematics(self.plant, context, with_joint_limits=True)
        ik.AddPositionCost(
            self.target, np.zeros(3), self.ee, np.zeros(3), cfg.position_weight * np.eye(3)
        )
        if self.orientation and cfg.orientation_weight > 0:
            ik.AddOrientationCost(
                self.target,
                RotationMatrix(),
                self.ee,
                RotationMatrix(),
                2.0 * cfg.orientation_weight,
            )
        if cfg.rest_posture_weight > 0:
            n = len(self.rest)
            ik.prog().AddQuadraticErrorCost(cfg.rest_posture_weight * np.eye(n), self.rest, ik.q())
        return context, ik

    def solve_one(
        self, context: Context, ik: InverseKinematics, X_WT: RigidTransform, q_guess: np.ndarray
    ) -> np.ndarray:
        """The answer q [rad] of the program ``ik`` with its target moved to ``X_WT``."""
        self.target.SetPoseInParentFrame(context, X_WT)
        prog: MathematicalProgram = ik.prog()
        result = self.solver.Solve(prog, np.clip(q_guess, self.lower, self.upper), self.options)
        self.solves += 1
        return np.clip(result.GetSolution(ik.q()), self.lower, self.upper)

    def solve_path(
        self, positions: np.ndarray, quaternions: np.ndarray | None, q_guess: np.ndarray | None
    ) -> TrajectoryIkResult:
        """Every frame's answer: from ``q_guess`` (N, 7) [rad], each frame its own guess;
        None: the first frame from the rest posture, each next one from its predecessor's."""
        num = len(positions)
        q = np.zeros((num, len(self.rest)))
        previous = self.rest
        for n in range(num):
            rotation = (
                RotationMatrix()
                if quaternions is None
                else RotationMatrix(Quaternion(quaternions[n]))
            )
            X_WT = RigidTransform(rotation, positions[n])
            context, ik = self.programs[n]
            q[n] = self.solve_one(context, ik, X_WT, previous if q_guess is None else q_guess[n])
            previous = q[n]
        return self.measured(q, positions, quaternions)

    def measured(
        self, q: np.ndarray, positions: np.ndarray, quaternions: np.ndarray | None
    ) -> TrajectoryIkResult:
        """FK of the answers q (N, 7) [rad]: reached poses, errors [m, rad], success."""
        num = len(q)
        reached_p, reached_quat = np.zeros((num, 3)), np.zeros((num, 4))
        angle = np.full(num, np.nan)
        for n in range(num):
            self.plant.SetPositions(self.fk_context, q[n])
            X = self.ee.CalcPoseInWorld(self.fk_context)
            reached_p[n] = X.translation()
            reached_quat[n] = X.rotation().ToQuaternion().wxyz()
            if quaternions is not None:
                R_target = RotationMatrix(Quaternion(quaternions[n]))
                angle[n] = R_target.InvertAndCompose(X.rotation()).ToAngleAxis().angle()
        error = reached_p - positions
        success = np.all(np.abs(error) <= self.config.position_tolerance, axis=1)
        if quaternions is not None:
            success &= angle <= self.config.orientation_tolerance
        return TrajectoryIkResult(
            q=q,
            success=success,
            position_error=np.linalg.norm(error, axis=1),
            orientation_error=angle,
            reached_positions=reached_p,
            reached_quaternions=reached_quat,
            fallback=np.zeros(num, dtype=bool),
            solver="drake-only",
        )


def ik_solve_seconds(path_ik: DrakePathIk, samples: int, seed: int = 0) -> tuple[float, float]:
    """Median [s] of one single-frame Drake IK (program built, then solved from the rest
    posture), and of the solve alone, over ``samples`` reachable targets (FK of joint
    positions drawn uniformly within the limits, seeded by ``seed``)."""
    rng = np.random.default_rng(seed)
    plant, context = path_ik.plant, path_ik.fk_context
    total, solve = [], []
    for _ in range(samples):
        plant.SetPositions(context, rng.uniform(path_ik.lower, path_ik.upper))
        X_WT = path_ik.ee.CalcPoseInWorld(context)
        start = time.perf_counter()
        ik_context, ik = path_ik.program()
        built = time.perf_counter()
        path_ik.solve_one(ik_context, ik, X_WT, path_ik.rest)
        done = time.perf_counter()
        total.append(done - start)
        solve.append(done - built)
    return float(np.median(total)), float(np.median(solve))


@dataclass
class StrongRestart:
    """One restart of the Drake-only pipeline: θ* (x [m], y [m], yaw [rad]), its φ
    (warm-started), L-BFGS-B's iterations and evaluations, the frame solves it made."""

    theta: np.ndarray
    cost: float
    iterations: int
    evaluations: int
    frame_solves: int
    message: str


class StrongPipeline:
    """L-BFGS-B over θ with central differences on φ from :class:`DrakePathIk`.

    φ is the problem's cost (``cost``'s terms of the IK answers: the same φ as
    (a)). At each θ L-BFGS-B asks for, every frame starts from its answer at the
    θ asked for before (the first θ of a restart: along the path from the rest
    posture); the six difference probes θ ± h·e_i start from the answers at θ.

    Args:
        cost: problem (a)'s cost (its demo, targets and terms).
        bounds: the search box; a free yaw is left unbounded (φ is 2π-periodic in it).
        steps: h (3,) [m, m, rad], the central-difference steps.
        max_iterations: L-BFGS-B iterations per restart at most.
    """

    def __init__(
        self, cost: PlacementCost, bounds: PlacementBounds, steps: np.ndarray, max_iterations: int
    ) -> None:
        self.cost = cost
        self.steps = np.asarray(steps, dtype=float)
        self.max_iterations = max_iterations
        yaw = (None, None) if bounds.yaw_is_free else (bounds.lower[2], bounds.upper[2])
        self.box = [(bounds.lower[0], bounds.upper[0]), (bounds.lower[1], bounds.upper[1]), yaw]
        self.orientation = cost.uses_orientation
        self.path_ik = DrakePathIk(
            cost.ik_config, cost.robot.rest_posture, cost.num_frames, orientation=self.orientation
        )

    def phi(self, theta: np.ndarray, q_guess: np.ndarray | None) -> tuple[float, np.ndarray]:
        """φ(θ) with the IK started from ``q_guess`` (see :meth:`DrakePathIk.solve_path`),
        and the answers q (N, 7) [rad]."""
        placement = Placement.from_array(theta)
        placed = self.cost.placed(placement)
        quats = placed.robot.quaternions if self.orientation else None
        ik = self.path_ik.solve_path(placed.robot.positions, quats, q_guess)
        return self.cost.breakdown(placed, ik, theta=placement).total, ik.q

    def descend(self, theta0: np.ndarray) -> StrongRestart:
        """One restart from θ0 (x [m], y [m], yaw [rad])."""
        solves = self.path_ik.solves
        warm: list[np.ndarray | None] = [None]

        def value_and_gradient(theta: np.ndarray) -> tuple[float, np.ndarray]:
            value, q = self.phi(theta, warm[0])
            gradient = np.zeros(3)
            for i in range(3):
                step = np.zeros(3)
                step[i] = self.steps[i]
                up, _ = self.phi(theta + step, q)
                down, _ = self.phi(theta - step, q)
                gradient[i] = (up - down) / (2.0 * self.steps[i])
            warm[0] = q
            return value, gradient

        answer = minimize(
            value_and_gradient,
            np.asarray(theta0, dtype=float),
            jac=True,
            method="L-BFGS-B",
            bounds=self.box,
            options={"maxiter": self.max_iterations},
        )
        return StrongRestart(
            theta=np.asarray(answer.x, dtype=float),
            cost=float(answer.fun),
            iterations=int(answer.nit),
            evaluations=int(answer.nfev),
            frame_solves=self.path_ik.solves - solves,
            message=str(answer.message),
        )


# The pipeline a forked worker process runs its restarts on (inherited, never pickled).
_STRONG: StrongPipeline | None = None


def _strong_restart(theta0: np.ndarray) -> StrongRestart:
    assert _STRONG is not None, "the pipeline is set before the workers are forked"
    return _STRONG.descend(theta0)


def run_strong(
    pipeline: StrongPipeline, starts: Sequence[np.ndarray], workers: int
) -> list[StrongRestart]:
    """Every restart, on ``workers`` forked processes (1: in this process)."""
    global _STRONG
    if workers <= 1 or len(starts) <= 1:
        return [pipeline.descend(theta0) for theta0 in starts]
    _STRONG = pipeline
    try:
        context = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(max_workers=min(workers, len(starts)), mp_context=context) as pool:
            return list(pool.map(_strong_restart, starts))
    finally:
        _STRONG = None


# --------------------------------------------------------------------------- the columns
def _run_figures(label: str, result, final, starts: list[np.ndarray]) -> dict[str, Any]:
    """One (a) run's figures, keyed ``<label>_…``; its cost by the shared final evaluation."""
    figures = {
        "cost": final_evaluation(final, result.theta).total,
        "result_cost": result.cost.total,
        "theta": result.theta.to_array().tolist(),
        "evaluations": result.evaluations,
        "frame_solves": result.frame_solves,
        "search_s": result.wall_time,
        "starts_match": _same_starts(result, starts),
    }
    return {f"{label}_{key}": value for key, value in figures.items()}


def column_a(
    demo: CollaborativeDemo,
    model: HumanWorkspaceModel,
    robot: Robot,
    *,
    size: dict[str, Any],
    unit: float,
    final: PlacementCost,
    paper: bool,
    starts: list[np.ndarray],
) -> dict[str, Any]:
    """(a): the default (before and after the paper run) and ``method="paper"`` on problem (a)."""
    figures: dict[str, Any] = {}
    default_scenario = paper_problem("default", **size)
    default, first_s = run(demo, model, robot, default_scenario)
    describe("default", default, first_s, unit)
    runs = [first_s]
    figures.update(_run_figures("default", default, final, starts))
    figures["default_workers"] = default.metadata.get("workers")
    default_cost = figures["default_cost"]
    if paper:
        result, paper_s = run(demo, model, robot, paper_problem("paper", **size))
        describe("paper", result, paper_s, unit)
        again, again_s = run(demo, model, robot, default_scenario)
        describe("default", again, again_s, unit)
        runs.append(again_s)
        figures.update(_run_figures("paper", result, final, starts), paper_s=paper_s)
    default_s = float(np.mean(runs))
    figures.update(default_s=default_s, default_runs_s=runs)
    # A lever, opt-in: successive halving of the search stage's restarts.
    pruned, pruned_s = run(demo, model, robot, replace(default_scenario, prune_at=PRUNE_AT))
    describe("pruned", pruned, pruned_s, unit)
    figures.update(_run_figures("pruned", pruned, final, starts), pruned_s=pruned_s)
    figures["pruned_cost_change"] = (figures["pruned_cost"] - default_cost) / abs(default_cost)
    print(
        f"(a) prune_at={PRUNE_AT}: {default_s / pruned_s:.2f}x the default's speed, "
        f"{default.evaluations / max(pruned.evaluations, 1):.2f}x fewer evaluations, cost "
        f"{100 * figures['pruned_cost_change']:+.3f} %"
    )
    if paper:
        figures.update(
            ratio=figures["paper_s"] / default_s,
            cost_change=(default_cost - figures["paper_cost"]) / abs(figures["paper_cost"]),
        )
        print(
            f"(a) ratio paper/default: {figures['ratio']:.1f}x; default cost vs paper (same "
            f"final evaluation): {default_cost:.6g} vs {figures['paper_cost']:.6g}, "
            f"{100 * figures['cost_change']:+.3f} %"
        )
    return figures


def _same_starts(result: PlacementResult, starts: list[np.ndarray]) -> bool:
    """Whether the result's restarts began at ``starts`` (its histories' first θ)."""
    first = [history.thetas[0] for history in result.history[: len(starts)]]
    return len(first) == len(starts) and all(
        np.allclose(a, b, rtol=0.0, atol=1e-12) for a, b in zip(first, starts, strict=True)
    )


def column_b(
    demo: CollaborativeDemo,
    model: HumanWorkspaceModel,
    robot: Robot,
    *,
    size: dict[str, Any],
    unit: float,
) -> dict[str, Any]:
    """(b): the default with every requirement on, and its requirements table."""
    result, seconds = run(demo, model, robot, product_problem(**size))
    describe("product", result, seconds, unit)
    records = result.requirements
    print(
        "(b) requirements: " + ("all met" if records.feasible else f"{len(records.unmet)} NOT met")
    )
    for record in records:
        print(f"    {record.describe()}")
    return {
        "product_s": seconds,
        "product_cost": result.cost.total,
        "product_theta": result.theta.to_array().tolist(),
        "product_evaluations": result.evaluations,
        "product_frame_solves": result.frame_solves,
        "product_search_s": result.wall_time,
        "product_feasible": bool(records.feasible),
        "product_unmet": [record.name for record in records.unmet],
    }


def column_c(
    pipeline: StrongPipeline,
    starts: list[np.ndarray],
    *,
    workers: int,
    unit: float,
    final: PlacementCost,
    build_s: float,
) -> dict[str, Any]:
    """(c): the Drake-only pipeline from the same starts, its θ* by the same final evaluation.

    Its time [s] counts the programs' building (``build_s`` [s]) and the restarts.
    """
    solves = pipeline.path_ik.solves
    start = time.perf_counter()
    restarts = run_strong(pipeline, starts, workers)
    seconds = build_s + time.perf_counter() - start
    best = min(restarts, key=lambda r: r.cost)
    theta = Placement.from_array(best.theta)
    strong_cost = final_evaluation(final, theta).total
    frame_solves = sum(r.frame_solves for r in restarts) or pipeline.path_ik.solves - solves
    print(
        f"strong   {seconds:9.2f} s = {seconds / unit:9.0f} IK solves  {frame_solves:9d} frame "
        f"solves  {sum(r.evaluations for r in restarts):6d} evaluations  theta* = "
        f"({theta.x:+.4f} m, {theta.y:+.4f} m, {np.rad2deg(theta.yaw):+8.3f} deg)  cost "
        f"{strong_cost:.6g} (its own, warm-started: {best.cost:.6g})  iterations "
        f"{[r.iterations for r in restarts]}"
    )
    return {
        "strong_s": seconds,
        "strong_build_s": build_s,
        "strong_ms_per_frame_solve": 1e3 * seconds / max(frame_solves, 1),
        "strong_cost": strong_cost,
        "strong_own_cost": best.cost,
        "strong_theta": best.theta.tolist(),
        "strong_evaluations": sum(r.evaluations for r in restarts),
        "strong_frame_solves": frame_solves,
        "strong_iterations": [r.iterations for r in restarts],
        "strong_messages": [r.message for r in restarts],
        "strong_workers": min(workers, len(starts)),
    }


def column_k(folder: Path, robot: Robot, *, size: dict[str, Any], unit: float) -> dict[str, Any]:
    """(k): the whole KTH take, every requirement on, with the tempo term and without it."""
    if not folder.is_dir():
        print(f"(k) skipped: no KTH sample at {folder}")
        return {}
    raw, model = kth_problem(folder)
    smoothed = raw.smoothed(KTH_SMOOTHING)
    print(f"(k) KTH take: {raw.num_frames} frames, {raw.duration:.2f} s; smoothed over "
          f"{KTH_SMOOTHING} s for the rows 'kth' and 'kth_no_tempo'")  # fmt: skip
    figures: dict[str, Any] = {"kth_frames": raw.num_frames, "kth_smoothing_s": KTH_SMOOTHING}
    rows = (("kth_raw", raw, 1.0), ("kth", smoothed, 1.0), ("kth_no_tempo", smoothed, 0.0))
    for label, take, tempo in rows:
        scenario = product_problem(**size)
        scenario = replace(scenario, weights=replace(scenario.weights, tempo=tempo))
        result, seconds = run(take, model, robot, scenario)
        describe(label, result, seconds, unit)
        try:
            retiming = result.retime(robot=robot)
            retimed, slowdown = True, float(retiming.slowdown)
            note = f"slowdown {slowdown:.2f} ({retiming.method})"
        except DrakeCollabError as err:  # said, not fatal: the benchmark reports it
            retimed, slowdown, note = False, None, f"FAILED: {err}"
        records = result.requirements
        met = "all met" if records.feasible else f"{len(records.unmet)} NOT met"
        print(f"    requirements: {met}; retiming {note}")
        for record in records:
            print(f"    {record.describe()}")
        figures |= {
            f"{label}_s": seconds,
            f"{label}_search_s": result.wall_time,
            f"{label}_ik_solves": seconds / unit,
            f"{label}_evaluations": result.evaluations,
            f"{label}_reached": int(result.reachable.sum()),
            f"{label}_feasible": bool(records.feasible),
            f"{label}_unmet": [record.name for record in records.unmet],
            f"{label}_retimed": retimed,
            f"{label}_slowdown": slowdown,
            f"{label}_theta": result.theta.to_array().tolist(),
        }
    figures["tempo_price"] = figures["kth_search_s"] / figures["kth_no_tempo_search_s"]
    print(f"(k) search time with the tempo term / without: {figures['tempo_price']:.2f}x")
    return figures


def scaling(
    robot: Robot,
    demo: CollaborativeDemo,
    model: HumanWorkspaceModel,
    *,
    sizes: Sequence[int],
    counts: Sequence[int],
    size: dict[str, Any],
    unit: float,
) -> dict[str, Any]:
    """The default's time [s] on problem (a) against frames and against restarts."""
    by_frames: dict[int, float] = {}
    for n in sizes:
        d, m = reference_problem(n)
        by_frames[n] = run(d, m, robot, paper_problem("default", **size))[1]
    by_restarts: dict[int, float] = {}
    for r in counts:
        scenario = paper_problem("default", **{**size, "restarts": r})
        by_restarts[r] = run(demo, model, robot, scenario)[1]
    print(
        "default time vs frames:   "
        + ", ".join(
            f"{n}: {s:.2f} s ({s / n * 1e3:.1f} ms/frame, {s / unit:.0f} IK solves)"
            for n, s in by_frames.items()
        )
    )
    print(
        "default time vs restarts: "
        + ", ".join(f"{r}: {s:.2f} s ({s / r:.2f} s/restart)" for r, s in by_restarts.items())
    )
    return {"seconds_by_frames": by_frames, "seconds_by_restarts": by_restarts}


def peak_rss_mib() -> dict[str, float]:
    """Peak resident memory [MiB] of this process and of its finished children."""
    to_mib = 1.0 / 1024.0  # ru_maxrss is in KiB on Linux
    return {
        "self": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * to_mib,
        "children": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * to_mib,
    }


def parse(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="40 frames, 2 restarts, 30 iterations")
    parser.add_argument(
        "--columns",
        nargs="+",
        choices=COLUMNS,
        default=list(COLUMNS),
        help="the columns to run (default: a b c k)",
    )
    parser.add_argument(
        "--skip-paper",
        action="store_true",
        help="column (a) without method='paper' (the default alone)",
    )
    parser.add_argument(
        "--scaling",
        action="store_true",
        help="the default's time against frames and restarts (slow)",
    )
    parser.add_argument("--frames", type=int, help="frames of the handover (default 200; quick 40)")
    parser.add_argument("--restarts", type=int, help="random restarts (default 8; quick 2)")
    parser.add_argument(
        "--max-iterations", type=int, help="iterations per restart at most (default 100; quick 30)"
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes for the restarts (default: one per core)",
    )
    parser.add_argument(
        "--ik-samples",
        type=int,
        default=50,
        help="single-frame Drake IK solves timed for the unit (default 50)",
    )
    parser.add_argument(
        "--kth", type=Path, default=KTH, help=f"the KTH sample's folder for (k) (default {KTH})"
    )
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> dict[str, Any]:
    args = parse(argv)
    frames, restarts, iterations = (40, 2, 30) if args.quick else (200, 8, 100)
    frames = args.frames or frames
    restarts = args.restarts or restarts
    iterations = args.max_iterations if args.max_iterations is not None else iterations
    robot = load_robot("iiwa14")
    demo, model = reference_problem(frames)
    size = {"restarts": restarts, "max_iterations": iterations, "workers": args.workers}
    print(
        f"reference: {demo.num_frames}-frame handover, iiwa14, {restarts} restarts, seed 0, max "
        f"{iterations} iterations, workers {args.workers or 'one per core'}; columns "
        f"{' '.join(args.columns)}"
    )
    # Problem (a)'s cost, for the one final evaluation of every column's θ*.
    final = PlacementCost.for_scenario(
        paper_problem("default", **size),
        demo=demo,
        workspace_model=model,
        robot=robot,
        collision_blind=True,
    )
    bounds, starts = restart_starts(robot, demo, restarts, seed=0)
    start = time.perf_counter()
    pipeline = StrongPipeline(final, bounds, DescentConfig().steps, iterations)
    build_s = time.perf_counter() - start
    unit, solve_only = ik_solve_seconds(pipeline.path_ik, args.ik_samples)
    print(
        f"one Drake IK solve (iiwa14, soft, SNOPT from the rest posture, median of "
        f"{args.ik_samples}): {1e3 * unit:.3f} ms built and solved ({1e3 * solve_only:.3f} ms "
        "the solve alone)"
    )
    figures: dict[str, Any] = {
        "frames": frames,
        "restarts": restarts,
        "max_iterations": iterations,
        "columns": args.columns,
        "ik_solve_s": unit,
        "ik_solve_only_s": solve_only,
        "starts": [s.tolist() for s in starts],
    }
    if "a" in args.columns:
        figures |= column_a(
            demo,
            model,
            robot,
            size=size,
            unit=unit,
            final=final,
            paper=not args.skip_paper,
            starts=starts,
        )
    if "b" in args.columns:
        figures |= column_b(demo, model, robot, size=size, unit=unit)
        if "default_s" in figures:
            figures["product_vs_default"] = figures["product_s"] / figures["default_s"]
            print(f"(b) product/default (a): {figures['product_vs_default']:.2f}x")
    if "c" in args.columns:
        strong_workers = args.workers or len(os.sched_getaffinity(0))
        figures |= column_c(
            pipeline, starts, workers=strong_workers, unit=unit, final=final, build_s=build_s
        )
        if "default_s" in figures:
            figures["strong_ratio"] = figures["strong_s"] / figures["default_s"]
            figures["strong_cost_change"] = (
                figures["default_cost"] - figures["strong_cost"]
            ) / abs(figures["strong_cost"])
            print(
                f"(c) ratio strong/default: {figures['strong_ratio']:.1f}x; default cost vs "
                f"strong: {figures['default_cost']:.6g} vs {figures['strong_cost']:.6g}, "
                f"{100 * figures['strong_cost_change']:+.3f} %"
            )
    if "k" in args.columns:
        figures |= column_k(args.kth, robot, size=size, unit=unit)
    if args.scaling:
        sizes = (25, 50, 100) if args.quick else (50, 100, 200, 400, 800)
        counts = (1, 2, 4) if args.quick else (1, 2, 4, 8, 16)
        figures |= scaling(robot, demo, model, sizes=sizes, counts=counts, size=size, unit=unit)
    for key in ("paper_s", "default_s", "product_s", "strong_s"):
        if key in figures:
            figures[key.replace("_s", "_ik_solves")] = figures[key] / unit
    print(
        "in Drake IK solves' worth: "
        + ", ".join(
            f"{key.removesuffix('_ik_solves')} {figures[key]:.0f}"
            for key in (
                "paper_ik_solves",
                "default_ik_solves",
                "product_ik_solves",
                "strong_ik_solves",
            )
            if key in figures
        )
    )
    figures["peak_rss_mib"] = peak_rss_mib()
    print(
        f"peak RSS: {figures['peak_rss_mib']['self']:.0f} MiB (this process), "
        f"{figures['peak_rss_mib']['children']:.0f} MiB (largest child process)"
    )
    keys = (
        "paper_s",
        "default_s",
        "ratio",
        "paper_cost",
        "default_cost",
        "product_s",
        "strong_s",
        "strong_cost",
        "ik_solve_s",
        "pruned_s",
        "pruned_cost",
        "kth_s",
        "kth_ik_solves",
        "tempo_price",
    )
    print(json.dumps({k: figures.get(k) for k in keys} | {"details": figures}))
    return figures


if __name__ == "__main__":
    main()
