"""Conservative capsule approximation of a robot's collision geometry, for numpy code.

:func:`link_capsules` reads the proximity (collision) geometries of a plant's bodies
from its SceneGraph and returns one capsule per geometry, fixed in the body frame B,
that contains the geometry:

- a capsule stays itself (exact);
- a sphere becomes a capsule of zero length (exact);
- a cylinder becomes the coaxial capsule of least volume that contains it (a capsule
  contains a cylinder iff it contains the cylinder's two rim circles; the search runs
  over the capsule radius from the cylinder's radius up to the bounding sphere's);
- a box becomes the least-volume capsule along one of its three axes that contains
  its eight corners;
- a mesh or convex shape becomes the least-volume capsule, along one of its principal
  axes or one of its frame's axes, that contains the vertices of its convex hull.

A capsule is convex, so containing a convex shape's extreme points (rim circles,
corners, hull vertices) means containing the whole shape. A batched forward
kinematics then only needs, per capsule, the pose of body ``body_index[k]`` to put
the segment ``p_BA[k]``–``p_BB[k]`` in the world.
"""

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from pydrake.geometry import (
    Box,
    Capsule,
    Convex,
    Cylinder,
    GeometryId,
    Mesh,
    SceneGraph,
    SceneGraphInspector,
    Sphere,
)
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import BodyIndex, ModelInstanceIndex

from drake_collab.exceptions import InvalidInputError, RobotModelError

__all__ = ["LinkCapsules", "capsule_volume", "link_capsules"]

# Candidate radii per fit, between the smallest radius that can contain the shape and
# the bounding sphere's; the least volume on this grid is within ~0.1 % of the optimum.
_RADIUS_STEPS = 401


@dataclass(frozen=True)
class LinkCapsules:
    """Capsules fixed in the bodies of a plant: segment A–B swept by a sphere of ``radius``.

    Row k belongs to the body with index ``body_index[k]`` (``int(body.index())``); its
    segment ends ``p_BA[k]``, ``p_BB[k]`` [m] are expressed in that body's frame B.

    Attributes:
        body_index: (K,) int, the plant's BodyIndex of each capsule's body.
        p_BA: (K, 3) [m], first segment end in the body frame.
        p_BB: (K, 3) [m], second segment end in the body frame (equal to ``p_BA`` for
            a sphere).
        radius: (K,) [m], > 0.
        body_names: (K,) the body names, for messages.
        geometry_names: (K,) the names of the collision geometries approximated.
        geometry_ids: (K,) their SceneGraph ids (to compare with Drake's queries).
    """

    body_index: np.ndarray
    p_BA: np.ndarray
    p_BB: np.ndarray
    radius: np.ndarray
    body_names: tuple[str, ...]
    geometry_names: tuple[str, ...]
    geometry_ids: tuple[GeometryId, ...]

    def __post_init__(self) -> None:
        body_index = np.asarray(self.body_index)
        p_BA = np.asarray(self.p_BA, dtype=float)
        p_BB = np.asarray(self.p_BB, dtype=float)
        radius = np.asarray(self.radius, dtype=float)
        count = body_index.shape[0] if body_index.ndim == 1 else -1
        if (
            count < 0
            or p_BA.shape != (count, 3)
            or p_BB.shape != (count, 3)
            or radius.shape != (count,)
            or len(self.body_names) != count
            or len(self.geometry_names) != count
            or len(self.geometry_ids) != count
        ):
            raise InvalidInputError(
                "LinkCapsules: expected body_index (K,), p_BA (K, 3), p_BB (K, 3), "
                f"radius (K,), K names and K ids; got {body_index.shape}, {p_BA.shape}, "
                f"{p_BB.shape}, {radius.shape}, {len(self.body_names)} and "
                f"{len(self.geometry_names)} names, {len(self.geometry_ids)} ids"
            )
        if not (np.all(np.isfinite(p_BA)) and np.all(np.isfinite(p_BB))):
            raise InvalidInputError("LinkCapsules: segment ends must be finite [m]")
        if not np.all(np.isfinite(radius) & (radius > 0.0)):
            bad = [self.geometry_names[k] for k in np.flatnonzero(~(radius > 0.0))]
            raise InvalidInputError(f"LinkCapsules: radius must be finite and > 0 [m]: {bad}")
        object.__setattr__(self, "body_index", body_index.astype(np.int64))
        object.__setattr__(self, "p_BA", p_BA)
        object.__setattr__(self, "p_BB", p_BB)
        object.__setattr__(self, "radius", radius)
        for name in ("body_index", "p_BA", "p_BB", "radius"):
            getattr(self, name).setflags(write=False)

    def __len__(self) -> int:
        return int(self.radius.shape[0])

    @property
    def length(self) -> np.ndarray:
        """(K,) [m] segment lengths |p_BB − p_BA| (0 for spheres)."""
        return np.linalg.norm(self.p_BB - self.p_BA, axis=1)

    def volumes(self) -> np.ndarray:
        """(K,) [m³] the volume of each capsule."""
        return capsule_volume(self.radius, self.length)

    def for_bodies(self, body_indices: Iterable[int]) -> "LinkCapsules":
        """The capsules of the given bodies only (plant body indices), in the same order."""
        wanted = {int(b) for b in body_indices}
        keep = np.array([int(b) in wanted for b in self.body_index], dtype=bool)
        return LinkCapsules(
            body_index=self.body_index[keep],
            p_BA=self.p_BA[keep],
            p_BB=self.p_BB[keep],
            radius=self.radius[keep],
            body_names=tuple(n for n, k in zip(self.body_names, keep, strict=True) if k),
            geometry_names=tuple(n for n, k in zip(self.geometry_names, keep, strict=True) if k),
            geometry_ids=tuple(g for g, k in zip(self.geometry_ids, keep, strict=True) if k),
        )


