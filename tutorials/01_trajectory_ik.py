"""Tutorial 1: follow a line and a circle with the iiwa14 and the LWR 4+ (the paper's 4.1).

Before placing whole demonstrations, check that the arms can track a hand path
at all. A synthetic hand draws a straight line and a vertical circle in front
of each robot; :func:`drake_collab.solve_trajectory_ik` solves every frame
with Drake's ``InverseKinematics`` (soft mode: the errors are costs, so every
frame gets the nearest reachable pose), warm-started from the frame before.
The per-frame errors are measured by forward kinematics and plotted.

Writes out/01_trajectory_ik/: <robot>_<path>_errors.png and
<robot>_<path>_joints.csv for robot in (iiwa14, lwr4), path in (line, circle).

    python tutorials/01_trajectory_ik.py [--quick] [--meshcat]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from drake_collab import IkConfig, load_robot, solve_trajectory_ik, synthetic
from drake_collab.cli.quickstart import write_joint_csv
from drake_collab.report.plots import plot_tracking_errors

NAME = "01_trajectory_ik"
ROBOTS = ("iiwa14", "lwr4")
BASE_LINKS = {"iiwa14": "iiwa_link_0", "lwr4": "lwr_link_0"}  # what gets welded to the floor


def hand_paths(rate_hz: float) -> dict:
    """The two toy paths, in the robot's frame (base at the origin, facing +x) [m].

    The demonstrator stands across from the robot and faces it (heading = π):
    the default hand orientation then points the flange away from the base,
    as a robot reaching forward holds it.
    """
    facing_robot = np.pi
    return {
        # 0.58 m long, rising 0.3 m: a rest-to-rest (minimum-jerk) reach in 2 s.
        "line": synthetic.line(
            start=(0.5, -0.25, 0.45),
            end=(0.6, 0.25, 0.75),
            duration=2.0,
            rate_hz=rate_hz,
            heading=facing_robot,
        ),  # fmt: skip
        # Radius 0.15 m at 0.6 m in front, 0.6 m high, one turn in 4 s.
        "circle": synthetic.circle(
            center=(0.6, 0.0, 0.6),
            radius=0.15,
            duration=4.0,
            rate_hz=rate_hz,
            heading=facing_robot,
        ),  # fmt: skip
    }


def show_in_meshcat(runs: dict, paths: dict) -> None:
    """Both arms side by side in one Drake diagram, replaying each path in turn."""
    from pydrake.geometry import MeshcatVisualizer, Rgba
    from pydrake.math import RigidTransform
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from drake_collab.drake.robot import models_path, register_package
    from drake_collab.report.meshcat import keep_open, start_meshcat
    from drake_collab.schema.robot_source import SHIPPED_MODELS

    meshcat = start_meshcat()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    # The IK was solved with each base at the origin; moving a base 0.7 m
    # sideways moves its whole reached path by the same 0.7 m.
    offsets = {"iiwa14": np.array([0.0, -0.7, 0.0]), "lwr4": np.array([0.0, 0.7, 0.0])}
    instances = {}
    for name in ROBOTS:
        (instances[name],) = parser.AddModels(url=SHIPPED_MODELS[name][0])
        base = plant.GetFrameByName(BASE_LINKS[name], instances[name])
        plant.WeldFrames(plant.world_frame(), base, RigidTransform(offsets[name]))
    plant.Finalize()
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    for name in ROBOTS:
        for shape, traj in paths.items():
            points = (traj.positions + offsets[name]).T  # Meshcat wants (3, N)
            meshcat.SetLine(f"/targets/{name}/{shape}", points, 2.0, Rgba(0.1, 0.3, 0.9, 1))
    # Line first, then circle: one recording, played in the browser's controls.
    visualizer.StartRecording(set_transforms_while_recording=False)
    t_start = 0.0
    for shape, traj in paths.items():
        for k, t in enumerate(traj.times):
            for name in ROBOTS:
                plant.SetPositions(plant_context, instances[name], runs[name, shape].q[k])
            context.SetTime(t_start + t)
            diagram.ForcedPublish(context)
        t_start += traj.times[-1] + 0.5
    visualizer.StopRecording()
    visualizer.PublishRecording()
    print(f"Meshcat: iiwa14 on the right (y < 0), LWR 4+ on the left; open {meshcat.web_url()}")
    keep_open()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="10 Hz instead of 100 Hz (tests)")
    parser.add_argument("--meshcat", action="store_true", help="replay in a live Meshcat viewer")
    args = parser.parse_args(argv)
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    paths = hand_paths(rate_hz=10.0 if args.quick else 100.0)
    # Soft IK: position and orientation errors are weighted costs, joint
    # limits are hard bounds. 1e4 /m² vs 100 /rad²: 1 mm weighs like 0.57°.
    # A frame counts as reached within 1 mm per axis and 1°.
    config = IkConfig(
        mode="soft",
        position_weight=1e4,
        orientation_weight=100.0,
        position_tolerance=1e-3,
        orientation_tolerance=np.deg2rad(1.0),
    )
    runs = {}
    for name in ROBOTS:
        robot = load_robot(name)
        worst_mm, worst_deg = 0.0, 0.0
        for shape, traj in paths.items():
            started = time.perf_counter()
            ik = solve_trajectory_ik(robot, traj.positions, traj.quaternions, config=config)
            seconds = time.perf_counter() - started
            runs[name, shape] = ik
            figure = out / f"{name}_{shape}_errors.png"
            plot_tracking_errors(
                traj.times, ik.position_error, ik.orientation_error,
                title=f"{name} following the {shape} ({traj.num_frames} frames)", path=figure,
            )  # fmt: skip
            table = out / f"{name}_{shape}_joints.csv"
            write_joint_csv(table, traj.times, robot.joint_names, ik.q, ik.success,
                            ik.position_error, ik.orientation_error)  # fmt: skip
            print(f"  {name} {shape}: {int(ik.success.sum())}/{traj.num_frames} frames reached "
                  f"in {seconds:.2f} s -> wrote {figure}, {table}")  # fmt: skip
            worst_mm = max(worst_mm, 1e3 * ik.position_error.max())
            worst_deg = max(worst_deg, np.rad2deg(np.nanmax(ik.orientation_error)))
        print(f"{name}: max position error {worst_mm:.4f} mm, "
              f"max orientation error {worst_deg:.4f} deg")  # fmt: skip

    if args.meshcat:
        show_in_meshcat(runs, paths)


if __name__ == "__main__":
    main()
