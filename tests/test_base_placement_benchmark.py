"""The B* base-placement benchmark's harness: its path generator and its Drake referee.

The benchmark file is a script, not a package module: it is imported from its path.
The placement search itself is not run here (it takes tens of seconds per path).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform, RotationMatrix

from drake_collab import Placement, Trajectory, load_robot

BENCHMARK = Path(__file__).resolve().parents[1] / "benchmarks" / "base_placement_benchmark.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("base_placement_benchmark", BENCHMARK)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.fixture(scope="module")
def iiwa():
    return load_robot("iiwa14")


@pytest.fixture(scope="module")
def paths(bench, iiwa):
    return [
        bench.generate_path(iiwa, length, bench.path_seed(0, "iiwa14", length, 0), name="iiwa14")
        for length in (4, 8)
    ]


def test_generated_paths_follow_the_protocol(bench, iiwa, paths):
    for path in paths:
        assert path.q.shape == (path.length, iiwa.num_joints)
        assert np.all(np.abs(np.diff(path.q, axis=0)) <= bench.MAX_STEP)
        assert iiwa.within_limits(path.q).all()
        assert path.tool.quaternions is not None
        X = iiwa.end_effector_pose(path.q[-1])
        np.testing.assert_allclose(path.tool.positions[-1], X.translation(), atol=1e-12)
    # Fixed seeds: the same path again.
    again = bench.generate_path(iiwa, 4, bench.path_seed(0, "iiwa14", 4, 0), name="iiwa14")
    np.testing.assert_array_equal(again.q, paths[0].q)


def test_the_origin_with_its_generating_joint_path_passes_the_referee(bench, iiwa, paths):
    for path in paths:
        checks = bench.referee(iiwa, Placement(), path.q, path.tool)
        assert checks["success"]["ok"], checks
        assert checks["pose"]["worst"] < 1e-9
        assert checks["self"]["worst"] >= bench.SAFE_DISTANCE
        assert checks["ground"]["worst"] >= bench.SAFE_DISTANCE


def test_a_path_moved_3_m_away_fails_the_pose_check(bench, iiwa, paths):
    path = paths[0]
    moved = Trajectory(
        path.tool.times, path.tool.positions + [3.0, 0.0, 0.0], path.tool.quaternions
    )
    checks = bench.referee(iiwa, Placement(), path.q, moved)
    assert not checks["pose"]["ok"] and not checks["success"]["ok"]
    assert checks["pose"]["translation_m"] > 2.0
    # The same move as a placement of the original path: the referee agrees.
    assert not bench.referee(iiwa, Placement(3.0, 0.0, 0.0), path.q, path.tool)["pose"]["ok"]
    # And the moved path placed back at (-3, 0, 0) is reached again.
    assert bench.referee(iiwa, Placement(-3.0, 0.0, 0.0), path.q, moved)["success"]["ok"]


def test_the_other_criteria_fail_where_they_should(bench, iiwa, paths):
    path = paths[1]
    q = path.q[:2].copy()
    q[1] = q[0] + 0.3  # a 0.3 rad step
    checks = bench.referee(iiwa, Placement(), q, [iiwa.end_effector_pose(qi) for qi in q])
    assert not checks["step"]["ok"] and checks["step"]["worst"] == pytest.approx(0.3)
    q = path.q.copy()
    q[0, 3] = iiwa.upper_limits[3] + 0.1
    checks = bench.referee(iiwa, Placement(), q, [iiwa.end_effector_pose(qi) for qi in q])
    assert not checks["limits"]["ok"] and checks["limits"]["worst"] == pytest.approx(0.1)
    # Shoulder bent 118 deg: the stretched arm reaches into the floor.
    down = np.zeros(iiwa.num_joints)
    down[1] = np.deg2rad(118.0)
    checks = bench.referee(iiwa, Placement(), down[None], [iiwa.end_effector_pose(down)])
    assert not checks["ground"]["ok"]


def test_log6_is_pinocchios_twist(bench):
    # A pure translation: v = p. A rotation about z with a translation along x:
    # v = V(ω)⁻¹ p, which for θ = π/2 about z and p = (1, 0, 0) is (π/4, -π/4, 0).
    X = RigidTransform([0.1, -0.2, 0.3])
    np.testing.assert_allclose(bench.log6(X), [0.1, -0.2, 0.3, 0, 0, 0], atol=1e-15)
    X = RigidTransform(RotationMatrix.MakeZRotation(np.pi / 2), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(
        bench.log6(X), [np.pi / 4, -np.pi / 4, 0, 0, 0, np.pi / 2], atol=1e-12
    )


def test_the_bstar_settings_are_inside_bstars_thresholds(bench):
    scenario = bench.bstar_scenario(3, 7).validate()
    assert scenario.restarts == 3 and scenario.seed == 7
    # Inside B*'s thresholds, so that an answer our search calls met passes its referee.
    assert scenario.ik.position_tolerance < bench.POSE_TOL
    assert scenario.ik.orientation_tolerance < bench.POSE_TOL / bench.RAD2METER
    assert scenario.ik.joint_margin == 0.0 and scenario.requirements.joint_margin == 0.0
    assert scenario.requirements.max_joint_step == bench.MAX_STEP
    assert scenario.clearance.self_margin == bench.SAFE_DISTANCE
    assert scenario.batch.smooth
    with pytest.raises(ValueError, match="criteria must be one of"):
        bench.place(None, None, 0, criteria="ours")
