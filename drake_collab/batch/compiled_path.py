"""The smooth path IK's Levenberg–Marquardt loop compiled (numba): every frame at once.

The same algorithm, step for step, as the numpy loop of
:func:`drake_collab.batch.smooth.solve_smooth_path` (kept as the reference the tests
compare it with): F = Σ_n f_n(q_n) + w_s Σ‖q_{n+1} − q_n‖² + w_h Σ max(0, |Δq| − s)²,
the per-frame soft-IK objective's gradient and Gauss–Newton matrix
(:mod:`drake_collab.batch.compiled`'s kernels), one damping λ for the path, frozen
joints at a limit, the box trust region, the clip into the limits, the stopping
tests. The block-tridiagonal system ½∇²F + λI is solved by block Cholesky where the
numpy loop calls LAPACK's banded Cholesky (``solveh_banded``): the same step to
rounding, and the same rejection where the matrix (Gauss–Newton blocks and a path
Laplacian, positive semi-definite, plus λ) is not positive definite in floating point.
(λ has no floor here, unlike the per-frame loop's: with no rest-posture weight it can
underflow, and the factorisation then fails until the rejections raise it again.)

Why compiled: on a short tool path the numpy loop's work is the overhead of ~100
small array operations an iteration (measured: 1.2 ms an iteration for 2 frames, ~50
iterations a solve, 17.6 of 20.8 s of a 2-waypoint B* placement). Units: q [rad or m],
positions [m].
"""

from __future__ import annotations

import numpy as np
from numba import njit

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.compiled import (
    _DAMPING_MAX,
    _arg,
    _cholesky,
    _derivatives,
    _forward,
    _jacobian,
    _kernel_args,
    _lower_solve,
    _objective,
    _upper_solve,
    one_joint_chain,
)
from drake_collab.batch.objective import _Weights

__all__ = ["smooth_path_compiled"]

Array = np.ndarray


@njit(cache=True)
def _model(chain: tuple[Array, ...], revolute: Array, Q: Array, p_t: Array, R_t: Array,
           has_R: bool, rest: Array, weights: tuple[float, float, float],
           coupling: tuple[float, float, float], G: Array, H: Array, W: Array,
           work: tuple[Array, ...]) -> float:  # fmt: skip
    """F at Q (N, n), with ½∇F in G (N, n), the frames' Gauss–Newton blocks in H
    (N, n, n) and the segment weights of the path Laplacian in W (N − 1, n)."""
    M0, M1, M2, M3, T_base, axes, _, _ = chain
    wp, wo, wr = weights
    smoothness, step_bound, step_weight = coupling
    T, Tn, Tj, Jw, Jv, X, AJ, AtJ, A, e, S, Hgn, q, pt, Rt, qr, g = work
    N, n = Q.shape
    F = 0.0
    for k in range(N):
        q[:] = Q[k]
        qr[:] = rest[k]
        for r in range(3):
            pt[r] = p_t[r, k]
            if has_R:
                for c in range(3):
                    Rt[r, c] = R_t[r, c, k]
        _forward(M0, M1, M2, M3, T_base, q, T, Tn, Tj)
        f, _ = _objective(q, pt, Rt, has_R, qr, wp, wo, wr, 0.0, 0.0, T, A, e)
        _jacobian(axes, revolute, T, Tj, Jw, Jv)
        _derivatives(q, qr, has_R, wp, wo, wr, e, A, Jw, Jv, X, AJ, AtJ, g, H[k], S, Hgn)
        G[k] = g
        F += f
    coupled = 0.0
    for k in range(N - 1):
        for j in range(n):
            d = Q[k + 1, j] - Q[k, j]
            coupled += smoothness * d * d
            pull = smoothness * d
            weight = smoothness
            if step_bound >= 0.0 and step_weight > 0.0:
                over = max(abs(d) - step_bound, 0.0)
                coupled += step_weight * over * over
                pull += step_weight * over * (1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0))
                if over > 0.0:
                    weight += step_weight
            W[k, j] = weight
            G[k + 1, j] += pull
            G[k, j] -= pull
    return F + coupled


@njit(cache=True)
def _diagonal_block(blocks: Array, W: Array, frozen: Array, k: int, D: Array) -> None:
    """Block k of the numpy loop's ``_banded``: the free rows and columns of blocks[k],
    plus the segment weights' degree on a free joint's diagonal (1 on a frozen one's)."""
    N, n = frozen.shape
    for i in range(n):
        for j in range(n):
            D[i, j] = blocks[k, i, j] if not frozen[k, i] and not frozen[k, j] else 0.0
        if frozen[k, i]:
            D[i, i] += 1.0
        else:
            degree = 0.0
            if k < N - 1:
                degree += W[k, i]
            if k > 0:
                degree += W[k - 1, i]
            D[i, i] += degree


