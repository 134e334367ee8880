"""A tool offset X_EH is a rigid transform, everywhere one is taken (Drake does not check)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab import (
    ConfigError,
    HumanWorkspaceModel,
    InvalidInputError,
    Scenario,
    optimize_placement,
    synthetic,
)
from drake_collab.batch import KinematicChain
from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.drake.ik import solve_ik, solve_trajectory_ik
from drake_collab.geometry.transforms import rigid_transform

SCALING = np.diag([2.0, 2.0, 2.0, 1.0])
BAD_BOTTOM = np.vstack([np.eye(4)[:3], [1.0, 1.0, 1.0, 1.0]])
FAR = np.eye(4)
FAR[0, 3] = 1e200


def test_rigid_transforms_pass_unchanged():
    X = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.01, 0.02, 0.05])
    np.testing.assert_array_equal(rigid_transform(X).GetAsMatrix4(), X.GetAsMatrix4())
    np.testing.assert_array_equal(rigid_transform(X.GetAsMatrix4()).GetAsMatrix4(),
                                  X.GetAsMatrix4())  # fmt: skip


@pytest.mark.parametrize(
    "matrix, expected",
    [
        (SCALING, r"rotation part is not orthonormal .*singular values are 2, 2, 2"),
        (BAD_BOTTOM, r"bottom row of a rigid transform is \[0, 0, 0, 1\], got \[1, 1, 1, 1\]"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), r"det −1 \(a reflection"),
        (FAR, r"translation \[1e\+200, 0, 0\] m is 1e\+200 m long; a tool offset is at most 5 m"),
        (np.full((4, 4), np.nan), "must be finite"),
        (np.eye(3), r"4×4 homogeneous matrix, got shape \(3, 3\)"),
    ],
)
def test_what_is_not_a_rigid_tool_offset_is_refused_naming_why(matrix, expected):
    with pytest.raises(InvalidInputError, match=expected):
        rigid_transform(matrix, what="tool_offset")
    # Drake's RigidTransform keeps such a matrix (a release build checks nothing): still refused.
    if matrix.shape == (4, 4) and np.all(np.isfinite(matrix)) and matrix is not BAD_BOTTOM:
        with pytest.raises(InvalidInputError, match=expected):
            rigid_transform(RigidTransform(matrix))


def test_every_api_that_takes_a_tool_offset_refuses_a_scaling_one(iiwa):
    X = RigidTransform(SCALING)  # accepted by Drake as it is
    with pytest.raises(InvalidInputError, match="not orthonormal"):
        KinematicChain.from_robot(iiwa, tool_offset=X)
    with pytest.raises(InvalidInputError, match="not orthonormal"):
        solve_ik(iiwa, [0.5, 0.0, 0.5], tool_offset=X)
    with pytest.raises(InvalidInputError, match="not orthonormal"):
        solve_trajectory_ik(iiwa, [[0.5, 0.0, 0.5]], tool_offset=X)
    demo = synthetic.handover(seed=0).resample(5.0)
    rng = np.random.default_rng(0)
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(
        rng.normal([1.0, 0.0], 0.1, size=(50, 2))
    )
    with pytest.raises(InvalidInputError, match="not orthonormal"):
        PlacementCost(iiwa, demo, model, tool_offset=X)
    for value, expected in ((SCALING, "not orthonormal"), (X, "not orthonormal"),
                            (BAD_BOTTOM, "bottom row"), (FAR, "1e\\+200 m long")):  # fmt: skip
        with pytest.raises(InvalidInputError, match=f"tool_offset.*{expected}"):
            optimize_placement(demo, model, iiwa, tool_offset=value, restarts=1, workers=1,
                               progress=False)  # fmt: skip


def test_a_scenario_tool_offset_a_million_kilometres_long_is_named():
    with pytest.raises(ConfigError, match=r"tool_offset: translation \[0, 1e\+200, 0\] m"):
        Scenario.from_yaml("tool_offset: {translation: [0, 1.0e+200, 0]}")
    scenario = Scenario.from_yaml(
        "tool_offset: {translation: [0, 0, 0.05], rotation: !Rpy {deg: [0, 0, 90]}}"
    )
    X = scenario.tool_offset_transform()
    assert X is not None
    np.testing.assert_allclose(X.translation(), [0.0, 0.0, 0.05])
