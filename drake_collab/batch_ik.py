"""Batched, vectorised soft inverse kinematics: many frames at once, in numpy.

The placement cost solves soft IK of the arm over hundreds of frames for many
candidate placements; one Drake ``InverseKinematics`` program per frame costs
milliseconds. This module solves a whole batch of frames together: every step
of its solver is a fixed number of numpy operations on arrays over the frames.

It minimises *exactly* the objective of :func:`drake_collab.solve_ik` in soft
mode (the same weights, read from an :class:`~drake_collab.IkConfig`)::

    f(q) = w_p ‖p_WE(q) − p*‖² + 2 w_o (1 − cos θ(q)) + w_r ‖q − q_rest‖²,
    lower_limits ≤ q ≤ upper_limits,

θ the angle between R_WE(q) and R* — Drake's ``AddPositionCost`` (C = w_p I),
``AddOrientationCost`` (c = 2 w_o) and ``AddQuadraticErrorCost`` (Q = w_r I).
Its answers can therefore be polished or checked by Drake, and on reachable
targets both land on the same local optimum from the same seed.

The solver is a projected Levenberg–Marquardt method per frame (own damping,
own stopping test, frames converge independently): Gauss–Newton steps on the
residual whose squared norm is f while they make fast progress, exact Newton
steps (analytic second derivatives of the kinematics) once they do not —
which is what makes unreachable targets (large residuals, stretched arm)
converge in tens of iterations instead of crawling. Joint limits: bound
joints whose gradient points outwards are frozen, steps are clipped into the
box, so answers always lie inside the limits.

* :class:`KinematicChain` reads the serial chain (revolute and prismatic
  joints, any axes, any fixed offsets) from the robot's ``MultibodyPlant``.
* :func:`solve_batch` solves B independent frames.
* :func:`solve_trajectory_batch` takes a path as positions + (w, x, y, z)
  quaternions, like :func:`drake_collab.solve_trajectory_ik`.
* :func:`ik_sensitivities` differentiates the soft-IK optimum q*(p*, R*)
  with respect to the target (implicit differentiation of ∇f = 0 with the
  exact Hessian), for analytic gradients of costs built on IK answers; both
  solvers return it with ``sensitivities=True``.

Units: metres, radians; rotation matrices R_WE map E coordinates to world.
Internally arrays are batch-last ((3, B), (3, 3, B), ...), so every numpy
operation is a long contiguous loop over the frames; the public API is
batch-first.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint

from drake_collab.exceptions import InvalidInputError, RobotModelError
from drake_collab.ik import IkConfig, check_path, check_positions
from drake_collab.robot import Robot

__all__ = [
    "BatchIkResult",
    "IkSensitivities",
    "KinematicChain",
    "ik_sensitivities",
    "solve_path_batch",
    "solve_batch",
    "solve_trajectory_batch",
]

# Levenberg–Marquardt damping bounds [objective / rad²]. The floor sits far
# below the rest-posture weight (1e-4 by default), the only curvature along the
# redundant arm's self-motion, so damping never slows that direction down once
# the solver is close; the ceiling means "no descent step exists" (stalled).
_DAMPING_MIN = 1e-12
_DAMPING_MAX = 1e10
# A step is accepted when it achieves this fraction of the predicted decrease.
_ACCEPT_RATIO = 1e-4
# Relative size below which a predicted decrease is rounding noise: the frame
# sits at a minimum to machine precision.
_NOISE = 64 * np.finfo(float).eps
# Batch size up to which LAPACK's per-matrix loop beats the written-out solve.
_LAPACK_MAX_FRAMES = 128
# Solves per restart round: seeds per missed frame = this // missed frames.
_RESTART_BATCH = 256
_HESSIANS = ("hybrid", "exact", "gauss-newton")


# --------------------------------------------------------------------- chain
class KinematicChain:
    """The robot's serial chain as constant numpy transforms, for batched kinematics.

    X_WE(q) = X_WF₁ · J₁(q₁) · X_M₁F₂ · J₂(q₂) · … · Jₙ(qₙ) · X_MₙE, where F_i and
    M_i are joint i's frame on parent and frame on child and J_i(q_i) = X_FᵢMᵢ is
    a rotation by q_i [rad] about (revolute) or a translation by q_i [m] along
    (prismatic) the joint's unit axis expressed in F_i — Drake's own joint
    conventions, so forward kinematics matches the plant to rounding.

    Attributes:
        num_joints: n.
        joint_names: the robot's joint names, base first.
        revolute: (n,) bool, True for revolute and False for prismatic joints.
        axes: (n, 3) unit joint axes, each in its joint's frame F_i.
        R_base, p_base: X_WF₁ — rotation (3, 3) and translation (3,) [m].
        R_links, p_links: (n, 3, 3), (n, 3) [m]: X_MᵢFᵢ₊₁ for i < n, and X_MₙE last.
        lower_limits, upper_limits, rest_posture: (n,) as on the robot [rad or m].

    The transforms are a snapshot of the robot's context at construction:
    positions that are not the robot's (another arm, a rail of another model
    instance) keep the values they had then.
    """

    def __init__(
        self,
        *,
        revolute,
        axes,
        R_base,
        p_base,
        R_links,
        p_links,
        lower_limits,
        upper_limits,
        rest_posture,
        joint_names=None,
    ):
        self.revolute = np.asarray(revolute, dtype=bool)
        n = self.revolute.shape[0]
        self.num_joints = n
        self.axes = np.asarray(axes, dtype=float).reshape(n, 3)
        # Drake's joints move along the axis' direction only; Rodrigues needs it unit.
        self.axes = self.axes / np.linalg.norm(self.axes, axis=1, keepdims=True)
        self.R_base = np.asarray(R_base, dtype=float).reshape(3, 3)
        self.p_base = np.asarray(p_base, dtype=float).reshape(3)
        self.R_links = np.asarray(R_links, dtype=float).reshape(n, 3, 3)
        self.p_links = np.asarray(p_links, dtype=float).reshape(n, 3)
        self.lower_limits = np.asarray(lower_limits, dtype=float).reshape(n)
        self.upper_limits = np.asarray(upper_limits, dtype=float).reshape(n)
        self.rest_posture = np.asarray(rest_posture, dtype=float).reshape(n)
        self.joint_names = list(joint_names) if joint_names is not None else [
            f"joint_{i + 1}" for i in range(n)
        ]
        # Rodrigues: Rot(a, q) = I + sin q K + (1 − cos q) K², K = [a]×. Folding
        # the constant link transform that follows joint i in ahead of time,
        # the joint-plus-link step is one affine 4×4 matrix
        #   M_i(q) = M₀ + sin q M₁ + (1 − cos q) M₂ + q M₃,
        # M₀ = [R_link p_link; 0 1], M₁ = K M₀, M₂ = K² M₀ (revolute) and
        # M₃ = [0 axis; 0 0] (prismatic), so a pose update is a single einsum.
        # Stored batch-last (trailing axis of length 1) for the kernels below.
        K = np.zeros((n, 3, 3))
        a = self.axes
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        K *= self.revolute[:, None, None]  # prismatic joints do not rotate
        M0 = np.zeros((n, 4, 4))
        M0[:, :3, :3], M0[:, :3, 3], M0[:, 3, 3] = self.R_links, self.p_links, 1.0
        M1 = np.zeros((n, 4, 4))
        M1[:, :3] = K @ M0[:, :3]
        M2 = np.zeros((n, 4, 4))
        M2[:, :3] = K @ M1[:, :3]
        M3 = np.zeros((n, 4, 4))
        M3[:, :3, 3] = self.axes * (~self.revolute)[:, None]
        self._M = [M[..., None] for M in (M0, M1, M2, M3)]
        self._T_base = np.hstack([self.R_base, self.p_base[:, None]])[..., None]  # (3, 4, 1)
        self._rev_T = self.revolute[:, None, None]
        self._all_revolute = bool(self.revolute.all())

    # -------------------------------------------------------------- build
    @classmethod
    def from_robot(cls, robot: Robot, tool_offset: RigidTransform | None = None) -> KinematicChain:
        """Read the chain of ``robot`` from its plant, at its context.

        Args:
            robot: the robot.
            tool_offset: X_EH of a controlled frame H fixed in the end-effector
                frame E (default: H = E); folded into the last link transform,
                so the chain's "E" is then H.

        Raises:
            RobotModelError: a robot joint is neither revolute nor prismatic, or
                the chain read does not reproduce the plant's forward kinematics
                (e.g. a joint whose parent body is outboard of its child).
        """
        plant, context = robot.plant, robot.plant.CreateDefaultContext()
        context.SetTimeStateAndParametersFrom(robot.context)
        joints = list(robot._joints)
        revolute, axes = [], []
        for joint in joints:
            if isinstance(joint, RevoluteJoint):
                revolute.append(True)
                axes.append(np.asarray(joint.revolute_axis(), dtype=float))
            elif isinstance(joint, PrismaticJoint):
                revolute.append(False)
                axes.append(np.asarray(joint.translation_axis(), dtype=float))
            else:
                raise RobotModelError(
                    f"joint '{joint.name()}' is a {joint.type_name()} joint; the batched IK "
                    "chain supports only revolute and prismatic joints"
                )
        # Only robot joints move these frames relative to each other, so any
        # robot configuration gives the same constant transforms.
        q_full = plant.GetPositions(context).copy()
        q_full[robot.position_indices] = robot.rest_posture
        plant.SetPositions(context, q_full)
        world = plant.world_frame()
        X_WF1 = plant.CalcRelativeTransform(context, world, joints[0].frame_on_parent())
        R_links, p_links = [], []
        outboard = [j.frame_on_parent() for j in joints[1:]] + [robot.end_effector_frame]
        for joint, frame in zip(joints, outboard, strict=True):
            X = plant.CalcRelativeTransform(context, joint.frame_on_child(), frame)
            R_links.append(X.rotation().matrix())
            p_links.append(X.translation())
        X_EH = RigidTransform() if tool_offset is None else RigidTransform(tool_offset)
        X_last = RigidTransform(RotationMatrix(R_links[-1]), p_links[-1]).multiply(X_EH)
        R_links[-1], p_links[-1] = X_last.rotation().matrix(), X_last.translation()
        chain = cls(
            revolute=revolute,
            axes=axes,
            R_base=X_WF1.rotation().matrix(),
            p_base=X_WF1.translation(),
            R_links=R_links,
            p_links=p_links,
            lower_limits=robot.lower_limits,
            upper_limits=robot.upper_limits,
            rest_posture=robot.rest_posture,
            joint_names=robot.joint_names,
        )
        chain._check_against(robot, X_EH)
        return chain

    def _check_against(self, robot: Robot, X_EH: RigidTransform) -> None:
        """Compare FK with the plant at a few postures: a wrong chain fails loudly."""
        rng = np.random.default_rng(0)
        postures = np.vstack([robot.rest_posture, robot.random_positions(rng, 2)])
        R, p = self.forward_kinematics(postures)
        for k, q in enumerate(postures):
            X = robot.end_effector_pose(q).multiply(X_EH)
            error = max(
                np.abs(R[k] - X.rotation().matrix()).max(), np.abs(p[k] - X.translation()).max()
            )
            if not error < 1e-9:
                raise RobotModelError(
                    f"the kinematic chain read from the plant does not reproduce its forward "
                    f"kinematics (error {error:.3g} at q = {np.round(q, 4).tolist()}); is a "
                    "joint on the chain reversed (parent body outboard of its child)?"
                )

    # --------------------------------------------------------- kinematics
    def _check_q(self, q) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, dtype=float)
        single = q.ndim == 1
        if single:
            q = q[None]
        if q.ndim != 2 or q.shape[1] != self.num_joints:
            raise InvalidInputError(
                f"q must have shape (B, {self.num_joints}) or ({self.num_joints},), "
                f"got {np.shape(q)}"
            )
        return q, single

    def _kinematics(self, qT: np.ndarray, jacobian: bool):
        """Batch-last kinematics at qT (n, B).

        Returns R_WE (3, 3, B), p_WE (3, B) [m] and, if asked, the Jacobian
        columns J_ω, J_v (n, 3, B) (joint i's column is [i]). Batch-last keeps
        every numpy operation a long contiguous loop over the frames, which is
        what makes 3×3 algebra on thousands of frames cheap.
        """
        n, B = qT.shape
        M0, M1, M2, M3 = self._M
        s, c1 = np.sin(qT)[:, None, None], (1.0 - np.cos(qT))[:, None, None]
        M = M0 + s * M1 + c1 * M2  # (n, 4, 4, B), all joints at once
        if not self._all_revolute:
            M += qT[:, None, None] * M3
        T = np.broadcast_to(self._T_base, (3, 4, B))  # [R | p] of X_WFᵢ
        if jacobian:
            T_joint = np.empty((n, 3, 4, B))
        for i in range(n):
            if jacobian:
                T_joint[i] = T
            T = np.einsum("ikb,kjb->ijb", T, M[i])
        R, p = T[:, :3], T[:, 3]
        if not jacobian:
            return R, p, None, None
        # World joint axes: the axis is the same in F and M for both joint types.
        axis_W = np.einsum("nikb,nk->nib", T_joint[:, :, :3], self.axes)
        p_joint = T_joint[:, :, 3]  # p_WFᵢ, on the axis of a revolute joint
        r = p[None] - p_joint  # from each joint origin to E [m]
        J_v = _cross(axis_W, r)
        if self._all_revolute:
            return R, p, axis_W, J_v
        J_w = axis_W * self._rev_T
        J_v = np.where(self._rev_T, J_v, axis_W)
        return R, p, J_w, J_v

    def forward_kinematics(self, q) -> tuple[np.ndarray, np.ndarray]:
        """X_WE at q (B, n) [rad or m]: (R_WE (B, 3, 3), p_WE (B, 3) [m]).

        A single posture (n,) gives (3, 3), (3,). Vectorised over the batch.
        """
        q, single = self._check_q(q)
        R, p, _, _ = self._kinematics(q.T, jacobian=False)
        R, p = R.transpose(2, 0, 1), p.T
        return (R[0], p[0]) if single else (R, p)

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian of E at q (B, n): (B, 6, n), Drake's order.

        Rows 0–2: angular velocity of E in world [rad/s per joint unit];
        rows 3–5: velocity of E's origin in world [m/s per joint unit] — the
        layout of ``MultibodyPlant.CalcJacobianSpatialVelocity`` with
        ``JacobianWrtVariable.kQDot``. A single posture (n,) gives (6, n).
        """
        q, single = self._check_q(q)
        _, _, J_w, J_v = self._kinematics(q.T, jacobian=True)
        J = np.concatenate([J_w, J_v], axis=1).transpose(2, 1, 0)
        return J[0] if single else J


# ------------------------------------------------------------- the objective
# Everything below works batch-last: q (n, B), p (3, B), R (3, 3, B).
@dataclass(frozen=True)
class _Weights:
    position: float
    orientation: float
    rest: float

    @classmethod
    def from_config(cls, config: IkConfig) -> _Weights:
        return cls(
            float(config.position_weight),
            float(config.orientation_weight),
            float(config.rest_posture_weight),
        )


@dataclass
class _State:
    """The objective and its Newton model at a batch of postures."""

    f: np.ndarray  # (B,) objective
    g: np.ndarray | None = None  # (n, B) ½ ∇f
    H: np.ndarray | None = None  # (n, n, B) Gauss–Newton part of ½ ∇²f
    S: np.ndarray | None = None  # (n, n, B) the rest of ½ ∇²f (second-order terms)
    reached: np.ndarray | None = None  # (B,) within the tolerances, if asked
    J_w: np.ndarray | None = None  # (n, 3, B) angular Jacobian columns
    J_v: np.ndarray | None = None  # (n, 3, B) translational Jacobian columns
    A: np.ndarray | None = None  # (3, 3, B) R_WE R*ᵀ, if an orientation is optimised


# Levi-Civita symbol: vee(X − Xᵀ)_k = ε_kji X_ij.
_EPS = np.zeros((3, 3, 3))
_EPS[0, 1, 2] = _EPS[1, 2, 0] = _EPS[2, 0, 1] = 1.0
_EPS[0, 2, 1] = _EPS[2, 1, 0] = _EPS[1, 0, 2] = -1.0


def _symmetric_from_upper(C: np.ndarray) -> np.ndarray:
    """(n, n, B) → the symmetric matrix that agrees with C on and above the diagonal."""
    n = C.shape[0]
    upper = np.arange(n)[:, None, None] <= np.arange(n)[None, :, None]
    return np.where(upper, C, C.transpose(1, 0, 2))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along axis −2 (the xyz axis of (..., 3, B) arrays); b may broadcast."""
    ax, ay, az = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    bx, by, bz = b[..., 0, :], b[..., 1, :], b[..., 2, :]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-2)


def _evaluate(chain, qT, p_t, R_t, q_rest, w: _Weights, derivatives: bool,
              tolerances: tuple[float, float] | None = None) -> _State:
    """f(q) = w_p ‖p − p*‖² + w_o (3 − tr A) + w_r ‖q − q_rest‖², A = R_WE R*ᵀ.

    3 − tr A = 2 (1 − cos θ), so f is Drake's soft-IK cost exactly. With the
    world Jacobian columns (J_ωᵢ, J_vᵢ) of joint i, e = p − p*, s = vee(A − Aᵀ)/2
    (= sin θ · axis):

        ½ ∂f/∂qᵢ     = w_p J_vᵢ·e + w_o J_ωᵢ·s + w_r (qᵢ − q_restᵢ)
        ½ ∂²f/∂qᵢ∂qⱼ = w_p (J_vᵢ·J_vⱼ + e·(J_ωᵢ × J_vⱼ))
                       + w_o ½ J_ωᵢᵀ (tr A · I − A) J_ωⱼ + w_r δᵢⱼ     (i ≤ j)

    using ∂J_vⱼ/∂qᵢ = J_ωᵢ × J_vⱼ for i ≤ j (the outboard column is carried
    by joint i) and ∂s = ½ (tr A · I − A) ω. The state splits ½∇²f = H + S:
    H is the Gauss–Newton matrix Jᵣᵀ Jᵣ of the residual r = [√w_p e,
    2√w_o vec(quaternion of A), √w_r (q − q_rest)] (‖r‖² = f), S the
    second-order terms (in e and in A − I) that Gauss–Newton drops.
    With ``tolerances`` (position per axis [m], angle [rad]), ``reached`` says
    which frames are within them.
    """
    R, p, J_w, J_v = chain._kinematics(qT, jacobian=derivatives)
    e = p - p_t
    dq = qT - q_rest
    f = w.position * (e * e).sum(axis=0) + w.rest * (dq * dq).sum(axis=0)
    if R_t is not None:
        A = np.einsum("ikb,jkb->ijb", R, R_t)  # R R*ᵀ
        trace = np.einsum("iib->b", A)
        f = f + w.orientation * (3.0 - trace)
    reached = None
    if tolerances is not None:
        reached = np.abs(e).max(axis=0) <= tolerances[0]
        if R_t is not None:
            reached &= _angles_from_error(A) <= tolerances[1]
    if not derivatives:
        return _State(f=f, reached=reached)
    n = qT.shape[0]
    g = w.position * np.einsum("nib,ib->nb", J_v, e) + w.rest * dq
    H = w.position * np.einsum("nib,mib->nmb", J_v, J_v)
    H[np.arange(n), np.arange(n)] += w.rest
    # Second-order terms, i ≤ j: J_ωᵢ · X_j with X_j = w_p (J_vⱼ × e) [position]
    # + w_o ½ (tr A · I − A) J_ωⱼ [orientation]; one product for both.
    X = w.position * _cross(J_v, e[None])
    if R_t is not None:
        s = 0.5 * np.einsum("kji,ijb->kb", _EPS, A)  # vee(A − Aᵀ)/2 = sin θ · axis
        g += w.orientation * np.einsum("nib,ib->nb", J_w, s)
        AJ = np.einsum("ikb,nkb->nib", A, J_w)  # A J_ωₙ
        AtJ = np.einsum("kib,nkb->nib", A, J_w)  # Aᵀ J_ωₙ
        X += (0.5 * w.orientation) * (trace * J_w - AJ)
        # Gauss–Newton block of the residual 2 vec(quaternion of A):
        # J_ωᵀ (I − v vᵀ) J_ω, with v vᵀ = ½ (sym A − cos θ I).
        cos = 0.5 * (trace - 1.0)
        H_gn = w.orientation * np.einsum(
            "nib,mib->nmb", J_w, (1.0 + 0.5 * cos) * J_w - 0.25 * (AJ + AtJ)
        )
        H += H_gn
        S = _symmetric_from_upper(np.einsum("nib,mib->nmb", J_w, X)) - H_gn
    else:
        A = None
        S = _symmetric_from_upper(np.einsum("nib,mib->nmb", J_w, X))
    return _State(f=f, g=g, H=H, S=S, reached=reached, J_w=J_w, J_v=J_v, A=A)


def _rotation_angles(R: np.ndarray, R_t: np.ndarray) -> np.ndarray:
    """Geodesic angles [rad] between R (3, 3, B) and R_t, accurate near 0 and π."""
    return _angles_from_error(np.einsum("ikb,jkb->ijb", R, R_t))


def _angles_from_error(A: np.ndarray) -> np.ndarray:
    """Rotation angles [rad] of A (3, 3, B)."""
    s = np.sqrt((A[2, 1] - A[1, 2]) ** 2 + (A[0, 2] - A[2, 0]) ** 2 + (A[1, 0] - A[0, 1]) ** 2)
    # atan2 of (|skew part|, trace part) keeps precision where acos would not.
    return np.arctan2(0.5 * s, 0.5 * (A[0, 0] + A[1, 1] + A[2, 2] - 1.0))


# ----------------------------------------------------------------- the solver
@dataclass
class BatchIkResult:
    """Answers of :func:`solve_batch`, one row per frame.

    Errors and reached poses are measured by forward kinematics of ``q``.

    Attributes:
        q: (B, n) joint positions [rad or m], inside the limits.
        objective: (B,) the soft-IK objective f(q) (see the module docstring).
        position_error: (B,) ‖p_WE(q) − p*‖ [m].
        orientation_error: (B,) angle between R_WE(q) and R* [rad]; NaN when no
            orientation was asked.
        reached_positions: (B, 3) p_WE(q) [m].
        reached_rotations: (B, 3, 3) R_WE(q).
        success: (B,) target reached within the config's tolerances (each
            position axis ≤ ``position_tolerance``, angle ≤ ``orientation_tolerance``,
            as :func:`drake_collab.solve_ik` tests it).
        converged: (B,) the solver's stopping test was met — a stationary point
            of the objective in the box (whether or not the target was reached),
            or, with ``stop_at_tolerance``, the target reached.
        iterations: (B,) Levenberg–Marquardt iterations, summed over restarts.
        restarts: (B,) random seeds tried by the frame after the first start.
        dq_dp, dq_domega, jacobian: with ``sensitivities=True``, the fields of
            :class:`IkSensitivities` at ``q`` — (B, n, 3) ∂q*/∂p*, (B, n, 3)
            ∂q*/∂ω* and the Jacobian (B, 6, n) — else None. Exact only where
            ``converged`` (and not with ``stop_at_tolerance``).
    """

    q: np.ndarray
    objective: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    reached_positions: np.ndarray
    reached_rotations: np.ndarray
    success: np.ndarray
    converged: np.ndarray
    iterations: np.ndarray
    restarts: np.ndarray
    dq_dp: np.ndarray | None = None
    dq_domega: np.ndarray | None = None
    jacobian: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return int(self.q.shape[0])


def _cholesky_solve(H: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve H x = b for every frame: H (n, n, B), b (n, B) → x (n, B), ok (B,).

    A Cholesky factorisation written out over the n joints and vectorised over
    the frames, so that a frame whose (damped) Hessian is not positive definite
    is simply flagged (ok = False, x = 0) instead of failing the whole batch.
    """
    n = H.shape[0]
    L = np.zeros_like(H)
    with np.errstate(invalid="ignore", divide="ignore"):
        for j in range(n):
            L[j, j] = np.sqrt(H[j, j] - (L[j, :j] ** 2).sum(axis=0))
            if j + 1 < n:
                L[j + 1:, j] = (H[j + 1:, j] - (L[j + 1:, :j] * L[j, :j]).sum(axis=1)) / L[j, j]
        y = np.empty_like(b)
        for i in range(n):
            y[i] = (b[i] - (L[i, :i] * y[:i]).sum(axis=0)) / L[i, i]
        x = np.empty_like(b)
        for i in range(n - 1, -1, -1):
            x[i] = (y[i] - (L[i + 1:, i] * x[i + 1:]).sum(axis=0)) / L[i, i]
    d = L[np.arange(n), np.arange(n)]
    ok = np.all(d > 0, axis=0) & np.all(np.isfinite(x), axis=0)
    return np.where(ok, x, 0.0), ok


