"""The one stated order of the requirements (README, "What makes an answer usable").

1. reach: every frame within the IK's tolerances (1 mm per axis, 1°);
2. safety: the arm ≥ 5 cm from the cell, free of self-collision, ≥ 10 cm from the
   partner outside the handover zone;
3. joints: every joint ≥ 10° inside its limits (and, where asked, no joint
   steps more than ``max_joint_step`` between consecutive frames);
4. human: the partner's start within 2 σ of where humans work;
5. timing: the retimed motion takes at most ``max_slowdown`` (1.5×) the
   demonstrated duration.

The search meets the longest prefix of this order that any placement it finds
meets, and among those placements minimises the preferences (the paper's
weighted terms). A lower level never buys off a higher one.
"""

from __future__ import annotations

__all__ = ["LEVELS", "REQUIREMENTS", "level_of"]

LEVELS: tuple[str, ...] = ("reach", "safety", "joints", "human", "timing")
"""The levels, highest first."""

REQUIREMENTS: tuple[tuple[str, str], ...] = (
    ("reach", "reach"),
    ("cell clearance", "safety"),
    ("self-collision", "safety"),
    ("partner clearance", "safety"),
    ("joint margin", "joints"),
    ("joint step", "joints"),
    ("human comfort", "human"),
    ("timing", "timing"),
)
"""Every requirement by name with its level, in the order they are reported."""

_LEVEL = {name: LEVELS.index(level) + 1 for name, level in REQUIREMENTS}


def level_of(name: str) -> int:
    """The level (1 = reach … 5 = timing) of the requirement ``name``."""
    try:
        return _LEVEL[name]
    except KeyError:
        raise KeyError(
            f"no requirement {name!r} (known: {', '.join(n for n, _ in REQUIREMENTS)})"
        ) from None
