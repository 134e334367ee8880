"""What a sweep's user reads: ``summary.csv``, ``robust.csv`` and ``index.html`` with its plots.

``summary.csv`` has one row per job (:data:`COLUMNS`, units in the names;
:class:`~drake_collab.sweep.rows.SummaryRow`); measures that other modules add
to :class:`~drake_collab.PlacementResult` (joint margin, comfort, clearances,
slowdown) are empty where absent. ``robust.csv`` has one row per group of
takes (:data:`ROBUST_COLUMNS`, :class:`~drake_collab.sweep.rows.RobustRow`).
``index.html`` answers the questions a cell designer asks of many takes:

- the best cell per demonstration (for each take, robot and role: which cell
  reaches every frame at the lowest cost φ);
- the best robot per cell (for each cell and role: which robot reaches every
  frame of the most takes, wins most takes, at the lowest median φ);
- the spread of θ across takes (for each cell, robot and role: is one layout
  good for every take? the θ* of the takes within ``tolerance``).

The numbers come from :mod:`drake_collab.sweep.analysis`, the PNG plots
beside ``index.html`` from :mod:`drake_collab.sweep.figures`; this module
writes the page and gathers the report's names.
"""

from __future__ import annotations

import html
import math
import os
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_collab._files import atomic_write
from drake_collab.sweep.analysis import (
    DEFAULT_TOLERANCE,
    RobustGroup,
    best_cell_per_demo,
    best_robot_per_cell,
    compare_with_takes,
    done,
    format_value,
    is_number,
    members_of,
    theta_spread,
)
from drake_collab.sweep.figures import plot_costs, plot_robust_group, plot_theta_spread
from drake_collab.sweep.rows import (
    COLUMNS,
    DONE,
    ROBUST_COLUMNS,
    write_robust_csv,
    write_summary_csv,
)

__all__ = [
    "COLUMNS",
    "ROBUST_COLUMNS",
    "RobustGroup",
    "best_cell_per_demo",
    "best_robot_per_cell",
    "compare_with_takes",
    "robust_section",
    "theta_spread",
    "write_report",
    "write_robust_csv",
    "write_summary_csv",
]


