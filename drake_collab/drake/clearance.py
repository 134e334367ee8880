"""Clearances: how far the robot's links stay from its cell, from each other and from the partner.

The reported numbers, computed exactly with Drake's SceneGraph (collision filters
respected), per frame of a joint path q (N, n) [rad]:

- :func:`cell_clearance`: the smallest signed distance [m] between the robot's
  links and the cell's geometry (negative when they penetrate). The robot's
  diagram must hold the cell (``load_robot(..., cell=cell)``, or a user's
  diagram with both).
- :func:`self_clearance`: the smallest signed distance [m] between the robot's
  own links over the pairs its plant does not filter (Drake filters adjacent
  links and links welded together; the models filter pairs that always touch).
- :func:`human_clearance`: the smallest signed distance [m] between the robot's
  links and the human partner, modelled by :func:`partner_geometry` as a sphere
  around the wrist path and, when the demonstration carries them, capsules along
  the partner's body segments. The end effector and its tool are exempt in the
  frames where the partner's hand is inside the :class:`HandoverZone`.

How the partner is measured: the robot's diagram cannot take new geometry, so a
scratch ``SceneGraph`` is built once per call with a copy of every collision
geometry of the robot's links (one frame each, posed from the robot's own
``QueryObject`` at every frame) and the partner's spheres and capsules (one frame
each; a capsule's length follows its segment through ``SceneGraph.ChangeShape``
on the scratch context). Robot–robot and partner–partner pairs are filtered, so
``ComputeSignedDistancePairwiseClosestPoints`` returns exactly the robot–partner
pairs: the robot's real shapes (cylinders, boxes, ...) against the partner's,
with no approximation on either side.

The robot's links are the bodies its joints move, plus its base (the bodies
welded to the first joint's parent in that joint's model instance). The cell's
geometry is, by default, the :data:`~drake_collab.schema.cell.CELL_MODEL_NAME` model
instance when the plant has one, else every collision geometry that is not the
robot's.

The fast, differentiable approximation for the optimiser is
:mod:`drake_collab.batch.clearance`.

Units: m, rad; world frame W, z up.
"""

