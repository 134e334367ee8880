"""Base-placement benchmark on B*'s protocol, refereed by Drake alone (issue 21).

B* (Zhao, Cui, Xie et al., "B*: Efficient and Optimal Base Placement for Fixed-Base
Manipulators", RA-L 2025, arXiv 2504.12719; code leiyaocui/B_STAR) places a robot's
base (x, y, yaw) under a tool path of 2/4/8/16/32/64 waypoints (100 paths each) and
counts a path solved when every one of its criteria holds. This benchmark repeats the
protocol with our own paths and our own search, and judges the answers with a referee
that uses Drake only (never the search's own numbers):

* paths: for each robot and length, random joint paths inside the joint limits whose
  consecutive waypoints differ by at most 0.2 rad per joint (a random walk, steps
  uniform in [-0.2, 0.2] rad, clipped to the limits), every waypoint feasible by the
  referee with the base at the origin (else the step is drawn again); the tool path
  is the end-effector frame's forward kinematics (positions [m], quaternions wxyz).
  So every benchmark path has a solution: the origin, with its generating joint path.
* the search: :func:`place`, the project's placement search (few restarts).
* the referee (:func:`referee`), B*'s success criteria:
  - pose: B*'s log6 error of X_T⁻¹·X_E per component, translation part ≤ 1e-3 m and
    0.1 · rotation part ≤ 1e-3 (rotation ≤ 0.01 rad ≈ 0.57°);
  - self: signed distance ≥ 5 cm between links three or more apart in the chain;
  - ground: every link but the base ≥ 5 cm above the floor z = 0;
  - step: |Δq| ≤ 0.2 rad per joint between consecutive waypoints;
  - limits: every waypoint inside the joint limits.

Prints a table (robots × lengths: success, median and p90 time per path, B*'s reported
figures beside them) and, last, one JSON line.

    python benchmarks/base_placement_benchmark.py            # 100 paths × 6 lengths × robots
    python benchmarks/base_placement_benchmark.py --quick    # 5 paths × lengths 2/8/64
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometrySet,
    Mesh,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix

from drake_collab import (
    BatchIkConfig,
    ClearanceConfig,
    InvalidInputError,
    Placement,
    PlacementWarning,
    Scenario,
    Trajectory,
    load_robot,
    optimize_placement,
)
from drake_collab.drake.clearance import robot_bodies
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.robot_source import RobotSource
from drake_collab.schema.solvers import placement_ik_config

# --------------------------------------------------------------------------- B*'s protocol
LENGTHS = (2, 4, 8, 16, 32, 64)
QUICK_LENGTHS = (2, 8, 64)
MAX_STEP = 0.2  # [rad] per joint between consecutive waypoints (B*'s TrajSmoothTerm threshold)
POSE_TOL = 1e-3  # B*'s ee_pose_term threshold, per component of [v, 0.1·ω]
RAD2METER = 0.1  # B*'s EEPoseTerm rad2meter: rotation components are scaled by it
SAFE_DISTANCE = 0.05  # [m] B*'s sd_safe (self pairs and the ground plane)
CHAIN_GAP = 3  # self pairs: links this many joints apart or more
CRITERIA = ("pose", "self", "ground", "step", "limits")
DISTANCE_CAP = 0.5  # [m] signed distances are only computed up to this

# B*'s reported figures. The stored copies reachable here (the arXiv HTML front matter, the
# project page and the repository) say "perfect success rates" for B* on every robot and
# length; the per-length times of the paper's table could not be read from them (see
# BUILD_NOTES, "B* base-placement benchmark"), so they are None (printed "n/r").
BSTAR_SUCCESS = 1.0
BSTAR_SECONDS: dict[tuple[str, int], float | None] = {}


# Vendor descriptions beside the project (as tests/test_vendor_robots.py), or
# $DRAKE_COLLAB_ROBOTS.
def _robots_dir() -> Path:
    if os.environ.get("DRAKE_COLLAB_ROBOTS"):
        return Path(os.environ["DRAKE_COLLAB_ROBOTS"])
    # The first ``shared/robots`` above this file (a git worktree sits a level deeper).
    for parent in Path(__file__).resolve().parents[1:]:
        if (parent / "shared" / "robots").is_dir():
            return parent / "shared" / "robots"
    return Path(__file__).resolve().parents[2] / "shared" / "robots"


ROBOTS_DIR = _robots_dir()
VENDOR = {
    "ur10e": ("ur10e/ur10e.urdf", "tool0"),
    "kinova_gen3": ("kinova_gen3/kinova_gen3.urdf", "tool_frame"),
    "franka": ("franka/franka.urdf", "ee_link"),
}
SHIPPED = ("iiwa14", "lwr4")


def load_robots(names: list[str] | None = None) -> dict[str, Any]:
    """The shipped robots and the vendor robots whose files exist (a note for the others)."""
    robots: dict[str, Any] = {}
    for name in SHIPPED:
        if names is None or name in names:
            robots[name] = load_robot(name)
    for name, (rel, ee) in VENDOR.items():
        if names is not None and name not in names:
            continue
        path = ROBOTS_DIR / rel
        if not path.is_file():
            print(f"note: {name} skipped: {path} not found (set DRAKE_COLLAB_ROBOTS)")
            continue
        robots[name] = load_robot(RobotSource(name=name, url=str(path), end_effector=ee))
    return robots


# --------------------------------------------------------------------------- the referee
def log6(X_TE: RigidTransform) -> np.ndarray:
    """SE(3) logarithm (v, ω) of X_TE, as pinocchio's ``log6`` (B*'s pose error).

    ω: the rotation vector of R_TE [rad]; v = V(ω)⁻¹ p_TE [m], V the left Jacobian of
    SO(3) (for small ω, v ≈ p_TE: the translation error in the target's frame).
    """
    aa = X_TE.rotation().ToAngleAxis()
    angle = float(aa.angle())
    w = angle * np.asarray(aa.axis())
    p = np.asarray(X_TE.translation())
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if angle < 1e-8:
        coefficient = 1.0 / 12.0
    else:
        coefficient = (1.0 - 0.5 * angle / math.tan(0.5 * angle)) / angle**2
    v = (np.eye(3) - 0.5 * W + coefficient * W @ W) @ p
    return np.concatenate([v, w])


def _support_min_z(shape, X_WG: RigidTransform, hull: np.ndarray | None) -> float:
    """min over a convex shape of z in the world [m]: its signed distance to z = 0.

    Mesh and Convex shapes are their convex hulls (as Drake's proximity queries take
    them); ``hull`` holds the hull's vertices in the geometry's frame.
    """
    R = X_WG.rotation().matrix()
    cz = float(X_WG.translation()[2])
    r3 = R[2]  # the world z axis in the geometry's frame
    if isinstance(shape, Sphere):
        return cz - shape.radius()
    if isinstance(shape, Capsule):
        return cz - 0.5 * shape.length() * abs(r3[2]) - shape.radius()
    if isinstance(shape, Cylinder):
        radial = math.sqrt(max(0.0, 1.0 - r3[2] ** 2))
        return cz - 0.5 * shape.length() * abs(r3[2]) - shape.radius() * radial
    if isinstance(shape, Box):
        return cz - 0.5 * float(np.abs(r3) @ [shape.width(), shape.depth(), shape.height()])
    if isinstance(shape, Ellipsoid):
        return cz - float(np.linalg.norm(r3 * [shape.a(), shape.b(), shape.c()]))
    if hull is not None:
        return float(np.min(hull @ r3) + cz)
    raise TypeError(f"no ground distance for a {type(shape).__name__}")


@dataclass
class _RefereeModel:
    """What the referee precomputes once per robot."""

    context: Any
    plant_context: Any
    sg_context: Any
    chain: dict[Any, int]  # geometry id -> chain index (0 = base)
    shapes: dict[Any, Any]
    hulls: dict[Any, np.ndarray | None]
    ground_exempt: set[int]  # chain indices the ground criterion skips (besides the base)


_MODELS: dict[int, _RefereeModel] = {}


def _chain_index(robot) -> dict[int, int]:
    """Body index -> its place in the kinematic chain: 0 for the base, k for joint k's child.

    Bodies welded to a link (a hand on the flange, the end-effector link) share its index.
    """
    plant = robot.plant
    index = {}
    base = robot.joints[0].parent_body()
    for body in plant.GetBodiesWeldedTo(base):
        index[int(body.index())] = 0
    for k, joint in enumerate(robot.joints, start=1):
        for body in plant.GetBodiesWeldedTo(joint.child_body()):
            index[int(body.index())] = k
    return index


def _model(robot) -> _RefereeModel:
    key = id(robot)
    if key in _MODELS:
        return _MODELS[key]
    plant, sg = robot.plant, robot.scene_graph
    inspector = sg.model_inspector()
    bodies = _chain_index(robot)
    chain: dict[Any, int] = {}
    for body in robot_bodies(robot):
        for g in plant.GetCollisionGeometriesForBody(body):
            chain[g] = bodies.get(int(body.index()), 0)
    # A context of our own: the robot's model filters replaced by B*'s rule (only
    # pairs CHAIN_GAP or more apart are measured), the robot's contexts untouched.
    context = robot.diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    sg_context = sg.GetMyMutableContextFromRoot(context)
    manager = sg.collision_filter_manager(sg_context)
    geoms = list(chain)
    manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(geoms)))
    groups: dict[int, list] = {}
    for g, k in chain.items():
        groups.setdefault(k, []).append(g)
    for a in groups:
        for b in groups:
            if b - a >= CHAIN_GAP:
                manager.Apply(
                    CollisionFilterDeclaration().AllowBetween(
                        GeometrySet(groups[a]), GeometrySet(groups[b])
                    )
                )
    shapes = {g: inspector.GetShape(g) for g in geoms}
    hulls: dict[Any, np.ndarray | None] = {}
    for g, shape in shapes.items():
        hull = inspector.GetConvexHull(g) if isinstance(shape, (Mesh, Convex)) else None
        hulls[g] = (
            None if hull is None else np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        )
    model = _RefereeModel(context, plant_context, sg_context, chain, shapes, hulls, set())
    model.ground_exempt = _fixed_height_links(robot, model)
    _MODELS[key] = model
    return model


def _fixed_height_links(robot, model: _RefereeModel) -> set[int]:
    """Links (chain index ≥ 1) whose height above the floor no posture changes and that
    sit below the 5 cm: mount hardware in effect (the LWR 4+'s first link, 4 cm up,
    turns about the vertical base axis). The ground criterion exempts them with the base.
    """
    rng = np.random.default_rng(0)
    plant, port = robot.plant, robot.scene_graph.get_query_output_port()
    heights: dict[int, list[float]] = {}
    for q in rng.uniform(robot.lower_limits, robot.upper_limits, size=(16, robot.num_joints)):
        plant.SetPositions(model.plant_context, robot.full_positions(q))
        query = port.Eval(model.sg_context)
        lowest: dict[int, float] = {}
        for g, k in model.chain.items():
            z = _support_min_z(model.shapes[g], query.GetPoseInWorld(g), model.hulls[g])
            lowest[k] = min(lowest.get(k, math.inf), z)
        for k, z in lowest.items():
            heights.setdefault(k, []).append(z)
    return {
        k
        for k, zs in heights.items()
        if k >= 1 and max(zs) - min(zs) < 1e-9 and max(zs) < SAFE_DISTANCE
    }


def _targets_in_world(base_theta, targets) -> list[RigidTransform]:
    """The tool path's poses X_WT: X_WD (the placement) times the path's X_DT."""
    theta = Placement.coerce(base_theta)
    X_WD = RigidTransform(RotationMatrix.MakeZRotation(theta.yaw), [theta.x, theta.y, 0.0])
    if isinstance(targets, Trajectory):
        if targets.quaternions is None:
            raise InvalidInputError("the referee needs target orientations (quaternions wxyz)")
        poses = [
            RigidTransform(Quaternion(q / np.linalg.norm(q)), p)
            for p, q in zip(targets.positions, targets.quaternions, strict=True)
        ]
    else:
        poses = list(targets)
    return [X_WD @ X for X in poses]


def referee(robot, base_theta, q_path, targets) -> dict[str, dict[str, Any]]:
    """B*'s success criteria for a placement θ and joint path q, by Drake alone.

    Args:
        robot: a :class:`~drake_collab.Robot` (its base welded at the world origin).
        base_theta: the path's placement θ = (x [m], y [m], yaw [rad]) (a Placement or
            array): the path frame D in the world, X_WD = (Rz(yaw), (x, y, 0)).
        q_path: (N, n) joint positions [rad], one per waypoint.
        targets: the tool path in D: a Trajectory with quaternions (wxyz), or N
            RigidTransforms X_DT.

    Returns:
        criterion -> {"ok": bool, "worst": value, ...}: ``pose`` (worst |v_i| [m] and
        |ω_i| [rad] of B*'s log6 error, and the plain position error [m]), ``self``
        (smallest signed distance [m] between links ≥ 3 apart, capped at 0.5 m),
        ``ground`` (smallest height [m] of a non-base link's geometry above z = 0),
        ``step`` (largest |Δq| [rad]), ``limits`` (largest excursion past a limit
        [rad], 0 inside); and ``success``: all of them hold.
    """
    q = np.atleast_2d(np.asarray(q_path, dtype=float))
    X_WT = _targets_in_world(base_theta, targets)
    if len(X_WT) != len(q):
        raise InvalidInputError(f"{len(q)} postures for {len(X_WT)} targets")
    model = _model(robot)
    plant, sg = robot.plant, robot.scene_graph
    ee = robot.end_effector_frame
    worst_v = worst_w = worst_p = 0.0
    self_min = ground_min = math.inf
    port = sg.get_query_output_port()
    for k in range(len(q)):
        plant.SetPositions(model.plant_context, robot.full_positions(q[k]))
        X_WE = plant.CalcRelativeTransform(model.plant_context, plant.world_frame(), ee)
        err = log6(X_WT[k].inverse() @ X_WE)
        worst_v = max(worst_v, float(np.max(np.abs(err[:3]))))
        worst_w = max(worst_w, float(np.max(np.abs(err[3:]))))
        worst_p = max(worst_p, float(np.linalg.norm(X_WE.translation() - X_WT[k].translation())))
        query = port.Eval(model.sg_context)
        for pair in query.ComputeSignedDistancePairwiseClosestPoints(DISTANCE_CAP):
            self_min = min(self_min, float(pair.distance))
        for g, index in model.chain.items():
            if index == 0 or index in model.ground_exempt:
                continue
            z = _support_min_z(model.shapes[g], query.GetPoseInWorld(g), model.hulls[g])
            ground_min = min(ground_min, z)
    steps = float(np.max(np.abs(np.diff(q, axis=0)))) if len(q) > 1 else 0.0
    excursion = float(
        np.max(np.maximum(robot.lower_limits - q, q - robot.upper_limits).clip(min=0.0))
    )
    self_worst = min(self_min, DISTANCE_CAP)
    out: dict[str, dict[str, Any]] = {
        "pose": {
            "ok": worst_v <= POSE_TOL and RAD2METER * worst_w <= POSE_TOL,
            "worst": max(worst_v, RAD2METER * worst_w),
            "translation_m": worst_v,
            "rotation_rad": worst_w,
            "position_m": worst_p,
        },
        "self": {"ok": self_worst >= SAFE_DISTANCE, "worst": self_worst},
        "ground": {"ok": ground_min >= SAFE_DISTANCE, "worst": ground_min},
        "step": {"ok": steps <= MAX_STEP, "worst": steps},
        "limits": {"ok": excursion <= 1e-9, "worst": excursion},
    }
    out["success"] = {"ok": all(out[c]["ok"] for c in CRITERIA), "worst": None}
    return out


# --------------------------------------------------------------------------- the paths
@dataclass(frozen=True)
class BenchmarkPath:
    """One benchmark path: its generating joint path (base at the origin) and tool path."""

    robot: str
    length: int
    index: int
    q: np.ndarray  # (N, n) [rad]
    tool: Trajectory  # positions [m] and quaternions (w, x, y, z) of the end effector


def _feasible_at_origin(robot, q: np.ndarray) -> bool:
    """Self and ground criteria of one posture with the base at the origin."""
    checks = referee(robot, Placement(), q[None], [robot.end_effector_pose(q)])
    return bool(checks["self"]["ok"] and checks["ground"]["ok"])


def generate_path(
    robot, length: int, seed: int, *, max_tries: int = 200, name: str = ""
) -> BenchmarkPath:
    """A random joint path of ``length`` waypoints and its tool path (base at the origin).

    The first waypoint is uniform inside the limits; each next one adds a step uniform
    in [-0.2, 0.2] rad per joint, clipped to the limits (so |Δq| ≤ 0.2 rad). A waypoint
    the referee finds infeasible at the origin (self pair < 5 cm, a link < 5 cm above
    the floor) is drawn again (up to ``max_tries`` times; then the path starts over).
    Fixed ``seed``: the same path every time.
    """
    rng = np.random.default_rng(seed)
    lo, hi = robot.lower_limits, robot.upper_limits
    for _ in range(1000):
        q = []
        while len(q) < length:
            for _ in range(max_tries):
                if not q:
                    candidate = rng.uniform(lo, hi)
                else:
                    step = rng.uniform(-MAX_STEP, MAX_STEP, size=len(lo))
                    candidate = np.clip(q[-1] + step, lo, hi)
                if _feasible_at_origin(robot, candidate):
                    q.append(candidate)
                    break
            else:
                break  # stuck: start the path over
        if len(q) == length:
            qs = np.array(q)
            poses = [robot.end_effector_pose(qi) for qi in qs]
            positions = np.array([X.translation() for X in poses])
            quaternions = np.array([X.rotation().ToQuaternion().wxyz() for X in poses])
            tool = Trajectory(np.arange(length, dtype=float), positions, quaternions)
            return BenchmarkPath(name, length, seed, qs, tool)
    raise RuntimeError(f"no feasible {length}-waypoint path for {name} (seed {seed})")


def path_seed(base: int, robot_name: str, length: int, index: int) -> list[int]:
    """The fixed seed of a path (independent of the other robots, lengths and counts)."""
    return [base, zlib.crc32(robot_name.encode()), length, index]


def generate_paths(robot, name: str, length: int, count: int, seed: int = 0) -> list[BenchmarkPath]:
    return [
        generate_path(robot, length, path_seed(seed, name, length, i), name=name)  # type: ignore[arg-type]
        for i in range(count)
    ]


# --------------------------------------------------------------------------- our placement
CRITERIA_SETS = ("bstar", "shipped")


def bstar_scenario(restarts: int, seed: int) -> Scenario:
    """Our search set to aim at B*'s criteria, not the project's defaults.

    B* asks for joint limits only (no margin: its paths are drawn right up to the
    limits), a 5 cm self distance, ≈ 0.57° and 1 mm per log6 component (so 0.5° and
    0.8 mm here, a little inside); the smooth path IK keeps the redundant arm's
    self-motion along the path, which is what keeps its joint steps small.
    """
    ik = replace(
        placement_ik_config(),
        joint_margin=0.0,
        position_tolerance=0.8e-3,
        orientation_tolerance=math.radians(0.5),
        position_weight=1.0e6,
        orientation_weight=1.0e4,
    )
    return Scenario(
        robot=None,
        ik=ik,
        batch=BatchIkConfig(smoothness=0.1),
        clearance=ClearanceConfig(self_margin=SAFE_DISTANCE),
        requirements=RequirementsConfig(joint_margin=0.0, max_joint_step=MAX_STEP),
        restarts=restarts,
        seed=seed,
    )


def place(
    path: Trajectory, robot, seed: int, *, restarts: int = 4, criteria: str = "bstar"
) -> tuple[Placement, np.ndarray]:
    """Our placement θ of the tool path and the joint path q (N, n) there, by the
    robot-only ``optimize_placement(task: Trajectory, robot=...)``: with the project's
    shipped settings (``criteria="shipped"``) or set to B*'s criteria
    (:func:`bstar_scenario`)."""
    if criteria not in CRITERIA_SETS:
        raise ValueError(f"criteria must be one of {CRITERIA_SETS}, got {criteria!r}")
    with warnings.catch_warnings():
        # The search warns of unreached frames and unmet requirements; the referee judges.
        warnings.simplefilter("ignore", PlacementWarning)
        if criteria == "shipped":
            result = optimize_placement(path, robot=robot, restarts=restarts, seed=seed,
                                        progress=False)  # fmt: skip
        else:
            result = optimize_placement(path, robot=robot, scenario=bstar_scenario(restarts, seed),
                                        progress=False)  # fmt: skip
    return result.theta, np.asarray(result.q)


# --------------------------------------------------------------------------- the run
def summarize(records: list[dict]) -> dict[str, Any]:
    seconds = np.array([r["seconds"] for r in records])
    return {
        "paths": len(records),
        "success": float(np.mean([r["success"] for r in records])),
        "median_s": float(np.median(seconds)),
        "p90_s": float(np.percentile(seconds, 90)),
        "failures": {c: int(sum(not r[c] for r in records)) for c in CRITERIA},
    }


def _fmt(value: float | None, spec: str) -> str:
    return "n/r" if value is None else format(value, spec)


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 paths, lengths 2/8/64, 2 restarts")
    parser.add_argument("--paths", type=int, default=None, help="paths per robot and length")
    parser.add_argument("--lengths", type=int, nargs="*", default=None)
    parser.add_argument("--robots", nargs="*", default=None, help="names (default: all found)")
    parser.add_argument("--restarts", type=int, default=None, help="default 4 (--quick: 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--criteria", choices=CRITERIA_SETS, default="bstar",
        help="our search aimed at B*'s criteria (default) or with the shipped settings",
    )  # fmt: skip
    args = parser.parse_args(argv)
    count = args.paths or (2 if args.quick else 100)
    lengths = tuple(args.lengths or (QUICK_LENGTHS if args.quick else LENGTHS))
    restarts = args.restarts or (2 if args.quick else 4)
    robots = load_robots(args.robots)
    print(
        f"B* protocol: {count} paths x lengths {list(lengths)} x robots {list(robots)}, "
        f"{restarts} restarts, seed {args.seed}, criteria {args.criteria}; "
        f"load {os.getloadavg()[0]:.2f} "
        f"on {os.cpu_count()} CPUs"
    )
    table: dict[str, dict[str, Any]] = {}
    generation_s = 0.0
    start_all = time.perf_counter()
    for name, robot in robots.items():
        table[name] = {}
        for length in lengths:
            start = time.perf_counter()
            paths = generate_paths(robot, name, length, count, args.seed)
            generation_s += time.perf_counter() - start
            records = []
            for i, bp in enumerate(paths):
                t0 = time.perf_counter()
                theta, q = place(bp.tool, robot, seed=args.seed + i, restarts=restarts,
                                 criteria=args.criteria)  # fmt: skip
                seconds = time.perf_counter() - t0
                checks = referee(robot, theta, q, bp.tool)
                records.append(
                    {"seconds": seconds, "success": checks["success"]["ok"]}
                    | {c: checks[c]["ok"] for c in CRITERIA}
                )
            row = summarize(records)
            table[name][str(length)] = row
            print(
                f"  {name:12s} {length:3d} wp: success {100 * row['success']:5.1f} %  "
                f"median {row['median_s']:7.2f} s  p90 {row['p90_s']:7.2f} s  "
                f"failures {row['failures']}",
                flush=True,
            )
    total_s = time.perf_counter() - start_all
    print()
    print(f"{'robot':12s} {'wp':>3s} {'ours':>7s} {'median s':>9s} {'p90 s':>8s}   B* (reported)")
    for name, rows in table.items():
        for length, row in rows.items():
            bstar_s = BSTAR_SECONDS.get((name, int(length)))
            print(
                f"{name:12s} {length:>3s} {100 * row['success']:6.1f}% "
                f"{row['median_s']:9.2f} {row['p90_s']:8.2f}   "
                f"{100 * BSTAR_SUCCESS:.0f} %, {_fmt(bstar_s, '.2f')} s"
            )
    all_records = [row for rows in table.values() for row in rows.values()]
    overall = (
        sum(r["success"] * r["paths"] for r in all_records) / sum(r["paths"] for r in all_records)
        if all_records
        else float("nan")
    )
    per_criterion = {c: sum(r["failures"][c] for r in all_records) for c in CRITERIA}
    print(
        f"overall success {100 * overall:.1f} %; failures by criterion {per_criterion}; "
        f"path generation {generation_s:.1f} s, total {total_s:.1f} s"
    )
    figures = {
        "criteria": args.criteria,
        "paths": count,
        "lengths": list(lengths),
        "restarts": restarts,
        "overall_success": overall,
        "failures": per_criterion,
        "total_s": total_s,
        "table": table,
    }
    print(json.dumps(figures))
    return figures


if __name__ == "__main__":
    main()
