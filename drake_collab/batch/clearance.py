"""Fast, differentiable clearances for the optimiser: capsules, boxes and spheres in numpy.

:mod:`drake_collab.drake.clearance` reports exact clearances through Drake's SceneGraph,
one frame at a time. The optimiser needs them for hundreds of frames per
evaluation, with gradients, so this module approximates every shape by one it
can measure in closed form, batched over the frames:

- the robot's links as capsules, one covering each collision geometry
  (:func:`drake_collab.geometry.capsules.link_capsules`), posed by
  :meth:`~drake_collab.batch.chain.KinematicChain.link_frames`;
- the cell's boxes (tables, boxes, walls) as boxes, exactly; its spheres as
  spheres; a cylinder as the smaller (by volume) of its bounding box and its
  covering capsule (radius r, segment along its axis, caps beyond the flat ends):
  a pedestal becomes a box, a thin column a capsule. Each covers its shape;
- the partner as spheres and capsules (:class:`~drake_collab.drake.clearance.PartnerGeometry`).

Every approximation of a robot or cell shape covers it, so for robot–cell pairs
the approximate clearance is at most the exact one wherever they are apart
(tests check ``d_approx ≤ d_drake + 1e-6`` on random postures).

Distances (all signed, [m]): capsule–sphere and capsule–capsule through the
closest points of their segments; capsule–box as min over the capsule's segment
of the box's signed distance function, minus the radius. The box's signed
distance is convex, so the minimum along the segment is found by golden-section
search (:data:`GOLDEN_ITERATIONS` steps: the segment parameter to 1e-8), only for
the pairs that can matter (a Lipschitz lower bound prunes the others). Inside a
box this is the depth of the segment's deepest point: the exact signed distance
for a sphere, a stand-in for a capsule (Drake's penetration depth can differ by a
few centimetres; both are negative), piecewise linear in the pose, so its
gradient is a subgradient at the kinks.

Gradients are exact (envelope theorem: the closest points' parameters are
optimal, so only the points' motion counts): for a pair whose closest point c on
robot capsule k (on link i) has outward unit normal n, ∂d/∂q_j = n · (a_j ×
(c − o_j)) for revolute joints j ≤ i (a_j the world axis, o_j a point on it) and
n · a_j for prismatic ones. Where two shapes' closest points are not unique (a
segment parallel to a box face, crossing segments) the gradient is one valid
subgradient. The partner's geometry gets its gradient too (``d_dsphere_centers``,
``d_dcapsule_ends``), for a placement that moves the partner rather than the robot.

Self-collision: the robot's own capsule pairs that can collide
(:attr:`ClearanceApproximation.self_pairs`), capsule–capsule as above, with the
gradient of both capsules' motion. A pair is not checked when Drake's collision
filters filter it (bodies welded together, parent and child of a joint, the
model's own filter groups: the iiwa's links 5 and 7), when its links are fewer
than :data:`SELF_LINK_GAP` (3) joints apart (as B* checks), or when its capsules
overlap at the rest posture, at q = 0 or at every one of :data:`SELF_SAMPLES`
seeded postures (the approximation, not the robot, makes them touch). Pairs two
apart are left out because their covering capsules overlap where the shells do
not (iiwa14: base–link 2, link 1–link 3 and link 3–link 5 in half the postures)
while their shells cannot touch (a grid over the two joints between them keeps
Drake's distance above 2.7 mm on the iiwa14). Each checked pair's capsules cover
its shells, so its distance is at most Drake's (tests check
``d_approx ≤ d_drake + 1e-6``): a self-collision Drake sees on a checked pair is
seen here; on 5000 random iiwa14 postures none was missed and 1.3 % of the clear
ones were flagged (BUILD_NOTES, issue 19).
:func:`~drake_collab.drake.clearance.self_clearance` reports it exactly.

Units: m, rad; world frame W (the robot base), z up.
"""

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from pydrake.geometry import Box, Capsule, Cylinder, GeometryId, Shape, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex

from drake_collab.batch.chain import KinematicChain
from drake_collab.drake.clearance import (
    PartnerGeometry,
    cell_geometries,
    check_postures,
    exempt_bodies,
    handover_frames,
    robot_bodies,
    robot_geometries,
)
from drake_collab.drake.robot import Robot
from drake_collab.exceptions import InvalidInputError, shown
from drake_collab.geometry.capsules import LinkCapsules, link_capsules
from drake_collab.schema.cell import Cell
from drake_collab.schema.clearance import HandoverZone

__all__ = [
    "GOLDEN_ITERATIONS",
    "SELF_LINK_GAP",
    "SELF_SAMPLES",
    "SELF_SEED",
    "Clearance",
    "ClearanceApproximation",
    "HumanClearance",
    "Obstacles",
    "Penalty",
    "clearance_penalty",
    "robot_capsules",
]

GOLDEN_ITERATIONS = 40
"""Golden-section steps for capsule–box distances: 0.618⁴⁰ ≈ 4e-9 of the segment."""

SELF_LINK_GAP = 3
"""Self pairs on links fewer than this many joints apart are not checked (B*'s rule)."""

SELF_SAMPLES = 2000
"""Postures sampled to find the self pairs whose capsules always overlap."""

SELF_SEED = 0
"""The seed of those postures (the choice of pairs is the same on every run)."""

_TINY = 1e-12


# --------------------------------------------------------------------------- capsules
def robot_capsules(robot: Robot) -> LinkCapsules:
    """The capsules of the robot's links (:func:`~drake_collab.geometry.capsules.link_capsules`)."""
    robot_geometries(robot)  # a clear error without a scene graph or collision geometry
    assert robot.scene_graph is not None
    capsules = link_capsules(robot.plant, robot.scene_graph)
    return capsules.for_bodies(int(b.index()) for b in robot_bodies(robot))


