"""Meshcat views (offline): what show_result / animate_optimization draw, record and export."""

from __future__ import annotations

import base64
import re
import struct

import numpy as np
import pytest
from pydrake.geometry import Meshcat
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_collab import (
    Cell,
    CollaborativeDemo,
    HumanWorkspaceModel,
    InvalidInputError,
    Placement,
    Robot,
    Trajectory,
    load_robot,
    optimize_placement,
)
from drake_collab.drake.robot import models_path, register_package
from drake_collab.exceptions import NotFittedError, RobotModelError
from drake_collab.report import meshcat as viz
from drake_collab.schema.cell import Pedestal, Wall

FPS = 30.0
DURATION = 1.5  # [s] of the tiny demonstration


def tiny_problem(robot, num=16):
    """A reachable robot part (FK of a smooth joint path) placed at a known θ, and a human."""
    theta = Placement(0.3, -0.2, 0.6)
    s = np.linspace(0.0, 1.0, num)[:, None]
    q_path = robot.rest_posture + 0.3 * np.sin(np.pi * s) * np.array(
        [1.0, 0.4, -0.5, 0.5, 0.3, -0.5, 0.2]
    )
    p_W = np.array([robot.end_effector_pose(q).translation() for q in q_path])
    human_W = np.array([1.05, 0.15, 1.0]) + s * (p_W[num // 2] - [1.05, 0.15, 1.0])
    X_DW = theta.to_transform().inverse()
    times = np.linspace(0.0, DURATION, num)
    demo = CollaborativeDemo(
        Trajectory(times, np.array([X_DW @ p for p in human_W])),
        Trajectory(times, np.array([X_DW @ p for p in p_W])),
        name="tiny",
    )
    rng = np.random.default_rng(0)
    model = HumanWorkspaceModel(n_components=2, random_state=0).fit(
        rng.normal([1.0, 0.1], 0.08, size=(200, 2))
    )
    return demo, model


@pytest.fixture(scope="module")
def problem(iiwa):
    demo, model = tiny_problem(iiwa)
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=2, max_iterations=3, seed=1, progress=False
    )
    return result, model


@pytest.fixture
def meshcat():
    return viz.start_meshcat()


# ----------------------------------------------------------- reading a StaticHtml back
def _msgpack(data: bytes):
    """A minimal MessagePack decoder (the subset Meshcat's messages use)."""
    pos = 0

    def take(n):
        nonlocal pos
        out = data[pos : pos + n]
        pos += n
        return out

    def unpack(fmt):
        return struct.unpack(">" + fmt, take(struct.calcsize(">" + fmt)))[0]

    def obj():
        b = take(1)[0]
        if b <= 0x7F:
            return b
        if b >= 0xE0:
            return b - 0x100
        if 0x80 <= b <= 0x8F:
            return {obj(): obj() for _ in range(b & 0x0F)}
        if 0x90 <= b <= 0x9F:
            return [obj() for _ in range(b & 0x0F)]
        if 0xA0 <= b <= 0xBF:
            return take(b & 0x1F).decode()
        simple = {0xC0: None, 0xC2: False, 0xC3: True}
        if b in simple:
            return simple[b]
        sized = {0xC4: "B", 0xC5: "H", 0xC6: "I", 0xD9: "B", 0xDA: "H", 0xDB: "I"}
        if b in sized:
            raw = take(unpack(sized[b]))
            return raw if b <= 0xC6 else raw.decode()
        numbers = {0xCA: "f", 0xCB: "d", 0xCC: "B", 0xCD: "H", 0xCE: "I", 0xCF: "Q",
                   0xD0: "b", 0xD1: "h", 0xD2: "i", 0xD3: "q"}  # fmt: skip
        if b in numbers:
            return unpack(numbers[b])
        if b in (0xDC, 0xDD):
            return [obj() for _ in range(unpack("H" if b == 0xDC else "I"))]
        if b in (0xDE, 0xDF):
            return {obj(): obj() for _ in range(unpack("H" if b == 0xDE else "I"))}
        fixext = {0xD4: 1, 0xD5: 2, 0xD6: 4, 0xD7: 8, 0xD8: 16}
        if b in fixext:
            take(1)
            return take(fixext[b])
        if b in (0xC7, 0xC8, 0xC9):
            n = unpack({0xC7: "B", 0xC8: "H", 0xC9: "I"}[b])
            take(1)
            return take(n)
        raise ValueError(f"msgpack byte 0x{b:02x} not handled")

    return obj()


def animation_in(html: str):
    """The set_animation message a StaticHtml replays, or None."""
    for chunk in re.findall(r'data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"', html):
        raw = base64.b64decode(chunk)
        if b"set_animation" in raw:
            message = _msgpack(raw)
            if message.get("type") == "set_animation":
                return message
    return None


def tracks_by_path(animation) -> dict[str, dict[str, list]]:
    return {
        a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]}
        for a in animation["animations"]
    }


