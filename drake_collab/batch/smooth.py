"""Soft IK of a whole path at once, its frames coupled: :func:`solve_smooth_path`.

The per-frame soft IK (:func:`~drake_collab.batch.solve_batch`) settles a redundant
arm's self-motion by the rest-posture term alone, frame by frame, so consecutive
frames can sit far apart in joint space although both reach their targets (0.5–3 rad
on random 64-waypoint tool paths whose own joint path moves ≤ 0.2 rad a step). Here
the frames are solved together::

    F(q_1 … q_N) = Σ_n f_n(q_n) + w_s Σ_n ‖q_{n+1} − q_n‖²
                   + w_h Σ_nj max(0, |q_{n+1,j} − q_nj| − s)²,   limits ≤ q_n ≤ limits,

f_n the per-frame soft-IK objective (targets, rest posture; :mod:`.objective`), w_s
the smoothness [1/rad²] and the optional hinge on every joint's step beyond s [rad]
(a bound on |Δq| such as B*'s 0.2 rad). ½∇²F is block tridiagonal (the per-frame
Hessians on the diagonal, diagonal blocks of segment weights beside it): a banded
system of bandwidth n, one block Cholesky a step in the compiled loop
(:mod:`.compiled_path`, the default) and one LAPACK call in the numpy reference loop.
The answer's derivatives with respect to the targets follow from the same system
(:class:`PathCoupling`): the per-frame sensitivities, coupled.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import scipy.linalg

from drake_collab.batch._checks import as_batch
from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.compiled import _DAMPING_MAX
from drake_collab.batch.compiled_path import smooth_path_compiled
from drake_collab.batch.objective import _evaluate, _rotation_angles, _Weights
from drake_collab.batch.sensitivities import (
    _on_free_joints,
    _sensitivities,
    _sensitivity_system,
    active_bounds,
)
from drake_collab.batch.solve import BatchIkResult
from drake_collab.drake.ik import check_path
from drake_collab.exceptions import InvalidInputError
from drake_collab.geometry.rotations import quaternion_to_matrix
from drake_collab.schema.solvers import IkConfig

__all__ = ["PathCoupling", "solve_smooth_path"]


def _path_terms(
    Q: np.ndarray, smoothness: float, step_bound: float | None, step_weight: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """The coupling terms of F at Q (N, n): their value, ½∇ (N, n), and the segment weights
    (N − 1, n) of their ½∇² (a weighted path Laplacian per joint).

    w_s Σ‖q_{n+1} − q_n‖² + w_h Σ_nj max(0, |q_{n+1,j} − q_nj| − s)²: the hinge's
    Hessian is w_h on the segments beyond s (exact away from the kink at s).
    """
    d = np.diff(Q, axis=0)  # q_{n+1} − q_n
    value = smoothness * float(np.sum(d * d))
    pull = smoothness * d  # ½∂/∂q_{n+1} of the segment terms
    weights = np.full(d.shape, float(smoothness))
    if step_bound is not None and step_weight > 0:
        over = np.maximum(np.abs(d) - step_bound, 0.0)
        value += step_weight * float(np.sum(over * over))
        pull = pull + step_weight * over * np.sign(d)
        weights = weights + step_weight * (over > 0)
    grad = np.zeros_like(Q)
    grad[1:] += pull
    grad[:-1] -= pull
    return value, grad, weights


def _banded(blocks: np.ndarray, weights: np.ndarray, frozen: np.ndarray) -> np.ndarray:
    """blockdiag(blocks) + the weighted path Laplacian, in LAPACK's general band storage
    (bandwidth n each side).

    ``blocks`` (N, n, n) symmetric; ``weights`` (N − 1, n) each segment's weight per
    joint; ``frozen`` (N, n): identity rows and columns.
    """
    N, n, _ = blocks.shape
    free = ~frozen
    D = blocks * (free[:, :, None] & free[:, None, :])
    degree = np.zeros((N, n))
    degree[:-1] += weights
    degree[1:] += weights
    idx = np.arange(n)
    D[:, idx, idx] += np.where(free, degree, 1.0)
    ab = np.zeros((2 * n + 1, N * n))
    a, b = np.meshgrid(idx, idx, indexing="ij")
    cols = n * np.arange(N)[:, None, None] + b[None]
    ab[(n + a - b)[None].repeat(N, 0), cols] = D
    if N > 1:
        # The −w blocks beside the diagonal (zero where either joint is frozen).
        link = np.where(free[:-1] & free[1:], -weights, 0.0)  # (N − 1, n)
        rows = n * np.arange(N - 1)[:, None] + idx[None]
        ab[0, (rows + n).ravel()] = link.ravel()  # upper: A[i, i + n]
        ab[2 * n, rows.ravel()] = link.ravel()  # lower: A[i + n, i]
    return ab


@dataclass
class PathCoupling:
    """How the frames of a smooth path answer move together when their targets move.

    Each frame's own sensitivity dq_n/dy_n (``BatchIkResult.dq_dp``, ``dq_domega``)
    is what the frame alone would do, H_n⁻¹ (−∂g_n/∂y_n); the coupled answer is
    dQ/dy = (blockdiag H_n + L_w)⁻¹ blockdiag(H_n) · (per-frame dq), L_w the path
    Laplacian of the segment weights (w_s, plus w_h on the steps beyond the bound):
    one banded solve. Frozen joints (at a bound, pushed outwards) stay put.

    Attributes:
        blocks: (N, n, n) the per-frame exact Hessians ½∇²f_n, frozen rows masked.
        band: the coupled Hessian in LAPACK band storage (bandwidth n).
        frozen: (N, n) joints held at a bound.
    """

    blocks: np.ndarray
    band: np.ndarray
    frozen: np.ndarray

    def apply(self, dq: np.ndarray) -> np.ndarray:
        """(N, n, k) per-frame derivatives (any k columns) → the coupled ones."""
        N, n, _ = self.blocks.shape
        dq = np.asarray(dq, dtype=float)
        rhs = np.einsum("nij,njk->nik", self.blocks, dq)
        rhs[self.frozen] = 0.0
        k = rhs.shape[2]
        x = scipy.linalg.solve_banded((n, n), self.band, rhs.reshape(N * n, k))
        return x.reshape(N, n, k)


def _numpy_loop(
    model: Callable[[np.ndarray], tuple[float, np.ndarray, np.ndarray, np.ndarray]],
    chain: KinematicChain,
    Q: np.ndarray,
    w: _Weights,
    max_iterations: int,
    tolerance: float,
    damping: float,
    max_step: float | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool]:
    """The reference loop of :func:`solve_smooth_path` (what the compiled one does, step
    for step): (Q, ½∇F and the segment weights at Q, iterations, converged)."""
    N, n = Q.shape
    lo, hi = chain.lower_limits, chain.upper_limits
    F, G, H, W = model(Q)
    lam, nu = float(damping), 2.0
    iterations = 0
    converged = False
    for _ in range(int(max_iterations)):
        frozen = active_bounds(chain, Q.T, G.T).T
        g_free = np.where(frozen, 0.0, G)
        if not g_free.any():
            converged = True
            break
        blocks = H.copy()
        blocks[:, np.arange(n), np.arange(n)] += lam
        band = _banded(blocks, W, frozen)
        iterations += 1
        try:
            # Symmetric: the upper half of the band storage, by Cholesky (as compiled).
            step = scipy.linalg.solveh_banded(band[: n + 1], -g_free.ravel()).reshape(N, n)
        except np.linalg.LinAlgError:
            step = None  # not positive definite in floating point: a rejected step
        small = False
        if step is not None and np.all(np.isfinite(step)):
            if max_step is not None:
                step *= min(1.0, max_step / max(np.abs(step).max(), 1e-300))
            Q_trial = np.clip(Q + step, lo, hi)
            step = Q_trial - Q
            predicted = -(2.0 * np.sum(G * step) + np.sum(step * np.einsum("nij,nj->ni", H, step))
                          + np.sum(W * np.diff(step, axis=0) ** 2))  # fmt: skip
            small = np.abs(step).max() <= tolerance and lam <= max(w.rest, 1e-9)
            F_trial, G_trial, H_trial, W_trial = model(Q_trial)
            if F_trial < F and predicted > 0:
                rho = (F - F_trial) / predicted
                Q, F, G, H, W = Q_trial, F_trial, G_trial, H_trial, W_trial
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                if small:
                    converged = True
                    break
                continue
        lam *= nu
        nu *= 2.0
        if lam > _DAMPING_MAX:
            break
        if small:
            converged = True
            break
    return Q, G, W, iterations, converged


def solve_smooth_path(
    chain: KinematicChain,
    positions: npt.ArrayLike,
    quaternions: npt.ArrayLike | None = None,
    *,
    q0: npt.ArrayLike,
    smoothness: float,
    step_bound: float | None = None,
    step_weight: float = 1.0e3,
    config: IkConfig | None = None,
    q_rest: npt.ArrayLike | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-6,
    damping: float = 1e-6,
    max_step: float | None = 0.3,
    sensitivities: bool = False,
    compiled: bool = True,
) -> BatchIkResult:
    """Soft IK of every frame of a path, coupled by w_s Σ‖q_{n+1} − q_n‖².

    Projected Levenberg–Marquardt on the whole path (Gauss–Newton matrices, which
    are positive definite, with one damping λ; steps clipped into the joint limits,
    joints at a bound pushed outwards frozen; a box trust region ``max_step``). From
    ``q0``, typically the per-frame answers of :func:`~drake_collab.batch.solve_path_batch`,
    whose branch it keeps.

    Args:
        chain: the robot's chain.
        positions: (N, 3) targets p_WE [m]; quaternions: (N, 4) (w, x, y, z) or None.
        q0: (N, n) the starting joint path [rad or m].
        smoothness: w_s ≥ 0 [objective / rad²]; 0 (and no ``step_bound``) gives back
            the per-frame problem.
        step_bound: s [rad or m]: a hinge w_h Σ max(0, |q_{n+1,j} − q_nj| − s)² on every
            joint's step between frames (None: none).
        step_weight: w_h [objective / rad²].
        config: the soft-IK weights and success tolerances (default ``IkConfig(mode="soft")``).
        q_rest: (n,) or (N, n) the rest posture of the regulariser (default: the chain's).
        max_iterations: LM steps at most.
        tolerance: stop when a nearly undamped step moves no joint more than this [rad or m].
        damping: initial λ [objective / rad²].
        max_step: largest change of a joint in one step [rad or m]; None: no trust region.
        sensitivities: also fill the per-frame ``dq_dp``, ``dq_domega``, ``jacobian``
            and the :class:`PathCoupling` (``coupling``) that couples them.
        compiled: the loop compiled (default, :mod:`drake_collab.batch.compiled_path`)
            or in numpy (the reference it is tested against).

    Returns:
        the answers (``objective``: each frame's own f_n; ``iterations``: the path's
        steps, on every frame).
    """
    points, quats = check_path(positions, quaternions)
    config = (config or IkConfig(mode="soft")).validate()
    N, n = points.shape[0], chain.num_joints
    if not (np.isfinite(smoothness) and smoothness >= 0):
        raise InvalidInputError(
            f"smoothness must be a finite number >= 0 [1/rad²], got {smoothness!r}"
        )
    for name, value, least in (("max_step", max_step, 0.0), ("step_bound", step_bound, 0.0)):
        if value is not None and not (value > least and not np.isnan(value)):
            raise InvalidInputError(f"{name} must be > 0 [rad or m] or None, got {value!r}")
    if not (np.isfinite(step_weight) and step_weight >= 0):
        raise InvalidInputError(f"step_weight must be finite and >= 0, got {step_weight!r}")
    if not (np.isfinite(damping) and damping > 0):
        raise InvalidInputError(f"damping must be finite and > 0, got {damping!r}")
    Q = np.clip(as_batch(q0, N, n, "q0"), chain.lower_limits, chain.upper_limits).copy()
    rest = as_batch(chain.rest_posture if q_rest is None else q_rest, N, n, "q_rest")
    w = _Weights.from_config(config)
    # As solve_batch: position_only drops the orientation (not optimised, not tested);
    # a zero orientation weight only leaves it out of the objective.
    R_t = quaternion_to_matrix(quats) if quats is not None and not config.position_only else None
    use_R = R_t is not None and config.orientation_weight > 0
    p_T = np.ascontiguousarray(points.T)
    R_obj = np.ascontiguousarray(R_t.transpose(1, 2, 0)) if use_R and R_t is not None else None
    rest_T = np.ascontiguousarray(rest.T)

    def model(Qm: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        state = _evaluate(chain, np.ascontiguousarray(Qm.T), p_T, R_obj, rest_T, w, True)
        assert state.g is not None and state.H is not None
        coupled, grad, weights = _path_terms(Qm, smoothness, step_bound, step_weight)
        return float(state.f.sum()) + coupled, state.g.T + grad, state.H.transpose(2, 0, 1), weights

    if compiled:
        Q, iterations, converged = smooth_path_compiled(
            chain, p_T, R_obj, Q, rest, w, smoothness=smoothness, step_bound=step_bound,
            step_weight=step_weight, max_iterations=max_iterations, tolerance=tolerance,
            damping=damping, max_step=max_step,
        )  # fmt: skip
        if sensitivities:
            _, G, _, W = model(Q)  # (the loop's own, at its answer)
    else:
        Q, G, W, iterations, converged = _numpy_loop(
            model, chain, Q, w, max_iterations, tolerance, damping, max_step
        )
    qT = np.ascontiguousarray(Q.T)
    f_frames = _evaluate(chain, qT, p_T, R_obj, rest_T, w, False).f
    R, p, _, _ = chain._kinematics(qT, jacobian=False)
    e = p - p_T
    success = np.all(np.abs(e) <= config.position_tolerance, axis=0)
    if R_t is None:
        angle = np.full(N, np.nan)
    else:
        angle = _rotation_angles(R, np.ascontiguousarray(R_t.transpose(1, 2, 0)))
        success &= angle <= config.orientation_tolerance
    coupling = None
    sens = None
    if sensitivities:
        # The active set of the coupled problem: its gradient, not each frame's own.
        frozen = active_bounds(chain, qT, G.T)
        system = _sensitivity_system(chain, qT, p_T, R_obj, rest_T, w)
        sens = _sensitivities(chain, qT, system, frozen=frozen)
        masked, _ = _on_free_joints(system, frozen)
        coupling = PathCoupling(
            blocks=masked.transpose(2, 0, 1),
            band=_banded(system.hessian.transpose(2, 0, 1), W, frozen.T),
            frozen=frozen.T.copy(),
        )
    return BatchIkResult(
        q=Q,
        objective=f_frames,
        position_error=np.sqrt((e * e).sum(axis=0)),
        orientation_error=angle,
        reached_positions=np.ascontiguousarray(p.T),
        reached_rotations=np.ascontiguousarray(R.transpose(2, 0, 1)),
        success=success,
        converged=np.full(N, converged),
        iterations=np.full(N, iterations),
        restarts=np.zeros(N, dtype=int),
        dq_dp=None if sens is None else sens.dq_dp,
        dq_domega=None if sens is None else sens.dq_domega,
        jacobian=None if sens is None else sens.jacobian,
        coupling=coupling,
    )
