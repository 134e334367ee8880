"""solve_path_batch: the branch repair keeps a path on one IK branch and every frame reached.

The cases are wrist flips of the iiwa14: (q5, q6, q7) and (q5 ± π, −q6, q7 ± π)
put the flange in the same pose, so every pose of the paths below has (at
least) two IK branches, told apart by the sign of q6.
"""

from __future__ import annotations

import numpy as np
import pytest

from drake_collab import IkConfig, InvalidInputError
from drake_collab.batch import KinematicChain, ik_sensitivities, solve_batch, solve_path_batch
from drake_collab.geometry.rotations import matrix_to_quaternion, quaternion_to_matrix
from drake_collab.schema.solvers import placement_ik_config

SOFT = IkConfig(mode="soft")
MAX_JUMP = 0.5  # [rad], solve_path_batch's default
WRIST = 5  # q6: its sign tells the two wrist branches apart


@pytest.fixture(scope="module")
def chain(iiwa):
    return KinematicChain.from_robot(iiwa)


def _flip(q: np.ndarray) -> np.ndarray:
    """The other wrist branch of the same flange pose (q5 + π, −q6, q7 + π, wrapped)."""
    flipped = q.copy()
    for joint in (4, 6):
        flipped[..., joint] = (q[..., joint] + 2 * np.pi) % (2 * np.pi) - np.pi
    flipped[..., WRIST] = -q[..., WRIST]
    return flipped


def _wrist_path(robot, num: int = 30) -> np.ndarray:
    """q5 and q7 turn together from −1.4 to 1.4 rad with q6 = 0.5: a smooth joint path.

    Seeded with the first frame's answer, the last frames are nearer to the
    other branch (q5, q7 ≈ 1.4 − π, 0.34 rad from the seed, against 2.8 rad
    along the path), so a batch solved from one seed switches branch.
    """
    s = np.linspace(0.0, 1.0, num)
    q = np.tile(robot.rest_posture, (num, 1))
    q[:, 4] = q[:, 6] = -1.4 + 2.8 * s
    q[:, WRIST] = 0.5
    return q


def _targets(chain, q_path):
    R, p = chain.forward_kinematics(q_path)
    return p, matrix_to_quaternion(R)


def _jumps(q: np.ndarray) -> np.ndarray:
    return np.abs(np.diff(q, axis=0)).max(axis=1)


