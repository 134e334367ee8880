"""Sweeps on Dask distributed: completion, resumption, broken jobs, dead workers, the report.

One 2-worker LocalCluster (processes, one thread each) serves the module; jobs
are tiny (handovers at 8 Hz, one restart of 5 iterations) so the whole file
stays within about a minute.
"""

from __future__ import annotations

import csv
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("distributed", reason="the sweep needs dask[distributed]")

from drake_collab import PlacementResult, optimize_placement, synthetic  # noqa: E402
from drake_collab.exceptions import ConfigError, InvalidInputError  # noqa: E402
from drake_collab.io import load_demo, load_points, save_demo_npz, save_points  # noqa: E402
from drake_collab.schema.cell import Cell  # noqa: E402
from drake_collab.schema.scenario import Scenario, save_scenario  # noqa: E402
from drake_collab.sweep import (  # noqa: E402
    Job,
    SweepConfig,
    load_sweep,
    run_sweep,
)
from drake_collab.sweep.report import (  # noqa: E402
    COLUMNS,
    RobustGroup,
    best_cell_per_demo,
    compare_with_takes,
    theta_spread,
    write_report,
)
from drake_collab.workspace.model import HumanWorkspaceModel  # noqa: E402

SCENARIO = Scenario(restarts=1, max_iterations=3, keyframes=None)
CELLS = ("table_left", "table_right")


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> Path:
    """Four tiny takes (8 Hz handovers) and a 300-point workspace recording per cell."""
    folder = tmp_path_factory.mktemp("sweep_inputs")
    for k in range(4):
        demo = synthetic.handover(seed=k, heading=0.2 * k).resample(8.0)
        save_demo_npz(folder / f"take{k}.npz", demo)
    for i, name in enumerate(CELLS):
        points = synthetic.workspace_recording(getattr(Cell, name)(), num_points=300, seed=i)
        save_points(folder / f"{name}.csv", points)
    save_scenario(SCENARIO, folder / "scenario.yaml")
    return folder


def eight_jobs(inputs: Path, scenario: object = SCENARIO) -> list[Job]:
    """2 takes × 2 cells × 2 roles."""
    return [
        Job(
            f"take{k}-{cell}-{role}",
            demo=inputs / f"take{k}.npz",
            workspace=inputs / f"{cell}.csv",
            cell=cell,
            role=role,
            scenario=scenario,
        )
        for k in range(2)
        for cell in CELLS
        for role in ("recorded", "swapped")
    ]


