"""The projected Levenberg–Marquardt loop of the batched solver: damping, steps, linear solves.

Each frame keeps its own damping and stopping test, so frames converge
independently while every step is a fixed number of numpy operations over
the frames still running. All arrays are batch-last. The solvers run the same
loop compiled (:mod:`drake_collab.batch.compiled`); this one is the reference.
"""

from __future__ import annotations

import numpy as np

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.compiled import (  # (its constants: one definition for both loops)
    _ACCEPT_RATIO,
    _DAMPING_MAX,
    _DAMPING_MIN,
    _NOISE,
)
from drake_collab.batch.objective import _evaluate, _Weights

# Batch size up to which LAPACK's per-matrix loop beats the written-out solve.
_LAPACK_MAX_FRAMES = 128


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
                L[j + 1 :, j] = (H[j + 1 :, j] - (L[j + 1 :, :j] * L[j, :j]).sum(axis=1)) / L[j, j]
        y = np.empty_like(b)
        for i in range(n):
            y[i] = (b[i] - (L[i, :i] * y[:i]).sum(axis=0)) / L[i, i]
        x = np.empty_like(b)
        for i in range(n - 1, -1, -1):
            x[i] = (y[i] - (L[i + 1 :, i] * x[i + 1 :]).sum(axis=0)) / L[i, i]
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


def _levenberg_marquardt_numpy(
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
    assert g is not None and H is not None and S is not None  # derivatives were asked for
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
        # (fa a copy: with every frame running, f[sel] is a view, and the hybrid
        # switch below must compare with f before the step, not after.)
        qa, ga, la, fa = q[:, sel], g[:, sel], lam[sel], f[sel].copy()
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
        model_gain = -(
            2.0 * (g_free * step).sum(axis=0) + (step * (Ha * step[None]).sum(axis=1)).sum(axis=0)
        )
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
        predicted = -(
            2.0 * (ga * step).sum(axis=0) + (step * (Ha * step[None]).sum(axis=1)).sum(axis=0)
        )
        sel = slice(None) if idx.size == B else idx
        trial = _evaluate(
            chain,
            q_trial,
            p_t[:, sel],
            None if R_t is None else R_t[..., sel],
            q_rest[:, sel],
            w,
            True,
            stop_tolerances,
        )
        assert trial.g is not None and trial.H is not None and trial.S is not None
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
            assert trial.reached is not None  # tolerances were given
            there = acc[trial.reached[accept]]
            converged[there] = True
            running[there] = False
    return q, f, iterations, converged
