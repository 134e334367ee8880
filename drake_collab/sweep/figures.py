"""The report's figures: θ* of the takes, costs by cell and robot, each robust group (PNGs)."""

from __future__ import annotations

import io
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from drake_collab._files import atomic_write
from drake_collab.sweep.analysis import RobustGroup, all_reached, done, format_value, members_of

__all__ = ["plot_costs", "plot_robust_group", "plot_theta_spread"]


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


def plot_theta_spread(
    rows: Sequence[Mapping[str, Any]], path: Path, limit: int = 12
) -> Path | None:
    from matplotlib.figure import Figure

    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = defaultdict(list)
    for row in done(rows):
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
        reached = np.array([all_reached(r) for r in members])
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


def plot_costs(rows: Sequence[Mapping[str, Any]], path: Path) -> Path | None:
    from matplotlib.figure import Figure

    finished = done(rows)
    if not finished:
        return None
    cells = sorted({r["cell"] for r in finished})
    series = sorted({(r["robot"], r["role"]) for r in finished})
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
                for r in finished
                if r["cell"] == cell and r["robot"] == robot and r["role"] == role
            ]
            offset = -0.4 + width * (j + 0.5)
            xs.extend(i + offset + rng.uniform(-0.3, 0.3, len(values)) * width)
            ys.extend(values)
        ax.scatter(xs, ys, s=14, label=f"{robot} ({role})")
    ax.set_xticks(range(len(cells)), [c or "(scenario's)" for c in cells])
    ax.set_yscale("symlog")
    # symlog does not pad by itself: a factor 2 beyond the extreme costs (in log terms).
    totals = [float(r["cost_total"]) for r in finished]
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


def plot_robust_group(group: RobustGroup, members: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Bars: each take's φ at the robust θ and its own φ*; the plane: θ*s around the robust θ."""
    from matplotlib.figure import Figure

    assert group.result is not None
    result = group.result
    jobs = members_of(group.row)
    robust_costs = np.array([float(t.cost.total) for t in result.takes])
    own = [m if done([m]) else None for m in members]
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
        + f": one θ for {len(jobs)} takes (price {format_value(group.row.get('price'))})"
    )
    return _save_figure(fig, path)
