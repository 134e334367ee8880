"""Tutorial 3: one handover, two cells: table on the left vs on the right (paper 4.2.2, Figs. 5-6).

The same human-human handover is placed in two robot cells that differ only
in where a table stands. Where people work in each cell is learnt from a
(simulated) recording of a person working there: a Gaussian mixture fitted
by EM (:class:`drake_collab.HumanWorkspaceModel`). The optimal placement
then moves and turns the demonstration so that the human partner starts
where people do work in that cell, while the iiwa still tracks its part: the
two answers mirror each other as the cells do (y -> -y).

Writes out/03_handover/: placements.png (the two placements side by side),
workspace_table_<left|right>.png, result_table_<left|right>.npz and .txt
(the summary), scene_table_<left|right>.html (3D views, open in a browser).

    python tutorials/03_handover.py [--quick] [--meshcat]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from drake_collab import Cell, HumanWorkspaceModel, load_robot, optimize_placement, synthetic
from drake_collab.report.meshcat import export_html, keep_open, show_result, start_meshcat
from drake_collab.report.plots import plot_placements, plot_workspace_model

NAME = "03_handover"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="10 Hz, one short restart: a smoke test"
    )
    parser.add_argument(
        "--meshcat", action="store_true", help="keep both 3D views live until Ctrl-C"
    )
    args = parser.parse_args(argv)
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    # The recorded take: 2 s at 120 Hz with 1 mm mocap noise (about 1 deg on
    # the wrist's orientation). Smooth it first (a 0.1 s Savitzky-Golay window),
    # or the arm would faithfully reproduce the jitter; then resample to 60 Hz
    # (121 frames; the reach, about 0.8 s, gets 48 of them).
    rate_hz = 10.0 if args.quick else 60.0
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(rate_hz)
    robot = load_robot("iiwa14")
    cells = {"table_left": Cell.table_left(), "table_right": Cell.table_right()}

    results, models = {}, {}
    for name, cell in cells.items():
        # A person working in the cell, 2000 hand samples at 30 Hz (about a
        # minute); the number of Gaussians is chosen by BIC.
        points = synthetic.workspace_recording(cell, num_points=400 if args.quick else 2000)
        models[name] = model = HumanWorkspaceModel(random_state=0).fit(points)
        plot_workspace_model(model, points=points, cell=cell, path=out / f"workspace_{name}.png")

        started = time.perf_counter()
        results[name] = result = optimize_placement(
            demo, model, robot=robot, seed=0, progress=False,
            restarts=1 if args.quick else 8, max_iterations=15 if args.quick else 100,
        )  # fmt: skip
        # "joint speed" in the summary: a human hand moves faster than the
        # iiwa's joints may; above 100 % the robot has to replay the take slower.
        print(f"--- {name} ({model.n_components_} Gaussians, "
              f"{time.perf_counter() - started:.1f} s)\n{result.summary()}")  # fmt: skip
        result.save(out / f"result_{name}.npz", overwrite=True)
        (out / f"result_{name}.txt").write_text(result.summary() + "\n")

    # Paper Figs. 5-6: same demonstration, mirrored cells, mirrored placements.
    for name, result in results.items():
        x, y, _ = result.placed_demo.human.positions[0]
        print(f"{name}: the human partner starts at x* = ({x:+.2f} m, {y:+.2f} m)")
    plot_placements(results, cells=cells, path=out / "placements.png")

    # One Meshcat per view: a Meshcat holds one animation (the arm replaying
    # its joint trajectory at the demonstrated timing), and each HTML file is
    # a self-contained snapshot of one Meshcat, animation included.
    viewers = []
    for name, result in results.items():
        meshcat = start_meshcat()
        show_result(meshcat, result, robot=robot, workspace_model=models[name], cell=cells[name])
        export_html(meshcat, out / f"scene_{name}.html", overwrite=True)
        viewers.append((name, meshcat))

    written = sorted(p.name for p in out.iterdir())
    print(f"wrote {out}/: {', '.join(written)}")

    if args.meshcat:
        for name, meshcat in viewers:
            print(f"{name}: {meshcat.web_url()}")
        keep_open()


if __name__ == "__main__":
    main()