@njit(cache=True)
def _factor(blocks: Array, W: Array, frozen: Array, Ls: Array, K: Array, D: Array,
            t: Array, col: Array) -> bool:  # fmt: skip
    """Block Cholesky of the block-tridiagonal system: L_kk L_kkᵀ = D_k − K_{k−1}
    K_{k−1}ᵀ and K_k = B_k L_kk⁻ᵀ, B_k = diag(−W_k) (zero where either joint is
    frozen) the block beside the diagonal. False: not positive definite."""
    N, n = frozen.shape
    for k in range(N):
        _diagonal_block(blocks, W, frozen, k, D)
        if k > 0:
            for i in range(n):
                for j in range(n):
                    acc = 0.0
                    for r in range(n):
                        acc += K[k - 1, i, r] * K[k - 1, j, r]
                    D[i, j] -= acc
        if not _cholesky(D, Ls[k]):
            return False
        if k < N - 1:
            # Row i of K_k is link_i times row i of L_kk⁻ᵀ, i.e. (L_kk⁻¹ e_i)ᵀ.
            for i in range(n):
                link = -W[k, i] if not frozen[k, i] and not frozen[k + 1, i] else 0.0
                col[:] = 0.0
                col[i] = 1.0
                _lower_solve(Ls[k], col, t)
                for r in range(n):
                    K[k, i, r] = link * t[r]
    return True


@njit(cache=True)
def _substitute(Ls: Array, K: Array, b: Array, x: Array, z: Array, col: Array) -> bool:
    """x = A⁻¹ b from the factor: L z = b, then Lᵀ x = z. False: not finite."""
    N, n = b.shape
    for k in range(N):
        for i in range(n):
            v = b[k, i]
            if k > 0:
                for r in range(n):
                    v -= K[k - 1, i, r] * z[k - 1, r]
            col[i] = v
        _lower_solve(Ls[k], col, z[k])
    for k in range(N - 1, -1, -1):
        for i in range(n):
            v = z[k, i]
            if k < N - 1:
                for r in range(n):
                    v -= K[k, r, i] * x[k + 1, r]
            col[i] = v
        _upper_solve(Ls[k], col, x[k])
    return bool(np.all(np.isfinite(x)))


@njit(cache=True)
def _free_gradient(Q: Array, G: Array, lo: Array, hi: Array, frozen: Array,
                   rhs: Array) -> bool:  # fmt: skip
    """Joints at a limit whose gradient pushes outwards frozen; rhs = −G on the free
    ones (0 on the frozen). False: no free gradient left (converged)."""
    N, n = Q.shape
    any_free = False
    for k in range(N):
        for j in range(n):
            frozen[k, j] = (Q[k, j] <= lo[j] and G[k, j] > 0.0) or (
                Q[k, j] >= hi[j] and G[k, j] < 0.0
            )
            rhs[k, j] = 0.0 if frozen[k, j] else -G[k, j]
            if rhs[k, j] != 0.0:
                any_free = True
    return any_free


@njit(cache=True)
def _trial(Q: Array, step: Array, lo: Array, hi: Array, max_step: float, Qt: Array) -> float:
    """Qt = Q + step inside the box trust region (``max_step`` > 0) and clipped into
    the limits, ``step`` the step taken; returns its largest component."""
    N, n = Q.shape
    largest = np.abs(step).max()
    if max_step > 0.0:
        step *= min(1.0, max_step / max(largest, 1e-300))
    largest = 0.0
    for k in range(N):
        for j in range(n):
            Qt[k, j] = min(max(Q[k, j] + step[k, j], lo[j]), hi[j])
            step[k, j] = Qt[k, j] - Q[k, j]
            largest = max(largest, abs(step[k, j]))
    return largest


@njit(cache=True)
def _predicted(G: Array, H: Array, W: Array, step: Array) -> float:
    """−(2 Gᵀδ + δᵀ H δ + Σ W (Δδ)²): the undamped model's decrease for the step δ."""
    N, n = step.shape
    quadratic = 0.0
    for k in range(N):
        for i in range(n):
            row = 0.0
            for j in range(n):
                row += H[k, i, j] * step[k, j]
            quadratic += 2.0 * G[k, i] * step[k, i] + step[k, i] * row
    for k in range(N - 1):
        for j in range(n):
            d = step[k + 1, j] - step[k, j]
            quadratic += W[k, j] * d * d
    return -quadratic


