"""What a sweep's user reads: ``summary.csv`` and ``index.html`` with its plots.

``summary.csv`` has one row per job (:data:`COLUMNS`, units in the names);
measures that other modules add to :class:`~drake_collab.PlacementResult`
(joint margin, comfort, clearances, slowdown) are empty where absent.
``index.html`` answers the questions a cell designer asks of many takes:

- the best cell per demonstration (for each take, robot and role: which cell
  reaches every frame at the lowest cost φ);
- the best robot per cell (for each cell and role: which robot reaches every
  frame of the most takes, wins most takes, at the lowest median φ);
- the spread of θ across takes (for each cell, robot and role: is one layout
  good for every take? the θ* of the takes within ``tolerance``).

Ranking: fewer unreached frames first, then lower total cost. Every cost
compared is the same φ (same weights) of the same demonstration, so cells and
robots are compared on equal terms. The plots are PNGs beside ``index.html``.
"""

from __future__ import annotations

import csv
import html
import io
import math
import os
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from drake_collab._files import atomic_write

if TYPE_CHECKING:
    from drake_collab.results.multi_take import MultiTakeResult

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

COLUMNS = (
    "name",
    "demo",
    "workspace",
    "robot",
    "cell",
    "role",
    "status",
    "x_m",
    "y_m",
    "yaw_rad",
    "cost_total",
    "cost_accuracy",
    "cost_orientation",
    "cost_human",
    "cost_joints",
    "cost_workspace",
    "frames_reached",
    "frames",
    "max_position_error_m",
    "max_orientation_error_rad",
    "min_joint_margin",
    "human_comfort",
    "slowdown",
    "min_clearance_m",
    "min_human_clearance_m",
    "human_start_x_m",
    "human_start_y_m",
    "wall_time_s",
    "worker",
    "error",
    "notes",
)
"""The columns of ``summary.csv``; ``status`` is computed, skipped, failed or not run."""

ROBUST_COLUMNS = (
    "group",
    "cell",
    "robot",
    "role",
    "workspace",
    "takes",
    "members",
    "status",
    "x_m",
    "y_m",
    "yaw_rad",
    "robust_cost_total",
    "per_take_cost_total",
    "price",
    "all_reached",
    "frames_reached",
    "frames",
    "max_position_error_m",
    "min_joint_margin",
    "max_distance_m",
    "max_turn_rad",
    "wall_time_s",
    "worker",
    "error",
    "notes",
)
"""The columns of ``robust.csv``, one row per group of takes (see :func:`compare_with_takes`).

``members``: the takes' job names, ``;``-separated, in the order of the
result's ``take_NNN.npz``; ``robust_cost_total``: Σ_k φ_k(θ) at the group's one
θ; ``per_take_cost_total``: Σ_k φ_k(θ*_k) at each take's own optimum (nan when
a take has none); ``price`` = the difference; ``min_joint_margin`` [rad] over
every frame of every take at θ; ``max_distance_m`` / ``max_turn_rad``: the
farthest take's θ* from θ, in the plane and in yaw.
"""

DONE = ("computed", "skipped")


@dataclass(frozen=True)
class RobustGroup:
    """One group of a sweep's robust placement: its ``robust.csv`` row and its result.

    ``result`` is None where the group failed, did not run, or its folder
    could not be read.
    """

    row: Mapping[str, Any]
    result: MultiTakeResult | None = None


# A layout serves every take when the takes' θ* lie within these of their mean.
DEFAULT_TOLERANCE = (0.05, math.radians(5.0))


