"""Batched soft IK of a path on one branch of the arm's IK: :func:`solve_path_batch`."""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
import numpy.typing as npt

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.sensitivities import ik_sensitivities
from drake_collab.batch.solve import BatchIkResult, solve_batch, solve_trajectory_batch
from drake_collab.drake.ik import check_path
from drake_collab.exceptions import InvalidInputError
from drake_collab.geometry.rotations import quaternion_to_matrix
from drake_collab.schema.solvers import IkConfig

__all__ = ["solve_path_batch"]


def solve_path_batch(
    chain: KinematicChain,
    positions: npt.ArrayLike,
    quaternions: npt.ArrayLike | None = None,
    *,
    q_start: npt.ArrayLike | None = None,
    config: IkConfig | None = None,
    max_jump: float = 0.5,
    max_sweeps: int = 8,
    sensitivities: bool = False,
    max_iterations: int = 100,
    tolerance: float = 1e-9,
    damping: float = 1e-6,
    max_step: float | None = 0.3,
    restarts: int = 0,
    hessian: str = "hybrid",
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
        q_start: seed of the first frame (n,) [rad or m] (default: the rest posture).
        config: soft-IK weights and tolerances (see :func:`solve_batch`).
        max_jump: largest joint change between consecutive frames left alone [rad or m].
        max_sweeps: re-solves at most.
        sensitivities: also compute dq/d(target) (see :func:`ik_sensitivities`).
        max_iterations, tolerance, damping, max_step, restarts, hessian: the
            solver's settings for every solve (see :func:`solve_batch`;
            ``BatchIkConfig.path_options()`` gives them all, with ``max_jump``
            and ``max_sweeps``).
    """
    positions, quats = check_path(positions, quaternions)
    if not max_jump > 0 or int(max_sweeps) < 0:
        raise InvalidInputError("max_jump must be > 0 and max_sweeps >= 0")
    seed = chain.rest_posture if q_start is None else np.asarray(q_start, dtype=float)
    options: dict[str, Any] = dict(
        max_iterations=max_iterations,
        tolerance=tolerance,
        damping=damping,
        max_step=max_step,
        restarts=restarts,
        hessian=hessian,
    )

    def solve(first: int, q0: np.ndarray, last: int | None = None) -> BatchIkResult:
        frames = slice(first, last)
        # (The sensitivities once, at the final answers: a sweep replaces frames.)
        return solve_trajectory_batch(
            chain, positions[frames], None if quats is None else quats[frames], q0=q0,
            config=config, neighbour_sweeps=0, **options,
        )  # fmt: skip

    def replace(frames: slice, retry: BatchIkResult) -> None:
        for f in fields(BatchIkResult):
            value = getattr(result, f.name)
            if value is not None:
                value[frames] = getattr(retry, f.name)

    R_targets = None if quats is None else quaternion_to_matrix(quats)
    # The first frame picks the branch; every frame then starts on it.
    first = solve_batch(
        chain, positions[:1], None if R_targets is None else R_targets[:1], seed,
        config=config, **options,
    )  # fmt: skip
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
    if sensitivities:
        sens = ik_sensitivities(chain, result.q, positions, R_targets, config=config)
        result.dq_dp, result.dq_domega, result.jacobian = sens.dq_dp, sens.dq_domega, sens.jacobian
    return result
