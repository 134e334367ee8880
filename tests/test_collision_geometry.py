"""Collision geometry of the shipped arms, and its capsule approximation (collision_model).

Builds its own plants with ``RobotDiagramBuilder`` and parses the URDFs directly, so
it checks the models on their own. The coverage test compares with Drake's
``iiwa14_primitive_collision.urdf`` from ../shared/drake_models (skipped if absent).
"""

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import (
    Box,
    Capsule,
    CollisionFilterDeclaration,
    Convex,
    Cylinder,
    Ellipsoid,
    GeometrySet,
    Mesh,
    ProximityProperties,
    Role,
    Sphere,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.planning import RobotDiagramBuilder
from pydrake.systems.framework import DiagramBuilder

from drake_collab.drake.robot import models_path, register_package
from drake_collab.exceptions import InvalidInputError, RobotModelError
from drake_collab.geometry.capsules import LinkCapsules, capsule_volume, link_capsules

PKG = "drake_collab_models"
DRAKE_PRIMITIVE_URL = "package://drake_models/iiwa_description/urdf/iiwa14_primitive_collision.urdf"


@dataclass(frozen=True)
class Arm:
    url: str
    base: str
    links: tuple[str, ...]
    rest: tuple[float, ...]  # the documented rest posture [rad] (robot.SHIPPED_MODELS)


ARMS = {
    "iiwa14": Arm(
        f"package://{PKG}/kuka_iiwa14/iiwa14.urdf",
        "base",
        tuple(f"iiwa_link_{k}" for k in range(8)),
        (0.0, 0.5, 0.0, -1.5, 0.0, 0.8, 0.0),
    ),
    "lwr4": Arm(
        f"package://{PKG}/kuka_lwr4/lwr4plus.urdf",
        "lwr_link_0",
        tuple(f"lwr_link_{k}" for k in range(8)),
        (0.0, -0.5, 0.0, 1.5, 0.0, -0.8, 0.0),
    ),
}


class Model:
    """A parsed model in its own diagram, base welded to the world, with a root context."""

    def __init__(self, url: str, base: str | None, *, drake_models: Path | None = None):
        builder = RobotDiagramBuilder(time_step=0.0)
        parser = builder.parser()
        register_package(parser.package_map(), PKG, models_path())
        if drake_models is not None:
            register_package(parser.package_map(), "drake_models", drake_models)
        (self.instance,) = parser.AddModels(url=url)
        self.plant = builder.plant()
        if base is not None:
            self.plant.WeldFrames(
                self.plant.world_frame(), self.plant.GetFrameByName(base, self.instance)
            )
        self.diagram = builder.Build()
        self.scene_graph = self.diagram.scene_graph()
        self.inspector = self.scene_graph.model_inspector()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = self.plant.GetMyContextFromRoot(self.context)

    def query(self, q):
        self.plant.SetPositions(self.plant_context, q)
        return self.plant.get_geometry_query_input_port().Eval(self.plant_context)

    def body_of(self, geometry_id) -> str:
        return self.plant.GetBodyFromFrameId(self.inspector.GetFrameId(geometry_id)).name()

    def random_q(self, rng: np.random.Generator) -> np.ndarray:
        lower = self.plant.GetPositionLowerLimits()
        upper = self.plant.GetPositionUpperLimits()
        return rng.uniform(lower, upper)

    def collision_ids(self):
        return self.inspector.GetAllGeometryIds(Role.kProximity)


@pytest.fixture(scope="module", params=sorted(ARMS))
def arm(request) -> tuple[Arm, Model]:
    spec = ARMS[request.param]
    return spec, Model(spec.url, spec.base)


# --------------------------------------------------------------------------- sampling
def _unit_vectors(n: int, rng: np.random.Generator) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _sample_shape(shape, n: int, rng: np.random.Generator, hull=None) -> np.ndarray:
    """About 2n points on the surface and inside ``shape``, in its geometry frame [m]."""
    if isinstance(shape, Cylinder):
        r, half = shape.radius(), shape.length() / 2
        angle = rng.uniform(0, 2 * np.pi, (3, n))
        rr = r * np.sqrt(rng.uniform(size=(2, n)))
        side = np.c_[r * np.cos(angle[0]), r * np.sin(angle[0]), rng.uniform(-half, half, n)]
        caps = np.c_[
            rr[0] * np.cos(angle[1]), rr[0] * np.sin(angle[1]), rng.choice([-half, half], n)
        ]
        inside = np.c_[
            rr[1] * np.cos(angle[2]), rr[1] * np.sin(angle[2]), rng.uniform(-half, half, n)
        ]
        return np.vstack([side, caps, inside])
    if isinstance(shape, Capsule):
        r, half = shape.radius(), shape.length() / 2
        angle = rng.uniform(0, 2 * np.pi, n)
        side = np.c_[r * np.cos(angle), r * np.sin(angle), rng.uniform(-half, half, n)]
        caps = r * _unit_vectors(n, rng)
        caps[:, 2] += np.where(caps[:, 2] >= 0, half, -half)
        inside = rng.uniform(size=(n, 1)) ** (1 / 3) * r * _unit_vectors(n, rng)
        inside[:, 2] += rng.uniform(-half, half, n)
        return np.vstack([side, caps, inside])
    if isinstance(shape, Sphere):
        r = shape.radius()
        u = _unit_vectors(2 * n, rng)
        u[n:] *= rng.uniform(size=(n, 1)) ** (1 / 3)
        return r * u
    if isinstance(shape, Box):
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        p = rng.uniform(-1, 1, (2 * n, 3))
        face = rng.integers(0, 3, n)
        p[np.arange(n), face] = rng.choice([-1.0, 1.0], n)
        return p * half
    if isinstance(shape, (Mesh, Convex)):
        vertices = np.array([hull.vertex(i) for i in range(hull.num_vertices())])
        triangles = []
        for f in range(hull.num_elements()):
            face = hull.element(f)
            ids = [face.vertex(j) for j in range(face.num_vertices())]
            triangles += [(ids[0], ids[j], ids[j + 1]) for j in range(1, len(ids) - 1)]
        tri = np.array(triangles)[rng.integers(0, len(triangles), n)]
        w = rng.uniform(size=(n, 2))
        w[w.sum(axis=1) > 1] = 1 - w[w.sum(axis=1) > 1]
        v0, v1, v2 = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
        on_faces = v0 + w[:, [0]] * (v1 - v0) + w[:, [1]] * (v2 - v0)
        mix = rng.dirichlet(np.ones(4), n)
        inside = np.einsum("nk,nkd->nd", mix, vertices[rng.integers(0, len(vertices), (n, 4))])
        return np.vstack([vertices, on_faces, inside])
    raise TypeError(f"no sampler for {type(shape).__name__}")


def _shape_points_by_link(model: Model, n: int, rng: np.random.Generator) -> dict:
    """link name -> (points [m] in the link frame, sampled on and in its collision shapes)."""
    points: dict[str, list[np.ndarray]] = {}
    for gid in model.collision_ids():
        shape = model.inspector.GetShape(gid)
        hull = model.inspector.GetConvexHull(gid) if isinstance(shape, (Mesh, Convex)) else None
        p_G = _sample_shape(shape, n, rng, hull)
        p_B = model.inspector.GetPoseInFrame(gid).multiply(p_G.T).T
        points.setdefault(model.body_of(gid), []).append(p_B)
    return {name: np.vstack(p) for name, p in points.items()}


def _signed_distance_to_link(model: Model, query, p_W: np.ndarray, link: str) -> np.ndarray:
    """Signed distance [m] from each point to the nearest collision shape of ``link``."""
    frame_id = model.plant.GetBodyFrameIdOrThrow(model.plant.GetBodyByName(link).index())
    out = np.empty(len(p_W))
    for i, p in enumerate(p_W):
        near = [
            r.distance
            for r in query.ComputeSignedDistanceToPoint(p, 0.05)
            if model.inspector.GetFrameId(r.id_G) == frame_id
        ]
        out[i] = min(near) if near else np.inf
    return out


def _capsule_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """Signed distance [m] from points (n, 3) to the capsule a–b of radius r."""
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(len(p)) if denom == 0.0 else np.clip((p - a) @ ab / denom, 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - r


def _shape_volume(shape, hull=None) -> float:
    if isinstance(shape, (Mesh, Convex)):
        # Divergence theorem over the hull's (convex, planar) faces, fanned into triangles.
        total = 0.0
        for f in range(hull.num_elements()):
            face = hull.element(f)
            v = [np.asarray(hull.vertex(face.vertex(j))) for j in range(face.num_vertices())]
            total += sum(np.dot(v[0], np.cross(v[j], v[j + 1])) for j in range(1, len(v) - 1))
        return total / 6.0
    if isinstance(shape, Cylinder):
        return math.pi * shape.radius() ** 2 * shape.length()
    if isinstance(shape, Capsule):
        return float(capsule_volume(shape.radius(), shape.length()))
    if isinstance(shape, Sphere):
        return 4 / 3 * math.pi * shape.radius() ** 3
    if isinstance(shape, Box):
        return shape.width() * shape.depth() * shape.height()
    raise TypeError(type(shape).__name__)


# --------------------------------------------------------------------------- (b) parsing
@pytest.mark.parametrize(
    "url,base",
    [(a.url, a.base) for a in ARMS.values()] + [(f"package://{PKG}/cell/table.sdf", None)],
)
def test_shipped_models_parse_and_every_link_has_collision_geometry(url, base):
    model = Model(url, base)
    plant, inspector = model.plant, model.inspector
    checked = 0
    for index in plant.GetBodyIndices(model.instance):
        body = plant.get_body(index)
        frame_id = plant.GetBodyFrameIdOrThrow(index)
        shown = inspector.NumGeometriesForFrameWithRole(frame_id, Role.kIllustration)
        if shown == 0 and body.default_mass() == 0:
            continue  # a frame-only link (base, ee): nothing to collide with
        assert plant.GetCollisionGeometriesForBody(body), f"{url}: {body.name()} has none"
        checked += 1
    assert checked >= (8 if base is not None else 1)


def test_every_arm_link_has_collision_geometry(arm):
    spec, model = arm
    for link in spec.links:
        body = model.plant.GetBodyByName(link)
        assert model.plant.GetCollisionGeometriesForBody(body), link


# --------------------------------------------------------------------------- (a) coverage
def test_iiwa_covers_drake_primitive_collision_geometry(drake_models):
    """Points on and in every collision shape of Drake's iiwa14_primitive_collision.urdf
    (its cylinders and the convex hulls of its link-6/7 meshes, which Drake's queries use)
    lie inside a collision shape of the same link of ours, at several configurations."""
    rng = np.random.default_rng(11)
    reference = Model(DRAKE_PRIMITIVE_URL, "base", drake_models=drake_models)
    ours = Model(ARMS["iiwa14"].url, "base")
    points = _shape_points_by_link(reference, 120, rng)
    assert set(points) == set(ARMS["iiwa14"].links)
    worst: dict[str, float] = {}
    for q in [np.zeros(7), ours.random_q(rng), ours.random_q(rng)]:
        query = ours.query(q)
        for link, p_B in points.items():
            X_WB = ours.plant.EvalBodyPoseInWorld(
                ours.plant_context, ours.plant.GetBodyByName(link)
            )
            d = _signed_distance_to_link(ours, query, X_WB.multiply(p_B.T).T, link)
            worst[link] = max(worst.get(link, -np.inf), float(d.max()))
    print(
        "\nworst signed distance of Drake's points to ours [mm]:",
        {k: round(v * 1e3, 3) for k, v in sorted(worst.items())},
    )
    assert all(v <= 1e-9 for v in worst.values()), worst


# --------------------------------------------------------------------------- self-collision
def _contact_statistics(model: Model, samples: int, seed: int) -> dict[tuple[str, str], float]:
    """Fraction of uniform joint-limit samples in which each link pair penetrates,
    with every collision filter lifted (in a context of its own)."""
    context = model.diagram.CreateDefaultContext()
    plant_context = model.plant.GetMyContextFromRoot(context)
    model.scene_graph.collision_filter_manager(
        model.scene_graph.GetMyMutableContextFromRoot(context)
    ).Apply(CollisionFilterDeclaration().AllowWithin(GeometrySet(model.collision_ids())))
    rng = np.random.default_rng(seed)
    counts: dict[tuple[str, str], int] = {}
    for _ in range(samples):
        model.plant.SetPositions(plant_context, model.random_q(rng))
        query = model.plant.get_geometry_query_input_port().Eval(plant_context)
        touching = {
            tuple(sorted((model.body_of(c.id_A), model.body_of(c.id_B))))
            for c in query.ComputePointPairPenetration()
        }
        for pair in touching:
            if pair[0] != pair[1]:
                counts[pair] = counts.get(pair, 0) + 1
    return {pair: n / samples for pair, n in counts.items()}


def _filtered_link_pairs(model: Model) -> set[tuple[str, str]]:
    """Link pairs whose collision shapes are all filtered against each other."""
    by_link: dict[str, list] = {}
    for gid in model.collision_ids():
        by_link.setdefault(model.body_of(gid), []).append(gid)
    filtered = set()
    for a, b in itertools.combinations(sorted(by_link), 2):
        flags = {model.inspector.CollisionFiltered(x, y) for x in by_link[a] for y in by_link[b]}
        assert len(flags) == 1, f"{a}-{b}: some shape pairs filtered, some not"
        if flags == {True}:
            filtered.add((a, b))
    return filtered


def test_filtered_pairs_are_exactly_the_pairs_always_in_contact(arm):
    """Filter only what always touches: a pair in contact at every sampled configuration
    is filtered (adjacent links, links 5 and 7), and every filtered pair is such a pair
    (a pair that is only sometimes in contact is checked)."""
    spec, model = arm
    samples = 400
    fraction = _contact_statistics(model, samples, seed=3)
    always = {pair for pair, f in fraction.items() if f == 1.0}
    sometimes = {pair: f for pair, f in fraction.items() if f < 1.0}
    percent = {f"{a}-{b}": round(100 * f, 2) for (a, b), f in sorted(sometimes.items())}
    print(
        f"\n{spec.url}: in contact at all {samples} samples: {sorted(always)}; "
        f"sometimes (%): {percent}"
    )
    filtered = _filtered_link_pairs(model)
    assert filtered == always
    links = spec.links
    adjacent = {(links[k], links[k + 1]) for k in range(len(links) - 1)}
    assert adjacent <= filtered
    assert filtered - adjacent == {(links[5], links[7])}


def test_rest_posture_is_free_of_self_collision(arm):
    spec, model = arm
    query = model.query(np.array(spec.rest))
    assert query.ComputePointPairPenetration() == []
    distances = query.ComputeSignedDistancePairwiseClosestPoints(max_distance=1.0)
    closest = min(distances, key=lambda d: d.distance)
    print(
        f"\n{spec.url}: rest posture clearance {closest.distance * 1e3:.1f} mm between "
        f"{model.body_of(closest.id_A)} and {model.body_of(closest.id_B)}"
    )
    assert closest.distance > 0.0


@pytest.mark.parametrize(
    "name,shoulder,upper_arm,forearm", [("iiwa14", 0.36, 0.42, 0.40), ("lwr4", 0.3105, 0.40, 0.39)]
)
def test_arm_folded_into_its_base_is_detected(name, shoulder, upper_arm, forearm):
    """J2 at 120° tilts the upper arm 30° below horizontal; J4 at −120° folds the forearm
    back 30° below horizontal the other way, so the wrist centre ends at
    z = shoulder − (upper_arm + forearm)/2 < 0, below the mounting plane, and the
    forearm (link 5) passes through the base. J4 at +120° instead points the forearm
    up: nothing touches the base."""
    spec = ARMS[name]
    model = Model(spec.url, spec.base)
    links = spec.links
    fold = 2 * math.pi / 3
    query = model.query(np.array([0, fold, 0, -fold, 0, 0, 0]))
    X_W6 = model.plant.EvalBodyPoseInWorld(model.plant_context, model.plant.GetBodyByName(links[6]))
    sin60 = math.sqrt(3) / 2
    np.testing.assert_allclose(
        np.abs(X_W6.translation()),
        [(upper_arm - forearm) * sin60, 0, abs(shoulder - (upper_arm + forearm) / 2)],
        atol=1e-9,
    )
    assert X_W6.translation()[2] < 0
    depth = {
        tuple(sorted((model.body_of(c.id_A), model.body_of(c.id_B)))): c.depth
        for c in query.ComputePointPairPenetration()
    }
    assert depth.get((links[0], links[5]), 0.0) > 0.02, depth
    query = model.query(np.array([0, fold, 0, fold, 0, 0, 0]))
    assert not [
        c
        for c in query.ComputePointPairPenetration()
        if links[0] in (model.body_of(c.id_A), model.body_of(c.id_B))
    ]


# --------------------------------------------------------------------------- collision_model
def test_capsules_contain_every_collision_shape(arm):
    spec, model = arm
    capsules = link_capsules(model.plant, model.scene_graph)
    ids = [
        gid
        for link in spec.links
        for gid in model.plant.GetCollisionGeometriesForBody(model.plant.GetBodyByName(link))
    ]
    assert len(capsules) == len(ids)
    assert capsules.geometry_ids == tuple(ids)
    assert capsules.geometry_names == tuple(model.inspector.GetName(g) for g in ids)
    rng = np.random.default_rng(5)
    ratios = {}
    for k, gid in enumerate(ids):
        assert capsules.body_names[k] == model.body_of(gid)
        assert capsules.body_index[k] == int(
            model.plant.GetBodyByName(capsules.body_names[k]).index()
        )
        shape = model.inspector.GetShape(gid)
        p_B = model.inspector.GetPoseInFrame(gid).multiply(_sample_shape(shape, 300, rng).T).T
        d = _capsule_distance(p_B, capsules.p_BA[k], capsules.p_BB[k], capsules.radius[k])
        assert d.max() <= 1e-9, (capsules.geometry_names[k], d.max())
        ratios[capsules.geometry_names[k]] = capsules.volumes()[k] / _shape_volume(shape)
    total = capsules.volumes().sum() / sum(_shape_volume(model.inspector.GetShape(g)) for g in ids)
    print(
        f"\n{spec.url}: capsule/shape volume ratio {total:.2f} overall, per shape "
        f"{ {n.split('::')[-1]: round(float(r), 2) for n, r in ratios.items()} }"
    )
    # Exact for capsules and spheres; a cylinder's or box's capsule adds at most its caps.
    assert min(ratios.values()) >= 1.0 - 1e-9
    assert max(ratios.values()) < 2.0
    assert total < 1.5


def test_capsules_pass_through_capsules_and_spheres_exactly(arm):
    """For our capsule and sphere shapes the approximation is the shape itself: its
    distance to random points matches Drake's signed distance (frames, ends, radius)."""
    spec, model = arm
    capsules = link_capsules(model.plant, model.scene_graph)
    rng = np.random.default_rng(8)
    q = model.random_q(rng)
    query = model.query(q)
    exact = 0
    for k, gid in enumerate(capsules.geometry_ids):
        if not isinstance(model.inspector.GetShape(gid), (Capsule, Sphere)):
            continue
        X_WB = model.plant.EvalBodyPoseInWorld(
            model.plant_context, model.plant.GetBodyByName(capsules.body_names[k])
        )
        centre = X_WB.multiply((capsules.p_BA[k] + capsules.p_BB[k]) / 2)
        p_W = centre + rng.uniform(-0.15, 0.15, (50, 3))
        ours = _capsule_distance(
            p_W,
            X_WB.multiply(capsules.p_BA[k]),
            X_WB.multiply(capsules.p_BB[k]),
            capsules.radius[k],
        )
        drake = [
            [r.distance for r in query.ComputeSignedDistanceToPoint(p, 1.0) if r.id_G == gid][0]
            for p in p_W
        ]
        np.testing.assert_allclose(ours, drake, atol=1e-9)
        exact += 1
    assert exact >= 3


def test_capsules_of_drake_primitive_model_contain_its_meshes(drake_models):
    """Cylinders and meshes (through their convex hulls) of a user's plant."""
    model = Model(DRAKE_PRIMITIVE_URL, "base", drake_models=drake_models)
    capsules = link_capsules(model.plant, model.scene_graph)
    rng = np.random.default_rng(2)
    kinds = set()
    ratios = []
    for k in range(len(capsules)):
        gid = capsules.geometry_ids[k]
        shape = model.inspector.GetShape(gid)
        kinds.add(type(shape).__name__)
        hull = model.inspector.GetConvexHull(gid) if isinstance(shape, (Mesh, Convex)) else None
        p_B = model.inspector.GetPoseInFrame(gid).multiply(_sample_shape(shape, 200, rng, hull).T).T
        d = _capsule_distance(p_B, capsules.p_BA[k], capsules.p_BB[k], capsules.radius[k])
        assert d.max() <= 1e-9, (capsules.body_names[k], d.max())
        ratios.append(capsules.volumes()[k] / _shape_volume(shape, hull))
    print(f"\nDrake's iiwa14 primitive model: capsule/shape volume ratios {np.round(ratios, 2)}")
    assert kinds == {"Cylinder", "Mesh"}
    assert min(ratios) >= 1.0 and max(ratios) < 2.0


def test_box_becomes_the_smallest_capsule_along_its_long_axis():
    """Known answer: a 0.4 × 0.1 × 0.1 m box; along x the corners sit √2·0.05 m off the
    axis, so R ≥ 0.0707 m, and the least volume is along x (not across)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("bar", SpatialInertia.SolidBoxWithMass(1.0, 0.4, 0.1, 0.1))
    plant.RegisterCollisionGeometry(
        body, RigidTransform([0, 0, 0.5]), Box(0.4, 0.1, 0.1), "bar", ProximityProperties()
    )
    plant.Finalize()
    capsules = link_capsules(plant, scene_graph, padding=0.01)
    (axis,) = np.flatnonzero(np.abs(capsules.p_BB[0] - capsules.p_BA[0]) > 1e-9)
    assert axis == 0
    np.testing.assert_allclose(capsules.p_BA[0][1:], [0, 0.5], atol=1e-12)
    r = capsules.radius[0] - 0.01
    assert 0.05 * math.sqrt(2) <= r <= 0.05 * math.sqrt(2) * 1.05
    # The segment is as short as the corners allow for that radius.
    half = abs(capsules.p_BB[0][0] - capsules.p_BA[0][0]) / 2
    np.testing.assert_allclose(half + math.sqrt(r**2 - 2 * 0.05**2), 0.2, atol=1e-12)


def test_link_capsules_errors():
    plant = MultibodyPlant(0.0)
    with pytest.raises(RobotModelError, match="finalized"):
        link_capsules(plant, plant)  # type: ignore[arg-type]
    plant.Finalize()
    with pytest.raises(RobotModelError, match="not registered with a SceneGraph"):
        link_capsules(plant, plant)  # type: ignore[arg-type]
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    body = plant.AddRigidBody("egg", SpatialInertia.SolidSphereWithMass(1.0, 0.1))
    plant.RegisterCollisionGeometry(
        body, RigidTransform(), Ellipsoid(0.1, 0.2, 0.3), "egg_shell", ProximityProperties()
    )
    plant.Finalize()
    with pytest.raises(RobotModelError, match="body 'egg', geometry '.*egg_shell'.*Ellipsoid"):
        link_capsules(plant, scene_graph)
    with pytest.raises(InvalidInputError, match="padding"):
        link_capsules(plant, scene_graph, padding=-0.01)
    with pytest.raises(InvalidInputError, match="radius must be finite and > 0"):
        LinkCapsules(
            np.zeros(1, int),
            np.zeros((1, 3)),
            np.zeros((1, 3)),
            np.zeros(1),
            ("b",),
            ("g",),
            (None,),
        )
    with pytest.raises(InvalidInputError, match="expected body_index"):
        LinkCapsules(
            np.zeros(2, int), np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1), ("b",), ("g",), ()
        )


def test_model_instances_select_the_robot():
    builder = RobotDiagramBuilder(time_step=0.0)
    parser = builder.parser()
    register_package(parser.package_map(), PKG, models_path())
    (iiwa,) = parser.AddModels(url=ARMS["iiwa14"].url)
    (table,) = parser.AddModels(url=f"package://{PKG}/cell/table.sdf")
    plant = builder.plant()
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", iiwa))
    plant.WeldFrames(
        plant.world_frame(), plant.GetFrameByName("table_top", table), RigidTransform([1.0, 0, 0])
    )
    diagram = builder.Build()
    everything = link_capsules(plant, diagram.scene_graph())
    robot = link_capsules(plant, diagram.scene_graph(), model_instances=[iiwa])
    assert "table_top" in everything.body_names and "table_top" not in robot.body_names
    assert set(robot.body_names) == set(ARMS["iiwa14"].links)
    only_wrist = robot.for_bodies([int(plant.GetBodyByName("iiwa_link_7").index())])
    assert only_wrist.body_names == ("iiwa_link_7",)
    np.testing.assert_array_equal(only_wrist.radius, robot.radius[-1:])
