"""The numbers a sweep's report shows: best cells, best robots, the spread of θ, robust groups.

Every function reads rows as mappings by column name (:class:`~drake_collab.sweep.rows.SummaryRow`,
:class:`~drake_collab.sweep.rows.RobustRow`, or plain dicts with the same keys).

Ranking: fewer unreached frames first, then lower total cost. Every cost
compared is the same φ (same weights) of the same demonstration, so cells and
robots are compared on equal terms.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, overload

import numpy as np

from drake_collab.sweep.rows import DONE, RobustRow

if TYPE_CHECKING:
    from drake_collab.results.multi_take import MultiTakeResult

__all__ = [
    "DEFAULT_TOLERANCE",
    "RobustGroup",
    "all_reached",
    "best_cell_per_demo",
    "best_robot_per_cell",
    "compare_with_takes",
    "done",
    "format_value",
    "is_number",
    "members_of",
    "theta_spread",
]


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


def done(rows: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """The rows that have a result and a finite total cost."""
    return [r for r in rows if r.get("status") in DONE and is_number(r.get("cost_total"))]


def is_number(value: object) -> bool:
    """A finite number (not a bool)."""
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _rank(row: Mapping[str, Any]) -> tuple[int, float]:
    """Fewer unreached frames first, then the lower total cost."""
    return int(row["frames"]) - int(row["frames_reached"]), float(row["cost_total"])


def all_reached(row: Mapping[str, Any]) -> bool:
    """Every frame of the row's job reached."""
    return int(row["frames_reached"]) == int(row["frames"])


def members_of(row: Mapping[str, Any]) -> list[str]:
    """A robust row's takes (job names), in order."""
    return [m for m in str(row.get("members", "")).split(";") if m]


def format_value(value: object, digits: int = 4) -> str:
    """How a value reads in the report: ``digits`` significant digits, flags yes/no."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}g}" if math.isfinite(value) else ""
    return "" if value is None else str(value)


@overload
def compare_with_takes(
    robust_row: RobustRow, take_rows: Sequence[Mapping[str, Any]]
) -> RobustRow: ...


@overload
def compare_with_takes(
    robust_row: Mapping[str, Any], take_rows: Sequence[Mapping[str, Any]]
) -> Mapping[str, Any]: ...


def compare_with_takes(
    robust_row: Mapping[str, Any], take_rows: Sequence[Mapping[str, Any]]
) -> Mapping[str, Any]:
    """``robust_row`` completed with the comparison against its takes' own optima.

    A :class:`~drake_collab.sweep.rows.RobustRow` gives a ``RobustRow``, any other
    mapping a new dict.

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
    finished = done(take_rows)
    per_take = (
        sum(float(r["cost_total"]) for r in finished) if len(finished) == len(take_rows) else nan
    )
    robust = robust_row.get("robust_cost_total")
    price = float(robust) - per_take if isinstance(robust, int | float) else nan
    distance = turn = nan
    if finished and all(is_number(robust_row.get(k)) for k in ("x_m", "y_m", "yaw_rad")):
        x, y = float(robust_row["x_m"]), float(robust_row["y_m"])
        yaw = float(robust_row["yaw_rad"])
        distance = max(math.hypot(float(r["x_m"]) - x, float(r["y_m"]) - y) for r in finished)
        turn = max(abs(math.remainder(float(r["yaw_rad"]) - yaw, math.tau)) for r in finished)
    if isinstance(robust_row, RobustRow):
        return replace(
            robust_row,
            per_take_cost_total=per_take,
            price=price,
            max_distance_m=distance,
            max_turn_rad=turn,
        )
    return {
        **robust_row,
        "per_take_cost_total": per_take,
        "price": price,
        "max_distance_m": distance,
        "max_turn_rad": turn,
    }


def best_cell_per_demo(rows: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """For each (demo, robot, role): the best cell, its cost, and the runner-up."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in done(rows):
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
    finished = done(rows)
    by_take: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in finished:
        by_take[(row["cell"], row["role"], row["demo"])].append(row)
    wins: dict[tuple[str, str, str], int] = defaultdict(int)
    for (cell, role, _), members in by_take.items():
        wins[(cell, role, min(members, key=_rank)["robot"])] += 1
    stats: dict[tuple[str, str], dict[str, dict[str, Any]]] = defaultdict(dict)
    costs: dict[tuple[str, str, str], list[float]] = defaultdict(list)
    for row in finished:
        key = (row["cell"], row["role"], row["robot"])
        costs[key].append(float(row["cost_total"]))
        entry = stats[(row["cell"], row["role"])].setdefault(
            row["robot"], {"takes": 0, "fully_reached": 0}
        )
        entry["takes"] += 1
        entry["fully_reached"] += int(all_reached(row))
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
    for row in done(rows):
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
                "takes_fully_reached": sum(int(all_reached(r)) for r in members),
                "one_layout": bool(distance.max() <= tolerance[0] and turn.max() <= tolerance[1]),
            }
        )
    return out
