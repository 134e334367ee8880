"""IK benchmark on the TRAC-IK protocol, for the iiwa14 and the LWR 4+.

Joint configurations are drawn uniformly within the limits; FK gives a pose;
``solve_ik`` (constrained, 1e-5 m, 1e-4 rad) starts from the default seed (the
rest posture). A solve succeeds when FK of its answer is within 1e-4 m and
1e-3 rad of the pose and inside the limits. Prints success rate, mean and
median ms per solve, ms per frame of ``solve_trajectory_ik`` on a 200-frame
path, and a JSON line with the figures.

Anchors (Beeson & Ames 2015): TRAC-IK 99.84 % at 0.31 ms (iiwa14),
99.99 % at 0.27 ms (LWR 4+); KDL 37.64 % at 3.38 ms.

    python benchmarks/ik_benchmark.py [--samples 1000] [--quick]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from drake_collab import IkConfig, load_robot, rotation_angle, solve_ik, solve_trajectory_ik

SOLVE = IkConfig(mode="constrained", position_tolerance=1e-5, orientation_tolerance=1e-4)


def trac_ik_protocol(robot, samples: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    times, successes = [], 0
    for q_true in robot.random_positions(rng, samples):
        target = robot.end_effector_pose(q_true)
        start = time.perf_counter()
        result = solve_ik(robot, target, config=SOLVE)
        times.append(time.perf_counter() - start)
        reached = robot.end_effector_pose(result.q)
        ok = (
            np.linalg.norm(reached.translation() - target.translation()) <= 1e-4
            and rotation_angle(reached.rotation(), target.rotation()) <= 1e-3
            and robot.within_limits(result.q, tolerance=0.0).all()
        )
        successes += bool(ok)
    times_ms = 1e3 * np.asarray(times)
    return {
        "success_rate": successes / samples,
        "mean_ms": float(times_ms.mean()),
        "median_ms": float(np.median(times_ms)),
        "samples": samples,
    }


def trajectory_ms_per_frame(robot, frames: int = 200) -> float:
    """A smooth joint path → FK poses → trajectory IK (soft, warm-started)."""
    s = np.linspace(0.0, 1.0, frames)[:, None]
    q_path = robot.rest_posture + 0.4 * np.sin(2 * np.pi * s * np.array([1, 0.5, 1, 0.7, 1, 0.8, 1]))
    poses = [robot.end_effector_pose(q) for q in q_path]
    positions = np.array([X.translation() for X in poses])
    quats = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
    start = time.perf_counter()
    solve_trajectory_ik(robot, positions, quats, config=IkConfig(mode="soft"))
    return 1e3 * (time.perf_counter() - start) / frames


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="100 samples, for a smoke run")
    args = parser.parse_args(argv)
    samples = 100 if args.quick else args.samples
    figures = {}
    for name in ("iiwa14", "lwr4"):
        robot = load_robot(name)
        stats = trac_ik_protocol(robot, samples, args.seed)
        stats["trajectory_ms_per_frame"] = trajectory_ms_per_frame(robot)
        figures[name] = stats
        print(
            f"{name:7s} drake_ik  success {100 * stats['success_rate']:6.2f} %  "
            f"mean {stats['mean_ms']:6.2f} ms  median {stats['median_ms']:6.2f} ms  "
            f"trajectory {stats['trajectory_ms_per_frame']:5.2f} ms/frame  (n={samples})"
        )
    print(json.dumps({"benchmark": "ik", **figures}))
    return figures


if __name__ == "__main__":
    main()
