"""The projected Levenberg–Marquardt loop compiled (numba), one frame at a time.

The same algorithm, step for step, as the numpy loop it replaces
(:func:`drake_collab.batch.levenberg_marquardt._levenberg_marquardt_numpy`, kept as
the reference the tests compare it with): the soft-IK objective of
:mod:`drake_collab.batch.objective` with its gradient, Gauss–Newton matrix and
second-order terms; per-frame damping (Nielsen), the hybrid Gauss–Newton/Newton
switch, frozen joints at a limit, the box trust region, the clip into the limits,
the stopping tests. Why compiled: the numpy loop's work at 7 joints and tens of
frames is the per-call overhead of ~100 small array operations per iteration
(measured: 1.2 ms an iteration for 40 frames); here an iteration of one frame is a
few thousand floating-point operations. Frames are independent, so solving them one
after another gives each the answers the batch gives it, to rounding.

Units: q [rad or m], positions [m]; arrays batch-last as in the numpy loop.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from numba import njit

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.objective import _Weights
from drake_collab.exceptions import InvalidInputError

__all__ = ["HESSIAN_MODES", "levenberg_marquardt_compiled", "warm_up"]

HESSIAN_MODES = {"hybrid": 0, "exact": 1, "gauss-newton": 2}

# Both loops' constants (the numpy loop imports them; numba freezes them at compile
# time). Damping bounds [objective / rad²]: the floor sits far below the rest-posture
# weight (1e-4 by default), the only curvature along the redundant arm's self-motion,
# so damping never slows that direction down once the solver is close; the ceiling
# means "no descent step exists" (stalled).
_DAMPING_MIN = 1e-12
_DAMPING_MAX = 1e10
# A step is accepted when it achieves this fraction of the predicted decrease.
_ACCEPT_RATIO = 1e-4
# Relative size below which a predicted decrease is rounding noise: the frame sits at
# a minimum to machine precision.
_NOISE = 64 * np.finfo(float).eps


Array = np.ndarray  # (the kernels' arguments: float64 or bool arrays, C order, writable)


@njit(cache=True)
def _forward(M0: Array, M1: Array, M2: Array, M3: Array, T_base: Array, q: Array,
             T: Array, Tn: Array, Tj: Array) -> None:  # fmt: skip
    """X_WE at q into T (3, 4); each joint's X_WFᵢ into Tj (n, 3, 4)."""
    T[:, :] = T_base
    for i in range(q.shape[0]):
        Tj[i] = T
        s, c1, qi = math.sin(q[i]), 1.0 - math.cos(q[i]), q[i]
        # T ← T · M_i(q_i), M_i = M0 + sin q M1 + (1 − cos q) M2 + q M3 (last row 0 0 0 1).
        for r in range(3):
            for c in range(4):
                acc = T[r, 3] if c == 3 else 0.0
                for k in range(3):
                    m = M0[i, k, c] + s * M1[i, k, c] + c1 * M2[i, k, c] + qi * M3[i, k, c]
                    acc += T[r, k] * m
                Tn[r, c] = acc
        T[:, :] = Tn


@njit(cache=True)
def _jacobian(axes: Array, revolute: Array, T: Array, Tj: Array, Jw: Array, Jv: Array) -> None:
    """World Jacobian columns: J_ω = axis_W, J_v = axis_W × (p − p_Fᵢ) (revolute), or
    J_ω = 0, J_v = axis_W (prismatic)."""
    for i in range(axes.shape[0]):
        a0 = Tj[i, 0, 0] * axes[i, 0] + Tj[i, 0, 1] * axes[i, 1] + Tj[i, 0, 2] * axes[i, 2]
        a1 = Tj[i, 1, 0] * axes[i, 0] + Tj[i, 1, 1] * axes[i, 1] + Tj[i, 1, 2] * axes[i, 2]
        a2 = Tj[i, 2, 0] * axes[i, 0] + Tj[i, 2, 1] * axes[i, 1] + Tj[i, 2, 2] * axes[i, 2]
        if revolute[i]:
            rx, ry, rz = T[0, 3] - Tj[i, 0, 3], T[1, 3] - Tj[i, 1, 3], T[2, 3] - Tj[i, 2, 3]
            Jw[i, 0], Jw[i, 1], Jw[i, 2] = a0, a1, a2
            Jv[i, 0] = a1 * rz - a2 * ry
            Jv[i, 1] = a2 * rx - a0 * rz
            Jv[i, 2] = a0 * ry - a1 * rx
        else:
            Jw[i, 0], Jw[i, 1], Jw[i, 2] = 0.0, 0.0, 0.0
            Jv[i, 0], Jv[i, 1], Jv[i, 2] = a0, a1, a2