def capsule_volume(radius: npt.ArrayLike, length: npt.ArrayLike) -> np.ndarray:
    """Volume [m³] of capsules of ``radius`` [m] and segment ``length`` [m]."""
    r = np.asarray(radius, dtype=float)
    return np.pi * r**2 * np.asarray(length, dtype=float) + 4.0 / 3.0 * np.pi * r**3


def link_capsules(
    plant: MultibodyPlant,
    scene_graph: SceneGraph | SceneGraphInspector,
    *,
    model_instances: Sequence[ModelInstanceIndex] | None = None,
    padding: float = 0.0,
) -> LinkCapsules:
    """One capsule per collision geometry of the plant's bodies, each containing it.

    Args:
        plant: a finalized plant registered with ``scene_graph``.
        scene_graph: its SceneGraph (or the SceneGraph's model inspector).
        model_instances: only the bodies of these model instances (None: every body
            except the world body, whose geometry is the environment).
        padding: added to every radius [m], ≥ 0 (a safety margin).

    Returns:
        The capsules, ordered by body index, then by the geometries' registration order.

    Raises:
        RobotModelError: the plant is not finalized or not registered with this scene
            graph, or a body carries a shape that has no bounding capsule here
            (half space, ellipsoid, ...).
        InvalidInputError: ``padding`` is negative or not finite.
    """
    if not np.isfinite(padding) or padding < 0.0:
        raise InvalidInputError(
            f"link_capsules: padding must be finite and >= 0 [m], got {padding}"
        )
    if not plant.is_finalized():
        raise RobotModelError("link_capsules: the plant must be finalized")
    if not plant.geometry_source_is_registered():
        raise RobotModelError("link_capsules: the plant is not registered with a SceneGraph")
    inspector = (
        scene_graph.model_inspector() if isinstance(scene_graph, SceneGraph) else scene_graph
    )
    source_id = plant.get_source_id()
    if source_id is None or not inspector.SourceIsRegistered(source_id):
        raise RobotModelError(
            "link_capsules: the plant's geometry source is not registered with this SceneGraph"
        )
    instances = None if model_instances is None else {int(m) for m in model_instances}
    body_index: list[int] = []
    p_BA: list[np.ndarray] = []
    p_BB: list[np.ndarray] = []
    radius: list[float] = []
    body_names: list[str] = []
    geometry_names: list[str] = []
    geometry_ids: list[GeometryId] = []
    for index in range(plant.num_bodies()):
        body = plant.get_body(BodyIndex(index))
        if body.index() == plant.world_body().index():
            continue
        if instances is not None and int(body.model_instance()) not in instances:
            continue
        for geometry_id in plant.GetCollisionGeometriesForBody(body):
            X_BG = inspector.GetPoseInFrame(geometry_id)
            name = inspector.GetName(geometry_id)
            a_G, b_G, r = _bounding_capsule(inspector, geometry_id, body.name(), name)
            body_index.append(int(body.index()))
            p_BA.append(X_BG.multiply(a_G))
            p_BB.append(X_BG.multiply(b_G))
            radius.append(r + padding)
            body_names.append(body.name())
            geometry_names.append(name)
            geometry_ids.append(geometry_id)
    return LinkCapsules(
        body_index=np.array(body_index, dtype=np.int64),
        p_BA=np.array(p_BA, dtype=float).reshape(-1, 3),
        p_BB=np.array(p_BB, dtype=float).reshape(-1, 3),
        radius=np.array(radius, dtype=float),
        body_names=tuple(body_names),
        geometry_names=tuple(geometry_names),
        geometry_ids=tuple(geometry_ids),
    )


