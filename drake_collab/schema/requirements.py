"""What makes an answer usable, and how the search treats it (loadable from YAML).

The requirements, in the order the search meets them (a lower one never buys
off a higher one; :mod:`drake_collab.requirements` holds the order and the records):

1. reach: every frame within ``ik.position_tolerance`` per axis and
   ``ik.orientation_tolerance`` (1 mm, 1°);
2. safety: the arm ≥ ``clearance.cell_margin`` (5 cm) from the cell, free of
   self-collision, ≥ ``clearance.human_margin`` (10 cm) from the partner outside
   the handover zone;
3. joints: every joint ≥ ``joint_margin`` (10°) inside its limits, and, where
   ``max_joint_step`` is set, no joint steps further between consecutive frames;
4. human: the partner's start within ``comfort_limit`` (2 σ) of where humans work;
5. timing: the retimed motion takes at most ``max_slowdown`` (1.5×) the
   demonstrated duration.

The thresholds of 1–2 live with the settings they belong to (the IK's
tolerances, the clearance margins); this section holds the others.
"""

import math
import numbers
from dataclasses import dataclass

from drake_collab.exceptions import ConfigError, shown

__all__ = ["RequirementsConfig"]


@dataclass
class RequirementsConfig:
    """How the search treats the requirements.

    Args:
        constrained: meet the requirements in their order, then let the weighted
            terms (the preferences) choose among the placements that meet them
            (False: the weighted cost alone; every requirement is still reported).
        joint_margin: the smallest distance [rad] of every joint to its nearer
            limit (10°; the IK's own ``ik.joint_margin`` is how the search keeps it).
        comfort_limit: the largest Mahalanobis distance [σ] of the partner's start
            to the nearest component of the workspace model (2: inside the 2σ
            ellipse, where humans work).
        max_slowdown: the largest slowdown (≥ 1) of the demonstrated timing the
            arm may need: the retimed duration over the demonstrated one (the
            answer's retiming referees it; the search estimates it from the
            frames' joint speeds against the velocity limits).
        phase_starts: placements each repair phase starts from (the best so far
            by the requirements, ≥ 1).
        max_joint_step: the largest change [rad] of any joint between consecutive
            frames (e.g. B*'s 0.2 rad between the waypoints of a tool path); None:
            not required (the largest step is still reported). Where set and
            ``batch.step_bound`` is null, the path IK aims at 0.95 of it.
        path_starts: where a tool path's answer misses reach, safety or the joints,
            the starts of the program that solves θ and every frame's posture
            together with those requirements as constraints
            (:mod:`drake_collab.search.path_program`: the search's answer, each
            restart's end, then seeded random placements and random first postures
            at the unsolved answer nearest to meeting them), the
            first that meets more of them winning; 0: no such repair. That many for
            a path of 64 frames or more; a shorter path of N frames gets
            ``path_starts · min(8, ⌊64 / N⌋)`` (as many frames solved, each start
            cheaper) where the search's answer reaches every frame.
            A demonstration (with its partner) is never repaired so.
    """

    constrained: bool = True
    joint_margin: float = math.radians(10.0)
    comfort_limit: float = 2.0
    max_slowdown: float = 1.5
    phase_starts: int = 2
    max_joint_step: float | None = None
    path_starts: int = 16

    def validate(self) -> "RequirementsConfig":
        """Check the fields; return self."""
        if not isinstance(self.constrained, bool):
            raise ConfigError(
                f"requirements.constrained must be true or false, got {shown(self.constrained)}"
            )
        for name, least, strict, unit in (
            ("joint_margin", 0.0, False, " [rad]"),
            ("comfort_limit", 0.0, True, " [σ]"),
            ("max_slowdown", 1.0, False, ""),
        ):
            value = getattr(self, name)
            ok = (
                isinstance(value, numbers.Real)
                and not isinstance(value, bool)
                and math.isfinite(value)
                and (float(value) > least if strict else float(value) >= least)
            )
            if not ok:
                rule = f"{'>' if strict else '>='} {least:g}{unit}"
                raise ConfigError(
                    f"requirements.{name} must be a finite number {rule}, got {shown(value)}"
                )
            setattr(self, name, float(value))
        step = self.max_joint_step
        if step is not None:
            if (
                isinstance(step, bool)
                or not isinstance(step, numbers.Real)
                or not (math.isfinite(step) and step > 0)
            ):
                raise ConfigError(
                    "requirements.max_joint_step must be null or a finite number > 0 [rad], "
                    f"got {shown(step)}"
                )
            self.max_joint_step = float(step)
        for name, least in (("phase_starts", 1), ("path_starts", 0)):
            starts = getattr(self, name)
            if (
                not isinstance(starts, numbers.Integral)
                or isinstance(starts, bool)
                or starts < least
            ):
                raise ConfigError(
                    f"requirements.{name} must be an integer >= {least}, got {shown(starts)}"
                )
        return self
