"""Tutorial 5: a real human-human handover placed in two cells, both roles (paper Figs. 5-6).

The paper's table-left / table-right experiment on a recording nobody on
this project made: one handover of the KTH Handovers@RPL dataset (two people,
a baton, Motive at 120 Hz; see ../shared/realdata/README.md for its source
and licence). The take starts and ends with the hands at rest: its active
part is kept (`CollaborativeDemo.active_segment`). Which partner should the
robot replace, the giver or the taker? `optimize_roles` places both and ranks
them: requirements first (every frame reached, joints 10° clear of their
limits, the human where humans work), then the cost.

Writes out/05_real_handover/: placements.png (best role, both cells),
roles_<cell>.txt (both roles' summaries), result_<cell>.npz (the best) and
report_<cell>/index.html (figures, 3-D scene, retiming).

    python tutorials/05_real_handover.py [--quick] [--data PATH]

Without the data (../shared/realdata/kth_handover_sample beside the project,
or --data) it says so and exits.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from drake_collab import Cell, HumanWorkspaceModel, load_robot, synthetic
from drake_collab.datasets import kth_handover
from drake_collab.report.plots import plot_placements
from drake_collab.report.site import write_report
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.search.roles import optimize_roles

NAME = "05_real_handover"
DEFAULT_DATA = (
    Path(__file__).resolve().parents[1].parent / "shared" / "realdata" / "kth_handover_sample"
)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 Hz, one short restart")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA,
                        help="the KTH handover folder (30 CSV files)")  # fmt: skip
    args = parser.parse_args(argv)
    if not args.data.is_dir():
        print(f"skipped: no KTH handover sample at {args.data} (pass --data PATH)")
        return 0
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    # The robot part is the giver's right hand (the taker's is the human part);
    # optimize_roles also tries the robot as the taker. The sample holds 76 dropped
    # frames its export filled by repeating the last one, and a three-frame glitch
    # that turns the giver's wrist at 2050°/s: the reader names both. despike=True
    # interpolates the held frames; smoothing over 0.1 s takes out the glitch, which
    # no arm could follow at the recorded speed.
    take = kth_handover(args.data, robot="giver", despike=True)
    demo = take.active_segment().smoothed(0.1).resample(6.0 if args.quick else 30.0)
    print(f"KTH handover: {take.duration:.2f} s recorded, active part "
          f"{demo.times[0]:.2f}-{demo.times[-1]:.2f} s, {demo.num_frames} frames")  # fmt: skip
    robot = load_robot("iiwa14")
    cells = {"table_left": Cell.table_left(), "table_right": Cell.table_right()}
    best = {}
    for name, cell in cells.items():
        points = synthetic.workspace_recording(cell, num_points=600 if args.quick else 2000)
        model = HumanWorkspaceModel(random_state=0).fit(points)
        model.save(out / f"workspace_model_{name}.json", overwrite=True)
        started = time.perf_counter()
        # People hand over faster than a KUKA joint turns: the timing requirement
        # (at most 1.5× slower than the demonstration) comes after reach, safety,
        # the joint margin and the human's comfort, and is met where they allow.
        ranked = optimize_roles(
            demo, model, robot=robot, cell=cell, seed=0, progress=False,
            restarts=1 if args.quick else 8, max_iterations=10 if args.quick else 100,
            # (--quick, for the tests: one start per repair phase.)
            requirements=RequirementsConfig(phase_starts=1 if args.quick else 2),
        )  # fmt: skip
        lines = [f"{name}: {time.perf_counter() - started:.1f} s for both roles"]
        for rank, answer in enumerate(ranked, 1):
            met = f"{sum(r.met for r in answer.requirements)}/{len(answer.requirements)}"
            lines.append(f"#{rank}: the robot as the {answer.robot_part} "
                         f"({met} requirements met; {answer.why})")  # fmt: skip
            lines.append(answer.result.summary())
        text = "\n".join(lines)
        print(text)
        (out / f"roles_{name}.txt").write_text(text + "\n")
        best[name] = ranked[0].result
        path = ranked[0].result.save(out / f"result_{name}.npz", overwrite=True)
        write_report(path, out / f"report_{name}", robot=robot, cell=cell,
                     workspace=out / f"workspace_model_{name}.json",
                     landscape_resolution=5 if args.quick else 21)  # fmt: skip
    plot_placements(best, cells=cells, path=out / "placements.png")
    print(f"wrote {out}/: {', '.join(sorted(p.name for p in out.iterdir()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