def _table(records: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]]) -> str:
    if not records:
        return "<p><em>none</em></p>"
    head = "".join(f"<th>{html.escape(title)}</th>" for _, title in columns)
    body = []
    for record in records:
        cls = ' class="best"' if record.get("best") is True else ""
        cells = "".join(f"<td>{html.escape(format_value(record.get(k)))}</td>" for k, _ in columns)
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _degrees(records: list[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    out = []
    for record in records:
        copy = dict(record)
        for key in keys:
            if is_number(copy.get(key)):
                copy[key.replace("_rad", "_deg")] = math.degrees(copy[key])
        out.append(copy)
    return out


def robust_section(
    rows: Sequence[Mapping[str, Any]],
    robust: Sequence[RobustGroup] | None,
    *,
    plot_dir: str | os.PathLike[str] | None = None,
    plot_limit: int = 24,
) -> str:
    """HTML comparing each group's one placement for every take with the takes' own optima.

    ``robust``: the sweep's groups (:class:`RobustGroup`, rows completed by
    :func:`compare_with_takes`); None: not requested. ``rows``: the sweep's
    per-take rows (the takes' own θ* and φ*). With ``plot_dir``, one PNG per
    group (the first ``plot_limit``) is written there: each take's φ at the
    robust θ beside its own φ*, and the takes' θ* around the robust θ.
    """
    title = "<h2>Robust placement across takes</h2>"
    if robust is None:
        return title + (
            "<p><em>Not requested for this sweep (<code>run_sweep(..., robust=True)</code>, "
            "<code>robust: true</code> in the sweep file or <code>--robust</code> compute one "
            "θ per cell for every take).</em></p>"
        )
    if not robust:
        return title + (
            "<p><em>Requested, but no two takes share cell, robot, role, workspace and "
            "scenario.</em></p>"
        )
    by_name = {str(r.get("name")): r for r in rows}
    parts = [
        title,
        "<p>For each group of takes that share cell, robot, role, workspace and scenario: one "
        "θ for all of them (the cost summed over the takes, "
        "<code>optimize_placement([take, ...])</code>) against the sum of the takes' own "
        "optima φ*(θ*). The price of one layout is the difference; it is ≥ 0 when every "
        "take's own search found its global optimum (a negative price: the robust θ serves "
        "some take better than its own search did). Every group: "
        "<a href='robust.csv'>robust.csv</a>; results in <code>robust/&lt;group&gt;/</code>.</p>",
    ]
    records = []
    for group in robust:
        record = dict(group.row)
        if is_number(record.get("yaw_rad")):
            record["yaw_deg"] = math.degrees(float(record["yaw_rad"]))
        if is_number(record.get("min_joint_margin")):
            record["min_joint_margin_deg"] = math.degrees(float(record["min_joint_margin"]))
        if is_number(record.get("max_turn_rad")):
            record["max_turn_deg"] = math.degrees(float(record["max_turn_rad"]))
        records.append(record)
    columns = [
        ("cell", "cell"),
        ("robot", "robot"),
        ("role", "role"),
        ("takes", "takes"),
        ("x_m", "robust x [m]"),
        ("y_m", "y [m]"),
        ("yaw_deg", "yaw [°]"),
        ("robust_cost_total", "robust Σφ"),
        ("per_take_cost_total", "Σ per-take φ*"),
        ("price", "price of one layout"),
        ("max_distance_m", "max distance to a take's θ* [m]"),
        ("max_turn_deg", "max turn [°]"),
        ("all_reached", "every frame reached"),
        ("min_joint_margin_deg", "min joint margin [°]"),
        ("status", "status"),
        ("group", "group"),
        ("error", "error"),
    ]
    parts.append(_table(records, columns))
    plotted = 0
    for group in robust:
        result = group.row.get("status") in DONE and group.result
        if not result:
            continue
        name = str(group.row["group"])
        members = [by_name.get(m, {}) for m in members_of(group.row)]
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(_table(_take_records(group, members), _TAKE_COLUMNS))
        if plot_dir is not None and plotted < plot_limit:
            png = plot_robust_group(group, members, Path(plot_dir) / f"robust_{name}.png")
            parts.append(f"<img src='{png.name}' alt='robust placement of {html.escape(name)}'>")
            plotted += 1
    if plot_dir is not None and plotted == plot_limit and len(robust) > plot_limit:
        parts.append(f"<p>Plots of the first {plot_limit} groups only.</p>")
    return "\n".join(parts)


_TAKE_COLUMNS = [
    ("job", "take (job)"),
    ("demo", "demonstration"),
    ("robust_cost", "φ at the robust θ"),
    ("own_cost", "φ* at its own θ*"),
    ("difference", "difference"),
    ("reached", "frames reached at the robust θ"),
    ("min_joint_margin_deg", "min joint margin [°]"),
    ("distance_m", "distance of its θ* [m]"),
]


def _take_records(group: RobustGroup, members: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One record per take of a group: its φ at the robust θ and at its own θ*."""
    assert group.result is not None
    result = group.result
    theta = result.theta
    records = []
    for job, demo, take, own in zip(
        members_of(group.row), result.names, result.takes, members, strict=True
    ):
        own_cost = float(own["cost_total"]) if done([own]) else float("nan")
        margin = float(np.min(take.joint_margin)) if take.joint_margin.size else float("nan")
        distance = (
            math.hypot(float(own["x_m"]) - theta.x, float(own["y_m"]) - theta.y)
            if done([own])
            else float("nan")
        )
        records.append(
            {
                "job": job,
                "demo": demo,
                "robust_cost": float(take.cost.total),
                "own_cost": own_cost,
                "difference": float(take.cost.total) - own_cost,
                "reached": f"{int(np.sum(take.reachable))}/{len(take.reachable)}",
                "min_joint_margin_deg": math.degrees(margin),
                "distance_m": distance,
            }
        )
    return records


_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; max-width: 75em; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f3f3f3; }
tr.best td { background: #e8f4e8; font-weight: 600; }
.failed { color: #a00; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0 1.5em; }
"""


def write_report(
    rows: Sequence[Mapping[str, Any]],
    out_dir: str | os.PathLike[str],
    *,
    robust: Sequence[RobustGroup] | None = None,
    tolerance: tuple[float, float] = DEFAULT_TOLERANCE,
) -> Path:
    """Write ``out_dir/index.html`` and its PNG plots from the sweep's rows; return the page.

    ``robust``: the robust groups, see :func:`robust_section` (None: not
    requested); ``tolerance``: see :func:`theta_spread` (distance [m], angle [rad]).
    """
    out = Path(out_dir)
    counts: dict[str, int] = defaultdict(int)
    for row in rows:
        counts[str(row.get("status", ""))] += 1
    theta_png = plot_theta_spread(rows, out / "theta_spread.png")
    costs_png = plot_costs(rows, out / "costs_by_cell.png")
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>drake_collab sweep</title>",
        f"<style>{_STYLE}</style></head><body>",
        f"<h1>Sweep: {html.escape(out.name)}</h1>",
        "<p>"
        + ", ".join(
            f"{counts[s]} {s}" for s in ("computed", "skipped", "failed", "not run") if counts[s]
        )
        + f" of {len(rows)} jobs. Every row: <a href='summary.csv'>summary.csv</a>.</p>",
    ]
    failed = [r for r in rows if r.get("status") == "failed"]
    if failed:
        parts.append("<h2 class='failed'>Failed jobs</h2>")
        parts.append(_table(failed, [("name", "job"), ("demo", "demo"), ("error", "error")]))
    parts.append("<h2>Best cell per demonstration</h2>")
    parts.append(
        "<p>For each take, robot and role: the cell that reaches every frame at the lowest "
        "cost φ(θ*).</p>"
    )
    parts.append(
        _table(
            [{**r, "demo": Path(r["demo"]).name} for r in best_cell_per_demo(rows)],
            [
                ("demo", "demo"),
                ("robot", "robot"),
                ("role", "role"),
                ("cells", "cells tried"),
                ("best_cell", "best cell"),
                ("cost_total", "φ"),
                ("frames_reached", "reached"),
                ("frames", "frames"),
                ("runner_up", "runner-up"),
                ("runner_up_cost", "its φ"),
                ("job", "job"),
            ],
        )
    )
    parts.append("<h2>Best robot per cell</h2>")
    parts.append(
        "<p>For each cell and role: takes with every frame reached, takes won against the "
        "other robots, median φ; the best robot is highlighted.</p>"
    )
    parts.append(
        _table(
            best_robot_per_cell(rows),
            [
                ("cell", "cell"),
                ("role", "role"),
                ("robot", "robot"),
                ("takes", "takes"),
                ("fully_reached", "every frame reached"),
                ("wins", "takes won"),
                ("median_cost", "median φ"),
            ],
        )
    )
    parts.append("<h2>Spread of θ across takes</h2>")
    parts.append(
        f"<p>Is one layout good for every take? Yes where every take's θ* lies within "
        f"{100 * tolerance[0]:.0f} cm and {math.degrees(tolerance[1]):.0f}° of the takes' mean "
        "(yaw statistics are circular).</p>"
    )
    parts.append(
        _table(
            _degrees(
                theta_spread(rows, tolerance=tolerance),
                ["mean_yaw_rad", "std_yaw_rad", "max_turn_rad"],
            ),
            [
                ("cell", "cell"),
                ("robot", "robot"),
                ("role", "role"),
                ("takes", "takes"),
                ("mean_x_m", "mean x [m]"),
                ("mean_y_m", "mean y [m]"),
                ("mean_yaw_deg", "mean yaw [°]"),
                ("std_x_m", "σx [m]"),
                ("std_y_m", "σy [m]"),
                ("std_yaw_deg", "σyaw [°]"),
                ("max_distance_m", "max distance [m]"),
                ("max_turn_deg", "max turn [°]"),
                ("takes_fully_reached", "fully reached"),
                ("one_layout", "one layout?"),
            ],
        )
    )
    if theta_png is not None:
        parts.append(f"<img src='{theta_png.name}' alt='theta of each take'>")
    if costs_png is not None:
        parts.append("<h2>Cost by cell and robot</h2>")
        parts.append(f"<img src='{costs_png.name}' alt='cost by cell'>")
    parts.append(robust_section(rows, robust, plot_dir=out))
    parts.append("<h2>All jobs</h2>")
    parts.append(
        _table(
            _degrees([dict(r) for r in rows], ["yaw_rad"]),
            [
                ("name", "job"),
                ("robot", "robot"),
                ("cell", "cell"),
                ("role", "role"),
                ("status", "status"),
                ("x_m", "x [m]"),
                ("y_m", "y [m]"),
                ("yaw_deg", "yaw [°]"),
                ("cost_total", "φ"),
                ("frames_reached", "reached"),
                ("frames", "frames"),
                ("max_position_error_m", "max error [m]"),
                ("wall_time_s", "time [s]"),
            ],
        )
    )
    parts.append("</body></html>\n")
    text = "\n".join(parts)
    return atomic_write(
        out / "index.html", lambda tmp: tmp.write_text(text, encoding="utf-8"), overwrite=True
    )
