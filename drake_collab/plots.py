"""Matplotlib figures of results (Agg backend where there is no display).

Every function draws on a given ``Axes`` or makes its own figure and, given
``path``, saves a PNG there. None calls ``plt.show``.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["plot_tracking_errors", "save_figure"]


def save_figure(fig, path: str | Path | None, *, dpi: int = 120) -> None:
    """Save ``fig`` as a PNG at ``path`` (folders made as needed) and close it."""
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)


def plot_tracking_errors(times, position_error, orientation_error=None, *, title="", path=None):
    """Per-frame position error [mm] and orientation error [deg] against time [s]."""
    times = np.asarray(times, dtype=float)
    has_orientation = orientation_error is not None and not np.all(np.isnan(orientation_error))
    fig, axes = plt.subplots(2 if has_orientation else 1, 1, figsize=(7, 4.5), sharex=True,
                             squeeze=False)
    ax = axes[0, 0]
    ax.plot(times, 1e3 * np.asarray(position_error), color="tab:blue")
    ax.set_ylabel("position error [mm]")
    ax.grid(alpha=0.3)
    if has_orientation:
        ax2 = axes[1, 0]
        ax2.plot(times, np.rad2deg(orientation_error), color="tab:orange")
        ax2.set_ylabel("orientation error [deg]")
        ax2.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    save_figure(fig, path)
    return fig
