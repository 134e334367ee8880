"""Cell: a geometry description of the robot's surroundings (YAML, SDF, plant, queries)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.geometry import Role, SceneGraph
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.framework import DiagramBuilder

from drake_collab import Cell, ConfigError, InvalidInputError, Table
from drake_collab.exceptions import RobotModelError
from drake_collab.schema.cell import (
    CELL_MODEL_NAME,
    BoxObstacle,
    CylinderObstacle,
    Pedestal,
    SphereObstacle,
    Wall,
)


def every_kind_of_cell() -> Cell:
    return Cell(
        tables=[
            Table(center=[0.5, 0.85], size=[1.6, 0.7], yaw=0.3, height=0.75),
            Table(center=[1.4, -0.9], size=[0.8, 0.6], height=0.9, thickness=0.04, name="desk"),
        ],
        boxes=[BoxObstacle(center=[1.5, 0.0, 1.0], size=[0.2, 0.3, 0.4], rpy=[0.1, -0.2, 0.3])],
        cylinders=[
            CylinderObstacle(center=[1.0, -0.5, 0.5], radius=0.1, length=1.0, rpy=[0.2, 0.1, 0.4])
        ],
        spheres=[SphereObstacle(center=[0.3, 0.3, 1.4], radius=0.1, name="lamp")],
        walls=[Wall(start=[-1.0, 1.6], end=[2.0, 1.7], height=2.0, thickness=0.12)],
        pedestal=Pedestal(shape="box", size=[0.5, 0.4], height=0.6),
        bounds=[-1.0, 2.5, -1.8, 1.5],
        robot_radius=0.35,
        work_spots=[[0.55, -0.5, 1.0], [0.85, -0.15, 1.05]],
        name="every_kind",
    )


def assert_same_geometry(a: Cell, b: Cell) -> None:
    """Same pieces (names, kinds, shapes) at the same poses, to rounding."""
    pa, pb = a.shapes(), b.shapes()
    assert [(p.name, p.kind, type(p.shape)) for p in pa] == [
        (p.name, p.kind, type(p.shape)) for p in pb
    ]
    for x, y in zip(pa, pb, strict=True):
        assert repr(x.shape) == repr(y.shape), x.name
        np.testing.assert_allclose(
            x.X_WG.GetAsMatrix4(), y.X_WG.GetAsMatrix4(), atol=1e-12, err_msg=x.name
        )
    assert a.pedestal == b.pedestal
    for field in ("tables", "boxes", "cylinders", "spheres", "walls"):
        assert len(getattr(a, field)) == len(getattr(b, field)), field
        for x, y in zip(getattr(a, field), getattr(b, field), strict=True):
            assert x.name == y.name
    for x, y in zip(a.tables, b.tables, strict=True):
        assert (x.thickness is None) == (y.thickness is None)


# ------------------------------------------------------------------------ YAML
def test_the_scenario_yaml_form_loads():
    cell = yaml_load_typed(
        schema=Cell, data="tables: [{center: [0.5, 0.85], size: [1.6, 0.7], height: 0.75}]"
    ).validate()
    assert cell.tables == [Table(center=[0.5, 0.85], size=[1.6, 0.7], height=0.75)]
    assert cell.pedestal is None and cell.floor == 0.0
    assert cell.contains_table([0.5, 0.85]) and not cell.contains_table([0.5, -0.85])


def test_yaml_round_trip_is_exact():
    cell = every_kind_of_cell()
    back = yaml_load_typed(schema=Cell, data=yaml_dump_typed(cell)).validate()
    assert back == cell
    # The shipped cells too, and they keep their behaviour.
    left = Cell.table_left()
    assert yaml_load_typed(schema=Cell, data=yaml_dump_typed(left)).validate() == left
    free = left.is_free(np.array([[0.8, -0.8], [0.5, 0.85], [0.0, 0.1], [5.0, 0.0]]))
    np.testing.assert_array_equal(free, [True, False, False, False])


# ------------------------------------------------------------------------ geometry
def test_shapes_follow_the_documented_conventions():
    cell = every_kind_of_cell()
    pieces = {p.name: p for p in cell.shapes()}
    assert cell.floor == -0.6
    # A table without thickness is a block from the top down to the floor.
    t = pieces["table_0"]
    assert (t.shape.width(), t.shape.depth(), t.shape.height()) == (1.6, 0.7, 0.75 + 0.6)
    np.testing.assert_allclose(t.X_WG.translation(), [0.5, 0.85, 0.75 - 0.5 * 1.35])
    np.testing.assert_allclose(t.X_WG.rotation().ToRollPitchYaw().vector(), [0, 0, 0.3])
    desk = pieces["desk"]
    assert desk.shape.height() == 0.04
    np.testing.assert_allclose(desk.X_WG.translation(), [1.4, -0.9, 0.88])
    # A wall stands on the floor, along start → end, centred on the segment.
    w = pieces["wall_0"]
    length = math.hypot(3.0, 0.1)
    assert w.shape.width() == pytest.approx(length) and w.shape.depth() == 0.12
    assert w.shape.height() == pytest.approx(2.6)
    np.testing.assert_allclose(w.X_WG.translation(), [0.5, 1.65, -0.6 + 1.3])
    # The pedestal's top is z = 0, under the base.
    p = pieces["pedestal"]
    np.testing.assert_allclose(p.X_WG.translation(), [0, 0, -0.3])
    assert (p.shape.width(), p.shape.depth(), p.shape.height()) == (0.5, 0.4, 0.6)


def _plant_with(cell: Cell):
    builder = RobotDiagramBuilder(time_step=0.0)
    instance = cell.add_to_plant(builder)
    builder.plant().Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sg = diagram.scene_graph()
    return diagram, instance, sg.get_query_output_port().Eval(sg.GetMyContextFromRoot(context))


def test_add_to_plant_then_signed_distances_are_the_known_ones():
    cell = Cell(
        tables=[Table(center=[0.5, 0.85], size=[1.6, 0.7], height=0.75)],
        cylinders=[CylinderObstacle(center=[1.5, -1.0, 1.0], radius=0.1, length=2.0)],
        spheres=[SphereObstacle(center=[-0.8, 0.0, 1.2], radius=0.15)],
        work_spots=[[0.6, -0.4, 1.0]],
    )
    diagram, instance, query = _plant_with(cell)
    plant, inspector = diagram.plant(), query.inspector()
    assert plant.GetModelInstanceName(instance) == CELL_MODEL_NAME

    def distance(point, name):
        hits = {
            inspector.GetName(d.id_G): d.distance
            for d in query.ComputeSignedDistanceToPoint(np.asarray(point, dtype=float))
        }
        return hits[f"{CELL_MODEL_NAME}::{name}"]

    assert distance([0.5, 0.85, 0.95], "table_0") == pytest.approx(0.20)  # above the top
    assert distance([0.5, 1.5, 0.40], "table_0") == pytest.approx(0.30)  # beside its long side
    assert distance([0.5, 0.85, 0.65], "table_0") == pytest.approx(-0.10)  # inside the block
    assert distance([1.5, -0.6, 1.0], "cylinder_0") == pytest.approx(0.30)
    assert distance([-0.8, 0.0, 1.6], "sphere_0") == pytest.approx(0.25)
    # Every piece is collision and visual geometry on a body of the cell's instance.
    for role in (Role.kProximity, Role.kIllustration):
        ids = inspector.GetAllGeometryIds(role)
        assert len(ids) == 3
        assert all(
            plant.GetBodyFromFrameId(inspector.GetFrameId(g)).model_instance() == instance
            for g in ids
        )


def test_add_to_plant_refuses_plants_it_cannot_use():
    cell = Cell.table_left()
    with pytest.raises(RobotModelError, match="no SceneGraph.*RobotDiagramBuilder"):
        cell.add_to_plant(MultibodyPlant(0.0))
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    cell.add_to_plant(plant)
    with pytest.raises(RobotModelError, match=f"already has a model instance '{CELL_MODEL_NAME}'"):
        cell.add_to_plant(plant)
    plant.Finalize()
    with pytest.raises(RobotModelError, match="finalized.*before plant.Finalize"):
        cell.add_to_plant(plant, model_name="another")
    with pytest.raises(InvalidInputError, match="MultibodyPlant or RobotDiagramBuilder"):
        cell.add_to_plant(SceneGraph())


# ------------------------------------------------------------------------ files
def test_sdf_round_trip(tmp_path):
    cell = every_kind_of_cell()
    path = tmp_path / "cell.sdf"
    path.write_text(cell.to_sdf(), encoding="utf-8")
    back = Cell.from_sdf(path, name=cell.name)
    assert_same_geometry(back, cell)
    assert back.name == "every_kind"
    assert Cell.from_sdf(path).name == "cell"  # the file's stem by default


USERS_SDF = """<?xml version="1.0"?>
<sdf version="1.9">
  <model name="workshop">
    <static>true</static>
    <link name="bench">
      <pose>0.8 -0.6 0.0 0 0 {yaw}</pose>
      <collision name="table">
        <pose>0 0 0.72 0 0 0</pose>
        <geometry><box><size>1.2 0.6 0.05</size></box></geometry>
      </collision>
      <visual name="table_look">
        <pose>0 0 0.72 0 0 0</pose>
        <geometry><box><size>1.2 0.6 0.05</size></box></geometry>
      </visual>
    </link>
    <link name="post">
      <pose>1.2 0.7 0.5 1.5707963267948966 0 0</pose>
      <collision name="post">
        <geometry><cylinder><radius>0.06</radius><length>1.0</length></cylinder></geometry>
      </collision>
    </link>
    {extra}
  </model>
