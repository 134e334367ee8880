"""The answer of :func:`~drake_collab.optimize_placement` and its files."""

from __future__ import annotations

import json
import os
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from pydrake.trajectories import PiecewisePolynomial

from drake_collab._files import atomic_write
from drake_collab._paths import not_a_file
from drake_collab._version import __version__
from drake_collab.cost.breakdown import COST_TERMS, CostBreakdown
from drake_collab.exceptions import ConfigError, DataFormatError, InvalidInputError
from drake_collab.geometry.placement import Placement
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.requirements import (
    Measurements,
    Requirements,
    measure_requirements,
    segment_speed_ratio,
)
from drake_collab.results.history import RestartHistory
from drake_collab.results.metadata import RunMetadata
from drake_collab.schema.scenario import Scenario

if TYPE_CHECKING:
    from drake_collab.drake.retime import Retiming
    from drake_collab.drake.robot import Robot
from drake_collab.motion.trajectory import Trajectory

__all__ = ["PlacementResult", "VelocityCheck", "retime_placed"]

_FORMAT = "drake_collab.PlacementResult/1"
# |q| [rad, or m for a prismatic joint] beyond this in a file is damage, not a posture.
MAX_JOINT_VALUE = 100.0
# A placed demonstration's coordinate [m] beyond this in a file is damage.
MAX_POSITION = 1000.0
_TERMS = ("total", "accuracy", "orientation", "human", "joints", "workspace")
# Terms added later; files without them load with 0.
_OPTIONAL_TERMS = tuple(t for t in COST_TERMS if t not in _TERMS)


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
        metadata: facts about the run (:class:`~drake_collab.results.metadata.RunMetadata`:
            workers used, ...; a plain mapping given here is read as its JSON).
        scenario: the problem as solved (canonical form): robot, cell, weights,
            bounds, solver settings, restarts, seed. Running it again gives the
            same θ* to the bit.
        clearance: (N,) smallest signed distance [m] between the robot and the
            cell per frame (Drake's SceneGraph; negative: penetration), or None
            without a cell.
        human_clearance: (N,) smallest distance [m] between the robot's links
            and the partner (wrist sphere and body capsules; the wrist links
            exempt in the handover zone), or None.
        human_comfort: Mahalanobis distance [σ] of the human's placed start x* to
            the nearest component of the workspace model: ≤ 2 is inside the 2σ
            ellipse, where humans work (NaN: the model has no components).
        self_clearance: (N,) smallest signed distance [m] between the arm's own
            links (Drake's SceneGraph, its collision filters applied), on the pairs
            the search keeps clear (``ClearanceApproximation.self_pair_bodies``:
            links three or more joints apart, less those its capsules overlap at
            rest, at zero or always; every unfiltered pair where it keeps none), or None.
        requirements: every requirement, in the stated order, as the answer meets
            it (:class:`~drake_collab.requirements.Requirements`; default: measured
            from the fields above with the scenario's thresholds).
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
    metadata: RunMetadata = field(default_factory=RunMetadata)
    scenario: Scenario | None = None
    human_comfort: float = float("nan")
    clearance: np.ndarray | None = None
    human_clearance: np.ndarray | None = None
    self_clearance: np.ndarray | None = None
    requirements: Requirements = None  # type: ignore[assignment]  # measured in __post_init__

    def __post_init__(self) -> None:
        self.metadata = RunMetadata.from_json(self.metadata)
        if self.requirements is None:
            self.requirements = measure_requirements(self.measurements())

    # ------------------------------------------------------------ requirements
    def measurements(self) -> Measurements:
        """The numbers the requirements are measured on, with the scenario's thresholds."""
        scenario = self.scenario if self.scenario is not None else Scenario()
        config = scenario.requirements
        with np.errstate(invalid="ignore", over="ignore"):
            speed = segment_speed_ratio(self.q, self.times, self.velocity_limits)
        return Measurements(
            reached=np.asarray(self.reachable, dtype=bool),
            position_error=self.position_error,
            orientation_error=self.orientation_error,
            position_tolerance=scenario.ik.position_tolerance,
            orientation_tolerance=scenario.ik.orientation_tolerance,
            joint_margin=self.joint_margin,
            joint_names=tuple(self.joint_names),
            required_margin=config.joint_margin,
            cell=self.clearance,
            self_collision=self.self_clearance if scenario.clearance.self_collision else None,
            partner=self.human_clearance,
            cell_margin=scenario.clearance.cell_margin,
            partner_margin=scenario.clearance.human_margin,
            comfort=self.human_comfort,
            comfort_limit=config.comfort_limit,
            speed_ratio=np.nan_to_num(speed, nan=0.0),
            times=self.times,
            max_slowdown=config.max_slowdown,
            has_partner=self.placed_demo.has_partner,
            joint_step=np.abs(np.diff(self.q, axis=0)),
            max_joint_step=config.max_joint_step,
            wrist_speed=self.placed_demo.robot.step_speeds(),
            wrist_turn=self.placed_demo.robot.step_turn_rates(),
        )

    @property
    def feasible(self) -> bool:
        """Every requirement met (see :attr:`requirements`)."""
        return self.requirements.feasible

    # ------------------------------------------------------------------ views
    @property
    def all_reached(self) -> bool:
        """Every frame reached (within the IK's tolerances), as ``MultiTakeResult.all_reached``."""
        return bool(np.all(self.reachable))

    @property
    def all_reachable(self) -> bool:
        """The earlier name of :attr:`all_reached`."""
        return self.all_reached

    @property
    def joint_margin(self) -> np.ndarray:
        """(N, n) distance [rad] of every joint to its nearer limit at every frame."""
        return np.minimum(self.q - self.lower_limits, self.upper_limits - self.q)

    def retime(
        self,
        *,
        velocity_limits: npt.ArrayLike | None = None,
        acceleration_limits: npt.ArrayLike | None = None,
        robot: Robot | None = None,
    ) -> Retiming:
        """A timing the arm can follow: Drake's Toppra on a smooth joint path through q.

        The partner's timing is kept wherever the arm can follow it and
        stretched only where it cannot (slowdown ≥ 1); ``Retiming.human`` is the
        placed human part on the same new clock (None for a tool path: no partner).

        Args:
            velocity_limits: (n,) [rad/s] (default: the robot model's).
            acceleration_limits: (n,) [rad/s²] (default: the robot model's, see
                ``Robot.acceleration_limits``; required for a model without them).
            robot: the robot (default: the scenario's, loaded; required for a
                robot built in code).
        """
        from drake_collab.drake.robot import check_robot, load_robot

        if robot is None:
            if self.scenario is None or self.scenario.robot is None:
                raise InvalidInputError(
                    "this result names no robot that can be rebuilt: pass robot="
                )
            robot = load_robot(self.scenario.robot)
        robot = check_robot(robot)
        if list(robot.joint_names) != list(self.joint_names):
            raise InvalidInputError(
                f"robot '{robot.name}' has joints {robot.joint_names}, the result "
                f"{self.joint_names}"
            )
        return retime_placed(
            self.times,
            self.q,
            self.placed_demo,
            robot=robot,
            scenario=self.scenario,
            velocity_limits=velocity_limits,
            acceleration_limits=acceleration_limits,
        )

    def joint_trajectory(self) -> PiecewisePolynomial:
        """q(t) as a pydrake ``PiecewisePolynomial`` (shape-preserving cubic, [rad] vs [s])."""
        breaks, samples = self.times.tolist(), np.ascontiguousarray(self.q.T)
        if len(self.times) < 3:
            return PiecewisePolynomial.FirstOrderHold(breaks, samples)
        return PiecewisePolynomial.CubicShapePreserving(
            breaks,
            samples,
            zero_end_point_derivatives=False,
        )

    def joint_velocities(self) -> np.ndarray:
        """(N, n) q̇ [rad/s] at the demonstrated timing (central differences)."""
        if len(self.times) < 2:
            return np.zeros_like(self.q)
        with np.errstate(over="ignore"):  # frames 1e199 s apart: speeds 0, not a warning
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
            "  requirements: "
            + ("all met" if self.feasible else f"{len(self.requirements.unmet)} NOT met"),
            *(f"    {r.describe()}" for r in self.requirements),
            f"  theta*: x = {t.x:+.4f} m, y = {t.y:+.4f} m, yaw = {np.rad2deg(t.yaw):+.2f} deg"
            f" (restart {self.best_restart + 1} of {len(self.history)})",
            f"  cost: total {c.total:.6g} = accuracy {c.accuracy:.4g} + orientation "
            f"{c.orientation:.4g} + human {c.human:.4g} + joints {c.joints:.4g} + workspace "
            f"{c.workspace:.4g}" + (f" + comfort {c.comfort:.4g}" if c.comfort else ""),
            f"  reached: {int(self.reachable.sum())}/{len(self.reachable)} frames; max position "
            f"error {1e3 * np.max(self.position_error):.3f} mm"
            + (
                f", max orientation error {np.rad2deg(np.nanmax(self.orientation_error)):.3f} deg"
                if not np.all(np.isnan(self.orientation_error))
                else ""
            ),
            self._partner_line(),
            self._margin_line(),
            *self._clearance_lines(),
            f"  joint speed: max {100 * vel.max_ratio.max():.0f} % of the limit"
            + ("" if vel.ok else f", exceeded at {len(vel.exceeding_frames)} frames"),
            f"  {self.evaluations} cost evaluations, {self.frame_solves} IK frame solves, "
            f"{self.wall_time:.2f} s",
        ]
        return "\n".join(lines)

    def _partner_line(self) -> str:
        if not self.placed_demo.has_partner:
            return "  partner: none (a robot-only tool path)"
        return (
            f"  human start x*: {np.round(self.placed_demo.human.positions[0], 3).tolist()} m"
            + (
                f", {self.human_comfort:.2f} σ from where humans work ("
                + ("inside" if self.requirements["human comfort"].met else "outside")
                + f" the {self.requirements['human comfort'].required:g}σ region)"
                if np.isfinite(self.human_comfort)
                else ""
            )
        )

    def _clearance_lines(self) -> list[str]:
        config = None if self.scenario is None else self.scenario.clearance
        lines = []
        for label, values, margin in (
            ("cell", self.clearance, None if config is None else config.cell_margin),
            ("partner", self.human_clearance, None if config is None else config.human_margin),
        ):
            if values is None or not np.any(np.isfinite(values)):
                continue
            k = int(np.nanargmin(values))
            text = f"  clearance from the {label}: smallest {100 * values[k]:.1f} cm at frame {k}"
            if margin is not None and values[k] < margin:
                below = int(np.sum(values < margin))
                text += f" (below the {100 * margin:.0f} cm margin at {below} frames)"
            lines.append(text)
        return lines

    def _margin_line(self) -> str:
        margin = self.joint_margin
        frame, joint = np.unravel_index(int(np.argmin(margin)), margin.shape)
        return (
            f"  joint margin: smallest {np.rad2deg(margin[frame, joint]):.1f} deg "
            f"({self.joint_names[joint]} at frame {frame})"
        )

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write the result as one NPZ: arrays, a JSON record and the scenario's YAML.

        No pickle; written to a temporary file and moved into place, so an
        interrupted save never leaves a half-written result (or a ``.tmp``).
        """
        path = Path(path)
        if path.suffix != ".npz":
            raise InvalidInputError(f"{path}: a result is saved as .npz")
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
            # False: a robot-only tool path; the file then holds no human part.
            "partner": demo.has_partner,
            "stop_reasons": [h.stop_reason for h in self.history],
            "coarse_iterates": [h.coarse_iterates for h in self.history],
            "metadata": self.metadata.to_json(),
            "human_comfort": None if np.isnan(self.human_comfort) else self.human_comfort,
            "requirements": self.requirements.to_json(),
        }
        arrays = {
            "meta": np.array(json.dumps(meta, default=_json_scalar)),
            "scenario": np.array("" if self.scenario is None else self.scenario.to_yaml()),
            "times": self.times,
            "q": self.q,
            "position_error": self.position_error,
            "orientation_error": self.orientation_error,
            "reachable": self.reachable,
            **{
                name: value
                for name, value in (
                    ("clearance", self.clearance),
                    ("human_clearance", self.human_clearance),
                    ("self_clearance", self.self_clearance),
                )
                if value is not None
            },
            "lower_limits": self.lower_limits,
            "upper_limits": self.upper_limits,
            "velocity_limits": self.velocity_limits,
            "history_restart": np.concatenate(
                [np.full(len(h.costs), i) for i, h in enumerate(self.history)]
            ),
            "history_theta": np.concatenate([h.thetas for h in self.history]),
            "history_cost": np.concatenate([h.costs for h in self.history]),
        }
        for part_name in ("human", "robot") if demo.has_partner else ("robot",):
            part = getattr(demo, part_name)
            arrays[f"{part_name}_t"] = part.times
            arrays[f"{part_name}_p"] = part.positions
            if part.quaternions is not None:
                arrays[f"{part_name}_q"] = part.quaternions
        return atomic_write(
            path,
            lambda tmp: np.savez_compressed(tmp, **arrays),  # type: ignore[arg-type]
            overwrite=overwrite,
        )

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PlacementResult:  # noqa: C901 (one flat check per stored array)
        """Read a result written by :meth:`save`, checking every entry.

        A damaged file (truncated, not an NPZ, bad JSON, missing entries, wrong
        shapes, non-finite values, out-of-range indices, an invalid scenario)
        raises :class:`DataFormatError` naming the file and the entry.
        """
        path = Path(path)
        reason = not_a_file(path)
        if reason is not None:
            raise InvalidInputError(f"{path}: no such result file" if reason == "no such file"
                                    else f"{path}: not a result file: {reason}")  # fmt: skip
        arrays = _read_npz(path)
        reader = _Entries(arrays, path)
        try:
            meta = json.loads(str(reader.array("meta", kind="U", ndim=0)))
        except json.JSONDecodeError as err:
            raise DataFormatError(f"entry 'meta' is not valid JSON ({err.msg})", path=path) from err
        if not isinstance(meta, dict):
            raise DataFormatError("entry 'meta' must be a JSON object", path=path)
        if meta.get("format") != _FORMAT:
            raise DataFormatError(
                f"unknown result format {meta.get('format')!r} (expected {_FORMAT!r})", path=path
            )
        fields_ = _MetaFields(meta, path)
        scenario = None
        if "scenario" in arrays:
            text = str(reader.array("scenario", kind="U", ndim=0))
            if text:
                try:
                    scenario = Scenario.from_yaml(text, source=f"{path}: entry 'scenario'")
                except ConfigError as err:
                    raise DataFormatError(str(err)) from err
        times = reader.array("times", ndim=1, finite=True)
        n_frames = len(times)
        if n_frames < 1 or np.any(np.diff(times) <= 0):
            raise DataFormatError("entry 'times' must be strictly increasing", path=path)
        joint_names = fields_.strings("joint_names")
        n = len(joint_names)
        q = reader.array("q", shape=(n_frames, n), finite=True)
        if np.any(np.abs(q) > MAX_JOINT_VALUE):
            frame, joint = (int(i[0]) for i in np.nonzero(np.abs(q) > MAX_JOINT_VALUE))
            raise DataFormatError(
                f"entry 'q': frame {frame}, joint {joint} is {q[frame, joint]:g} rad; no joint "
                f"turns (or slides) beyond ±{MAX_JOINT_VALUE:g} rad (m)",
                path=path,
            )
        lower = reader.array("lower_limits", shape=(n,))
        upper = reader.array("upper_limits", shape=(n,))
        if np.any(np.isnan(lower)) or np.any(np.isnan(upper)) or np.any(lower > upper):
            raise DataFormatError("joint limits must satisfy lower <= upper", path=path)
        velocity = reader.array("velocity_limits", shape=(n,))
        if np.any(~(velocity > 0)):
            raise DataFormatError(
                f"entry 'velocity_limits' must be > 0 [rad/s], got {velocity.tolist()}", path=path
            )
        position_error = reader.array("position_error", shape=(n_frames,), finite=True)
        if np.any(position_error < 0):
            raise DataFormatError("entry 'position_error' must be >= 0 [m]", path=path)
        orientation_error = reader.array("orientation_error", shape=(n_frames,))
        # NaN: position-only targets; never infinite or negative.
        if np.any(np.isinf(orientation_error)) or np.any(orientation_error < 0):
            raise DataFormatError(
                "entry 'orientation_error' must be >= 0 and finite [rad] (NaN: not measured)",
                path=path,
            )
        reachable = reader.array("reachable", shape=(n_frames,), kind="b")
        clearances = {
            name: reader.array(name, shape=(n_frames,)) if name in arrays else None
            for name in ("clearance", "human_clearance", "self_clearance")
        }
        for name, values in clearances.items():
            # +inf: nothing to be near in that frame; NaN or -inf is damage.
            if values is not None and not np.all(np.isfinite(values) | (values == np.inf)):
                raise DataFormatError(
                    f"entry '{name}' holds NaN or -inf values [m] (first at frame "
                    f"{int(np.flatnonzero(~(np.isfinite(values) | (values == np.inf)))[0])})",
                    path=path,
                )
        partner = meta.get("partner", True)
        if not isinstance(partner, bool):
            raise DataFormatError(f"'partner' must be true or false, got {partner!r}", path=path)
        parts = {}
        for part_name in ("human", "robot") if partner else ("robot",):
            positions = reader.array(f"{part_name}_p", ndim=2, finite=True)
            if np.any(np.abs(positions) > MAX_POSITION):
                row = int(np.flatnonzero(np.any(np.abs(positions) > MAX_POSITION, axis=1))[0])
                raise DataFormatError(
                    f"entry '{part_name}_p': frame {row} is at "
                    f"[{', '.join(f'{v:g}' for v in positions[row])}] m, beyond ±{MAX_POSITION:g} "
                    "m of the robot",
                    path=path,
                )
            try:
                parts[part_name] = Trajectory(
                    reader.array(f"{part_name}_t", ndim=1),
                    reader.array(f"{part_name}_p", ndim=2),
                    arrays.get(f"{part_name}_q"),
                )
            except InvalidInputError as err:
                if isinstance(err, DataFormatError) and err.path is not None:
                    raise
                raise DataFormatError(f"the placed {part_name} part: {err}", path=path) from err
        try:
            if partner:
                demo = CollaborativeDemo(
                    parts["human"], parts["robot"], name=fields_.string("demo_name")
                )
            else:
                demo = CollaborativeDemo.tool_path(parts["robot"], name=fields_.string("demo_name"))
        except InvalidInputError as err:
            raise DataFormatError(f"the placed demonstration: {err}", path=path) from err
        restart = reader.array("history_restart", ndim=1, kind="i")
        thetas = reader.array("history_theta", shape=(len(restart), 3), finite=True)
        history_cost = reader.array("history_cost", shape=(len(restart),))
        reasons = fields_.strings("stop_reasons")
        coarse = meta.get("coarse_iterates", [0] * len(reasons))
        if not isinstance(coarse, list) or len(coarse) != len(reasons):
            raise DataFormatError("'coarse_iterates' must list one count per restart", path=path)
        history = []
        for i, reason in enumerate(reasons):
            rows = restart == i
            if not rows.any():
                raise DataFormatError(f"restart {i} has no rows in 'history_theta'", path=path)
            history.append(
                RestartHistory(thetas[rows], history_cost[rows], reason, fields_.count(coarse[i]))
            )
        best = fields_.integer("best_restart")
        if not 0 <= best < len(history):
            raise DataFormatError(
                f"'best_restart' {best} is out of range (the file has {len(history)} restarts)",
                path=path,
            )
        cost_terms = meta.get("cost")
        if not isinstance(cost_terms, dict) or any(k not in cost_terms for k in _TERMS):
            raise DataFormatError(f"'cost' must hold the terms {list(_TERMS)}", path=path)
        # The built-in terms, then any other (a user's CostTerm, recorded by name).
        names = [*_TERMS, *_OPTIONAL_TERMS]
        names += [k for k in cost_terms if k not in names]
        terms: dict[str, float] = {
            k: fields_.number(cost_terms[k], f"cost.{k}") for k in names if k in cost_terms
        }
        cost = CostBreakdown({k: v for k, v in terms.items() if k != "total"}, total=terms["total"])
        theta = np.asarray(meta.get("theta"), dtype=object)
        if theta.shape != (3,) or not all(_finite_number(v) for v in theta):
            raise DataFormatError("'theta' must be 3 finite numbers (x, y, yaw)", path=path)
        metadata = RunMetadata.from_json(meta.get("metadata", {}), path=path)
        # (Older files have no record: the requirements are measured again from the arrays.)
        stored = None
        if "requirements" in meta:
            stored = Requirements.from_json(meta["requirements"], path=path)
        return cls(
            theta=Placement.from_array(np.asarray(theta, dtype=float)),
            cost=cost,
            times=times,
            q=q,
            position_error=position_error,
            orientation_error=orientation_error,
            reachable=reachable.astype(bool),
            placed_demo=demo,
            history=history,
            best_restart=best,
            evaluations=fields_.integer("evaluations"),
            frame_solves=fields_.integer("frame_solves"),
            wall_time=fields_.number(meta.get("wall_time"), "wall_time"),
            joint_names=joint_names,
            lower_limits=lower,
            upper_limits=upper,
            velocity_limits=velocity,
            robot_name=fields_.string("robot_name"),
            method=fields_.string("method"),
            metadata=metadata,
            scenario=scenario,
            human_comfort=float("nan")
            if meta.get("human_comfort") is None
            else fields_.number(meta["human_comfort"], "human_comfort"),
            clearance=clearances["clearance"],
            human_clearance=clearances["human_clearance"],
            self_clearance=clearances["self_clearance"],
            requirements=stored,  # type: ignore[arg-type]  # None: measured from the arrays
        )


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """Every entry of an NPZ (no pickle), or DataFormatError naming what is wrong."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise DataFormatError("a single array, not a result NPZ", path=path)
            return {k: data[k] for k in data.files}
    except DataFormatError:
        raise
    except EOFError as err:
        raise DataFormatError("the file is empty, not a result NPZ", path=path) from err
    except (ValueError, OSError, zipfile.BadZipFile, KeyError) as err:
        raise DataFormatError(
            f"not a readable result NPZ (truncated or damaged: {err})", path=path
        ) from err


def _finite_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and np.isfinite(value)


class _Entries:
    """Typed, shape-checked access to a result file's arrays."""

    def __init__(self, arrays: dict[str, np.ndarray], path: Path):
        self.arrays, self.path = arrays, path

    def array(
        self,
        name: str,
        *,
        kind: str = "f",
        ndim: int | None = None,
        shape: tuple[int, ...] | None = None,
        finite: bool = False,
    ) -> np.ndarray:
        if name not in self.arrays:
            raise DataFormatError(f"entry '{name}' is missing", path=self.path)
        value = self.arrays[name]
        ok_kind = {
            "f": value.dtype.kind in "fiu",
            "i": value.dtype.kind in "iu",
            "b": value.dtype.kind == "b",
            "U": value.dtype.kind == "U",
        }[kind]
        if not ok_kind:
            raise DataFormatError(
                f"entry '{name}' has dtype {value.dtype}, expected "
                + {"f": "numbers", "i": "integers", "b": "booleans", "U": "text"}[kind],
                path=self.path,
            )
        if ndim is not None and value.ndim != ndim:
            raise DataFormatError(
                f"entry '{name}' must have {ndim} dimension(s), got shape {value.shape}",
                path=self.path,
            )
        if shape is not None and value.shape != shape:
            raise DataFormatError(
                f"entry '{name}' must have shape {shape}, got {value.shape}", path=self.path
            )
        if kind == "f":
            value = value.astype(float)
            if finite and not np.all(np.isfinite(value)):
                row = int(np.flatnonzero(~np.all(np.isfinite(value.reshape(len(value), -1)),
                                                 axis=1))[0]) if value.ndim else 0  # fmt: skip
                raise DataFormatError(
                    f"entry '{name}' holds NaN or infinite values (first at index {row})",
                    path=self.path,
                )
        return value


class _MetaFields:
    """Typed access to a result file's JSON record."""

    def __init__(self, meta: dict[str, Any], path: Path):
        self.meta, self.path = meta, path

    def _get(self, name: str) -> object:
        if name not in self.meta:
            raise DataFormatError(f"'{name}' is missing from the record", path=self.path)
        return self.meta[name]

    def string(self, name: str) -> str:
        value = self._get(name)
        if not isinstance(value, str):
            raise DataFormatError(f"'{name}' must be text, got {value!r}", path=self.path)
        return value

    def strings(self, name: str) -> list[str]:
        value = self._get(name)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise DataFormatError(f"'{name}' must be a list of text", path=self.path)
        return list(value)

    def integer(self, name: str) -> int:
        return self.count(self._get(name), name)

    def count(self, value: object, name: str = "coarse_iterates") -> int:
        if not isinstance(value, int) or isinstance(value, bool) or value < 0:
            raise DataFormatError(
                f"'{name}' must be a non-negative integer, got {value!r}", path=self.path
            )
        return value

    def number(self, value: object, name: str) -> float:
        if not _finite_number(value):
            raise DataFormatError(f"'{name}' must be a finite number, got {value!r}",
                                  path=self.path)  # fmt: skip
        return float(value)  # type: ignore[arg-type]


def _json_scalar(value: object) -> object:
    """numpy scalars (a user's np.float32 weight, say) as plain JSON numbers."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def warn_requirements(result: PlacementResult, *, stacklevel: int = 3) -> None:
    """One :class:`PlacementWarning` per unmet requirement: by name, by how much, where,
    and whether the search found a placement that meets it."""
    from drake_collab.exceptions import PlacementWarning

    name = result.placed_demo.name
    of = f" by {name!r}" if name else ""
    constrained = result.scenario is None or (
        result.scenario.requirements.constrained and result.method != "paper"
    )
    for record in result.requirements.unmet:
        if record.name == "reach" and record.exists is False:
            found = (
                "no placement found in the bounds reaches every frame, even with every other "
                "requirement dropped: the demonstration may be out of reach everywhere in the "
                "bounds"
            )
        elif record.exists is False:
            found = (
                "no placement found meets it together with the requirements above it, even "
                "with the ones below it dropped"
            )
        elif record.exists:
            found = (
                "the search's batched measure met it; the answer's exact check (Drake's IK, "
                "its SceneGraph, the retiming) does not"
            )
        elif not constrained:
            search = "paper's" if result.method == "paper" else "weighted"
            found = f"the {search} search does not enforce it"
        else:
            found = "not searched for: a requirement above it is unmet"
        warnings.warn(
            f"requirement '{record.name}' not met{of}: {record.describe()}; {found}",
            PlacementWarning,
            stacklevel=stacklevel,
        )


def retime_placed(
    times: np.ndarray,
    q: np.ndarray,
    placed: CollaborativeDemo,
    *,
    robot: Robot,
    scenario: Scenario | None,
    velocity_limits: npt.ArrayLike | None = None,
    acceleration_limits: npt.ArrayLike | None = None,
) -> Retiming:
    """The joint path q (N, n) [rad] at ``times`` (N,) [s] retimed as
    :meth:`PlacementResult.retime` does it: through the placed demonstration's robot part
    (its orientations unless the scenario's IK is position-only), the scenario's tool
    offset, the partner on the new clock; limits [rad/s], [rad/s²] default to the robot's."""
    from drake_collab.drake.retime import smooth_and_retime

    ik = scenario.ik if scenario is not None else None
    part = placed.robot
    uses_orientation = part.has_orientation and not (ik is not None and ik.position_only)
    return smooth_and_retime(
        times,
        q,
        robot=robot,
        targets_p=part.positions,
        targets_R=part.quaternions if uses_orientation else None,
        human=placed.human if placed.has_partner else None,
        velocity_limits=velocity_limits,
        acceleration_limits=acceleration_limits,
        tool_offset=None if scenario is None else scenario.tool_offset_transform(),
    )
