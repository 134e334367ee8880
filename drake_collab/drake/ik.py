"""Inverse kinematics on Drake's ``InverseKinematics``, per pose and per trajectory.

Two modes:

* ``"constrained"``: the end effector must lie in a box of ±``position_tolerance``
  [m] around the target and within ``orientation_tolerance`` [rad] of its
  orientation; joint limits hold. A solve that fails is re-seeded from random
  postures within the limits (``attempts`` times, seeded) and then falls back
  to the soft solve, flagged as failed.
* ``"soft"``: position and orientation errors are costs, joint limits are
  bounds; it always returns the nearest reachable pose. The placement cost
  uses this mode.

Both add a small quadratic cost towards the robot's rest posture, which picks
one answer out of the redundant arm's self-motion. Reported errors are always
measured by forward kinematics of the returned q, never taken from the solver.
"""

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver, SolverOptions

from drake_collab.drake.robot import Robot, check_robot
from drake_collab.exceptions import ConfigError, InvalidInputError
from drake_collab.geometry.rotations import rotation_angle
from drake_collab.geometry.transforms import rigid_transform
from drake_collab.schema.solvers import IkConfig

__all__ = [
    "IkResult",
    "TrajectoryIkResult",
    "margin_limits",
    "measure_path",
    "reached_within",
    "solve_ik",
    "solve_trajectory_ik",
]

# Slack on the success test for the solver's own feasibility tolerance.
_SUCCESS_SLACK = 1e-7


@dataclass
class IkResult:
    """One solve: q [rad], whether the target was reached, FK-measured errors."""

    q: np.ndarray
    success: bool
    position_error: float
    orientation_error: float
    solver: str


@dataclass
class TrajectoryIkResult:
    """Per-frame answers of :func:`solve_trajectory_ik`.

    Attributes:
        q: (N, n) joint positions [rad].
        success: (N,) target reached within tolerance (measured by FK).
        position_error: (N,) ‖p_target − p_FK‖ [m].
        orientation_error: (N,) geodesic angle [rad]; NaN where no orientation was asked.
        reached_positions: (N, 3) p_WE by FK [m].
        reached_quaternions: (N, 4) (w, x, y, z) of R_WE by FK.
        fallback: (N,) the constrained solve failed and the soft answer is reported
            (its ``success`` is still FK's verdict on that answer).
        solver: the solver's name.
    """

    q: np.ndarray
    success: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    reached_positions: np.ndarray
    reached_quaternions: np.ndarray
    fallback: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    solver: str = ""

    @property
    def num_frames(self) -> int:
        return int(self.q.shape[0])


class _Solver:
    """The chosen Drake solver with its options, made once per call."""

    def __init__(self, config: IkConfig):
        snopt = SnoptSolver()
        if config.solver == "snopt" or (config.solver == "auto" and snopt.available()):
            if not (snopt.available() and snopt.enabled()):
                raise ConfigError("SNOPT is not available in this Drake build; use solver='ipopt'")
            self.solver: SnoptSolver | IpoptSolver = snopt
            self.name = "SNOPT"
            opts = SolverOptions()
            sid = snopt.solver_id()
            opts.SetOption(sid, "Major iterations limit", int(config.max_iterations))
            opts.SetOption(sid, "Major optimality tolerance", float(config.solver_tolerance))
            opts.SetOption(sid, "Major feasibility tolerance", float(config.solver_tolerance))
        else:
            ipopt = IpoptSolver()
            if not ipopt.available():
                raise ConfigError("neither SNOPT nor IPOPT is available in this Drake build")
            self.solver = ipopt
            self.name = "IPOPT"
            opts = SolverOptions()
            sid = ipopt.solver_id()
            opts.SetOption(sid, "tol", float(config.solver_tolerance))
            opts.SetOption(sid, "constr_viol_tol", float(config.solver_tolerance))
            opts.SetOption(sid, "max_iter", int(config.max_iterations))
            opts.SetOption(sid, "print_level", 0)
        self.options = opts


