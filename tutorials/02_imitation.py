"""Tutorial 2: imitation from arbitrary locations (the paper's 4.2.1).

A person drew the same circle three times, at three places in the motion-capture
room and facing three directions. Where a demonstration was recorded says
nothing about where the robot should do it: :func:`drake_collab.optimize_placement`
searches the floor placement θ = (x, y, yaw) of each demonstration in the
robot's cell, so all three should land on the same robot motion. We print the
pairwise maximum distance between the three placed paths and draw them.

Writes out/02_imitation/: demonstrations.png (the takes as recorded),
placements.png (the three placements side by side) and result_<A|B|C>.npz.

    python tutorials/02_imitation.py [--quick] [--meshcat]
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from drake_collab import (
    CollaborativeDemo,
    CostWeights,
    HumanWorkspaceModel,
    Trajectory,
    load_robot,
    optimize_placement,
    synthetic,
)
from drake_collab.report.plots import plot_placements

NAME = "02_imitation"
# Where each take was recorded: circle centre (x, y, z) [m] and heading [rad].
TAKES = {
    "A": ((2.0, 1.0, 1.0), 0.3),
    "B": ((-1.5, 0.5, 1.0), 2.0),
    "C": ((0.2, -3.0, 1.0), -1.2),
}


def circle_demo(center, heading, rate_hz: float) -> CollaborativeDemo:
    """One take: the hand draws a 0.12 m circle; its "human part" is the demonstrator.

    There is no second person here, so the human part is the demonstrator's
    body, standing 0.45 m behind the circle's plane. The workspace term then
    puts the person where people stand in the cell, which fixes the heading
    the circle is drawn at.
    """
    circle = synthetic.circle(
        center=center, radius=0.12, heading=heading, duration=3.0, rate_hz=rate_hz
    )
    facing = np.array([np.cos(heading), np.sin(heading), 0.0])
    body = np.tile(np.asarray(center) - 0.45 * facing, (circle.num_frames, 1))
    return CollaborativeDemo(Trajectory(circle.times, body), circle, name=f"circle {heading:+.1f}")


def plot_demonstrations(demos: dict, path: Path) -> None:
    """Top view of the takes as recorded, in the motion-capture room's frame."""
    fig, ax = plt.subplots(figsize=(6, 6))
    for name, demo in demos.items():
        p, body = demo.robot.positions, demo.human.positions[0]
        (line,) = ax.plot(p[:, 0], p[:, 1], linewidth=2, label=f"take {name}")
        ax.plot(*body[:2], "o", color=line.get_color())
        ax.annotate(f"{name}: demonstrator", body[:2], textcoords="offset points", xytext=(6, 6))
    ax.set(xlabel="x [m]", ylabel="y [m]", aspect="equal",
           title="the takes as recorded (top view: a vertical circle is a line)")  # fmt: skip
    ax.grid(alpha=0.3)
    ax.legend()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="4 Hz, one short restart: a smoke test, not converged"
    )
    parser.add_argument("--meshcat", action="store_true", help="show take A in a live Meshcat")
    args = parser.parse_args(argv)
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    # 8 Hz (25 frames over 3 s) is plenty for a slow circle: the cost is a
    # sum over frames, and each frame costs one IK solve per evaluation.
    # Restarts run in parallel (one process per core); with 2 restarts take A
    # was seen to stop in a local minimum 9 cm off, 4 always agreed.
    rate_hz, restarts, max_iterations = (4.0, 1, 15) if args.quick else (8.0, 4, 100)
    demos = {name: circle_demo(c, h, rate_hz) for name, (c, h) in TAKES.items()}
    plot_demonstrations(demos, out / "demonstrations.png")

    # Where people stand in this cell: 1 m in front of the robot (x, y) [m].
    # (Tutorial 3 fits the model to a simulated recording of a real cell.)
    standing = np.random.default_rng(0).normal([1.0, 0.0], 0.05, size=(300, 2))
    model = HumanWorkspaceModel(n_components=1, random_state=0).fit(standing)
    # The log density keeps a gradient far from the people's spot, where the
    # random starts land (the paper's plain density is flat there).
    weights = CostWeights(human=2.0, human_term="log_density")
    robot = load_robot("iiwa14")

    results = {}
    for name, demo in demos.items():
        started = time.perf_counter()
        results[name] = optimize_placement(
            demo, model, robot=robot, weights=weights, restarts=restarts, seed=0,
            max_iterations=max_iterations, progress=False,
        )  # fmt: skip
        t = results[name].theta
        print(f"take {name}: theta* = ({t.x:+.3f} m, {t.y:+.3f} m, "
              f"{np.rad2deg(t.yaw):+.1f} deg) in {time.perf_counter() - started:.1f} s, "
              f"{int(results[name].reachable.sum())}/{demo.num_frames} frames reached")  # fmt: skip
        path = results[name].save(out / f"result_{name}.npz", overwrite=True)
        print(f"  wrote {path}")

    # Same motion for the robot: the placed paths agree frame by frame.
    print("pairwise max distance between the placed robot paths:")
    for a, b in itertools.combinations(results, 2):
        pa = results[a].placed_demo.robot.positions
        pb = results[b].placed_demo.robot.positions
        print(f"  {a}-{b}: {1e3 * np.linalg.norm(pa - pb, axis=1).max():.2f} mm")

    plot_placements({f"take {k}": r for k, r in results.items()}, path=out / "placements.png")
    print(f"wrote {out / 'demonstrations.png'}, {out / 'placements.png'}")

    if args.meshcat:
        from drake_collab.report.meshcat import keep_open, show_result, start_meshcat

        meshcat = start_meshcat()
        show_result(meshcat, results["A"], robot=robot, workspace_model=model)
        print(f"take A placed, playing at {meshcat.web_url()}")
        keep_open()


if __name__ == "__main__":
    main()