# ---------------------------------------------------------------------------- tests
def test_start_meshcat_is_on_localhost_and_prints_its_url(capsys):
    meshcat = viz.start_meshcat()
    assert isinstance(meshcat, Meshcat)
    assert meshcat.web_url().startswith("http://localhost:")
    assert meshcat.web_url() in capsys.readouterr().out
    with pytest.raises(InvalidInputError, match="port"):
        viz.start_meshcat(port=-3)


def test_show_result_draws_robot_paths_workspace_and_cell(meshcat, problem, iiwa):
    result, model = problem
    cell = Cell.table_left()
    scene = viz.show_result(meshcat, result, robot=iiwa, workspace_model=model, cell=cell)
    # The robot is drawn from its own diagram: no second model is built.
    assert scene.diagram is iiwa.diagram and scene.scene_graph is iiwa.scene_graph
    assert scene.plant is iiwa.plant
    root = viz.RESULT_PATH
    expected = [
        "/drake/robot/iiwa14",  # the MeshcatVisualizer's robot geometry
        f"{root}/robot_target",
        f"{root}/robot_reached/path",
        f"{root}/robot_reached/frames/00000",
        f"{root}/human/path",
        f"{root}/human/start",
        f"{root}/human/hand",
        f"{viz.WORKSPACE_PATH}/component_0",
        f"{viz.WORKSPACE_PATH}/component_1",
        f"{viz.CELL_PATH}/table_0",
        f"{viz.CELL_PATH}/bounds",
    ]
    assert [p for p in expected if not meshcat.HasPath(p)] == []
    assert not meshcat.HasPath(f"{viz.WORKSPACE_PATH}/component_2")
    assert all(meshcat.HasPath(p) for p in scene.paths)
    # One error marker per frame; the FK-reached path is the one the errors were measured on.
    n = len(result.times)
    assert sum("/frames/" in p for p in scene.paths) == n
    target = result.placed_demo.robot.positions
    np.testing.assert_allclose(
        np.linalg.norm(scene.reached_positions - target, axis=1), result.position_error, atol=1e-6
    )
    # The recording spans the demonstration at the demonstrated timing; the diagram
    # (and the live view, for a paused viewer) is left at the first configuration.
    assert scene.frames_per_second == FPS
    assert scene.num_frames == int(DURATION * FPS) + 1
    assert scene.duration == pytest.approx(DURATION)
    assert_scene_shows(scene, iiwa, result.q[0])


def assert_scene_shows(scene, robot, q):
    """The visualizer's scene (and the robot's context) hold configuration q [rad]."""
    np.testing.assert_allclose(robot.plant.GetPositions(robot.context)[robot.position_indices], q)
    shown = scene.visualizer.query_object_input_port().Eval(scene.visualizer_context)
    ee_body = robot.end_effector_frame.body()
    frame_id = robot.plant.GetBodyFrameIdOrThrow(ee_body.index())
    robot.set_positions(q)
    X_expected = ee_body.body_frame().CalcPoseInWorld(robot.context)
    np.testing.assert_allclose(
        shown.GetPoseInWorld(frame_id).GetAsMatrix4(), X_expected.GetAsMatrix4(), atol=1e-12
    )


