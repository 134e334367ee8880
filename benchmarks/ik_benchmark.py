"""IK benchmark on the TRAC-IK protocol, for the iiwa14 and the LWR 4+.

Joint configurations are drawn uniformly within the limits; FK gives a pose;
``solve_ik`` (constrained, 1e-5 m, 1e-4 rad) starts from the default seed (the
rest posture). A solve succeeds when FK of its answer is within 1e-4 m and
1e-3 rad of the pose and inside the limits. Prints success rate, mean and
median ms per solve, ms per frame of ``solve_trajectory_ik`` on a 200-frame
path, and a JSON line with the figures.

The batched solver (``drake_collab.batch``) runs the same protocol on
the same poses, all at once: soft IK with the default weights, stopping each
frame once it is within 1e-4 m (norm) and 1e-3 rad, from the rest posture and
then with up to 20 seeded random restarts for the frames that missed. Its
success is checked by Drake's FK. It also reports µs per frame on the
200-frame path (cold from the rest posture, and warm: the path moved by 1 cm
and seeded with the first answers, as in a placement search) and the time of
FK + Jacobian for 1000 postures. It runs twice, side by side: with its compiled
Levenberg–Marquardt loop (the default) and with the numpy loop (the reference),
and prints the ratios.

Anchors (Beeson & Ames 2015): TRAC-IK 99.84 % at 0.31 ms (iiwa14),
99.99 % at 0.27 ms (LWR 4+); KDL 37.64 % at 3.38 ms.

    python benchmarks/ik_benchmark.py [--samples 1000] [--quick]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from drake_collab import IkConfig, load_robot, solve_ik, solve_trajectory_ik
from drake_collab.batch import KinematicChain, solve_batch, solve_trajectory_batch
from drake_collab.geometry.rotations import rotation_angle

SOLVE = IkConfig(mode="constrained", position_tolerance=1e-5, orientation_tolerance=1e-4)
# Per-axis tolerance 1e-4/√3 m keeps the norm within the protocol's 1e-4 m.
BATCH = IkConfig(mode="soft", position_tolerance=1e-4 / np.sqrt(3), orientation_tolerance=1e-3)
BATCH_RESTARTS = 20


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
    q_path = robot.rest_posture + 0.4 * np.sin(
        2 * np.pi * s * np.array([1, 0.5, 1, 0.7, 1, 0.8, 1])
    )
    poses = [robot.end_effector_pose(q) for q in q_path]
    positions = np.array([X.translation() for X in poses])
    quats = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
    start = time.perf_counter()
    solve_trajectory_ik(robot, positions, quats, config=IkConfig(mode="soft"))
    return 1e3 * (time.perf_counter() - start) / frames


def _reached(robot, q, target) -> bool:
    reached = robot.end_effector_pose(q)
    return bool(
        np.linalg.norm(reached.translation() - target.translation()) <= 1e-4
        and rotation_angle(reached.rotation(), target.rotation()) <= 1e-3
        and robot.within_limits(q, tolerance=0.0).all()
    )


def _best_time(fn, repeats: int = 3) -> float:
    """Best wall time [s] of a few runs: the machine's noise only ever adds."""
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def trac_ik_protocol_batch(robot, samples: int, seed: int, compiled: bool = True) -> dict:
    """The TRAC-IK protocol for the batched solver, on the same poses as above."""
    chain = KinematicChain.from_robot(robot)
    rng = np.random.default_rng(seed)
    targets = [robot.end_effector_pose(q) for q in robot.random_positions(rng, samples)]
    p = np.array([X.translation() for X in targets])
    R = np.array([X.rotation().matrix() for X in targets])
    figures = {}
    for key, restarts in (("single_seed", 0), ("restarts", BATCH_RESTARTS)):
        seconds = np.inf
        for _ in range(3):  # best of 3: the machine's noise only ever adds
            start = time.perf_counter()
            result = solve_batch(
                chain,
                p,
                R,
                config=BATCH,
                restarts=restarts,
                stop_at_tolerance=True,
                compiled=compiled,
            )
            seconds = min(seconds, time.perf_counter() - start)
        ok = [_reached(robot, result.q[k], targets[k]) for k in range(samples)]
        figures[f"{key}_success_rate"] = float(np.mean(ok))
        figures[f"{key}_mean_us"] = 1e6 * seconds / samples
    figures["restarts_max"] = int(result.restarts.max())
    figures["samples"] = samples
    return figures