</sdf>
"""


def test_a_users_sdf_with_a_table_and_a_cylinder(tmp_path):
    path = tmp_path / "workshop.sdf"
    path.write_text(USERS_SDF.format(yaw=0.25, extra=""), encoding="utf-8")
    cell = Cell.from_sdf(path)
    (table,) = cell.tables
    assert table.name == "table"
    np.testing.assert_allclose(table.center, [0.8, -0.6], atol=1e-12)
    np.testing.assert_allclose(table.size, [1.2, 0.6])
    assert table.yaw == pytest.approx(0.25)
    assert table.height == pytest.approx(0.72 + 0.025)
    assert table.thickness == pytest.approx(0.05)
    (post,) = cell.cylinders
    assert (post.name, post.radius, post.length) == ("post", 0.06, 1.0)
    np.testing.assert_allclose(post.center, [1.2, 0.7, 0.5], atol=1e-12)
    np.testing.assert_allclose(post.rpy, [math.pi / 2, 0, 0], atol=1e-12)
    assert not cell.boxes and not cell.walls and cell.pedestal is None
    # Same geometry as the file: the table's collision box is the cell's table box.
    (piece,) = [p for p in cell.shapes() if p.kind == "table"]
    np.testing.assert_allclose(piece.X_WG.translation(), [0.8, -0.6, 0.72], atol=1e-12)
    # The table pattern decides what a table is; otherwise it is a box.
    assert Cell.from_sdf(path, tables="desk*").tables == []


def test_unsupported_shapes_are_named_and_can_be_skipped(tmp_path):
    extra = """<link name="ground"><collision name="ground_plane">
      <geometry><plane><normal>0 0 1</normal></plane></geometry></collision></link>
    <link name="handle"><collision name="handle">
      <geometry><capsule><radius>0.02</radius><length>0.2</length></capsule></geometry>
    </collision></link>"""
    path = tmp_path / "messy.sdf"
    path.write_text(USERS_SDF.format(yaw=0.0, extra=extra), encoding="utf-8")
    with pytest.raises(
        InvalidInputError, match=r"'workshop::ground_plane' \(HalfSpace\).*'workshop::handle' "
        r"\(Capsule\).*Box, Cylinder and Sphere.*skip="
    ):  # fmt: skip
        Cell.from_sdf(path)
    cell = Cell.from_sdf(path, skip=["ground*", "handle"])
    assert [t.name for t in cell.tables] == ["table"] and len(cell.cylinders) == 1
    with pytest.raises(InvalidInputError, match="no collision geometry"):
        Cell.from_sdf(path, skip=["*"])
    with pytest.raises(InvalidInputError, match="SDF file not found"):
        Cell.from_sdf(tmp_path / "none.sdf")


def test_model_directives_place_the_models_they_weld(tmp_path):
    package = tmp_path / "my_cell"
    package.mkdir()
    (package / "workshop.sdf").write_text(
        USERS_SDF.format(yaw=0.0, extra="").replace("<static>true</static>", ""),
        encoding="utf-8",
    )
    directives = tmp_path / "cell.dmd.yaml"
    directives.write_text(
        "directives:\n"
        "- add_model:\n"
        "    name: workshop\n"
        "    file: package://my_cell/workshop.sdf\n"
        "- add_weld:\n"
        "    parent: world\n"
        "    child: workshop::bench\n"
        "    X_PC:\n"
        "      translation: [0.0, 0.5, 0.0]\n",
        encoding="utf-8",
    )
    cell = Cell.from_model_directives(directives, packages={"my_cell": str(package)})
    (table,) = cell.tables
    # Welded 0.5 m along y by the directives (the SDF's own link pose is replaced).
    np.testing.assert_allclose(table.center, [0.0, 0.5], atol=1e-12)
    assert table.height == pytest.approx(0.745)
    with pytest.raises(InvalidInputError, match=r"must end in \.dmd\.yaml"):
        Cell.from_model_directives(package / "workshop.sdf")


# ------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c.tables.append(Table()) or setattr(c.tables[0], "size", [1.0, -1.0]),
         r"cell 'bad': tables\[0\].size must be positive"),
        (lambda c: setattr(c, "bounds", [2.0, 1.0, 0.0, 1.0]), r"bounds must be \(xmin < xmax"),
        (lambda c: c.walls.append(Wall()) or setattr(c.walls[0], "end", [0.0, 0.0]),
         r"walls\[0\]: start and end are the same point"),
        (lambda c: setattr(c, "pedestal", Pedestal()) or setattr(c.pedestal, "shape", "cone"),
         r"pedestal.shape must be 'cylinder' or 'box'"),
        (lambda c: c.spheres.append(SphereObstacle()) or setattr(c.spheres[0], "radius", 0.0),
         r"spheres\[0\].radius must be positive"),
        (lambda c: c.boxes.extend([BoxObstacle(name="x"), BoxObstacle(name="x")]),
         r"names must be unique, repeated: \['x'\]"),
        (lambda c: c.boxes.append(BoxObstacle(name="a::b")), "letters, digits"),
        (lambda c: c.cylinders.append("post"), r"cylinders\[0\] must be a CylinderObstacle"),
        (lambda c: c.tables.append(Table(center=[0.6, -0.4], size=[0.3, 0.3])),
         "a work spot lies on a table's footprint.*set work_spots"),
        (lambda c: setattr(c, "work_spots", [[0.0, 1.0]]), r"work_spots must have shape \(K, 3\)"),
        (lambda c: setattr(c, "robot_radius", -0.1), "robot_radius must be >= 0"),
    ],
)  # fmt: skip
def test_validation_names_what_is_wrong(change, message):
    cell = Cell(name="bad")
    change(cell)
    with pytest.raises(ConfigError, match=message):
        cell.validate()


def test_yaml_typos_and_bad_values_are_errors():
    with pytest.raises(RuntimeError, match="hieght"):
        yaml_load_typed(schema=Cell, data="tables: [{center: [0, 2], hieght: 0.7}]")
    cell = yaml_load_typed(schema=Cell, data="tables: [{center: [0, 2], height: -0.7}]")
    with pytest.raises(ConfigError, match=r"tables\[0\].height must be positive"):
        cell.validate()
    # Direct construction checks at once.
    with pytest.raises(ConfigError, match="table.size must be 2 finite numbers"):
        Table(size=[1.0, 2.0, 3.0])
