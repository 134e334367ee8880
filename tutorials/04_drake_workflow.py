"""Tutorial 4: drake_collab inside your own Drake diagram.

You already have a Drake model of your cell: a table with an iiwa bolted on
top, a side table, a box. Nothing has to be rebuilt for drake_collab:

1. build the diagram as usual (DiagramBuilder, AddMultibodyPlantSceneGraph,
   Parser, welds, your own MeshcatVisualizer), Finalize and Build;
2. wrap the iiwa with ``Robot.from_plant`` (IK then moves only its joints;
   the box, the tables and anything else keep their poses from your context);
3. ``optimize_placement`` a handover demonstration for it;
4. play ``result.joint_trajectory()`` through your own diagram and record it
   in your own Meshcat.

Writes out/04_drake_workflow/: result.npz, summary.txt, joint_trajectory.csv,
scene.html (your diagram replaying the handover; open it in a browser).

    python tutorials/04_drake_workflow.py [--quick] [--meshcat]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, MeshcatVisualizer, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from drake_collab import Cell, HumanWorkspaceModel, Robot, Table, optimize_placement, synthetic
from drake_collab.cli.quickstart import write_joint_csv
from drake_collab.drake.robot import models_path, register_package
from drake_collab.report.meshcat import export_html, keep_open, start_meshcat

NAME = "04_drake_workflow"
MODELS = "package://drake_collab_models"
TABLE_TOP = 0.75  # [m] top surface of models/cell/table.sdf (1.2 m x 0.8 m footprint)
SIDE_TABLE = RigidTransform([0.0, 1.1, 0.0])  # [m] a second table, left of the robot
FPS = 30.0  # [1/s] frame rate of the recorded playback


def build_cell(meshcat):
    """The user's own diagram: two tables, an iiwa on the first one, a free box."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    parser.SetAutoRenaming(True)  # the same table file twice: "table", "table_1"
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (table,) = parser.AddModels(url=f"{MODELS}/cell/table.sdf")
    (side_table,) = parser.AddModels(url=f"{MODELS}/cell/table.sdf")
    (iiwa,) = parser.AddModels(url=f"{MODELS}/kuka_iiwa14/iiwa14.urdf")
    # The table's model frame is the centre of its floor footprint: put it at
    # the world origin, so world z = 0 is the floor.
    world = plant.world_frame()
    plant.WeldFrames(world, plant.GetFrameByName("__model__", table))
    plant.WeldFrames(world, plant.GetFrameByName("__model__", side_table), SIDE_TABLE)
    plant.WeldFrames(world, plant.GetFrameByName("iiwa_link_0", iiwa),
                     RigidTransform([0.0, 0.0, TABLE_TOP]))  # fmt: skip
    # A 10 cm, 0.5 kg box: a free body (6 DoF, 7 positions) that IK must leave alone.
    box = plant.AddRigidBody("box", plant.AddModelInstance("box"),
                             SpatialInertia.SolidBoxWithMass(0.5, 0.1, 0.1, 0.1))  # fmt: skip
    plant.RegisterVisualGeometry(box, RigidTransform(), Box(0.1, 0.1, 0.1), "box",
                                 np.array([0.8, 0.2, 0.2, 1.0]))  # fmt: skip
    plant.Finalize()
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    return diagram, plant, visualizer, iiwa, box


