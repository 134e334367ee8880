"""Model files read before Drake parses them: shapes and limits Drake misreads or aborts on."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant

from drake_collab import Cell, InvalidInputError, Robot, load_robot
from drake_collab.exceptions import RobotModelError
from drake_collab.schema.model_files import ModelFileError, check_model_text, model_format

CELL_SDF = """<?xml version="1.0"?>
<sdf version="1.9"><model name="workshop"><static>true</static>
  <link name="desk">
    <collision name="{name}"><geometry>{geometry}</geometry></collision>
  </link>
</model></sdf>
"""

CELL_URDF = """<?xml version="1.0"?>
<robot name="workshop"><link name="desk">
  <collision name="table_top"><geometry><box size="{size}"/></geometry></collision>
</link></robot>
"""

ARM_URDF = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="upper"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="tip"/>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
  <joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>
    <axis xyz="0 1 0"/>
    <limit {limit}/></joint>
  <joint name="tip_weld" type="fixed"><parent link="upper"/><child link="tip"/>
    <origin xyz="0 0 0.4"/></joint>
</robot>
"""

GOOD_LIMIT = 'lower="-2" upper="2" velocity="2" effort="10"'


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------- cells
@pytest.mark.parametrize(
    "geometry, expected",
    [
        ("<box><size>0 0.5 0.5</size></box>", r"box size \[m\] is 0 0\.5 0\.5"),
        ("<box><size>-1 0.5 0.5</size></box>", r"box size \[m\] is -1 0\.5 0\.5"),
        ("<box><size>nan 0.5 0.5</size></box>", r"box size \[m\] is nan 0\.5 0\.5"),
        ("<cylinder><radius>-1</radius><length>1</length></cylinder>", r"radius \[m\] is -1"),
        ("<cylinder><radius>0.1</radius><length>0</length></cylinder>", r"length \[m\] is 0"),
        ("<sphere><radius>0</radius></sphere>", r"sphere radius \[m\] is 0"),
    ],
)
def test_a_cell_sdf_with_a_shape_that_is_not_positive_is_refused(tmp_path, geometry, expected):
    # sdformat would put its default in its place (a 1 m cube, radius 0.5 m) and go on.
    path = write(tmp_path / "cell.sdf", CELL_SDF.format(name="table_top", geometry=geometry))
    with pytest.raises(InvalidInputError, match=r"cell\.sdf, line 4: collision 'table_top': "):
        Cell.from_sdf(path)
    with pytest.raises(InvalidInputError, match=expected):
        Cell.from_sdf(path)


def test_a_good_cell_sdf_still_reads_its_sizes(tmp_path):
    path = write(
        tmp_path / "cell.sdf",
        CELL_SDF.format(name="table_top", geometry="<box><size>1.2 0.5 0.75</size></box>"),
    )
    (table,) = Cell.from_sdf(path).tables
    assert table.size == [1.2, 0.5] and table.height == pytest.approx(0.375)


def test_a_cell_urdf_with_a_negative_box_is_refused_before_drake_aborts(tmp_path):
    # Drake's URDF parser aborts the process on this box; we refuse it first.
    path = write(tmp_path / "cell.urdf", CELL_URDF.format(size="-1 0.5 0.5"))
    with pytest.raises(InvalidInputError, match=r"cell\.urdf, line 3: .*box size \[m\] is -1"):
        Cell.from_sdf(path)
    good = write(tmp_path / "good.urdf", CELL_URDF.format(size="1 0.5 0.5"))
    assert Cell.from_sdf(good).tables[0].size == [1.0, 0.5]


def test_the_shapes_of_model_directives_files_are_checked_too(tmp_path):
    package = tmp_path / "my_cell"
    package.mkdir()
    write(
        package / "workshop.sdf",
        CELL_SDF.format(name="table_top", geometry="<box><size>1 0 1</size></box>"),
    )
    write(package / "package.xml", "<package><name>my_cell</name></package>")
    directives = write(
        tmp_path / "cell.dmd.yaml",
        "directives:\n- add_model:\n    name: workshop\n    file: package://my_cell/workshop.sdf\n",
    )
    with pytest.raises(
        InvalidInputError, match=r"workshop\.sdf, line 4: .*box size \[m\] is 1 0 1"
    ):
        Cell.from_model_directives(directives, packages={"my_cell": package})


