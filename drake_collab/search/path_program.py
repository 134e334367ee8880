"""θ and the whole joint path in one program (SNOPT): the repair of a tool path's answer.

The search moves θ and lets the IK answer each frame; its answer is a function of θ
alone. On a tool path that asks for a joint-step bound (B*'s |Δq| ≤ 0.2 rad between
waypoints) that is often not enough: at a given θ the IK settles each frame on its
own (the redundant arm's self-motion, the 6-DoF arm's branch), and the step bound
holds only near the placements whose joint paths are continuous. Where the search's
answer misses reach, safety or the joints, this program solves for the placement
θ = (x, y, yaw) and every frame's posture q_1 … q_N together, the requirements as
constraints:

- reach: each component of the position error R_T,nᵀ (p_E(q_n) − p_T,n(θ)) and of the
  rotation error vee(skew(R_T,nᵀ R_E(q_n))) (the sine of the angle times the axis)
  within :data:`REACH_AIM`/√3 of the IK's tolerance: the norm is inside it, so every axis of any
  frame is (the world's, the target's: B*'s log6 criterion); and the cosine of the
  rotation error's angle ≥ 0 (the sine is small near a half-turn too);
- safety: the soft minimum (τ = :data:`SOFT_MIN` [m], at most the true minimum) of
  Drake's exact signed distances (:mod:`drake_collab.drake.exact_distances`) ≥ the
  cell margin and the self margin, on the pairs the search checks (the capsules the
  search measures cover the links and are up to 4 cm short: the UR10e's generating
  paths of the B* benchmark, 5 cm clear by Drake, were 1–4 cm by the capsules);
- joints: the limits less the joint margin (bounds), and
  |q_{n+1,j} − q_{n,j}| ≤ ``max_joint_step`` − :data:`STEP_SLACK` (linear);

with the smoothest path, Σ‖q_{n+1} − q_n‖² (tiny weight), as the objective among the
answers near its start. SNOPT (Drake's) solves it from each start in turn — the
search's answer, each restart's end with its own path, then in turn a seeded random
placement and seeded random first-frame postures at the unsolved answer nearest to
meeting the constraints (B* draws up to 25 random IK starts per path) — and the first
start whose answer (measured by Drake's forward kinematics) meets more of the levels
than the search's answer wins. Units: m, rad.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt
from pydrake.autodiffutils import ExtractValue, InitializeAutoDiff
from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.drake.exact_distances import ExactClearances
from drake_collab.drake.ik import margin_limits, measure_path
from drake_collab.drake.robot import Robot
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.geometry.rotations import quaternion_to_matrix
from drake_collab.requirements import LEVELS, Requirements, measure_requirements
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.scenario import Scenario
from drake_collab.search.answer import Found, answer_exists, robot_with_cell
from drake_collab.search.lexicographic import requirements_at, take_measurements

__all__ = ["PathProgram", "ProgramAnswer", "repair_with_path_program"]

SOFT_MIN = 0.002  # [m] the clearances' soft-minimum length τ (at most the minimum)
REACH_AIM = 0.95  # of the IK's tolerances (the answer is measured as it is, not polished)
# [rad] under max_joint_step: SNOPT meets its linear constraints to 1e-6. (A margin of
# 2.5 % instead made the B* benchmark's 64-waypoint paths infeasible for a 6-DoF arm at
# their own generating placement: their steps are drawn up to the bound.)
STEP_SLACK = 1.0e-5
# [m] over each clearance margin: SNOPT meets its constraints to ~1e-6, and the answer
# is judged by Drake's exact distances (B*'s referee asks ≥ 5 cm, not 5 cm − 1 µm).
CLEARANCE_SLACK = 1.0e-5
SMOOTHNESS = 1.0e-3  # [1/rad²] weight of Σ‖Δq‖² among the feasible answers
MAJOR_ITERATIONS = 100
# Paths longer than this are not repaired: Drake hands one binding's evaluator the
# derivatives of every variable, so a solve's work grows with N² (64 waypoints: 0.3–7 s).
MAX_FRAMES = 128
STARTS_FRAMES = 64  # a path this long gets requirements.path_starts starts, a shorter more
MAX_STARTS_FACTOR = 8  # (a path out of reach tries every start: 8 frames, 128, ~25 s)
# Random first-frame postures a later start chooses its batched path from (the one
# nearest to meeting the constraints: a 6-DoF arm has up to 8 branches), for a path of
# STARTS_FRAMES frames; a shorter path, with more starts and cheaper ones, fewer (at
# least 1): its program solves take no longer than the batched paths that choose.
FIRST_POSTURES = 16
EXACT_REACH = 0.1  # [m] pairs this far beyond the margin are not measured (not near it)
_UNBOUNDED = 1.0e3  # [m] a clearance's upper bound (an absent obstacle gives inf)
_SKEW_Z = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@dataclass(frozen=True)
class ProgramAnswer:
    """One solve of the program: θ [m, m, rad], q (N, n) [rad], whether SNOPT found
    every constraint met, and the time it took [s]."""

    theta: np.ndarray
    q: np.ndarray
    solved: bool
    seconds: float


class PathProgram:
    """The program for one take of ``cost`` with the margins of ``scenario``.

    Args:
        cost: one take's placement cost (a tool path: no partner).
        scenario: the problem (its IK tolerances, clearance margins, requirements).
        bounds: the search box θ stays in.
    """

    def __init__(self, cost: PlacementCost, scenario: Scenario, bounds: PlacementBounds):
        self.cost = cost
        self.chain = cost.chain  # (with the tool offset)
        robot = cost.robot
        margin = max(scenario.ik.joint_margin, scenario.requirements.joint_margin)
        self.lower, self.upper = margin_limits(robot.lower_limits, robot.upper_limits, margin)
        self.bounds = bounds
        placed = cost.placed(Placement())  # the path in D, z offset included
        part = placed.robot
        self.p_D = np.asarray(part.positions, dtype=float)
        self.R_D = (
            quaternion_to_matrix(np.asarray(part.quaternions, dtype=float))
            if cost.uses_orientation
            else None
        )
        # Per component in the target's frame, within 1/√3 of the tolerance: the norm is
        # then inside it, so every axis of any frame is (the world's, the target's).
        self.position_bound = REACH_AIM * scenario.ik.position_tolerance / math.sqrt(3.0)
        angle = REACH_AIM * scenario.ik.orientation_tolerance
        self.rotation_bound = math.sin(angle) / math.sqrt(3.0)
        step = scenario.requirements.max_joint_step
        self.step = None if step is None else step - STEP_SLACK
        self.clearance = cost.clearance_model
        self.margins: list[tuple[str, float]] = []
        self.exact: ExactClearances | None = None
        if self.clearance is not None:
            if cost.cell is not None:
                self.margins.append(("cell", scenario.clearance.cell_margin))
            if cost.clearance_config.self_collision and len(self.clearance.self_pairs):
                self.margins.append(("self", scenario.clearance.self_margin))
            self.exact = exact_clearances(cost, scenario)
        self._pose_rows = 7 if self.R_D is not None else 3
        self.rows = self._pose_rows + len(self.margins)

    @property
    def num_frames(self) -> int:
        return len(self.p_D)

    # ------------------------------------------------------------------ constraints
    def constraints(
        self, theta: npt.ArrayLike, q: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The constraints' values (N, rows) and their Jacobians: d/dθ (N, rows, 3) and
        d/dq_n (N, rows, n). Rows: the position error in the target's frame [m] (3),
        the rotation error vee(skew(R_Tᵀ R_E)) and the cosine of its angle (3 + 1, if
        oriented), then each clearance [m] (cell, self)."""
        x, y, yaw = (float(v) for v in np.asarray(theta, dtype=float))
        q = np.asarray(q, dtype=float)
        N, n = q.shape
        R_E, p_E = self.chain.forward_kinematics(q)
        J = self.chain.jacobian(q)  # (N, 6, n): angular rows, then linear
        c, s = math.cos(yaw), math.sin(yaw)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        values = np.zeros((N, self.rows))
        d_theta = np.zeros((N, self.rows, 3))
        d_q = np.zeros((N, self.rows, n))
        # e_p = R_Tᵀ (p_E − p_T), p_T = Rz p_D + t: the error in the target's frame.
        d = (p_E - np.array([x, y, 0.0])) @ Rz  # Rzᵀ (p_E − t)
        B = np.einsum("ij,njk->nik", Rz, self.R_D) if self.R_D is not None else None
        if B is None:
            values[:, 0:3] = d - self.p_D
            d_q[:, 0:3] = np.einsum("ji,njk->nik", Rz, J[:, 3:])
            d_theta[:, 0:3, 0:2] = -Rz.T[None, :, 0:2]
            # d/dyaw of Rzᵀ (p_E − t) = −[ẑ]× d, as rows d [ẑ]×.
            d_theta[:, 0:3, 2] = d @ _SKEW_Z
        else:
            assert self.R_D is not None
            Bt = B.transpose(0, 2, 1)  # R_Tᵀ = R_Dᵀ Rzᵀ
            values[:, 0:3] = np.einsum("nji,nj->ni", self.R_D, d - self.p_D)
            d_q[:, 0:3] = Bt @ J[:, 3:]
            d_theta[:, 0:3, 0:2] = -Bt[:, :, 0:2]
            d_theta[:, 0:3, 2] = -np.einsum("nji,jk,nk->ni", self.R_D, _SKEW_Z, d)
            # R_err = R_Tᵀ R_E; e_R = vee(skew(R_err)) (sin θ times the axis);
            # dR_err = [u]× R_err with u = R_Tᵀ ω (ω the world angular motion of E, or
            # −ẑ for a yaw of the targets), so de_R = ½ (tr(R_err) I − R_err) u.
            R_err = Bt @ R_E
            values[:, 3] = 0.5 * (R_err[:, 2, 1] - R_err[:, 1, 2])
            values[:, 4] = 0.5 * (R_err[:, 0, 2] - R_err[:, 2, 0])
            values[:, 5] = 0.5 * (R_err[:, 1, 0] - R_err[:, 0, 1])
            trace = np.trace(R_err, axis1=1, axis2=2)
            G = 0.5 * (trace[:, None, None] * np.eye(3) - R_err) @ Bt
            d_q[:, 3:6] = G @ J[:, :3]
            d_theta[:, 3:6, 2] = -G[:, :, 2]
            # cos(angle) = (tr(R_err) − 1)/2 ≥ 0: vee(skew) is small near a half-turn too.
            # d tr([u]× R_err) = −2 u·e_R, so d cos = −e_R·u.
            e_R = values[:, 3:6]
            values[:, 6] = 0.5 * (trace - 1.0)
            d_q[:, 6] = -np.einsum("ni,nij,njk->nk", e_R, Bt, J[:, :3])
            d_theta[:, 6, 2] = np.einsum("ni,ni->n", e_R, Bt[:, :, 2])
        row = self._pose_rows
        exact = None if self.exact is None else self.exact.evaluate(q, smoothing=SOFT_MIN)
        for k, (name, _) in enumerate(self.margins):
            assert self.clearance is not None
            if exact is not None:
                distance, gradient = exact[0:2] if name == "cell" else exact[2:4]
            else:
                measure = (
                    self.clearance.cell_clearance
                    if name == "cell"
                    else self.clearance.self_clearance
                )
                distance, gradient = measure(q, smoothing=SOFT_MIN)
            finite = np.isfinite(distance)
            values[:, row + k] = np.where(finite, distance, _UNBOUNDED)
            d_q[:, row + k] = np.where(finite[:, None], gradient, 0.0)
        return values, d_theta, d_q

    def _row_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        pose = [self.position_bound] * 3
        if self.R_D is not None:
            pose += [self.rotation_bound] * 3
        lower = [-b for b in pose] + ([0.0] if self.R_D is not None else [])
        upper = pose + ([1.0 + 1e-9] if self.R_D is not None else [])
        lower += [margin + CLEARANCE_SLACK for _, margin in self.margins]
        upper += [_UNBOUNDED] * len(self.margins)
        N = self.num_frames
        return np.tile(lower, N), np.tile(upper, N)

    def violation(self, theta: npt.ArrayLike, q: npt.ArrayLike) -> float:
        """How far θ [m, m, rad] and q (N, n) [rad] are from meeting the constraints:
        each row's excess over its bounds in units of its own tolerance (the pose
        rows' bound, the cosine 1, a clearance's margin [m], at least 1 mm), and each
        joint step's excess in units of the bound, summed (0: every constraint met).
        A pose row's tolerance is under a millimetre, so a frame off its target
        outweighs a step over the bound by as much in radians."""
        q = np.clip(np.asarray(q, dtype=float), self.lower, self.upper)
        values = self.constraints(theta, q)[0].ravel()
        lower, upper = self._row_bounds()
        scale = np.tile(self._row_scales(), self.num_frames)
        excess = np.maximum(lower - values, 0.0) + np.maximum(values - upper, 0.0)
        total = float(np.sum(excess / scale))
        if self.step is not None and self.step > 0 and len(q) > 1:
            excess_steps = np.maximum(np.abs(np.diff(q, axis=0)) - self.step, 0.0)
            total += float(np.sum(excess_steps)) / self.step
        return total

    def _row_scales(self) -> np.ndarray:
        scales = [self.position_bound] * 3
        if self.R_D is not None:
            scales += [self.rotation_bound] * 3 + [1.0]
        scales += [max(margin, 1e-3) for _, margin in self.margins]
        return np.array(scales)

    # ------------------------------------------------------------------ solve
    def solve(self, theta0: npt.ArrayLike, q0: npt.ArrayLike) -> ProgramAnswer:
        """SNOPT from θ0 (3,) [m, m, rad] and q0 (N, n) [rad] (clipped into the limits)."""
        started = time.perf_counter()
        q0 = np.clip(np.asarray(q0, dtype=float), self.lower, self.upper)
        N, n = q0.shape
        prog = MathematicalProgram()
        theta = prog.NewContinuousVariables(3, "theta")
        Q = prog.NewContinuousVariables(N, n, "q")
        prog.AddBoundingBoxConstraint(self.bounds.lower, self.bounds.upper, theta)
        prog.AddBoundingBoxConstraint(np.tile(self.lower, N), np.tile(self.upper, N), Q.ravel())
        rows = self.rows
        columns = 3 + N * n
        # One binding for every frame (one vectorised evaluation), its sparsity given:
        # row block n depends on θ and q_n only.
        frame_of_row = np.repeat(np.arange(N), rows)

        def evaluate(z: np.ndarray) -> np.ndarray:
            autodiff = z.dtype == object
            values = ExtractValue(z).ravel() if autodiff else np.asarray(z, dtype=float)
            v, d_theta, d_q = self.constraints(values[:3], values[3:].reshape(N, n))
            if not autodiff:
                return v.ravel()
            jacobian = np.zeros((N * rows, columns))
            jacobian[:, :3] = d_theta.reshape(N * rows, 3)
            cols = 3 + frame_of_row[:, None] * n + np.arange(n)
            np.put_along_axis(jacobian, cols, d_q.reshape(N * rows, n), axis=1)
            # (Drake seeds z with the identity: its gradient is dz/dz.)
            return InitializeAutoDiff(v.ravel(), jacobian)

        lower, upper = self._row_bounds()
        binding = prog.AddConstraint(evaluate, lower, upper, np.concatenate([theta, Q.ravel()]))
        pattern = []
        for r in range(N * rows):
            frame = int(frame_of_row[r])
            pattern += [(r, c) for c in range(3)]
            pattern += [(r, 3 + frame * n + j) for j in range(n)]
        binding.evaluator().SetGradientSparsityPattern(pattern)
        difference = np.hstack([-np.eye(n), np.eye(n)])
        for k in range(N - 1):
            pair = np.concatenate([Q[k], Q[k + 1]])
            if self.step is not None:
                prog.AddLinearConstraint(
                    difference, np.full(n, -self.step), np.full(n, self.step), pair
                )
            prog.AddQuadraticCost(
                2.0 * SMOOTHNESS * difference.T @ difference, np.zeros(2 * n), pair, is_convex=True
            )
        prog.SetInitialGuess(theta, np.asarray(theta0, dtype=float))
        prog.SetInitialGuess(Q, q0)
        solver = SnoptSolver()
        options = SolverOptions()
        options.SetOption(solver.solver_id(), "Major iterations limit", MAJOR_ITERATIONS)
        result = solver.Solve(prog, None, options)
        return ProgramAnswer(
            theta=np.asarray(result.GetSolution(theta), dtype=float),
            # (SNOPT holds bounds to its feasibility tolerance; the limits are exact.)
            q=np.clip(result.GetSolution(Q).reshape(N, n), self.lower, self.upper),
            solved=bool(result.is_success()),
            seconds=time.perf_counter() - started,
        )


