"""What the requirements and the tempo term cost and buy, side by side in one run.

For make demo's handover (121 frames, table-left cell) and the KTH real
handover sample (robot = giver, its active part, 30 Hz), each placed with

* ``paper terms``: the paper's terms exactly (``CostWeights.paper()``, no joint
  margin, no clearance or comfort wall),
* ``default``: the requirements (10° joint margin inside IK, the comfort wall,
  the clearance from the partner), no tempo term,
* ``tempo``: the same with the tempo term (α_tempo = 1),

it prints frames reached, max error, the smallest joint margin and its joint,
the human's Mahalanobis distance to where humans work, the peak joint speed
at the demonstrated timing, the retimed slowdown, and the wall time, then a
JSON line.

    python benchmarks/requirements_benchmark.py [--quick] [--kth PATH]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

from drake_collab import (
    Cell,
    CostWeights,
    HumanWorkspaceModel,
    Scenario,
    load_robot,
    optimize_placement,
    synthetic,
)
from drake_collab.schema.solvers import placement_ik_config

KTH = Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "kth_handover_sample"


def problems(quick: bool, kth: Path) -> dict:
    cell = Cell.table_left()
    points = synthetic.workspace_recording(cell, num_points=2000, seed=0)
    model = HumanWorkspaceModel(random_state=0).fit(points)
    handover = synthetic.handover(seed=0).smoothed(0.1).resample(15.0 if quick else 60.0)
    out = {"make demo handover": (handover, model, cell)}
    if kth.is_dir():
        from drake_collab.datasets import kth_handover

        demo = kth_handover(kth, robot="giver").active_segment().smoothed(0.1)
        demo = demo.resample(10.0 if quick else 30.0)
        # Humans work where the taker stands in this cell (the sample's own recording
        # has no separate workspace take): a cloud around the taker's start.
        rng = np.random.default_rng(0)
        cloud = rng.normal(demo.human.positions[0], [0.08, 0.08, 0.05], size=(800, 3))
        out["KTH handover (giver)"] = (demo, HumanWorkspaceModel(random_state=0).fit(cloud), cell)
    return out


def variants() -> dict[str, Scenario]:
    base = Scenario(restarts=8, seed=0)
    paper_ik = replace(placement_ik_config(), joint_margin=0.0)
    return {
        "paper terms": replace(base, weights=CostWeights.paper(), ik=paper_ik),
        "default": base,
        "tempo": replace(base, weights=replace(CostWeights(), tempo=1.0)),
    }


def run(demo, model, scenario, robot) -> dict:
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = optimize_placement(demo, model, robot=robot, scenario=scenario, progress=False)
    seconds = time.perf_counter() - start
    margin = result.joint_margin
    frame, joint = np.unravel_index(int(np.argmin(margin)), margin.shape)
    try:
        slowdown = result.retime(robot=robot).slowdown
    except Exception as err:  # noqa: BLE001 - reported, not fatal
        slowdown = float("nan")
        print(f"    retime failed: {err}")
    return {
        "reached": f"{int(result.reachable.sum())}/{len(result.reachable)}",
        "max_error_mm": 1e3 * float(result.position_error.max()),
        "min_margin_deg": float(np.rad2deg(margin[frame, joint])),
        "min_margin_joint": result.joint_names[joint],
        "human_sigma": result.human_comfort,
        "peak_speed_ratio": float(result.velocity_check().max_ratio.max()),
        "slowdown": float(slowdown),
        "seconds": seconds,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--kth", type=Path, default=KTH)
    args = parser.parse_args(argv)
    robot = load_robot("iiwa14")
    table: dict[str, dict[str, dict]] = {}
    for name, (demo, model, _) in problems(args.quick, args.kth).items():
        print(f"{name}: {demo.num_frames} frames, {demo.duration:.2f} s")
        table[name] = {}
        for label, scenario in variants().items():
            if args.quick:
                scenario = replace(scenario, restarts=2)
            row = run(demo, model, scenario, robot)
            table[name][label] = row
            print(
                f"  {label:12s} reached {row['reached']:>8s}  max err {row['max_error_mm']:.3f} mm"
                f"  min margin {row['min_margin_deg']:5.1f}° ({row['min_margin_joint']})"
                f"  human {row['human_sigma']:.2f} σ"
                f"  peak speed {100 * row['peak_speed_ratio']:.0f} %"
                f"  slowdown {row['slowdown']:.2f}  {row['seconds']:.1f} s",
                flush=True,
            )
    print(json.dumps(table))
    return table


if __name__ == "__main__":
    main()