def test_the_recording_replays_the_trajectory_frame_by_frame(meshcat, problem, iiwa):
    result, _ = problem
    scene = viz.show_result(meshcat, result, robot=iiwa)
    animation = animation_in(meshcat.StaticHtml())
    assert animation is not None
    assert animation["options"]["play"] is True
    tracks = tracks_by_path(animation)
    hand = tracks[f"{viz.RESULT_PATH}/human/hand"][".position"]
    assert [k["time"] for k in hand] == list(range(scene.num_frames))
    np.testing.assert_allclose(hand[0]["value"], result.placed_demo.human.positions[0])
    np.testing.assert_allclose(hand[-1]["value"], result.placed_demo.human.positions[-1])
    link = next(p for p in tracks if p.startswith("/drake/robot/") and p.endswith("iiwa_link_7"))
    keys = tracks[link][".quaternion"]
    assert len(keys) == scene.num_frames
    assert all(a["clip"]["fps"] == FPS for a in animation["animations"])
    # The wrist actually turns during the playback.
    assert not np.allclose(keys[0]["value"], keys[len(keys) // 2]["value"])
    # A duration that is not a whole number of frames: one more frame holds the end.
    scene = viz.show_result(meshcat, result, robot=iiwa, frames_per_second=7.0)
    assert scene.num_frames == int(np.ceil(DURATION * 7.0)) + 1
    hand = tracks_by_path(animation_in(meshcat.StaticHtml()))[f"{viz.RESULT_PATH}/human/hand"]
    assert len(hand[".position"]) == scene.num_frames
    np.testing.assert_allclose(
        hand[".position"][-1]["value"], result.placed_demo.human.positions[-1]
    )


def test_play_false_draws_the_first_frame_without_a_recording(meshcat, problem, iiwa):
    result, _ = problem
    scene = viz.show_result(meshcat, result, robot=iiwa, play=False)
    assert scene.num_frames == 0
    assert animation_in(meshcat.StaticHtml()) is None
    assert_scene_shows(scene, iiwa, result.q[0])


def test_xyz_workspace_components_are_ellipsoids(meshcat, problem, iiwa):
    result, _ = problem
    rng = np.random.default_rng(1)
    model = HumanWorkspaceModel(n_components=3, dims="xyz", random_state=0).fit(
        rng.normal([1.0, 0.1, 1.0], 0.1, size=(300, 3))
    )
    viz.show_result(meshcat, result, robot=iiwa, workspace_model=model, play=False)
    assert all(meshcat.HasPath(f"{viz.WORKSPACE_PATH}/component_{i}") for i in range(3))
    with pytest.raises(NotFittedError):
        viz.show_result(meshcat, result, robot=iiwa, workspace_model=HumanWorkspaceModel())


def test_error_colour_scale_green_yellow_red():
    def rgb(c):
        return (c.r(), c.g(), c.b())

    assert rgb(viz.error_color(0.0)) == pytest.approx((0.0, 0.8, 0.0))
    assert rgb(viz.error_color(0.005)) == pytest.approx((1.0, 0.8, 0.0))
    assert rgb(viz.error_color(0.010)) == pytest.approx((1.0, 0.0, 0.0))
    assert rgb(viz.error_color(0.5)) == pytest.approx((1.0, 0.0, 0.0))
    assert rgb(viz.error_color(0.001, scale=0.002)) == pytest.approx((1.0, 0.8, 0.0))


def test_animate_optimization_replays_every_restart(meshcat, problem):
    result, model = problem
    fpi = 4
    anim = viz.animate_optimization(
        meshcat, result, frames_per_iteration=fpi, workspace_model=model
    )
    longest = max(len(h.thetas) for h in result.history)
    assert anim.restarts == list(range(len(result.history)))
    assert anim.num_frames == (longest - 1) * fpi + 1
    assert anim.duration == pytest.approx((anim.num_frames - 1) / FPS)
    for i in anim.restarts:
        for leaf in ("demo/robot_path", "demo/human_start", "trail"):
            assert meshcat.HasPath(f"{viz.OPTIMIZATION_PATH}/restart_{i}/{leaf}")
    tracks = tracks_by_path(animation_in(meshcat.StaticHtml()))
    best = result.best_restart
    keys = tracks[f"{viz.OPTIMIZATION_PATH}/restart_{best}/demo"][".position"]
    assert len(keys) == anim.num_frames
    # It starts at the random start θ_0 and ends at the best restart's last iterate = θ*.
    thetas = result.history[best].thetas
    np.testing.assert_allclose(keys[0]["value"], [*thetas[0, :2], 0.0], atol=1e-12)
    np.testing.assert_allclose(keys[-1]["value"], [result.theta.x, result.theta.y, 0.0], atol=1e-9)
    with pytest.raises(InvalidInputError, match="restart 7"):
        viz.animate_optimization(meshcat, result, restarts=[7])
    with pytest.raises(InvalidInputError, match="frames_per_iteration"):
        viz.animate_optimization(meshcat, result, frames_per_iteration=0)


def test_export_html_is_one_self_contained_file(meshcat, problem, iiwa, tmp_path):
    result, _ = problem
    viz.show_result(meshcat, result, robot=iiwa)
    path = viz.export_html(meshcat, tmp_path / "new" / "folder" / "scene.html")
    html = path.read_text(encoding="utf-8")
    assert path.stat().st_size > 100_000  # the viewer's JavaScript is inlined
    assert html.lstrip().lower().startswith(("<!doctype html", "<html"))
    # Every script is inline: nothing to fetch from a CDN (the only http(s) URLs in
    # StaticHtml are comments/links inside the bundled three.js / WebXR code).
    assert re.findall(r"<script[^>]*\bsrc\s*=", html, flags=re.I) == []
    assert re.findall(r"<link[^>]*\bhref\s*=\s*[\"']https?:", html, flags=re.I) == []
    assert animation_in(html) is not None
    with pytest.raises(InvalidInputError, match="overwrite=True"):
        viz.export_html(meshcat, path)
    assert viz.export_html(meshcat, path, overwrite=True) == path
    assert not list(path.parent.glob("*.tmp"))


def _users_diagram():
    """A user's own diagram: an iiwa welded 0.2 m up, in AddMultibodyPlantSceneGraph."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (iiwa,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    X_WB = RigidTransform([0.0, 0.0, 0.2])
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa), X_WB)
    plant.Finalize()
    return builder.Build(), plant, scene_graph


def test_a_users_robot_is_drawn_from_its_own_scene_graph(meshcat, problem, iiwa, lwr):
    result, _ = problem
    diagram, plant, scene_graph = _users_diagram()
    mine = Robot.from_plant(
        plant, end_effector_frame="iiwa_link_ee", scene_graph=scene_graph, diagram=diagram
    )
    scene = viz.show_result(meshcat, result, robot=mine, play=False)
    assert scene.scene_graph is scene_graph and scene.diagram is diagram
    assert meshcat.HasPath("/drake/robot/iiwa14/iiwa_link_7")
    # Drawn where the user's plant puts it (0.2 m up), not where a shipped model would.
    assert_scene_shows(scene, mine, result.q[0])
    np.testing.assert_allclose(
        scene.reached_positions[0], iiwa.end_effector_pose(result.q[0]).translation() + [0, 0, 0.2]
    )
    # A scene graph without its diagram works too (the robot fills the poses itself).
    alone = Robot.from_plant(plant, end_effector_frame="iiwa_link_ee", scene_graph=scene_graph)
    assert_scene_shows(viz.show_result(meshcat, result, robot=alone, play=False), alone,
                       result.q[0])  # fmt: skip


def test_robots_that_cannot_be_drawn_are_refused(meshcat, problem, iiwa, lwr):
    result, _ = problem
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    register_package(parser.package_map(), "drake_collab_models", models_path())
    (instance,) = parser.AddModels(url="package://drake_collab_models/kuka_iiwa14/iiwa14.urdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", instance))
    plant.Finalize()
    bare = Robot.from_plant(plant, end_effector_frame="iiwa_link_ee")
    with pytest.raises(RobotModelError, match="no SceneGraph to draw.*scene_graph="):
        viz.show_result(meshcat, result, robot=bare)
    with pytest.raises(InvalidInputError, match="joints"):
        viz.show_result(meshcat, result, robot=lwr)
    with pytest.raises(InvalidInputError, match="Meshcat"):
        viz.show_result(object(), result, robot=iiwa)
    with pytest.raises(InvalidInputError, match="Cell"):
        viz.show_result(meshcat, result, robot=iiwa, cell="table_left")


def test_every_piece_of_a_cell_is_drawn_once(meshcat, problem):
    result, _ = problem
    cell = Cell.table_left()
    cell.walls = [Wall(start=[-1.0, -1.5], end=[2.0, -1.5], height=2.0)]
    cell.pedestal = Pedestal(height=0.4)
    viz.show_result(meshcat, result, robot=load_robot("iiwa14"), cell=cell, play=False)
    for piece in ("table_0", "wall_0", "pedestal", "bounds"):
        assert meshcat.HasPath(f"{viz.CELL_PATH}/{piece}")
    # A robot loaded into that cell draws it with its own geometry, not a second time.
    meshcat.Delete(viz.CELL_PATH)
    in_cell = load_robot("iiwa14", cell=cell)
    scene = viz.show_result(meshcat, result, robot=in_cell, cell=cell, play=False)
    assert meshcat.HasPath("/drake/robot/drake_collab_cell/table_0")
    assert not meshcat.HasPath(f"{viz.CELL_PATH}/table_0")
    assert not any(p.startswith(viz.CELL_PATH) for p in scene.paths)


def test_frames_closer_than_their_margin_are_marked_in_the_scene(iiwa):
    import dataclasses

    from drake_collab import Cell, HumanWorkspaceModel, optimize_placement, synthetic
    from drake_collab.report.meshcat import RESULT_PATH, show_result, start_meshcat

    demo = synthetic.handover(seed=0).smoothed(0.1).resample(8.0)
    cell = Cell.table_left()
    model = HumanWorkspaceModel(random_state=0).fit(
        synthetic.workspace_recording(cell, num_points=400, seed=0)
    )
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=1, max_iterations=3, progress=False
    )
    close = result.human_clearance.copy()
    close[[1, 3]] = 0.01  # as if the arm had come within 1 cm of the partner there
    meshcat = start_meshcat()
    scene = show_result(meshcat, dataclasses.replace(result, human_clearance=close), robot=iiwa)
    marked = sorted(p for p in scene.paths if p.startswith(f"{RESULT_PATH}/too_close/"))
    assert marked == [f"{RESULT_PATH}/too_close/00001", f"{RESULT_PATH}/too_close/00003"]
