"""Settings of the batched solver: :class:`BatchIkConfig` (loadable with ``yaml_load_typed``).

No ``from __future__ import annotations`` here: Drake's YAML reader needs the
fields' real types.
"""

import math
import numbers
from dataclasses import dataclass
from typing import Any

from drake_collab.exceptions import ConfigError, shown

__all__ = ["HESSIANS", "BatchIkConfig"]

HESSIANS = ("hybrid", "exact", "gauss-newton")


@dataclass
class BatchIkConfig:
    """Settings of the batched soft-IK solver as the placement cost uses it.

    The *objective* (weights, success tolerances, ``position_only``, ``seed``)
    comes from :class:`~drake_collab.IkConfig`; these are the solver's own
    settings, which Drake's ``IkConfig.max_iterations`` and
    ``IkConfig.solver_tolerance`` do not affect. The defaults are the ones the
    placement cost has always used, so results do not change.

    Attributes:
        max_iterations: Levenberg–Marquardt iterations per frame and start.
        tolerance: step tolerance [rad or m]: a frame stops when a nearly
            undamped step moves no joint more than this. 1e-6 inside the
            placement cost (measured on the 200-frame handover: φ changes by
            2e-7 of 36 and its gradient by 1e-5 relative against 1e-9, and a
            third of the iterations are saved); the bare solver functions
            default to 1e-9.
        damping: initial Levenberg damping λ [objective / rad²].
        max_step: largest change of any joint in one step [rad or m], a box
            trust region that keeps each frame in its seed's basin; ``inf``
            for none.
        restarts: random restarts per frame that misses its target (seeds
            uniform in the limits, from ``IkConfig.seed``); 0 in the cost.
        hessian: ``"hybrid"`` (Gauss–Newton while it makes fast progress,
            exact Newton once it does not), ``"exact"`` or ``"gauss-newton"``.
        max_jump: largest joint change between consecutive frames [rad or m]
            the path solve leaves alone (:func:`~drake_collab.batch.solve_path_batch`).
        max_sweeps: re-solves at most of the path solve's branch repair.
        smoothness: w_s [objective / rad²]: > 0 solves the path's frames together,
            with w_s Σ‖q_{n+1} − q_n‖² added to their soft-IK objectives
            (:func:`~drake_collab.batch.solve_smooth_path`, from the path solve's
            answers): the redundant arm's self-motion then follows the path
            instead of each frame's rest posture (0.1: 0.04 mm, 0.1° of accuracy
            for half the joint motion on random tool paths). 0: frames on their own.
        step_bound: s [rad or m]: with it, the frames are solved together (as with
            ``smoothness``) and w_h Σ max(0, |q_{n+1,j} − q_nj| − s)² is added: a
            bound on every joint's step between frames that gives way to the
            targets only as far as ``step_weight`` against the IK's weights lets it;
            the path solve's branch repair then also undoes jumps beyond it
            (``max_jump`` at most s). None: no bound.
        step_weight: w_h [objective / rad²] of that hinge.
    """

    max_iterations: int = 100
    tolerance: float = 1e-6
    damping: float = 1e-6
    max_step: float = 0.3
    restarts: int = 0
    hessian: str = "hybrid"
    max_jump: float = 0.5
    max_sweeps: int = 8
    smoothness: float = 0.0
    step_bound: float | None = None
    step_weight: float = 1.0e3

    def validate(self) -> "BatchIkConfig":
        """Raise ``ConfigError`` on an invalid setting; return self."""
        for name, least in (("max_iterations", 1), ("restarts", 0), ("max_sweeps", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                raise ConfigError(f"BatchIkConfig.{name} must be an integer, got {shown(value)}")
            if value < least:
                raise ConfigError(f"BatchIkConfig.{name} must be >= {least}, got {shown(value)}")
        for name in ("tolerance", "damping", "max_jump"):
            value = getattr(self, name)
            if not _positive(value, allow_inf=False):
                raise ConfigError(
                    f"BatchIkConfig.{name} must be a finite number > 0, got {shown(value)}"
                )
        smooth = self.smoothness
        if (
            isinstance(smooth, bool)
            or not isinstance(smooth, numbers.Real)
            or not (math.isfinite(smooth) and smooth >= 0)
        ):
            raise ConfigError(
                f"BatchIkConfig.smoothness must be a finite number >= 0 [1/rad²], "
                f"got {shown(smooth)}"
            )
        if self.step_bound is not None and not _positive(self.step_bound, allow_inf=False):
            raise ConfigError(
                f"BatchIkConfig.step_bound must be null or a finite number > 0 [rad], "
                f"got {shown(self.step_bound)}"
            )
        if not _positive(self.step_weight, allow_inf=False):
            raise ConfigError(
                f"BatchIkConfig.step_weight must be a finite number > 0, "
                f"got {shown(self.step_weight)}"
            )
        if not _positive(self.max_step, allow_inf=True):
            raise ConfigError(
                f"BatchIkConfig.max_step must be > 0 (inf for no limit) [rad or m], "
                f"got {shown(self.max_step)}"
            )
        if self.hessian not in HESSIANS:
            raise ConfigError(
                f"BatchIkConfig.hessian must be one of {', '.join(HESSIANS)}, got {self.hessian!r}"
            )
        return self

    @property
    def smooth(self) -> bool:
        """Whether the path's frames are solved together (``smoothness`` or ``step_bound``)."""
        return self.smoothness > 0 or self.step_bound is not None

    def solver_options(self) -> dict[str, Any]:
        """The keyword arguments of :func:`~drake_collab.batch.solve_batch` these settings fix.

        ``max_step = inf`` becomes ``None`` (no trust region).
        """
        return {
            "max_iterations": int(self.max_iterations),
            "tolerance": float(self.tolerance),
            "damping": float(self.damping),
            "max_step": None if math.isinf(self.max_step) else float(self.max_step),
            "restarts": int(self.restarts),
            "hessian": self.hessian,
        }

    def path_options(self) -> dict[str, Any]:
        """:meth:`solver_options` plus ``max_jump`` and ``max_sweeps``, for
        :func:`~drake_collab.batch.solve_path_batch`."""
        return {
            **self.solver_options(),
            "max_jump": float(self.max_jump),
            "max_sweeps": int(self.max_sweeps),
        }


def _positive(value: object, *, allow_inf: bool) -> bool:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return False
    number = float(value)
    return number > 0 and (allow_inf or math.isfinite(number))
