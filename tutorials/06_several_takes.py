"""Tutorial 6: one cell layout for several takes of a task (one θ for every take).

A cell is laid out once; then the task is done in it again and again, never
twice the same way. Here five takes of a handover were recorded in one room
(one motion-capture frame): the two people stood a little differently each
time (where they met, which way they faced, how far apart, how high). Each
take alone has its own best placement θ*_k; a layout chosen for one take may
serve another badly. ``optimize_placement([take, ...])`` finds the one θ that
minimises Φ(θ) = Σ_k φ_k(θ), and every take is measured there.

Printed: each take's φ at its own θ*_k and at the shared θ; the price of one
layout (Φ(shared) − Σ_k φ_k(θ*_k)); and the cross table, Φ at each θ*_k (what
laying the cell out for take k alone would cost the others).

Writes out/06_several_takes/: shared/ (one result file per take,
``MultiTakeResult.load`` reads it back), summary.txt, placements.png.

    python tutorials/06_several_takes.py [--quick]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from drake_collab import (
    Cell,
    HumanWorkspaceModel,
    PlacementCost,
    Scenario,
    load_robot,
    optimize_placement,
    synthetic,
)
from drake_collab.report.plots import plot_placements
from drake_collab.search.answer import final_evaluation

NAME = "06_several_takes"


def recorded_takes(count: int, rate_hz: float) -> list:
    """``count`` handovers in one room, each with its own small differences."""
    rng = np.random.default_rng(7)
    takes = []
    for k in range(count):
        demo = synthetic.handover(
            origin=rng.normal(0.0, 0.08, size=2),  # where they met [m]
            heading=rng.normal(0.0, np.deg2rad(8.0)),  # which way they faced [rad]
            distance=rng.uniform(0.7, 0.9),  # how far apart they stood [m]
            height=rng.uniform(0.95, 1.1),  # the handover's height [m]
            seed=k,
        )
        takes.append(replace(demo.smoothed(0.1).resample(rate_hz), name=f"take_{k}"))
    return takes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 takes at 8 Hz, 1 short restart")
    args = parser.parse_args(argv)
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    takes = recorded_takes(3 if args.quick else 5, 8.0 if args.quick else 30.0)
    robot = load_robot("iiwa14")
    cell = Cell.table_left()
    points = synthetic.workspace_recording(cell, num_points=400 if args.quick else 2000)
    model = HumanWorkspaceModel(random_state=0).fit(points)
    scenario = Scenario(
        restarts=1 if args.quick else 6, max_iterations=10 if args.quick else 60, cell=cell
    )

    # Each take alone: its own best placement θ*_k.
    started = time.perf_counter()
    alone = [
        optimize_placement(take, model, robot=robot, scenario=scenario, progress=False)
        for take in takes
    ]
    alone_time = time.perf_counter() - started
    # All takes together: the one θ that serves them all.
    started = time.perf_counter()
    shared = optimize_placement(takes, model, robot=robot, scenario=scenario, progress=False)
    shared_time = time.perf_counter() - started
    print(shared.summary())

    # Φ wherever we look, with the same cost the searches used (Drake's IK
    # polishing the batched path, as every result reports).
    costs = [
        PlacementCost.for_scenario(shared.scenario, demo=t, workspace_model=model, robot=robot)
        for t in takes
    ]
    frames = sum(t.num_frames for t in takes)

    def at(theta) -> tuple[float, int]:
        """Φ(θ) and the frames reached over every take."""
        finals = [final_evaluation(cost, theta) for cost in costs]
        return sum(f.total for f in finals), sum(int(f.ik.success.sum()) for f in finals)

    lines = ["take      φ_k(θ*_k)   φ_k(shared)   reached at shared   joint margin [deg]"]
    for name, own, there in zip(shared.names, alone, shared.takes, strict=True):
        lines.append(
            f"{name:8s} {own.cost.total:11.4g} {there.cost.total:13.4g} "
            f"{int(there.reachable.sum()):>10d}/{len(there.reachable):<8d}"
            f"{np.rad2deg(there.joint_margin.min()):10.1f}"
        )
    best_alone = sum(r.cost.total for r in alone)
    lines.append(
        f"Φ(shared) = {shared.cost.total:.5g}; Σ_k φ_k(θ*_k) = {best_alone:.5g}; price of one "
        f"layout = {shared.cost.total - best_alone:.4g}"
    )
    lines.append("the cell laid out for one take only: Φ over all takes, frames reached")
    for name, own in zip(shared.names, alone, strict=True):
        total, reached = at(own.theta)
        lines.append(f"  θ*_{name}: Φ = {total:.5g}, {reached}/{frames} frames")
    lines.append(
        f"  shared θ: Φ = {shared.cost.total:.5g}, "
        f"{sum(int(r.reachable.sum()) for r in shared)}/{frames} frames"
    )
    spread = max(np.hypot(r.theta.x - shared.theta.x, r.theta.y - shared.theta.y) for r in alone)
    lines.append(
        f"the takes' θ*_k lie within {100 * spread:.1f} cm of the shared θ; search time: "
        f"{len(takes)} takes alone {alone_time:.1f} s, together {shared_time:.1f} s"
    )
    text = "\n".join(lines)
    print(text)
    (out / "summary.txt").write_text(shared.summary() + "\n" + text + "\n")
    shared.save(out / "shared", overwrite=True)
    plot_placements(dict(zip(shared.names, shared.takes, strict=True)), cells=cell,
                    path=out / "placements.png")  # fmt: skip
    print(f"wrote {out}/: {', '.join(sorted(p.name for p in out.iterdir()))}")


if __name__ == "__main__":
    main()
