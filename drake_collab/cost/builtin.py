"""The built-in terms of φ(θ): the paper's five, and the comfort, tempo and clearance terms.

Each is a :class:`~drake_collab.cost.terms.CostTerm`. Their values and gradients are
computed exactly as the placement cost always has (same expressions, same order of
operations), so the answers did not move by a bit when the cost became a sum of terms.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drake_collab.batch.clearance import Penalty
from drake_collab.cost.terms import CostContext
from drake_collab.drake.clearance import PartnerGeometry
from drake_collab.drake.robot import Robot
from drake_collab.geometry.rotations import quaternion_angle, rotation_vectors
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.schema.weights import CostWeights
from drake_collab.workspace.density import WorkspaceDensity

__all__ = [
    "AccuracyTerm",
    "ClearanceTerm",
    "ComfortTerm",
    "HumanTerm",
    "JointLimitTerm",
    "OrientationTerm",
    "TempoTerm",
    "WorkspaceTerm",
    "joint_limit_term",
    "path_velocity",
    "path_velocity_transpose",
]

_ZERO3 = np.zeros(3)


def path_velocity(q: np.ndarray, times: np.ndarray) -> np.ndarray:
    """q̇ (N, n) of a path q (N, n) at ``times`` (N,) [s]: central differences, one-sided ends."""
    v = np.empty_like(q)
    v[1:-1] = (q[2:] - q[:-2]) / (times[2:] - times[:-2])[:, None]
    v[0] = (q[1] - q[0]) / (times[1] - times[0])
    v[-1] = (q[-1] - q[-2]) / (times[-1] - times[-2])
    return v


def path_velocity_transpose(g: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Dᵀg for the linear map q ↦ q̇ = D q of :func:`path_velocity`: the chain rule's step."""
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


def _human_start_jacobian(context: CostContext) -> tuple[np.ndarray, np.ndarray]:
    """x* (3,) [m], the placed human start, and dx*/dθ (3, 3)."""
    origin = context.origin
    x_star = context.placed.human.positions[0]
    dx_star = np.array(
        [
            [1.0, 0.0, -(x_star[1] - origin[1])],
            [0.0, 1.0, x_star[0] - origin[0]],
            [0.0, 0.0, 0.0],
        ]
    )
    return x_star, dx_star


@dataclass
class AccuracyTerm:
    """α_acc · Σ_n ‖x_n − x̃_n‖² [m²]: the targets against what FK of the IK answers reaches."""

    weights: CostWeights
    name: str = "accuracy"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        w = self.weights
        targets = context.placed.robot.positions
        value = w.accuracy * float(np.sum((targets - context.ik.reached_positions) ** 2))
        if not context.with_gradient:
            return value, _ZERO3
        assert context.jacobian is not None and context.dq_dtheta is not None
        dp = context.dtargets_dtheta
        d_reached = np.einsum("nik,nkj->nij", context.jacobian[:, 3:, :], context.dq_dtheta)
        error = targets - context.ik.reached_positions
        return value, 2.0 * w.accuracy * np.einsum("ni,nij->j", error, dp - d_reached)


@dataclass
class OrientationTerm:
    """α_orient · Σ_n angle(q_n, q̃_n)² [rad²] (0 where orientations are not tracked)."""

    weights: CostWeights
    enabled: bool
    name: str = "orientation"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        if not self.enabled:
            return 0.0, _ZERO3
        w = self.weights
        target_q = context.placed.robot.quaternions
        assert target_q is not None  # enabled only for a part with orientations
        angles = quaternion_angle(target_q, context.ik.reached_quaternions)
        value = w.orientation * float(np.sum(angles**2))
        if not context.with_gradient:
            return value, _ZERO3
        assert context.jacobian is not None and context.dq_dtheta is not None
        # d(angle²) = 2 rᵀ (δω_reached − δω*), r = log(R_reached R*ᵀ) in world; the
        # targets turn about world z with yaw: δω* = ẑ δyaw.
        r = rotation_vectors(context.ik.reached_quaternions, target_q)
        d_omega = np.einsum("nik,nkj->nij", context.jacobian[:, :3, :], context.dq_dtheta)
        d_omega[:, 2, 2] -= 1.0
        return value, 2.0 * w.orientation * np.einsum("ni,nij->j", r, d_omega)


@dataclass
class HumanTerm:
    """−α_hum · density (or −α_hum · log density) of the workspace model at the human start x*."""

    weights: CostWeights
    workspace_model: WorkspaceDensity | None  # None: no partner (a tool path), 0
    name: str = "human"

    def value_at(self, x_star: np.ndarray) -> float:
        if self.workspace_model is None:
            return 0.0
        point = np.asarray(x_star, dtype=float)[None, :]
        if self.weights.human_term == "density":
            return -self.weights.human * float(self.workspace_model.density(point)[0])
        # A Gaussian mixture's log density (log-sum-exp) is finite everywhere and
        # falls quadratically far from the modes, so its gradient never vanishes.
        return -self.weights.human * float(self.workspace_model.log_density(point)[0])

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        if self.workspace_model is None:
            return 0.0, _ZERO3
        x_star, dx_star = _human_start_jacobian(context)
        value = self.value_at(x_star)
        if not context.with_gradient:
            return value, _ZERO3
        grad_log = self.workspace_model.log_density_gradient(x_star[None])[0]
        if self.weights.human_term == "density":
            grad_log = grad_log * float(self.workspace_model.density(x_star[None])[0])
        return value, -(self.weights.human * grad_log @ dx_star)


