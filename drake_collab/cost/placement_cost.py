"""The placement cost φ(θ) = φ_acc + φ_orient + φ_hum + φ_joints + φ_ws (the paper's Eq. 3–6).

For a placement θ = (x, y, yaw) the demonstration is moved rigidly in the
floor plane; the robot's part is solved by soft IK frame by frame and

* accuracy     α_acc · Σ_n ‖x_n − x̃_n‖²           (x̃ by FK of the IK answer) [m²]
* orientation  α_orient · Σ_n angle(q_n, q̃_n)²     (geodesic, ``quaternion_angle``) [rad²]
* human        −α_hum · Σ_i π_i 𝒩(x* | μ_i, Σ_i)   (x* the placed human part's start)
               or −α_hum · log Σ_i π_i 𝒩(…)        (``human_term="log_density"``)
* joints       α_joints · Σ_n Σ_j ((Ω_max,j − Δ_Ω,nj) / Ω_max,j)²
               (Ω_max,j half the range of joint j, Δ_Ω,nj the distance of q_nj to its
               nearer limit: 0 at mid-range, 1 at a limit)
* workspace    α_ws · Σ_n ‖x_n − x_center‖² [m²]
"""

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform
from scipy.spatial.transform import Rotation

from drake_collab.batch import (
    BatchIkResult,
    KinematicChain,
    solve_path_batch,
    solve_trajectory_batch,
)
from drake_collab.batch.clearance import ClearanceApproximation, Obstacles, Penalty
from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.drake.clearance import (
    PartnerGeometry,
    exempt_link_frames,
    handover_frames,
    partner_bodies,
    partner_geometry,
)
from drake_collab.drake.ik import TrajectoryIkResult, margin_limits, solve_trajectory_ik
from drake_collab.drake.robot import Robot, check_robot, load_robot
from drake_collab.exceptions import (
    ConfigError,
    InvalidInputError,
    NotFittedError,
    shown,
)
from drake_collab.geometry.placement import Placement
from drake_collab.geometry.rotations import matrix_to_quaternion, quaternion_angle
from drake_collab.geometry.transforms import rigid_transform
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.schema.batch_ik import BatchIkConfig
from drake_collab.schema.cell import Cell
from drake_collab.schema.clearance import ClearanceConfig
from drake_collab.schema.solvers import IkConfig, placement_ik_config
from drake_collab.schema.weights import BACKENDS, CostWeights
from drake_collab.workspace.density import WorkspaceDensity

if TYPE_CHECKING:  # (config and result import this module)
    from drake_collab.schema.scenario import Scenario


class OptimisedPlacement(Protocol):
    """What :meth:`PlacementCost.for_result` reads of a result (a ``PlacementResult``)."""

    @property
    def scenario(self) -> "Scenario | None": ...

    @property
    def theta(self) -> Placement: ...

    @property
    def placed_demo(self) -> CollaborativeDemo: ...


__all__ = [
    "PlacementCost",
    "check_workspace_model",
    "joint_limit_term",
]


