"""What the search calls after every accepted step."""

from __future__ import annotations

from typing import Protocol

from drake_collab.geometry.placement import Placement


class PlacementCallback(Protocol):
    """Called after every accepted descent step; returning False stops the whole run."""

    def __call__(
        self, restart: int, iteration: int, theta: Placement, cost: float
    ) -> bool | None: ...
