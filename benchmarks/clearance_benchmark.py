"""What the clearance terms cost per evaluation, side by side in one run.

The placement benchmark's reference problem (200-frame handover, iiwa14) in
the table-left cell: one evaluation of φ and its exact gradient
(``PlacementCost.evaluate_with_gradient``) with the clearance terms (the cell's
tables and the partner's wrist) and without them (α_clear = 0), alternated
so that the shared machine's load hits both alike. Also the exact SceneGraph
clearances of the answer, as the result reports them. Prints the times, the
ratio and a JSON line.

    python benchmarks/clearance_benchmark.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
from placement_benchmark import reference_problem

from drake_collab import Cell, CostWeights, PlacementCost, load_robot
from drake_collab.drake.clearance import cell_clearance, exempt_link_frames, human_clearance


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args(argv)
    robot = load_robot("iiwa14")
    cell = Cell.table_left()
    demo, model = reference_problem(200)
    theta = np.array([0.27, 0.06, -0.59])  # near the reference optimum
    aware = PlacementCost(robot, demo, model, cell=cell)
    blind = PlacementCost(robot, demo, model, weights=replace(CostWeights(), clearance=0.0))
    times: dict[str, list[float]] = {"with clearance": [], "without": []}
    for cost in (aware, blind):  # warm up (chains, capsules)
        cost.evaluate_with_gradient(theta)
    for _ in range(args.repeats):
        for label, cost in (("with clearance", aware), ("without", blind)):
            start = time.perf_counter()
            cost.evaluate_with_gradient(theta)
            times[label].append(time.perf_counter() - start)
    median = {k: float(np.median(v)) for k, v in times.items()}
    ratio = median["with clearance"] / median["without"]
    q = aware.evaluate(theta, backend="batch").ik.q
    with_cell = load_robot("iiwa14", cell=cell)
    start = time.perf_counter()
    exact_cell = cell_clearance(with_cell, q)
    cell_s = time.perf_counter() - start
    start = time.perf_counter()
    exact_human = human_clearance(
        robot,
        q,
        human=aware.placed(theta).human,
        in_zone=aware.in_zone,
        exempt_frames=exempt_link_frames(robot, aware.clearance_config.exempt_links),
    )
    human_s = time.perf_counter() - start
    print(f"evaluate_with_gradient, 200 frames, median of {args.repeats}: "
          f"{1e3 * median['with clearance']:.1f} ms with the clearance terms, "
          f"{1e3 * median['without']:.1f} ms without: ratio {ratio:.2f}")  # fmt: skip
    print(f"exact SceneGraph clearances of one answer: cell {1e3 * cell_s:.0f} ms "
          f"(min {100 * exact_cell.min():.1f} cm), partner {1e3 * human_s:.0f} ms "
          f"(min {100 * exact_human.min():.1f} cm)")  # fmt: skip
    figures = {"with_ms": 1e3 * median["with clearance"], "without_ms": 1e3 * median["without"],
               "ratio": ratio, "exact_cell_s": cell_s, "exact_human_s": human_s}  # fmt: skip
    print(json.dumps(figures))
    return figures


if __name__ == "__main__":
    main()