def exact_clearances(cost: PlacementCost, scenario: Scenario) -> ExactClearances | None:
    """Drake's exact distances for the program: the robot and the cell (every link
    but the base, the floor included), and the self pairs the search checks (links
    three or more joints apart, as B*); None (the capsules, then): the robot has no
    SceneGraph, or no diagram of ours holds the cell (a robot built in code)."""
    model = cost.clearance_model
    if model is None:
        return None
    with_cell = None
    if cost.cell is not None:
        with_cell, _ = robot_with_cell(cost.robot, scenario)
        if with_cell is None or with_cell is cost.robot:
            # No diagram of ours with the cell in it (a user's plant, or the cell could
            # not be built): the capsules, which measure the cell as the search does.
            return None
    pairs = model.self_pair_bodies if cost.clearance_config.self_collision else []
    margin = max(scenario.clearance.cell_margin, scenario.clearance.self_margin)
    return ExactClearances(
        with_cell if with_cell is not None else cost.robot,
        cell=with_cell is not None,
        self_pairs=pairs,
        max_distance=margin + EXACT_REACH,
    )


def _requirements(
    cost: PlacementCost,
    theta: Placement,
    final: CostBreakdown,
    config: RequirementsConfig,
    exact: ExactClearances | None,
) -> Requirements:
    """The requirements at θ with the answer ``final``, its clearances Drake's exact
    ones where the program holds them so (the capsules are centimetres short)."""
    assert final.ik is not None
    measured = take_measurements(cost, theta, final.ik, config)
    if exact is not None:
        cell, _, own, _ = exact.evaluate(final.ik.q, smoothing=1e-9)
        measured = replace(
            measured,
            cell=cell if exact.measures_cell else measured.cell,
            self_collision=own if exact.measures_self else measured.self_collision,
        )
    return measure_requirements(measured)