# --------------------------------------------------------------------------- obstacles
@dataclass(frozen=True, eq=False)
class Obstacles:
    """Static geometry in the world: boxes, capsules and spheres [m].

    Attributes:
        box_names, box_centers (B, 3), box_rotations (B, 3, 3) R_WG, box_half_sizes (B, 3).
        capsule_names, capsule_ends (C, 2, 3), capsule_radii (C,).
        sphere_names, sphere_centers (S, 3), sphere_radii (S,).
    """

    box_names: tuple[str, ...]
    box_centers: np.ndarray
    box_rotations: np.ndarray
    box_half_sizes: np.ndarray
    capsule_names: tuple[str, ...]
    capsule_ends: np.ndarray
    capsule_radii: np.ndarray
    sphere_names: tuple[str, ...]
    sphere_centers: np.ndarray
    sphere_radii: np.ndarray

    @property
    def count(self) -> int:
        """The number of obstacles."""
        return len(self.box_names) + len(self.capsule_names) + len(self.sphere_names)

    @classmethod
    def from_shapes(cls, shapes: Sequence[tuple[str, Shape, RigidTransform]]) -> "Obstacles":
        """Obstacles from (name, Drake shape, X_WG) triples: Box, Cylinder, Sphere, Capsule."""
        boxes: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = []
        capsules: list[tuple[str, np.ndarray, float]] = []
        spheres: list[tuple[str, np.ndarray, float]] = []
        for name, shape, X_WG in shapes:
            center, R = X_WG.translation(), X_WG.rotation().matrix()
            if isinstance(shape, Box):
                half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
                boxes.append((name, center, R, half))
            elif isinstance(shape, Sphere):
                spheres.append((name, center, shape.radius()))
            elif isinstance(shape, (Cylinder, Capsule)):
                r, L = shape.radius(), shape.length()
                ends = np.array([center - 0.5 * L * R[:, 2], center + 0.5 * L * R[:, 2]])
                capsule_volume = math.pi * r * r * L + 4.0 / 3.0 * math.pi * r**3
                if isinstance(shape, Cylinder) and 4.0 * r * r * L < capsule_volume:
                    boxes.append((name, center, R, np.array([r, r, 0.5 * L])))
                else:
                    capsules.append((name, ends, r))
            else:
                raise InvalidInputError(
                    f"obstacle '{name}' is a {type(shape).__name__}; the approximation supports "
                    "Box, Cylinder, Capsule and Sphere"
                )
        return cls(
            box_names=tuple(b[0] for b in boxes),
            box_centers=np.array([b[1] for b in boxes]).reshape(-1, 3),
            box_rotations=np.array([b[2] for b in boxes]).reshape(-1, 3, 3),
            box_half_sizes=np.array([b[3] for b in boxes]).reshape(-1, 3),
            capsule_names=tuple(c[0] for c in capsules),
            capsule_ends=np.array([c[1] for c in capsules]).reshape(-1, 2, 3),
            capsule_radii=np.array([c[2] for c in capsules], dtype=float),
            sphere_names=tuple(s[0] for s in spheres),
            sphere_centers=np.array([s[1] for s in spheres]).reshape(-1, 3),
            sphere_radii=np.array([s[2] for s in spheres], dtype=float),
        )

    @classmethod
    def from_cell(cls, cell: Cell) -> "Obstacles":
        """A cell's tables, boxes, walls, pedestal, cylinders and spheres."""
        return cls.from_shapes([(s.name, s.shape, s.X_WG) for s in cell.shapes()])

    @classmethod
    def from_robot(
        cls,
        robot: Robot,
        *,
        cell_geometry: str | ModelInstanceIndex | Collection[GeometryId] | None = None,
    ) -> "Obstacles":
        """The cell geometry in the robot's scene graph, posed as it is now.

        ``cell_geometry`` picks it as in :func:`~drake_collab.drake.clearance.cell_geometries`.
        """
        geometries = cell_geometries(robot, cell_geometry)
        assert robot.scene_graph is not None
        inspector = robot.scene_graph.model_inspector()
        query = robot.query_object()
        return cls.from_shapes(
            [
                (inspector.GetName(g), inspector.GetShape(g), query.GetPoseInWorld(g))
                for g in geometries
            ]
        )


