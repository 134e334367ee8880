"""A command's outputs: never an input, never a user's file, one unit, named errors (issue 20)."""

from __future__ import annotations

import json
import os
import sys
import warnings
from dataclasses import replace

import numpy as np
import pytest

from drake_collab import InvalidInputError, MultiTakeResult, optimize_placement
from drake_collab.cli import main as cli
from drake_collab.cli.main import main
from drake_collab.exceptions import PlacementWarning
from drake_collab.io.tabular import save_demo_npz
from drake_collab.report.site import write_report
from drake_collab.search.roles import RoleResult

FAST = dict(landscape_resolution=3, landscape_margin=0.2)


@pytest.fixture(scope="module")
def small(iiwa, tmp_path_factory):
    """A small result saved with its workspace model beside it, and its demo as an NPZ."""
    from test_plots import small_problem

    demo, model, _ = small_problem(iiwa, num=8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlacementWarning)  # (a rough answer is enough here)
        result = optimize_placement(
            demo, model, iiwa, restarts=1, max_iterations=2, seed=1, workers=1, progress=False
        )
    folder = tmp_path_factory.mktemp("small")
    result.save(folder / "r.npz")
    model.save(folder / "r_workspace.json")
    save_demo_npz(folder / "demo.npz", demo)
    return folder, result


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def optimize_args(folder, out, *extra):
    return ["optimize", "--demo", str(folder / "demo.npz"), "--workspace",
            str(folder / "r_workspace.json"), "--quiet", "--out", str(out), *extra]  # fmt: skip


@pytest.fixture()
def no_search(monkeypatch):
    """optimize_placement replaced: a test that must stop before the search fails if it starts."""
    import drake_collab.search.optimizer as optimizer

    def refuse(*args, **kwargs):
        raise AssertionError("the search started")

    monkeypatch.setattr(optimizer, "optimize_placement", refuse)


# ------------------------------------------------------------------ what may be written
def test_overwrite_never_replaces_a_device_or_a_fifo(tmp_path, capsys):
    poses = tmp_path / "poses.csv"
    poses.write_text("t,x,y,z\n0,0.5,0,0.5\n0.1,0.5,0,0.51\n")
    fifo = tmp_path / "q.csv"
    os.mkfifo(fifo)
    for out, kind in (("/dev/full", "character device"), (fifo, "named pipe")):
        code = main(["ik", "--poses", str(poses), "--out", str(out), "--overwrite"])
        assert code == 2
        message = one_line(capsys)
        assert str(out) in message and kind in message
    assert os.path.exists("/dev/full") and not os.path.isfile("/dev/full")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["poses.csv", "q.csv"]


def test_a_side_file_that_is_an_input_is_refused_before_any_work(small, tmp_path, capsys,
                                                                 no_search):  # fmt: skip
    folder, _ = small
    demo = tmp_path / "r_joints.csv"
    demo.write_bytes((folder / "demo.npz").read_bytes())
    before = demo.read_bytes()
    args = ["optimize", "--demo", str(demo), "--workspace", str(folder / "r_workspace.json"),
            "--out", str(tmp_path / "r.npz"), "--overwrite", "--quiet"]  # fmt: skip
    assert main(args) == 2
    message = one_line(capsys)
    assert "r_joints.csv is one of the inputs" in message
    assert demo.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r_joints.csv"]


def test_any_existing_output_stops_optimize_before_the_search(small, tmp_path, capsys, no_search):
    folder, _ = small
    (tmp_path / "r_joints_retimed.csv").write_text("an earlier run's\n")
    assert main(optimize_args(folder, tmp_path / "r.npz")) == 2
    assert "r_joints_retimed.csv exists; pass --overwrite" in one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r_joints_retimed.csv"]


def test_an_unwritable_output_folder_is_named_before_the_search(small, tmp_path, capsys,
                                                                no_search):  # fmt: skip
    folder, _ = small
    (tmp_path / "file").write_text("x")
    assert main(optimize_args(folder, tmp_path / "file" / "r.npz")) == 2
    message = one_line(capsys)
    assert (
        str(tmp_path / "file") in message and "not a folder" in message and ".drake" not in message
    )


# ------------------------------------------------------------------ one unit
def test_two_runs_at_once_give_one_runs_outputs_and_the_other_exits_2(small, tmp_path, capsys,
                                                                      monkeypatch):  # fmt: skip
    import drake_collab.search.optimizer as optimizer

    folder, result = small
    out = tmp_path / "r.npz"

    def other_run_finishes_first(*args, **kwargs):
        # While this run searches, another one with the same --out places its outputs.
        for name in ("r.npz", "r_joints.csv"):
            (tmp_path / name).write_text("the other run's\n")
        return result

    monkeypatch.setattr(optimizer, "optimize_placement", other_run_finishes_first)
    assert main(optimize_args(folder, out)) == 2
    assert "appeared while this command ran" in one_line(capsys)
    assert out.read_text() == (tmp_path / "r_joints.csv").read_text() == "the other run's\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.npz", "r_joints.csv"]