# --------------------------------------------------------------------------- fitting
def _bounding_capsule(
    inspector: SceneGraphInspector, geometry_id: GeometryId, body_name: str, name: str
) -> tuple[np.ndarray, np.ndarray, float]:
    """Segment ends (in the geometry frame G) [m] and radius [m] of a capsule containing it."""
    shape = inspector.GetShape(geometry_id)
    if isinstance(shape, Capsule):
        half = np.array([0.0, 0.0, shape.length() / 2.0])
        return -half, half, shape.radius()
    if isinstance(shape, Sphere):
        return np.zeros(3), np.zeros(3), shape.radius()
    if isinstance(shape, Cylinder):
        half_length = shape.length() / 2.0
        t = np.array([-half_length, half_length])
        rho = np.array([shape.radius(), shape.radius()])
        return _capsule_on_axis(t, rho, np.zeros(3), np.array([0.0, 0.0, 1.0]))
    if isinstance(shape, Box):
        half_size = np.array([shape.width(), shape.depth(), shape.height()]) / 2.0
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
        return _capsule_around_points(signs * half_size, np.eye(3))
    if isinstance(shape, (Mesh, Convex)):
        hull = inspector.GetConvexHull(geometry_id)
        if hull is None:
            raise RobotModelError(
                f"body '{body_name}', geometry '{name}': Drake has no convex hull for this "
                f"{type(shape).__name__}"
            )
        points = np.array([hull.vertex(i) for i in range(hull.num_vertices())], dtype=float)
        centred = points - points.mean(axis=0)
        _, principal = np.linalg.eigh(centred.T @ centred)
        return _capsule_around_points(points, np.vstack([principal.T, np.eye(3)]))
    raise RobotModelError(
        f"body '{body_name}', geometry '{name}': no bounding capsule for a "
        f"{type(shape).__name__} (supported: Capsule, Sphere, Cylinder, Box, Mesh, Convex)"
    )


def _capsule_around_points(
    points: np.ndarray, axes: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """The least-volume capsule containing ``points`` (n, 3) along one of ``axes`` (m, 3)."""
    best: tuple[float, np.ndarray, np.ndarray, float] | None = None
    for axis in axes:
        u = axis / np.linalg.norm(axis)
        # Put the axis line through the centre of the points' extent across it.
        e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        across = points @ np.column_stack([e1, e2])
        mid = (across.max(axis=0) + across.min(axis=0)) / 2.0
        origin = mid[0] * e1 + mid[1] * e2
        relative = points - origin
        t = relative @ u
        rho = np.linalg.norm(relative - np.outer(t, u), axis=1)
        a, b, r = _capsule_on_axis(t, rho, origin, u)
        volume = float(capsule_volume(r, np.linalg.norm(b - a)))
        if best is None or volume < best[0]:
            best = (volume, a, b, r)
    assert best is not None
    return best[1], best[2], best[3]


def _capsule_on_axis(
    t: np.ndarray, rho: np.ndarray, origin: np.ndarray, u: np.ndarray
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-volume capsule on the line ``origin + s u`` containing the points at axial
    coordinates ``t`` [m] and distances ``rho`` [m] from the line.

    A point is inside the capsule with segment [s0, s1] and radius R iff
    s0 − √(R² − ρ²) ≤ t ≤ s1 + √(R² − ρ²), so for a given R the shortest segment is
    [min(t + √(R² − ρ²)), max(t − √(R² − ρ²))] (a single point when that is empty).
    """
    r_min = float(rho.max())
    centre = (t.max() + t.min()) / 2.0
    r_max = float(np.sqrt(rho**2 + (t - centre) ** 2).max())
    radii = np.linspace(r_min, max(r_max, r_min), _RADIUS_STEPS)
    reach = np.sqrt(np.maximum(radii[:, None] ** 2 - rho[None, :] ** 2, 0.0))
    s1 = np.max(t[None, :] - reach, axis=1)
    s0 = np.min(t[None, :] + reach, axis=1)
    volume = capsule_volume(radii, np.maximum(s1 - s0, 0.0))
    volume[radii <= 0.0] = np.inf
    k = int(np.argmin(volume))
    if s1[k] < s0[k]:
        s0[k] = s1[k] = (s0[k] + s1[k]) / 2.0
    return origin + s0[k] * u, origin + s1[k] * u, float(radii[k])