def _solve_damped(Hs: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve Hs x = b per frame (Hs (n, n, B) symmetric), flagging non-positive-definite frames.

    Few frames: LAPACK's batched Cholesky as the definiteness test plus one
    batched solve costs two calls (our written-out factorisation costs ~50
    numpy calls, all overhead at that size); only if some frame is not
    definite does the written-out one find which. Many frames: the
    written-out factorisation is faster than LAPACK's per-matrix loop.
    """
    if b.shape[1] > _LAPACK_MAX_FRAMES:
        return _cholesky_solve(Hs, b)
    Hb = Hs.transpose(2, 0, 1)
    try:
        np.linalg.cholesky(Hb)
        x = np.linalg.solve(Hb, b.T[..., None])[..., 0].T
    except np.linalg.LinAlgError:
        return _cholesky_solve(Hs, b)
    return x, np.ones(b.shape[1], dtype=bool)


def _levenberg_marquardt(chain, p_t, R_t, q, q_rest, w, max_iterations, tolerance, damping,
                         max_step, hessian, stop_tolerances=None):
    """Projected, damped Newton (Levenberg–Marquardt) over the frames still running.

    All arrays batch-last: p_t (3, B), R_t (3, 3, B) or None, q and q_rest (n, B).
    Each frame keeps its own damping λ (Nielsen's update) and stops on its own.
    A step solves (M + λ I) δ = −g with M the Gauss–Newton matrix H or the
    exact ½∇²f = H + S. ``hessian="hybrid"`` switches per frame (Fletcher & Xu
    1987): Gauss–Newton while it cuts f by at least a fifth per step (a target
    being reached: fast, always positive definite), Newton once it does not
    (a large residual — an unreachable target — or the last digits of the
    self-motion, where the rest-posture curvature is as small as the
    second-order terms). ``"exact"`` always uses Newton, ``"gauss-newton"``
    never. A frame whose M + λ I is not positive definite raises λ without
    spending an evaluation.

    Bounds: a joint at a limit whose gradient points outwards is frozen for
    the step (projected / boxed LM); the step is clipped into the box and
    judged by the true objective at the clipped point, so q never leaves the
    limits. With ``stop_tolerances`` a frame also stops as soon as it is
    within them (counted as converged).
    Returns (q (n, B), f (B,), iterations (B,), converged (B,)).
    """
    lo, hi = chain.lower_limits[:, None], chain.upper_limits[:, None]
    n, B = q.shape
    diag = np.arange(n)
    q = q.copy()
    state = _evaluate(chain, q, p_t, R_t, q_rest, w, True, stop_tolerances)
    f, g, H, S = state.f, state.g, state.H, state.S
    newton = np.full(B, hessian == "exact")
    lam = np.full(B, float(damping))
    nu = np.full(B, 2.0)
    iterations = np.zeros(B, dtype=int)
    converged = np.zeros(B, dtype=bool)
    running = np.ones(B, dtype=bool)
    if stop_tolerances is not None:
        converged[state.reached] = True
        running[state.reached] = False
    # λ small enough that a tiny step means "near the minimum", not "heavily
    # damped": with λ ≤ w_r every direction, self-motion included, gets at
    # least half its Newton step.
    undamped_level = max(w.rest, 1e-9)
    for _ in range(max_iterations):
        idx = np.flatnonzero(running)
        if idx.size == 0:
            break
        # While every frame runs, views instead of gathered copies.
        sel = slice(None) if idx.size == B else idx
        qa, ga, la, fa = q[:, sel], g[:, sel], lam[sel], f[sel]
        use_newton = newton[sel]
        if use_newton.any():
            Ha = np.where(use_newton, H[:, :, sel] + S[:, :, sel], H[:, :, sel])
        else:
            Ha = H[:, :, sel]
        if np.any((qa <= lo) | (qa >= hi)):
            free = ~(((qa <= lo) & (ga > 0)) | ((qa >= hi) & (ga < 0)))
            g_free = np.where(free, ga, 0.0)
            # A frozen joint gets an identity row and column: its step is exactly 0.
            Hs = Ha * (free[:, None] & free[None, :])
            Hs[diag, diag] += np.where(free, la, 1.0)
        else:  # no joint at a limit (the common case): plain damping
            g_free = ga
            Hs = Ha.copy()
            Hs[diag, diag] += la
        step, definite = _solve_damped(Hs, -g_free)
        iterations[idx] += 1
        # Model gain of the unclipped step, δᵀ(H + 2λ)δ > 0 when H + λ I ≻ 0.
        model_gain = -(2.0 * (g_free * step).sum(axis=0)
                       + (step * (Ha * step[None]).sum(axis=1)).sum(axis=0))
        # Converged before spending an evaluation: a gradient that vanishes in
        # the box, a (nearly undamped) step below the tolerance, or a model
        # gain lost in the rounding of f.
        done = np.all(g_free == 0.0, axis=0) | definite & (
            ((np.abs(step).max(axis=0) <= tolerance) & (la <= undamped_level))
            | (model_gain <= _NOISE * fa)
        )
        converged[idx[done]] = True
        running[idx[done]] = False
        # Not positive definite: more damping, no evaluation.
        indefinite = ~definite & ~done
        bad = idx[indefinite]
        lam[bad] *= nu[bad]
        nu[bad] *= 2.0
        running[bad[lam[bad] > _DAMPING_MAX]] = False
        go = definite & ~done
        if not go.all():
            idx, qa, ga, Ha, fa = idx[go], qa[:, go], ga[:, go], Ha[:, :, go], fa[go]
            step = step[:, go]
        if idx.size == 0:
            continue
        if max_step is not None:
            # A box trust region: keeps each frame in the basin of its seed.
            step *= np.minimum(1.0, max_step / np.maximum(np.abs(step).max(axis=0), 1e-300))
        q_trial = np.clip(qa + step, lo, hi)
        step = q_trial - qa
        # Decrease of the quadratic model for the clipped step.
        predicted = -(2.0 * (ga * step).sum(axis=0)
                      + (step * (Ha * step[None]).sum(axis=1)).sum(axis=0))
        sel = slice(None) if idx.size == B else idx
        trial = _evaluate(chain, q_trial, p_t[:, sel], None if R_t is None else R_t[..., sel],
                          q_rest[:, sel], w, True, stop_tolerances)
        actual = fa - trial.f
        with np.errstate(divide="ignore", invalid="ignore"):
            rho = np.where(predicted > 0, actual / predicted, -1.0)
        accept = (rho > _ACCEPT_RATIO) & (actual > 0)

        acc = idx[accept]
        q[:, acc], f[acc] = q_trial[:, accept], trial.f[accept]
        g[:, acc], H[:, :, acc] = trial.g[:, accept], trial.H[:, :, accept]
        S[:, :, acc] = trial.S[:, :, accept]
        if hessian == "hybrid":
            newton[acc] = actual[accept] < 0.2 * fa[accept]
        # Nielsen: shrink λ by up to 3 after a good step, grow it ever faster
        # after consecutive rejections.
        ra = rho[accept]
        lam[acc] = np.maximum(lam[acc] * np.maximum(1 / 3, 1 - (2 * ra - 1) ** 3), _DAMPING_MIN)
        nu[acc] = 2.0
        rej = idx[~accept]
        lam[rej] *= nu[rej]
        nu[rej] *= 2.0
        # No descent step left even with huge damping: stop (not converged).
        running[rej[lam[rej] > _DAMPING_MAX]] = False
        if stop_tolerances is not None:
            there = acc[trial.reached[accept]]
            converged[there] = True
            running[there] = False
    return q, f, iterations, converged


def _check_targets(p_targets, R_targets):
    p = check_positions(p_targets, name="p_targets", rows="B")
    if R_targets is None:
        return p, None
    R = np.asarray(R_targets, dtype=float)
    if R.shape != (p.shape[0], 3, 3):
        raise InvalidInputError(
            f"R_targets must have shape ({p.shape[0]}, 3, 3) or be None, got {R.shape}"
        )
    with np.errstate(invalid="ignore"):
        off = np.abs(np.matmul(R.transpose(0, 2, 1), R) - np.eye(3)).max(axis=(1, 2))
        det = np.linalg.det(np.where(np.isfinite(R), R, 0.0))
    bad = np.flatnonzero(~(off < 1e-6) | ~(det > 0))
    if len(bad):
        raise InvalidInputError(f"R_targets: frame {bad[0]} is not a rotation matrix")
    return p, R


def _as_batch(x, B, n, what):
    x = np.asarray(x, dtype=float)
    if x.shape == (n,):
        x = np.broadcast_to(x, (B, n))
    if x.shape != (B, n):
        raise InvalidInputError(f"{what} must have shape ({B}, {n}) or ({n},), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise InvalidInputError(f"{what} contains NaN or infinite values")
    return x


def _finite_limits(chain):
    lo = np.where(np.isfinite(chain.lower_limits), chain.lower_limits, -np.pi)
    hi = np.where(np.isfinite(chain.upper_limits), chain.upper_limits, np.pi)
    return lo, hi


def solve_batch(
    chain: KinematicChain,
    p_targets,
    R_targets=None,
    q0=None,
    *,
    config: IkConfig | None = None,
    q_rest=None,
    max_iterations: int = 100,
    tolerance: float = 1e-9,
    damping: float = 1e-6,
    max_step: float | None = 0.3,
    restarts: int = 0,
    stop_at_tolerance: bool = False,
    hessian: str = "hybrid",
    sensitivities: bool = False,
) -> BatchIkResult:
    """Soft IK of B independent frames at once (Drake's soft-IK objective).

    Args:
        chain: the robot's chain (:meth:`KinematicChain.from_robot`).
        p_targets: (B, 3) target positions p* of E in world [m].
        R_targets: (B, 3, 3) target rotations R*, or None for position only.
        q0: warm start (B, n) or one posture (n,) [rad] (default: the rest
            posture); clipped into the limits.
        config: the weights ``position_weight``, ``orientation_weight``,
            ``rest_posture_weight``, the success tolerances, ``position_only``
            and ``seed`` (of restarts). ``mode`` and the Drake solver settings
            are ignored: this is always the soft objective. Default
            ``IkConfig(mode="soft")``.
        q_rest: (n,) or (B, n) posture of the regulariser (default: the chain's
            rest posture, as Drake's soft IK uses).
        max_iterations: Levenberg–Marquardt iterations per frame and start.
        tolerance: stop when an accepted step moves no joint more than this
            [rad or m].
        damping: initial Levenberg damping λ [objective / rad²]. Small suits
            warm starts; rejected steps raise it as far as needed.
        max_step: largest change of any joint in one step [rad or m], a box
            trust region that keeps each frame in the basin of its seed (as a
            line-searching solver like SNOPT tends to); None for none.
        restarts: random restarts (seeds uniform in the limits, from
            ``config.seed``) allowed per frame not yet reached, tried several
            at a time; a frame keeps its best try (reached first, then the
            lowest objective) if it reaches the target or lowers the objective.
        stop_at_tolerance: stop each frame as soon as it is within the
            config's tolerances (the TRAC-IK protocol) rather than at the
            minimum; the answer then sits near, not at, the soft optimum.
        hessian: ``"hybrid"`` (default: Gauss–Newton while it makes fast
            progress, exact Newton once it does not), ``"exact"`` or
            ``"gauss-newton"``; see :func:`_levenberg_marquardt`.
        sensitivities: also fill ``dq_dp``, ``dq_domega`` and ``jacobian`` of
            the result (:func:`ik_sensitivities` at the answers; exact Hessian
            whatever ``hessian`` is). Meaningful only for converged frames.

    Returns:
        :class:`BatchIkResult`, errors measured by forward kinematics.
    """
    config = (config or IkConfig(mode="soft")).validate()
    if max_iterations < 1 or not tolerance > 0 or not damping > 0 or restarts < 0:
        raise InvalidInputError(
            "max_iterations must be >= 1, tolerance and damping > 0, restarts >= 0"
        )
    p_t, R_t = _check_targets(p_targets, R_targets)
    if config.position_only:
        R_t = None
    B, n = p_t.shape[0], chain.num_joints
    q_rest = _as_batch(chain.rest_posture if q_rest is None else q_rest, B, n, "q_rest")
    q_start = _as_batch(chain.rest_posture if q0 is None else q0, B, n, "q0")
    q_start = np.clip(q_start, chain.lower_limits, chain.upper_limits)
    if hessian not in _HESSIANS:
        raise InvalidInputError(f"hessian must be one of {', '.join(_HESSIANS)}, got {hessian!r}")
    w = _Weights.from_config(config)
    stop = (config.position_tolerance, config.orientation_tolerance) if stop_at_tolerance else None
    # Batch-last copies for the kernels.
    p_T = np.ascontiguousarray(p_t.T)
    R_T = None if R_t is None else np.ascontiguousarray(R_t.transpose(1, 2, 0))
    rest_T = np.ascontiguousarray(q_rest.T)
    # With a zero orientation weight the orientation is measured, not optimised.
    R_obj = None if config.orientation_weight == 0 else R_T

    q, f, iterations, converged = _levenberg_marquardt(
        chain, p_T, R_obj, np.ascontiguousarray(q_start.T), rest_T, w,
        max_iterations, tolerance, damping, max_step, hessian, stop,
    )
    used = np.zeros(B, dtype=int)
    reached = _reached(chain, q, p_T, R_T, config) if restarts else None
    rng = np.random.default_rng(config.seed)
    lo, hi = _finite_limits(chain)
    while restarts:
        idx = np.flatnonzero(~reached & (used < restarts))
        if idx.size == 0:
            break
        # Several seeds per missed frame in one batch: a round costs about the
        # same whether it holds 10 or 200 solves (numpy's per-call overhead).
        k = int(min(restarts - used[idx[0]], max(1, _RESTART_BATCH // idx.size)))
        rows = np.repeat(idx, k)
        seeds = rng.uniform(lo, hi, size=(rows.size, n)).T
        R_sub = None if R_T is None else R_T[..., rows]
        q_new, f_new, it_new, conv_new = _levenberg_marquardt(
            chain, p_T[:, rows], None if R_obj is None else R_sub, seeds, rest_T[:, rows], w,
            max_iterations, tolerance, damping, max_step, hessian, stop,
        )
        ok_new = _reached(chain, q_new, p_T[:, rows], R_sub, config)
        # Each frame's best try: reached first, then the lowest objective.
        f_try, ok_try = f_new.reshape(idx.size, k), ok_new.reshape(idx.size, k)
        best = np.where(ok_try.any(axis=1), np.argmin(np.where(ok_try, f_try, np.inf), axis=1),
                        np.argmin(f_try, axis=1))
        pick = np.arange(idx.size) * k + best
        better = ok_new[pick] | (f_new[pick] < f[idx])
        keep, pick = idx[better], pick[better]
        q[:, keep], f[keep] = q_new[:, pick], f_new[pick]
        converged[keep], reached[keep] = conv_new[pick], ok_new[pick]
        iterations[idx] += it_new.reshape(idx.size, k).sum(axis=1)
        used[idx] += k

    # Errors by forward kinematics of the final q. The objective f is the one
    # the solver evaluated at exactly this q (every accepted q comes with it).
    R, p, _, _ = chain._kinematics(q, jacobian=False)
    e = p - p_T
    position_error = np.sqrt((e * e).sum(axis=0))
    success = np.all(np.abs(e) <= config.position_tolerance, axis=0)
    if R_T is None:
        angle = np.full(B, np.nan)
    else:
        angle = _rotation_angles(R, R_T)
        success &= angle <= config.orientation_tolerance
    sens = _sensitivities(chain, q, p_T, R_obj, rest_T, w) if sensitivities else None
    return BatchIkResult(
        q=np.ascontiguousarray(q.T),
        objective=f,
        position_error=position_error,
        orientation_error=angle,
        reached_positions=np.ascontiguousarray(p.T),
        reached_rotations=np.ascontiguousarray(R.transpose(2, 0, 1)),
        success=success,
        converged=converged,
        iterations=iterations,
        restarts=used,
        dq_dp=None if sens is None else sens.dq_dp,
        dq_domega=None if sens is None else sens.dq_domega,
        jacobian=None if sens is None else sens.jacobian,
    )


def _reached(chain, qT, p_T, R_T, config: IkConfig) -> np.ndarray:
    """The success test of :func:`drake_collab.solve_ik` by FK, per frame (batch-last)."""
    R, p, _, _ = chain._kinematics(qT, jacobian=False)
    ok = np.all(np.abs(p - p_T) <= config.position_tolerance, axis=0)
    if R_T is not None:
        ok &= _rotation_angles(R, R_T) <= config.orientation_tolerance
    return ok


def _quaternions_to_rotations(quaternions: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (w, x, y, z) → (N, 3, 3) rotation matrices."""
    w, x, y, z = quaternions.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], 1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], 1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], 1),
        ],
        axis=1,
    )


