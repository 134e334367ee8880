"""Placement benchmark: the paper-faithful algorithm against the default, side by side.

Reference problem: a 200-frame handover (``synthetic.handover``, seed 0,
smoothed over 0.1 s), the cell with the table on the left, the iiwa14,
8 restarts, seed 0.

* (a) ``method="paper"``: every cost evaluation builds and solves each frame's
  Drake ``InverseKinematics`` program from the rest posture; central finite
  differences; steepest descent; one process.
* (b) the default: batched soft IK along the path, exact gradients by implicit
  differentiation, BFGS directions, restarts in parallel processes.

Both final costs come from the same evaluation (``final_evaluation``: Drake's
IK polishing the batched path solve at θ*), so they compare. Prints wall time,
IK frame solves, cost evaluations, θ*, final cost, max position error, the
ratio (a)/(b), how the default's time grows with frames and restarts, and last
a JSON line.

    python benchmarks/placement_benchmark.py            # full size (the paper run takes minutes)
    python benchmarks/placement_benchmark.py --quick    # a small version
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from drake_collab import Cell, HumanWorkspaceModel, load_robot, optimize_placement, synthetic


def reference_problem(frames: int):
    demo = synthetic.handover(seed=0).smoothed(0.1)
    demo = demo.resample_at(np.linspace(demo.times[0], demo.times[-1], frames))
    cell = Cell.table_left()
    points = synthetic.workspace_recording(cell, num_points=2000, seed=0)
    model = HumanWorkspaceModel(random_state=0).fit(points)
    return demo, model


def run(method: str, demo, model, robot, *, restarts: int, max_iterations: int, workers=None):
    start = time.perf_counter()
    result = optimize_placement(
        demo,
        model,
        robot=robot,
        restarts=restarts,
        seed=0,
        method=method,
        max_iterations=max_iterations,
        workers=workers,
        progress=False,
    )
    seconds = time.perf_counter() - start
    return result, seconds


def describe(label: str, result, seconds: float) -> None:
    t = result.theta
    print(
        f"{label:8s} {seconds:9.2f} s  {result.frame_solves:9d} frame solves  "
        f"{result.evaluations:6d} evaluations  theta* = ({t.x:+.4f} m, {t.y:+.4f} m, "
        f"{np.rad2deg(t.yaw):+8.3f} deg)  cost {result.cost.total:.6g}  "
        f"max error {1e3 * result.position_error.max():.3f} mm  "
        f"reached {int(result.reachable.sum())}/{len(result.reachable)}"
    )


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="40 frames, 2 restarts")
    parser.add_argument("--skip-paper", action="store_true", help="only the default method")
    parser.add_argument("--skip-scaling", action="store_true")
    args = parser.parse_args(argv)
    frames, restarts, iterations = (40, 2, 30) if args.quick else (200, 8, 100)
    robot = load_robot("iiwa14")
    demo, model = reference_problem(frames)
    print(
        f"reference: {demo.num_frames}-frame handover, table-left cell, iiwa14, "
        f"{restarts} restarts, seed 0, max {iterations} iterations"
    )
    figures = {"frames": frames, "restarts": restarts}
    default, default_s = run(
        "default", demo, model, robot, restarts=restarts, max_iterations=iterations
    )
    describe("default", default, default_s)
    figures.update(
        default_s=default_s,
        default_cost=default.cost.total,
        default_evaluations=default.evaluations,
        default_frame_solves=default.frame_solves,
        default_workers=default.metadata.get("workers"),
    )
    if not args.skip_paper:
        paper, paper_s = run(
            "paper", demo, model, robot, restarts=restarts, max_iterations=iterations, workers=1
        )
        describe("paper", paper, paper_s)
        # The default again, after the long paper run: the machine is shared,
        # so the ratio uses the mean of the two default runs around it.
        again, again_s = run(
            "default", demo, model, robot, restarts=restarts, max_iterations=iterations
        )
        describe("default", again, again_s)
        default_s = 0.5 * (default_s + again_s)
        figures.update(
            paper_s=paper_s,
            paper_cost=paper.cost.total,
            paper_evaluations=paper.evaluations,
            paper_frame_solves=paper.frame_solves,
            default_s=default_s,
            default_runs_s=[figures["default_s"], again_s],
            ratio=paper_s / default_s,
            cost_change=(default.cost.total - paper.cost.total) / abs(paper.cost.total),
        )
        print(
            f"ratio paper/default: {figures['ratio']:.1f}x; default cost vs paper: "
            f"{100 * figures['cost_change']:+.3f} %"
        )
    if not args.skip_scaling:
        sizes = (25, 50, 100) if args.quick else (50, 100, 200, 400)
        counts = (1, 2, 4) if args.quick else (1, 4, 8, 16)
        by_frames = {}
        for n in sizes:
            d, m = reference_problem(n)
            _, s = run("default", d, m, robot, restarts=restarts, max_iterations=iterations)
            by_frames[n] = s
        by_restarts = {}
        for r in counts:
            _, s = run("default", demo, model, robot, restarts=r, max_iterations=iterations)
            by_restarts[r] = s
        print(
            "default time vs frames:   "
            + ", ".join(
                f"{n}: {s:.2f} s ({s / n * 1e3:.1f} ms/frame)" for n, s in by_frames.items()
            )
        )
        print(
            "default time vs restarts: "
            + ", ".join(f"{r}: {s:.2f} s ({s / r:.2f} s/restart)" for r, s in by_restarts.items())
        )
        figures.update(seconds_by_frames=by_frames, seconds_by_restarts=by_restarts)
    keys = ("paper_s", "default_s", "ratio", "paper_cost", "default_cost")
    print(json.dumps({k: figures.get(k) for k in keys} | {"details": figures}))
    return figures


if __name__ == "__main__":
    main()
