"""The smooth path IK's compiled loop against the numpy loop it replaces (the reference):
the same steps (accepted and rejected), the same answers; frozen joints, the block solve,
the settings refused. Which test stops a run from afar (the step test or the damping
ceiling) is a matter of rounding, even for one frame: not compared."""

from __future__ import annotations

import numpy as np
import pytest

from drake_collab import IkConfig
from drake_collab.batch import KinematicChain, solve_smooth_path
from drake_collab.batch.compiled_path import _factor, _substitute
from drake_collab.batch.smooth import _path_terms


def _walk(chain: KinematicChain, frames: int, seed: int, step: float = 0.3):
    """A random walk's FK as targets (some moved off), and a start: the walk jittered,
    every fourth frame's first joint at a limit (the frozen-joint branch)."""
    rng = np.random.default_rng(seed)
    lo, hi = chain.lower_limits, chain.upper_limits
    q = [np.clip(chain.rest_posture + rng.uniform(-0.5, 0.5, chain.num_joints), lo, hi)]
    for _ in range(frames - 1):
        q.append(np.clip(q[-1] + rng.uniform(-step, step, chain.num_joints), lo, hi))
    q = np.array(q)
    R, p = chain.forward_kinematics(q)
    p = p + rng.normal(0.0, 0.01, p.shape)
    quats = np.array([_quaternion(Rk) for Rk in R])
    start = np.clip(q + rng.normal(0.0, 0.2, q.shape), lo, hi)
    start[::4, 0] = np.where(rng.random(len(start[::4])) < 0.5, lo[0], hi[0])
    return p, quats, start


def _quaternion(R: np.ndarray) -> np.ndarray:
    from drake_collab.geometry.rotations import matrix_to_quaternion  # noqa: PLC0415

    return matrix_to_quaternion(R)


def _both(chain, p, quats, start, **options):
    config = IkConfig(mode="soft")
    kwargs = dict(q0=start, config=config, smoothness=0.1) | options
    return (
        solve_smooth_path(chain, p, quats, compiled=False, **kwargs),
        solve_smooth_path(chain, p, quats, compiled=True, **kwargs),
    )


@pytest.mark.parametrize("oriented", [True, False])
@pytest.mark.parametrize("step_bound", [None, 0.19])
@pytest.mark.parametrize("frames", [1, 2, 9])
def test_the_compiled_path_loop_finds_the_numpy_loops_answer(iiwa, oriented, step_bound, frames):
    chain = KinematicChain.from_robot(iiwa)
    p, quats, start = _walk(chain, frames, seed=frames)
    numpy_answer, compiled_answer = _both(
        chain, p, quats if oriented else None, start, step_bound=step_bound,
        sensitivities=True, max_iterations=200,
    )  # fmt: skip
    # The same optimum: rounding grows along the self-motion, which only the weak rest
    # and smoothness terms fix, so the loops stop some iterations apart (or one at the
    # iteration limit, still crawling), q ~1e-4 apart along it; the path's objective F
    # and the poses reached agree much closer.
    total = lambda a: a.objective.sum() + _path_terms(a.q, 0.1, step_bound, 1.0e3)[0]  # noqa: E731
    assert total(compiled_answer) == pytest.approx(total(numpy_answer), rel=1e-6, abs=1e-9)
    np.testing.assert_allclose(compiled_answer.reached_positions, numpy_answer.reached_positions,
                               atol=1e-6)  # fmt: skip
    np.testing.assert_allclose(compiled_answer.q, numpy_answer.q, atol=1e-3)
    np.testing.assert_array_equal(compiled_answer.success, numpy_answer.success)


@pytest.mark.parametrize("max_step", [0.1, None])
def test_the_compiled_path_loop_takes_the_numpy_loops_steps(iiwa, max_step):
    # Stopped after k iterations, both loops stand at the same path. Without the trust
    # region, from random postures far from the targets, steps are rejected too (the
    # damping grows, then shrinks again): a different update rule parts the loops.
    chain = KinematicChain.from_robot(iiwa)
    p, quats, start = _walk(chain, 6, seed=11, step=0.4)
    if max_step is None:
        start = np.random.default_rng(0).uniform(chain.lower_limits, chain.upper_limits,
                                                 start.shape)  # fmt: skip
    for k in (1, 2, 3, 5, 8, 13, 21):
        numpy_answer, compiled_answer = _both(chain, p, quats, start, step_bound=0.19,
                                              max_iterations=k, max_step=max_step)  # fmt: skip
        np.testing.assert_allclose(compiled_answer.q, numpy_answer.q, rtol=0, atol=1e-9)
        assert compiled_answer.iterations[0] == numpy_answer.iterations[0]
        assert compiled_answer.converged[0] == numpy_answer.converged[0]
        # (At a limit, the clip holds the joint exactly, in both.)
        at_limit = numpy_answer.q == chain.lower_limits
        np.testing.assert_array_equal(compiled_answer.q == chain.lower_limits, at_limit)