def solve_trajectory_batch(
    chain: KinematicChain,
    positions,
    quaternions=None,
    *,
    q0=None,
    config: IkConfig | None = None,
    q_rest=None,
    neighbour_sweeps: int = 1,
    sensitivities: bool = False,
    **kwargs,
) -> BatchIkResult:
    """Soft IK of every frame of a path at once.

    Unlike :func:`drake_collab.solve_trajectory_ik`, frames do not wait for
    their predecessor: all are solved together from ``q0``. Frames that miss
    their target are then re-solved, again all at once, seeded from the answer
    of a neighbouring frame that did reach its own (``neighbour_sweeps``
    rounds) — the batched stand-in for the sequential warm start; the re-solve
    is kept where it reaches the target or lowers the objective.

    Args:
        chain: the robot's chain.
        positions: (N, 3) targets p_WE [m].
        quaternions: (N, 4) target orientations (w, x, y, z), or None.
        q0: warm start: (N, n) per frame (e.g. the answers of a nearby
            placement), or (n,) for all frames (default: the rest posture).
        config: as for :func:`solve_batch` (default ``IkConfig(mode="soft")``).
        q_rest: (n,) or (N, n) regulariser posture (default: the rest posture).
        neighbour_sweeps: rounds of neighbour re-seeding of missed frames.
        sensitivities: also fill ``dq_dp``, ``dq_domega`` (derivatives with
            respect to the target position and a world-frame rotation of the
            target orientation) and ``jacobian``, at the final answers; see
            :func:`ik_sensitivities`.
        **kwargs: passed to :func:`solve_batch` (``max_iterations``, ``restarts``, ...).
    """
    positions, quaternions = check_path(positions, quaternions)
    num = positions.shape[0]
    R_targets = None if quaternions is None else _quaternions_to_rotations(quaternions)
    config = config or IkConfig(mode="soft")
    n = chain.num_joints
    q_rest = _as_batch(chain.rest_posture if q_rest is None else q_rest, num, n, "q_rest")
    result = solve_batch(chain, positions, R_targets, q0, config=config, q_rest=q_rest, **kwargs)
    for _ in range(neighbour_sweeps):
        missed = np.flatnonzero(~result.success)
        good = np.flatnonzero(result.success)
        if missed.size == 0 or good.size == 0:
            break
        # The nearest frame (in path order) that did reach its target.
        pos = np.searchsorted(good, missed).clip(1, good.size - 1) if good.size > 1 else None
        if pos is None:
            nearest = np.full(missed.size, good[0])
        else:
            left, right = good[pos - 1], good[pos]
            nearest = np.where(np.abs(missed - left) <= np.abs(right - missed), left, right)
        sub = solve_batch(
            chain,
            positions[missed],
            None if R_targets is None else R_targets[missed],
            result.q[nearest],
            config=config,
            q_rest=q_rest[missed],
            **kwargs,
        )
        better = (sub.success & ~result.success[missed]) | (
            (sub.success == result.success[missed]) & (sub.objective < result.objective[missed])
        )
        if not better.any():
            break
        rows = missed[better]
        for name in ("q", "objective", "position_error", "orientation_error",
                     "reached_positions", "reached_rotations", "success", "converged"):
            getattr(result, name)[rows] = getattr(sub, name)[better]
        result.iterations[missed] += sub.iterations
        result.restarts[missed] += sub.restarts
    if sensitivities:
        sens = ik_sensitivities(chain, result.q, positions, R_targets, config=config,
                                q_rest=q_rest)
        result.dq_dp, result.dq_domega, result.jacobian = (
            sens.dq_dp, sens.dq_domega, sens.jacobian)
    return result