def read_summary(out: Path) -> list[dict[str, str]]:
    with open(out / "summary.csv", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def temporaries(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def swept(client, inputs, tmp_path_factory):
    """The eight jobs, run once for the tests that read their results."""
    jobs = eight_jobs(inputs)
    out = tmp_path_factory.mktemp("swept") / "sweep"
    summary = run_sweep(jobs, out, client=client, progress=False)
    return jobs, out, summary


@pytest.mark.slow
def test_eight_jobs_complete(swept):
    jobs, out, summary = swept
    names = [job.name for job in jobs]
    assert summary.computed == names, summary.errors
    assert summary.skipped == [] and summary.failed == [] and summary.workers == 2
    rows = read_summary(out)
    assert list(rows[0]) == list(COLUMNS)
    assert [r["name"] for r in rows] == names
    for job, row in zip(jobs, rows, strict=True):
        result = PlacementResult.load(out / f"{job.name}.npz")
        # The scenario inside is the job's: its cell, restarts serial, the sweep's settings.
        assert result.scenario.cell.name == job.cell
        assert result.scenario.workers == 1
        assert result.scenario.max_iterations == SCENARIO.max_iterations
        assert row["status"] == "computed" and row["cell"] == job.cell and row["role"] == job.role
        assert float(row["x_m"]) == result.theta.x and float(row["yaw_rad"]) == result.theta.yaw
        assert float(row["cost_total"]) == result.cost.total
        assert int(row["frames"]) == len(result.reachable)
        # The swapped role gives the arm the other partner's motion.
        demo = load_demo(job.demo)
        as_swept = demo.swapped() if job.role == "swapped" else demo
        placed = as_swept.transformed(result.theta).robot
        np.testing.assert_allclose(result.placed_demo.robot.positions, placed.positions, atol=1e-9)
    page = (out / "index.html").read_text(encoding="utf-8")
    for image in ("theta_spread.png", "costs_by_cell.png"):
        assert (out / image).stat().st_size > 0 and image in page
    assert temporaries(out) == []


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::drake_collab.exceptions.PlacementWarning")
def test_a_job_on_a_worker_gives_what_the_same_call_gives_here(swept):
    jobs, out, _ = swept
    job = jobs[0]
    model = HumanWorkspaceModel(random_state=SCENARIO.seed).fit(load_points(job.workspace))
    direct = optimize_placement(
        load_demo(job.demo),
        model,
        scenario=SCENARIO.with_overrides(cell=Cell.table_left()),
        workers=1,
        progress=False,
    )
    swept_result = PlacementResult.load(out / f"{job.name}.npz")
    assert np.array_equal(swept_result.theta.to_array(), direct.theta.to_array())


@pytest.mark.slow
def test_a_rerun_computes_nothing_and_starts_no_cluster(swept, tmp_path):
    jobs, finished, first = swept
    out = tmp_path / "again"
    shutil.copytree(finished, out)
    mtimes = {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")}
    # What a writer killed half-way leaves behind goes; a user's own dot-file stays.
    (out / f".{jobs[0].name}.npz.k1ll3d_x.npz").write_bytes(b"half a result")
    (out / ".keep").write_text("mine")
    again = run_sweep(jobs, out, progress=False, report=False)
    assert temporaries(out) == [".keep"]
    assert again.computed == [] and again.failed == []
    assert again.skipped == [job.name for job in jobs]
    assert again.workers == 0
    assert {p.name: p.stat().st_mtime_ns for p in out.glob("*.npz")} == mtimes
    rows = read_summary(out)
    assert [r["status"] for r in rows] == ["skipped"] * len(jobs)
    # The skipped rows carry the numbers of the run that computed them.
    assert [float(r["cost_total"]) for r in rows] == [r["cost_total"] for r in first.rows]


@pytest.mark.slow
def test_changed_inputs_are_recomputed_and_only_those(swept, client, tmp_path):
    jobs, finished, _ = swept
    out = tmp_path / "changed"
    shutil.copytree(finished, out)
    first = jobs[0]
    changed = Job(
        first.name,
        demo=first.demo,
        workspace=first.workspace,
        cell=first.cell,
        scenario=SCENARIO.with_overrides(seed=1),
    )
    summary = run_sweep([changed, *jobs[1:]], out, client=client, progress=False, report=False)
    assert summary.computed == [first.name]
    assert summary.skipped == [job.name for job in jobs[1:]]
    assert PlacementResult.load(out / f"{first.name}.npz").scenario.seed == 1


@pytest.mark.slow
def test_broken_jobs_are_reported_and_the_others_finish(client, inputs, tmp_path):
    corrupt = tmp_path / "corrupt.npz"
    corrupt.write_bytes(b"this is not an NPZ file")
    good = eight_jobs(inputs)[:1]
    broken = [
        Job("missing", demo=tmp_path / "no_such_take.npz", workspace=inputs / "table_left.csv"),
        Job("corrupt", demo=corrupt, workspace=inputs / "table_left.csv", scenario=SCENARIO),
        Job(
            "bad-robot",
            demo=inputs / "take0.npz",
            workspace=inputs / "table_left.csv",
            robot="iiwa15",
            scenario=SCENARIO,
        ),
    ]
    out = tmp_path / "sweep"
    summary = run_sweep(good + broken, out, client=client, progress=False)
    assert summary.computed == [job.name for job in good]
    assert summary.failed == ["missing", "corrupt", "bad-robot"]
    assert "no_such_take.npz does not exist" in summary.errors["missing"]
    assert "corrupt.npz" in summary.errors["corrupt"]
    assert "robot.name 'iiwa15' is not a shipped model" in summary.errors["bad-robot"]
    rows = {r["name"]: r for r in read_summary(out)}
    assert rows["corrupt"]["status"] == "failed" and "corrupt.npz" in rows["corrupt"]["error"]
    assert not (out / "corrupt.npz").exists() and not (out / "missing.npz").exists()
    assert "Failed jobs" in (out / "index.html").read_text(encoding="utf-8")


def _sweep_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


@pytest.mark.slow
def test_a_worker_killed_mid_job_has_its_job_rerun(client, inputs, tmp_path):
    jobs = eight_jobs(inputs)[::2]
    out = tmp_path / "sweep"
    killed: list[int] = []

    def kill_a_busy_worker() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            busy = {
                w: keys
                for w, keys in client.processing().items()
                if any("drake_collab-sweep" in str(k) for k in keys)
            }
            if busy:
                time.sleep(0.3)  # inside the job, not before it
                address = next(iter(busy))
                pid = _sweep_pids(client)[address]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_a_busy_worker)
    killer.start()
    summary = run_sweep(jobs, out, client=client, progress=False, report=False)
    killer.join()
    assert killed, "no worker was seen running a job"
    assert summary.computed == [job.name for job in jobs], summary.errors
    assert killed[0] not in _sweep_pids(client).values()
    assert temporaries(out) == []
    for job in jobs:
        PlacementResult.load(out / f"{job.name}.npz")


@pytest.mark.slow
def test_a_scheduler_restart_mid_sweep_resubmits_the_cancelled_jobs(client, inputs, tmp_path):
    jobs = eight_jobs(inputs)
    out = tmp_path / "sweep"
    restarted = threading.Event()

    def restart_when_busy() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if any(client.processing().values()):
                time.sleep(0.3)
                client.restart()
                restarted.set()
                return
            time.sleep(0.02)

    thread = threading.Thread(target=restart_when_busy)
    thread.start()
    summary = run_sweep(jobs, out, client=client, progress=False, report=False)
    thread.join()
    assert restarted.is_set()
    assert summary.computed == [job.name for job in jobs], summary.errors
    assert temporaries(out) == []


def test_job_names_and_folders_are_checked(inputs, tmp_path):
    for bad in ("../escape", "a/b", "", ".hidden", "x" * 129, "spa ce"):
        with pytest.raises(InvalidInputError, match="safe file name"):
            Job(bad, demo=inputs / "take0.npz", workspace=inputs / "table_left.csv")
    with pytest.raises(InvalidInputError, match="role must be one of"):
        Job("a", demo=inputs / "take0.npz", workspace=inputs / "table_left.csv", role="robot")
    twins = [
        Job(n, demo=inputs / "take0.npz", workspace=inputs / "table_left.csv")
        for n in ("Take", "take")
    ]
    with pytest.raises(InvalidInputError, match="repeats 'Take'"):
        run_sweep(twins, tmp_path / "twins", progress=False)
    assert not (tmp_path / "twins").exists()
    user_folder = tmp_path / "mine"
    user_folder.mkdir()
    (user_folder / "notes.txt").write_text("keep me")
    with pytest.raises(InvalidInputError, match="not a sweep's folder"):
        run_sweep(twins[:1], user_folder, progress=False)
    assert sorted(p.name for p in user_folder.iterdir()) == ["notes.txt"]


def test_a_sweep_file_lists_the_product_and_explicit_jobs(inputs, tmp_path):
    text = f"""
demos: ["{inputs}/take*.npz"]
cells:
  - {{name: table_left, workspace: {inputs}/table_left.csv}}
  - {{name: right, workspace: {inputs}/table_right.csv, cell: table_right}}
robots: [iiwa14, lwr4]
roles: [recorded, swapped]
scenario: {inputs}/scenario.yaml
jobs:
  - {{name: extra, demo: take0.npz, workspace: table_left.csv, robot: lwr4}}
"""
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    jobs = load_sweep(path).to_jobs(inputs)
    assert len(jobs) == 4 * 2 * 2 * 2 + 1
    first = jobs[0]
    assert first.name == "take0__table_left__iiwa14__recorded"
    assert first.cell == "table_left" and Path(first.scenario) == inputs / "scenario.yaml"
    right = next(j for j in jobs if j.name == "take3__right__lwr4__swapped")
    assert right.cell == "table_right" and right.robot == "lwr4" and right.role == "swapped"
    assert jobs[-1].name == "extra" and Path(jobs[-1].demo) == inputs / "take0.npz"

    path.write_text(text.replace("roles: [recorded, swapped]", "roles: [recorded, human]"))
    with pytest.raises(ConfigError, match=r"sweep.yaml: roles: 'human'"):
        load_sweep(path)
    path.write_text(text.replace("robots:", "robot:"))
    with pytest.raises(ConfigError, match="sweep.yaml: not a valid sweep file"):
        load_sweep(path)
    with pytest.raises(ConfigError, match="no jobs"):
        SweepConfig().validate()


def _row(cell: str, demo: str, cost: float, x: float, y: float, yaw: float, reached: int = 10):
    return {
        "name": f"{demo}-{cell}",
        "demo": demo,
        "robot": "iiwa14",
        "cell": cell,
        "role": "recorded",
        "status": "computed",
        "cost_total": cost,
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "frames_reached": reached,
        "frames": 10,
    }


def test_report_ranks_reached_frames_first_and_yaw_statistics_are_circular():
    rows = [
        _row("left", "take0", 5.0, 1.0, 0.0, math.radians(179.0)),
        _row("right", "take0", 1.0, 0.0, 1.0, 0.0, reached=9),  # cheaper but misses a frame
        _row("left", "take1", 7.0, 1.02, 0.0, math.radians(-179.0)),
        _row("right", "take1", 2.0, 0.0, 1.5, 0.5),
        {
            "name": "broken",
            "demo": "take2",
            "cell": "left",
            "robot": "iiwa14",
            "role": "recorded",
            "status": "failed",
            "error": "boom",
        },
    ]
    best = {r["demo"]: r for r in best_cell_per_demo(rows)}
    assert best["take0"]["best_cell"] == "left" and best["take0"]["runner_up"] == "right"
    assert best["take1"]["best_cell"] == "right"
    spread = {r["cell"]: r for r in theta_spread(rows, tolerance=(0.05, math.radians(5)))}
    left = spread["left"]
    assert left["takes"] == 2
    # 179° and -179° are 2° apart across ±180°, not 358°.
    assert abs(abs(left["mean_yaw_rad"]) - math.pi) < 1e-12
    assert left["max_turn_rad"] == pytest.approx(math.radians(1.0))
    assert left["max_distance_m"] == pytest.approx(0.01)
    assert left["one_layout"] is True
    assert spread["right"]["one_layout"] is False  # 0.25 m and 14° from the mean


@pytest.mark.slow
def test_ctrl_c_keeps_finished_results_and_a_rerun_finishes(client, inputs, tmp_path):
    takes = "\n".join(f"  - {inputs}/take{k}.npz" for k in range(4))
    config = tmp_path / "sweep.yaml"
    config.write_text(
        f"demos:\n{takes}\ncells:\n"
        + "".join(f"  - {{name: {c}, workspace: {inputs}/{c}.csv}}\n" for c in CELLS)
        + f"scenario: {inputs}/scenario.yaml\n"
    )
    out = tmp_path / "sweep"
    # A shell starts its foreground job with SIGINT at its default; a runner that started
    # pytest in the background (`cmd &`: SIGINT ignored, which every child inherits and
    # Python keeps) would leave the sweep deaf to the Ctrl-C below.
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        process = _start_sweep(config, out)
    finally:
        signal.signal(signal.SIGINT, inherited)
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and not list(out.glob("*.npz")):
            assert process.poll() is None, process.communicate()
            time.sleep(0.05)
        assert list(out.glob("*.npz")), "no job finished in time"
        # What a terminal's Ctrl-C does: SIGINT to the whole foreground process group.
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, err
    assert "run the same sweep again to continue" in err
    finished = sorted(p.stem for p in out.glob("*.npz"))
    assert 0 < len(finished) < 8
    assert temporaries(out) == []
    for name in finished:
        PlacementResult.load(out / f"{name}.npz")
    rows = {r["name"]: r["status"] for r in read_summary(out)}
    assert {n for n, s in rows.items() if s == "computed"} == set(finished)

    jobs = load_sweep(config).to_jobs(config.parent)
    rerun = run_sweep(jobs, out, client=client, progress=False, report=False)
    assert sorted(rerun.skipped) == finished
    assert sorted(rerun.computed + rerun.skipped) == sorted(job.name for job in jobs)


def _start_sweep(config: Path, out: Path) -> subprocess.Popen[str]:
    """The sweep CLI on 2 workers, in its own session (a process group to signal)."""
    return subprocess.Popen(
        [sys.executable, "-m", "drake_collab.sweep", str(config), "--out", str(out),
         "--workers", "2", "--quiet"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )  # fmt: skip


@pytest.mark.slow
def test_the_robust_placement_hook_compares_one_layout_with_the_per_take_optima(swept, tmp_path):
    jobs, out, summary = swept
    group = [r for r in summary.rows if (r["cell"], r["role"]) == ("table_left", "recorded")]
    assert len(group) == 2
    # Any θ and total cost fit the table; one take's own optimum stands in.
    stand_in = PlacementResult.load(out / f"{group[0]['name']}.npz")
    labels = {"group": "g", "cell": "table_left", "robot": "iiwa14", "role": "recorded"}
    row = compare_with_takes(
        {
            **labels,
            "takes": 2,
            "members": ";".join(r["name"] for r in group),
            "status": "computed",
            "x_m": stand_in.theta.x,
            "y_m": stand_in.theta.y,
            "yaw_rad": stand_in.theta.yaw,
            "robust_cost_total": stand_in.cost.total,
        },
        group,
    )
    page = write_report(summary.rows, tmp_path, robust=[RobustGroup(row=row)]).read_text(
        encoding="utf-8"
    )
    section = page.split("<h2>Robust placement across takes</h2>")[1].split("<h2>")[0]
    cells = re.findall(r"<td>([^<]*)</td>", section)
    per_take = sum(r["cost_total"] for r in group)
    assert cells[:4] == ["table_left", "iiwa14", "recorded", "2"]
    assert float(cells[7]) == pytest.approx(stand_in.cost.total, rel=1e-3)
    assert float(cells[8]) == pytest.approx(per_take, rel=1e-3)
    assert float(cells[9]) == pytest.approx(stand_in.cost.total - per_take, rel=1e-3, abs=1e-3)
    other = group[1]
    distance = math.hypot(other["x_m"] - stand_in.theta.x, other["y_m"] - stand_in.theta.y)
    assert float(cells[10]) == pytest.approx(distance, rel=1e-3)


@pytest.mark.parametrize(
    ("address", "message"),
    [
        ("not an address", "'not an address' is not a Dask scheduler address"),
        ("tcp://scheduler", "'tcp://scheduler' is not a Dask scheduler address"),
        ("scheduler:port", "is not a Dask scheduler address"),
        ("tcp://scheduler:99999", "is not a Dask scheduler address"),
        ("http://scheduler:8786", "unknown protocol 'http'"),
        ("inproc://", "no inproc location"),
        ("  ", "is empty"),
        ("no_such_scheduler.json", "scheduler file no_such_scheduler.json does not exist"),
    ],
)
def test_a_malformed_scheduler_address_fails_at_once(inputs, tmp_path, address, message):
    started = time.monotonic()
    with pytest.raises(ConfigError, match=message) as info:
        run_sweep(eight_jobs(inputs)[:1], tmp_path / "sweep", client=address, progress=False)
    assert "expected tcp://HOST:PORT" in str(info.value) or "does not exist" in message
    assert time.monotonic() - started < 5.0
    assert not (tmp_path / "sweep").exists()


def test_well_formed_scheduler_addresses_and_files_are_accepted(tmp_path):
    from drake_collab.sweep.cluster import Scheduler, check_client

    for address in (
        "tcp://127.0.0.1:8786",
        "127.0.0.1:8786",
        "scheduler.example.org:8786",
        "tcp://[::1]:8786",
        "tls://scheduler:8786",
        "ws://scheduler:8786",
        "inproc://10.0.0.1/1234/1",
    ):
        assert check_client(address) == Scheduler(address=address)
    file = tmp_path / "scheduler.json"
    file.write_text('{"address": "tcp://127.0.0.1:8786"}')
    assert check_client(str(file)) == Scheduler(scheduler_file=str(file))
    assert check_client(None) is None
    with pytest.raises(InvalidInputError, match="client must be a distributed.Client"):
        check_client(8786)


def test_a_scheduler_that_does_not_answer_fails_soon_naming_it(inputs, tmp_path):
    """The command line, in a fresh process: the address in the error, no Client.__del__ noise."""
    import socket

    from drake_collab.sweep import cluster

    assert cluster._CONNECT_TIMEOUT <= 10.0
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    config = tmp_path / "sweep.yaml"
    config.write_text(
        f"demos: [{inputs}/take0.npz]\ncells: [{{name: table_left, workspace: "
        f"{inputs}/table_left.csv}}]\nscenario: {inputs}/scenario.yaml\n"
    )
    script = (
        "import sys\n"
        "from drake_collab.sweep import cluster, command\n"
        "cluster._CONNECT_TIMEOUT = 1.0\n"
        "sys.exit(command.main(sys.argv[1:]))\n"
    )
    started = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-c", script, str(config), "--out", str(tmp_path / "out"),
         "--scheduler", address, "--quiet"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    elapsed = time.monotonic() - started
    assert done.returncode == 2, done.stderr
    assert f"cannot reach the Dask scheduler at {address}" in done.stderr
    assert "Traceback" not in done.stderr and "__del__" not in done.stderr, done.stderr
    assert elapsed < 60.0


@pytest.mark.slow
def test_a_scheduler_file_names_the_scheduler(client, tmp_path):
    from drake_collab.sweep.cluster import check_client, connect, workers_of

    # The module's cluster is shared: a test before this one restarts its workers.
    client.wait_for_workers(2, timeout=120)
    file = tmp_path / "scheduler.json"
    file.write_text(f'{{"address": "{client.scheduler.address}"}}')
    with connect(check_client(str(file)), 1) as connected:
        assert workers_of(connected) == 2