@njit(cache=True)
def _objective(q: Array, p_t: Array, R_t: Array, has_R: bool, q_rest: Array,
               wp: float, wo: float, wr: float, tol_p: float, tol_a: float,
               T: Array, A: Array, e: Array) -> tuple[float, bool]:  # fmt: skip
    """f = w_p ‖e‖² + w_o (3 − tr A) + w_r ‖q − q_rest‖² at the pose T, with e = p − p*
    and A = R R*ᵀ filled in; and whether the pose is within the tolerances."""
    for k in range(3):
        e[k] = T[k, 3] - p_t[k]
    f = wp * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    for i in range(q.shape[0]):
        d = q[i] - q_rest[i]
        f += wr * d * d
    reached = max(abs(e[0]), abs(e[1]), abs(e[2])) <= tol_p
    if has_R:
        for i in range(3):
            for j in range(3):
                A[i, j] = T[i, 0] * R_t[j, 0] + T[i, 1] * R_t[j, 1] + T[i, 2] * R_t[j, 2]
        trace = A[0, 0] + A[1, 1] + A[2, 2]
        f += wo * (3.0 - trace)
        if reached:  # the angle as geometry.rotations.matrix_angle takes it
            sv = math.sqrt(
                (A[2, 1] - A[1, 2]) ** 2 + (A[0, 2] - A[2, 0]) ** 2 + (A[1, 0] - A[0, 1]) ** 2
            )
            reached = math.atan2(0.5 * sv, 0.5 * (trace - 1.0)) <= tol_a
    return f, reached