# ------------------------------------------------------------ sensitivities
@dataclass
class IkSensitivities:
    """Derivatives of the soft-IK optimum q*(p*, R*) with respect to its target.

    Attributes:
        dq_dp: (B, n, 3), [b, i, k] = ∂q*ᵢ/∂p*ₖ [rad/m or m/m]: the target
            position translated along world axis k.
        dq_domega: (B, n, 3), [b, i, k] = ∂q*ᵢ/∂ωₖ [rad/rad or m/rad]: the
            target orientation rotated to exp([ω]×) R*, ω in the world frame.
            Zero for position-only targets (no R*, ``position_only`` or a zero
            orientation weight).
        jacobian: (B, 6, n) the Jacobian at q, as :meth:`KinematicChain.jacobian`
            gives (angular rows first), so the reached pose moves by
            δp_WE = J_v δq, δω_WE = J_ω δq.
        frozen: (B, n) bool, joints held at an active bound (their rows are 0).
    """

    dq_dp: np.ndarray
    dq_domega: np.ndarray
    jacobian: np.ndarray
    frozen: np.ndarray


def _sensitivities(chain, qT, p_T, R_obj, rest_T, w: _Weights) -> IkSensitivities:
    """The kernel of :func:`ik_sensitivities`, batch-last inputs (R_obj None: position only).

    With g = ½∇_q f and ½∇²_q f = H + S (the exact Hessian of :func:`_evaluate`):

        −∂g/∂p* = w_p J_vᵀ,
        −∂g/∂ω  = ½ w_o J_ωᵀ (tr A · I − Aᵀ)      (R* → exp([ω]×) R*, A = R R*ᵀ),

    since e = p − p* and δs = −½ (tr A · I − Aᵀ) δω for s = vee(A − Aᵀ)/2.
    Then ∂q*/∂y = (H + S)⁻¹ (−∂g/∂y) on the free joints, one stacked solve
    with the six right-hand sides.
    """
    n, B = qT.shape
    state = _evaluate(chain, qT, p_T, R_obj, rest_T, w, True)
    J_w, J_v = state.J_w, state.J_v
    rhs = np.zeros((n, 6, B))
    rhs[:, :3] = w.position * J_v
    if R_obj is not None:
        trace = np.einsum("iib->b", state.A)
        rhs[:, 3:] = (0.5 * w.orientation) * (
            trace * J_w - np.einsum("ikb,nkb->nib", state.A, J_w)
        )
    # The solver's active set: at a bound with the gradient pushing outwards.
    lo, hi = chain.lower_limits[:, None], chain.upper_limits[:, None]
    frozen = ((qT <= lo) & (state.g > 0)) | ((qT >= hi) & (state.g < 0))
    Hx = state.H + state.S
    if frozen.any():
        free = ~frozen
        # Frozen joints: identity row and column, zero right-hand side → δq = 0.
        Hx *= free[:, None] & free[None, :]
        Hx[np.arange(n), np.arange(n)] += frozen.astype(float)
        rhs *= free[:, None]
    Hb = Hx.transpose(2, 0, 1)  # (B, n, n)
    rb = rhs.transpose(2, 0, 1)  # (B, n, 6)
    try:
        x = np.linalg.solve(Hb, rb)
    except np.linalg.LinAlgError:
        # A singular Hessian (e.g. no rest-posture term on a redundant arm):
        # the minimum-norm answer, self-motion left out.
        x = np.linalg.pinv(Hb) @ rb
    J = np.concatenate([J_w, J_v], axis=1).transpose(2, 1, 0)
    return IkSensitivities(
        dq_dp=np.ascontiguousarray(x[..., :3]),
        dq_domega=np.ascontiguousarray(x[..., 3:]),
        jacobian=np.ascontiguousarray(J),
        frozen=np.ascontiguousarray(frozen.T),
    )