def trajectory_batch_us_per_frame(robot, frames: int = 200, compiled: bool = True) -> dict:
    """The same 200-frame path, batched: cold from the rest posture, and warm."""
    chain = KinematicChain.from_robot(robot)
    s = np.linspace(0.0, 1.0, frames)[:, None]
    waves = np.sin(2 * np.pi * s * np.array([1, 0.5, 1, 0.7, 1, 0.8, 1]))
    q_path = robot.rest_posture + 0.4 * waves  # the path of trajectory_ms_per_frame
    poses = [robot.end_effector_pose(q) for q in q_path]
    positions = np.array([X.translation() for X in poses])
    quats = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
    config = IkConfig(mode="soft")
    cold = []
    cold_s = _best_time(
        lambda: cold.append(
            solve_trajectory_batch(chain, positions, quats, config=config, compiled=compiled)
        )
    )
    # A placement 1 cm away, seeded with these answers.
    moved = positions + np.array([0.01, 0.0, 0.0])
    warm = []
    warm_s = _best_time(
        lambda: warm.append(
            solve_trajectory_batch(
                chain, moved, quats, q0=cold[-1].q, config=config, compiled=compiled
            )
        )
    )
    q = robot.random_positions(np.random.default_rng(0), 1000)
    fk_jac_s = _best_time(lambda: (chain.forward_kinematics(q), chain.jacobian(q)), repeats=5)
    return {
        "trajectory_us_per_frame": 1e6 * cold_s / frames,
        "trajectory_warm_us_per_frame": 1e6 * warm_s / frames,
        "trajectory_max_position_error": float(
            max(cold[-1].position_error.max(), warm[-1].position_error.max())
        ),
        "trajectory_iterations_mean": float(cold[-1].iterations.mean()),
        "trajectory_warm_iterations_mean": float(warm[-1].iterations.mean()),
        "fk_jacobian_1000_ms": 1e3 * fk_jac_s,
    }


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
        # The batched solver with its compiled loop and with the numpy loop (the
        # reference), side by side in this run.
        for key, compiled in (("batch", True), ("batch_numpy", False)):
            batch = trac_ik_protocol_batch(robot, samples, args.seed, compiled=compiled)
            batch.update(trajectory_batch_us_per_frame(robot, compiled=compiled))
            figures[f"{name}_{key}"] = batch
            print(
                f"{name:7s} {key:11s} success {100 * batch['single_seed_success_rate']:6.2f} % "
                f"({batch['single_seed_mean_us']:5.0f} us/solve) from rest, "
                f"{100 * batch['restarts_success_rate']:6.2f} % ({batch['restarts_mean_us']:5.0f} "
                f"us/solve) with <= {BATCH_RESTARTS} restarts  trajectory "
                f"{batch['trajectory_us_per_frame']:4.0f} us/frame cold, "
                f"{batch['trajectory_warm_us_per_frame']:4.0f} warm  "
                f"FK+J(1000) {batch['fk_jacobian_1000_ms']:.2f} ms"
            )
        fast, slow = figures[f"{name}_batch"], figures[f"{name}_batch_numpy"]
        speedup = {
            key: slow[key] / fast[key]
            for key in ("single_seed_mean_us", "trajectory_us_per_frame",
                        "trajectory_warm_us_per_frame")
        }  # fmt: skip
        figures[f"{name}_compiled_speedup"] = speedup
        print(
            f"{name:7s} compiled loop: {speedup['single_seed_mean_us']:.1f}x per solve, "
            f"{speedup['trajectory_us_per_frame']:.1f}x cold path, "
            f"{speedup['trajectory_warm_us_per_frame']:.1f}x warm path"
        )
    print(json.dumps({"benchmark": "ik", **figures}))
    return figures


if __name__ == "__main__":
    main()
