"""The report folder: figures, the 3-D scene, index.html; inputs untouched; the CLI's errors."""

from __future__ import annotations

import hashlib
import html
import importlib.util
import json
import re
import shutil
import sys

import numpy as np
import pytest

from drake_collab import InvalidInputError, optimize_placement
from drake_collab.cli.main import main
from drake_collab.io.tabular import save_points
from drake_collab.report.site import write_report

FIGURES = (
    "placement.png",
    "workspace.png",
    "convergence.png",
    "landscape.png",
    "joints.png",
    "retiming.png",
    "errors.png",
    "clearances.png",
)
HAS_VISUALIZATION = importlib.util.find_spec("drake_collab.report.meshcat") is not None
FAST = dict(landscape_resolution=3, landscape_margin=0.2)


@pytest.fixture(scope="module")
def inputs(iiwa, tmp_path_factory):
    """A small result saved with its workspace model (and points) beside it, as `make demo` does."""
    from test_plots import small_problem

    demo, model, points = small_problem(iiwa)
    result = optimize_placement(
        demo, model, robot=iiwa, restarts=2, max_iterations=5, seed=1, progress=False
    )
    folder = tmp_path_factory.mktemp("inputs")
    result.save(folder / "result.npz")
    model.save(folder / "workspace_model.json")
    save_points(folder / "workspace_points.csv", points)
    return folder, result


def digests(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()}


def referenced(index_text):
    return set(re.findall(r'(?:src|href)="([^"]+)"', index_text))


def test_cli_report_writes_every_figure_and_an_index_with_the_summary(inputs, tmp_path, capsys):
    folder, result = inputs
    before = digests(folder)
    code = main(["report", str(folder / "result.npz"), "--out", str(tmp_path / "report"),
                 "--cell", "table_left", "--resolution", "3"])  # fmt: skip
    assert code == 0
    index = tmp_path / "report" / "index.html"
    assert capsys.readouterr().out.strip().splitlines()[-1] == str(index)
    out = index.parent
    text = index.read_text(encoding="utf-8")
    for name in FIGURES:
        assert (out / name).stat().st_size > 1000
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs == set(FIGURES) and pngs <= referenced(text)
    assert f"<pre>{html.escape(result.summary())}</pre>" in text
    manifest = json.loads((out / "report.json").read_text())
    assert manifest["workspace"] == str(folder / "workspace_model.json")  # found beside it
    if HAS_VISUALIZATION:
        assert (out / "scene.html").stat().st_size > 10_000 and "scene.html" in referenced(text)
    else:
        assert "no 3-D view" in text
    assert digests(folder) == before


@pytest.mark.slow
def test_skipped_figures_are_said_and_stale_ones_removed(inputs, tmp_path, iiwa, monkeypatch):
    folder, _ = inputs
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(folder / "result.npz", lone / "result.npz")
    points = tmp_path / "points.npz"
    np.savez(points, points=np.loadtxt(folder / "workspace_points.csv", delimiter=",", skiprows=1))
    # First with a points file (fitted on the fly), into the result's own folder...
    write_report(lone / "result.npz", lone, workspace=points, robot=iiwa, **FAST)
    assert (lone / "landscape.png").is_file() and (lone / "result.npz").is_file()
    before = digests(lone)["result.npz"]
    # ... then without any model nor 3-D module: the earlier figures must not linger.
    monkeypatch.setitem(sys.modules, "drake_collab.report.meshcat", None)  # import -> ImportError
    index = write_report(lone / "result.npz", lone, robot=iiwa, **FAST)
    text = index.read_text(encoding="utf-8")
    assert "no human workspace model" in text and "no 3-D view" in text
    for name in ("workspace.png", "landscape.png", "scene.html"):
        assert not (lone / name).exists() and name not in referenced(text)
    assert {p.name for p in lone.glob("*.png")} == {
        "placement.png",
        "convergence.png",
        "joints.png",
        "retiming.png",
        "errors.png",
        "clearances.png",
    }
    assert {p.name for p in lone.glob("*.png")} <= referenced(text)
    assert digests(lone)["result.npz"] == before


def test_bad_inputs_name_the_file(inputs, tmp_path, iiwa, lwr, capsys):
    folder, _ = inputs
    with pytest.raises(InvalidInputError, match="nothing.npz"):
        write_report(tmp_path / "nothing.npz", tmp_path / "out", robot=iiwa)
    with pytest.raises(InvalidInputError, match="missing.json"):
        write_report(folder / "result.npz", tmp_path / "out", workspace=tmp_path / "missing.json")
    with pytest.raises(InvalidInputError, match="result.npz.*not robot 'lwr4'"):
        write_report(folder / "result.npz", tmp_path / "out", robot=lwr)
    with pytest.raises(InvalidInputError, match="cell must be"):
        write_report(folder / "result.npz", tmp_path / "out", robot=iiwa, cell="kitchen")
    assert not (tmp_path / "out").exists()
    missing = tmp_path / "no_such_result.npz"
    assert main(["report", str(missing), "--out", str(tmp_path / "r2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0] and err[0].startswith("drake-collab report")


def test_a_report_that_fails_half_way_leaves_the_folder_as_it_was(inputs, tmp_path):
    import drake_collab.report.plots as plots

    folder, _ = inputs
    out = tmp_path / "report"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    original = plots.plot_convergence

    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    plots.plot_convergence = broken
    try:
        with pytest.raises(RuntimeError, match="disk full"):
            write_report(folder / "result.npz", out, **FAST)
    finally:
        plots.plot_convergence = original
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report"]  # no staging folder left
