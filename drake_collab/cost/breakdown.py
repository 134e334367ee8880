"""φ(θ) term by term: :class:`CostBreakdown`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from drake_collab.drake.ik import TrajectoryIkResult
from drake_collab.exceptions import NonFiniteCostError


@dataclass
class CostBreakdown:
    """φ(θ) and its terms, with the IK answer it was computed from."""

    total: float
    accuracy: float
    orientation: float
    human: float
    joints: float
    workspace: float
    ik: TrajectoryIkResult | None = None
    comfort: float = 0.0
    tempo: float = 0.0
    clearance: float = 0.0

    def as_dict(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in COST_TERMS}


# The terms of φ, in the order summaries print them.
COST_TERMS = (
    "total", "accuracy", "orientation", "human", "joints", "workspace", "comfort", "tempo",
    "clearance",
)  # fmt: skip


def check_finite(breakdown: CostBreakdown, theta: np.ndarray, *, take: str | None = None) -> None:
    """A non-finite φ is an error naming the term (and the take), never a result."""
    if np.isfinite(breakdown.total):
        return
    bad = [name for name in COST_TERMS[1:] if not np.isfinite(getattr(breakdown, name))]
    where = (
        f"θ = ({theta[0]:.4g} m, {theta[1]:.4g} m, {theta[2]:.4g} rad)"
        if np.all(np.isfinite(theta))
        else f"θ = {theta.tolist()}"
    )
    raise NonFiniteCostError(
        ("" if take is None else f"take {take!r}: ")
        + f"the placement cost is not finite at {where}: term(s) {', '.join(bad) or 'total'} "
        f"= {[getattr(breakdown, name) for name in bad]}"
        + (" (the workspace model's log density is not finite there)" if "human" in bad else "")
    )


def sum_breakdowns(parts: list[CostBreakdown]) -> CostBreakdown:
    """The terms of φ summed over takes (no IK answer: each take has its own)."""
    terms: dict[str, Any] = {
        name: float(sum(getattr(p, name) for p in parts)) for name in COST_TERMS
    }
    return CostBreakdown(**terms)