def _path_velocity(q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """q̇ (N, n) of a path q (N, n) at ``times`` (N,) [s]: central differences, one-sided ends."""
    v = np.empty_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (times[2:] - times[:-2])[:, None]
    v[0] = (q[1] - q[0]) / (times[1] - times[0])
    v[-1] = (q[-1] - q[-2]) / (times[-1] - times[-2])
    return v


def _path_velocity_transpose(g: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Dᵀg for the linear map q ↦ q̇ = D q of :func:`_path_velocity`: the chain rule's step."""
    out = np.zeros_like(g)
    span = (times[2:] - times[:-2])[:, None]
    out[2:] += g[1:-1] / span
    out[:-2] -= g[1:-1] / span
    first, last = times[1] - times[0], times[-1] - times[-2]
    out[1] += g[0] / first
    out[0] -= g[0] / first
    out[-1] += g[-1] / last
    out[-2] -= g[-1] / last
    return out


def joint_limit_term(robot: Robot, q: np.ndarray) -> np.ndarray:
    """Per-frame Σ_j ((Ω_max,j − Δ_Ω,nj) / Ω_max,j)² for q (N, n) [rad].

    Ω_max − Δ_Ω = |q − mid| for q inside the limits, so the term is
    Σ_j ((q_j − mid_j) / half_range_j)². Joints without finite limits add 0.
    """
    ratio, _ = _joint_limit_ratio(robot, q)
    return np.sum(ratio**2, axis=1)


def _joint_limit_ratio(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Ω_max − Δ_Ω)/Ω_max per frame and joint (0 for unlimited joints), and its
    derivative with respect to q: sign(q − mid)/Ω_max inside the limits."""
    q = np.atleast_2d(q)
    lo, hi = robot.lower_limits, robot.upper_limits
    finite = np.isfinite(lo) & np.isfinite(hi)
    omega_max = np.where(finite, 0.5 * (hi - lo), 1.0)
    delta = np.where(finite, np.minimum(q - lo, hi - q), omega_max)
    ratio = (omega_max - delta) / omega_max
    mid = np.where(finite, 0.5 * (hi + lo), 0.0)
    slope = np.where(finite, np.sign(q - mid) / omega_max, 0.0)
    return ratio, slope


def check_workspace_model(workspace_model: object) -> None:
    """Raise unless ``workspace_model`` is a fitted density of where humans work.

    Any object with ``density``, ``log_density`` and ``log_density_gradient``
    (:class:`~drake_collab.workspace.density.WorkspaceDensity`) will do; an estimator
    with a ``weights_`` attribute still None is not fitted.
    """
    if workspace_model is None:
        raise InvalidInputError("workspace_model is required (a fitted HumanWorkspaceModel)")
    if not isinstance(workspace_model, WorkspaceDensity):
        missing = [
            name
            for name in ("density", "log_density", "log_density_gradient")
            if not callable(getattr(workspace_model, name, None))
        ]
        raise InvalidInputError(
            f"workspace_model must have the methods {', '.join(missing)} of (M, 3) positions "
            f"[m], got a {type(workspace_model).__name__}"
        )
    # A scikit-learn style estimator has its fitted attributes only after fit().
    if (
        callable(getattr(workspace_model, "fit", None))
        and getattr(workspace_model, "weights_", None) is None
    ):
        raise NotFittedError(
            "the workspace model is not fitted: call workspace_model.fit(points) first"
        )


class PlacementCost:
    """φ(θ) for one robot, demonstration and human workspace model.

    Args:
        robot: the robot (its base frame defines the cell's world).
        demo: the human–human demonstration; its ``robot`` part is what the arm does.
        workspace_model: a fitted :class:`~drake_collab.HumanWorkspaceModel`.
        weights: the α's (default ``CostWeights()``).
        ik_config: soft-IK settings (default :func:`placement_ik_config`): the
            objective's weights and the success tolerances of both back ends,
            and the Drake back end's solver settings.
        batch_config: the batched solver's settings (iterations, step
            tolerance [rad], damping, path repair; default ``BatchIkConfig()``).
        tool_offset: X_EH, the demonstrated wrist frame H in the robot's
            end-effector frame E (default: H = E).
        x_center: p_W [m] of the workspace centre (default: ``robot.workspace_center``).
        z_offset: fixed height [m] added to the demonstration (demo table vs cell
            table); never optimised.
    """

    def __init__(
        self,
        robot: Robot,
        demo: CollaborativeDemo,
        workspace_model: WorkspaceDensity,
        *,
        weights: CostWeights | None = None,
        ik_config: IkConfig | None = None,
        batch_config: BatchIkConfig | None = None,
        tool_offset: RigidTransform | None = None,
        x_center: npt.ArrayLike | None = None,
        z_offset: float = 0.0,
        cell: Cell | None = None,
        clearance: ClearanceConfig | None = None,
    ) -> None:
        if not isinstance(demo, CollaborativeDemo):
            raise InvalidInputError(f"demo must be a CollaborativeDemo, got {type(demo).__name__}")
        check_workspace_model(workspace_model)
        self.robot = robot = check_robot(robot)
        self.demo = demo
        self.workspace_model = workspace_model
        self.weights = (weights or CostWeights()).validate()
        self.ik_config = (ik_config or placement_ik_config()).validate()
        if self.ik_config.mode != "soft":
            raise ConfigError("the placement cost needs soft IK: ik_config.mode must be 'soft'")
        if batch_config is not None and not isinstance(batch_config, BatchIkConfig):
            raise ConfigError(
                f"batch_config must be a BatchIkConfig, got {type(batch_config).__name__}"
            )
        self.batch_config = (batch_config or BatchIkConfig()).validate()
        self.tool_offset = None if tool_offset is None else rigid_transform(tool_offset)
        center = robot.workspace_center if x_center is None else np.asarray(x_center, float)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise InvalidInputError(f"x_center must be 3 finite numbers [m], got {shown(x_center)}")
        self.x_center = center
        if not math.isfinite(z_offset):
            raise InvalidInputError(f"z_offset must be finite [m], got {shown(z_offset)}")
        self.z_offset = float(z_offset)
        self.uses_orientation = demo.robot.has_orientation and not self.ik_config.position_only
        self._chain: KinematicChain | None = None
        self.cell = cell
        self.clearance_config = (clearance or ClearanceConfig()).validate()
        self._clearance: ClearanceApproximation | None = None
        self._last_penalty: (
            tuple[np.ndarray, CollaborativeDemo, Penalty, PartnerGeometry | None] | None
        ) = None
        # The partner is the human part's wrist and, when the demo carries them,
        # the human partner's own body segments (never the replaced person's).
        role = (demo.metadata or {}).get("human_role")
        self.partner_bodies = (
            partner_bodies(demo.bodies, str(role)) if role and demo.bodies else None
        )
        # Rigid placements keep which frames are in the handover zone.
        self.in_zone, _ = handover_frames(
            demo.human.positions, demo.robot.positions, self.clearance_config.handover_zone
        )
        self.evaluations = 0
        self.frame_solves = 0

    @property
    def clearance_approximation(self) -> ClearanceApproximation | None:
        """The links as capsules against the cell and partner (None: clearance not weighed)."""
        if (
            self.weights.clearance == 0
            or (self.cell is None and not self.clearance_config.human)
            or self.robot.scene_graph is None  # no collision geometry to keep clear
        ):
            return None
        if self._clearance is None:
            obstacles = Obstacles.from_cell(self.cell) if self.cell is not None else None
            self._clearance = ClearanceApproximation(
                self.robot,
                chain=self.chain,
                obstacles=obstacles or Obstacles.from_shapes([]),
                exempt_frames=exempt_link_frames(self.robot, self.clearance_config.exempt_links),
            )
        return self._clearance

    def partner(self, placed: CollaborativeDemo) -> PartnerGeometry | None:
        """The placed partner as spheres and capsules (None: the partner is not weighed)."""
        if not self.clearance_config.human:
            return None
        bodies = None
        if self.partner_bodies is not None:
            bodies = {name: placed.bodies[name] for name in self.partner_bodies}
        return partner_geometry(
            placed.human, bodies=bodies, hand_radius=self.clearance_config.hand_radius
        )

    def _penalty(
        self, placed: CollaborativeDemo, q: np.ndarray
    ) -> tuple[Penalty, PartnerGeometry | None]:
        """The clearance penalty at the IK answers q (reused for the gradient of the same q)."""
        cached = self._last_penalty
        if cached is not None and cached[0] is q and cached[1] is placed:
            return cached[2], cached[3]
        approximation = self.clearance_approximation
        assert approximation is not None
        config = self.clearance_config
        partner = self.partner(placed)
        penalty = approximation.penalty(
            q,
            margin=config.cell_margin,
            partner=partner,
            human_margin=config.human_margin,
            in_zone=self.in_zone if partner is not None else None,
        )
        self._last_penalty = (q, placed, penalty, partner)
        return penalty, partner

    def clearance_value(self, placed: CollaborativeDemo, q: np.ndarray) -> float:
        """α_clear·Σ max(0, margin − d)² over frames and link–obstacle/partner pairs."""
        if self.clearance_approximation is None:
            return 0.0
        return self.weights.clearance * float(self._penalty(placed, q)[0].value)

    @classmethod
    def for_scenario(
        cls,
        scenario: "Scenario",
        *,
        demo: CollaborativeDemo,
        workspace_model: WorkspaceDensity,
        robot: Robot | None = None,
        collision_blind: bool = False,
    ) -> "PlacementCost":
        """The cost of ``demo`` under a :class:`~drake_collab.Scenario`'s settings.

        ``robot`` default: the scenario's robot, loaded. ``collision_blind``:
        no clearance term (the paper's cost).
        """
        scenario.validate()
        if robot is None:
            if scenario.robot is None:
                raise ConfigError("the scenario names no robot: pass robot=")
            robot = load_robot(scenario.robot)
        return cls(
            robot,
            demo,
            workspace_model,
            weights=scenario.weights,
            ik_config=scenario.ik,
            batch_config=scenario.batch,
            tool_offset=scenario.tool_offset_transform(),
            x_center=scenario.x_center,
            z_offset=scenario.z_offset,
            cell=None if collision_blind else scenario.cell,
            clearance=replace(scenario.clearance, human=False)
            if collision_blind
            else scenario.clearance,
        )

    @classmethod
    def for_result(
        cls,
        result: "OptimisedPlacement",
        *,
        workspace_model: WorkspaceDensity,
        robot: Robot | None = None,
    ) -> "PlacementCost":
        """The cost a :class:`~drake_collab.PlacementResult` was optimised with.

        The demonstration is the result's placed one moved back by θ*; every
        setting comes from ``result.scenario``. ``workspace_model`` must be the
        one used (it is not stored in the result); ``robot`` default: the
        scenario's robot, loaded (required for a robot built in code).
        """
        scenario = result.scenario
        if scenario is None:
            raise InvalidInputError(
                "this result carries no scenario (written before drake_collab 0.2?): "
                "rebuild the cost with PlacementCost(...)"
            )
        theta = result.theta
        c, s = np.cos(theta.yaw), np.sin(theta.yaw)
        back = Placement(-(c * theta.x + s * theta.y), s * theta.x - c * theta.y, -theta.yaw)
        demo = result.placed_demo.transformed(back, z_offset=-scenario.z_offset)
        return cls.for_scenario(scenario, demo=demo, workspace_model=workspace_model, robot=robot)

    @property
    def num_frames(self) -> int:
        return self.demo.num_frames

    def placed(self, theta: Placement | npt.ArrayLike) -> CollaborativeDemo:
        """The demonstration moved by θ (Placement or (x [m], y [m], yaw [rad]))."""
        return self.demo.transformed(Placement.coerce(theta), z_offset=self.z_offset)

    @property
    def chain(self) -> KinematicChain:
        """The robot's kinematic chain for the batched solver (built on first use)."""
        if self._chain is None:
            chain = KinematicChain.from_robot(self.robot, tool_offset=self.tool_offset)
            # The joint margin is a box inside the limits for the IK answers: the
            # batched solver's bounds, its active set and its sensitivities all
            # see the margin as the limit.
            chain.lower_limits, chain.upper_limits = margin_limits(
                self.robot.lower_limits, self.robot.upper_limits, self.ik_config.joint_margin
            )
            self._chain = chain
        return self._chain

    def solve_ik(
        self,
        placed: CollaborativeDemo,
        *,
        q_init: np.ndarray | None = None,
        backend: str = "drake",
    ) -> TrajectoryIkResult:
        """Soft IK of the placed robot part.

        Args:
            placed: the placed demonstration.
            q_init: (n,) [rad]: the first frame starts there and every next one
                from its predecessor's answer (default: the rest posture); or
                (N, n): each frame from its own seed.
            backend: ``"drake"`` (``InverseKinematics`` per frame) or ``"batch"``
                (the vectorised solver of the same objective, in blocks of frames).
        """
        part = placed.robot
        quats = part.quaternions if self.uses_orientation else None
        self.frame_solves += part.num_frames
        if backend == "batch":
            return self._solve_batch(part.positions, quats, q_init)
        if backend != "drake":
            raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
        return solve_trajectory_ik(
            self.robot,
            part.positions,
            quats,
            q_start=q_init,
            config=self.ik_config,
            tool_offset=self.tool_offset,
            warm_start=q_init is None or np.ndim(q_init) == 1,
        )

    def _solve_batch(
        self,
        positions: np.ndarray,
        quats: np.ndarray | None,
        q_init: np.ndarray | None,
        sensitivities: bool = False,
    ) -> TrajectoryIkResult:
        answer = self._batch_answer(positions, quats, q_init, sensitivities)
        return self._as_trajectory_result(answer)

    def _batch_answer(
        self,
        positions: np.ndarray,
        quats: np.ndarray | None,
        q_init: npt.ArrayLike | None,
        sensitivities: bool,
    ) -> BatchIkResult:
        if q_init is not None and np.ndim(q_init) == 2:
            # One seed per frame, every frame on its own.
            return solve_trajectory_batch(
                self.chain, positions, quats, q0=q_init, config=self.ik_config,
                neighbour_sweeps=0, sensitivities=sensitivities,
                **self.batch_config.solver_options(),
            )  # fmt: skip
        # Along the path (the first frame from q_init or the rest posture, then
        # every frame from its answer): the branch a robot following the path
        # stays on.
        return solve_path_batch(
            self.chain, positions, quats, q_start=q_init, config=self.ik_config,
            sensitivities=sensitivities, **self.batch_config.path_options(),
        )  # fmt: skip

    @staticmethod
    def _as_trajectory_result(answer: BatchIkResult) -> TrajectoryIkResult:
        reached_q = matrix_to_quaternion(answer.reached_rotations)
        return TrajectoryIkResult(
            q=answer.q,
            success=answer.success,
            position_error=answer.position_error,
            orientation_error=answer.orientation_error,
            reached_positions=answer.reached_positions,
            reached_quaternions=reached_q,
            fallback=np.zeros(len(answer.q), dtype=bool),
            solver="batch-LM",
        )

    def human_value(self, x_star: np.ndarray) -> float:
        """−α_hum·density (or −α_hum·log density) at the human start x* [m]."""
        point = np.asarray(x_star, dtype=float)[None, :]
        if self.weights.human_term == "density":
            return -self.weights.human * float(self.workspace_model.density(point)[0])
        # A Gaussian mixture's log density (log-sum-exp) is finite everywhere and
        # falls quadratically far from the modes, so its gradient never vanishes.
        return -self.weights.human * float(self.workspace_model.log_density(point)[0])

    def breakdown(self, placed: CollaborativeDemo, ik: TrajectoryIkResult) -> CostBreakdown:
        """The cost terms of a placed demonstration and the IK answer for it."""
        w = self.weights
        targets = placed.robot.positions
        accuracy = w.accuracy * float(np.sum((targets - ik.reached_positions) ** 2))
        orientation = 0.0
        if self.uses_orientation:
            assert placed.robot.quaternions is not None  # uses_orientation says so
            angles = quaternion_angle(placed.robot.quaternions, ik.reached_quaternions)
            orientation = w.orientation * float(np.sum(angles**2))
        human = self.human_value(placed.human.positions[0])
        comfort = self.comfort_value(placed.human.positions[0])[0]
        joints = w.joints * float(np.sum(joint_limit_term(self.robot, ik.q)))
        workspace = w.workspace * float(np.sum((targets - self.x_center) ** 2))
        tempo = self.tempo_value(ik.q)[0]
        clearance = self.clearance_value(placed, ik.q)
        total = accuracy + orientation + human + joints + workspace + comfort + tempo + clearance
        return CostBreakdown(
            total, accuracy, orientation, human, joints, workspace, ik, comfort, tempo, clearance
        )

    def tempo_value(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """α_tempo·Σ max(0, |q̇|/q̇max − 1)² of the joint path q (N, n) [rad] and d/dq (N, n)."""
        w = self.weights
        if w.tempo == 0 or len(q) < 2:
            return 0.0, np.zeros_like(q)
        speed = _path_velocity(q, self.demo.times)
        ratio = np.abs(speed) / self.robot.velocity_limits
        excess = np.maximum(ratio - 1.0, 0.0)
        d_speed = 2.0 * w.tempo * excess * np.sign(speed) / self.robot.velocity_limits
        return w.tempo * float(np.sum(excess**2)), _path_velocity_transpose(
            d_speed, self.demo.times
        )

    def comfort_value(self, x_star: np.ndarray) -> tuple[float, np.ndarray]:
        """α_comfort·max(0, d − r)² at the human start x* [m] and its gradient (3,) [1/m].

        d is the Mahalanobis distance [σ] of x* to the nearest component of the
        workspace model (models without ``mahalanobis_with_gradient`` add 0).
        """
        w = self.weights
        if w.comfort == 0 or not hasattr(self.workspace_model, "mahalanobis_with_gradient"):
            return 0.0, np.zeros(3)
        d, grad_d = self.workspace_model.mahalanobis_with_gradient(
            np.asarray(x_star, dtype=float)[None, :]
        )
        excess = max(float(d[0]) - w.comfort_radius, 0.0)
        return w.comfort * excess**2, 2.0 * w.comfort * excess * np.asarray(grad_d[0])

    def human_comfort(self, placed: CollaborativeDemo) -> float:
        """Mahalanobis distance [σ] of the placed human start to the nearest component.

        ≤ 2: inside the 2σ ellipse of a mixture component, where humans work;
        NaN for a workspace model that has no ``mahalanobis``.
        """
        if not hasattr(self.workspace_model, "mahalanobis"):
            return float("nan")
        x_star = np.asarray(placed.human.positions[0], dtype=float)[None, :]
        return float(self.workspace_model.mahalanobis(x_star)[0])

    def evaluate(
        self,
        theta: Placement | npt.ArrayLike,
        *,
        q_init: np.ndarray | None = None,
        backend: str = "drake",
    ) -> CostBreakdown:
        """φ(θ) and its terms.

        Args:
            theta: Placement or (x [m], y [m], yaw [rad]).
            q_init: IK warm start, (n,) or (N, n) [rad] (default: rest posture).
            backend: the IK solver, ``"drake"`` or ``"batch"`` (see :meth:`solve_ik`).
        """
        theta = Placement.coerce(theta)
        placed = self.placed(theta)
        ik = self.solve_ik(placed, q_init=q_init, backend=backend)
        self.evaluations += 1
        return self.breakdown(placed, ik)

    def evaluate_with_gradient(
        self, theta: Placement | npt.ArrayLike, *, q_init: np.ndarray | None = None
    ) -> tuple[CostBreakdown, np.ndarray]:
        """φ(θ) by the batched solver and its exact gradient dφ/dθ (3,) [1/m, 1/m, 1/rad].

        The IK answers q*(θ) are differentiated implicitly (the soft-IK optimum
        moves with its targets: dq*/dθ = −H⁻¹ ∂∇_q f/∂θ, see
        :func:`~drake_collab.batch.ik_sensitivities`) and every term by the
        chain rule; no extra IK solve is needed. Exact wherever φ is smooth: not
        where a frame switches to another local optimum of its IK.
        """
        theta = Placement.coerce(theta)
        placed = self.placed(theta)
        part = placed.robot
        quats = part.quaternions if self.uses_orientation else None
        self.frame_solves += part.num_frames
        self.evaluations += 1
        answer = self._batch_answer(part.positions, quats, q_init, True)
        ik = self._as_trajectory_result(answer)
        breakdown = self.breakdown(placed, ik)
        return breakdown, self._gradient(theta, placed, ik, answer)

    def _gradient(
        self,
        theta: Placement,
        placed: CollaborativeDemo,
        ik: TrajectoryIkResult,
        answer: BatchIkResult,
    ) -> np.ndarray:
        w = self.weights
        origin = np.array([theta.x, theta.y, 0.0])
        targets = placed.robot.positions
        # d p*/dθ (N, 3, 3): translation columns, and ẑ × (p* − origin) for yaw.
        dp = np.zeros((len(targets), 3, 3))
        dp[:, 0, 0] = dp[:, 1, 1] = 1.0
        dp[:, 0, 2] = -(targets[:, 1] - origin[1])
        dp[:, 1, 2] = targets[:, 0] - origin[0]
        # The target orientations turn about world z with yaw: δω* = ẑ δyaw.
        assert answer.dq_dp is not None and answer.jacobian is not None  # sensitivities=True
        dq = np.einsum("nik,nkj->nij", answer.dq_dp, dp)
        if self.uses_orientation:
            assert answer.dq_domega is not None
            dq[:, :, 2] += answer.dq_domega[:, :, 2]
        J_w, J_v = answer.jacobian[:, :3, :], answer.jacobian[:, 3:, :]
        d_reached = np.einsum("nik,nkj->nij", J_v, dq)
        error = targets - ik.reached_positions
        grad = 2.0 * w.accuracy * np.einsum("ni,nij->j", error, dp - d_reached)
        if self.uses_orientation:
            # d(angle²) = 2 rᵀ (δω_reached − δω*), r = log(R_reached R*ᵀ) in world.
            R_target = Rotation.from_quat(placed.robot.quaternions, scalar_first=True)
            R_reached = Rotation.from_matrix(answer.reached_rotations)
            r = (R_reached * R_target.inv()).as_rotvec()
            d_omega = np.einsum("nik,nkj->nij", J_w, dq)
            d_omega[:, 2, 2] -= 1.0
            grad += 2.0 * w.orientation * np.einsum("ni,nij->j", r, d_omega)
        ratio, d_ratio = _joint_limit_ratio(self.robot, ik.q)
        grad += w.joints * np.einsum("ni,nij->j", 2.0 * ratio * d_ratio, dq)
        grad += 2.0 * w.workspace * np.einsum("ni,nij->j", targets - self.x_center, dp)
        x_star = placed.human.positions[0]
        dx_star = np.array(
            [
                [1.0, 0.0, -(x_star[1] - origin[1])],
                [0.0, 1.0, x_star[0] - origin[0]],
                [0.0, 0.0, 0.0],
            ]
        )
        grad_log = self.workspace_model.log_density_gradient(x_star[None])[0]
        if self.weights.human_term == "density":
            grad_log = grad_log * float(self.workspace_model.density(x_star[None])[0])
        grad -= w.human * grad_log @ dx_star
        grad += self.comfort_value(x_star)[1] @ dx_star
        if w.tempo:
            d_tempo = self.tempo_value(ik.q)[1]
            grad += np.einsum("ni,nij->j", d_tempo, dq)
        if self.clearance_approximation is not None:
            grad += self._clearance_gradient(theta, placed, ik.q, dq, origin)
        return grad

    def _clearance_gradient(
        self,
        theta: Placement,
        placed: CollaborativeDemo,
        q: np.ndarray,
        dq: np.ndarray,
        origin: np.ndarray,
    ) -> np.ndarray:
        """dφ_clear/dθ: through the IK answers (d/dq · dq/dθ) and the placed partner."""
        penalty, partner = self._penalty(placed, q)
        alpha = self.weights.clearance
        grad = alpha * np.einsum("ni,nij->j", penalty.d_dq, dq)
        if partner is not None:
            # A partner point p lands at Rz(yaw)·p_D + (x, y): dp/dθ = [I₂ | ẑ × (p − origin)].
            for d_points, points in (
                (penalty.d_dsphere_centers, partner.sphere_centers),
                (penalty.d_dcapsule_ends, partner.capsule_ends),
            ):
                if d_points.size == 0:
                    continue
                d, p = d_points.reshape(-1, 3), points.reshape(-1, 3)
                grad[0] += alpha * d[:, 0].sum()
                grad[1] += alpha * d[:, 1].sum()
                grad[2] += alpha * float(
                    np.sum(-d[:, 0] * (p[:, 1] - origin[1]) + d[:, 1] * (p[:, 0] - origin[0]))
                )
        return grad

    def __call__(self, theta: Placement | npt.ArrayLike) -> float:
        return self.evaluate(theta).total