@njit(cache=True)
def _solve_path(chain: tuple[Array, ...], revolute: Array, p_t: Array, R_t: Array,
                has_R: bool, Q: Array, rest: Array, weights: tuple[float, float, float],
                coupling: tuple[float, float, float],
                settings: tuple[int, float, float, float]) -> tuple[int, bool]:  # fmt: skip
    """The loop of solve_smooth_path on Q (N, n), in place; returns (iterations, converged)."""
    lo, hi = chain[6], chain[7]
    max_iterations, tolerance, damping, max_step = settings
    N, n = Q.shape
    work = (np.empty((3, 4)), np.empty((3, 4)), np.empty((n, 3, 4)), np.empty((n, 3)),
            np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)),
            np.empty((3, 3)), np.empty(3), np.empty((n, n)), np.empty((n, n)), np.empty(n),
            np.empty(3), np.zeros((3, 3)), np.empty(n), np.empty(n))  # fmt: skip
    G, H, W = np.empty((N, n)), np.empty((N, n, n)), np.zeros((max(N - 1, 1), n))
    Gt, Ht, Wt = np.empty((N, n)), np.empty((N, n, n)), np.zeros((max(N - 1, 1), n))
    frozen = np.zeros((N, n), dtype=np.bool_)
    blocks, Ls, K = np.empty((N, n, n)), np.zeros((N, n, n)), np.zeros((max(N - 1, 1), n, n))
    D, z, t, col = np.empty((n, n)), np.empty((N, n)), np.empty(n), np.empty(n)
    rhs, step, Qt = np.empty((N, n)), np.empty((N, n)), np.empty((N, n))
    F = _model(chain, revolute, Q, p_t, R_t, has_R, rest, weights, coupling, G, H, W, work)
    lam, nu = damping, 2.0
    undamped_level = max(weights[2], 1e-9)
    iterations = 0
    for _ in range(max_iterations):
        if not _free_gradient(Q, G, lo, hi, frozen, rhs):
            return iterations, True
        blocks[:, :, :] = H
        for i in range(n):
            blocks[:, i, i] += lam
        iterations += 1
        solved = _factor(blocks, W, frozen, Ls, K, D, t, col) and _substitute(
            Ls, K, rhs, step, z, col
        )
        small = False
        if solved:
            largest = _trial(Q, step, lo, hi, max_step, Qt)
            predicted = _predicted(G, H, W, step)
            small = largest <= tolerance and lam <= undamped_level
            F_trial = _model(chain, revolute, Qt, p_t, R_t, has_R, rest, weights, coupling,
                             Gt, Ht, Wt, work)  # fmt: skip
            if F_trial < F and predicted > 0.0:
                rho = (F - F_trial) / predicted
                Q[:, :], G[:, :], H[:, :, :], W[:, :] = Qt, Gt, Ht, Wt
                F = F_trial
                lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                nu = 2.0
                if small:
                    return iterations, True
                continue
        # Rejected, or not positive definite in floating point (a singular Gauss–Newton
        # block and a vanishing damping, e.g. with no rest-posture weight): more damping.
        lam *= nu
        nu *= 2.0
        if lam > _DAMPING_MAX:
            return iterations, False
        if small:
            return iterations, True
    return iterations, False


def smooth_path_compiled(
    chain: KinematicChain,
    p_t: np.ndarray,
    R_t: np.ndarray | None,
    Q: np.ndarray,
    rest: np.ndarray,
    w: _Weights,
    *,
    smoothness: float,
    step_bound: float | None,
    step_weight: float,
    max_iterations: int,
    tolerance: float,
    damping: float,
    max_step: float | None,
) -> tuple[np.ndarray, int, bool]:
    """The compiled loop of :func:`~drake_collab.batch.smooth.solve_smooth_path`.

    Args:
        chain: the robot's chain.
        p_t: (3, N) target positions [m]; R_t: (3, 3, N) target rotations, or None.
        Q: (N, n) the start, inside the limits; rest: (N, n) the regulariser's postures.
        w: the soft-IK weights; smoothness, step_bound, step_weight, max_iterations,
            tolerance, damping, max_step: as for ``solve_smooth_path``.

    Returns:
        (Q (N, n) [rad or m], iterations, converged).
    """
    kinematics, R, weights = _kernel_args(chain, R_t, w)
    Q = _arg(np.array(Q, dtype=float))
    coupling = (float(smoothness), -1.0 if step_bound is None else float(step_bound),
                float(step_weight))  # fmt: skip
    settings = (int(max_iterations), float(tolerance), float(damping),
                0.0 if max_step is None else float(max_step))  # fmt: skip
    iterations, converged = _solve_path(
        kinematics, _arg(chain.revolute, np.bool_), _arg(p_t), R, R_t is not None, Q,
        _arg(rest), weights, coupling, settings,
    )  # fmt: skip
    return Q, int(iterations), bool(converged)


def warm_up_path() -> None:
    """Compile the loop (or load it from numba's cache) in this process now, as
    :func:`drake_collab.batch.compiled.warm_up` does for the per-frame loop."""
    one = one_joint_chain()
    targets = np.array([[0.1, 0.1], [0.0, 0.0], [0.0, 0.0]])
    rotations = np.repeat(np.eye(3)[..., None], 2, axis=2)
    start = np.zeros((2, 1))
    for R in (rotations, None):
        smooth_path_compiled(one, targets, R, start, start, _Weights(1.0, 1.0, 1e-4),
                             smoothness=0.1, step_bound=0.2, step_weight=1e3,
                             max_iterations=2, tolerance=1e-9, damping=1e-6,
                             max_step=0.3)  # fmt: skip