@njit(cache=True)
def _derivatives(q: Array, q_rest: Array, has_R: bool, wp: float, wo: float, wr: float,
                 e: Array, A: Array, Jw: Array, Jv: Array, X: Array, AJ: Array,
                 AtJ: Array, g: Array, H: Array, S: Array, Hgn: Array) -> None:  # fmt: skip
    """g = ½∇f, H its Gauss–Newton matrix and S the rest of ½∇²f, as in
    :func:`drake_collab.batch.objective._evaluate` (whose docstring has the algebra)."""
    n = q.shape[0]
    for i in range(n):
        g[i] = wp * (Jv[i, 0] * e[0] + Jv[i, 1] * e[1] + Jv[i, 2] * e[2]) + wr * (q[i] - q_rest[i])
        for j in range(n):
            H[i, j] = wp * (Jv[i, 0] * Jv[j, 0] + Jv[i, 1] * Jv[j, 1] + Jv[i, 2] * Jv[j, 2])
        H[i, i] += wr
        # X_i = w_p (J_vᵢ × e) [+ ½ w_o (tr A · J_ωᵢ − A J_ωᵢ)]
        X[i, 0] = wp * (Jv[i, 1] * e[2] - Jv[i, 2] * e[1])
        X[i, 1] = wp * (Jv[i, 2] * e[0] - Jv[i, 0] * e[2])
        X[i, 2] = wp * (Jv[i, 0] * e[1] - Jv[i, 1] * e[0])
    Hgn[:, :] = 0.0
    if has_R:
        trace = A[0, 0] + A[1, 1] + A[2, 2]
        s0, s1, s2 = 0.5 * (A[2, 1] - A[1, 2]), 0.5 * (A[0, 2] - A[2, 0]), 0.5 * (A[1, 0] - A[0, 1])
        cos = 0.5 * (trace - 1.0)
        for i in range(n):
            g[i] += wo * (Jw[i, 0] * s0 + Jw[i, 1] * s1 + Jw[i, 2] * s2)
            for r in range(3):
                AJ[i, r] = A[r, 0] * Jw[i, 0] + A[r, 1] * Jw[i, 1] + A[r, 2] * Jw[i, 2]
                AtJ[i, r] = A[0, r] * Jw[i, 0] + A[1, r] * Jw[i, 1] + A[2, r] * Jw[i, 2]
                X[i, r] += 0.5 * wo * (trace * Jw[i, r] - AJ[i, r])
        for i in range(n):
            for j in range(n):
                acc = 0.0
                for r in range(3):
                    acc += Jw[i, r] * ((1.0 + 0.5 * cos) * Jw[j, r] - 0.25 * (AJ[j, r] + AtJ[j, r]))
                Hgn[i, j] = wo * acc
                H[i, j] += Hgn[i, j]
    # S: the upper triangle of J_ωᵢ · X_j (i ≤ j) mirrored, less the orientation's
    # Gauss–Newton block.
    for i in range(n):
        for j in range(i, n):
            c = Jw[i, 0] * X[j, 0] + Jw[i, 1] * X[j, 1] + Jw[i, 2] * X[j, 2]
            S[i, j] = c - Hgn[i, j]
            S[j, i] = c - Hgn[j, i]