def _as_target(
    X_WE_target: RigidTransform | npt.ArrayLike,
) -> tuple[np.ndarray, RotationMatrix | None]:
    if isinstance(X_WE_target, RigidTransform):
        return X_WE_target.translation().copy(), X_WE_target.rotation()
    p = np.asarray(X_WE_target, dtype=float)
    if p.shape != (3,):
        raise InvalidInputError(
            f"target must be a RigidTransform X_WE or a position (3,) [m], got shape {p.shape}"
        )
    return p, None


def margin_limits(
    lower: npt.ArrayLike, upper: npt.ArrayLike, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """Joint limits ``lower``, ``upper`` [rad or m] moved ``margin`` (same unit) inside.

    A joint whose range is narrower than three margins keeps its middle third;
    infinite limits stay infinite.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if margin <= 0:
        return lower.copy(), upper.copy()
    with np.errstate(invalid="ignore"):
        inset = np.minimum(margin, (upper - lower) / 3.0)
    inset = np.where(np.isfinite(inset), inset, margin)
    return (np.where(np.isfinite(lower), lower + inset, lower),
            np.where(np.isfinite(upper), upper - inset, upper))  # fmt: skip


class _FrameSolver:
    """Builds and solves one frame's ``InverseKinematics`` program."""

    def __init__(self, robot: Robot, config: IkConfig, tool_offset: RigidTransform | None = None):
        self.robot = robot = check_robot(robot)
        self.config = config
        # X_EH: the controlled frame H, fixed in the end-effector frame E.
        self.X_EH = RigidTransform() if tool_offset is None else rigid_transform(tool_offset)
        self.p_EH = self.X_EH.translation().copy()
        self.R_EH = self.X_EH.rotation()
        self.solver = _Solver(config)
        self.q_context = robot.plant.GetPositions(robot.context).copy()
        others = np.ones(robot.plant.num_positions(), dtype=bool)
        others[robot.position_indices] = False
        self.other_indices = np.flatnonzero(others)
        self.rng = np.random.default_rng(config.seed)

    def _program(
        self,
        p_target: np.ndarray,
        R_target: RotationMatrix | None,
        mode: str,
        q_rest: np.ndarray | None = None,
    ) -> tuple[MathematicalProgram, np.ndarray]:
        robot, cfg = self.robot, self.config
        plant = robot.plant
        ik = InverseKinematics(plant, robot.context, with_joint_limits=True)
        q_vars = ik.q()
        prog = ik.prog()
        if len(self.other_indices):
            # Everything that is not the robot stays where the context has it.
            values = self.q_context[self.other_indices]
            prog.AddBoundingBoxConstraint(values, values, q_vars[self.other_indices])
        if cfg.joint_margin > 0:
            lo, hi = margin_limits(robot.lower_limits, robot.upper_limits, cfg.joint_margin)
            prog.AddBoundingBoxConstraint(lo, hi, q_vars[robot.position_indices])
        ee, world = robot.end_effector_frame, plant.world_frame()
        if mode == "constrained":
            # Solve inside a slightly smaller region than the user's so that an
            # answer at the constraint boundary, within the solver's own
            # feasibility tolerance, still passes the exact FK test. The angle
            # needs a relative margin: Drake constrains cos θ, and near θ = 0 a
            # small violation of cos θ is a large one of θ.
            tol = max(
                cfg.position_tolerance - 10 * cfg.solver_tolerance, 0.5 * cfg.position_tolerance
            )
            ik.AddPositionConstraint(ee, self.p_EH, world, p_target - tol, p_target + tol)
            if R_target is not None:
                ik.AddOrientationConstraint(
                    world, R_target, ee, self.R_EH, 0.8 * cfg.orientation_tolerance
                )
        else:
            ik.AddPositionCost(world, p_target, ee, self.p_EH, cfg.position_weight * np.eye(3))
            if R_target is not None and cfg.orientation_weight > 0:
                ik.AddOrientationCost(world, R_target, ee, self.R_EH, 2.0 * cfg.orientation_weight)
        if cfg.rest_posture_weight > 0:
            n = robot.num_joints
            prog.AddQuadraticErrorCost(
                cfg.rest_posture_weight * np.eye(n),
                robot.rest_posture if q_rest is None else q_rest,
                q_vars[robot.position_indices],
            )
        return prog, q_vars

    def _run(
        self,
        p_target: np.ndarray,
        R_target: RotationMatrix | None,
        q_guess: np.ndarray,
        mode: str,
        q_rest: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool]:
        prog, q_vars = self._program(p_target, R_target, mode, q_rest)
        guess = self.q_context.copy()
        guess[self.robot.position_indices] = np.clip(
            q_guess, self.robot.lower_limits, self.robot.upper_limits
        )
        result = self.solver.solver.Solve(prog, guess, self.solver.options)
        q_full = result.GetSolution(q_vars)
        q = np.clip(
            q_full[self.robot.position_indices], self.robot.lower_limits, self.robot.upper_limits
        )
        return q, bool(result.is_success())

    def measure(
        self, q: np.ndarray, p_target: np.ndarray, R_target: RotationMatrix | None
    ) -> tuple[RigidTransform, np.ndarray, float]:
        return _measure(self.robot, self.X_EH, q, p_target, R_target)

    def reached(self, p_err: np.ndarray, angle: float) -> bool:
        return reached_within(p_err, angle, self.config)

    def solve(
        self,
        p_target: np.ndarray,
        R_target: RotationMatrix | None,
        q_guess: np.ndarray,
        q_rest: np.ndarray | None = None,
    ) -> tuple[np.ndarray, bool, bool, RigidTransform, np.ndarray, float]:
        """(q, reached, fallback, X_WE, p_err, angle) for one frame (``q_rest``: the soft
        objective's rest posture [rad], default the robot's)."""
        cfg = self.config
        if cfg.position_only:
            R_target = None
        q, _ = self._run(p_target, R_target, q_guess, cfg.mode, q_rest)
        X, p_err, angle = self.measure(q, p_target, R_target)
        ok = self.reached(p_err, angle)
        fallback = False
        if cfg.mode == "constrained" and not ok:
            for _ in range(cfg.attempts):
                q_try, _ = self._run(
                    p_target, R_target, self.robot.random_positions(self.rng), "constrained"
                )
                X_try, e_try, a_try = self.measure(q_try, p_target, R_target)
                if self.reached(e_try, a_try):
                    q, X, p_err, angle, ok = q_try, X_try, e_try, a_try, True
                    break
            if not ok:
                # Report the nearest reachable pose, flagged; it counts as a
                # success only if FK shows it inside the tolerances after all.
                fallback = True
                q, _ = self._run(p_target, R_target, q_guess, "soft", q_rest)
                X, p_err, angle = self.measure(q, p_target, R_target)
                ok = self.reached(p_err, angle)
        return q, ok, fallback, X, p_err, angle


def _measure(
    robot: Robot,
    X_EH: RigidTransform,
    q: np.ndarray,
    p_target: np.ndarray,
    R_target: RotationMatrix | None,
) -> tuple[RigidTransform, np.ndarray, float]:
    """(X_WH by Drake's FK, p_err [m], angle [rad] or NaN) of q [rad] at one target."""
    X = robot.end_effector_pose(q).multiply(X_EH)
    p_err = X.translation() - p_target
    angle = np.nan if R_target is None else float(rotation_angle(R_target, X.rotation()))
    return X, p_err, angle


def reached_within(p_err: npt.ArrayLike, angle: float, config: IkConfig) -> bool:
    """Whether a frame is reached: every component of the position error p_err (3,) [m]
    within ``config.position_tolerance`` and the angle [rad] (NaN: not asked) within
    ``config.orientation_tolerance`` (with a slack for the solver's own tolerance)."""
    ok = bool(np.all(np.abs(np.asarray(p_err)) <= config.position_tolerance + _SUCCESS_SLACK))
    if not np.isnan(angle):
        ok = ok and angle <= config.orientation_tolerance + _SUCCESS_SLACK
    return ok


def measure_path(
    robot: Robot,
    q: npt.ArrayLike,
    positions: npt.ArrayLike,
    quaternions: npt.ArrayLike | None = None,
    *,
    config: IkConfig | None = None,
    tool_offset: RigidTransform | None = None,
    solver: str = "",
) -> TrajectoryIkResult:
    """A joint path q (N, n) [rad] as it is, judged against the targets: every frame's
    pose by Drake's forward kinematics, reached by :func:`reached_within`.

    Args:
        robot: the robot.
        q: (N, n) joint positions [rad].
        positions: (N, 3) targets p_WE [m] (p_WH with a tool offset).
        quaternions: (N, 4) target orientations (w, x, y, z), or None (position only).
        config: the tolerances (default ``IkConfig()``).
        tool_offset: X_EH, see :func:`solve_ik`.
        solver: the name recorded as the path's solver.
    """
    config = (config or IkConfig()).validate()
    positions, quaternions = check_path(positions, quaternions)
    if config.position_only:
        quaternions = None
    q = np.array(q, dtype=float)
    num = positions.shape[0]
    if q.shape != (num, robot.num_joints) or not np.all(np.isfinite(q)):
        raise InvalidInputError(
            f"q must be ({num}, {robot.num_joints}) finite joint positions [rad], "
            f"got shape {q.shape}"
        )
    X_EH = RigidTransform() if tool_offset is None else rigid_transform(tool_offset)
    success = np.zeros(num, dtype=bool)
    p_err, angle = np.zeros(num), np.full(num, np.nan)
    reached_p, reached_quat = np.zeros((num, 3)), np.zeros((num, 4))
    for n in range(num):
        R_target = None if quaternions is None else RotationMatrix(Quaternion(quaternions[n]))
        X, err, angle[n] = _measure(robot, X_EH, q[n], positions[n], R_target)
        success[n] = reached_within(err, angle[n], config)
        p_err[n] = np.linalg.norm(err)
        reached_p[n] = X.translation()
        reached_quat[n] = X.rotation().ToQuaternion().wxyz()
    return TrajectoryIkResult(
        q=q,
        success=success,
        position_error=p_err,
        orientation_error=angle,
        reached_positions=reached_p,
        reached_quaternions=reached_quat,
        fallback=np.zeros(num, dtype=bool),
        solver=solver,
    )


def _initial_guess(robot: Robot, q_guess: npt.ArrayLike | None) -> np.ndarray:
    if q_guess is None:
        return robot.rest_posture.copy()
    return robot._check_q(q_guess, "q_guess")


def solve_ik(
    robot: Robot,
    X_WE_target: RigidTransform | npt.ArrayLike,
    *,
    q_guess: npt.ArrayLike | None = None,
    config: IkConfig | None = None,
    tool_offset: RigidTransform | None = None,
) -> IkResult:
    """Joint positions that put the end effector at ``X_WE_target``.

    Args:
        robot: the robot.
        X_WE_target: target pose (``RigidTransform``), or a position (3,) [m]
            for a position-only target.
        q_guess: initial guess [rad] (default: the rest posture).
        config: IK settings (default ``IkConfig()``: constrained, 0.1 mm, 1 mrad).
        tool_offset: X_EH, a tool frame H fixed in the end-effector frame E; the
            target is then H's pose X_WH (default: H = E).
    """
    config = (config or IkConfig()).validate()
    p_target, R_target = _as_target(X_WE_target)
    if not np.all(np.isfinite(p_target)):
        raise InvalidInputError(f"target position is not finite: {p_target.tolist()}")
    frame_solver = _FrameSolver(robot, config, tool_offset)
    q, ok, _, _, p_err, angle = frame_solver.solve(
        p_target, R_target, _initial_guess(robot, q_guess)
    )
    return IkResult(
        q=q,
        success=ok,
        position_error=float(np.linalg.norm(p_err)),
        orientation_error=float(angle),
        solver=frame_solver.solver.name,
    )


def check_positions(
    positions: npt.ArrayLike, *, name: str = "positions", rows: str = "N"
) -> np.ndarray:
    """Validated (rows, 3) finite positions [m]; errors name the first bad frame."""
    positions = np.asarray(positions, dtype=float)
    if positions.ndim != 2 or positions.shape[1] != 3 or positions.shape[0] == 0:
        raise InvalidInputError(f"{name} must have shape ({rows}, 3) [m], got {positions.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(positions), axis=1))
    if len(bad):
        raise InvalidInputError(f"{name}: frame {bad[0]} is not finite: {positions[bad[0]]}")
    return positions


def check_path(
    positions: npt.ArrayLike, quaternions: npt.ArrayLike | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validated (N, 3) positions [m] and unit (N, 4) quaternions (w, x, y, z) or None.

    Errors name the first offending frame.
    """
    positions = check_positions(positions)
    if quaternions is None:
        return positions, None
    quaternions = np.asarray(quaternions, dtype=float)
    if quaternions.shape != (positions.shape[0], 4):
        raise InvalidInputError(
            f"quaternions must have shape ({positions.shape[0]}, 4) (w, x, y, z), "
            f"got {quaternions.shape}"
        )
    norms = np.linalg.norm(quaternions, axis=1)
    bad = np.flatnonzero(~np.isfinite(norms) | (norms < 1e-9))
    if len(bad):
        raise InvalidInputError(
            f"quaternions: frame {bad[0]} is not a valid rotation: {quaternions[bad[0]]}"
        )
    return positions, quaternions / norms[:, None]


def solve_trajectory_ik(
    robot: Robot,
    positions: npt.ArrayLike,
    quaternions: npt.ArrayLike | None = None,
    *,
    q_start: npt.ArrayLike | None = None,
    config: IkConfig | None = None,
    tool_offset: RigidTransform | None = None,
    warm_start: bool = True,
    q_rest: npt.ArrayLike | None = None,
) -> TrajectoryIkResult:
    """IK of every frame of a path, each warm-started from the previous answer.

    Args:
        robot: the robot.
        positions: (N, 3) targets p_WE [m] (p_WH with a tool offset).
        quaternions: (N, 4) target orientations (w, x, y, z), or None (position only).
        q_start: initial guess [rad] of the first frame (default: rest posture);
            or (N, n), one guess per frame.
        config: IK settings.
        tool_offset: X_EH, see :func:`solve_ik`.
        warm_start: start each frame from the previous frame's answer; False
            starts every frame from ``q_start`` (or the rest posture).
        q_rest: (N, n) each frame's rest posture of the soft objective [rad]
            (default: the robot's; e.g. a smoothed joint path, whose self-motion
            the polish then keeps).
    """
    config = (config or IkConfig()).validate()
    positions, quaternions = check_path(positions, quaternions)
    num = positions.shape[0]
    frame_solver = _FrameSolver(robot, config, tool_offset)
    q_all = np.zeros((num, robot.num_joints))
    success = np.zeros(num, dtype=bool)
    fallback = np.zeros(num, dtype=bool)
    p_err = np.zeros(num)
    angle = np.full(num, np.nan)
    reached_p = np.zeros((num, 3))
    reached_quat = np.zeros((num, 4))
    rests = None
    if q_rest is not None:
        rests = np.asarray(q_rest, dtype=float)
        if rests.shape != (num, robot.num_joints) or not np.all(np.isfinite(rests)):
            raise InvalidInputError(
                f"q_rest must be ({num}, {robot.num_joints}) finite joint positions [rad], "
                f"got shape {rests.shape}"
            )
    per_frame = None
    if q_start is not None and np.ndim(q_start) == 2:
        per_frame = np.asarray(q_start, dtype=float)
        if per_frame.shape != (num, robot.num_joints):
            raise InvalidInputError(
                f"q_start must be ({robot.num_joints},) or ({num}, {robot.num_joints}), "
                f"got {per_frame.shape}"
            )
        q_first = per_frame[0]
    else:
        q_first = _initial_guess(robot, q_start)
    q_guess = q_first
    for n in range(num):
        R_target = None
        if quaternions is not None:
            R_target = RotationMatrix(Quaternion(quaternions[n]))
        if per_frame is not None:
            q_guess = per_frame[n]
        elif not warm_start:
            q_guess = q_first
        q, ok, fb, X, err, ang = frame_solver.solve(
            positions[n], R_target, q_guess, None if rests is None else rests[n]
        )
        q_all[n], success[n], fallback[n] = q, ok, fb
        p_err[n], angle[n] = np.linalg.norm(err), ang
        reached_p[n] = X.translation()
        reached_quat[n] = X.rotation().ToQuaternion().wxyz()
        q_guess = q
    return TrajectoryIkResult(
        q=q_all,
        success=success,
        position_error=p_err,
        orientation_error=angle,
        reached_positions=reached_p,
        reached_quaternions=reached_quat,
        fallback=fallback,
        solver=frame_solver.solver.name,
    )