def ik_sensitivities(
    chain: KinematicChain,
    q,
    p_targets,
    R_targets=None,
    *,
    config: IkConfig | None = None,
    q_rest=None,
) -> IkSensitivities:
    """∂q*/∂(target) of the soft-IK optimum q* of :func:`solve_batch`, at q.

    Implicit differentiation of the stationarity condition ∇_q f(q*, y) = 0:
    dq*/dy = −(∇²_q f)⁻¹ ∂(∇_q f)/∂y with the *exact* Hessian (second-order
    kinematic terms included, not Gauss–Newton), for y the target translation
    δp* (world, 3 columns) and the target rotation R* → exp([δω]×) R* (δω in
    world, 3 columns). Joints at an active bound — at a limit with the
    gradient pushing outwards, which the solver freezes — get zero
    sensitivity; the system is solved on the free joints. Vectorised over the
    frames (one stacked ``np.linalg.solve``).

    Valid only at a converged optimum (``BatchIkResult.converged``, not with
    ``stop_at_tolerance``): at any other q this is the derivative of nothing
    in particular. Where the optimum is not smooth in the target it is
    one-sided or meaningless: a joint exactly at its bound with a zero
    gradient (weakly active), a singular Hessian (minimum-norm answer), or a
    target about to switch to another local optimum. The solver judges steps
    by f, so its answers can sit ~1e-5 rad off the optimum along the arm's
    self-motion (curvature: the rest weight only) when f is large (unreachable
    targets); the derivatives there still agree with those at the exact
    optimum to ~1e-4.

    Args:
        chain: the robot's chain.
        q: (B, n) the IK answers [rad or m].
        p_targets: (B, 3) target positions [m].
        R_targets: (B, 3, 3) target rotations, or None for position only.
        config: the weights (and ``position_only``) of the solve (default
            ``IkConfig(mode="soft")``).
        q_rest: (n,) or (B, n) regulariser posture (default: the rest posture).

    Returns:
        :class:`IkSensitivities`.
    """
    config = (config or IkConfig(mode="soft")).validate()
    q, _ = chain._check_q(q)
    p_t, R_t = _check_targets(p_targets, R_targets)
    B, n = p_t.shape[0], chain.num_joints
    if q.shape[0] != B:
        raise InvalidInputError(f"q has {q.shape[0]} frames but p_targets has {B}")
    if not np.all(np.isfinite(q)):
        raise InvalidInputError("q contains NaN or infinite values")
    q_rest = _as_batch(chain.rest_posture if q_rest is None else q_rest, B, n, "q_rest")
    if config.position_only or config.orientation_weight == 0:
        R_t = None
    return _sensitivities(
        chain,
        np.ascontiguousarray(q.T),
        np.ascontiguousarray(p_t.T),
        None if R_t is None else np.ascontiguousarray(R_t.transpose(1, 2, 0)),
        np.ascontiguousarray(q_rest.T),
        _Weights.from_config(config),
    )


