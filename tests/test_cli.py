"""The drake-collab command line: version, ik, optimize, errors as one line."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RollPitchYaw

from drake_collab import (
    Cell,
    HumanWorkspaceModel,
    PlacementResult,
    Trajectory,
    __version__,
    synthetic,
)
from drake_collab.cli.main import main
from drake_collab.io.tabular import save_demo_npz, save_points, save_trajectory_csv
from drake_collab.schema.scenario import Scenario, save_scenario


def test_version_from_the_installed_console_script():
    exe = shutil.which("drake-collab") or str(Path(sys.executable).with_name("drake-collab"))
    out = subprocess.run([exe, "--version"], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"drake-collab {__version__}"


def _poses_csv(path):
    n = 12
    s = np.linspace(0, 2 * np.pi, n)
    positions = np.c_[np.full(n, 0.6), 0.1 * np.cos(s), 0.6 + 0.1 * np.sin(s)]
    quat = RollPitchYaw(0, np.pi / 2, 0).ToRotationMatrix().ToQuaternion().wxyz()
    save_trajectory_csv(path, Trajectory(np.linspace(0, 1.2, n), positions, np.tile(quat, (n, 1))))
    return positions


def test_ik_writes_one_row_per_frame(tmp_path, capsys):
    _poses_csv(tmp_path / "poses.csv")
    out = tmp_path / "joints.csv"
    assert (
        main(["ik", "--poses", str(tmp_path / "poses.csv"), "--robot", "lwr4", "--out", str(out)])
        == 0
    )
    text = capsys.readouterr().out
    assert "12/12 frames reached" in text
    header = out.read_text().splitlines()[0].split(",")
    assert header[:2] == ["t", "lwr_joint_1"] and header[-3:] == [
        "success",
        "position_error",
        "orientation_error",
    ]
    rows = np.loadtxt(out, delimiter=",", skiprows=1)
    assert rows.shape == (12, 1 + 7 + 3)
    assert rows[:, 8].all() and rows[:, 9].max() < 1e-3


def test_ik_refuses_to_overwrite_its_input(tmp_path, capsys):
    poses = tmp_path / "poses.csv"
    _poses_csv(poses)
    before = poses.read_bytes()
    assert main(["ik", "--poses", str(poses), "--out", str(poses)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is one of the inputs" in err[0]
    assert poses.read_bytes() == before


@pytest.fixture(scope="module")
def optimize_inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cli")
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(10.0)
    cell = Cell.table_left()
    points = synthetic.workspace_recording(cell, num_points=600, seed=0)
    save_demo_npz(folder / "demo.npz", demo)
    save_points(folder / "points.csv", points)
    HumanWorkspaceModel(random_state=0).fit(points).save(folder / "model.json")
    scenario = Scenario(restarts=2, max_iterations=15)
    save_scenario(scenario, folder / "scenario.yaml")
    return folder


@pytest.mark.slow
def test_optimize_writes_a_result_and_prints_the_summary(optimize_inputs, tmp_path, capsys):
    f = optimize_inputs
    out = tmp_path / "result.npz"
    code = main(
        [
            "optimize",
            "--demo",
            str(f / "demo.npz"),
            "--workspace",
            str(f / "model.json"),
            "--config",
            str(f / "scenario.yaml"),
            "--seed",
            "3",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    assert "theta*" in capsys.readouterr().out
    result = PlacementResult.load(out)
    assert len(result.history) == 2 and result.scenario.seed == 3
    # Existing output: refused without --overwrite, nothing lost.
    before = out.read_bytes()
    assert (
        main(
            [
                "optimize",
                "--demo",
                str(f / "demo.npz"),
                "--workspace",
                str(f / "points.csv"),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 2
    )
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == before


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--demo", "{f}/nothing.npz", "--workspace", "{f}/model.json"], "nothing.npz"),
        (
            ["--demo", "{f}/demo.npz", "--workspace", "{f}/points.csv", "--robot", "ur5"],
            "'ur5' is not a shipped model",
        ),
        (["--demo", "{f}/scenario.yaml", "--workspace", "{f}/model.json"], "scenario.yaml"),
    ],
)
def test_optimize_bad_input_is_one_line_naming_the_problem(
    optimize_inputs, tmp_path, capsys, args, message
):
    args = [a.format(f=optimize_inputs) for a in args]
    assert main(["optimize", *args, "--quiet", "--out", str(tmp_path / "r.npz")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert message in err[0]


def test_bad_scenario_names_the_file_and_the_key(optimize_inputs, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("weights: {acuracy: 3.0}\n")
    f = optimize_inputs
    assert (
        main(
            [
                "optimize",
                "--demo",
                str(f / "demo.npz"),
                "--workspace",
                str(f / "model.json"),
                "--config",
                str(bad),
                "--out",
                str(tmp_path / "r.npz"),
            ]
        )
        == 2
    )
    err = capsys.readouterr().err
    assert "bad.yaml" in err and "acuracy" in err


def test_ik_refuses_to_replace_an_existing_output_without_overwrite(tmp_path, capsys):
    _poses_csv(tmp_path / "poses.csv")
    out = tmp_path / "mine.csv"
    out.write_text("a user's file\n")
    args = ["ik", "--poses", str(tmp_path / "poses.csv"), "--out", str(out)]
    assert main(args) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_text() == "a user's file\n"
    assert main([*args, "--overwrite"]) == 0


def test_optimize_checks_the_output_suffix_before_running(optimize_inputs, tmp_path, capsys):
    f = optimize_inputs
    code = main(
        [
            "optimize",
            "--demo",
            str(f / "demo.npz"),
            "--workspace",
            str(f / "model.json"),
            "--out",
            str(tmp_path / "result.csv"),
            "--quiet",
        ]
    )
    assert code == 2
    assert ".npz" in capsys.readouterr().err
    assert not (tmp_path / "result.csv").exists()


def test_demo_will_not_write_into_a_users_folder(tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "result.npz").write_bytes(b"precious")
    assert main(["demo", "--out", str(mine), "--quick"]) == 2
    assert "not empty" in capsys.readouterr().err
    assert (mine / "result.npz").read_bytes() == b"precious"


def _one_joint_bvh(path, wrist):
    """A BVH (Y-up, cm) whose root joint "RightHand" carries a Z-up wrist trajectory [m]."""
    from scipy.spatial.transform import Rotation

    from drake_collab.io import BvhJoint, save_bvh

    C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # Y-up → Z-up
    angles = (Rotation.from_matrix(C.T) * wrist.rotations()).as_euler("ZXY", degrees=True)
    channels = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
    joint = BvhJoint("RightHand", None, (0.0, 0.0, 0.0), channels)
    values = np.column_stack([100.0 * wrist.positions @ C, angles])
    return save_bvh(path, [joint], values, frame_time=float(wrist.nominal_period))


@pytest.mark.slow
def test_optimize_reads_a_take_of_two_bvh_files(optimize_inputs, tmp_path, capsys):
    f = optimize_inputs
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(10.0)
    robot = _one_joint_bvh(tmp_path / "giver.bvh", demo.robot)
    human = _one_joint_bvh(tmp_path / "taker.bvh", demo.human)
    out = tmp_path / "result.npz"
    args = ["optimize", "--demo", str(robot), "--partner-demo", str(human), "--length-unit", "cm",
            "--workspace", str(f / "model.json"), "--config", str(f / "scenario.yaml"),
            "--quiet", "--out", str(out)]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    placed = PlacementResult.load(out).placed_demo
    assert placed.num_frames == demo.num_frames
    # Placed, the hands are as far apart as in the demo the files were written from.
    gap = np.linalg.norm(placed.robot.positions - placed.human.positions, axis=1)
    expected = np.linalg.norm(demo.robot.positions - demo.human.positions, axis=1)
    np.testing.assert_allclose(gap, expected, atol=1e-9)
