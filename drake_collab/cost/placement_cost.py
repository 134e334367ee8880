"""The placement cost φ(θ): a sum of terms, the paper's five (Eq. 3–6) first.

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

then the comfort wall, the tempo and the clearance terms, then the user's own
(:class:`~drake_collab.cost.terms.CostTerm`); each term is in :mod:`drake_collab.cost.builtin`.
"""

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Protocol

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform

from drake_collab.batch import (
    BatchIkResult,
    KinematicChain,
    solve_path_batch,
    solve_smooth_path,
    solve_trajectory_batch,
)
from drake_collab.batch.clearance import ClearanceApproximation, Obstacles, Penalty
from drake_collab.cost.breakdown import BUILTIN_TERMS, CostBreakdown
from drake_collab.cost.builtin import (
    AccuracyTerm,
    ClearanceTerm,
    ComfortTerm,
    HumanTerm,
    JointLimitTerm,
    OrientationTerm,
    TempoTerm,
    WorkspaceTerm,
)
from drake_collab.cost.terms import CostContext, CostTerm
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
from drake_collab.geometry.rotations import matrix_to_quaternion
from drake_collab.geometry.transforms import rigid_transform
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.schema.batch_ik import BatchIkConfig
from drake_collab.schema.cell import Cell
from drake_collab.schema.choices import BACKENDS, Backend
from drake_collab.schema.clearance import ClearanceConfig
from drake_collab.schema.solvers import IkConfig, placement_ik_config
from drake_collab.schema.weights import CostWeights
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


# The order in which the built-in terms' gradients have always been summed.
_GRADIENT_ORDER = (
    "accuracy", "orientation", "joints", "workspace", "human", "comfort", "tempo", "clearance",
)  # fmt: skip


def check_terms(terms: Sequence[CostTerm]) -> tuple[CostTerm, ...]:
    """The user's cost terms, checked: each a :class:`CostTerm` with a name of its own."""
    if isinstance(terms, CostTerm) or isinstance(terms, str | bytes):
        raise InvalidInputError("terms must be a sequence of CostTerm objects, e.g. terms=[term]")
    checked = tuple(terms)
    seen = set(BUILTIN_TERMS) | {"total"}
    for k, term in enumerate(checked):
        if not isinstance(term, CostTerm):
            raise InvalidInputError(
                f"terms[{k}] must have a 'name' and an evaluate(context) -> (value, dφ/dθ) "
                f"method (drake_collab.CostTerm), got a {type(term).__name__}"
            )
        name = term.name
        if not isinstance(name, str) or not name.isidentifier():
            raise InvalidInputError(
                f"terms[{k}].name must be an identifier (it names a column), got {name!r}"
            )
        if name in seen:
            raise InvalidInputError(
                f"terms[{k}].name {name!r} is taken (built-in terms: {', '.join(BUILTIN_TERMS)})"
            )
        seen.add(name)
    return checked


__all__ = [
    "TOOL_PATH_HAS_NO_PARTNER",
    "PlacementCost",
    "check_terms",
    "check_workspace_model",
]


TOOL_PATH_HAS_NO_PARTNER = (
    "a tool path has no partner, so no human workspace model: pass workspace_model=None "
    "(or leave it out: optimize_placement(path, robot=..., scenario=...))"
)


def check_workspace_model(workspace_model: object, *, partner: bool = True) -> None:
    """Raise unless ``workspace_model`` is a fitted density of where humans work.

    Any object with ``density``, ``log_density`` and ``log_density_gradient``
    (:class:`~drake_collab.workspace.density.WorkspaceDensity`) will do; an estimator
    with a ``weights_`` attribute still None is not fitted. ``partner=False`` (a
    robot-only tool path): the model must be None.
    """
    if not partner:
        if workspace_model is not None:
            raise InvalidInputError(TOOL_PATH_HAS_NO_PARTNER)
        return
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


# The path IK's step bound, as a fraction of the required largest joint step: the
# hinge gives a little way to the targets, so it aims inside the requirement.
_STEP_AIM = 0.95