@njit(cache=True)
def _cholesky(D: Array, L: Array) -> bool:
    """L Lᵀ = D (n × n); False where D is not positive definite."""
    n = D.shape[0]
    for j in range(n):
        d = D[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:
            return False
        L[j, j] = math.sqrt(d)
        for i in range(j + 1, n):
            v = D[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def _lower_solve(L: Array, b: Array, out: Array) -> None:
    """out = L⁻¹ b (L lower triangular)."""
    n = b.shape[0]
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * out[k]
        out[i] = v / L[i, i]


@njit(cache=True)
def _upper_solve(L: Array, b: Array, out: Array) -> None:
    """out = L⁻ᵀ b."""
    n = b.shape[0]
    for i in range(n - 1, -1, -1):
        v = b[i]
        for k in range(i + 1, n):
            v -= L[k, i] * out[k]
        out[i] = v / L[i, i]


@njit(cache=True)
def _cholesky_solve(Hs: Array, b: Array, L: Array, y: Array, x: Array) -> bool:
    """x = Hs⁻¹ b by Cholesky (n small); returns False (x = 0) where Hs is not
    positive definite or the answer is not finite."""
    if not _cholesky(Hs, L):
        x[:] = 0.0
        return False
    _lower_solve(L, b, y)
    _upper_solve(L, y, x)
    for i in range(b.shape[0]):
        if not math.isfinite(x[i]):
            x[:] = 0.0
            return False
    return True


@njit(cache=True)
def _quadratic(g: Array, step: Array, Ha: Array) -> float:
    """2 gᵀδ + δᵀ Ha δ: minus the model decrease of the step δ."""
    n = g.shape[0]
    value = 0.0
    for i in range(n):
        value += 2.0 * g[i] * step[i]
        row = 0.0
        for j in range(n):
            row += Ha[i, j] * step[j]
        value += step[i] * row
    return value


@njit(cache=True)
def _damped_system(q: Array, lo: Array, hi: Array, g: Array, H: Array, S: Array,
                   newton: bool, lam: float, free: Array, Ha: Array, Hs: Array,
                   gf: Array) -> None:  # fmt: skip
    """The model matrix Ha (Newton's H + S or Gauss–Newton's H) and the damped system
    Hs δ = −gf. A joint at a limit whose gradient points outwards is frozen: a zero
    gradient and an identity row and column, so its step is exactly 0."""
    n = q.shape[0]
    for i in range(n):
        free[i] = not ((q[i] <= lo[i] and g[i] > 0.0) or (q[i] >= hi[i] and g[i] < 0.0))
        gf[i] = g[i] if free[i] else 0.0
        for j in range(n):
            Ha[i, j] = H[i, j] + S[i, j] if newton else H[i, j]
    for i in range(n):
        for j in range(n):
            Hs[i, j] = Ha[i, j] if free[i] and free[j] else 0.0
        Hs[i, i] += lam if free[i] else 1.0


@njit(cache=True)
def _solve_frame(chain: tuple[Array, ...], revolute: Array, q: Array, p_t: Array,
                 R_t: Array, has_R: bool, q_rest: Array, weights: tuple[float, float, float],
                 settings: tuple[int, float, float, float, int, bool, float, float],
                 work: tuple[Array, ...]) -> tuple[float, int, bool]:  # fmt: skip
    """One frame's loop, q (n,) updated in place; returns (f, iterations, converged).
    The numpy loop's docstring (levenberg_marquardt.py) says what each test is for."""
    M0, M1, M2, M3, T_base, axes, lo, hi = chain
    wp, wo, wr = weights
    max_iterations, tolerance, damping, max_step, mode, stop, tol_p, tol_a = settings
    (T, Tn, Tj, Jw, Jv, X, AJ, AtJ, A, e, g, H, S, Hgn, gt, Ht, St,
     Ha, Hs, L, gf, rhs, step, y, qt, free) = work  # fmt: skip

    def evaluate(x: Array, g_out: Array, H_out: Array, S_out: Array) -> tuple[float, bool]:
        _forward(M0, M1, M2, M3, T_base, x, T, Tn, Tj)
        f, within = _objective(x, p_t, R_t, has_R, q_rest, wp, wo, wr, tol_p, tol_a, T, A, e)
        _jacobian(axes, revolute, T, Tj, Jw, Jv)
        _derivatives(x, q_rest, has_R, wp, wo, wr, e, A, Jw, Jv, X, AJ, AtJ,
                     g_out, H_out, S_out, Hgn)  # fmt: skip
        return f, within

    f, reached = evaluate(q, g, H, S)
    newton = mode == 1
    lam, nu = damping, 2.0
    undamped_level = max(wr, 1e-9)
    if stop and reached:
        return f, 0, True
    for iteration in range(1, max_iterations + 1):
        _damped_system(q, lo, hi, g, H, S, newton, lam, free, Ha, Hs, gf)
        for i in range(q.shape[0]):
            rhs[i] = -gf[i]
        definite = _cholesky_solve(Hs, rhs, L, y, step)
        largest = np.abs(step).max()
        # Converged before spending an evaluation: no gradient in the box, a nearly
        # undamped step below the tolerance, or a model gain lost in f's rounding.
        if np.all(gf == 0.0) or (
            definite
            and (
                (largest <= tolerance and lam <= undamped_level)
                or -_quadratic(gf, step, Ha) <= _NOISE * f
            )
        ):
            return f, iteration, True
        if definite:
            if max_step > 0.0:  # a box trust region (0: none)
                step *= min(1.0, max_step / max(largest, 1e-300))
            for i in range(q.shape[0]):
                qt[i] = min(max(q[i] + step[i], lo[i]), hi[i])
                step[i] = qt[i] - q[i]
            predicted = -_quadratic(g, step, Ha)
            f_trial, reached_trial = evaluate(qt, gt, Ht, St)
            actual = f - f_trial
            rho = actual / predicted if predicted > 0.0 else -1.0
            if rho > _ACCEPT_RATIO and actual > 0.0:
                if mode == 0:  # hybrid: Newton once a step cuts f by less than a fifth
                    newton = actual < 0.2 * f
                q[:], g[:], H[:, :], S[:, :] = qt, gt, Ht, St
                f = f_trial
                lam = max(lam * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3), _DAMPING_MIN)
                nu = 2.0
                if stop and reached_trial:
                    return f, iteration, True
                continue
        # Not positive definite, or the step rejected: more damping, ever faster.
        lam *= nu
        nu *= 2.0
        if lam > _DAMPING_MAX:  # no descent step left even with huge damping
            return f, iteration, False
    return f, max_iterations, False


@njit(cache=True)
def _solve_frames(chain: tuple[Array, ...], revolute: Array, p_t: Array, R_t: Array,
                  has_R: bool, q0: Array, q_rest: Array, weights: tuple[float, float, float],
                  settings: tuple[int, float, float, float, int, bool, float, float],
                  ) -> tuple[Array, Array, Array, Array]:  # fmt: skip
    """Every frame of the batch-last arrays, one after another."""
    n, B = q0.shape
    q_out, f_out = np.empty((n, B)), np.empty(B)
    its_out, conv_out = np.zeros(B, dtype=np.int64), np.zeros(B, dtype=np.bool_)
    # The work arrays of _solve_frame, in its order: kinematics, Jacobian, the current
    # and the trial model, the linear algebra.
    tri = [np.empty((n, 3)) for _ in range(5)]  # Jw, Jv, X, AJ, AtJ
    mat = [np.empty((n, n)) for _ in range(8)]  # H, S, Hgn, Ht, St, Ha, Hs, L
    vec = [np.empty(n) for _ in range(7)]  # g, gt, gf, rhs, step, y, qt
    work = (np.empty((3, 4)), np.empty((3, 4)), np.empty((n, 3, 4)),
            tri[0], tri[1], tri[2], tri[3], tri[4], np.empty((3, 3)), np.empty(3),
            vec[0], mat[0], mat[1], mat[2], vec[1], mat[3], mat[4],
            mat[5], mat[6], mat[7], vec[2], vec[3], vec[4], vec[5], vec[6],
            np.empty(n, dtype=np.bool_))  # fmt: skip
    q, rest, pt, Rt = np.empty(n), np.empty(n), np.empty(3), np.zeros((3, 3))
    for b in range(B):
        q[:] = q0[:, b]
        rest[:] = q_rest[:, b]
        pt[:] = p_t[:, b]
        if has_R:
            Rt[:, :] = R_t[:, :, b]
        f, iterations, converged = _solve_frame(chain, revolute, q, pt, Rt, has_R, rest,
                                                weights, settings, work)  # fmt: skip
        q_out[:, b], f_out[b], its_out[b], conv_out[b] = q, f, iterations, converged
    return q_out, f_out, its_out, conv_out


def _arg(x: npt.ArrayLike, dtype: type = float) -> np.ndarray:
    """x as the one array type the kernels are compiled for: C order, writable (numba
    types a read-only array, e.g. a broadcast one, as another specialisation, which
    it would compile anew in every process)."""
    return np.require(x, dtype, ["C", "W"])


def _kernel_args(
    chain: KinematicChain, R_t: np.ndarray | None, w: _Weights
) -> tuple[tuple[np.ndarray, ...], np.ndarray, tuple[float, float, float]]:
    """The kernels' chain tuple (link transforms, base, axes, limits), the target
    rotations (a dummy where there are none) and the weights (w_p, w_o, w_r): what
    both compiled loops (per frame, smooth path) pass in."""
    kinematics = tuple(_arg(M[..., 0]) for M in chain._M) + (
        _arg(chain._T_base[..., 0]), _arg(chain.axes), _arg(chain.lower_limits),
        _arg(chain.upper_limits),
    )  # fmt: skip
    R = _arg(R_t) if R_t is not None else np.zeros((3, 3, 1))
    return kinematics, R, (float(w.position), float(w.orientation), float(w.rest))


def one_joint_chain() -> KinematicChain:
    """The smallest chain, one revolute joint: what the warm-ups compile with."""
    return KinematicChain(
        revolute=[True], axes=[[0.0, 0.0, 1.0]], R_base=np.eye(3), p_base=np.zeros(3),
        R_links=[np.eye(3)], p_links=[[0.1, 0.0, 0.0]], lower_limits=[-1.0],
        upper_limits=[1.0], rest_posture=[0.0],
    )  # fmt: skip


def levenberg_marquardt_compiled(
    chain: KinematicChain,
    p_t: np.ndarray,
    R_t: np.ndarray | None,
    q: np.ndarray,
    q_rest: np.ndarray,
    w: _Weights,
    max_iterations: int,
    tolerance: float,
    damping: float,
    max_step: float | None,
    hessian: str,
    stop_tolerances: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The compiled loop, with the numpy loop's arguments (its drop-in), batch-last.

    Args:
        chain: the robot's chain.
        p_t: (3, B) target positions [m]; R_t: (3, 3, B) target rotations, or None.
        q: (n, B) start postures; q_rest: (n, B) regulariser postures [rad or m].
        w: the soft-IK objective's weights (w_p [1/m²], w_o, w_r [1/rad²]).
        max_iterations: per frame.
        tolerance: a step below this [rad or m] (nearly undamped) means converged.
        damping: initial λ [objective / rad²].
        max_step: largest joint change in one step [rad or m] (> 0), None for none.
        hessian: ``"hybrid"``, ``"exact"`` or ``"gauss-newton"``.
        stop_tolerances: (position per axis [m], angle [rad]) to stop a frame within,
            or None (run to the minimum).

    Returns:
        (q (n, B), f (B,), iterations (B,), converged (B,)).
    """
    n, B = np.shape(q)
    if (
        np.shape(p_t) != (3, B)
        or np.shape(q_rest) != (n, B)
        or (R_t is not None and np.shape(R_t) != (3, 3, B))
    ):
        raise InvalidInputError(
            f"batch-last shapes expected: p_t (3, {B}), R_t (3, 3, {B}) or None, q and "
            f"q_rest ({n}, {B}); got {np.shape(p_t)}, "
            f"{None if R_t is None else np.shape(R_t)}, {np.shape(q)}, {np.shape(q_rest)}"
        )
    if max_step is not None and not max_step > 0:
        raise InvalidInputError(f"max_step must be > 0 [rad or m] or None, got {max_step}")
    kinematics, R, weights = _kernel_args(chain, R_t, w)
    tol_p, tol_a = stop_tolerances if stop_tolerances is not None else (0.0, 0.0)
    # (max_step 0.0 encodes None: no trust region.)
    settings = (int(max_iterations), float(tolerance), float(damping),
                0.0 if max_step is None else float(max_step), HESSIAN_MODES[hessian],
                stop_tolerances is not None, float(tol_p), float(tol_a))  # fmt: skip
    q_out, f, iterations, converged = _solve_frames(
        kinematics, _arg(chain.revolute, np.bool_), _arg(p_t), R, R_t is not None, _arg(q),
        _arg(q_rest), weights, settings,
    )  # fmt: skip
    return q_out, f, iterations, converged


def warm_up() -> None:
    """Compile the loop (or load it from numba's cache) in this process now: forked
    worker processes then inherit the machine code instead of each compiling it
    (measured: ~20–25 s a process with a cold cache; every call compiles to this one
    specialisation, :func:`_arg`). Cheap once loaded (~0.5 ms; ~0.5 s from the cache)."""
    one = one_joint_chain()
    target, start = np.array([[0.1], [0.0], [0.0]]), np.zeros((1, 1))
    weights = _Weights(1.0, 1.0, 1e-4)
    levenberg_marquardt_compiled(one, target, np.eye(3)[..., None], start, start, weights, 1,
                                 1e-9, 1e-6, 0.3, "hybrid")  # fmt: skip
