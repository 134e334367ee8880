"""Every requirement measured from a path's numbers: :func:`measure_requirements`.

The same function measures the search's candidates (batched IK, capsule
clearances: cheap, conservative) and the answer (Drake's IK and SceneGraph:
the referee), so the two speak of the same thing in the same units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_collab.requirements.record import Requirement, Requirements

__all__ = ["Measurements", "measure_requirements", "segment_speed_ratio", "velocity_slowdown"]

# Within these of its threshold a requirement counts as met: the solvers' own
# tolerances (a clearance to 0.1 mm, a joint margin to 0.01°, 0.001 σ, 0.1 %).
TOLERANCE = {"m": 1e-4, "deg": 1e-2, "sigma": 1e-3, "x": 1e-3}


@dataclass(frozen=True)
class Measurements:
    """A path's numbers the requirements are measured on (one take).

    Attributes:
        reached: (N,) frame within the IK's tolerances.
        position_error: (N,) [m]; orientation_error: (N,) [rad] (NaN: not tracked).
        position_tolerance: [m]; orientation_tolerance: [rad].
        joint_margin: (N, n) distance [rad] of every joint to its nearer limit.
        joint_names: the n joints' names.
        required_margin: the joint margin required [rad].
        cell, self_collision, partner: (N,) smallest clearances [m] from the cell,
            between the arm's own links, from the partner; None: not measurable
            (no cell, no collision geometry, not counted).
        cell_margin, partner_margin: the clearances required [m].
        comfort: the partner's start's Mahalanobis distance [σ] (NaN: not measurable).
        comfort_limit: the largest distance allowed [σ].
        speed_ratio: (N − 1, n) |Δq_nj| / (q̇max_j Δt_n): each joint's speed between
            frames n and n + 1 at the demonstrated timing, over its limit
            (:func:`segment_speed_ratio`).
        max_slowdown: the largest slowdown allowed (≥ 1), as the retiming's: the
            duration the arm needs over the demonstrated one (:func:`velocity_slowdown`).
        times: (N,) the demonstrated frame times [s].
        has_partner: False for a robot-only tool path: the partner's requirements
            (partner clearance, human comfort) are recorded as not measured, "no partner".
        joint_step: (N − 1, n) |q_{n+1,j} − q_nj| [rad] (None: not given, nothing recorded
            beyond "not required").
        max_joint_step: the largest step allowed [rad]; None: not required.
        wrist_speed, wrist_turn: (N − 1,) how fast the demonstrated robot part (the
            tracked wrist, or the tool path as given; not a tool point offset from the
            wrist) moves [m/s] and turns [rad/s] between frames n and n + 1
            (a rigid placement changes neither; None: not given, ``wrist_turn`` None
            also for position-only data): where the arm cannot follow, the record
            says what the recording asked there.
    """

    reached: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    position_tolerance: float
    orientation_tolerance: float
    joint_margin: np.ndarray
    joint_names: tuple[str, ...]
    required_margin: float
    cell: np.ndarray | None
    self_collision: np.ndarray | None
    partner: np.ndarray | None
    cell_margin: float
    partner_margin: float
    comfort: float
    comfort_limit: float
    speed_ratio: np.ndarray
    max_slowdown: float
    times: np.ndarray
    has_partner: bool = True
    joint_step: np.ndarray | None = None
    max_joint_step: float | None = None
    wrist_speed: np.ndarray | None = None
    wrist_turn: np.ndarray | None = None


def segment_speed_ratio(
    q: np.ndarray, times: np.ndarray, velocity_limits: np.ndarray
) -> np.ndarray:
    """(N − 1, n) |q_{n+1,j} − q_nj| / (q̇max_j (t_{n+1} − t_n)): the joint speeds a path q
    (N, n) [rad] needs between its frames at ``times`` (N,) [s], over the limits [rad/s]."""
    if len(q) < 2:
        return np.zeros((0, q.shape[1]))
    return np.abs(np.diff(q, axis=0)) / (np.diff(times)[:, None] * velocity_limits)


def velocity_slowdown(ratio: np.ndarray, times: np.ndarray) -> float:
    """The retimed duration over the demonstrated one when every segment keeps its
    demonstrated duration where the arm can follow it and stretches to the fastest
    speed-limited traverse where it cannot: Σ_n Δt_n max(1, max_j ratio_nj) / Σ_n Δt_n
    (``ratio`` from :func:`segment_speed_ratio`). The search's estimate: the answer's
    record is the retiming's own slowdown (:meth:`~drake_collab.PlacementResult.retime`
    smooths the path, which lowers its peaks, and keeps the acceleration limits too,
    so it can differ either way: 1.18× against 1.38× on a 15 Hz handover)."""
    if len(ratio) == 0:
        return 1.0
    dt = np.diff(times)
    stretch = np.maximum(ratio.max(axis=1), 1.0)
    return float(np.sum(dt * stretch) / np.sum(dt))


def _worst_first(values: np.ndarray, bad: np.ndarray, *, larger_is_worse: bool) -> tuple[int, ...]:
    index = np.flatnonzero(bad)
    order = np.argsort(-values[index] if larger_is_worse else values[index], kind="stable")
    return tuple(int(i) for i in index[order])


def _reach(m: Measurements) -> Requirement:
    n = len(m.reached)
    missed = ~m.reached
    angle = np.nan_to_num(m.orientation_error, nan=0.0)
    # How far each missed frame is beyond the position tolerance [m] (with the
    # angle beyond its tolerance counted at 1 mm per degree, the IK's own ratio).
    over = np.maximum(m.position_error - m.position_tolerance, 0.0) + np.maximum(
        angle - m.orientation_tolerance, 0.0
    ) * (m.position_tolerance / m.orientation_tolerance)
    severity = np.where(missed, over + 1e-12, 0.0)
    frames = _worst_first(severity, missed, larger_is_worse=True)
    k = frames[0] if frames else int(np.argmax(m.position_error))
    worst = f"{1e3 * m.position_error[k]:.2f} mm"
    if np.any(np.isfinite(m.orientation_error)):
        worst += f", {np.rad2deg(angle[k]):.2f}°"
    worst += f" (frame {k})"
    return Requirement(
        name="reach", required=float(n), achieved=float(n - missed.sum()), unit="frames",
        met=not missed.any(), frames=frames, shortfall=float(missed.sum()),
        excess=float(np.sum(over[missed])), worst=worst,
    )  # fmt: skip


def _clearance(name: str, values: np.ndarray | None, margin: float, why: str) -> Requirement:
    if values is None or not np.any(np.isfinite(values)):
        text = why if values is None else "nothing to keep clear of"
        return Requirement(name=name, required=margin, achieved=float("inf"), unit="m",
                           met=True, measured=values is not None, worst=text)  # fmt: skip
    k = int(np.nanargmin(values))
    short = margin - values
    bad = short > TOLERANCE["m"]
    return Requirement(
        name=name, required=margin, achieved=float(values[k]), unit="m", met=not bad.any(),
        frames=_worst_first(short, bad, larger_is_worse=True),
        shortfall=float(max(short[k], 0.0)) if bad.any() else 0.0,
        excess=float(np.sum(short[bad])), worst=f"at frame {k}",
    )  # fmt: skip


def _joints(m: Measurements) -> Requirement:
    per_frame = m.joint_margin.min(axis=1)
    frame, joint = np.unravel_index(int(np.argmin(m.joint_margin)), m.joint_margin.shape)
    short = np.rad2deg(m.required_margin - per_frame)
    bad = short > TOLERANCE["deg"]
    return Requirement(
        name="joint margin", required=float(np.rad2deg(m.required_margin)),
        achieved=float(np.rad2deg(m.joint_margin[frame, joint])), unit="deg", met=not bad.any(),
        frames=_worst_first(short, bad, larger_is_worse=True),
        shortfall=float(max(short.max(), 0.0)) if bad.any() else 0.0,
        excess=float(np.sum(short[bad])), worst=f"{m.joint_names[joint]} (frame {frame})",
    )  # fmt: skip


def _joint_step(m: Measurements) -> Requirement:
    steps = m.joint_step
    bound = m.max_joint_step
    required = float("inf") if bound is None else float(np.rad2deg(bound))
    if steps is None or len(steps) == 0:
        return Requirement(name="joint step", required=required, achieved=0.0, unit="deg",
                           met=True, measured=bound is not None,
                           worst="not required" if bound is None else "one frame")  # fmt: skip
    segment, joint = np.unravel_index(int(np.argmax(steps)), steps.shape)
    largest = float(np.rad2deg(steps[segment, joint]))
    where = f"{m.joint_names[joint]} (frames {segment}–{segment + 1})"
    if bound is None:
        return Requirement(name="joint step", required=required, achieved=largest, unit="deg",
                           met=True, measured=False,
                           worst=f"not required (largest {largest:.1f}°, {where})")  # fmt: skip
    # Per segment (frames n–n + 1, listed by n), how far its largest step is beyond the bound.
    over = np.rad2deg(steps.max(axis=1)) - required
    bad = over > TOLERANCE["deg"]
    return Requirement(
        name="joint step", required=required, achieved=largest, unit="deg", met=not bad.any(),
        frames=_worst_first(over, bad, larger_is_worse=True),
        shortfall=float(max(over.max(), 0.0)) if bad.any() else 0.0,
        excess=float(np.sum(over[bad])), worst=where,
    )  # fmt: skip


def _comfort(m: Measurements) -> Requirement:
    if not m.has_partner or not np.isfinite(m.comfort):
        why = "no partner" if not m.has_partner else "the workspace model has no components"
        return Requirement(name="human comfort", required=m.comfort_limit,
                           achieved=float("nan"), unit="sigma", met=True, measured=False,
                           worst=why)  # fmt: skip
    short = m.comfort - m.comfort_limit
    bad = short > TOLERANCE["sigma"]
    return Requirement(
        name="human comfort", required=m.comfort_limit, achieved=m.comfort, unit="sigma",
        met=not bad, frames=(0,) if bad else (), shortfall=max(short, 0.0) if bad else 0.0,
        excess=max(short, 0.0) if bad else 0.0, worst="at the partner's start (frame 0)",
    )  # fmt: skip


def _timing(m: Measurements, times: np.ndarray) -> Requirement:
    ratio = m.speed_ratio
    needed = velocity_slowdown(ratio, times)
    if len(ratio) == 0:
        return Requirement(name="timing", required=m.max_slowdown, achieved=1.0, unit="x",
                           met=True)  # fmt: skip
    per_segment = ratio.max(axis=1)
    segment, joint = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    met = needed <= m.max_slowdown * (1 + TOLERANCE["x"])
    # Where it is not met: the segments the arm cannot follow at the recorded speed.
    frames = () if met else _worst_first(per_segment, per_segment > 1.0, larger_is_worse=True)
    where = f"frames {segment}–{segment + 1}"
    if not met:
        where += _demonstrated(m, int(segment))
    return Requirement(
        name="timing", required=m.max_slowdown, achieved=needed, unit="x", met=met,
        frames=frames, shortfall=0.0 if met else needed - m.max_slowdown,
        excess=0.0 if met else needed - m.max_slowdown,
        worst=f"{m.joint_names[joint]} at {100 * ratio[segment, joint]:.0f} % of its speed "
        f"limit ({where})",
    )  # fmt: skip


def _demonstrated(m: Measurements, segment: int) -> str:
    """What the demonstration asked over one segment (", where the demonstration moves
    at … m/s and turns at …°/s"), and the recording's fastest turn when that is
    elsewhere (a tracking glitch, a dropped frame held: what no placement can make
    slower; smoothing the take can)."""
    parts = []
    if m.wrist_speed is not None and len(m.wrist_speed) > segment:
        parts.append(f"moves at {m.wrist_speed[segment]:.2g} m/s")
    if m.wrist_turn is not None and len(m.wrist_turn) > segment:
        parts.append(f"turns at {np.rad2deg(m.wrist_turn[segment]):.0f}°/s")
    if not parts:
        return ""
    text = ", where the demonstration " + " and ".join(parts)
    if m.wrist_turn is not None and len(m.wrist_turn):
        fastest = int(np.argmax(m.wrist_turn))
        if fastest != segment:
            text += (
                f"; its fastest turn is {np.rad2deg(m.wrist_turn[fastest]):.0f}°/s "
                f"(frames {fastest}–{fastest + 1})"
            )
    return text


def measure_requirements(m: Measurements) -> Requirements:
    """Every requirement of :data:`~drake_collab.requirements.REQUIREMENTS` measured on ``m``."""
    return Requirements(
        [
            _reach(m),
            _clearance("cell clearance", m.cell, m.cell_margin, "no cell"),
            _clearance("self-collision", m.self_collision, 0.0, "no collision geometry"),
            _clearance(
                "partner clearance",
                m.partner if m.has_partner else None,
                m.partner_margin,
                "partner not counted" if m.has_partner else "no partner",
            ),
            _joints(m),
            _joint_step(m),
            _comfort(m),
            _timing(m, m.times),
        ]
    )
