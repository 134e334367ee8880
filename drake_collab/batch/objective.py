"""The soft-IK objective of the batched solver, its gradient and its Hessian.

f(q) = w_p ‖p_WE(q) − p*‖² + 2 w_o (1 − cos θ(q)) + w_r ‖q − q_rest‖², exactly
the cost of Drake's soft IK (:func:`drake_collab.solve_ik` in soft mode).
Everything here works batch-last: q (n, B), p (3, B), R (3, 3, B).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_collab.batch.chain import KinematicChain, _cross
from drake_collab.geometry.rotations import matrix_angle
from drake_collab.schema.solvers import IkConfig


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


def _evaluate(
    chain: KinematicChain,
    qT: np.ndarray,
    p_t: np.ndarray,
    R_t: np.ndarray | None,
    q_rest: np.ndarray,
    w: _Weights,
    derivatives: bool,
    tolerances: tuple[float, float] | None = None,
) -> _State:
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
    assert J_w is not None and J_v is not None  # computed with the derivatives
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
    return matrix_angle(np.moveaxis(A, -1, 0))