# --------------------------------------------------------------------------- distance kernels
def _unit(
    v: np.ndarray, fallback: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """v / |v| along the last axis, and |v|; where |v| is 0, ``fallback(mask)`` (M, 3)."""
    length = np.sqrt(np.einsum("...i,...i->...", v, v))
    ok = length > _TINY
    unit = v / np.where(ok, length, 1.0)[..., None]
    if not ok.all():
        unit[~ok] = fallback(~ok)
    return unit, length


def _perpendicular(d: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of d (M, 3) (z where d is 0)."""
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    return _unit(np.cross(d, helper), lambda bad: np.tile([0.0, 0.0, 1.0], (bad.sum(), 1)))[0]


def segment_point(
    A: np.ndarray, B: np.ndarray, P: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distance from segments A→B to points P (broadcast, (..., 3)): (dist, s, n).

    s ∈ [0, 1] is the closest point's parameter on the segment, n the unit
    vector from P to it.
    """
    d = B - A
    dd = np.einsum("...i,...i->...", d, d)
    s = np.clip(np.einsum("...i,...i->...", P - A, d) / np.where(dd > _TINY, dd, 1.0), 0.0, 1.0)
    s = np.where(dd > _TINY, s, 0.0)
    v = A + s[..., None] * d - P
    n, dist = _unit(v, lambda bad: _perpendicular(np.broadcast_to(d, v.shape)[bad]))
    return dist, s, n


def segment_segment(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Distance between segments A→B and C→D (broadcast, (..., 3)): (dist, s, t, n).

    s, t ∈ [0, 1] are the closest points' parameters, n the unit vector from the
    point on C→D to the point on A→B (Ericson, Real-Time Collision Detection §5.1.9).
    """
    d1, d2, r = B - A, D - C, A - C
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    a_ok, e_ok = a > _TINY, e > _TINY
    a_safe, e_safe = np.where(a_ok, a, 1.0), np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    general = denom > _TINY * np.maximum(a * e, _TINY)
    s = np.where(general, np.clip((b * f - c * e) / np.where(general, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e_safe
    s = np.where(t < 0.0, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(t > 1.0, np.clip((b - c) / a_safe, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments (points).
    s = np.where(a_ok & ~e_ok, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(a_ok & ~e_ok, 0.0, t)
    t = np.where(~a_ok & e_ok, np.clip(f / e_safe, 0.0, 1.0), t)
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~a_ok & ~e_ok, 0.0, t)
    v = (A + s[..., None] * d1) - (C + t[..., None] * d2)

    def crossing(bad: np.ndarray) -> np.ndarray:
        # Touching segments: their common normal d1 × d2 separates them best.
        u1, u2 = np.broadcast_to(d1, v.shape)[bad], np.broadcast_to(d2, v.shape)[bad]
        return _unit(np.cross(u1, u2), lambda parallel: _perpendicular(u1[parallel]))[0]

    n, dist = _unit(v, crossing)
    return dist, s, t, n


def _box_sdf(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Signed distance [m] of local points p (..., 3) to boxes of half sizes (..., 3)."""
    q = np.abs(p) - half
    excess = np.maximum(q, 0.0)
    outside = np.sqrt(np.einsum("...i,...i->...", excess, excess))
    return outside + np.minimum(q.max(axis=-1), 0.0)


def _box_sdf_gradient(p: np.ndarray, half: np.ndarray) -> np.ndarray:
    """The box SDF's unit gradient at local points p (outward normal of the nearest face inside)."""
    q = np.abs(p) - half
    sign = np.where(p < 0.0, -1.0, 1.0)
    outside = np.maximum(q, 0.0)
    norm = np.linalg.norm(outside, axis=-1, keepdims=True)
    face = np.eye(3)[np.argmax(q, axis=-1)]
    return sign * np.where(norm > _TINY, outside / np.where(norm > _TINY, norm, 1.0), face)


def _deepest_on_segment(
    a: np.ndarray, u: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """min over s ∈ [0, 1] of the box SDF at a + s u (local, (..., 3)): (value, s).

    The SDF of a convex set is convex, so golden-section search brackets the minimum.
    """
    ratio = 0.5 * (math.sqrt(5.0) - 1.0)
    lo, hi = np.zeros(a.shape[:-1]), np.ones(a.shape[:-1])
    x1, x2 = hi - ratio, lo + ratio
    f1 = _box_sdf(a + x1[..., None] * u, half)
    f2 = _box_sdf(a + x2[..., None] * u, half)
    for _ in range(GOLDEN_ITERATIONS):
        left = f1 <= f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        new_x = np.where(left, hi - ratio * (hi - lo), lo + ratio * (hi - lo))
        f_new = _box_sdf(a + new_x[..., None] * u, half)
        x2, f2, x1, f1 = (
            np.where(left, x1, new_x),
            np.where(left, f1, f_new),
            np.where(left, new_x, x2),
            np.where(left, f_new, f2),
        )
    s = 0.5 * (lo + hi)
    f = _box_sdf(a + s[..., None] * u, half)
    # The ends (a minimum at an end is approached, never reached, by the search).
    for end in (0.0, 1.0):
        f_end = _box_sdf(a + end * u, half)
        better = f_end < f
        s, f = np.where(better, end, s), np.where(better, f_end, f)
    return f, s


def segment_box(
    A: np.ndarray, B: np.ndarray, center: np.ndarray, R_WG: np.ndarray, half: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Signed distance between segments A→B and boxes (broadcast): (sd, s, n).

    sd = min over the segment of the box's signed distance [m], s its point's
    parameter, n the box SDF's unit gradient there (world).
    """
    a = np.einsum("...ji,...j->...i", R_WG, A - center)
    u = np.einsum("...ji,...j->...i", R_WG, B - A)
    a, u, half = np.broadcast_arrays(a, u, half)
    f, s = _deepest_on_segment(a, u, half)
    n_local = _box_sdf_gradient(a + s[..., None] * u, half)
    R_WG = np.broadcast_to(R_WG, (*n_local.shape, 3))
    n = np.einsum("...ij,...j->...i", R_WG, n_local)
    return f, s, n


# --------------------------------------------------------------------------- results
class Clearance(NamedTuple):
    """Per-frame clearance [m] and its gradient with respect to q (N, n) [m/rad]."""

    distance: np.ndarray
    d_dq: np.ndarray


class HumanClearance(NamedTuple):
    """Per-frame human clearance [m] and its gradients.

    ``d_dq`` (N, n) [m/rad]; ``d_dsphere_centers`` (N, S, 3) and
    ``d_dcapsule_ends`` (N, C, 2, 3) [m/m] with respect to the partner's geometry.
    """

    distance: np.ndarray
    d_dq: np.ndarray
    d_dsphere_centers: np.ndarray
    d_dcapsule_ends: np.ndarray


class Penalty(NamedTuple):
    """A clearance penalty [m²] and its gradients (see :meth:`ClearanceApproximation.penalty`)."""

    value: float
    d_dq: np.ndarray
    d_dsphere_centers: np.ndarray
    d_dcapsule_ends: np.ndarray


class _Pairs(NamedTuple):
    """Robot-capsule pairs at N frames: P pairs."""

    distance: np.ndarray  # (N, P) [m]
    point: np.ndarray  # (N, P, 3): the closest point on the robot capsule's segment
    normal: np.ndarray  # (N, P, 3): unit, along which d grows as the robot point moves
    link: np.ndarray  # (P,) the chain link the robot capsule is on (-1: fixed)
    sphere: np.ndarray  # (P,) partner sphere index or -1
    capsule: np.ndarray  # (P,) partner capsule index or -1
    t: np.ndarray  # (N, P) partner capsule parameter (0 elsewhere)
    valid: np.ndarray  # (N, P) bool: the pair counts in this frame


def _concat(parts: Sequence[_Pairs], frames: int) -> _Pairs:
    if not parts:
        z = np.zeros((frames, 0))
        i = np.zeros(0, dtype=int)
        return _Pairs(z, np.zeros((frames, 0, 3)), np.zeros((frames, 0, 3)), i, i, i, z,
                      np.zeros((frames, 0), dtype=bool))  # fmt: skip
    fields = zip(*parts, strict=True)
    return _Pairs(*(np.concatenate(f, axis=1 if f[0].ndim > 1 else 0) for f in fields))


def _check_smoothing(smoothing: float | None) -> None:
    if smoothing is not None and not (
        isinstance(smoothing, (int, float)) and math.isfinite(smoothing) and smoothing > 0
    ):
        raise InvalidInputError(f"smoothing must be a positive length [m], got {shown(smoothing)}")


# --------------------------------------------------------------------------- the model
class ClearanceApproximation:
    """The robot as capsules on its kinematic chain, against obstacles and a partner.

    Build once per robot (and cell); evaluate for batches of postures q (N, n) [rad].

    Args:
        robot: the robot.
        chain: its :class:`KinematicChain` (default: read from the robot).
        capsules: the links' capsules (:class:`~drake_collab.geometry.capsules.LinkCapsules`;
            default: :func:`robot_capsules`, one covering each collision geometry).
        obstacles: the cell (default: the cell geometry of the robot's scene graph
            when it has some, else none; or give :meth:`Obstacles.from_cell`).
        exempt_frames: frames whose bodies (and the robot bodies welded to them)
            are exempt from the human clearance in the handover zone (None: the
            end-effector frame's; ``()``: none).

        self_link_gap: self pairs on links fewer than this many joints apart are
            not checked (default :data:`SELF_LINK_GAP`, 3; 2 checks pairs two apart
            too, 1 only filters what Drake filters and what always touches).

    Attributes:
        capsules: the LinkCapsules used; capsule_links (K,): the chain link each is
            on (the child of joint i; −1 for the fixed base); exempt (K,) bool; obstacles.
        self_pairs: (P, 2) int, the capsule pairs (a < b) checked for self-collision.
        self_filtered: {(a, b): reason} for every other pair: ``"drake"`` (the scene
            graph filters it), ``"chain"`` (fewer than ``self_link_gap`` joints
            apart), ``"rest"``, ``"zero"`` or ``"always"`` (the capsules overlap at
            the rest posture, at q = 0, at every sampled posture).
    """

    def __init__(
        self,
        robot: Robot,
        *,
        chain: KinematicChain | None = None,
        capsules: LinkCapsules | None = None,
        obstacles: Obstacles | None = None,
        exempt_frames: Sequence[str] | None = None,
        self_link_gap: int = SELF_LINK_GAP,
    ) -> None:
        self.robot = robot
        self.chain = KinematicChain.from_robot(robot) if chain is None else chain
        if self.chain.num_joints != robot.num_joints:
            raise InvalidInputError(
                f"chain has {self.chain.num_joints} joints, robot '{robot.name}' has "
                f"{robot.num_joints}"
            )
        capsules = robot_capsules(robot) if capsules is None else capsules
        if not isinstance(capsules, LinkCapsules):
            raise InvalidInputError(
                f"capsules must be a LinkCapsules (drake_collab.geometry.capsules), got "
                f"{type(capsules).__name__}"
            )
        if len(capsules) == 0:
            raise InvalidInputError("capsules: the approximation needs at least one capsule")
        if obstacles is None:
            try:
                obstacles = Obstacles.from_robot(robot)
            except InvalidInputError:
                obstacles = Obstacles.from_shapes([])
        self.obstacles = obstacles
        self.capsules = capsules
        plant, context = robot.plant, robot.plant.CreateDefaultContext()
        context.SetTimeStateAndParametersFrom(robot.context)
        q_full = plant.GetPositions(context).copy()
        q_full[robot.position_indices] = robot.rest_posture
        plant.SetPositions(context, q_full)
        ours = {int(b.index()) for b in robot_bodies(robot)}
        moved_by = [
            {int(b) for b in plant.GetBodiesKinematicallyAffectedBy([j.index()])}
            for j in robot.joints
        ]
        exempt = exempt_bodies(robot, exempt_frames)
        links, p_MA, p_MB = [], [], []
        for k, body_index in enumerate(int(b) for b in capsules.body_index):
            if body_index not in ours:
                raise InvalidInputError(
                    f"capsules[{k}] ('{capsules.geometry_names[k]}'): body "
                    f"'{capsules.body_names[k]}' is not one of the robot's links"
                )
            # The capsule in the frame M_i of the last robot joint i that moves its body.
            link = max((i for i, moved in enumerate(moved_by) if body_index in moved), default=-1)
            X_WB = plant.get_body(BodyIndex(body_index)).EvalPoseInWorld(context)
            X_MB = (
                X_WB
                if link < 0
                else robot.joints[link].frame_on_child().CalcPoseInWorld(context).inverse() @ X_WB
            )
            links.append(link)
            p_MA.append(X_MB.multiply(capsules.p_BA[k]))
            p_MB.append(X_MB.multiply(capsules.p_BB[k]))
        self.capsule_names = capsules.geometry_names
        self.capsule_links = np.array(links, dtype=int)
        self._p_MA = np.array(p_MA)
        self._p_MB = np.array(p_MB)
        self.capsule_radii = np.asarray(capsules.radius, dtype=float)
        self.exempt = np.array([int(b) in exempt for b in capsules.body_index], dtype=bool)
        self._moving = self.capsule_links >= 0
        self.self_pairs, self.self_filtered = self._choose_self_pairs(self_link_gap)

    # ------------------------------------------------------------------ self pairs
    def _choose_self_pairs(self, link_gap: int) -> tuple[np.ndarray, dict[tuple[int, int], str]]:
        """The capsule pairs (P, 2) checked for self-collision, and why each other pair is not.

        A pair (a, b), a < b, is filtered (in this order of reasons):

        - ``"drake"``: the robot's scene graph filters the two geometries (bodies
          welded together, parent and child of a joint, the model's own filter
          groups); for capsules without a registered geometry, the same rule on
          their bodies;
        - ``"chain"``: their links are fewer than ``link_gap`` joints apart;
        - ``"rest"`` / ``"zero"``: the two capsules overlap at the rest posture /
          at q = 0 (clipped to the limits): the approximation, not the robot,
          makes them touch (a posture the arm is designed to hold);
        - ``"always"``: the two capsules overlap at every one of
          :data:`SELF_SAMPLES` postures drawn (seed :data:`SELF_SEED`) within
          the joint limits.
        """
        if not (isinstance(link_gap, int) and not isinstance(link_gap, bool) and link_gap >= 1):
            raise InvalidInputError(f"self_link_gap must be an integer >= 1, got {shown(link_gap)}")
        robot, K = self.robot, len(self.capsules)
        plant = robot.plant
        inspector = None if robot.scene_graph is None else robot.scene_graph.model_inspector()
        welded = {
            int(b): {int(w.index()) for w in plant.GetBodiesWeldedTo(plant.get_body(BodyIndex(b)))}
            for b in set(int(b) for b in self.capsules.body_index)
        }
        joined = {
            frozenset((int(j.parent_body().index()), int(j.child_body().index())))
            for j in (plant.get_joint(i) for i in plant.GetJointIndices())
        }

        def drake_filters(a: int, b: int) -> bool:
            if inspector is not None:
                try:
                    return bool(
                        inspector.CollisionFiltered(
                            self.capsules.geometry_ids[a], self.capsules.geometry_ids[b]
                        )
                    )
                except RuntimeError:  # not a registered proximity geometry: the body rule
                    pass
            body_a, body_b = int(self.capsules.body_index[a]), int(self.capsules.body_index[b])
            return body_b in welded[body_a] or frozenset((body_a, body_b)) in joined

        reasons: dict[tuple[int, int], str] = {}
        candidates = []
        for a in range(K):
            for b in range(a + 1, K):
                if drake_filters(a, b):
                    reasons[a, b] = "drake"
                elif abs(int(self.capsule_links[a]) - int(self.capsule_links[b])) < link_gap:
                    reasons[a, b] = "chain"
                else:
                    candidates.append((a, b))
        pairs = np.array(candidates, dtype=int).reshape(-1, 2)
        if len(pairs):
            lo, hi = self.chain.lower_limits, self.chain.upper_limits
            finite_lo = np.where(np.isfinite(lo), lo, -np.pi)
            finite_hi = np.where(np.isfinite(hi), hi, np.pi)
            sample = np.random.default_rng(SELF_SEED).uniform(
                finite_lo, finite_hi, size=(SELF_SAMPLES, self.chain.num_joints)
            )
            q = np.vstack([self.chain.rest_posture, np.clip(0.0, lo, hi), sample])
            d = self._self_distance(pairs, *self._ends(*self.chain.link_frames(q)[:2]))[0]
            rest, zero = d[0] < 0.0, d[1] < 0.0
            always = np.all(d[2:] < 0.0, axis=0)
            for j, (a, b) in enumerate(pairs):
                if rest[j] or zero[j] or always[j]:
                    reasons[int(a), int(b)] = "rest" if rest[j] else "zero" if zero[j] else "always"
            pairs = pairs[~(rest | zero | always)]
        return pairs, reasons

    def _self_distance(
        self, pairs: np.ndarray, A: np.ndarray, B: np.ndarray
    ) -> tuple[np.ndarray, _Pairs]:
        """Capsule–capsule distances (N, P) [m] of ``pairs`` (P, 2), and both sides as _Pairs.

        The _Pairs hold 2P entries: first each pair's point on capsule a (normal
        n, from b to a), then its point on capsule b (normal −n): d grows as
        either point moves away from the other.
        """
        a, b = pairs[:, 0], pairs[:, 1]
        r = self.capsule_radii
        dist, s, t, n = segment_segment(A[:, a], B[:, a], A[:, b], B[:, b])
        d = dist - r[a] - r[b]
        frames, P = d.shape
        point_a = A[:, a] + s[..., None] * (B[:, a] - A[:, a])
        point_b = A[:, b] + t[..., None] * (B[:, b] - A[:, b])
        none = np.full(2 * P, -1)
        sides = _Pairs(
            np.concatenate([d, d], axis=1),
            np.concatenate([point_a, point_b], axis=1),
            np.concatenate([n, -n], axis=1),
            np.concatenate([self.capsule_links[a], self.capsule_links[b]]),
            none,
            none,
            np.zeros((frames, 2 * P)),
            np.ones((frames, 2 * P), dtype=bool),
        )
        return d, sides

    def _self_penalty(
        self, A: np.ndarray, B: np.ndarray, axes: np.ndarray, origins: np.ndarray, margin: float
    ) -> tuple[float, np.ndarray]:
        """Σ max(0, margin − d)² over the self pairs and frames [m²], and its d/dq (N, n).

        Only the (frame, pair) entries whose lower bound (the distance of the
        segments' midpoints less their half lengths and the radii) is below the
        margin are measured; the others add nothing. The few that count add
        their gradient joint by joint (most frames of a planned motion have none).
        """
        frames, n = axes.shape[:2]
        d_dq = np.zeros((frames, n))
        if not len(self.self_pairs):
            return 0.0, d_dq
        a, b = self.self_pairs[:, 0], self.self_pairs[:, 1]
        r = self.capsule_radii
        half = 0.5 * (B - A)
        middle = A + half
        reach = np.sqrt(np.einsum("nki,nki->nk", half, half)) + r  # (N, K)
        gap = middle[:, a] - middle[:, b]
        lower = np.sqrt(np.einsum("npi,npi->np", gap, gap)) - reach[:, a] - reach[:, b]
        f, j = np.nonzero(lower < margin)
        if not f.size:
            return 0.0, d_dq
        ka, kb = a[j], b[j]
        dist, s, t, normal = segment_segment(A[f, ka], B[f, ka], A[f, kb], B[f, kb])
        short = np.maximum(margin - (dist - r[ka] - r[kb]), 0.0)
        weight = -2.0 * short
        point_a = A[f, ka] + s[:, None] * (B[f, ka] - A[f, ka])
        point_b = A[f, kb] + t[:, None] * (B[f, kb] - A[f, kb])
        for link, point, sign in ((ka, point_a, 1.0), (kb, point_b, -1.0)):
            self._add_d_dq(d_dq, f, self.capsule_links[link], point, sign * weight, normal, axes,
                           origins)  # fmt: skip
        return float(np.sum(short**2)), d_dq

    def _add_d_dq(
        self,
        d_dq: np.ndarray,
        frame: np.ndarray,
        link: np.ndarray,
        point: np.ndarray,
        weight: np.ndarray,
        normal: np.ndarray,
        axes: np.ndarray,
        origins: np.ndarray,
    ) -> None:
        """d_dq[frame] += weight ∂d/∂q for entries (E,) on ``link``, at ``point``, along ``normal``.

        Joint j moves every link i ≥ j: revolute n · (a_j × (c − o_j)), prismatic n · a_j.
        """
        keep = (link >= 0) & (weight != 0.0)
        if not keep.any():
            return
        frame, link = frame[keep], link[keep]
        force = weight[keep, None] * normal[keep]  # (E, 3)
        a, o = axes[frame], origins[frame]  # (E, n, 3)
        revolute = np.einsum("eji,eji->ej", a, np.cross(point[keep, None] - o, force[:, None]))
        prismatic = np.einsum("eji,ei->ej", a, force)
        moved = np.arange(d_dq.shape[1])[None, :] <= link[:, None]  # joint j moves links >= j
        contribution = np.where(self.chain.revolute[None, :], revolute, prismatic)
        np.add.at(d_dq, frame, np.where(moved, contribution, 0.0))

    # ------------------------------------------------------------------ kinematics
    def capsule_ends(self, q: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """The capsules' end points in the world at q (N, n): A, B (N, K, 3) [m]."""
        q = check_postures(self.robot, q)
        R, p, _, _ = self.chain.link_frames(q)
        return self._ends(R, p)

    def _ends(self, R: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        link = np.maximum(self.capsule_links, 0)
        R_k, p_k = R[:, link], p[:, link]  # (N, K, 3, 3), (N, K, 3)
        A = np.einsum("nkij,kj->nki", R_k, self._p_MA) + p_k
        B = np.einsum("nkij,kj->nki", R_k, self._p_MB) + p_k
        fixed = ~self._moving
        A[:, fixed], B[:, fixed] = self._p_MA[fixed], self._p_MB[fixed]
        return A, B

    # ------------------------------------------------------------------ pairs
    def _cell_pairs(
        self, A: np.ndarray, B: np.ndarray, *, below: float | None = None, slack: float = 0.0
    ) -> _Pairs:
        """Moving robot capsules × obstacles (the fixed base is filtered, as Drake does).

        Capsule–box pairs are measured exactly only where they can matter: where a
        lower bound on their distance (the box SDF at the segment's middle minus its
        half length, the SDF being 1-Lipschitz) is below ``below`` [m] (a penalty's
        margin) or, when ``below`` is None, below the frame's smallest upper bound
        (plus ``slack``, for a soft minimum). The others are marked not valid: they
        cannot be the minimum and add nothing to a penalty.
        """
        ob = self.obstacles
        moving = np.flatnonzero(self._moving)
        A, B, r = A[:, moving], B[:, moving], self.capsule_radii[moving]
        frames, K = A.shape[0], len(moving)
        links = self.capsule_links[moving]
        out = []

        def pairs(
            distance: np.ndarray, s: np.ndarray, n: np.ndarray, valid: np.ndarray | None = None
        ) -> _Pairs:
            count = distance.shape[2]
            P = K * count
            point = A[:, :, None] + s[..., None] * (B - A)[:, :, None]
            return _Pairs(
                distance.reshape(frames, P),
                point.reshape(frames, P, 3),
                n.reshape(frames, P, 3),
                np.repeat(links, count),
                np.full(P, -1),
                np.full(P, -1),
                np.zeros((frames, P)),
                np.ones((frames, P), dtype=bool) if valid is None else valid.reshape(frames, P),
            )

        if len(ob.capsule_names):
            C, D = ob.capsule_ends[:, 0], ob.capsule_ends[:, 1]
            dist, s, _, n = segment_segment(A[:, :, None], B[:, :, None], C, D)
            out.append(pairs(dist - r[:, None] - ob.capsule_radii, s, n))
        if len(ob.sphere_names):
            dist, s, n = segment_point(A[:, :, None], B[:, :, None], ob.sphere_centers)
            out.append(pairs(dist - r[:, None] - ob.sphere_radii, s, n))
        if len(ob.box_names):
            R = ob.box_rotations
            a = np.einsum("bji,nkbj->nkbi", R, A[:, :, None] - ob.box_centers)
            u = np.einsum("bji,nkbj->nkbi", R, (B - A)[:, :, None])
            half = np.broadcast_to(ob.box_half_sizes, a.shape)
            middle = _box_sdf(a + 0.5 * u, half)
            rr = r[None, :, None]
            lower = middle - 0.5 * np.linalg.norm(u, axis=-1) - rr
            if below is None:
                upper = np.minimum(middle, np.minimum(_box_sdf(a, half), _box_sdf(a + u, half)))
                bound = (upper - rr).min(axis=(1, 2))
                for part in out:
                    bound = np.minimum(bound, part.distance.min(axis=1))
                refine = lower <= (bound + slack)[:, None, None]
            else:
                refine = lower < below
            distance, s = lower.copy(), np.zeros(lower.shape)
            n = np.zeros(a.shape)
            index = np.nonzero(refine)
            if index[0].size:
                f, s_min = _deepest_on_segment(a[index], u[index], half[index])
                distance[index] = f - r[index[1]]
                s[index] = s_min
                n_local = _box_sdf_gradient(a[index] + s_min[:, None] * u[index], half[index])
                n[index] = np.einsum("mij,mj->mi", R[index[2]], n_local)
            out.append(pairs(distance, s, n, refine))
        return _concat(out, frames)

    def _human_pairs(
        self, A: np.ndarray, B: np.ndarray, partner: PartnerGeometry, in_zone: np.ndarray
    ) -> _Pairs:
        """Every robot capsule × every partner sphere and capsule; exempt pairs invalid."""
        frames, K = A.shape[:2]
        r = self.capsule_radii
        valid_k = ~(in_zone[:, None] & self.exempt[None, :])  # (N, K)
        out = []
        S = partner.sphere_radii.shape[0]
        if S:
            dist, s, n = segment_point(
                A[:, :, None], B[:, :, None], partner.sphere_centers[:, None]
            )
            point = A[:, :, None] + s[..., None] * (B - A)[:, :, None]
            out.append(
                _Pairs(
                    (dist - r[:, None] - partner.sphere_radii).reshape(frames, K * S),
                    point.reshape(frames, K * S, 3),
                    n.reshape(frames, K * S, 3),
                    np.repeat(self.capsule_links, S),
                    np.tile(np.arange(S), K),
                    np.full(K * S, -1),
                    np.zeros((frames, K * S)),
                    np.repeat(valid_k, S, axis=1),
                )
            )
        C = partner.capsule_radii.shape[0]
        if C:
            ends = partner.capsule_ends[:, None]  # (N, 1, C, 2, 3)
            dist, s, t, n = segment_segment(
                A[:, :, None], B[:, :, None], ends[..., 0, :], ends[..., 1, :]
            )
            point = A[:, :, None] + s[..., None] * (B - A)[:, :, None]
            out.append(
                _Pairs(
                    (dist - r[:, None] - partner.capsule_radii).reshape(frames, K * C),
                    point.reshape(frames, K * C, 3),
                    n.reshape(frames, K * C, 3),
                    np.repeat(self.capsule_links, C),
                    np.full(K * C, -1),
                    np.tile(np.arange(C), K),
                    t.reshape(frames, K * C),
                    np.repeat(valid_k, C, axis=1),
                )
            )
        return _concat(out, frames)

    # ------------------------------------------------------------------ reductions
    def _d_dq(
        self, pairs: _Pairs, weights: np.ndarray, axes: np.ndarray, origins: np.ndarray
    ) -> np.ndarray:
        """Σ_p weights[:, p] ∂d_p/∂q: (N, n), accumulating pair "wrenches" down the chain."""
        frames, n = axes.shape[:2]
        w = np.where(pairs.valid, weights, 0.0)
        force = w[..., None] * pairs.normal  # (N, P, 3)
        moment = np.cross(pairs.point, force)
        link_force = np.zeros((frames, n, 3))
        link_moment = np.zeros((frames, n, 3))
        for i in range(n):
            on_link = pairs.link == i
            if on_link.any():
                link_force[:, i] = force[:, on_link].sum(axis=1)
                link_moment[:, i] = moment[:, on_link].sum(axis=1)
        # Joint j moves every link i >= j.
        F = np.cumsum(link_force[:, ::-1], axis=1)[:, ::-1]
        M = np.cumsum(link_moment[:, ::-1], axis=1)[:, ::-1]
        revolute = np.einsum("nji,nji->nj", axes, M - np.cross(origins, F))
        prismatic = np.einsum("nji,nji->nj", axes, F)
        return np.where(self.chain.revolute[None, :], revolute, prismatic)

    @staticmethod
    def _d_dpartner(
        pairs: _Pairs, weights: np.ndarray, partner: PartnerGeometry
    ) -> tuple[np.ndarray, np.ndarray]:
        frames = weights.shape[0]
        S, C = partner.sphere_radii.shape[0], partner.capsule_radii.shape[0]
        w = np.where(pairs.valid, weights, 0.0)
        push = -w[..., None] * pairs.normal  # d grows as the partner moves against n
        d_spheres = np.zeros((frames, S, 3))
        d_capsules = np.zeros((frames, C, 2, 3))
        for s in range(S):
            d_spheres[:, s] = push[:, pairs.sphere == s].sum(axis=1)
        for c in range(C):
            mine = pairs.capsule == c
            t = pairs.t[:, mine, None]
            d_capsules[:, c, 0] = ((1.0 - t) * push[:, mine]).sum(axis=1)
            d_capsules[:, c, 1] = (t * push[:, mine]).sum(axis=1)
        return d_spheres, d_capsules

    @staticmethod
    def _minimum(
        distance: np.ndarray, valid: np.ndarray, smoothing: float | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-frame (soft) minimum over valid pairs (N, P) and its weights on each pair."""
        d = np.where(valid, distance, np.inf)
        frames, P = d.shape
        if P == 0:
            return np.full(frames, np.inf), np.zeros((frames, 0))
        if smoothing is None:
            k = np.argmin(d, axis=1)
            value = d[np.arange(frames), k]
            weights = np.zeros((frames, P))
            weights[np.arange(frames), k] = np.isfinite(value)
            return value, weights
        lowest = d.min(axis=1, keepdims=True)
        finite = np.isfinite(lowest)
        z = np.where(finite, np.exp(-(d - np.where(finite, lowest, 0.0)) / smoothing), 0.0)
        total = z.sum(axis=1, keepdims=True)
        weights = np.where(total > 0, z / np.where(total > 0, total, 1.0), 0.0)
        value = np.where(
            finite[:, 0],
            lowest[:, 0] - smoothing * np.log(np.where(total[:, 0] > 0, total[:, 0], 1.0)),
            np.inf,
        )
        return value, weights

    def _in_zone(
        self,
        p_WE: np.ndarray,
        partner: PartnerGeometry,
        in_zone: npt.ArrayLike | None,
        handover_zone: HandoverZone | None,
    ) -> np.ndarray:
        frames = partner.num_frames
        if in_zone is not None:
            mask = np.asarray(in_zone, dtype=bool)
            if mask.shape != (frames,):
                raise InvalidInputError(
                    f"in_zone must be {frames} booleans (one per frame), got shape {mask.shape}"
                )
            return mask
        if not self.exempt.any():
            return np.zeros(frames, dtype=bool)
        zone = HandoverZone() if handover_zone is None else handover_zone
        return handover_frames(partner.hand, p_WE, zone)[0]

    def _check_partner(self, partner: PartnerGeometry, frames: int) -> None:
        if not isinstance(partner, PartnerGeometry):
            raise InvalidInputError(
                "partner must be a PartnerGeometry (from drake.clearance.partner_geometry), "
                "got "
                f"{type(partner).__name__}"
            )
        if partner.num_frames != frames:
            raise InvalidInputError(
                f"partner has {partner.num_frames} frames but q has {frames}: one posture per frame"
            )

    # ------------------------------------------------------------------ public
    def cell_clearance(self, q: npt.ArrayLike, *, smoothing: float | None = None) -> Clearance:
        """Per-frame smallest robot–cell clearance [m] at q (N, n) [rad], and d/dq (N, n).

        Args:
            q: joint positions (N, n) [rad].
            smoothing: None for the exact minimum over pairs; a length τ [m] for
                the soft minimum −τ log Σ exp(−d/τ), smooth in q, at most the
                minimum and within τ log P of it (P pairs).

        Frames with no obstacle give inf and a zero gradient.
        """
        q = check_postures(self.robot, q)
        R, p, axes, origins = self.chain.link_frames(q)
        _check_smoothing(smoothing)
        # Pairs more than 30 τ above the minimum weigh less than e⁻³⁰ in a soft minimum.
        slack = 0.0 if smoothing is None else 30.0 * smoothing
        pairs = self._cell_pairs(*self._ends(R, p), slack=slack)
        value, weights = self._minimum(pairs.distance, pairs.valid, smoothing)
        return Clearance(value, self._d_dq(pairs, weights, axes, origins))

    def self_clearance(self, q: npt.ArrayLike, *, smoothing: float | None = None) -> Clearance:
        """Per-frame smallest self distance [m] over :attr:`self_pairs` at q (N, n), and d/dq.

        Args:
            q: joint positions (N, n) [rad].
            smoothing: as in :meth:`cell_clearance`.

        The capsules cover the links, so each pair's distance is at most the exact
        one: negative wherever the exact shells of a checked pair penetrate, and
        sometimes negative where they do not (a false alarm). A robot without self
        pairs gives inf and a zero gradient.
        """
        q = check_postures(self.robot, q)
        _check_smoothing(smoothing)
        R, p, axes, origins = self.chain.link_frames(q)
        d, sides = self._self_distance(self.self_pairs, *self._ends(R, p))
        value, weights = self._minimum(d, np.ones(d.shape, dtype=bool), smoothing)
        return Clearance(value, self._d_dq(sides, np.tile(weights, 2), axes, origins))

    @property
    def self_pair_bodies(self) -> list[tuple[str, str]]:
        """The body pairs of :attr:`self_pairs`, by name, each once (either order), in
        the order of :attr:`self_pairs`. (A body pair counts whole where any of its
        capsule pairs is checked.)"""
        names = self.capsules.body_names
        bodies: list[tuple[str, str]] = []
        seen: set[frozenset[str]] = set()
        for a, b in self.self_pairs:
            pair = (names[int(a)], names[int(b)])
            if frozenset(pair) not in seen:
                seen.add(frozenset(pair))
                bodies.append(pair)
        return bodies

    def self_pair_distances(self, q: npt.ArrayLike) -> np.ndarray:
        """The approximate distance [m] of each self pair at q (N, n): (N, P), columns as
        :attr:`self_pairs`."""
        q = check_postures(self.robot, q)
        R, p, _, _ = self.chain.link_frames(q)
        return self._self_distance(self.self_pairs, *self._ends(R, p))[0]

    def human_clearance(
        self,
        q: npt.ArrayLike,
        partner: PartnerGeometry,
        *,
        smoothing: float | None = None,
        in_zone: npt.ArrayLike | None = None,
        handover_zone: HandoverZone | None = None,
    ) -> HumanClearance:
        """Per-frame smallest robot–partner clearance [m] and its gradients.

        Args:
            q: joint positions (N, n) [rad].
            partner: the partner's spheres and capsules on the same N frames
                (:func:`~drake_collab.drake.clearance.partner_geometry`).
            smoothing: as in :meth:`cell_clearance`.
            in_zone: (N,) bool, the frames where the exempt capsules do not count;
                default: from ``handover_zone`` with the chain's end-effector path.
            handover_zone: the zone (default ``HandoverZone()``).
        """
        q = check_postures(self.robot, q)
        self._check_partner(partner, q.shape[0])
        _check_smoothing(smoothing)
        R, p, axes, origins = self.chain.link_frames(q)
        mask = self._in_zone(self.chain.forward_kinematics(q)[1], partner, in_zone, handover_zone)
        pairs = self._human_pairs(*self._ends(R, p), partner, mask)
        value, weights = self._minimum(pairs.distance, pairs.valid, smoothing)
        d_spheres, d_capsules = self._d_dpartner(pairs, weights, partner)
        return HumanClearance(
            value, self._d_dq(pairs, weights, axes, origins), d_spheres, d_capsules
        )

    def penalty(
        self,
        q: npt.ArrayLike,
        *,
        margin: float = 0.05,
        partner: PartnerGeometry | None = None,
        human_margin: float = 0.10,
        in_zone: npt.ArrayLike | None = None,
        handover_zone: HandoverZone | None = None,
        self_margin: float | None = None,
    ) -> Penalty:
        """Σ over frames and pairs of max(0, margin − d)² [m²], and its exact gradients.

        Every robot–cell pair closer than ``margin`` [m] and, with ``partner``,
        every non-exempt robot–partner pair closer than ``human_margin`` [m] and,
        with ``self_margin`` [m] (None: self-collision is not penalised), every
        self pair (:attr:`self_pairs`) closer than it adds its squared shortfall:
        zero (and flat) where all is clear, continuously differentiable, growing
        quadratically with the intrusion — a smooth (C¹) hinge, so a descent method
        can use it as a soft constraint.

        Returns:
            value [m²], d_dq (N, n) [m²/rad], d_dsphere_centers (N, S, 3) and
            d_dcapsule_ends (N, C, 2, 3) [m²/m] (zero-sized without a partner).
        """
        q = check_postures(self.robot, q)
        for name, value in (("margin", margin), ("human_margin", human_margin)):
            if not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise InvalidInputError(f"{name} must be a finite length [m], got {shown(value)}")
        R, p, axes, origins = self.chain.link_frames(q)
        A, B = self._ends(R, p)
        frames = q.shape[0]
        cell = self._cell_pairs(A, B, below=margin)
        short = np.where(cell.valid, np.maximum(margin - cell.distance, 0.0), 0.0)
        total = float(np.sum(short**2))
        d_dq = self._d_dq(cell, -2.0 * short, axes, origins)
        d_spheres, d_capsules = np.zeros((frames, 0, 3)), np.zeros((frames, 0, 2, 3))
        if partner is not None:
            self._check_partner(partner, frames)
            p_WE = self.chain.forward_kinematics(q)[1]
            mask = self._in_zone(p_WE, partner, in_zone, handover_zone)
            human = self._human_pairs(A, B, partner, mask)
            short = np.where(human.valid, np.maximum(human_margin - human.distance, 0.0), 0.0)
            total += float(np.sum(short**2))
            d_dq = d_dq + self._d_dq(human, -2.0 * short, axes, origins)
            d_spheres, d_capsules = self._d_dpartner(human, -2.0 * short, partner)
        if self_margin is not None:
            if not (
                isinstance(self_margin, (int, float))
                and not isinstance(self_margin, bool)
                and math.isfinite(self_margin)
            ):
                raise InvalidInputError(
                    f"self_margin must be a finite length [m] or None, got {shown(self_margin)}"
                )
            self_value, self_d_dq = self._self_penalty(A, B, axes, origins, float(self_margin))
            total += self_value
            d_dq = d_dq + self_d_dq
        return Penalty(total, d_dq, d_spheres, d_capsules)


def clearance_penalty(
    q: npt.ArrayLike,
    approximation: ClearanceApproximation,
    *,
    margin: float = 0.05,
    partner: PartnerGeometry | None = None,
    human_margin: float = 0.10,
    in_zone: npt.ArrayLike | None = None,
    handover_zone: HandoverZone | None = None,
    self_margin: float | None = None,
) -> tuple[float, np.ndarray]:
    """(value [m²], d value/dq (N, n)): Σ_n Σ_pairs max(0, margin − d)² (see ``penalty``)."""
    result = approximation.penalty(
        q,
        margin=margin,
        partner=partner,
        human_margin=human_margin,
        in_zone=in_zone,
        handover_zone=handover_zone,
        self_margin=self_margin,
    )
    return result.value, result.d_dq
