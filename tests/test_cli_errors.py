"""Every subcommand with broken input: exit 2, one line on stderr, never a traceback."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_collab import HumanWorkspaceModel, synthetic
from drake_collab.cli.main import main
from drake_collab.io import save_demo_npz, save_points
from drake_collab.schema.cell import Cell


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("broken")
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(8.0)
    points = synthetic.workspace_recording(Cell.table_left(), num_points=400, seed=0)
    save_demo_npz(folder / "demo.npz", demo)
    save_points(folder / "points.csv", points)
    HumanWorkspaceModel(random_state=0).fit(points).save(folder / "model.json")
    (folder / "empty.npz").write_bytes(b"")
    (folder / "cut.npz").write_bytes((folder / "demo.npz").read_bytes()[:200])
    (folder / "garbage.csv").write_bytes(bytes(range(256)))
    (folder / "a_file").write_text("not a folder\n")
    (folder / "folder").mkdir()
    (folder / "bad.yaml").write_text("restarts: [8\n")
    bvh = (
        "HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
        " JOINT RightHand\n {\n  OFFSET -40 40 20\n  CHANNELS 0\n }\n}\nMOTION\nFrames: 2\n"
        "Frame Time: 0.1\n0 95 0\n10 95 0\n"
    )
    (folder / "a.bvh").write_text(bvh)
    (folder / "b.bvh").write_text(bvh.replace("OFFSET -40", "OFFSET 40"))
    (folder / "cut.bvh").write_text(bvh[:-4])
    return folder


OPT = ["optimize", "--demo", "{f}/demo.npz", "--workspace", "{f}/model.json", "--quiet"]
CASES = {
    "seed -1": [*OPT, "--seed", "-1", "--out", "{t}/r.npz"],
    "empty demo npz": [
        "optimize",
        "--demo",
        "{f}/empty.npz",
        "--workspace",
        "{f}/model.json",
        "--out",
        "{t}/r.npz",
    ],
    "truncated demo npz": [
        "optimize",
        "--demo",
        "{f}/cut.npz",
        "--workspace",
        "{f}/model.json",
        "--out",
        "{t}/r.npz",
    ],
    "empty workspace npz": [
        "optimize",
        "--demo",
        "{f}/demo.npz",
        "--workspace",
        "{f}/empty.npz",
        "--out",
        "{t}/r.npz",
    ],
    "garbage workspace": [
        "optimize",
        "--demo",
        "{f}/demo.npz",
        "--workspace",
        "{f}/garbage.csv",
        "--out",
        "{t}/r.npz",
    ],
    "out is a folder": [*OPT, "--out", "{f}/folder"],
    "out under a file": [*OPT, "--out", "{f}/a_file/r.npz"],
    "same body twice": [*OPT, "--human", "A", "--robot-body", "A", "--out", "{t}/r.npz"],
    "bad scenario": [*OPT, "--config", "{f}/bad.yaml", "--out", "{t}/r.npz"],
    "report of an empty result": ["report", "{f}/empty.npz", "--out", "{t}/report"],
    "report of a demo file": ["report", "{f}/demo.npz", "--out", "{t}/report"],
    "ik of garbage": ["ik", "--poses", "{f}/garbage.csv", "--out", "{t}/q.csv"],
    "ik of a missing file": ["ik", "--poses", "{f}/missing.csv", "--out", "{t}/q.csv"],
    "demo into a file": ["demo", "--quick", "--out", "{f}/a_file"],
    "one BVH file": [*OPT[:2], "{f}/a.bvh", *OPT[3:], "--length-unit", "cm", "--out", "{t}/r.npz"],
    "a partner for a demo npz": [*OPT, "--partner-demo", "{f}/b.bvh", "--out", "{t}/r.npz"],
    "BVH without a unit": [
        *OPT[:2],
        "{f}/a.bvh",
        *OPT[3:],
        "--partner-demo",
        "{f}/b.bvh",
        "--out",
        "{t}/r.npz",
    ],  # fmt: skip
    "BVH cut off": [
        *OPT[:2],
        "{f}/cut.bvh",
        *OPT[3:],
        "--partner-demo",
        "{f}/b.bvh",
        "--length-unit",
        "cm",
        "--out",
        "{t}/r.npz",
    ],  # fmt: skip
    "BVH in odd units": [
        *OPT[:2],
        "{f}/a.bvh",
        *OPT[3:],
        "--partner-demo",
        "{f}/b.bvh",
        "--length-unit",
        "furlong",
        "--out",
        "{t}/r.npz",
    ],  # fmt: skip
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_input_is_one_line_and_exit_2(inputs, tmp_path, capsys, case):
    argv = [a.format(f=inputs, t=tmp_path) for a in CASES[case]]
    before = sorted(p.name for p in inputs.iterdir())
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in inputs.iterdir()) == before  # nothing of ours was touched
    assert not list(tmp_path.glob("**/*.tmp*"))


_WORDS = st.sampled_from(
    ["optimize", "report", "ik", "demo", "sweep", "--demo", "--workspace", "--out", "--seed",
     "--restarts", "--robot", "--human", "--robot-body", "--config", "--poses", "--method",
     "--partner-demo", "--length-unit", "--despike", "x.bvh", "cm",
     "-1", "0", "3", "nan", "x", "", "iiwa14", "ur5", "paper", "--quiet", "--quick"]
)  # fmt: skip


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(words=st.lists(_WORDS, max_size=8))
def test_the_command_line_never_prints_a_traceback(tmp_path, capsys, words):
    argv = [w if not w.startswith("x") else str(tmp_path / w) for w in words]
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse: usage and one error line, exit 2
        code = stop.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 2), (argv, err)
    assert np.isfinite(float(code))
