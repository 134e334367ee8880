"""The job ``make demo`` runs: the iiwa14 tracking a circle.

Writes the joint trajectory (CSV) and a plot of the per-frame errors under
the output folder. Replaced by the placement of a handover once placement
optimisation exists.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.math import RollPitchYaw

from drake_collab.ik import IkConfig, solve_trajectory_ik
from drake_collab.plots import plot_tracking_errors
from drake_collab.robot import load_robot

__all__ = ["run_circle_demo", "write_joint_csv"]


def write_joint_csv(path: Path, times, joint_names, q, success, position_error,
                    orientation_error) -> None:
    """One row per frame: t [s], each joint [rad], reached flag, errors [m, rad]."""
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["t", *joint_names, "success", "position_error", "orientation_error"]
    rows = np.column_stack([times, q, success.astype(float), position_error, orientation_error])
    np.savetxt(path, rows, delimiter=",", header=",".join(header), comments="", fmt="%.10g")


def run_circle_demo(out_dir: str | Path, *, frames: int = 100) -> dict:
    """Track a vertical 15 cm circle in front of the iiwa14; return figures."""
    out_dir = Path(out_dir)
    robot = load_robot("iiwa14")
    s = np.linspace(0.0, 2.0 * np.pi, frames)
    times = np.linspace(0.0, 4.0, frames)
    positions = np.c_[np.full(frames, 0.6), 0.15 * np.cos(s), 0.6 + 0.15 * np.sin(s)]
    R = RollPitchYaw(0.0, np.pi / 2, 0.0).ToRotationMatrix()
    quats = np.tile(R.ToQuaternion().wxyz(), (frames, 1))
    result = solve_trajectory_ik(robot, positions, quats, config=IkConfig(mode="soft"))
    write_joint_csv(out_dir / "joint_trajectory.csv", times, robot.joint_names, result.q,
                    result.success, result.position_error, result.orientation_error)
    plot_tracking_errors(times, result.position_error, result.orientation_error,
                         title="iiwa14 tracking a circle", path=out_dir / "tracking_errors.png")
    return {
        "frames": frames,
        "reached": int(result.success.sum()),
        "max_position_error_m": float(result.position_error.max()),
        "max_orientation_error_rad": float(np.nanmax(result.orientation_error)),
    }
