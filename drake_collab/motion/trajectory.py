"""A sampled pose (or position-only) trajectory of one tracked body, e.g. a wrist.

Times are in seconds, positions in metres, orientations as unit quaternions
(w, x, y, z) as in Drake. Every operation returns a new, read-only Trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation, Slerp

from drake_collab.exceptions import GapTooLongError, InvalidInputError, shown
from drake_collab.geometry.placement import Placement
from drake_collab.geometry.rotations import hamilton_product, rz

__all__ = ["Trajectory"]

# Two times closer than this are "the same instant" (well below any mocap period).
TIME_TOL = 1e-9
# A step longer than this many nominal periods is a gap (occlusion), not jitter.
GAP_FACTOR = 1.5


def _first_bad_row(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


def _as_float(name: str, value: npt.ArrayLike, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)  # np.array copies: the caller keeps its array
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be numeric") from None
    if arr.ndim != ndim:
        raise InvalidInputError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    return arr


def _continuous_signs(q: np.ndarray) -> np.ndarray:
    """Flip quaternions so consecutive dot products are >= 0 (q and -q are the same rotation)."""
    if len(q) < 2:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.where(dots < 0.0, -1.0, 1.0)])
    return q * np.cumprod(flips)[:, None]


def _unit_continuous(q: np.ndarray, norms: np.ndarray) -> np.ndarray:
    """Quaternions q (N, 4) of row norms ``norms`` made unit and sign-continuous."""
    # Leave already-unit rows alone so that rebuilding a Trajectory is bit-exact.
    norms = np.where(np.abs(norms - 1.0) <= 1e-14, 1.0, norms)
    return _continuous_signs(q / norms[:, None])


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Samples of one body's position and, optionally, orientation.

    Args:
        times: (N,) sample times [s], finite and strictly increasing.
        positions: (N, 3) positions [m].
        quaternions: (N, 4) orientations (w, x, y, z), or None for position-only data.
            Normalised on construction and made sign-continuous.

    The arrays are copied and made read-only.
    """

    times: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = _as_float("times", self.times, 1)
        p = _as_float("positions", self.positions, 2)
        n = len(t)
        if n == 0:
            raise InvalidInputError("a trajectory needs at least one sample, got 0 times")
        if p.shape != (n, 3):
            raise InvalidInputError(f"positions must have shape ({n}, 3), got {p.shape}")
        if not np.all(np.isfinite(t)):
            raise InvalidInputError(
                f"times must be finite; row {_first_bad_row(~np.isfinite(t))} is not"
            )
        bad = ~np.all(np.isfinite(p), axis=1)
        if bad.any():
            i = _first_bad_row(bad)
            raise InvalidInputError(f"positions must be finite; row {i} is {p[i].tolist()}")
        steps = np.diff(t)
        if np.any(steps <= 0.0):
            i = _first_bad_row(steps <= 0.0) + 1
            raise InvalidInputError(
                f"times must be strictly increasing; row {i} (t={shown(t[i])} s) "
                f"does not come after row {i - 1} (t={shown(t[i - 1])} s)"
            )
        q = None
        if self.quaternions is not None:
            q = _as_float("quaternions", self.quaternions, 2)
            if q.shape != (n, 4):
                raise InvalidInputError(
                    f"quaternions must have shape ({n}, 4) as (w, x, y, z), got {q.shape}"
                )
            bad = ~np.all(np.isfinite(q), axis=1)
            if bad.any():
                i = _first_bad_row(bad)
                raise InvalidInputError(f"quaternions must be finite; row {i} is {q[i].tolist()}")
            with np.errstate(over="ignore"):
                norms = np.linalg.norm(q, axis=1)
            huge = ~np.isfinite(norms)
            if huge.any():
                # Entries near the float limit overflow the norm: scale those rows first
                # (a quaternion's rotation does not depend on its length).
                q[huge] /= np.max(np.abs(q[huge]), axis=1, keepdims=True)
                norms[huge] = np.linalg.norm(q[huge], axis=1)
            bad = norms < 1e-12
            if bad.any():
                raise InvalidInputError(
                    f"quaternion in row {_first_bad_row(bad)} has zero norm; "
                    "it does not describe a rotation"
                )
            q = _unit_continuous(q, norms)
            q.setflags(write=False)
        t.setflags(write=False)
        p.setflags(write=False)
        # Frozen dataclass: the validated copies replace the caller's arrays.
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)

    # -- properties ---------------------------------------------------------------------------

    @property
    def num_frames(self) -> int:
        """Number of samples N."""
        return len(self.times)

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.times[-1] - self.times[0])

    @property
    def has_orientation(self) -> bool:
        """True when the trajectory carries quaternions."""
        return self.quaternions is not None

    @property
    def nominal_period(self) -> float:
        """Median step between samples [s]; robust to a few occlusion gaps."""
        if self.num_frames < 2:
            raise InvalidInputError("a single-sample trajectory has no sample period")
        return float(np.median(np.diff(self.times)))

    def rotations(self) -> Rotation:
        """Return the orientations as one scipy Rotation holding N rotations R_WB."""
        if self.quaternions is None:
            raise InvalidInputError("this trajectory is position-only; it has no rotations")
        return Rotation.from_quat(self.quaternions, scalar_first=True)

    def step_speeds(self) -> np.ndarray:
        """(N − 1,) the speed [m/s] of every step between consecutive samples."""
        return np.linalg.norm(np.diff(self.positions, axis=0), axis=1) / np.diff(self.times)

    def step_turn_rates(self) -> np.ndarray | None:
        """(N − 1,) the rate [rad/s] the body turns at over every step between consecutive
        samples (the angle between the two orientations over the time step); None when
        position-only."""
        if self.quaternions is None:
            return None
        if self.num_frames < 2:
            return np.zeros(0)
        rotations = self.rotations()
        return (rotations[1:] * rotations[:-1].inv()).magnitude() / np.diff(self.times)

    def __reduce__(
        self,
    ) -> tuple[type[Trajectory], tuple[np.ndarray, np.ndarray, np.ndarray | None]]:
        # Rebuild through __init__ so an unpickled copy is validated and read-only too.
        return (Trajectory, (self.times, self.positions, self.quaternions))

    def __repr__(self) -> str:
        kind = "poses" if self.has_orientation else "positions"
        return (
            f"Trajectory({self.num_frames} {kind}, t=[{self.times[0]:.6g}, {self.times[-1]:.6g}] s)"
        )

    # -- interpolation ------------------------------------------------------------------------

    def resample_at(self, times: npt.ArrayLike) -> Trajectory:
        """Interpolate at ``times`` (M,) [s] inside the recorded span.

        Positions are interpolated linearly and orientations by slerp, so both are
        exact on linear / constant-angular-velocity motion. Times outside
        [t0, t1] (beyond 1e-9 s) raise InvalidInputError: we never extrapolate.
        """
        t_new = _as_float("times", times, 1)
        if len(t_new) == 0:
            raise InvalidInputError("resample_at needs at least one time")
        if not np.all(np.isfinite(t_new)):
            raise InvalidInputError("resample_at times must be finite")
        t0, t1 = self.times[0], self.times[-1]
        outside = (t_new < t0 - TIME_TOL) | (t_new > t1 + TIME_TOL)
        if outside.any():
            i = _first_bad_row(outside)
            raise InvalidInputError(
                f"time {shown(t_new[i])} s (index {i}) lies outside the recorded span "
                f"[{shown(t0)}, {shown(t1)}] s; trajectories are not extrapolated"
            )
        t_query = np.clip(t_new, t0, t1)
        if self.num_frames == 1:
            p = np.repeat(self.positions, len(t_new), axis=0)
            q = None if self.quaternions is None else np.repeat(self.quaternions, len(t_new), 0)
            return Trajectory(t_new, p, q)
        p = np.column_stack(
            [np.interp(t_query, self.times, self.positions[:, k]) for k in range(3)]
        )
        q = None
        if self.quaternions is not None:
            q = Slerp(self.times, self.rotations())(t_query).as_quat(scalar_first=True)
        return Trajectory(t_new, p, q)

    def resample(self, rate_hz: float) -> Trajectory:
        """Resample on a uniform grid t0 + k / rate_hz [Hz] that stays inside [t0, t1]."""
        rate = float(rate_hz)
        if not (np.isfinite(rate) and rate > 0.0):
            raise InvalidInputError(f"rate_hz must be positive and finite, got {shown(rate_hz)}")
        n = int(np.floor(self.duration * rate + 1e-6)) + 1
        return self.resample_at(self.times[0] + np.arange(n) / rate)

    def fill_gaps(self, max_gap: float, *, rate_hz: float | None = None) -> Trajectory:
        """Fill occlusion gaps: steps longer than 1.5 nominal periods but at most max_gap.

        Args:
            max_gap: longest step between two valid samples that may be filled [s].
            rate_hz: nominal sample rate [Hz]; by default 1 / median step, which is
                wrong when more than half of the steps are gaps, so pass it when known.

        Filled samples are evenly spaced across the gap at (about) the nominal rate:
        linear in position, slerp in orientation. A longer step raises GapTooLongError
        naming its time span.
        """
        max_gap = float(max_gap)
        if not (np.isfinite(max_gap) and max_gap >= 0.0):
            raise InvalidInputError(
                f"max_gap must be a non-negative number [s], got {shown(max_gap)}"
            )
        if self.num_frames < 2:
            return self
        if rate_hz is None:
            period = self.nominal_period
        else:
            rate = float(rate_hz)
            if not (np.isfinite(rate) and rate > 0.0):
                raise InvalidInputError(
                    f"rate_hz must be positive and finite, got {shown(rate_hz)}"
                )
            period = 1.0 / rate
        steps = np.diff(self.times)
        gaps = np.flatnonzero(steps > GAP_FACTOR * period)
        if len(gaps) == 0:
            return self
        too_long = gaps[steps[gaps] > max_gap + TIME_TOL]
        if len(too_long):
            first = int(too_long[0])
            raise GapTooLongError(
                f"gap of {steps[first]:.6g} s from t={self.times[first]:.6g} s to "
                f"t={self.times[first + 1]:.6g} s is longer than max_gap={max_gap:.6g} s"
            )
        pieces = [self.times[: gaps[0] + 1]]
        for j, i in enumerate(gaps):
            n_steps = max(int(round(steps[i] / period)), 2)
            # Evenly spaced inside the gap: on a uniform recording this hits the missing frames.
            pieces.append(self.times[i] + steps[i] * np.arange(1, n_steps) / n_steps)
            end = gaps[j + 1] + 1 if j + 1 < len(gaps) else self.num_frames
            pieces.append(self.times[i + 1 : end])
        return self.resample_at(np.concatenate(pieces))

    # -- selection and smoothing --------------------------------------------------------------

    def trim(self, t0: float, t1: float) -> Trajectory:
        """Keep the samples with t0 <= t <= t1 [s] (no interpolation at the ends)."""
        if not (np.isfinite(t0) and np.isfinite(t1)) or t1 < t0:
            raise InvalidInputError(
                f"trim needs finite t0 <= t1 [s], got ({shown(t0)}, {shown(t1)})"
            )
        keep = (self.times >= t0 - TIME_TOL) & (self.times <= t1 + TIME_TOL)
        if not keep.any():
            raise InvalidInputError(
                f"trim({shown(t0)}, {shown(t1)}) keeps no sample of a trajectory spanning "
                f"[{shown(self.times[0])}, {shown(self.times[-1])}] s"
            )
        return self._select(keep)

    def _select(self, index: np.ndarray) -> Trajectory:
        q = None if self.quaternions is None else self.quaternions[index]
        return Trajectory(self.times[index], self.positions[index], q)

    def smoothed(self, window_s: float, *, polyorder: int = 3) -> Trajectory:
        """Savitzky–Golay smoothing over a window of ``window_s`` [s].

        Needs (nearly) uniform sampling: resample or fill gaps first. Positions are
        filtered per axis. Orientations are filtered as sign-continuous quaternion
        components and renormalised: for the small rotations within one window
        (mocap noise, a few degrees) this equals filtering on SO(3) to second order,
        and joint speeds computed from the IK of a noisy wrist otherwise exceed any
        robot's limits.
        """
        window_s = float(window_s)
        if not (np.isfinite(window_s) and window_s > 0.0):
            raise InvalidInputError(f"window_s must be positive [s], got {shown(window_s)}")
        if self.num_frames < 2:
            return self
        steps = np.diff(self.times)
        period = self.nominal_period
        if np.max(np.abs(steps - period)) > 0.01 * period:
            raise InvalidInputError(
                "smoothed() needs uniformly sampled data; call resample() or fill_gaps() first"
            )
        window = int(round(window_s / period))
        window += 1 - window % 2  # Savitzky–Golay needs an odd window
        if window <= polyorder:
            raise InvalidInputError(
                f"window_s={window_s} s is only {window} samples; it must exceed "
                f"polyorder={polyorder} samples"
            )
        if window > self.num_frames:
            raise InvalidInputError(
                f"window_s={window_s} s ({window} samples) is longer than the trajectory "
                f"({self.num_frames} samples)"
            )
        p = savgol_filter(self.positions, window, polyorder, axis=0, mode="interp")
        q = self.quaternions
        if q is not None:
            q = savgol_filter(q, window, polyorder, axis=0, mode="interp")
        return Trajectory(self.times, p, q)

    # -- rigid transforms ---------------------------------------------------------------------

    def transformed(
        self, X: RigidTransform | Placement | npt.ArrayLike, *, z_offset: float = 0.0
    ) -> Trajectory:
        """Express the trajectory in another frame: p' = R·p + t, R' = R·R_WB.

        Args:
            X: a pydrake RigidTransform, a Placement, or a placement array
                (x [m], y [m], yaw [rad]).
            z_offset: added to every height afterwards [m].
        """
        if isinstance(X, RigidTransform):
            R = np.asarray(X.rotation().matrix())
            t = np.asarray(X.translation(), dtype=float)
            q_R = np.asarray(X.rotation().ToQuaternion().wxyz(), dtype=float)
        else:
            theta = Placement.coerce(X)
            R = rz(theta.yaw)
            t = np.array([theta.x, theta.y, 0.0])
            q_R = np.array([np.cos(0.5 * theta.yaw), 0.0, 0.0, np.sin(0.5 * theta.yaw)])
        if not np.isfinite(z_offset):
            raise InvalidInputError(f"z_offset must be finite [m], got {shown(z_offset)}")
        with np.errstate(over="ignore"):  # (an overflow is refused below, by row)
            p = self.positions @ R.T + t + np.array([0.0, 0.0, float(z_offset)])
        q = None
        if self.quaternions is not None:
            q = hamilton_product(q_R, self.quaternions)
        return self._derived(p, q)

    def _derived(self, positions: np.ndarray, quaternions: np.ndarray | None) -> Trajectory:
        """A Trajectory at this one's times of samples computed from its own (a rigid
        transform of them): the constructor's checks hold by construction, so only
        finiteness (an overflow) is checked, and failing it, the constructor says where.
        (Measured: the checks were a third of a 200-frame transform's time.)"""
        finite = np.isfinite(positions).all() and (
            quaternions is None or bool(np.isfinite(quaternions).all())
        )
        if not finite:
            return Trajectory(self.times, positions, quaternions)
        out = object.__new__(Trajectory)
        p = np.array(positions, dtype=float)
        p.setflags(write=False)
        q = None
        if quaternions is not None:
            norms = np.sqrt(np.einsum("ij,ij->i", quaternions, quaternions))
            q = _unit_continuous(quaternions, norms)
            q.setflags(write=False)
        # Frozen dataclass: set the fields as __post_init__ does (times stay shared, read-only).
        object.__setattr__(out, "times", self.times)
        object.__setattr__(out, "positions", p)
        object.__setattr__(out, "quaternions", q)
        return out

    def shifted(self, dt: float) -> Trajectory:
        """Return the same samples with every time moved by ``dt`` [s]."""
        if not np.isfinite(dt):
            raise InvalidInputError(f"dt must be finite [s], got {shown(dt)}")
        return Trajectory(self.times + float(dt), self.positions, self.quaternions)

    def position_only(self) -> Trajectory:
        """Return the positions without orientations."""
        return Trajectory(self.times, self.positions, None)
