"""Batched soft IK of independent frames (:func:`solve_batch`, with random restarts) and of
the frames of a path (:func:`solve_trajectory_batch`); their answers, :class:`BatchIkResult`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from drake_collab.batch._checks import as_batch, check_targets
from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.compiled import levenberg_marquardt_compiled
from drake_collab.batch.levenberg_marquardt import _levenberg_marquardt_numpy
from drake_collab.batch.objective import _rotation_angles, _Weights
from drake_collab.batch.sensitivities import (
    _sensitivities,
    _sensitivity_system,
    ik_sensitivities,
)
from drake_collab.drake.ik import check_path
from drake_collab.exceptions import InvalidInputError, shown
from drake_collab.geometry.rotations import quaternion_to_matrix
from drake_collab.schema.batch_ik import HESSIANS
from drake_collab.schema.solvers import IkConfig

__all__ = ["BatchIkResult", "solve_batch", "solve_trajectory_batch"]

# Solves per restart round: seeds per missed frame = this // missed frames.
_RESTART_BATCH = 256


class Coupling(Protocol):
    """How a path's frames move together (:class:`~drake_collab.batch.PathCoupling`)."""

    def apply(self, dq: np.ndarray) -> np.ndarray:
        """(N, n, k) per-frame derivatives → the coupled ones."""
        ...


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
        coupling: for a smooth path (:func:`~drake_collab.batch.solve_smooth_path`)
            with sensitivities, what turns the per-frame ``dq_dp``/``dq_domega``
            (composed with any target motion) into the coupled path's; else None.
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
    coupling: Coupling | None = None

    @property
    def num_frames(self) -> int:
        return int(self.q.shape[0])


def _finite_limits(chain: KinematicChain) -> tuple[np.ndarray, np.ndarray]:
    lo = np.where(np.isfinite(chain.lower_limits), chain.lower_limits, -np.pi)
    hi = np.where(np.isfinite(chain.upper_limits), chain.upper_limits, np.pi)
    return lo, hi