@dataclass
class JointLimitTerm:
    """α_joints · Σ_n Σ_j ((Ω_max,j − Δ_Ω,nj) / Ω_max,j)²: the paper's push away from the stops."""

    weights: CostWeights
    robot: Robot
    name: str = "joints"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        w = self.weights
        value = w.joints * float(np.sum(joint_limit_term(self.robot, context.q)))
        if not context.with_gradient:
            return value, _ZERO3
        ratio, d_ratio = _joint_limit_ratio(self.robot, context.q)
        return value, w.joints * np.einsum("ni,nij->j", 2.0 * ratio * d_ratio, context.dq)


@dataclass
class WorkspaceTerm:
    """α_ws · Σ_n ‖x_n − x_center‖² [m²]: the targets pulled towards the workspace centre."""

    weights: CostWeights
    x_center: np.ndarray
    name: str = "workspace"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        w = self.weights
        targets = context.placed.robot.positions
        value = w.workspace * float(np.sum((targets - self.x_center) ** 2))
        if not context.with_gradient:
            return value, _ZERO3
        dp = context.dtargets_dtheta
        return value, 2.0 * w.workspace * np.einsum("ni,nij->j", targets - self.x_center, dp)


@dataclass
class ComfortTerm:
    """α_comfort · max(0, d − r)², d the human start's Mahalanobis distance [σ] to the model.

    Zero wherever humans work, a wall outside; a workspace model without
    ``mahalanobis_with_gradient`` adds 0.
    """

    weights: CostWeights
    workspace_model: WorkspaceDensity | None  # None: no partner (a tool path), 0
    name: str = "comfort"

    def value_at(self, x_star: np.ndarray) -> tuple[float, np.ndarray]:
        """The term at x* [m] and its gradient (3,) [1/m]."""
        w = self.weights
        model = self.workspace_model
        if w.comfort == 0 or model is None or not hasattr(model, "mahalanobis_with_gradient"):
            return 0.0, np.zeros(3)
        d, grad_d = model.mahalanobis_with_gradient(np.asarray(x_star, dtype=float)[None, :])
        excess = max(float(d[0]) - w.comfort_radius, 0.0)
        return w.comfort * excess**2, 2.0 * w.comfort * excess * np.asarray(grad_d[0])

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        if self.workspace_model is None:
            return 0.0, _ZERO3
        x_star, dx_star = _human_start_jacobian(context)
        value, grad = self.value_at(x_star)
        if not context.with_gradient:
            return value, _ZERO3
        return value, grad @ dx_star


@dataclass
class TempoTerm:
    """α_tempo · Σ_n Σ_j max(0, |q̇_nj|/q̇max_j − 1)² at the demonstrated timing."""

    weights: CostWeights
    robot: Robot
    name: str = "tempo"

    def value_of_path(self, q: np.ndarray, times: np.ndarray) -> tuple[float, np.ndarray]:
        """The term of the joint path q (N, n) [rad] at ``times`` (N,) [s] and d/dq (N, n)."""
        w = self.weights
        if w.tempo == 0 or len(q) < 2:
            return 0.0, np.zeros_like(q)
        speed = path_velocity(q, times)
        ratio = np.abs(speed) / self.robot.velocity_limits
        excess = np.maximum(ratio - 1.0, 0.0)
        d_speed = 2.0 * w.tempo * excess * np.sign(speed) / self.robot.velocity_limits
        return w.tempo * float(np.sum(excess**2)), path_velocity_transpose(d_speed, times)

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        value, d_q = self.value_of_path(context.q, context.times)
        if not context.with_gradient or not self.weights.tempo:
            return value, _ZERO3
        return value, np.einsum("ni,nij->j", d_q, context.dq)


PenaltyOf = Callable[
    [CollaborativeDemo, np.ndarray], "tuple[Penalty, PartnerGeometry | None] | None"
]


@dataclass
class ClearanceTerm:
    """α_clear · Σ_n Σ_pairs max(0, margin − d)²: the links (capsules) against cell and partner.

    ``penalty(placed, q)`` is the batched clearance penalty at the IK answers q and
    the placed partner it was computed against, or None where clearance is not weighed.
    """

    weights: CostWeights
    penalty: PenaltyOf
    name: str = "clearance"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        found = self.penalty(context.placed, context.q)
        if found is None:
            return 0.0, _ZERO3
        alpha = self.weights.clearance
        penalty, partner = found
        value = alpha * float(penalty.value)
        if not context.with_gradient:
            return value, _ZERO3
        origin = context.origin
        # Through the IK answers (d/dq · dq/dθ) and the placed partner.
        grad = alpha * np.einsum("ni,nij->j", penalty.d_dq, context.dq)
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
        return value, grad