def test_the_block_solve_is_the_band_solve(iiwa):
    """The block Cholesky of the compiled loop against a dense solve of the same matrix,
    frozen joints as identity rows and columns."""
    rng = np.random.default_rng(5)
    N, n = 5, 4
    A = rng.normal(size=(N, n, 6))
    blocks = np.einsum("nik,njk->nij", A, A) + 1e-3 * np.eye(n)
    W = rng.uniform(0.0, 2.0, (N - 1, n))
    frozen = rng.random((N, n)) < 0.2
    b = rng.normal(size=(N, n))
    b[frozen] = 0.0
    dense = np.zeros((N * n, N * n))
    free = ~frozen
    for k in range(N):
        D = blocks[k] * (free[k][:, None] & free[k][None, :])
        degree = (W[k] if k < N - 1 else 0.0) + (W[k - 1] if k > 0 else 0.0)
        D[np.arange(n), np.arange(n)] += np.where(free[k], degree, 1.0)
        dense[k * n : (k + 1) * n, k * n : (k + 1) * n] = D
        if k < N - 1:
            link = np.where(free[k] & free[k + 1], -W[k], 0.0)
            dense[k * n + np.arange(n), (k + 1) * n + np.arange(n)] = link
            dense[(k + 1) * n + np.arange(n), k * n + np.arange(n)] = link
    expected = np.linalg.solve(dense, b.ravel()).reshape(N, n)
    Ls, K = np.zeros((N, n, n)), np.zeros((N - 1, n, n))
    x, z = np.zeros((N, n)), np.zeros((N, n))
    assert _factor(blocks, W, frozen, Ls, K, np.empty((n, n)), np.empty(n), np.empty(n))
    assert _substitute(Ls, K, b, x, z, np.empty(n))
    np.testing.assert_allclose(x, expected, rtol=1e-10, atol=1e-12)
    assert np.all(x[frozen] == 0.0)
    # Not positive definite: said, not solved.
    blocks[2] = -np.eye(n)
    frozen[:] = False
    assert not _factor(blocks, np.zeros_like(W), frozen, Ls, K, np.empty((n, n)),
                       np.empty(n), np.empty(n))  # fmt: skip


def test_every_call_runs_the_one_specialisation_the_warm_up_compiles(iiwa):
    # Forked workers inherit the warm-up's machine code only if no call needs another
    # type: a read-only target array, one frame, no orientation must not.
    from drake_collab.batch import compiled_path  # noqa: PLC0415

    compiled_path.warm_up_path()
    chain = KinematicChain.from_robot(iiwa)
    p, quats, start = _walk(chain, 3, seed=2)
    p.setflags(write=False)
    solve_smooth_path(chain, p, quats, q0=start, smoothness=0.1, step_bound=0.2)
    solve_smooth_path(chain, p[:1], None, q0=start[:1], smoothness=0.1)
    assert len(compiled_path._solve_path.signatures) == 1


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"max_step": 0.0}, r"max_step must be > 0 \[rad or m\] or None, got 0.0"),
        ({"step_bound": -0.1}, r"step_bound must be > 0 \[rad or m\] or None, got -0.1"),
        ({"step_bound": float("nan")}, r"step_bound must be > 0 .* got nan"),
        ({"step_weight": -1.0}, r"step_weight must be finite and >= 0, got -1.0"),
        ({"damping": 0.0}, r"damping must be finite and > 0, got 0.0"),
    ],
)
def test_bad_loop_settings_are_refused_by_both_loops(iiwa, bad, message):
    from drake_collab import InvalidInputError  # noqa: PLC0415

    chain = KinematicChain.from_robot(iiwa)
    p, quats, start = _walk(chain, 2, seed=1)
    for compiled in (True, False):
        with pytest.raises(InvalidInputError, match=message):
            solve_smooth_path(chain, p, quats, q0=start, smoothness=0.1, compiled=compiled,
                              **bad)  # fmt: skip
    # An unbounded trust region is no trust region.
    a = solve_smooth_path(chain, p, quats, q0=start, smoothness=0.1, max_step=np.inf)
    b = solve_smooth_path(chain, p, quats, q0=start, smoothness=0.1, max_step=None)
    np.testing.assert_array_equal(a.q, b.q)
