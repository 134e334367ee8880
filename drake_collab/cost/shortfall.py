"""Terms that measure how far a placement misses a requirement, in the requirement's units.

The constrained search (:mod:`drake_collab.search.lexicographic`) descends one of
these at a time, with the higher requirements held; each is a hinge squared,
zero where the requirement is met, so its gradient vanishes there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_collab.cost.terms import CostContext
from drake_collab.drake.robot import Robot
from drake_collab.requirements import segment_speed_ratio, velocity_slowdown

__all__ = ["JointMarginShortfall", "JointStepShortfall", "TimingShortfall"]

_ZERO3 = np.zeros(3)


@dataclass
class JointMarginShortfall:
    """weight · Σ_n Σ_j max(0, margin − Δ_nj)² [rad²], Δ_nj: joint j to its nearer limit."""

    robot: Robot
    margin: float
    weight: float = 1.0
    name: str = "joint_margin_shortfall"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        q = context.q
        lo, hi = self.robot.lower_limits, self.robot.upper_limits
        finite = np.isfinite(lo) & np.isfinite(hi)
        to_lower, to_upper = q - lo, hi - q
        delta = np.where(finite, np.minimum(to_lower, to_upper), np.inf)
        short = np.maximum(self.margin - delta, 0.0)
        value = self.weight * float(np.sum(short**2))
        if not context.with_gradient:
            return value, _ZERO3
        # dΔ/dq = +1 nearer the lower limit, −1 nearer the upper one.
        d_delta = np.where(to_lower <= to_upper, 1.0, -1.0)
        d_q = -2.0 * self.weight * short * d_delta
        return value, np.einsum("ni,nij->j", d_q, context.dq)


@dataclass
class JointStepShortfall:
    """weight · Σ_n Σ_j max(0, |q_{n+1,j} − q_nj| − s)² [rad²]: every joint's step between
    consecutive frames beyond ``bound`` s [rad]."""

    bound: float
    weight: float = 1.0
    name: str = "joint_step_shortfall"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        q = context.q
        if len(q) < 2:
            return 0.0, _ZERO3
        step = np.diff(q, axis=0)
        over = np.maximum(np.abs(step) - self.bound, 0.0)
        value = self.weight * float(np.sum(over**2))
        if not context.with_gradient or value == 0.0:
            return value, _ZERO3
        pull = 2.0 * self.weight * over * np.sign(step)  # d/dq_{n+1}; minus that for q_n
        d_q = np.zeros_like(q)
        d_q[1:] += pull
        d_q[:-1] -= pull
        return value, np.einsum("ni,nij->j", d_q, context.dq)


@dataclass
class TimingShortfall:
    """weight · max(0, S − s)², S the velocity-limited slowdown of the joint path at the
    demonstrated timing (:func:`~drake_collab.requirements.velocity_slowdown`), s
    ``max_slowdown``: a segment the arm can follow keeps its duration, one it cannot is
    stretched to its fastest speed-limited traverse."""

    robot: Robot
    max_slowdown: float
    weight: float = 1.0
    name: str = "timing_shortfall"

    def evaluate(self, context: CostContext) -> tuple[float, np.ndarray]:
        q, times = context.q, context.times
        if len(q) < 2:
            return 0.0, _ZERO3
        limits = self.robot.velocity_limits
        ratio = segment_speed_ratio(q, times, limits)
        excess = velocity_slowdown(ratio, times) - self.max_slowdown
        if excess <= 0:
            return 0.0, _ZERO3
        value = self.weight * excess**2
        if not context.with_gradient:
            return value, _ZERO3
        # dS/dq: a stretched segment's duration is |Δq_j*| / q̇max_j* (j* its fastest joint).
        n = np.arange(len(ratio))
        joint = np.argmax(ratio, axis=1)
        stretched = ratio[n, joint] > 1.0
        step = np.diff(q, axis=0)[n, joint]
        d_duration = np.where(stretched, np.sign(step) / limits[joint], 0.0)
        d_q = np.zeros_like(q)
        total = times[-1] - times[0]
        np.add.at(d_q, (n + 1, joint), d_duration / total)
        np.add.at(d_q, (n, joint), -d_duration / total)
        d_q *= 2.0 * self.weight * excess
        return value, np.einsum("ni,nij->j", d_q, context.dq)
