"""The compiled Levenberg–Marquardt loop against the numpy loop it replaces (the reference)."""

from __future__ import annotations

import numpy as np
import pytest
from test_batch_ik import _iiwa_on_a_rail

from drake_collab import IkConfig
from drake_collab.batch import KinematicChain
from drake_collab.batch.compiled import levenberg_marquardt_compiled
from drake_collab.batch.levenberg_marquardt import _levenberg_marquardt_numpy
from drake_collab.batch.objective import _Weights

WEIGHTS = _Weights.from_config(IkConfig(mode="soft"))


def _problem(chain: KinematicChain, frames: int, seed: int):
    """Batch-last targets: FK of random postures, some moved out of reach; seeds at the
    rest posture, with some joints at their limits (the frozen-joint branch)."""
    rng = np.random.default_rng(seed)
    q_true = rng.uniform(chain.lower_limits, chain.upper_limits, (frames, chain.num_joints))
    R, p = chain.forward_kinematics(q_true)
    p = p + rng.normal(0.0, 0.02, p.shape)
    p[: frames // 8] *= 3.0  # beyond the arm's reach: large residuals, the Newton branch
    q0 = np.tile(chain.rest_posture, (frames, 1))
    at_limit = rng.random(q0.shape) < 0.15
    joint = np.nonzero(at_limit)[1]
    low = rng.random(joint.size) < 0.5
    q0[at_limit] = np.where(low, chain.lower_limits[joint], chain.upper_limits[joint])
    rest = np.tile(chain.rest_posture[:, None], (1, frames))
    R_T = np.ascontiguousarray(R.transpose(1, 2, 0))
    return np.ascontiguousarray(p.T), R_T, np.ascontiguousarray(q0.T), rest


def _both(chain, p, R, q0, rest, hessian, stop, max_step=0.3, iterations=100):
    args = (chain, p, R, q0, rest, WEIGHTS, iterations, 1e-9, 1e-6, max_step, hessian, stop)
    return _levenberg_marquardt_numpy(*args), levenberg_marquardt_compiled(*args)


@pytest.mark.parametrize("hessian", ["hybrid", "exact", "gauss-newton"])
@pytest.mark.parametrize("oriented", [True, False])
@pytest.mark.parametrize("stop", [None, (1e-3, 1e-2)])
def test_the_compiled_loop_finds_the_numpy_loops_answers(iiwa, hessian, oriented, stop):
    chain = KinematicChain.from_robot(iiwa)
    p, R, q0, rest = _problem(chain, 48, seed=3)
    R = R if oriented else None
    (q_np, f_np, it_np, conv_np), (q_c, f_c, it_c, conv_c) = _both(chain, p, R, q0, rest,
                                                                   hessian, stop)  # fmt: skip
    assert np.all((q_c >= chain.lower_limits[:, None]) & (q_c <= chain.upper_limits[:, None]))
    # The same local optimum of every frame: the objective to 1e-5 (the rest term's
    # flat self-motion converges slowly, so q itself agrees to ~1e-3 where it does).
    np.testing.assert_allclose(f_c, f_np, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(conv_c, conv_np)
    # The same poses reached by the frames that converged (q itself may differ along
    # the self-motion, free where only the position is asked for; a frame still
    # crawling along it at the iteration limit is judged by f alone).
    done = np.flatnonzero(conv_np)
    assert done.size >= 24
    R_c, p_c = chain.forward_kinematics(q_c[:, done].T)
    R_np, p_np = chain.forward_kinematics(q_np[:, done].T)
    assert np.abs(p_c - p_np).max() < 1e-5
    if oriented:
        assert np.abs(R_c - R_np).max() < 1e-4


@pytest.mark.parametrize("hessian", ["hybrid", "exact", "gauss-newton"])
@pytest.mark.parametrize("oriented", [True, False])
def test_the_compiled_loop_takes_the_numpy_loops_steps(iiwa, hessian, oriented):
    # Step for step: stopped after k iterations, both loops stand at the same postures
    # (a different damping update or switch moves them apart within a few steps).
    chain = KinematicChain.from_robot(iiwa)
    p, R, q0, rest = _problem(chain, 24, seed=7)
    for k in (1, 2, 4, 8):
        (q_np, f_np, it_np, conv_np), (q_c, f_c, it_c, conv_c) = _both(
            chain, p, R if oriented else None, q0, rest, hessian, None, iterations=k
        )
        np.testing.assert_allclose(q_c, q_np, rtol=0, atol=1e-8)
        np.testing.assert_array_equal(it_c, it_np)
        np.testing.assert_array_equal(conv_c, conv_np)


def test_a_frame_within_the_tolerances_from_its_start_stops_at_once(iiwa):
    chain = KinematicChain.from_robot(iiwa)
    rng = np.random.default_rng(8)
    q_true = rng.uniform(chain.lower_limits, chain.upper_limits, (6, chain.num_joints))
    R, p = chain.forward_kinematics(q_true)
    q0 = q_true.T.copy()
    q0[:, 3:] = chain.rest_posture[:, None]  # the other three start away
    rest = np.tile(chain.rest_posture[:, None], (1, 6))
    R_T = np.ascontiguousarray(R.transpose(1, 2, 0))
    (q_np, _, it_np, conv_np), (q_c, _, it_c, conv_c) = _both(chain, np.ascontiguousarray(p.T),
                                                              R_T, q0, rest, "hybrid",
                                                              (1e-4, 1e-3))  # fmt: skip
    assert list(it_c[:3]) == [0, 0, 0] and conv_c[:3].all()
    np.testing.assert_array_equal(q_c[:, :3], q0[:, :3])
    np.testing.assert_array_equal(it_c, it_np)
    np.testing.assert_array_equal(conv_c, conv_np)


def test_the_compiled_loop_handles_a_prismatic_joint():
    robot = _iiwa_on_a_rail()
    chain = KinematicChain.from_robot(robot)
    assert not chain.revolute.all()
    p, R, q0, rest = _problem(chain, 24, seed=4)
    (q_np, f_np, _, conv_np), (q_c, f_c, _, conv_c) = _both(chain, p, R, q0, rest, "hybrid", None)
    np.testing.assert_allclose(f_c, f_np, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(conv_c, conv_np)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_frame_gets_the_same_answer_alone_as_in_a_batch(iiwa, compiled):
    # Frames are independent: none may see whether the others are still running. (The
    # numpy loop's hybrid switch once compared with f after the step where every frame
    # ran, through a view, and with f before it otherwise.)
    chain = KinematicChain.from_robot(iiwa)
    p, R, q0, rest = _problem(chain, 16, seed=5)
    args = (WEIGHTS, 100, 1e-9, 1e-6, 0.3, "hybrid", None)
    loop = levenberg_marquardt_compiled if compiled else _levenberg_marquardt_numpy
    q_all, f_all, it_all, _ = loop(chain, p, None, q0, rest, *args)
    for k in range(16):
        one = slice(k, k + 1)
        q_k, f_k, it_k, _ = loop(chain, p[:, one], None, q0[:, one], rest[:, one], *args)
        assert it_k[0] == it_all[k]
        if compiled:  # one frame at a time: the very same operations
            np.testing.assert_array_equal(q_k[:, 0], q_all[:, k])
        else:  # LAPACK's batched solves round otherwise than one matrix's
            assert f_k[0] == pytest.approx(f_all[k], rel=1e-6, abs=1e-9)


def test_no_trust_region_and_one_iteration(iiwa):
    chain = KinematicChain.from_robot(iiwa)
    p, R, q0, rest = _problem(chain, 12, seed=6)
    (_, f_np, _, conv_np), (_, f_c, _, conv_c) = _both(chain, p, R, q0, rest, "hybrid", None,
                                                       max_step=None)  # fmt: skip
    np.testing.assert_allclose(f_c, f_np, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(conv_c, conv_np)
    (q_np, _, it_np, _), (q_c, _, it_c, _) = _both(chain, p, R, q0, rest, "hybrid", None,
                                                   max_step=None, iterations=1)  # fmt: skip
    np.testing.assert_allclose(q_c, q_np, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(it_c, it_np)
    # Without the box a first step goes where the trust region would not let it.
    (q_box, _, _, _), _ = _both(chain, p, R, q0, rest, "hybrid", None, iterations=1)
    assert np.abs(q_c - q0).max() > np.abs(q_box - q0).max()


def test_every_call_runs_the_one_specialisation_the_warm_up_compiles(iiwa):
    # Workers forked after warm_up() inherit its machine code only if no call needs
    # another type: a read-only (broadcast) or one-frame input must not.
    from drake_collab.batch import compiled, solve_batch, solve_path_batch  # noqa: PLC0415

    compiled.warm_up()
    chain = KinematicChain.from_robot(iiwa)
    R, p = chain.forward_kinematics(np.tile(chain.rest_posture, (3, 1)) + 0.05)
    p.setflags(write=False)
    solve_batch(chain, p[:1], R[:1])
    solve_batch(chain, p, None, chain.rest_posture)
    quats = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    solve_path_batch(chain, p, quats)
    assert len(compiled._solve_frames.signatures) == 1


def test_the_compiled_loop_refuses_what_it_cannot_solve(iiwa):
    from drake_collab import InvalidInputError  # noqa: PLC0415

    chain = KinematicChain.from_robot(iiwa)
    p, R, q0, rest = _problem(chain, 4, seed=9)
    weights = WEIGHTS
    with pytest.raises(InvalidInputError, match=r"p_t \(3, 4\).*got \(3, 3\)"):
        levenberg_marquardt_compiled(chain, p[:, :3], R, q0, rest, weights, 5, 1e-9, 1e-6,
                                     0.3, "hybrid")  # fmt: skip
    with pytest.raises(InvalidInputError, match="max_step must be > 0"):
        levenberg_marquardt_compiled(chain, p, R, q0, rest, weights, 5, 1e-9, 1e-6, 0.0,
                                     "hybrid")  # fmt: skip