class PlacementCost:
    """φ(θ) for one robot, demonstration and human workspace model.

    Args:
        robot: the robot (its base frame defines the cell's world).
        demo: the human–human demonstration; its ``robot`` part is what the arm does.
            A tool path (``CollaborativeDemo.tool_path``, no partner): no human or
            comfort term, no partner clearance, no human comfort measured.
        workspace_model: a fitted :class:`~drake_collab.HumanWorkspaceModel`; None
            (and only None) for a tool path.
        weights: the α's (default ``CostWeights()``).
        ik_config: soft-IK settings (default :func:`placement_ik_config`): the
            objective's weights and the success tolerances of both back ends,
            and the Drake back end's solver settings.
        batch_config: the batched solver's settings (iterations, step
            tolerance [rad], damping, path repair; default ``BatchIkConfig()``).
        tool_offset: X_EH, the demonstrated wrist frame H in the robot's
            end-effector frame E (default: H = E).
        x_center: p_W [m] of the workspace centre (default: ``robot.x_center``).
        z_offset: fixed height [m] added to the demonstration (demo table vs cell
            table); never optimised.
        cell: the cell whose geometry the arm keeps clear of (None: no cell).
        clearance: the clearance margins (default ``ClearanceConfig()``).
        terms: the user's own :class:`~drake_collab.cost.terms.CostTerm` s, added to
            the built-in ones (each with a name of its own); they appear by name in
            every breakdown and result.
    """

    def __init__(
        self,
        robot: Robot,
        demo: CollaborativeDemo,
        workspace_model: WorkspaceDensity | None,
        *,
        weights: CostWeights | None = None,
        ik_config: IkConfig | None = None,
        batch_config: BatchIkConfig | None = None,
        tool_offset: RigidTransform | None = None,
        x_center: npt.ArrayLike | None = None,
        z_offset: float = 0.0,
        cell: Cell | None = None,
        clearance: ClearanceConfig | None = None,
        terms: Sequence[CostTerm] = (),
    ) -> None:
        if not isinstance(demo, CollaborativeDemo):
            raise InvalidInputError(f"demo must be a CollaborativeDemo, got {type(demo).__name__}")
        check_workspace_model(workspace_model, partner=demo.has_partner)
        self.has_partner = demo.has_partner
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
        center = robot.x_center if x_center is None else np.asarray(x_center, float)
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
        if not self.has_partner and self.clearance_config.human:
            # No partner to keep clear of.
            self.clearance_config = replace(self.clearance_config, human=False)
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
        # Rigid placements keep which frames are in the handover zone (none: no partner).
        if self.has_partner:
            self.in_zone, _ = handover_frames(
                demo.human.positions, demo.robot.positions, self.clearance_config.handover_zone
            )
        else:
            self.in_zone = np.zeros(demo.num_frames, dtype=bool)
        self.evaluations = 0
        self.frame_solves = 0
        self._human = HumanTerm(self.weights, workspace_model)
        self._comfort = ComfortTerm(self.weights, workspace_model)
        self._tempo = TempoTerm(self.weights, robot)
        self.user_terms: tuple[CostTerm, ...] = check_terms(terms)
        # The terms of φ in the order they are summed (BUILTIN_TERMS, then the user's).
        self.terms: tuple[CostTerm, ...] = (
            AccuracyTerm(self.weights),
            OrientationTerm(self.weights, enabled=self.uses_orientation),
            self._human,
            JointLimitTerm(self.weights, robot),
            WorkspaceTerm(self.weights, self.x_center),
            self._comfort,
            self._tempo,
            ClearanceTerm(self.weights, self._penalty_if_weighed),
            *self.user_terms,
        )

    @property
    def clearance_approximation(self) -> ClearanceApproximation | None:
        """The links as capsules against the cell and partner (None: clearance not weighed)."""
        if self.weights.clearance == 0 or (self.cell is None and not self.clearance_config.human):
            return None
        return self.clearance_model

    @property
    def clearance_model(self) -> ClearanceApproximation | None:
        """The links as capsules against the cell, whether weighed or not (the requirements
        measure it); None: the robot has no collision geometry."""
        if self.robot.scene_graph is None:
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

    def measured_clearances(
        self, placed: CollaborativeDemo, q: np.ndarray
    ) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """Per frame (N,) [m], the capsules' smallest clearance from the cell, between the
        arm's own links and from the partner at the IK answers q (None: no cell / not
        counted / no collision geometry)."""
        model = self.clearance_model
        if model is None:
            return None, None, None
        cell = model.cell_clearance(q).distance if self.cell is not None else None
        own = model.self_clearance(q).distance if self.clearance_config.self_collision else None
        partner = self.partner(placed)
        human = None
        if partner is not None:
            human = model.human_clearance(q, partner, in_zone=self.in_zone).distance
        return cell, own, human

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

    def _penalty_if_weighed(
        self, placed: CollaborativeDemo, q: np.ndarray
    ) -> tuple[Penalty, PartnerGeometry | None] | None:
        """The clearance penalty for the clearance term (None: clearance is not weighed)."""
        return self._penalty(placed, q) if self.clearance_approximation is not None else None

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
            self_margin=config.self_margin if config.self_collision else None,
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
        workspace_model: WorkspaceDensity | None,
        robot: Robot | None = None,
        collision_blind: bool = False,
        terms: Sequence[CostTerm] = (),
    ) -> "PlacementCost":
        """The cost of ``demo`` under a :class:`~drake_collab.Scenario`'s settings.

        ``robot`` default: the scenario's robot, loaded. ``collision_blind``:
        no clearance term (the paper's cost). ``terms``: the user's own terms.
        A required ``requirements.max_joint_step`` with no ``batch.step_bound``
        gives the path IK a step bound of 0.95 of it.
        """
        scenario.validate()
        if robot is None:
            if scenario.robot is None:
                raise ConfigError("the scenario names no robot: pass robot=")
            robot = load_robot(scenario.robot)
        batch = scenario.batch
        step = scenario.requirements.max_joint_step
        if step is not None and batch.step_bound is None:
            batch = replace(batch, step_bound=_STEP_AIM * step)
        return cls(
            robot,
            demo,
            workspace_model,
            weights=scenario.weights,
            ik_config=scenario.ik,
            batch_config=batch,
            tool_offset=scenario.tool_offset_transform(),
            x_center=scenario.x_center,
            z_offset=scenario.z_offset,
            cell=None if collision_blind else scenario.cell,
            clearance=replace(scenario.clearance, human=False)
            if collision_blind
            else scenario.clearance,
            terms=terms,
        )

    @classmethod
    def for_result(
        cls,
        result: "OptimisedPlacement",
        *,
        workspace_model: WorkspaceDensity | None,
        robot: Robot | None = None,
    ) -> "PlacementCost":
        """The cost a :class:`~drake_collab.PlacementResult` was optimised with.

        The demonstration is the result's placed one moved back by θ*; every
        setting comes from ``result.scenario``. ``workspace_model`` must be the
        one used (it is not stored in the result; None for a tool path); ``robot`` default: the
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

    def variant(
        self,
        *,
        demo: CollaborativeDemo | None = None,
        weights: CostWeights | None = None,
        ik_config: IkConfig | None = None,
        terms: Sequence[CostTerm] | None = None,
    ) -> "PlacementCost":
        """The same cost with some of its parts replaced (default: this cost's own; ``terms``
        the user's terms, default this cost's)."""
        return PlacementCost(
            self.robot,
            self.demo if demo is None else demo,
            self.workspace_model,
            weights=self.weights if weights is None else weights,
            ik_config=self.ik_config if ik_config is None else ik_config,
            batch_config=self.batch_config,
            tool_offset=self.tool_offset,
            x_center=self.x_center,
            z_offset=self.z_offset,
            cell=self.cell,
            clearance=self.clearance_config,
            terms=self.user_terms if terms is None else terms,
        )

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
        backend: Backend = "drake",
        q_rest: np.ndarray | None = None,
    ) -> TrajectoryIkResult:
        """Soft IK of the placed robot part.

        Args:
            placed: the placed demonstration.
            q_init: (n,) [rad]: the first frame starts there and every next one
                from its predecessor's answer (default: the rest posture); or
                (N, n): each frame from its own seed.
            backend: ``"drake"`` (``InverseKinematics`` per frame) or ``"batch"``
                (the vectorised solver of the same objective, in blocks of frames).
            q_rest: (N, n) each frame's rest posture [rad] for Drake's IK (default:
                the robot's); the batched solver always uses the robot's.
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
            q_rest=q_rest,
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
        batch = self.batch_config
        smooth = batch.smooth
        if q_init is not None and np.ndim(q_init) == 2:
            # One seed per frame, every frame on its own.
            answer = solve_trajectory_batch(
                self.chain, positions, quats, q0=q_init, config=self.ik_config,
                neighbour_sweeps=0, sensitivities=sensitivities and not smooth,
                **self.batch_config.solver_options(),
            )  # fmt: skip
        else:
            # Along the path (the first frame from q_init or the rest posture, then
            # every frame from its answer): the branch a robot following the path
            # stays on.
            options = batch.path_options()
            if batch.step_bound is not None:
                # A jump beyond the step bound is one for the branch repair to undo.
                options["max_jump"] = min(options["max_jump"], batch.step_bound)
            answer = solve_path_batch(
                self.chain, positions, quats, q_start=q_init, config=self.ik_config,
                sensitivities=sensitivities and not smooth, **options,
            )  # fmt: skip
        if not smooth:
            return answer
        # Then the frames together, on that branch, their self-motion along the path.
        options = self.batch_config.solver_options()
        return solve_smooth_path(
            self.chain, positions, quats, q0=answer.q, smoothness=batch.smoothness,
            step_bound=batch.step_bound, step_weight=batch.step_weight,
            config=self.ik_config, max_iterations=options["max_iterations"],
            tolerance=options["tolerance"], damping=options["damping"],
            max_step=options["max_step"], sensitivities=sensitivities,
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
        return self._human.value_at(x_star)

    def context(
        self, theta: Placement, placed: CollaborativeDemo, ik: TrajectoryIkResult
    ) -> CostContext:
        """What the terms see at θ, without the sensitivities (no gradient)."""
        return CostContext(theta=theta, placed=placed, ik=ik, dq_dtheta=None, times=self.demo.times)

    def breakdown(
        self, placed: CollaborativeDemo, ik: TrajectoryIkResult, *, theta: Placement
    ) -> CostBreakdown:
        """The cost terms of the demonstration placed by ``theta`` and the IK answer for it."""
        return self._evaluate_terms(self.context(theta, placed, ik))[0]

    def _evaluate_terms(self, context: CostContext) -> tuple[CostBreakdown, np.ndarray]:
        """Every term at ``context``: the breakdown, and dφ/dθ where the context has dq/dθ."""
        values: dict[str, float] = {}
        grads: dict[str, np.ndarray] = {}
        for term in self.terms:
            value, grad = term.evaluate(context)
            values[term.name] = value
            grads[term.name] = grad
        breakdown = CostBreakdown(values, ik=context.ik)
        if not context.with_gradient:
            return breakdown, np.zeros(3)
        gradient = np.zeros(3)
        # The built-in terms' gradients are summed in the order they always were (so
        # answers stay the same to the bit), then the user's terms in theirs.
        for name in (*_GRADIENT_ORDER, *(t.name for t in self.user_terms)):
            gradient += np.asarray(grads[name], dtype=float)
        return breakdown, gradient

    def tempo_value(self, q: np.ndarray) -> tuple[float, np.ndarray]:
        """α_tempo·Σ max(0, |q̇|/q̇max − 1)² of the joint path q (N, n) [rad] and d/dq (N, n)."""
        return self._tempo.value_of_path(q, self.demo.times)

    def comfort_value(self, x_star: np.ndarray) -> tuple[float, np.ndarray]:
        """α_comfort·max(0, d − r)² at the human start x* [m] and its gradient (3,) [1/m].

        d is the Mahalanobis distance [σ] of x* to the nearest component of the
        workspace model (models without ``mahalanobis_with_gradient`` add 0).
        """
        return self._comfort.value_at(x_star)

    def human_comfort(self, placed: CollaborativeDemo) -> float:
        """Mahalanobis distance [σ] of the placed human start to the nearest component.

        ≤ 2: inside the 2σ ellipse of a mixture component, where humans work;
        NaN for a workspace model that has no ``mahalanobis``, and with no partner.
        """
        if self.workspace_model is None or not hasattr(self.workspace_model, "mahalanobis"):
            return float("nan")
        x_star = np.asarray(placed.human.positions[0], dtype=float)[None, :]
        return float(self.workspace_model.mahalanobis(x_star)[0])

    def evaluate(
        self,
        theta: Placement | npt.ArrayLike,
        *,
        q_init: np.ndarray | None = None,
        backend: Backend = "drake",
        q_rest: np.ndarray | None = None,
    ) -> CostBreakdown:
        """φ(θ) and its terms.

        Args:
            theta: Placement or (x [m], y [m], yaw [rad]).
            q_init: IK warm start, (n,) or (N, n) [rad] (default: rest posture).
            backend: the IK solver, ``"drake"`` or ``"batch"`` (see :meth:`solve_ik`).
            q_rest: (N, n) Drake's per-frame rest postures [rad] (see :meth:`solve_ik`).
        """
        theta = Placement.coerce(theta)
        placed = self.placed(theta)
        ik = self.solve_ik(placed, q_init=q_init, backend=backend, q_rest=q_rest)
        self.evaluations += 1
        return self.breakdown(placed, ik, theta=theta)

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
        base = self.context(theta, placed, ik)
        # dq/dθ (N, n, 3): through the targets' positions, and their orientations,
        # which turn about world z with yaw (δω* = ẑ δyaw).
        assert answer.dq_dp is not None and answer.jacobian is not None  # sensitivities=True
        dq = np.einsum("nik,nkj->nij", answer.dq_dp, base.dtargets_dtheta)
        if self.uses_orientation:
            assert answer.dq_domega is not None
            dq[:, :, 2] += answer.dq_domega[:, :, 2]
        if answer.coupling is not None:
            # A smooth path: the frames move together.
            dq = answer.coupling.apply(dq)
        context = replace(
            base,
            dq_dtheta=dq,
            jacobian=answer.jacobian,
            reached_rotations=answer.reached_rotations,
        )
        return self._evaluate_terms(context)

    def __call__(self, theta: Placement | npt.ArrayLike) -> float:
        return self.evaluate(theta).total