# --------------------------------------------------------------------------- the table
def _cell_text(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def _write_csv(
    rows: Sequence[Mapping[str, Any]],
    path: str | os.PathLike[str],
    columns: Sequence[str],
    cell_text: Callable[[object], str],
) -> Path:
    def write(tmp: Path) -> None:
        with open(tmp, "w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(columns)
            for row in rows:
                writer.writerow([cell_text(row.get(column)) for column in columns])

    return atomic_write(path, write, overwrite=True)


def write_summary_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write ``rows`` as CSV with :data:`COLUMNS` (missing values empty), atomically."""
    return _write_csv(rows, path, COLUMNS, _cell_text)


def _robust_cell_text(value: object) -> str:
    # A number that cannot be computed (a take without its own optimum) reads "nan",
    # not empty as if the column did not apply.
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return "" if value is None else str(value)


def write_robust_csv(rows: Sequence[Mapping[str, Any]], path: str | os.PathLike[str]) -> Path:
    """Write the robust groups' rows as CSV with :data:`ROBUST_COLUMNS`, atomically."""
    return _write_csv(rows, path, ROBUST_COLUMNS, _robust_cell_text)


def compare_with_takes(
    robust_row: Mapping[str, Any], take_rows: Sequence[Mapping[str, Any]]
) -> dict[str, Any]:
    """``robust_row`` completed with the comparison against its takes' own optima.

    Args:
        robust_row: the group's row: its θ (``x_m``, ``y_m`` [m], ``yaw_rad``
            [rad]) and ``robust_cost_total`` (absent where the group failed).
        take_rows: the ``summary.csv`` rows of its takes, in order.

    Adds ``per_take_cost_total`` (Σ φ*, nan unless every take has a result),
    ``price`` (robust − Σ φ*, nan where either is missing), ``max_distance_m``
    [m] and ``max_turn_rad`` [rad] (the farthest θ* among the takes that have
    one; nan where none or no robust θ).
    """
    nan = float("nan")
    row = dict(robust_row)
    done = _done(take_rows)
    per_take = sum(float(r["cost_total"]) for r in done) if len(done) == len(take_rows) else nan
    robust = row.get("robust_cost_total")
    row["per_take_cost_total"] = per_take
    row["price"] = float(robust) - per_take if isinstance(robust, int | float) else nan
    if done and all(_number(row.get(k)) for k in ("x_m", "y_m", "yaw_rad")):
        x, y, yaw = float(row["x_m"]), float(row["y_m"]), float(row["yaw_rad"])
        row["max_distance_m"] = max(
            math.hypot(float(r["x_m"]) - x, float(r["y_m"]) - y) for r in done
        )
        row["max_turn_rad"] = max(
            abs(math.remainder(float(r["yaw_rad"]) - yaw, math.tau)) for r in done
        )
    else:
        row["max_distance_m"] = row["max_turn_rad"] = nan
    return row


# --------------------------------------------------------------------------- analysis
def _done(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    return [r for r in rows if r.get("status") in DONE and _number(r.get("cost_total"))]


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _rank(row: Mapping[str, Any]) -> tuple[int, float]:
    """Fewer unreached frames first, then the lower total cost."""
    return int(row["frames"]) - int(row["frames_reached"]), float(row["cost_total"])


def _all_reached(row: Mapping[str, Any]) -> bool:
    return int(row["frames_reached"]) == int(row["frames"])


def best_cell_per_demo(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For each (demo, robot, role): the best cell, its cost, and the runner-up."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in _done(rows):
        groups[(row["demo"], row["robot"], row["role"])].append(row)
    out = []
    for (demo, robot, role), members in groups.items():
        ranked = sorted(members, key=_rank)
        best = ranked[0]
        second = ranked[1] if len(ranked) > 1 else None
        out.append(
            {
                "demo": demo,
                "robot": robot,
                "role": role,
                "cells": len(ranked),
                "best_cell": best["cell"],
                "cost_total": float(best["cost_total"]),
                "frames_reached": int(best["frames_reached"]),
                "frames": int(best["frames"]),
                "runner_up": "" if second is None else second["cell"],
                "runner_up_cost": "" if second is None else float(second["cost_total"]),
                "job": best["name"],
            }
        )
    return out


def best_robot_per_cell(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For each (cell, role) and robot: takes, takes fully reached, takes won, median cost.

    The best robot reaches every frame of the most takes, then wins the most
    takes (the best rank among the robots on the same take), then has the lower
    median cost. Rows are sorted by cell, role, then best robot first.
    """
    done = _done(rows)
    by_take: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in done:
        by_take[(row["cell"], row["role"], row["demo"])].append(row)
    wins: dict[tuple[str, str, str], int] = defaultdict(int)
    for (cell, role, _), members in by_take.items():
        wins[(cell, role, min(members, key=_rank)["robot"])] += 1
    stats: dict[tuple[str, str], dict[str, dict[str, Any]]] = defaultdict(dict)
    costs: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for row in done:
        key = (row["cell"], row["role"], row["robot"])
        costs[key].append(float(row["cost_total"]))
        entry = stats[(row["cell"], row["role"])].setdefault(
            row["robot"], {"takes": 0, "fully_reached": 0}
        )
        entry["takes"] += 1
        entry["fully_reached"] += int(_all_reached(row))
    out = []
    for (cell, role), robots in sorted(stats.items()):
        entries = []
        for robot, entry in robots.items():
            entries.append(
                {
                    "cell": cell,
                    "role": role,
                    "robot": robot,
                    **entry,
                    "wins": wins[(cell, role, robot)],
                    "median_cost": float(np.median(costs[(cell, role, robot)])),
                }
            )
        entries.sort(key=lambda e: (-e["fully_reached"], -e["wins"], e["median_cost"]))
        for i, entry in enumerate(entries):
            entry["best"] = i == 0
        out.extend(entries)
    return out


def _circular_mean(angles: np.ndarray) -> float:
    return float(np.arctan2(np.mean(np.sin(angles)), np.mean(np.cos(angles))))


def theta_spread(
    rows: Sequence[Mapping[str, Any]], *, tolerance: tuple[float, float] = DEFAULT_TOLERANCE
) -> list[dict[str, Any]]:
    """For each (cell, robot, role): the spread of θ* over the takes.

    ``tolerance`` = (distance [m], angle [rad]): one layout serves every take
    when every take's (x, y) lies within the distance of the takes' mean and
    its yaw within the angle of their circular mean. Yaw statistics are
    circular (the circular standard deviation √(−2 ln R)).
    """
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in _done(rows):
        groups[(row["cell"], row["robot"], row["role"])].append(row)
    out = []
    for (cell, robot, role), members in sorted(groups.items()):
        xy = np.array([[float(r["x_m"]), float(r["y_m"])] for r in members])
        yaw = np.array([float(r["yaw_rad"]) for r in members])
        mean_xy = xy.mean(axis=0)
        mean_yaw = _circular_mean(yaw)
        resultant = float(np.hypot(np.mean(np.cos(yaw)), np.mean(np.sin(yaw))))
        distance = np.linalg.norm(xy - mean_xy, axis=1)
        turn = np.abs(np.angle(np.exp(1j * (yaw - mean_yaw))))
        out.append(
            {
                "cell": cell,
                "robot": robot,
                "role": role,
                "takes": len(members),
                "mean_x_m": float(mean_xy[0]),
                "mean_y_m": float(mean_xy[1]),
                "mean_yaw_rad": mean_yaw,
                "std_x_m": float(xy[:, 0].std()),
                "std_y_m": float(xy[:, 1].std()),
                "std_yaw_rad": float(math.sqrt(max(0.0, -2.0 * math.log(max(resultant, 1e-300))))),
                "max_distance_m": float(distance.max()),
                "max_turn_rad": float(turn.max()),
                "takes_fully_reached": sum(int(_all_reached(r)) for r in members),
                "one_layout": bool(distance.max() <= tolerance[0] and turn.max() <= tolerance[1]),
            }
        )
    return out


# --------------------------------------------------------------------------- plots
def _save_figure(fig: Any, path: Path) -> Path:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    data = buffer.getvalue()
    return atomic_write(path, lambda tmp: tmp.write_bytes(data), overwrite=True)


def _yaw_arrows(
    ax: Any,
    x: float | np.ndarray,
    y: float | np.ndarray,
    yaw: float | np.ndarray,
    *,
    length: float,
    width: float,
    color: str,
) -> None:
    """Arrows of ``length`` [m] from (x, y) [m] along yaw [rad], drawn to the plot's scale."""
    ax.quiver(
        x,
        y,
        length * np.cos(yaw),
        length * np.sin(yaw),
        angles="xy",
        scale_units="xy",
        scale=1,
        width=width,
        color=color,
    )


def _plot_theta_spread(
    rows: Sequence[Mapping[str, Any]], path: Path, limit: int = 12
) -> Path | None:
    from matplotlib.figure import Figure

    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in _done(rows):
        groups[(row["cell"], row["robot"], row["role"])].append(row)
    if not groups:
        return None
    keys = sorted(groups)[:limit]
    cols = min(3, len(keys))
    nrows = math.ceil(len(keys) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.8 * nrows), layout="constrained")
    for i, key in enumerate(keys):
        ax = fig.add_subplot(nrows, cols, i + 1)
        members = groups[key]
        x = np.array([float(r["x_m"]) for r in members])
        y = np.array([float(r["y_m"]) for r in members])
        yaw = np.array([float(r["yaw_rad"]) for r in members])
        reached = np.array([_all_reached(r) for r in members])
        arrow = 0.1
        _yaw_arrows(ax, x, y, yaw, length=arrow, width=0.004, color="0.4")
        ax.scatter(x[reached], y[reached], s=22, color="tab:blue", label="every frame reached")
        if (~reached).any():
            ax.scatter(
                x[~reached], y[~reached], s=22, color="tab:red", marker="x", label="frames missed"
            )
        ax.scatter([x.mean()], [y.mean()], s=90, marker="*", color="k", label="mean")
        ax.plot([0], [0], marker="s", color="tab:orange", linestyle="none", label="robot base")
        # Every take, its yaw arrow and the robot's base inside the frame, to scale.
        xs = np.concatenate([x, x + arrow * np.cos(yaw), [0.0]])
        ys = np.concatenate([y, y + arrow * np.sin(yaw), [0.0]])
        half = 0.55 * max(np.ptp(xs), np.ptp(ys), 0.2)
        cx, cy = 0.5 * (xs.max() + xs.min()), 0.5 * (ys.max() + ys.min())
        ax.set_xlim(cx - half, cx + half)
        ax.set_ylim(cy - half, cy + half)
        ax.set_aspect("equal")
        ax.set_title(" / ".join(p for p in key if p) + f"  ({len(members)} takes)", fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.grid(True, alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7, loc="best")
    fig.suptitle("θ* of each take: position (dots) and yaw (arrows)")
    return _save_figure(fig, path)


def _plot_costs(rows: Sequence[Mapping[str, Any]], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    done = _done(rows)
    if not done:
        return None
    cells = sorted({r["cell"] for r in done})
    series = sorted({(r["robot"], r["role"]) for r in done})
    fig = Figure(figsize=(max(5.0, 1.6 * len(cells) + 2.0), 4.0), layout="constrained")
    ax = fig.add_subplot(1, 1, 1)
    rng = np.random.default_rng(0)
    width = 0.8 / max(1, len(series))
    for j, (robot, role) in enumerate(series):
        xs: list[float] = []
        ys: list[float] = []
        for i, cell in enumerate(cells):
            values = [
                float(r["cost_total"])
                for r in done
                if r["cell"] == cell and r["robot"] == robot and r["role"] == role
            ]
            offset = -0.4 + width * (j + 0.5)
            xs.extend(i + offset + rng.uniform(-0.3, 0.3, len(values)) * width)
            ys.extend(values)
        ax.scatter(xs, ys, s=14, label=f"{robot} ({role})")
    ax.set_xticks(range(len(cells)), [c or "(scenario's)" for c in cells])
    ax.set_yscale("symlog")
    # symlog does not pad by itself: a factor 2 beyond the extreme costs (in log terms).
    totals = [float(r["cost_total"]) for r in done]
    low, high = min(totals), max(totals)
    ax.set_ylim(
        2.0 * low if low < 0 else min(0.0, low),
        2.0 * high if high > 0 else 1.0,
    )
    ax.set_ylabel("total cost φ(θ*) (symlog)")
    ax.set_title("cost of each take, by cell and robot (lower is better)")
    ax.grid(True, axis="y", alpha=0.3)
    ax.legend(fontsize=8)
    return _save_figure(fig, path)


# --------------------------------------------------------------------------- HTML
def _format(value: object, digits: int = 4) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else ""
    return "" if value is None else str(value)


def _table(records: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]]) -> str:
    if not records:
        return "<p><em>none</em></p>"
    head = "".join(f"<th>{html.escape(title)}</th>" for _, title in columns)
    body = []
    for record in records:
        cls = ' class="best"' if record.get("best") is True else ""
        cells = "".join(f"<td>{html.escape(_format(record.get(k)))}</td>" for k, _ in columns)
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _degrees(records: list[dict[str, Any]], keys: Sequence[str]) -> list[dict[str, Any]]:
    out = []
    for record in records:
        copy = dict(record)
        for key in keys:
            if _number(copy.get(key)):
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
        if _number(record.get("yaw_rad")):
            record["yaw_deg"] = math.degrees(float(record["yaw_rad"]))
        if _number(record.get("min_joint_margin")):
            record["min_joint_margin_deg"] = math.degrees(float(record["min_joint_margin"]))
        if _number(record.get("max_turn_rad")):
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
        members = [by_name.get(m, {}) for m in _members(group.row)]
        parts.append(f"<h3>{html.escape(name)}</h3>")
        parts.append(_table(_take_records(group, members), _TAKE_COLUMNS))
        if plot_dir is not None and plotted < plot_limit:
            png = _plot_robust_group(group, members, Path(plot_dir) / f"robust_{name}.png")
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


def _members(row: Mapping[str, Any]) -> list[str]:
    return [m for m in str(row.get("members", "")).split(";") if m]


def _take_records(group: RobustGroup, members: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One record per take of a group: its φ at the robust θ and at its own θ*."""
    assert group.result is not None
    result = group.result
    theta = result.theta
    records = []
    for job, demo, take, own in zip(
        _members(group.row), result.names, result.takes, members, strict=True
    ):
        own_cost = float(own["cost_total"]) if _done([own]) else float("nan")
        margin = float(np.min(take.joint_margin)) if take.joint_margin.size else float("nan")
        distance = (
            math.hypot(float(own["x_m"]) - theta.x, float(own["y_m"]) - theta.y)
            if _done([own])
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


def _plot_robust_group(
    group: RobustGroup, members: Sequence[Mapping[str, Any]], path: Path
) -> Path:
    """Bars: each take's φ at the robust θ and its own φ*; the plane: θ*s around the robust θ."""
    from matplotlib.figure import Figure

    assert group.result is not None
    result = group.result
    jobs = _members(group.row)
    robust_costs = np.array([float(t.cost.total) for t in result.takes])
    own = [m if _done([m]) else None for m in members]
    own_costs = np.array([float("nan") if m is None else float(m["cost_total"]) for m in own])
    fig = Figure(figsize=(11.0, 4.2), layout="constrained")
    bars = fig.add_subplot(1, 2, 1)
    index = np.arange(len(jobs))
    bars.bar(index - 0.2, robust_costs, width=0.4, color="tab:blue", label="φ at the robust θ")
    bars.bar(index + 0.2, own_costs, width=0.4, color="tab:gray", label="φ* at its own θ*")
    bars.set_xticks(index, jobs, rotation=30, ha="right", fontsize=7)
    bars.axhline(0.0, color="k", linewidth=0.6)
    # The takes' own optima can be orders of magnitude below a poor common θ.
    sizes = np.abs(np.concatenate([robust_costs, own_costs]))
    sizes = sizes[np.isfinite(sizes)]
    if sizes.size and sizes.max() > 100.0 * max(float(sizes.min()), 1.0):
        bars.set_yscale("symlog", linthresh=1.0)
        bars.set_ylabel("cost φ of the take (symlog)")
    else:
        bars.set_ylabel("cost φ of the take")
    bars.set_title("each take: one layout vs its own optimum", fontsize=9)
    bars.grid(True, axis="y", alpha=0.3)
    bars.legend(fontsize=7)

    plane = fig.add_subplot(1, 2, 2)
    arrow = 0.1
    theta = result.theta
    xs: list[float] = [0.0, theta.x, theta.x + arrow * math.cos(theta.yaw)]
    ys: list[float] = [0.0, theta.y, theta.y + arrow * math.sin(theta.yaw)]
    for job, member in zip(jobs, own, strict=True):
        if member is None:
            continue
        x, y, yaw = float(member["x_m"]), float(member["y_m"]), float(member["yaw_rad"])
        _yaw_arrows(plane, x, y, yaw, length=arrow, width=0.004, color="0.5")
        plane.plot([theta.x, x], [theta.y, y], color="0.8", linewidth=0.8, zorder=0)
        plane.scatter([x], [y], s=22, color="tab:gray")
        plane.annotate(job, (x, y), fontsize=6, xytext=(3, 3), textcoords="offset points")
        xs += [x, x + arrow * math.cos(yaw)]
        ys += [y, y + arrow * math.sin(yaw)]
    _yaw_arrows(plane, theta.x, theta.y, theta.yaw, length=arrow, width=0.006, color="tab:blue")
    plane.scatter([theta.x], [theta.y], s=110, marker="*", color="tab:blue", label="robust θ")
    plane.scatter([], [], s=22, color="tab:gray", label="each take's θ*")
    plane.plot([0], [0], marker="s", color="tab:orange", linestyle="none", label="robot base")
    half = 0.55 * max(float(np.ptp(xs)), float(np.ptp(ys)), 0.2)
    cx, cy = 0.5 * (max(xs) + min(xs)), 0.5 * (max(ys) + min(ys))
    plane.set_xlim(cx - half, cx + half)
    plane.set_ylim(cy - half, cy + half)
    plane.set_aspect("equal")
    plane.set_xlabel("x [m]")
    plane.set_ylabel("y [m]")
    plane.set_title("θ: position (dots) and yaw (arrows)", fontsize=9)
    plane.grid(True, alpha=0.3)
    plane.legend(fontsize=7, loc="best")
    labels = [group.row.get(k) for k in ("cell", "robot", "role")]
    fig.suptitle(
        " / ".join(str(p) for p in labels if p)
        + f": one θ for {len(jobs)} takes (price {_format(group.row.get('price'))})"
    )
    return _save_figure(fig, path)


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
    theta_png = _plot_theta_spread(rows, out / "theta_spread.png")
    costs_png = _plot_costs(rows, out / "costs_by_cell.png")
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
