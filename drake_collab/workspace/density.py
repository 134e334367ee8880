"""What the placement cost needs of a workspace model."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class WorkspaceDensity(Protocol):
    """A density of where humans work, over positions p_W [m] (rows of (M, 3))."""

    def density(self, points: np.ndarray) -> np.ndarray:
        """(M,) density [1/m³] at ``points`` (M, 3) [m]."""
        ...

    def log_density(self, points: np.ndarray) -> np.ndarray:
        """(M,) log density at ``points`` (M, 3) [m]; finite everywhere."""
        ...

    def log_density_gradient(self, points: np.ndarray) -> np.ndarray:
        """(M, 3) gradient [1/m] of the log density at ``points`` (M, 3) [m]."""
        ...
