"""Derivatives of the batched soft-IK optimum with respect to its target (implicit
differentiation of its stationarity condition)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from drake_collab.batch._checks import as_batch, check_targets
from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.objective import _evaluate, _Weights
from drake_collab.exceptions import InvalidInputError
from drake_collab.schema.solvers import IkConfig

__all__ = ["IkSensitivities", "ik_sensitivities"]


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


@dataclass
class _System:
    """The implicit-differentiation system of the soft-IK optimum at q (batch-last)."""

    g: np.ndarray  # (n, B) ½∇_q f
    hessian: np.ndarray  # (n, n, B) the exact ½∇²_q f
    rhs: np.ndarray  # (n, 6, B) −∂(½∇_q f)/∂y for y = (δp*, δω*)
    J_w: np.ndarray  # (n, 3, B)
    J_v: np.ndarray  # (n, 3, B)


def _sensitivity_system(
    chain: KinematicChain,
    qT: np.ndarray,
    p_T: np.ndarray,
    R_obj: np.ndarray | None,
    rest_T: np.ndarray,
    w: _Weights,
) -> _System:
    """½∇f, ½∇²f and −∂(½∇f)/∂y at q (n, B), batch-last inputs (R_obj None: position
    only); see :func:`_sensitivities` for the formulas."""
    n, B = qT.shape
    state = _evaluate(chain, qT, p_T, R_obj, rest_T, w, True)
    J_w, J_v = state.J_w, state.J_v
    assert J_w is not None and J_v is not None and state.g is not None
    assert state.H is not None and state.S is not None
    rhs = np.zeros((n, 6, B))
    rhs[:, :3] = w.position * J_v
    if R_obj is not None:
        assert state.A is not None  # an orientation was optimised
        trace = np.einsum("iib->b", state.A)
        rhs[:, 3:] = (0.5 * w.orientation) * (trace * J_w - np.einsum("ikb,nkb->nib", state.A, J_w))
    return _System(g=state.g, hessian=state.H + state.S, rhs=rhs, J_w=J_w, J_v=J_v)


def active_bounds(chain: KinematicChain, qT: np.ndarray, g: np.ndarray) -> np.ndarray:
    """(n, B) joints at a limit whose gradient ``g`` (n, B) pushes outwards: frozen."""
    lo, hi = chain.lower_limits[:, None], chain.upper_limits[:, None]
    return ((qT <= lo) & (g > 0)) | ((qT >= hi) & (g < 0))


def _on_free_joints(system: _System, frozen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(½∇²f, −∂(½∇f)/∂y) with the joints ``frozen`` (n, B) at a bound held: identity
    rows and columns, zero right-hand sides, so their δq is exactly 0 (copies)."""
    Hx, rhs = system.hessian.copy(), system.rhs.copy()
    if frozen.any():
        n = Hx.shape[0]
        free = ~frozen
        Hx *= free[:, None] & free[None, :]
        Hx[np.arange(n), np.arange(n)] += frozen.astype(float)
        rhs *= free[:, None]
    return Hx, rhs


def _sensitivities(
    chain: KinematicChain,
    qT: np.ndarray,
    system: _System,
    frozen: np.ndarray | None = None,
) -> IkSensitivities:
    """The kernel of :func:`ik_sensitivities`: ∂q*/∂y at q (n, B) from its ``system``
    (:func:`_sensitivity_system`; R_obj None there: position only).

    With g = ½∇_q f and ½∇²_q f = H + S (the exact Hessian of :func:`_evaluate`):

        −∂g/∂p* = w_p J_vᵀ,
        −∂g/∂ω  = ½ w_o J_ωᵀ (tr A · I − Aᵀ)      (R* → exp([ω]×) R*, A = R R*ᵀ),

    since e = p − p* and δs = −½ (tr A · I − Aᵀ) δω for s = vee(A − Aᵀ)/2.
    Then ∂q*/∂y = (H + S)⁻¹ (−∂g/∂y) on the free joints, one stacked solve
    with the six right-hand sides. ``frozen`` (n, B): the joints held at a
    bound (default: the solver's active set, those whose own gradient pushes
    outwards).
    """
    if frozen is None:
        frozen = active_bounds(chain, qT, system.g)
    Hx, rhs = _on_free_joints(system, frozen)
    J_w, J_v = system.J_w, system.J_v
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
    q: npt.ArrayLike,
    p_targets: npt.ArrayLike,
    R_targets: npt.ArrayLike | None = None,
    *,
    config: IkConfig | None = None,
    q_rest: npt.ArrayLike | None = None,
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
    p_t, R_t = check_targets(p_targets, R_targets)
    B, n = p_t.shape[0], chain.num_joints
    if q.shape[0] != B:
        raise InvalidInputError(f"q has {q.shape[0]} frames but p_targets has {B}")
    if not np.all(np.isfinite(q)):
        raise InvalidInputError("q contains NaN or infinite values")
    q_rest = as_batch(chain.rest_posture if q_rest is None else q_rest, B, n, "q_rest")
    if config.position_only or config.orientation_weight == 0:
        R_t = None
    qT = np.ascontiguousarray(q.T)
    system = _sensitivity_system(
        chain,
        qT,
        np.ascontiguousarray(p_t.T),
        None if R_t is None else np.ascontiguousarray(R_t.transpose(1, 2, 0)),
        np.ascontiguousarray(q_rest.T),
        _Weights.from_config(config),
    )
    return _sensitivities(chain, qT, system)