# ---------------------------------------------------------------------- the repair
def measured_at(cost: PlacementCost, theta: Placement, q: np.ndarray) -> CostBreakdown:
    """φ and its terms at θ with the joint path q (N, n) [rad] as it is, every frame's
    pose by Drake's forward kinematics and judged by the IK's tolerances.

    (Not polished by Drake's IK: along the redundant arm's self-motion its objective
    is flat but for the small rest-posture term, and SNOPT stopped up to 0.03 rad away
    along it, past the joint-step bound the program had met.)
    """
    placed = cost.placed(theta)
    part = placed.robot
    ik = measure_path(
        cost.robot, q, part.positions, part.quaternions if cost.uses_orientation else None,
        config=cost.ik_config, tool_offset=cost.tool_offset, solver="path program (SNOPT)",
    )  # fmt: skip
    cost.evaluations += 1
    return cost.breakdown(placed, ik, theta=theta)


# The levels the program holds as constraints: reach, safety, joints.
PROGRAM_LEVELS = LEVELS[: LEVELS.index("joints") + 1]


def _starts(
    found: Found,
) -> tuple[list[tuple[np.ndarray, np.ndarray | None]], list[np.ndarray]]:
    """The first starts (θ, joint path or None: from the rest posture), in order:
    the answer with its own path, then the answer and each other restart's end with
    the batched path from the rest posture; and those distinct θ."""
    answer = found.finals[0].ik
    assert answer is not None
    best = found.theta.to_array()
    ends = sorted((run.final.total, i) for i, run in enumerate(found.runs) if i != found.best)
    distinct = [best]
    for _, i in ends:
        theta = np.asarray(found.runs[i].history.thetas[-1], dtype=float)
        if not any(np.allclose(theta, other, atol=1e-6) for other in distinct):
            distinct.append(theta)
    starts: list[tuple[np.ndarray, np.ndarray | None]] = [(best, np.asarray(answer.q, dtype=float))]
    # The answer's θ with its path from the rest posture (not Drake's polish of it), and
    # every other end.
    starts += [(theta, None) for theta in distinct]
    return starts, distinct