def solve_path_batch(
    chain: KinematicChain,
    positions,
    quaternions=None,
    *,
    q_start=None,
    config: IkConfig | None = None,
    max_jump: float = 0.5,
    max_sweeps: int = 8,
    sensitivities: bool = False,
    tolerance: float = 1e-9,
) -> BatchIkResult:
    """Soft IK of a path that stays on one branch of the arm's IK, as a robot would.

    A redundant arm reaches most poses on several branches (elbow, wrist
    flips) with nearly equal soft-IK objectives; frames solved independently
    may settle on different ones, and the joint path jumps. The first frame is
    solved from ``q_start``, then all frames at once from its answer; then,
    while some frame n jumps by more than ``max_jump`` [rad or m] from frame
    n − 1, frames n… are solved again, at once, from frame n − 1's answer (or,
    if that cannot shrink the jump, frames …n − 1 from frame n's), at most
    ``max_sweeps`` times. Consecutive frames of a recording (≥ 8 Hz) move a
    joint far less than ``max_jump``.

    Args:
        chain: the robot's chain.
        positions: (N, 3) targets [m]; quaternions: (N, 4) (w, x, y, z) or None.
        q_start: seed of the first frame (default: the rest posture).
        config: soft-IK weights and tolerances (see :func:`solve_batch`).
        max_jump: largest joint change between consecutive frames left alone.
        max_sweeps: re-solves at most.
        sensitivities: also compute dq/d(target) (see :func:`ik_sensitivities`).
        tolerance: the solver's step tolerance [rad or m] (see :func:`solve_batch`).
    """
    positions, quats = check_path(positions, quaternions)
    if not max_jump > 0 or int(max_sweeps) < 0:
        raise InvalidInputError("max_jump must be > 0 and max_sweeps >= 0")
    seed = chain.rest_posture if q_start is None else np.asarray(q_start, dtype=float)

    def solve(first, q0, last=None):
        frames = slice(first, last)
        return solve_trajectory_batch(
            chain, positions[frames], None if quats is None else quats[frames], q0=q0,
            config=config, neighbour_sweeps=0, sensitivities=sensitivities, tolerance=tolerance,
        )

    def replace(frames: slice, retry: BatchIkResult) -> None:
        for f in fields(BatchIkResult):
            value = getattr(result, f.name)
            if value is not None:
                value[frames] = getattr(retry, f.name)

    # The first frame picks the branch; every frame then starts on it.
    first = solve_batch(chain, positions[:1], None if quats is None else
                        _quaternions_to_rotations(quats[:1]), seed, config=config,
                        tolerance=tolerance)
    result = solve(0, first.q[0])
    for _ in range(int(max_sweeps)):
        jumps = np.abs(np.diff(result.q, axis=0)).max(axis=1)
        bad = np.flatnonzero(jumps > max_jump)
        if bad.size == 0:
            break
        n = int(bad[0]) + 1
        # Carry the branch of frame n − 1 forward over frames n…; failing that
        # (frames n… cannot stay on it), carry frame n's back over frames …n − 1
        # (the first frame alone can land at a joint limit on an odd branch).
        tail = solve(n, result.q[n - 1])
        if np.abs(tail.q[0] - result.q[n - 1]).max() < jumps[n - 1]:
            replace(slice(n, None), tail)
            continue
        head = solve(0, result.q[n], last=n)
        if np.abs(head.q[-1] - result.q[n]).max() < jumps[n - 1]:
            replace(slice(0, n), head)
            continue
        break  # the branch change is real: neither side can avoid it
    return result
