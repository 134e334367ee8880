"""The answer of :func:`~drake_collab.optimize_placement` and its files."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_collab._version import __version__
from drake_collab.cost import CostBreakdown
from drake_collab.demo import CollaborativeDemo
from drake_collab.exceptions import DataFormatError, InvalidInputError
from drake_collab.placement import Placement
from drake_collab.trajectory import Trajectory

__all__ = ["PlacementResult", "RestartHistory", "VelocityCheck"]

_FORMAT = "drake_collab.PlacementResult/1"
_TERMS = ("total", "accuracy", "orientation", "human", "joints", "workspace")


@dataclass
class RestartHistory:
    """One restart's descent: θ and φ(θ) at every accepted iterate.

    Attributes:
        thetas: (K, 3) θ = (x [m], y [m], yaw [rad]); row 0 is the random start.
        costs: (K,) φ at those θ.
        stop_reason: why the descent stopped.
        coarse_iterates: how many of the rows come from the keyframe stage
            (their costs are the keyframe cost, scaled to all frames); the
            rows after them are the full-resolution refinement.
    """

    thetas: np.ndarray
    costs: np.ndarray
    stop_reason: str = ""
    coarse_iterates: int = 0

    @property
    def final_theta(self) -> Placement:
        return Placement.from_array(self.thetas[-1])

    @property
    def final_cost(self) -> float:
        return float(self.costs[-1])


@dataclass
class VelocityCheck:
    """Joint speeds at the demonstrated timing against the robot's limits.

    Attributes:
        max_ratio: (n,) max over frames of |q̇_j| / q̇_max,j.
        exceeding_frames: indices of frames where some joint exceeds its limit.
        ok: no joint exceeds its limit anywhere.
    """

    max_ratio: np.ndarray
    exceeding_frames: np.ndarray

    @property
    def ok(self) -> bool:
        return bool(np.all(self.max_ratio <= 1.0))


@dataclass
class PlacementResult:
    """The optimal placement and everything measured at it.

    Attributes:
        theta: the best placement θ*.
        cost: φ(θ*) and its terms (``cost.ik`` is None after :meth:`load`).
        times: (N,) the demonstration's times [s].
        q: (N, n) robot joint positions [rad] at θ*.
        position_error, orientation_error: (N,) FK-measured errors [m, rad].
        reachable: (N,) frame reached within the IK tolerances.
        placed_demo: the demonstration moved by θ*.
        history: one :class:`RestartHistory` per restart.
        best_restart: index of the winning restart.
        evaluations: cost evaluations made; frame_solves: IK frame solves made.
        wall_time: seconds the optimisation took.
        joint_names, lower_limits, upper_limits, velocity_limits: the robot's joints.
        robot_name: the robot's name; method: the optimisation method used.
    """

    theta: Placement
    cost: CostBreakdown
    times: np.ndarray
    q: np.ndarray
    position_error: np.ndarray
    orientation_error: np.ndarray
    reachable: np.ndarray
    placed_demo: CollaborativeDemo
    history: list[RestartHistory]
    best_restart: int
    evaluations: int
    frame_solves: int
    wall_time: float
    joint_names: list[str]
    lower_limits: np.ndarray
    upper_limits: np.ndarray
    velocity_limits: np.ndarray
    robot_name: str = ""
    method: str = ""
    metadata: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ views
    @property
    def all_reachable(self) -> bool:
        return bool(np.all(self.reachable))

    def joint_trajectory(self):
        """q(t) as a pydrake ``PiecewisePolynomial`` (shape-preserving cubic, [rad] vs [s])."""
        from pydrake.trajectories import PiecewisePolynomial

        if len(self.times) < 3:
            return PiecewisePolynomial.FirstOrderHold(self.times, self.q.T)
        return PiecewisePolynomial.CubicShapePreserving(
            self.times, self.q.T, zero_end_point_derivatives=False
        )

    def joint_velocities(self) -> np.ndarray:
        """(N, n) q̇ [rad/s] at the demonstrated timing (central differences)."""
        if len(self.times) < 2:
            return np.zeros_like(self.q)
        return np.gradient(self.q, self.times, axis=0)

    def velocity_check(self) -> VelocityCheck:
        """Max |q̇|/q̇_max per joint at the demonstrated timing, and the frames beyond 1."""
        ratio = np.abs(self.joint_velocities()) / self.velocity_limits
        return VelocityCheck(
            max_ratio=ratio.max(axis=0), exceeding_frames=np.flatnonzero(np.any(ratio > 1, axis=1))
        )

    def summary(self) -> str:
        """A short text report."""
        t = self.theta
        c = self.cost
        vel = self.velocity_check()
        lines = [
            f"placement of '{self.placed_demo.name or 'demo'}' for {self.robot_name} "
            f"({self.method} method)",
            f"  theta*: x = {t.x:+.4f} m, y = {t.y:+.4f} m, yaw = {np.rad2deg(t.yaw):+.2f} deg"
            f" (restart {self.best_restart + 1} of {len(self.history)})",
            f"  cost: total {c.total:.6g} = accuracy {c.accuracy:.4g} + orientation "
            f"{c.orientation:.4g} + human {c.human:.4g} + joints {c.joints:.4g} + workspace "
            f"{c.workspace:.4g}",
            f"  reached: {int(self.reachable.sum())}/{len(self.reachable)} frames; max position "
            f"error {1e3 * np.max(self.position_error):.3f} mm"
            + (
                f", max orientation error {np.rad2deg(np.nanmax(self.orientation_error)):.3f} deg"
                if not np.all(np.isnan(self.orientation_error))
                else ""
            ),
            f"  human start x*: {np.round(self.placed_demo.human.positions[0], 3).tolist()} m",
            f"  joint speed: max {100 * vel.max_ratio.max():.0f} % of the limit"
            + ("" if vel.ok else f", exceeded at {len(vel.exceeding_frames)} frames"),
            f"  {self.evaluations} cost evaluations, {self.frame_solves} IK frame solves, "
            f"{self.wall_time:.2f} s",
        ]
        return "\n".join(lines)

    # ------------------------------------------------------------------ files
    def save(self, path, *, overwrite: bool = False) -> Path:
        """Write the result as one NPZ (arrays + a JSON string, no pickle)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise InvalidInputError(f"{path}: a result is saved as .npz")
        if path.exists() and not overwrite:
            raise InvalidInputError(
                f"{path} exists; pass overwrite=True (or another path) to replace it"
            )
        path.parent.mkdir(parents=True, exist_ok=True)
        demo = self.placed_demo
        meta = {
            "format": _FORMAT,
            "version": __version__,
            "theta": self.theta.to_array().tolist(),
            "cost": self.cost.as_dict(),
            "best_restart": self.best_restart,
            "evaluations": self.evaluations,
            "frame_solves": self.frame_solves,
            "wall_time": self.wall_time,
            "joint_names": list(self.joint_names),
            "robot_name": self.robot_name,
            "method": self.method,
            "demo_name": demo.name,
            "stop_reasons": [h.stop_reason for h in self.history],
            "coarse_iterates": [h.coarse_iterates for h in self.history],
            "metadata": self.metadata,
        }
        arrays = {
            "meta": np.array(json.dumps(meta, default=_json_scalar)),
            "times": self.times,
            "q": self.q,
            "position_error": self.position_error,
            "orientation_error": self.orientation_error,
            "reachable": self.reachable,
            "lower_limits": self.lower_limits,
            "upper_limits": self.upper_limits,
            "velocity_limits": self.velocity_limits,
            "history_restart": np.concatenate(
                [np.full(len(h.costs), i) for i, h in enumerate(self.history)]
            ),
            "history_theta": np.concatenate([h.thetas for h in self.history]),
            "history_cost": np.concatenate([h.costs for h in self.history]),
        }
        for part_name in ("human", "robot"):
            part = getattr(demo, part_name)
            arrays[f"{part_name}_t"] = part.times
            arrays[f"{part_name}_p"] = part.positions
            if part.quaternions is not None:
                arrays[f"{part_name}_q"] = part.quaternions
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path) -> PlacementResult:
        """Read a result written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise InvalidInputError(f"{path}: no such result file")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (ValueError, OSError) as err:
            raise DataFormatError(f"not a result NPZ ({err})", path=path) from err
        if "meta" not in arrays:
            raise DataFormatError("no 'meta' entry: not a drake_collab result", path=path)
        meta = json.loads(str(arrays["meta"]))
        if meta.get("format") != _FORMAT:
            raise DataFormatError(f"unknown result format {meta.get('format')!r}", path=path)
        parts = {}
        for part_name in ("human", "robot"):
            parts[part_name] = Trajectory(
                arrays[f"{part_name}_t"], arrays[f"{part_name}_p"], arrays.get(f"{part_name}_q")
            )
        demo = CollaborativeDemo(parts["human"], parts["robot"], name=meta["demo_name"])
        restart = arrays["history_restart"]
        history = []
        reasons = meta["stop_reasons"]
        coarse = meta.get("coarse_iterates", [0] * len(reasons))
        for i in range(len(reasons)):
            rows = restart == i
            history.append(
                RestartHistory(
                    arrays["history_theta"][rows], arrays["history_cost"][rows], reasons[i],
                    int(coarse[i]),
                )
            )
        cost = CostBreakdown(**{k: meta["cost"][k] for k in _TERMS})
        return cls(
            theta=Placement.from_array(meta["theta"]),
            cost=cost,
            times=arrays["times"],
            q=arrays["q"],
            position_error=arrays["position_error"],
            orientation_error=arrays["orientation_error"],
            reachable=arrays["reachable"],
            placed_demo=demo,
            history=history,
            best_restart=int(meta["best_restart"]),
            evaluations=int(meta["evaluations"]),
            frame_solves=int(meta["frame_solves"]),
            wall_time=float(meta["wall_time"]),
            joint_names=list(meta["joint_names"]),
            lower_limits=arrays["lower_limits"],
            upper_limits=arrays["upper_limits"],
            velocity_limits=arrays["velocity_limits"],
            robot_name=meta["robot_name"],
            method=meta["method"],
            metadata=meta.get("metadata", {}),
        )


def _json_scalar(value):
    """numpy scalars (a user's np.float32 weight, say) as plain JSON numbers."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def warn_unreachable(result: PlacementResult) -> None:
    """Warn, once, that the best placement leaves frames unreached."""
    from drake_collab.exceptions import PlacementWarning

    if not result.all_reachable:
        missed = np.flatnonzero(~result.reachable)
        warnings.warn(
            f"the best placement reaches {int(result.reachable.sum())}/{len(result.reachable)} "
            f"frames (first unreached frame {missed[0]}, max position error "
            f"{1e3 * result.position_error.max():.1f} mm): the demonstration may be out of "
            "reach everywhere in the bounds",
            PlacementWarning,
            stacklevel=3,
        )