def solve_batch(
    chain: KinematicChain,
    p_targets: npt.ArrayLike,
    R_targets: npt.ArrayLike | None = None,
    q0: npt.ArrayLike | None = None,
    *,
    config: IkConfig | None = None,
    q_rest: npt.ArrayLike | None = None,
    max_iterations: int = 100,
    tolerance: float = 1e-9,
    damping: float = 1e-6,
    max_step: float | None = 0.3,
    restarts: int = 0,
    stop_at_tolerance: bool = False,
    hessian: str = "hybrid",
    sensitivities: bool = False,
    compiled: bool = True,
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
            (``solver``, ``max_iterations``, ``solver_tolerance``, ``attempts``)
            are ignored: this is always the soft objective, and the solver's
            own settings are the arguments below (bundled, for the placement
            cost and scenario files, in :class:`~drake_collab.BatchIkConfig`).
            Default ``IkConfig(mode="soft")``.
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
            ``"gauss-newton"``; see :func:`_levenberg_marquardt_numpy`.
        sensitivities: also fill ``dq_dp``, ``dq_domega`` and ``jacobian`` of
            the result (:func:`ik_sensitivities` at the answers; exact Hessian
            whatever ``hessian`` is). Meaningful only for converged frames.
        compiled: the Levenberg–Marquardt loop compiled (default,
            :mod:`drake_collab.batch.compiled`) or in numpy (the reference it is
            tested against: the same answers to rounding, 10–40× slower).

    Returns:
        :class:`BatchIkResult`, errors measured by forward kinematics.
    """
    config = (config or IkConfig(mode="soft")).validate()
    if max_iterations < 1 or not tolerance > 0 or not damping > 0 or restarts < 0:
        raise InvalidInputError(
            "max_iterations must be >= 1, tolerance and damping > 0, restarts >= 0"
        )
    if max_step is not None and not max_step > 0:
        raise InvalidInputError(f"max_step must be > 0 [rad or m] or None, got {shown(max_step)}")
    p_t, R_t = check_targets(p_targets, R_targets)
    if config.position_only:
        R_t = None
    B, n = p_t.shape[0], chain.num_joints
    rest = as_batch(chain.rest_posture if q_rest is None else q_rest, B, n, "q_rest")
    q_start = as_batch(chain.rest_posture if q0 is None else q0, B, n, "q0")
    q_start = np.clip(q_start, chain.lower_limits, chain.upper_limits)
    if hessian not in HESSIANS:
        raise InvalidInputError(f"hessian must be one of {', '.join(HESSIANS)}, got {hessian!r}")
    w = _Weights.from_config(config)
    stop = (config.position_tolerance, config.orientation_tolerance) if stop_at_tolerance else None
    # Batch-last copies for the kernels.
    p_T = np.ascontiguousarray(p_t.T)
    R_T = None if R_t is None else np.ascontiguousarray(R_t.transpose(1, 2, 0))
    rest_T = np.ascontiguousarray(rest.T)
    # With a zero orientation weight the orientation is measured, not optimised.
    R_obj = None if config.orientation_weight == 0 else R_T

    loop = levenberg_marquardt_compiled if compiled else _levenberg_marquardt_numpy
    q, f, iterations, converged = loop(
        chain,
        p_T,
        R_obj,
        np.ascontiguousarray(q_start.T),
        rest_T,
        w,
        max_iterations,
        tolerance,
        damping,
        max_step,
        hessian,
        stop,
    )
    used = np.zeros(B, dtype=int)
    reached = _reached(chain, q, p_T, R_T, config) if restarts else None
    rng = np.random.default_rng(config.seed)
    lo, hi = _finite_limits(chain)
    while restarts:
        assert reached is not None  # computed above whenever restarts > 0
        idx = np.flatnonzero(~reached & (used < restarts))
        if idx.size == 0:
            break
        # Several seeds per missed frame in one batch: a round costs about the
        # same whether it holds 10 or 200 solves (numpy's per-call overhead).
        k = int(min(restarts - used[idx[0]], max(1, _RESTART_BATCH // idx.size)))
        rows = np.repeat(idx, k)
        seeds = rng.uniform(lo, hi, size=(rows.size, n)).T
        R_sub = None if R_T is None else R_T[..., rows]
        q_new, f_new, it_new, conv_new = loop(
            chain,
            p_T[:, rows],
            None if R_obj is None else R_sub,
            seeds,
            rest_T[:, rows],
            w,
            max_iterations,
            tolerance,
            damping,
            max_step,
            hessian,
            stop,
        )
        ok_new = _reached(chain, q_new, p_T[:, rows], R_sub, config)
        # Each frame's best try: reached first, then the lowest objective.
        f_try, ok_try = f_new.reshape(idx.size, k), ok_new.reshape(idx.size, k)
        best = np.where(
            ok_try.any(axis=1),
            np.argmin(np.where(ok_try, f_try, np.inf), axis=1),
            np.argmin(f_try, axis=1),
        )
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
    sens = (
        _sensitivities(chain, q, _sensitivity_system(chain, q, p_T, R_obj, rest_T, w))
        if sensitivities
        else None
    )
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


def _reached(
    chain: KinematicChain,
    qT: np.ndarray,
    p_T: np.ndarray,
    R_T: np.ndarray | None,
    config: IkConfig,
) -> np.ndarray:
    """The success test of :func:`drake_collab.solve_ik` by FK, per frame (batch-last)."""
    R, p, _, _ = chain._kinematics(qT, jacobian=False)
    ok = np.all(np.abs(p - p_T) <= config.position_tolerance, axis=0)
    if R_T is not None:
        ok &= _rotation_angles(R, R_T) <= config.orientation_tolerance
    return ok


def solve_trajectory_batch(
    chain: KinematicChain,
    positions: npt.ArrayLike,
    quaternions: npt.ArrayLike | None = None,
    *,
    q0: npt.ArrayLike | None = None,
    config: IkConfig | None = None,
    q_rest: npt.ArrayLike | None = None,
    neighbour_sweeps: int = 1,
    sensitivities: bool = False,
    **kwargs: Any,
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
    points, quats = check_path(positions, quaternions)
    num = points.shape[0]
    R_targets = None if quats is None else quaternion_to_matrix(quats)
    config = config or IkConfig(mode="soft")
    n = chain.num_joints
    rest = as_batch(chain.rest_posture if q_rest is None else q_rest, num, n, "q_rest")
    result = solve_batch(chain, points, R_targets, q0, config=config, q_rest=rest, **kwargs)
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
            points[missed],
            None if R_targets is None else R_targets[missed],
            result.q[nearest],
            config=config,
            q_rest=rest[missed],
            **kwargs,
        )
        better = (sub.success & ~result.success[missed]) | (
            (sub.success == result.success[missed]) & (sub.objective < result.objective[missed])
        )
        if not better.any():
            break
        rows = missed[better]
        for name in (
            "q",
            "objective",
            "position_error",
            "orientation_error",
            "reached_positions",
            "reached_rotations",
            "success",
            "converged",
        ):
            getattr(result, name)[rows] = getattr(sub, name)[better]
        result.iterations[missed] += sub.iterations
        result.restarts[missed] += sub.restarts
    if sensitivities:
        sens = ik_sensitivities(chain, result.q, points, R_targets, config=config, q_rest=rest)
        result.dq_dp, result.dq_domega, result.jacobian = (
            sens.dq_dp,
            sens.dq_domega,
            sens.jacobian,
        )
    return result
