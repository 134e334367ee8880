"""What one restart of the descent went through: :class:`RestartHistory`.

Kept apart from :mod:`drake_collab.results.placement_result` so that the descent needs nothing
but numpy and this record.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_collab.geometry.placement import Placement

__all__ = ["RestartHistory"]


@dataclass
class RestartHistory:
    """One restart's descent: θ and φ(θ) at every accepted iterate.

    Attributes:
        thetas: (K, 3) θ = (x [m], y [m], yaw [rad]); row 0 is the random start.
        costs: (K,) φ at those θ.
        stop_reason: why the descent stopped.
        coarse_iterates: how many of the rows come from the keyframe stage
            (their costs are the keyframe cost, scaled to all frames); the
            rows after them are the full-resolution refinement.
    """

    thetas: np.ndarray
    costs: np.ndarray
    stop_reason: str = ""
    coarse_iterates: int = 0

    @property
    def final_theta(self) -> Placement:
        return Placement.from_array(self.thetas[-1])

    @property
    def final_cost(self) -> float:
        return float(self.costs[-1])