import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from pydrake.geometry import (
    Capsule,
    CollisionFilterDeclaration,
    FramePoseVector,
    GeometryFrame,
    GeometryId,
    GeometryInstance,
    GeometrySet,
    ProximityProperties,
    QueryObject,
    Role,
    SceneGraph,
    Sphere,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex, RigidBody

from drake_collab.drake.robot import Robot
from drake_collab.exceptions import InvalidInputError, RobotModelError, shown
from drake_collab.motion.segments import segment_key
from drake_collab.motion.trajectory import Trajectory
from drake_collab.schema.cell import CELL_MODEL_NAME
from drake_collab.schema.clearance import HandoverZone

__all__ = [
    "DEFAULT_SEGMENT_RADII",
    "PartnerGeometry",
    "SEGMENT_CHAINS",
    "cell_clearance",
    "cell_geometries",
    "check_postures",
    "exempt_bodies",
    "handover_frames",
    "human_clearance",
    "partner_bodies",
    "partner_geometry",
    "robot_bodies",
    "robot_geometries",
    "self_clearance",
]

# Default capsule radii [m] of the partner's body segments, by kind. Adult
# anthropometry (ANSUR II medians, rounded up by about a centimetre for clothing):
# upper-arm circumference ≈ 0.31 m (r ≈ 0.05), forearm ≈ 0.27 m (r ≈ 0.043), neck
# ≈ 0.38 m (r ≈ 0.06), head breadth ≈ 0.155 m and length ≈ 0.195 m (r ≈ 0.10),
# hand breadth ≈ 0.09 m. The trunk capsule (r = 0.15) covers the chest's depth
# (≈ 0.25 m) but not its full breadth (≈ 0.33 m): the clavicle and upper-arm
# capsules cover the shoulders' sides.
DEFAULT_SEGMENT_RADII: dict[str, float] = {
    "trunk": 0.15,
    "neck": 0.06,
    "head": 0.10,
    "clavicle": 0.06,
    "upper_arm": 0.055,
    "forearm": 0.045,
    "hand": 0.05,
}

# How far [m] the head and hand capsules reach beyond their segment's origin (the
# skull base, the wrist), along the direction from the parent segment (neck → head,
# forearm → hand): a segment's origin is its proximal joint, and nothing tracked
# lies beyond the head and the hands.
_EXTENSIONS: dict[str, float] = {"head": 0.10, "hand": 0.10}

# The partner's capsules: (proximal segment, distal segment or None, kind). Segment
# origins are their proximal joints (Motive's skeleton convention, also the KTH
# Handovers@RPL files'), so a capsule joins consecutive origins; None extends the
# segment beyond its origin by _EXTENSIONS[kind].
SEGMENT_CHAINS: tuple[tuple[str, str | None, str], ...] = (
    ("hip", "ab", "trunk"),
    ("ab", "chest", "trunk"),
    ("chest", "neck", "trunk"),
    ("neck", "head", "neck"),
    ("head", None, "head"),
    *(
        chain
        for side in "LR"
        for chain in (
            (f"{side}Shoulder", f"{side}UArm", "clavicle"),
            (f"{side}UArm", f"{side}FArm", "upper_arm"),
            (f"{side}FArm", f"{side}Hand", "forearm"),
            (f"{side}Hand", None, "hand"),
        )
    ),
)

_PARENT = {distal: proximal for proximal, distal, _ in SEGMENT_CHAINS if distal is not None}

# A capsule shorter than this [m] is registered at this length (Drake's Capsule
# needs a positive length): an error of half of it at most.
_MIN_CAPSULE_LENGTH = 1e-9


# --------------------------------------------------------------------------- inputs
def check_postures(robot: Robot, q: npt.ArrayLike) -> np.ndarray:
    """q as (N, n) finite joint positions [rad]; a single posture (n,) is one frame.

    Errors name the first non-finite frame.
    """
    arr = np.asarray(q, dtype=float)
    if arr.ndim == 1:
        arr = arr[None]
    n = robot.num_joints
    if arr.ndim != 2 or arr.shape[1] != n or arr.shape[0] == 0:
        raise InvalidInputError(
            f"q must have shape (N, {n}) or ({n},) [rad], one column per joint "
            f"({', '.join(robot.joint_names)}), got {np.shape(q)}"
        )
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if len(bad):
        raise InvalidInputError(f"q: frame {bad[0]} is not finite: {arr[bad[0]].tolist()}")
    return arr


def _positions(value: Trajectory | npt.ArrayLike, name: str, frames: int | None) -> np.ndarray:
    points = value.positions if isinstance(value, Trajectory) else value
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(
            f"{name} must be (N, 3) positions [m], got {shown(points)}"
        ) from None
    rows = "N" if frames is None else str(frames)
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise InvalidInputError(f"{name} must have shape ({rows}, 3) [m], got {arr.shape}")
    if frames is not None and arr.shape[0] != frames:
        raise InvalidInputError(
            f"{name} has {arr.shape[0]} frames, expected {frames} (one per frame of q)"
        )
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if len(bad):
        raise InvalidInputError(f"{name}: frame {bad[0]} is not finite: {arr[bad[0]].tolist()}")
    return arr


def _radius(value: float, name: str) -> float:
    try:
        radius = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a number [m], got {shown(value)}") from None
    if not math.isfinite(radius) or radius < 0:
        raise InvalidInputError(f"{name} must be finite and >= 0 [m], got {shown(value)}")
    return radius


# --------------------------------------------------------------------------- the robot
def robot_bodies(robot: Robot) -> list[RigidBody]:
    """The robot's links: the bodies its joints move, and its base.

    The base is the first joint's parent with the bodies welded to it that belong
    to that joint's model instance (so a cell welded to the world is not the robot's).
    """
    plant = robot.plant
    moved = plant.GetBodiesKinematicallyAffectedBy([j.index() for j in robot.joints])
    base = robot.joints[0].parent_body()
    instance = robot.joints[0].model_instance()
    world = plant.world_body().index()
    indices = {int(b) for b in moved}
    for body in plant.GetBodiesWeldedTo(base):
        if body.index() != world and body.model_instance() == instance:
            indices.add(int(body.index()))
    return [plant.get_body(BodyIndex(i)) for i in sorted(indices)]


def robot_geometries(robot: Robot) -> list[GeometryId]:
    """The collision (proximity) geometries of the robot's links (:func:`robot_bodies`)."""
    if robot.scene_graph is None:
        raise RobotModelError(
            f"robot '{robot.name}' has no SceneGraph, so no collision geometry: build it with "
            "load_robot(), or pass scene_graph= (and diagram=) to Robot.from_plant"
        )
    geometries = [
        g for body in robot_bodies(robot) for g in robot.plant.GetCollisionGeometriesForBody(body)
    ]
    if not geometries:
        raise RobotModelError(
            f"robot '{robot.name}' has no collision geometry on its links: its model needs "
            "<collision> elements (the shipped iiwa14 and lwr4 have them)"
        )
    return geometries


def _body_of(robot: Robot, geometry: GeometryId) -> int:
    """The index of the body a geometry is attached to."""
    assert robot.scene_graph is not None
    frame = robot.scene_graph.model_inspector().GetFrameId(geometry)
    return int(robot.plant.GetBodyFromFrameId(frame).index())


def cell_geometries(
    robot: Robot, cell_geometry: str | ModelInstanceIndex | Collection[GeometryId] | None = None
) -> list[GeometryId]:
    """The collision geometries that count as the cell.

    Args:
        robot: the robot, whose diagram holds the cell.
        cell_geometry: a model instance (its name or index) whose collision
            geometry is the cell; or the geometry ids themselves; None: the
            :data:`~drake_collab.schema.cell.CELL_MODEL_NAME` instance if the plant has
            one, else every collision geometry that is not the robot's.
    """
    ours = set(robot_geometries(robot))
    plant = robot.plant
    assert robot.scene_graph is not None  # robot_geometries checked it
    inspector = robot.scene_graph.model_inspector()
    every = list(inspector.GetAllGeometryIds(Role.kProximity))
    if cell_geometry is None and plant.HasModelInstanceNamed(CELL_MODEL_NAME):
        cell_geometry = CELL_MODEL_NAME
    if cell_geometry is None:
        found = [g for g in every if g not in ours]
        where = "the robot's diagram"
    elif isinstance(cell_geometry, (str, ModelInstanceIndex)):
        if isinstance(cell_geometry, str):
            if not plant.HasModelInstanceNamed(cell_geometry):
                raise InvalidInputError(
                    f"cell_geometry: the plant has no model instance '{cell_geometry}'"
                )
            instance = plant.GetModelInstanceByName(cell_geometry)
        else:
            instance = cell_geometry
        found = [
            g
            for b in plant.GetBodyIndices(instance)
            for g in plant.GetCollisionGeometriesForBody(plant.get_body(b))
        ]
        where = f"model instance '{plant.GetModelInstanceName(instance)}'"
    else:
        found = list(cell_geometry)
        known = set(every)
        unknown = [g for g in found if not isinstance(g, GeometryId) or g not in known]
        if unknown:
            raise InvalidInputError(
                f"cell_geometry: {unknown[0]!r} is not a collision geometry of the robot's scene "
                "graph"
            )
        mine = [inspector.GetName(g) for g in found if g in ours]
        if mine:
            raise InvalidInputError(f"cell_geometry holds the robot's own geometry: {mine}")
        where = "cell_geometry"
    if not found:
        raise InvalidInputError(
            f"no cell geometry in {where}: load the robot with load_robot(..., cell=cell) (or "
            "add the cell to your plant with cell.add_to_plant(plant)) before asking for the "
            "cell clearance"
        )
    return found


def exempt_link_frames(robot: Robot, exempt_links: int) -> list[str]:
    """The body frames of the arm's last ``exempt_links`` links (see ``ClearanceConfig``)."""
    joints = robot.joints[-exempt_links:] if exempt_links > 0 else []
    return [joint.child_body().body_frame().name() for joint in joints]


def exempt_bodies(robot: Robot, exempt_frames: Sequence[str] | None = None) -> set[int]:
    """Indices of the robot's bodies exempt inside the handover zone.

    Each named frame's body and the robot bodies welded to it (a tool welded to
    the flange). ``exempt_frames`` None: the end-effector frame's. ``()``: none.
    """
    plant = robot.plant
    if isinstance(exempt_frames, str):
        raise InvalidInputError(
            f"exempt_frames must be a sequence of frame names, got the string {exempt_frames!r}"
        )
    names = [robot.end_effector_frame.name()] if exempt_frames is None else list(exempt_frames)
    ours = {int(b.index()) for b in robot_bodies(robot)}
    exempt: set[int] = set()
    for name in names:
        if name == robot.end_effector_frame.name():
            frame = robot.end_effector_frame
        elif plant.HasFrameNamed(name):
            try:
                frame = plant.GetFrameByName(name)
            except RuntimeError as err:
                raise InvalidInputError(f"exempt_frames: {err}") from err
        else:
            raise InvalidInputError(
                f"exempt_frames: no frame '{name}' in the plant (the robot's bodies are "
                + ", ".join(b.name() for b in robot_bodies(robot))
                + ")"
            )
        welded = {int(b.index()) for b in plant.GetBodiesWeldedTo(frame.body())}
        if int(frame.body().index()) not in ours:
            raise InvalidInputError(f"exempt_frames: frame '{name}' is not on the robot's links")
        exempt |= welded & ours
    return exempt


# --------------------------------------------------------------------------- robot vs cell / self
class _PairMinimum(NamedTuple):
    cell: np.ndarray
    self: np.ndarray


def _pairwise_minimum(
    robot: Robot,
    q: np.ndarray,
    cell: set[GeometryId] | None,
    *,
    self_pairs: bool,
    only: Collection[tuple[str, str]] | None = None,
) -> _PairMinimum:
    ours = set(robot_geometries(robot))
    counted = None
    if only is not None:
        # The robot's own pairs to count, by the names of the two links' bodies.
        named = {frozenset(pair) for pair in only}
        body = {g: robot.plant.get_body(BodyIndex(_body_of(robot, g))).name() for g in ours}
        counted = {
            frozenset((a, b)) for a in ours for b in ours if frozenset((body[a], body[b])) in named
        }
    n_frames = q.shape[0]
    cell_min = np.full(n_frames, np.inf)
    self_min = np.full(n_frames, np.inf)
    for k in range(n_frames):
        query: QueryObject = robot.query_object(q[k])
        # Every unfiltered pair: the filters the plant declared are respected.
        for pair in query.ComputeSignedDistancePairwiseClosestPoints():
            a_ours, b_ours = pair.id_A in ours, pair.id_B in ours
            if a_ours and b_ours:
                if self_pairs and (counted is None or frozenset((pair.id_A, pair.id_B)) in counted):
                    self_min[k] = min(self_min[k], pair.distance)
            elif cell is not None and (
                (a_ours and pair.id_B in cell) or (b_ours and pair.id_A in cell)
            ):
                cell_min[k] = min(cell_min[k], pair.distance)
    return _PairMinimum(cell_min, self_min)


def cell_clearance(
    robot: Robot,
    q: npt.ArrayLike,
    *,
    cell_geometry: str | ModelInstanceIndex | Collection[GeometryId] | None = None,
) -> np.ndarray:
    """Per frame, the smallest signed distance [m] between the robot's links and the cell.

    Args:
        robot: a robot whose diagram holds the cell (``load_robot(..., cell=cell)``).
        q: joint positions (N, n) [rad] (a single posture (n,) is one frame).
        cell_geometry: which geometry is the cell (see :func:`cell_geometries`).

    Returns:
        (N,) [m], negative where a link penetrates the cell; inf where every
        robot–cell pair is filtered (e.g. only the base, welded to the world, is
        near the cell: Drake filters geometry welded together).
    """
    q = check_postures(robot, q)
    cell = set(cell_geometries(robot, cell_geometry))
    return _pairwise_minimum(robot, q, cell, self_pairs=False).cell


def self_clearance(
    robot: Robot, q: npt.ArrayLike, *, pairs: Collection[tuple[str, str]] | None = None
) -> np.ndarray:
    """Per frame, the smallest signed distance [m] between unfiltered pairs of robot links.

    Args:
        robot: the robot (its plant's collision filters say which pairs count).
        q: joint positions (N, n) [rad] (a single posture (n,) is one frame).
        pairs: only these pairs of links, by their bodies' names (e.g. the pairs the
            search checks, :attr:`ClearanceApproximation.self_pair_bodies`); None: every
            unfiltered pair.

    Returns:
        (N,) [m], negative where two links penetrate; inf if every pair is filtered
        or none is named.
    """
    q = check_postures(robot, q)
    return _pairwise_minimum(robot, q, None, self_pairs=True, only=pairs).self


# --------------------------------------------------------------------------- the partner
@dataclass(frozen=True, eq=False)
class PartnerGeometry:
    """The human partner as spheres and capsules in the world, per frame [m].

    Attributes:
        sphere_names: (S,) names (the wrist path is ``"hand"``).
        sphere_centers: (N, S, 3) [m].
        sphere_radii: (S,) [m].
        capsule_names: (C,) names, ``"<person>/<proximal>-<distal>"``.
        capsule_ends: (N, C, 2, 3) [m]: each capsule's segment end points.
        capsule_radii: (C,) [m].
        hand: (N, 3) [m]: the wrist path (for the handover zone).
    """

    sphere_names: tuple[str, ...]
    sphere_centers: np.ndarray
    sphere_radii: np.ndarray
    capsule_names: tuple[str, ...]
    capsule_ends: np.ndarray
    capsule_radii: np.ndarray
    hand: np.ndarray

    @property
    def num_frames(self) -> int:
        """N."""
        return int(self.hand.shape[0])


def partner_bodies(
    bodies: Mapping[str, Trajectory | npt.ArrayLike], person: str
) -> dict[str, Trajectory | npt.ArrayLike]:
    """The bodies named ``"<person>/..."`` (e.g. the taker's 13 segments of a KTH demo)."""
    selected = {k: v for k, v in bodies.items() if k.startswith(f"{person}/")}
    if not selected:
        people = sorted({k.rpartition("/")[0] for k in bodies if "/" in k})
        raise InvalidInputError(
            f"no body named '{person}/...' (the bodies' people are {people or 'none'})"
        )
    return selected


def _segment_radii(segment_radius: float | Mapping[str, float] | None) -> dict[str, float]:
    radii = dict(DEFAULT_SEGMENT_RADII)
    if segment_radius is None:
        return radii
    if isinstance(segment_radius, Mapping):
        unknown = sorted(set(segment_radius) - set(radii))
        if unknown:
            raise InvalidInputError(
                f"segment_radius: unknown segment kinds {unknown}; the kinds are {', '.join(radii)}"
            )
        for kind, value in segment_radius.items():
            radii[kind] = _radius(value, f"segment_radius[{kind!r}]")
        return radii
    value = _radius(segment_radius, "segment_radius")
    return dict.fromkeys(radii, value)


def partner_geometry(
    human: Trajectory | npt.ArrayLike,
    *,
    bodies: Mapping[str, Trajectory | npt.ArrayLike] | None = None,
    hand_radius: float = 0.06,
    segment_radius: float | Mapping[str, float] | None = None,
) -> PartnerGeometry:
    """The partner as a sphere around the wrist path and capsules along the body segments.

    Args:
        human: the partner's wrist path (the human part) in the world, a
            Trajectory or (N, 3) positions [m].
        bodies: the partner's tracked segments in the world, name → Trajectory or
            (N, 3) positions [m], on the same frames. Names are
            ``"<person>/<segment>"`` or ``"<segment>"``, the segment one of hip, ab,
            chest, neck, head, L/R Shoulder, UArm, FArm, Hand (aliases such as
            pelvis, RForearm, LeftUpperArm, RightHand, BVH's rShldr are understood,
            case and ``_`` ignored: :func:`~drake_collab.motion.segments.segment_key`).
            Other names (a baton, markers) are ignored. Capsules
            join consecutive segment origins (:data:`SEGMENT_CHAINS`): trunk
            hip–ab–chest–neck, neck–head, per arm shoulder–upper arm–forearm–hand,
            and the head and each hand extend 0.10 m beyond their origin along
            their parent's direction. A capsule needs both of its segments. Pass
            only the partner's segments (:func:`partner_bodies`): the other
            person is replaced by the robot.
        hand_radius: the wrist sphere's radius [m].
        segment_radius: the capsules' radius [m]: one number for all, or a
            mapping kind → radius overriding :data:`DEFAULT_SEGMENT_RADII`
            (kinds trunk, neck, head, clavicle, upper_arm, forearm, hand).
    """
    hand = _positions(human, "human", None)
    frames = hand.shape[0]
    radii = _segment_radii(segment_radius)
    people: dict[str, dict[str, np.ndarray]] = {}
    for name, value in (bodies or {}).items():
        key = segment_key(name)
        if key is None:
            continue
        person, segment = key
        if segment in people.setdefault(person, {}):
            raise InvalidInputError(f"bodies: two bodies are segment '{segment}' of '{person}'")
        people[person][segment] = _positions(value, f"bodies[{name!r}]", frames)
    names, ends, capsule_radii = [], [], []
    for person, segments in people.items():
        label = f"{person}/" if person else ""
        for proximal, distal, kind in SEGMENT_CHAINS:
            if proximal not in segments:
                continue
            start = segments[proximal]
            if distal is not None:
                if distal not in segments:
                    continue
                end = segments[distal]
                names.append(f"{label}{proximal}-{distal}")
            else:
                parent = _PARENT.get(proximal)
                if parent is None or parent not in segments:
                    continue
                direction = start - segments[parent]
                length = np.linalg.norm(direction, axis=1, keepdims=True)
                # Coincident origins give no direction: the capsule shrinks to a sphere.
                unit = np.divide(direction, length, out=np.zeros_like(direction), where=length > 0)
                end = start + _EXTENSIONS[kind] * unit
                names.append(f"{label}{proximal}-tip")
            ends.append(np.stack([start, end], axis=1))
            capsule_radii.append(radii[kind])
    return PartnerGeometry(
        sphere_names=("hand",),
        sphere_centers=hand[:, None, :].copy(),
        sphere_radii=np.array([_radius(hand_radius, "hand_radius")]),
        capsule_names=tuple(names),
        capsule_ends=np.stack(ends, axis=1) if ends else np.zeros((frames, 0, 2, 3)),
        capsule_radii=np.array(capsule_radii, dtype=float),
        hand=hand,
    )


def handover_frames(
    hand: npt.ArrayLike, end_effector: npt.ArrayLike, zone: HandoverZone
) -> tuple[np.ndarray, np.ndarray]:
    """The frames whose hand is inside the handover zone, and the zone's centre.

    Args:
        hand: the partner's wrist path (N, 3) [m] in the world.
        end_effector: the end effector's path (N, 3) [m] in the world (or what it
            tracks: the robot part of the demonstration).
        zone: the zone (its centre, when None, is the midpoint of hand and end
            effector at their closest frame).

    Returns:
        (N,) bool, True where the hand is within ``zone.radius`` of the centre;
        the centre (3,) [m].
    """
    zone.validate()
    hand = _positions(hand, "hand", None)
    ee = _positions(end_effector, "end_effector", hand.shape[0])
    gaps = np.linalg.norm(hand - ee, axis=1)
    k = int(np.argmin(gaps))
    if zone.center is None:
        center = 0.5 * (hand[k] + ee[k])
    else:
        center = np.asarray(zone.center, dtype=float)
    radius = max(0.25, 0.5 * float(gaps[k]) + 0.15) if zone.radius is None else zone.radius
    inside = np.linalg.norm(hand - center, axis=1) <= radius
    return inside, center


def _capsule_pose(a: np.ndarray, b: np.ndarray) -> tuple[RigidTransform, float]:
    """X_WG of a capsule (axis z) from a to b, and its length [m]."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    R = RotationMatrix.MakeFromOneVector(axis, 2) if length > 0 else RotationMatrix()
    return RigidTransform(R, 0.5 * (a + b)), max(length, _MIN_CAPSULE_LENGTH)


class _PartnerScene:
    """A scratch SceneGraph: copies of the robot's collision geometry and the partner's."""

    def __init__(self, robot: Robot, geometries: Sequence[GeometryId], partner: PartnerGeometry):
        assert robot.scene_graph is not None
        inspector = robot.scene_graph.model_inspector()
        scene = SceneGraph()
        self.scene = scene
        self.robot_source = scene.RegisterSource("drake_collab_clearance_robot")
        self.partner_source = scene.RegisterSource("drake_collab_clearance_partner")
        self.robot_geometries = list(geometries)
        self.robot_frames = []
        self.robot_copy: dict[GeometryId, GeometryId] = {}
        for g in self.robot_geometries:
            frame = scene.RegisterFrame(self.robot_source, GeometryFrame(f"robot_{g.get_value()}"))
            copy = scene.RegisterGeometry(
                self.robot_source,
                frame,
                GeometryInstance(
                    RigidTransform(), inspector.GetShape(g).Clone(), inspector.GetName(g)
                ),
            )
            scene.AssignRole(self.robot_source, copy, ProximityProperties())
            self.robot_frames.append(frame)
            self.robot_copy[copy] = g
        self.sphere_frames, self.capsule_frames, self.capsule_ids = [], [], []
        partner_ids = []
        for s, name in enumerate(partner.sphere_names):
            frame = scene.RegisterFrame(self.partner_source, GeometryFrame(f"sphere_{s}"))
            shape = Sphere(float(partner.sphere_radii[s]))
            g = scene.RegisterGeometry(
                self.partner_source, frame, GeometryInstance(RigidTransform(), shape, name)
            )
            scene.AssignRole(self.partner_source, g, ProximityProperties())
            self.sphere_frames.append(frame)
            partner_ids.append(g)
        for c, name in enumerate(partner.capsule_names):
            frame = scene.RegisterFrame(self.partner_source, GeometryFrame(f"capsule_{c}"))
            shape = Capsule(float(partner.capsule_radii[c]), 1.0)
            g = scene.RegisterGeometry(
                self.partner_source, frame, GeometryInstance(RigidTransform(), shape, name)
            )
            scene.AssignRole(self.partner_source, g, ProximityProperties())
            self.capsule_frames.append(frame)
            self.capsule_ids.append(g)
            partner_ids.append(g)
        # Only robot–partner pairs are wanted.
        self.filters = (
            CollisionFilterDeclaration()
            .ExcludeWithin(GeometrySet(list(self.robot_copy)))
            .ExcludeWithin(GeometrySet(partner_ids))
        )
        scene.collision_filter_manager().Apply(self.filters)
        self.partner = partner
        self.context = scene.CreateDefaultContext()

    def pairs(self, robot_query: QueryObject, k: int) -> list[tuple[GeometryId, float]]:
        """(robot geometry, signed distance [m]) of every robot–partner pair at frame k."""
        poses = FramePoseVector()
        for g, frame in zip(self.robot_geometries, self.robot_frames, strict=True):
            poses.set_value(frame, robot_query.GetPoseInWorld(g))
        self.scene.get_source_pose_port(self.robot_source).FixValue(self.context, poses)
        partner = FramePoseVector()
        for s, frame in enumerate(self.sphere_frames):
            partner.set_value(frame, RigidTransform(self.partner.sphere_centers[k, s]))
        for c, (frame, g) in enumerate(zip(self.capsule_frames, self.capsule_ids, strict=True)):
            a, b = self.partner.capsule_ends[k, c]
            X_WG, length = _capsule_pose(a, b)
            self.scene.ChangeShape(
                self.context,
                self.partner_source,
                g,
                Capsule(float(self.partner.capsule_radii[c]), length),
            )
            partner.set_value(frame, X_WG)
        if self.capsule_ids:
            # ChangeShape re-adds the geometry to the context's engine without its filters
            # (pydrake 1.51): declare them again, or partner–partner pairs are computed too.
            self.scene.collision_filter_manager(self.context).Apply(self.filters)
        self.scene.get_source_pose_port(self.partner_source).FixValue(self.context, partner)
        query = self.scene.get_query_output_port().Eval(self.context)
        out = []
        for pair in query.ComputeSignedDistancePairwiseClosestPoints():
            a, b = self.robot_copy.get(pair.id_A), self.robot_copy.get(pair.id_B)
            if (a is None) != (b is None):
                out.append((a if a is not None else b, pair.distance))
        return out


def human_clearance(
    robot: Robot,
    q: npt.ArrayLike,
    *,
    human: Trajectory | npt.ArrayLike,
    bodies: Mapping[str, Trajectory | npt.ArrayLike] | None = None,
    hand_radius: float = 0.06,
    segment_radius: float | Mapping[str, float] | None = None,
    handover_zone: HandoverZone | None = None,
    exempt_frames: Sequence[str] | None = None,
    in_zone: npt.ArrayLike | None = None,
) -> np.ndarray:
    """Per frame, the smallest signed distance [m] between the robot's links and the partner.

    Args:
        robot: the robot (its links' collision geometry is measured as is).
        q: joint positions (N, n) [rad] (a single posture (n,) is one frame).
        human: the partner's wrist path in the world, Trajectory or (N, 3) [m].
        bodies: the partner's body segments in the world (see :func:`partner_geometry`).
        hand_radius: the wrist sphere's radius [m].
        segment_radius: the segments' capsule radius [m], or kind → radius.
        handover_zone: where the end effector is exempt (default
            ``HandoverZone()``: 0.25 m around the closest approach of the hand and
            the end effector, whose path is the robot's forward kinematics of q).
        exempt_frames: frames whose bodies (and the robot bodies welded to them)
            are exempt in the zone's frames (None: the end-effector frame's; ``()``:
            no exemption).
        in_zone: (N,) bool, the frames in which they are exempt, instead of
            ``handover_zone`` (e.g. :func:`handover_frames` of the demonstration's
            two hands, so the exact and the batched clearance exempt the same frames).

    Returns:
        (N,) [m], negative where a link penetrates the partner; inf in a frame
        where every pair is exempt.
    """
    q = check_postures(robot, q)
    partner = partner_geometry(
        human, bodies=bodies, hand_radius=hand_radius, segment_radius=segment_radius
    )
    if partner.num_frames != q.shape[0]:
        raise InvalidInputError(
            f"human has {partner.num_frames} frames but q has {q.shape[0]}: one posture per frame"
        )
    zone = HandoverZone() if handover_zone is None else handover_zone
    exempt_ids = exempt_bodies(robot, exempt_frames)
    geometries = robot_geometries(robot)
    if in_zone is not None:
        mask = np.asarray(in_zone, dtype=bool)
        if mask.shape != (q.shape[0],):
            raise InvalidInputError(
                f"in_zone must be {q.shape[0]} booleans (one per frame), got shape {mask.shape}"
            )
    elif exempt_ids:
        ee = np.array([robot.end_effector_pose(qk).translation() for qk in q])
        mask = handover_frames(partner.hand, ee, zone)[0]
    else:
        mask = np.zeros(q.shape[0], dtype=bool)
    exempt_geometry = {g for g in geometries if _body_of(robot, g) in exempt_ids}
    scene = _PartnerScene(robot, geometries, partner)
    out = np.full(q.shape[0], np.inf)
    for k in range(q.shape[0]):
        query = robot.query_object(q[k])
        for g, distance in scene.pairs(query, k):
            if mask[k] and g in exempt_geometry:
                continue
            out[k] = min(out[k], distance)
    return out