def test_a_urdf_or_sdf_named_xml_is_told_its_name(tmp_path):
    path = write(tmp_path / "cell.xml", CELL_URDF.format(size="1 1 1"))
    with pytest.raises(InvalidInputError, match=r"cell\.xml is a URDF file .*<robot>.*cell\.urdf"):
        Cell.from_sdf(path)
    sdf = write(tmp_path / "arm.xml", CELL_SDF.format(name="x", geometry="<sphere/>"))
    with pytest.raises(RobotModelError, match=r"arm\.xml is a SDFormat file .*arm\.sdf"):
        load_robot(sdf, end_effector="desk")
    assert model_format(path) == "urdf" and model_format(sdf) == "sdf"


# ---------------------------------------------------------------- robots
@pytest.mark.parametrize(
    "limit, expected",
    [
        (
            'lower="-2" upper="2" velocity="0" effort="10"',
            r"velocity limit 0 \[rad/s or m/s\]: the joint could not move",
        ),
        (
            'lower="-2" upper="2" velocity="-1" effort="10"',
            r"velocity limit -1 .* must be positive",
        ),
        (
            'lower="2" upper="-2" velocity="2" effort="10"',
            r"lower limit 2 is above its upper limit -2",
        ),
        ('lower="-2" upper="2" velocity="2" effort="-5"', r"effort limit -5 .* is negative"),
        (
            'lower="-2" upper="2" velocity="2" drake:acceleration="-3"',
            r"drake:acceleration -3 .* must be positive",
        ),
    ],
)
def test_urdf_joint_limits_drake_would_abort_on_or_misread_are_refused(tmp_path, limit, expected):
    path = write(tmp_path / "arm.urdf", ARM_URDF.format(limit=limit))
    with pytest.raises(RobotModelError, match=rf"arm\.urdf, line 10: joint 'shoulder': {expected}"):
        load_robot(path, end_effector="tip")


def test_a_urdf_with_good_limits_loads(tmp_path):
    robot = load_robot(write(tmp_path / "arm.urdf", ARM_URDF.format(limit=GOOD_LIMIT)),
                       end_effector="tip")  # fmt: skip
    assert robot.joint_names == ["shoulder"]
    np.testing.assert_array_equal(robot.velocity_limits, [2.0])


def test_sdf_joint_limits_are_read_as_sdformat_means_them():
    sdf = """<?xml version="1.0"?><sdf version="1.9"><model name="m">
      <joint name="j" type="revolute"><parent>world</parent><child>l</child><axis><xyz>0 0 1</xyz>
      <limit><lower>-1</lower><upper>1</upper><velocity>{v}</velocity><effort>-1</effort></limit>
      </axis></joint><link name="l"/></model></sdf>"""
    # SDFormat: a negative velocity (or effort) limit means "no limit"; 0 and NaN do not.
    assert check_model_text(sdf.format(v="-1"), source="m.sdf") == "sdf"
    assert check_model_text(sdf.format(v='2.35"'), source="m.sdf") == "sdf"  # as sdformat reads it
    with pytest.raises(ModelFileError, match=r"m\.sdf, line 3: joint 'j': velocity limit 0"):
        check_model_text(sdf.format(v="0"), source="m.sdf")
    with pytest.raises(ModelFileError, match=r"joint 'j': limit velocity='nan' is not a finite"):
        check_model_text(sdf.format(v="nan"), source="m.sdf")


def test_a_plant_built_in_code_with_a_zero_velocity_limit_is_refused(tmp_path):
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(write(tmp_path / "arm.urdf", ARM_URDF.format(limit=GOOD_LIMIT))))
    plant.GetJointByName("shoulder").set_velocity_limits([0.0], [0.0])
    plant.Finalize()
    with pytest.raises(
        RobotModelError,
        match=r"joint 'shoulder'.*velocity limit 0 \[rad/s or m/s\] must be positive",
    ):
        Robot.from_plant(plant, end_effector_frame="tip")


def test_a_symlink_loop_is_called_a_symlink_loop(tmp_path):
    loop = tmp_path / "arm.urdf"
    os.symlink(loop, loop)
    with pytest.raises(RobotModelError, match="symlink loop"):
        load_robot(loop, end_effector="tip")
    cell = tmp_path / "cell.sdf"
    os.symlink(cell, cell)
    with pytest.raises(InvalidInputError, match="symlink loop"):
        Cell.from_sdf(cell)
    dangling = tmp_path / "gone.sdf"
    os.symlink(tmp_path / "nowhere.sdf", dangling)
    with pytest.raises(InvalidInputError, match="broken symlink to .*nowhere.sdf"):
        Cell.from_sdf(dangling)
