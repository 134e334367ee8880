"""A collaborative demonstration: two people's wrist trajectories on one time base.

``robot`` is the part of the person the robot arm will replace, ``human`` the part
of the person who stays. Both are expressed in the demonstration frame D.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from drake_collab.exceptions import InvalidInputError
from drake_collab.placement import Placement
from drake_collab.trajectory import TIME_TOL, Trajectory

__all__ = ["CollaborativeDemo"]


@dataclass(frozen=True, eq=False)
class CollaborativeDemo:
    """The human part and the robot part of one demonstration, sampled at the same times.

    Args:
        human: the partner who stays human (times [s], positions [m], quaternions).
        robot: the partner the robot replaces; identical times to 1e-9 s.
        name: a label, e.g. the take name.
        metadata: free-form JSON-friendly information; stored as a read-only copy.
    """

    human: Trajectory
    robot: Trajectory
    name: str = ""
    metadata: Mapping | None = field(default=None)

    def __post_init__(self):
        for part in ("human", "robot"):
            if not isinstance(getattr(self, part), Trajectory):
                raise InvalidInputError(
                    f"CollaborativeDemo.{part} must be a Trajectory, "
                    f"got {type(getattr(self, part)).__name__}"
                )
        th, tr = self.human.times, self.robot.times
        if len(th) != len(tr) or np.max(np.abs(th - tr)) > TIME_TOL:
            raise InvalidInputError(
                f"human ({len(th)} samples, [{th[0]:.6g}, {th[-1]:.6g}] s) and robot "
                f"({len(tr)} samples, [{tr[0]:.6g}, {tr[-1]:.6g}] s) parts are not on one "
                "time base; build the demo with CollaborativeDemo.aligned(human, robot) "
                "or resample both parts at the same times"
            )
        if not isinstance(self.name, str):
            raise InvalidInputError(f"name must be a str, got {type(self.name).__name__}")
        if self.metadata is not None and not isinstance(self.metadata, Mapping):
            raise InvalidInputError(
                f"metadata must be a mapping or None, got {type(self.metadata).__name__}"
            )
        # A deep copy so later edits to the caller's dict cannot change this demo.
        meta = MappingProxyType(copy.deepcopy(dict(self.metadata or {})))
        object.__setattr__(self, "metadata", meta)

    @classmethod
    def aligned(
        cls,
        human: Trajectory,
        robot: Trajectory,
        *,
        rate_hz: float | None = None,
        name: str = "",
        metadata: Mapping | None = None,
    ) -> CollaborativeDemo:
        """Resample two parts with different time bases onto a grid over their overlap.

        Args:
            human, robot: the two parts, each with its own times [s].
            rate_hz: grid rate [Hz]; by default the higher nominal rate of the two parts.
            name, metadata: as in the constructor.
        """
        t0 = max(human.times[0], robot.times[0])
        t1 = min(human.times[-1], robot.times[-1])
        if t1 < t0 - TIME_TOL:
            raise InvalidInputError(
                f"human [{human.times[0]:.6g}, {human.times[-1]:.6g}] s and robot "
                f"[{robot.times[0]:.6g}, {robot.times[-1]:.6g}] s do not overlap in time"
            )
        if rate_hz is None:
            periods = [tr.nominal_period for tr in (human, robot) if tr.num_frames > 1]
            if not periods:
                raise InvalidInputError("pass rate_hz: single-sample parts have no sample rate")
            rate_hz = 1.0 / min(periods)
        rate = float(rate_hz)
        if not (np.isfinite(rate) and rate > 0.0):
            raise InvalidInputError(f"rate_hz must be positive and finite, got {rate_hz!r}")
        n = int(np.floor(max(t1 - t0, 0.0) * rate + 1e-6)) + 1
        times = t0 + np.arange(n) / rate
        return cls(
            human.resample_at(times), robot.resample_at(times), name=name, metadata=metadata
        )

    # -- properties ---------------------------------------------------------------------------

    @property
    def times(self) -> np.ndarray:
        """The shared sample times (N,) [s] (read-only)."""
        return self.human.times

    @property
    def num_frames(self) -> int:
        """Number of samples N of each part."""
        return self.human.num_frames

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return self.human.duration

    def __reduce__(self):
        # A mappingproxy cannot be pickled; rebuild from a plain dict instead.
        return (CollaborativeDemo, (self.human, self.robot, self.name, dict(self.metadata)))

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return (
            f"CollaborativeDemo{label}({self.num_frames} frames, "
            f"t=[{self.times[0]:.6g}, {self.times[-1]:.6g}] s)"
        )

    # -- operations ---------------------------------------------------------------------------

    def _with_parts(self, human: Trajectory, robot: Trajectory) -> CollaborativeDemo:
        return CollaborativeDemo(human, robot, name=self.name, metadata=self.metadata)

    def resample(self, rate_hz: float) -> CollaborativeDemo:
        """Resample both parts on the grid t0 + k / rate_hz [Hz]."""
        return self._with_parts(self.human.resample(rate_hz), self.robot.resample(rate_hz))

    def resample_at(self, times) -> CollaborativeDemo:
        """Interpolate both parts at ``times`` (M,) [s] inside the recorded span."""
        return self._with_parts(self.human.resample_at(times), self.robot.resample_at(times))

    def trim(self, t0: float, t1: float) -> CollaborativeDemo:
        """Keep the samples with t0 <= t <= t1 [s]."""
        return self._with_parts(self.human.trim(t0, t1), self.robot.trim(t0, t1))

    def smoothed(self, window_s: float) -> CollaborativeDemo:
        """Both parts Savitzky–Golay smoothed over ``window_s`` [s] (see Trajectory.smoothed)."""
        return self._with_parts(self.human.smoothed(window_s), self.robot.smoothed(window_s))

    def swapped(self) -> CollaborativeDemo:
        """Exchange the roles: the robot replaces the other person."""
        return self._with_parts(self.robot, self.human)

    def transformed(self, theta, *, z_offset: float = 0.0) -> CollaborativeDemo:
        """Place the demonstration in the cell: p' = Rz(yaw)·p + (x, y, 0), R' = Rz(yaw)·R.

        Args:
            theta: a Placement or an array (x [m], y [m], yaw [rad]); the rotation is
                about the demonstration frame's origin and z axis.
            z_offset: added to every height [m] (e.g. a different table height).
        """
        theta = Placement.coerce(theta)
        return self._with_parts(
            self.human.transformed(theta, z_offset=z_offset),
            self.robot.transformed(theta, z_offset=z_offset),
        )