def _check_the_answers_describe_q(chain, result, positions, quaternions):
    """After repairs, every field belongs to the final q (no stale rows of a replaced try)."""
    R, p = chain.forward_kinematics(result.q)
    np.testing.assert_allclose(result.reached_positions, p, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.reached_rotations, R, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        result.position_error, np.linalg.norm(p - positions, axis=1), rtol=0, atol=1e-12
    )
    sens = ik_sensitivities(chain, result.q, positions, quaternion_to_matrix(quaternions),
                            config=SOFT)  # fmt: skip
    np.testing.assert_allclose(result.dq_dp, sens.dq_dp, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(result.dq_domega, sens.dq_domega, rtol=1e-9, atol=1e-9)


def test_frames_from_one_seed_switch_branch_and_the_path_solve_repairs_it(iiwa, chain):
    q_path = _wrist_path(iiwa)
    positions, quaternions = _targets(chain, q_path)
    # Without repair sweeps: every frame from the first frame's answer.
    unrepaired = solve_path_batch(chain, positions, quaternions, q_start=q_path[0], config=SOFT,
                                  max_sweeps=0)  # fmt: skip
    assert _jumps(unrepaired.q).max() > 2.0  # a wrist flip, not a large step
    branch = np.sign(unrepaired.q[:, WRIST])
    assert branch[0] > 0 and branch[-1] < 0
    assert unrepaired.success.all()  # both branches reach the targets
    # With the repair: one branch, no jump, and still every frame reached.
    result = solve_path_batch(chain, positions, quaternions, q_start=q_path[0], config=SOFT,
                              sensitivities=True)  # fmt: skip
    assert _jumps(result.q).max() <= MAX_JUMP
    assert np.all(result.q[:, WRIST] > 0)
    assert result.success.all()
    assert result.position_error.max() < 1e-4 and result.orientation_error.max() < 1e-3
    # Consecutive answers move like the joint path itself (0.1 rad per frame).
    assert _jumps(result.q).max() < 2 * _jumps(q_path).max()
    _check_the_answers_describe_q(chain, result, positions, quaternions)


def test_a_first_frame_on_the_other_branch_is_repaired_backwards(iiwa, chain):
    """The first frame's seed picks the flipped branch, which the later frames cannot keep."""
    q_path = _wrist_path(iiwa)
    positions, quaternions = _targets(chain, q_path)
    seed = _flip(q_path[0])
    first = solve_batch(chain, positions[:1], quaternion_to_matrix(quaternions[:1]), seed,
                        config=SOFT)  # fmt: skip
    assert first.success[0] and first.q[0, WRIST] < 0  # frame 0 alone: the flipped branch
    unrepaired = solve_path_batch(chain, positions, quaternions, q_start=seed, config=SOFT,
                                  max_sweeps=0)  # fmt: skip
    assert _jumps(unrepaired.q).max() > 2.0 and unrepaired.q[-1, WRIST] > 0
    result = solve_path_batch(chain, positions, quaternions, q_start=seed, config=SOFT,
                              sensitivities=True)  # fmt: skip
    # The frames before the flip were re-solved from the frame after it.
    assert np.all(result.q[:, WRIST] > 0)
    assert np.abs(result.q[0] - first.q[0]).max() > MAX_JUMP
    assert _jumps(result.q).max() <= MAX_JUMP
    assert result.success.all()
    _check_the_answers_describe_q(chain, result, positions, quaternions)


@pytest.mark.xfail(
    strict=True,
    reason="known limitation: a repair is accepted when it shrinks the jump, even if the "
    "repaired frames then miss their targets (here none of the 30 is reached)",
)
def test_a_repair_does_not_trade_reached_frames_for_continuity(iiwa, chain):
    """Flipped first frame, and the flipped branch leaves the joint limits after 2 frames.

    A continuous branch that reaches every frame exists (the joint path the
    targets come from, inside the limits), and the path solve finds it from
    the rest posture; from the flipped first frame its repairs carry a branch
    stuck at the limits over every frame instead.
    """
    s = np.linspace(0.0, 1.0, 30)
    q_path = np.tile(iiwa.rest_posture, (30, 1))
    q_path[:, 4] = q_path[:, 6] = -0.3 + 1.8 * s
    q_path[:, WRIST] = 0.5
    positions, quaternions = _targets(chain, q_path)
    config = placement_ik_config()
    from_rest = solve_path_batch(chain, positions, quaternions, config=config)
    assert from_rest.success.all() and _jumps(from_rest.q).max() <= MAX_JUMP
    result = solve_path_batch(chain, positions, quaternions, q_start=_flip(q_path[0]),
                              config=config)  # fmt: skip
    assert result.success.all()


def test_a_path_without_jumps_is_left_alone(iiwa, chain):
    q_path = iiwa.rest_posture + np.linspace(0.0, 0.3, 20)[:, None] * np.array(
        [1.0, -0.5, 0.5, 0.4, -0.3, 0.6, 0.2]
    )
    positions, quaternions = _targets(chain, q_path)
    plain = solve_path_batch(chain, positions, quaternions, config=SOFT, max_sweeps=0)
    assert _jumps(plain.q).max() <= MAX_JUMP
    repaired = solve_path_batch(chain, positions, quaternions, config=SOFT)
    for name in ("q", "objective", "success", "iterations"):
        np.testing.assert_array_equal(getattr(repaired, name), getattr(plain, name))


def test_bad_repair_settings_are_refused(chain):
    positions = np.zeros((3, 3)) + [0.5, 0.0, 0.5]
    with pytest.raises(InvalidInputError, match="max_jump must be > 0 and max_sweeps >= 0"):
        solve_path_batch(chain, positions, max_jump=0.0)
    with pytest.raises(InvalidInputError, match="max_jump must be > 0 and max_sweeps >= 0"):
        solve_path_batch(chain, positions, max_sweeps=-1)