class _LaterStarts:
    """The starts after the first ones, in turn: a θ drawn in the bounds (its path
    from the rest posture), then :data:`FIRST_POSTURES` random first-frame postures at
    the θ of the unsolved program answer that came nearest to meeting the
    constraints (none yet: the search's ends in turn), of which the caller keeps the
    one whose batched path is nearest (:func:`_nearest_path`).

    Why the program's ends: SNOPT finds the placement before the posture. On B*'s
    64-waypoint UR10e path #0 (every step drawn up to the bound, so only the
    generating placement and its turns about the base meet it), from 6 starts
    0.1–0.85 m off the generating placement on the generating path's branch it
    ended within 3.5 cm of it 4 times (solved twice); from the batched path of the
    rest posture, started up to 0.1 m off, within 1.5 cm, unsolved (another branch of
    the 6-DoF arm's inverse kinematics). From 16 random first postures at one such
    end, one solved (BUILD_NOTES, session 13). At the search's own answer, 0.65 m
    away, the batched paths of 24 random first postures reached at most 15 of the
    64 frames.
    """

    def __init__(
        self,
        robot: Robot,
        bounds: PlacementBounds,
        distinct: list[np.ndarray],
        seed: int,
        postures: int = FIRST_POSTURES,
    ) -> None:
        self._robot = robot
        self._postures = postures
        self._bounds = bounds
        self._distinct = distinct
        self._rng = np.random.default_rng([seed, 21])
        self._nearest: tuple[float, np.ndarray] | None = None
        self._k = 0

    def unsolved(self, theta: np.ndarray, violation: float) -> None:
        """Note an unsolved answer's θ [m, m, rad] and its violation (see
        :meth:`PathProgram.violation`)."""
        if math.isfinite(violation) and (self._nearest is None or violation < self._nearest[0]):
            self._nearest = (violation, self._bounds.project(theta))

    def next(self) -> tuple[np.ndarray, np.ndarray | None]:
        """θ [m, m, rad] and the first-frame postures to choose from (K, n) [rad]
        (None: the path from the rest posture)."""
        k = self._k
        self._k += 1
        if k % 2 == 0:
            return self._rng.uniform(self._bounds.lower, self._bounds.upper), None
        # (A joint without limits: within ±π.)
        firsts = self._robot.random_positions(self._rng, self._postures)
        if self._nearest is not None:
            return self._nearest[1], firsts
        return self._distinct[(k // 2) % len(self._distinct)], firsts


def _nearest_path(
    cost: PlacementCost, program: PathProgram, theta: np.ndarray, firsts: np.ndarray
) -> np.ndarray:
    """Of the batched paths at θ [m, m, rad] from each first posture (K, n) [rad], the
    one (N, n) [rad] nearest to meeting the program's constraints."""
    best: tuple[float, np.ndarray] | None = None
    placed = cost.placed(Placement.from_array(theta))  # (once: only the IK differs)
    for first in firsts:
        path = cost.solve_ik(placed, q_init=first, backend="batch")
        violation = program.violation(theta, path.q)
        violation = violation if math.isfinite(violation) else math.inf
        if best is None or violation < best[0]:
            best = (violation, np.asarray(path.q, dtype=float))
    assert best is not None
    return best[1]


def postures_for(num_frames: int) -> int:
    """The random first postures a later start chooses from on a path of ``num_frames``
    frames: :data:`FIRST_POSTURES` at :data:`STARTS_FRAMES` frames or more, in
    proportion for fewer, at least 1."""
    return max(1, FIRST_POSTURES * min(num_frames, STARTS_FRAMES) // STARTS_FRAMES)


def starts_for(path_starts: int, num_frames: int) -> int:
    """The starts the repair tries on a path of ``num_frames`` frames: ``path_starts``
    for :data:`STARTS_FRAMES` frames or more, in proportion for fewer (the same frames
    solved: a start's work grows with N; a short 6-DoF path's placements that hold
    the step bound are few and far apart, and measured, 16 starts missed them where
    35 found one), at most :data:`MAX_STARTS_FACTOR` times as many."""
    return path_starts * min(MAX_STARTS_FACTOR, max(1, STARTS_FRAMES // max(num_frames, 1)))


def repair_with_path_program(
    cost: PlacementCost, scenario: Scenario, bounds: PlacementBounds, found: Found
) -> tuple[Found, dict[str, object] | None]:
    """The search's answer, or the program's where it meets more of the levels.

    Runs only where the answer misses reach, safety or the joints, for a path of at
    most :data:`MAX_FRAMES` frames (robot-only tasks: the partner moves with θ, which
    the program does not model). A repaired answer's joint path is the program's, not
    the IK's function of θ: the result's metadata (``path_program``) says so. Returns the answer
    and the record of the program's work (None: not run): starts tried (0: Drake's
    exact distances found the answer meeting those levels already, where the capsules
    did not), the one that won (None: none), seconds.
    """
    config = scenario.requirements
    count = config.path_starts
    if count == 0 or cost.has_partner or cost.num_frames > MAX_FRAMES:
        return found, None
    held = len(PROGRAM_LEVELS)
    if requirements_at(cost, found.theta.to_array(), found.finals[0], config).levels_met >= held:
        return found, None
    started = time.perf_counter()
    program = PathProgram(cost, scenario, bounds)
    # Both answers judged alike: by the exact clearances where the program uses them.
    current = _requirements(cost, found.theta, found.finals[0], config, program.exact)
    if current.levels_met >= held:
        # The capsules ran short where Drake's exact distances are clear: nothing to
        # mend, but the search's record of what exists was made with the capsules.
        seconds = time.perf_counter() - started
        kept = replace(found, wall_time=found.wall_time + seconds,
                       exists=_exists(found, current, held))  # fmt: skip
        return kept, {"starts": 0, "won": None, "seconds": round(seconds, 3)}
    if current.levels_met >= 1:
        # More starts on a short path whose answer reaches every frame; as many as
        # asked where it does not (measured: a 4-frame path out of reach took 32 s with
        # 128 starts, 8.5 s before the program).
        count = starts_for(count, cost.num_frames)
    best_key = current.key()
    won: tuple[int, Placement, CostBreakdown, Requirements] | None = None
    tried = 0
    first_starts, distinct = _starts(found)
    later = _LaterStarts(cost.robot, bounds, distinct, scenario.seed,
                         postures_for(cost.num_frames))  # fmt: skip
    for index in range(count):
        tried = index + 1
        if index < len(first_starts):
            theta0, q0 = first_starts[index]
        else:
            theta0, firsts = later.next()
            q0 = None if firsts is None else _nearest_path(cost, program, theta0, firsts)
        if q0 is None:
            path = cost.evaluate(theta0, backend="batch").ik
            assert path is not None
            q0 = path.q
        answer = program.solve(theta0, q0)
        if not answer.solved:
            later.unsolved(answer.theta, program.violation(answer.theta, answer.q))
            continue
        theta = Placement.from_array(bounds.project(answer.theta))
        final = measured_at(cost, theta, answer.q)
        measured = _requirements(cost, theta, final, config, program.exact)
        if measured.key() < best_key:
            best_key, won = measured.key(), (index, theta, final, measured)
            if measured.levels_met >= held:
                break
    seconds = time.perf_counter() - started
    record: dict[str, object] = {
        "starts": tried,
        "won": None if won is None else won[0],
        "seconds": round(seconds, 3),
    }
    found = replace(found, wall_time=found.wall_time + seconds)
    if won is None:
        return found, record
    _, theta, final, measured = won
    # (The program keeps the full joint margin: nothing was relaxed.)
    repaired = replace(found, theta=theta, finals=[final], exists=_exists(found, measured, held),
                       margin_relaxed=False)  # fmt: skip
    return repaired, record


def _exists(found: Found, measured: Requirements, held: int) -> dict[str, bool | None]:
    """:func:`~drake_collab.search.answer.answer_exists` for the levels the program holds."""
    return answer_exists(found.exists, measured, up_to=held)
