"""The robot's serial chain read from its plant, with batched forward kinematics and Jacobians.

Units: metres, radians; rotation matrices R_WE map E coordinates to world.
Internally arrays are batch-last ((3, B), (3, 3, B), ...), so every numpy
operation is a long contiguous loop over the frames; the public methods are
batch-first.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint

from drake_collab.drake.robot import Robot, check_robot
from drake_collab.exceptions import InvalidInputError, RobotModelError
from drake_collab.geometry.transforms import rigid_transform

__all__ = ["KinematicChain"]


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
        revolute: npt.ArrayLike,
        axes: npt.ArrayLike,
        R_base: npt.ArrayLike,
        p_base: npt.ArrayLike,
        R_links: npt.ArrayLike,
        p_links: npt.ArrayLike,
        lower_limits: npt.ArrayLike,
        upper_limits: npt.ArrayLike,
        rest_posture: npt.ArrayLike,
        joint_names: Sequence[str] | None = None,
    ) -> None:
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
        self.joint_names = (
            list(joint_names) if joint_names is not None else [f"joint_{i + 1}" for i in range(n)]
        )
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
    def from_robot(
        cls, robot: Robot, *, tool_offset: RigidTransform | None = None
    ) -> KinematicChain:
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
        robot = check_robot(robot)
        plant, context = robot.plant, robot.plant.CreateDefaultContext()
        context.SetTimeStateAndParametersFrom(robot.context)
        joints = list(robot.joints)
        revolute: list[bool] = []
        axes: list[Any] = []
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
        # (Any: pydrake's stubs type its arrays in their own way.)
        R_links: list[Any] = []
        p_links: list[Any] = []
        outboard = [j.frame_on_parent() for j in joints[1:]] + [robot.end_effector_frame]
        for joint, frame in zip(joints, outboard, strict=True):
            X = plant.CalcRelativeTransform(context, joint.frame_on_child(), frame)
            R_links.append(X.rotation().matrix())
            p_links.append(X.translation())
        X_EH = RigidTransform() if tool_offset is None else rigid_transform(tool_offset)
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
    def _check_q(self, q: npt.ArrayLike) -> tuple[np.ndarray, bool]:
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

    def _kinematics(
        self, qT: np.ndarray, jacobian: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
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

    def forward_kinematics(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """X_WE at q (B, n) [rad or m]: (R_WE (B, 3, 3), p_WE (B, 3) [m]).

        A single posture (n,) gives (3, 3), (3,). Vectorised over the batch.
        """
        q, single = self._check_q(q)
        R, p, _, _ = self._kinematics(q.T, jacobian=False)
        R, p = R.transpose(2, 0, 1), p.T
        return (R[0], p[0]) if single else (R, p)

    def jacobian(self, q: npt.ArrayLike) -> np.ndarray:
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

    def link_frames(
        self, q: npt.ArrayLike
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World poses of every joint's child frame Mᵢ, with the joints' world axes, at q (B, n).

        Mᵢ (``joint.frame_on_child()``) is fixed on the link joint i moves, so a
        point or frame fixed on that link is X_WMᵢ times a constant. Returns
        R_WM (B, n, 3, 3), p_WM (B, n, 3) [m], the unit joint axes in world
        (B, n, 3) and a point on each axis, p_WFᵢ (B, n, 3) [m]. The velocity of a
        point P fixed on link i per unit q̇_j is axis_j × (p_WP − p_WFⱼ) for a
        revolute and axis_j for a prismatic joint j ≤ i (zero for j > i). A
        single posture (n,) drops the batch axis.
        """
        q, single = self._check_q(q)
        qT = q.T
        n, B = qT.shape
        M0, M1, M2, M3 = self._M
        s, c1 = np.sin(qT)[:, None, None], (1.0 - np.cos(qT))[:, None, None]
        M = M0 + s * M1 + c1 * M2
        if not self._all_revolute:
            M += qT[:, None, None] * M3
        # The joint motion alone, J_i(q_i) = X_FᵢMᵢ: Rodrigues about the axis, or a slide.
        a = self.axes
        K = np.zeros((n, 3, 3))
        K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -a[:, 2], a[:, 1], -a[:, 0]
        K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = a[:, 2], -a[:, 1], a[:, 0]
        K *= self.revolute[:, None, None]
        R_FM = np.eye(3)[None, :, :, None] + s * K[..., None] + c1 * (K @ K)[..., None]
        p_FM = self.axes[:, :, None] * (qT * ~self.revolute[:, None])[:, None, :]
        T = np.broadcast_to(self._T_base, (3, 4, B))
        R_WM, p_WM = np.empty((n, 3, 3, B)), np.empty((n, 3, B))
        axis_W, p_WF = np.empty((n, 3, B)), np.empty((n, 3, B))
        for i in range(n):
            R_WF = T[:, :3]
            p_WF[i] = T[:, 3]
            axis_W[i] = np.einsum("ikb,k->ib", R_WF, self.axes[i])
            R_WM[i] = np.einsum("ikb,kjb->ijb", R_WF, R_FM[i])
            p_WM[i] = p_WF[i] + np.einsum("ikb,kb->ib", R_WF, p_FM[i])
            T = np.einsum("ikb,kjb->ijb", T, M[i])
        out = (
            R_WM.transpose(3, 0, 1, 2),
            p_WM.transpose(2, 0, 1),
            axis_W.transpose(2, 0, 1),
            p_WF.transpose(2, 0, 1),
        )
        if single:
            return out[0][0], out[1][0], out[2][0], out[3][0]
        return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b along axis −2 (the xyz axis of (..., 3, B) arrays); b may broadcast."""
    ax, ay, az = a[..., 0, :], a[..., 1, :], a[..., 2, :]
    bx, by, bz = b[..., 0, :], b[..., 1, :], b[..., 2, :]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-2)