def the_cell_for_people() -> Cell:
    """The same cell as drake_collab sees it: where nobody can stand, where people work."""
    side = SIDE_TABLE.translation()
    return Cell(
        tables=(
            Table(center=(0.0, 0.0), size=(1.2, 0.8), height=TABLE_TOP),
            Table(center=(side[0], side[1]), size=(1.2, 0.8), height=TABLE_TOP),
        ),
        # A person works in front of the robot's table (its edge is at x = 0.6 m).
        work_spots=((0.9, -0.3, 1.0), (0.95, 0.0, 1.05), (0.9, 0.3, 1.0)),
        name="my_cell",
    )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="one short restart: a smoke test")
    parser.add_argument("--meshcat", action="store_true", help="keep the viewer open (Ctrl-C)")
    args = parser.parse_args(argv)
    out = Path("out") / NAME
    out.mkdir(parents=True, exist_ok=True)

    meshcat = start_meshcat()
    diagram, plant, visualizer, iiwa, box = build_cell(meshcat)
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    # The box waits on the side table; its pose is part of the context.
    plant.SetFreeBodyPose(plant_context, box,
                          SIDE_TABLE @ RigidTransform([0.2, 0.0, TABLE_TOP + 0.05]))  # fmt: skip

    # The robot is the iiwa in *this* plant. Its context is copied: IK never
    # writes into yours, and the box stays where the context has it.
    robot = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", plant_context=plant_context, model_instance=iiwa,
        name="iiwa14 on its table",
    )  # fmt: skip
    print(f"{robot}: shoulder (workspace centre) at {robot.workspace_center} m")

    # Heights. The motion-capture room's floor is z = 0, and so is this
    # diagram's world: the iiwa's base is 0.75 m up, on its table. A hand 1.1 m
    # above the floor in the take must be 1.1 m above the floor here too, so
    # the demonstration goes in as recorded: z_offset = 0. (Adding the table's
    # height would lift the handover to 1.85 m. z_offset is for heights measured
    # from elsewhere: a robot from load_robot() has its world at its own base,
    # so the same iiwa on a 0.75 m table would need z_offset = -0.75 there.)
    z_offset = 0.0
    # This take was recorded at a 1.1 m handover height: the hands start 0.25 m
    # lower, at 0.85 m, 10 cm above the table top. Smoothed like tutorial 3,
    # at 30 Hz (61 frames) also with --quick: that runs the same code path.
    demo = synthetic.handover(height=1.1, seed=0).smoothed(0.1).resample(30.0)
    cell = the_cell_for_people()
    points = synthetic.workspace_recording(cell, num_points=400 if args.quick else 2000)
    model = HumanWorkspaceModel(random_state=0).fit(points)

    result = optimize_placement(
        demo, model, robot=robot, z_offset=z_offset, seed=0, progress=False,
        restarts=1 if args.quick else 8, max_iterations=15 if args.quick else 100,
    )  # fmt: skip
    print(result.summary())
    result.save(out / "result.npz", overwrite=True)
    (out / "summary.txt").write_text(result.summary() + "\n")
    write_joint_csv(out / "joint_trajectory.csv", result.times, result.joint_names, result.q,
                    result.reachable, result.position_error, result.orientation_error)  # fmt: skip

    # Play the answer through the user's diagram. result.q's columns follow
    # robot.joint_names (base first); for this one iiwa instance that is the
    # instance's own position order, so SetPositions(context, iiwa, q) fits.
    everything = np.arange(plant.num_positions())
    assert np.array_equal(plant.GetPositionsFromArray(iiwa, everything), robot.position_indices)
    placed = result.placed_demo
    meshcat.SetLine("/demo/robot_part", placed.robot.positions.T, 3.0, Rgba(0.1, 0.3, 0.9, 1))
    meshcat.SetLine("/demo/human_part", placed.human.positions.T, 3.0, Rgba(0.9, 0.5, 0.1, 1))
    meshcat.SetObject("/demo/human_hand", Sphere(0.03), Rgba(0.9, 0.4, 0.1, 1))
    q_of_t = result.joint_trajectory()  # a PiecewisePolynomial, [rad] against [s]
    t0, t1 = result.times[0], result.times[-1]
    meshcat.SetCameraPose([2.4, -2.2, 2.0], [0.4, 0.0, 0.9])  # camera, target [m]
    visualizer.StartRecording(set_transforms_while_recording=False)
    for k in range(int(np.ceil((t1 - t0) * FPS)) + 1):
        t = min(t0 + k / FPS, t1)
        plant.SetPositions(plant_context, iiwa, q_of_t.value(t).ravel())
        # Meshcat files a publish at time s under frame floor(s * FPS): stay
        # clear of the frame edges, or rounding can put two frames in one.
        t_recording = (k + 1e-6) / FPS
        context.SetTime(t_recording)
        diagram.ForcedPublish(context)
        hand = [np.interp(t, placed.times, placed.human.positions[:, i]) for i in range(3)]
        meshcat.SetTransform("/demo/human_hand", RigidTransform(hand), t_recording)
    visualizer.StopRecording()
    visualizer.PublishRecording()
    html = export_html(meshcat, out / "scene.html", overwrite=True)
    print(f"wrote {out / 'result.npz'}, {out / 'summary.txt'}, "
          f"{out / 'joint_trajectory.csv'}, {html}")  # fmt: skip

    if args.meshcat:
        print(f"your diagram, replaying the handover: {meshcat.web_url()}")
        keep_open()


if __name__ == "__main__":
    main()
