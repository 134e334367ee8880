"""The job ``make demo`` runs: a handover placed in a cell with the table on the left.

A synthetic two-person handover and a recording of where people work in the
cell (both seeded) go through :func:`~drake_collab.optimize_placement` with the
iiwa14. The inputs, the result, its summary, the joint trajectory and a report
(figures, a 3-D scene, ``report/index.html``) are written under the output
folder, so that ``drake-collab optimize`` can be run on the same files.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from drake_collab import synthetic
from drake_collab._files import atomic_write
from drake_collab.drake.robot import Robot, load_robot
from drake_collab.exceptions import DrakeCollabError, InvalidInputError
from drake_collab.io.tabular import save_demo_npz, save_points
from drake_collab.results.placement_result import PlacementResult
from drake_collab.schema.cell import Cell
from drake_collab.search.optimizer import optimize_placement
from drake_collab.workspace.model import HumanWorkspaceModel

if TYPE_CHECKING:
    from drake_collab.drake.retime import Retiming

__all__ = ["run_handover_demo", "write_joint_csv", "write_retimed_csv"]


def _write_csv(
    path: str | os.PathLike[str], header: Sequence[str], rows: np.ndarray, *, overwrite: bool
) -> Path:
    """A numeric CSV with one header line, written atomically."""
    return atomic_write(
        path,
        lambda tmp: np.savetxt(
            tmp, rows, delimiter=",", header=",".join(header), comments="", fmt="%.10g"
        ),
        overwrite=overwrite,
    )


def write_joint_csv(
    path: str | os.PathLike[str],
    times: npt.ArrayLike,
    joint_names: Sequence[str],
    q: npt.ArrayLike,
    success: npt.ArrayLike,
    position_error: npt.ArrayLike,
    orientation_error: npt.ArrayLike,
    *,
    overwrite: bool = True,
) -> Path:
    """One row per frame: t [s], each joint [rad], reached flag, errors [m, rad]."""
    header = ["t", *joint_names, "success", "position_error", "orientation_error"]
    rows = np.column_stack(
        [times, q, np.asarray(success, float), position_error, orientation_error]
    )
    return _write_csv(path, header, rows, overwrite=overwrite)


def write_retimed_csv(
    path: str | os.PathLike[str],
    retiming: Retiming,
    joint_names: Sequence[str],
    *,
    rate_hz: float = 100.0,
    overwrite: bool = True,
) -> Path:
    """The retimed joint trajectory sampled at ``rate_hz`` [Hz].

    Columns: t [s] (the new clock), t_demo [s] (the demonstration's time it
    plays), each joint [rad], then each joint's velocity [rad/s].
    """
    t, q, qd, _ = retiming.sample(rate_hz)
    rows = np.column_stack([t, retiming.demo_time(t), q, qd])
    header = ["t", "t_demo", *joint_names, *(f"{name}_velocity" for name in joint_names)]
    return _write_csv(path, header, rows, overwrite=overwrite)


# Marks a folder the demo wrote, so a rerun may replace its own files there.
_MARKER = ".drake_collab_demo"


def write_joint_outputs(
    result: PlacementResult,
    stem: str | os.PathLike[str],
    *,
    robot: Robot | None = None,
    overwrite: bool = True,
    acceleration_limits: npt.ArrayLike | None = None,
) -> tuple[list[Path], str]:
    """``<stem>.csv`` (the joints at the demonstrated timing) and ``<stem>_retimed.csv``.

    The retimed trajectory is Drake's Toppra on a smooth path through the IK
    answers (:meth:`PlacementResult.retime`, with ``acceleration_limits``
    [rad/s²], one value for every joint or one per joint; default: the
    robot's). Returns the files written and one line on the timing (or on why
    there is no retimed file).
    """
    stem = Path(stem)
    written = [
        write_joint_csv(
            stem.with_name(stem.name + ".csv"),
            result.times,
            result.joint_names,
            result.q,
            result.reachable,
            result.position_error,
            result.orientation_error,
            overwrite=overwrite,
        )  # fmt: skip
    ]
    if acceleration_limits is not None:
        limits = np.asarray(acceleration_limits, dtype=float)
        acceleration_limits = np.broadcast_to(limits, (len(result.joint_names),)) \
            if limits.size == 1 else limits  # fmt: skip
    try:
        retiming = result.retime(robot=robot, acceleration_limits=acceleration_limits)
    except DrakeCollabError as err:
        return written, f"  retiming: none, {stem.name}_retimed.csv not written ({err})"
    written.append(write_retimed_csv(stem.with_name(stem.name + "_retimed.csv"), retiming,
                                     result.joint_names, overwrite=overwrite))  # fmt: skip
    return written, (
        f"  retimed: {retiming.duration:.2f} s for a {result.times[-1] - result.times[0]:.2f} s "
        f"demonstration (slowdown {retiming.slowdown:.2f}), inside the velocity and "
        "acceleration limits"
    )


def run_handover_demo(
    out_dir: str | os.PathLike[str],
    *,
    quick: bool = False,
    progress: bool = True,
    report: bool = True,
    overwrite: bool = False,
) -> PlacementResult:
    """Place the synthetic handover in the table-left cell; write everything to ``out_dir``.

    Args:
        out_dir: output folder (made if missing; files the demo wrote before are replaced).
        quick: 15 Hz and 2 restarts instead of 60 Hz and 8 (for tests).
        progress: show the progress bar.
        report: also write the report (figures, 3-D scene, index.html) to ``out_dir/report``.
        overwrite: write into a non-empty folder that an earlier demo did not make.
    """
    out_dir = Path(out_dir)
    if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / _MARKER).exists():
        if not overwrite:
            raise InvalidInputError(
                f"{out_dir} is not empty and was not written by the demo; choose another "
                "folder or pass overwrite=True (--overwrite) to write into it"
            )
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / _MARKER).write_text("written by drake_collab.cli.quickstart.run_handover_demo\n")
    # Mocap noise (1 mm, about 1° on the wrist) would make the arm jitter: smooth first.
    demo = synthetic.handover(seed=0).smoothed(0.1).resample(15.0 if quick else 60.0)
    cell = Cell.table_left()
    points = synthetic.workspace_recording(cell, num_points=2000, seed=0)
    model = HumanWorkspaceModel(random_state=0).fit(points)
    save_demo_npz(out_dir / "demo.npz", demo, overwrite=True)
    save_points(out_dir / "workspace_points.csv", points, overwrite=True)
    model.save(out_dir / "workspace_model.json", overwrite=True)
    robot = load_robot("iiwa14")
    result = optimize_placement(
        demo, model, robot=robot, restarts=2 if quick else 8, seed=0, cell=cell, progress=progress
    )
    result.save(out_dir / "result.npz", overwrite=True)
    _, timing = write_joint_outputs(result, out_dir / "joint_trajectory", robot=robot)
    summary = result.summary() + "\n" + timing + "\n"
    atomic_write(out_dir / "summary.txt", lambda tmp: tmp.write_text(summary), overwrite=True)
    if report:
        from drake_collab.report.site import write_report

        write_report(
            out_dir / "result.npz",
            out_dir / "report",
            robot=robot,
            cell=cell,
            workspace=out_dir / "workspace_model.json",
            landscape_resolution=7 if quick else 21,
        )
    return result