@pytest.mark.slow
def test_optimize_writes_the_workspace_model_the_report_then_finds(small, tmp_path, capsys):
    folder, _ = small
    out = tmp_path / "r.npz"
    args = optimize_args(folder, out, "--restarts", "1", "--seed", "1")
    assert main(args) == 0
    written = capsys.readouterr().out.strip().splitlines()[-1]
    names = ["r.npz", "r_joints.csv", "r_joints_retimed.csv", "r_workspace.json"]
    assert written == "-> " + ", ".join(str(tmp_path / n) for n in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)  # nothing hidden left
    assert main(["report", str(out), "--out", str(tmp_path / "report"), "--resolution", "3"]) == 0
    assert (tmp_path / "report" / "workspace.png").is_file()
    manifest = json.loads((tmp_path / "report" / "report.json").read_text())
    assert manifest["workspace"] == str(tmp_path / "r_workspace.json")
    # The same model read from where the run writes it: not an input overwritten.
    again = optimize_args(tmp_path, out, "--restarts", "1", "--overwrite")
    again[2] = str(folder / "demo.npz")
    assert main(again) == 0, capsys.readouterr().err


# ------------------------------------------------------------------ the report folder
def test_a_report_never_replaces_a_users_file_of_one_of_its_names(small, tmp_path, iiwa):
    folder, _ = small
    site = tmp_path / "site"
    site.mkdir()
    (site / "index.html").write_text("my own page")
    (site / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInputError, match=r"index.html exists; no report.json"):
        write_report(folder / "r.npz", site, robot=iiwa, **FAST)
    assert (site / "index.html").read_text() == "my own page"
    assert sorted(p.name for p in site.iterdir()) == ["index.html", "notes.txt"]


@pytest.mark.slow
def test_a_report_replaces_only_what_its_manifest_lists(small, tmp_path, iiwa, monkeypatch):
    folder, _ = small
    site = tmp_path / "site"
    site.mkdir()
    listed = {"format": "drake_collab.report/1", "files": ["index.html", "report.json"]}
    (site / "report.json").write_text(json.dumps(listed))
    (site / "index.html").write_text("an earlier report's")
    (site / "notes.txt").write_text("mine")
    monkeypatch.setitem(sys.modules, "drake_collab.report.meshcat", None)  # (faster, no scene)
    write_report(folder / "r.npz", site, robot=iiwa, **FAST)
    assert "<html" in (site / "index.html").read_text()
    assert (site / "notes.txt").read_text() == "mine"
    assert not [p for p in site.iterdir() if p.name.startswith(".")]  # no staging folder left


# ------------------------------------------------------------------ multi-take folders
def multi(result):
    return MultiTakeResult(
        theta=result.theta, cost=result.cost, takes=[result], history=result.history,
        best_restart=result.best_restart, evaluations=result.evaluations,
        frame_solves=result.frame_solves, wall_time=result.wall_time, scenario=result.scenario,
    )  # fmt: skip


def test_saving_takes_never_deletes_a_users_file_and_names_bad_paths(small, tmp_path,
                                                                     monkeypatch):  # fmt: skip
    _, result = small
    takes = multi(result)
    folder = takes.save(tmp_path / "m")
    (folder / "notes.txt").write_text("mine")
    with pytest.raises(InvalidInputError, match="notes.txt"):
        takes.save(folder, overwrite=True)
    assert (folder / "notes.txt").read_text() == "mine"
    (folder / "notes.txt").unlink()
    takes.save(folder, overwrite=True)  # only take files: replaced
    assert sorted(p.name for p in folder.iterdir()) == ["take_000.npz"]
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="is a file, not a folder"):
        takes.save(tmp_path / "file" / "m")
    monkeypatch.chdir(folder)
    with pytest.raises(InvalidInputError, match="current working folder"):
        takes.save(".", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "m"]


# ------------------------------------------------------------------ the roles line
def test_the_roles_line_names_the_bodies(small):
    _, result = small
    demo = result.placed_demo
    named = replace(demo, metadata={"robot_body": "Bob", "human_body": "Alice"})
    recorded = RoleResult("recorded", "recorded", replace(result, placed_demo=named))
    swapped = RoleResult("swapped", "swapped", replace(result, placed_demo=named.swapped()))
    assert cli._replaced(recorded) == "'Bob' (as recorded)"
    assert cli._replaced(swapped) == "'Alice' (roles swapped)"
    plain = RoleResult(
        "swapped", "swapped", replace(result, placed_demo=replace(demo, metadata={}))
    )
    assert cli._replaced(plain) == "the demo's human part (roles swapped)"
    giver = RoleResult("recorded", "giver", result)
    assert cli._replaced(giver) == "the giver (as recorded)"
    assert "recorded (recorded)" not in cli._replaced(recorded)


def test_the_acceleration_limits_option_takes_one_or_one_per_joint():
    assert cli._acceleration_limits("5") == [5.0]
    assert cli._acceleration_limits("1,2.5") == [1.0, 2.5]
    assert cli._acceleration_limits(None) is None
    with pytest.raises(cli.DrakeCollabError, match="rad/s²"):
        cli._acceleration_limits("fast")
    assert np.isfinite(cli._acceleration_limits("1e3")).all()
