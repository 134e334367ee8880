"""Tests for the robot and cell models in models/ (ROS package `drake_collab_models`).

Uses pydrake directly (no drake_collab code), so the models can be checked on
their own. The iiwa reference test compares against Drake's own iiwa14 model
from ../shared/drake_models (or $DRAKE_MODELS_PATH) and is skipped if absent.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Role
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import RevoluteJoint
from pydrake.systems.framework import DiagramBuilder

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
PKG = "drake_collab_models"
IIWA_URL = f"package://{PKG}/kuka_iiwa14/iiwa14.urdf"
LWR_URL = f"package://{PKG}/kuka_lwr4/lwr4plus.urdf"
TABLE_URL = f"package://{PKG}/cell/table.sdf"
DRAKE_IIWA_URL = "package://drake_models/iiwa_description/urdf/iiwa14_no_collision.urdf"

IIWA_FRAMES = [f"iiwa_link_{k}" for k in range(8)] + ["iiwa_link_ee"]
IIWA_EXTRA_FRAMES = ["iiwa_link_ee_kuka", "iiwa_frame_ee"]  # compared when both models have them

LWR_LIMITS_DEG = [170, 120, 170, 120, 170, 120, 170]
LWR_SPEEDS_DEG = [110, 110, 128, 128, 204, 184, 184]
LWR_AXES = [(0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1)]

IIWA_LIMITS_DEG = [170, 120, 170, 120, 170, 120, 175]
IIWA_SPEEDS_DEG = [85, 85, 100, 75, 130, 135, 135]


# --------------------------------------------------------------------------- helpers
def _add_our_package(parser: Parser) -> None:
    parser.package_map().Add(PKG, str(MODELS_DIR))


def _drake_models_dir() -> Path:
    env = os.environ.get("DRAKE_MODELS_PATH")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2] / "shared" / "drake_models"


def _load_arm(
    url: str, base: str, *, drake_models: Path | None = None, with_scene_graph: bool = False
):
    """Return (plant, model, diagram-or-None) with `base` welded to the world."""
    diagram = None
    if with_scene_graph:
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    else:
        plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    _add_our_package(parser)
    if drake_models is not None:
        pm = parser.package_map()
        if pm.Contains("drake_models"):
            pm.Remove("drake_models")  # the default entry is a remote download
        pm.Add("drake_models", str(drake_models))
    (model,) = parser.AddModels(url=url)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base, model))
    plant.Finalize()
    if with_scene_graph:
        diagram = builder.Build()
    return plant, model, diagram


def _rot_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    """Angle of R_a^T R_b, robust near zero: ||R_a - R_b||_F = 2*sqrt(2)*sin(theta/2)."""
    s = np.linalg.norm(R_a - R_b) / (2.0 * math.sqrt(2.0))
    return 2.0 * math.asin(min(1.0, s))


def _revolute_joints(plant, model, prefix):
    joints = [plant.GetJointByName(f"{prefix}_joint_{k}", model) for k in range(1, 8)]
    assert all(isinstance(j, RevoluteJoint) for j in joints)
    return joints


def _pose(plant, ctx, frame_name, model) -> RigidTransform:
    return plant.GetFrameByName(frame_name, model).CalcPoseInWorld(ctx)


def _origin(plant, ctx, frame_name, model) -> np.ndarray:
    return _pose(plant, ctx, frame_name, model).translation()


def _check_mass_properties(plant, model, prefix):
    """Links {prefix}_link_0..7 carry mass; anything else must be a welded frame-only link."""
    links = {f"{prefix}_link_{k}" for k in range(8)}
    total = 0.0
    for bi in plant.GetBodyIndices(model):
        body = plant.get_body(bi)
        if body.name() not in links:
            # e.g. `base`, `*_link_ee`: massless frame links on fixed joints (as in Drake's iiwa)
            joint = [
                plant.get_joint(ji)
                for ji in plant.GetJointIndices(model)
                if plant.get_joint(ji).child_body().index() == bi
            ]
            if body.default_mass() == 0.0:
                assert len(joint) == 1 and joint[0].type_name() == "weld", body.name()
                assert not plant.GetCollisionGeometriesForBody(body), body.name()
            total += body.default_mass()
            continue
        links.discard(body.name())
        m = body.default_mass()
        assert m > 0.0, f"{body.name()} has mass {m}"
        M = body.default_spatial_inertia()
        I_o = M.CalcRotationalInertia().CopyToFullMatrix3()  # about the body origin
        I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
        for J in (I_o, I_cm):
            eig = np.linalg.eigvalsh(J)
            assert eig.min() > 1e-6, f"{body.name()} inertia not positive definite: {eig}"
            # triangle inequality of principal moments (physical validity)
            assert eig[0] + eig[1] >= eig[2] - 1e-12, body.name()
        assert M.IsPhysicallyValid(), body.name()
        total += m
    assert not links, f"missing links {links}"
    return total


# --------------------------------------------------------------------------- package / parsing
def test_package_xml_registers_package():
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(MODELS_DIR / "package.xml"))
    assert Path(parser.package_map().GetPath(PKG)).resolve() == MODELS_DIR
    assert (MODELS_DIR / "__init__.py").is_file()


@pytest.mark.parametrize("url", [IIWA_URL, LWR_URL, TABLE_URL])
def test_models_parse_and_finalize(url):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(plant)
    _add_our_package(parser)
    models = parser.AddModels(url=url)
    assert len(models) == 1
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    assert inspector.num_geometries() > 0
    n_coll = len(inspector.GetAllGeometryIds(Role.kProximity))
    n_vis = len(inspector.GetAllGeometryIds(Role.kIllustration))
    assert n_coll > 0 and n_vis > 0
    builder.Build()


def test_table_dimensions():
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    parser = Parser(plant)
    _add_our_package(parser)
    (model,) = parser.AddModels(url=TABLE_URL)
    assert plant.GetModelInstanceName(model) == "table"
    top = plant.GetBodyByName("table_top", model)
    plant.WeldFrames(plant.world_frame(), top.body_frame())
    plant.Finalize()
    inspector = scene_graph.model_inspector()
    # Body frame coincides with the model frame (centre of the floor footprint).
    X_MB = plant.GetFrameByName("table_top", model).GetFixedPoseInBodyFrame()
    assert np.allclose(X_MB.GetAsMatrix4(), np.eye(4))
    corners = []
    for gid in plant.GetCollisionGeometriesForBody(top):
        shape = inspector.GetShape(gid)
        assert isinstance(shape, Box)
        X_BG = inspector.GetPoseInFrame(gid)
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        for sx in (-1, 1):
            for sy in (-1, 1):
                for sz in (-1, 1):
                    corners.append(X_BG.multiply(half * np.array([sx, sy, sz])))
    corners = np.array(corners)
    assert len(plant.GetCollisionGeometriesForBody(top)) == 5  # top + 4 legs
    np.testing.assert_allclose(corners.max(axis=0), [0.6, 0.4, 0.75], atol=1e-12)
    np.testing.assert_allclose(corners.min(axis=0), [-0.6, -0.4, 0.0], atol=1e-12)
    # Top thickness 3-4 cm: the largest box is the top.
    boxes = [inspector.GetShape(g) for g in plant.GetCollisionGeometriesForBody(top)]
    top_box = max(boxes, key=lambda b: b.width() * b.depth())
    assert (top_box.width(), top_box.depth()) == pytest.approx((1.2, 0.8))
    assert 0.03 <= top_box.height() <= 0.04
    # Plausible mass and inertia.
    assert 15.0 < top.default_mass() < 60.0
    M = top.default_spatial_inertia()
    assert M.IsPhysicallyValid()
    I_cm = M.Shift(M.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    assert np.linalg.eigvalsh(I_cm).min() > 0.1


# --------------------------------------------------------------------------- iiwa14
def test_iiwa_matches_drake_reference():
    ref_dir = _drake_models_dir()
    ref_file = ref_dir / "iiwa_description" / "urdf" / "iiwa14_no_collision.urdf"
    if not ref_file.is_file():
        pytest.skip(
            f"Drake's model package not found at {ref_dir}; the reference test needs "
            "../shared/drake_models (or set DRAKE_MODELS_PATH)"
        )
    ours, m_o, _ = _load_arm(IIWA_URL, "base")
    ref, m_r, _ = _load_arm(DRAKE_IIWA_URL, "base", drake_models=ref_dir)
    assert ours.num_positions() == ref.num_positions() == 7

    # Same joint names, in the same order, with the same limits.
    j_o = _revolute_joints(ours, m_o, "iiwa")
    j_r = _revolute_joints(ref, m_r, "iiwa")
    for a, b in zip(j_o, j_r, strict=True):
        assert a.position_start() == b.position_start()
        np.testing.assert_allclose(
            a.position_lower_limits(), b.position_lower_limits(), atol=1e-9, rtol=0
        )
        np.testing.assert_allclose(
            a.position_upper_limits(), b.position_upper_limits(), atol=1e-9, rtol=0
        )
        np.testing.assert_allclose(
            a.velocity_upper_limits(), b.velocity_upper_limits(), atol=1e-6, rtol=0
        )
        np.testing.assert_allclose(
            a.velocity_lower_limits(), b.velocity_lower_limits(), atol=1e-6, rtol=0
        )
    np.testing.assert_allclose(
        ours.GetPositionLowerLimits(), ref.GetPositionLowerLimits(), atol=1e-9, rtol=0
    )
    np.testing.assert_allclose(
        ours.GetPositionUpperLimits(), ref.GetPositionUpperLimits(), atol=1e-9, rtol=0
    )
    np.testing.assert_allclose(
        ours.GetVelocityUpperLimits(), ref.GetVelocityUpperLimits(), atol=1e-6, rtol=0
    )

    frames = list(IIWA_FRAMES)
    for name in IIWA_EXTRA_FRAMES:
        if ours.HasFrameNamed(name, m_o) and ref.HasFrameNamed(name, m_r):
            frames.append(name)

    ctx_o, ctx_r = ours.CreateDefaultContext(), ref.CreateDefaultContext()
    lo, hi = ours.GetPositionLowerLimits(), ours.GetPositionUpperLimits()
    rng = np.random.default_rng(20240611)
    qs = [np.zeros(7), lo, hi] + [rng.uniform(lo, hi) for _ in range(200)]
    worst_p = worst_r = 0.0
    for q in qs:
        ours.SetPositions(ctx_o, q)
        ref.SetPositions(ctx_r, q)
        for name in frames:
            X_o = _pose(ours, ctx_o, name, m_o)
            X_r = _pose(ref, ctx_r, name, m_r)
            dp = np.linalg.norm(X_o.translation() - X_r.translation())
            dr = _rot_angle(X_o.rotation().matrix(), X_r.rotation().matrix())
            worst_p, worst_r = max(worst_p, dp), max(worst_r, dr)
            assert dp < 1e-9, f"{name} position differs by {dp} m at q={q}"
            assert dr < 1e-9, f"{name} orientation differs by {dr} rad at q={q}"
    assert worst_p < 1e-9 and worst_r < 1e-9


def test_iiwa_limits_from_datasheet():
    plant, model, _ = _load_arm(IIWA_URL, "base")
    np.testing.assert_allclose(
        plant.GetPositionUpperLimits(), np.radians(IIWA_LIMITS_DEG), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        plant.GetPositionLowerLimits(), -np.radians(IIWA_LIMITS_DEG), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        plant.GetVelocityUpperLimits(), np.radians(IIWA_SPEEDS_DEG), atol=1e-12, rtol=0
    )
    for j in _revolute_joints(plant, model, "iiwa"):
        ax = j.revolute_axis()
        np.testing.assert_allclose(ax, [0, 0, 1], atol=1e-15)  # local z in its frame
    assert plant.num_actuators() == 7
    np.testing.assert_allclose(
        [plant.get_joint_actuator(i).effort_limit() for i in plant.GetJointActuatorIndices()],
        [320, 320, 176, 176, 110, 40, 40],
    )


def test_iiwa_kinematic_distances_at_zero():
    plant, model, _ = _load_arm(IIWA_URL, "base")
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.zeros(7))
    o = {k: _origin(plant, ctx, f"iiwa_link_{k}", model) for k in range(8)}
    flange = _origin(plant, ctx, "iiwa_link_ee", model)
    assert np.linalg.norm(o[0]) < 1e-15  # base welded at the world origin
    # Joint-frame origins: J2 = link 2, J4 = link 4, J6 = link 6 (axes intersect there).
    assert np.linalg.norm(o[2] - o[0]) == pytest.approx(0.36, abs=1e-12)
    assert np.linalg.norm(o[4] - o[2]) == pytest.approx(0.42, abs=1e-12)
    assert np.linalg.norm(o[6] - o[4]) == pytest.approx(0.40, abs=1e-12)
    assert np.linalg.norm(flange - o[6]) == pytest.approx(0.126, abs=1e-12)
    # Straight up at q = 0: flange at 1.306 m.
    np.testing.assert_allclose(flange, [0, 0, 0.36 + 0.42 + 0.40 + 0.126], atol=1e-12)
    # J2/J4/J6 axes are horizontal, J1/J3/J5/J7 vertical at q = 0.
    for k in range(1, 8):
        z = _pose(plant, ctx, f"iiwa_link_{k}", model).rotation().matrix()[:, 2]
        if k % 2:
            assert abs(z[2]) == pytest.approx(1.0, abs=1e-12)
        else:
            assert abs(z[2]) < 1e-12
    # Flange: iiwa_link_ee x axis points out of the flange (ROS tool0 convention, as Drake).
    R_ee = _pose(plant, ctx, "iiwa_link_ee", model).rotation().matrix()
    np.testing.assert_allclose(R_ee[:, 0], [0, 0, 1], atol=1e-12)


def test_iiwa_mass_properties():
    plant, model, _ = _load_arm(IIWA_URL, "base")
    total = _check_mass_properties(plant, model, "iiwa")
    assert 28.0 <= total <= 32.0, total


# --------------------------------------------------------------------------- LWR 4+
def test_lwr_zero_configuration():
    plant, model, _ = _load_arm(LWR_URL, "lwr_link_0")
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, np.zeros(7))
    z = {k: _origin(plant, ctx, f"lwr_link_{k}", model) for k in range(8)}
    flange = _origin(plant, ctx, "lwr_link_ee", model)
    expected_heights = [0.0, 0.11, 0.3105, 0.5105, 0.7105, 0.9105, 1.1005, 1.1005]
    for k, h in enumerate(expected_heights):
        np.testing.assert_allclose(z[k], [0, 0, h], atol=1e-12, err_msg=f"lwr_link_{k}")
    np.testing.assert_allclose(flange, [0, 0, 1.1785], atol=1e-12)
    # Every link frame (and the flange frame) is aligned with the world at q = 0.
    for name in [f"lwr_link_{k}" for k in range(8)] + ["lwr_link_ee"]:
        R = _pose(plant, ctx, name, model).rotation().matrix()
        np.testing.assert_allclose(R, np.eye(3), atol=1e-15, err_msg=name)
    # Joint axes in the world at q = 0.
    for j, axis in zip(_revolute_joints(plant, model, "lwr"), LWR_AXES, strict=True):
        R_WF = j.frame_on_parent().CalcRotationMatrixInWorld(ctx).matrix()
        np.testing.assert_allclose(R_WF @ j.revolute_axis(), axis, atol=1e-15, err_msg=j.name())


def test_lwr_limits():
    plant, model, _ = _load_arm(LWR_URL, "lwr_link_0")
    np.testing.assert_allclose(
        plant.GetPositionUpperLimits(), np.radians(LWR_LIMITS_DEG), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        plant.GetPositionLowerLimits(), -np.radians(LWR_LIMITS_DEG), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        plant.GetVelocityUpperLimits(), np.radians(LWR_SPEEDS_DEG), atol=1e-12, rtol=0
    )
    np.testing.assert_allclose(
        plant.GetVelocityLowerLimits(), -np.radians(LWR_SPEEDS_DEG), atol=1e-12, rtol=0
    )
    assert plant.num_actuators() == 7


def test_lwr_known_forward_kinematics():
    plant, model, _ = _load_arm(LWR_URL, "lwr_link_0")
    ctx = plant.CreateDefaultContext()
    j2 = np.array([0, 0, 0.3105])
    reach = 1.1785 - 0.3105  # J2 -> flange, 0.868 m

    # q2 = +90 deg about -y: z rotates onto -x (R_{-y}(90) e_z = -e_x).
    q = np.zeros(7)
    q[1] = np.pi / 2
    plant.SetPositions(ctx, q)
    X = _pose(plant, ctx, "lwr_link_ee", model)
    np.testing.assert_allclose(X.translation(), j2 + [-reach, 0, 0], atol=1e-12)
    np.testing.assert_allclose(X.rotation().matrix()[:, 2], [-1, 0, 0], atol=1e-12)

    # q4 = +90 deg about +y: the forearm from J4 (0.7105) swings onto +x.
    q = np.zeros(7)
    q[3] = np.pi / 2
    plant.SetPositions(ctx, q)
    p = _origin(plant, ctx, "lwr_link_ee", model)
    np.testing.assert_allclose(p, [1.1785 - 0.7105, 0, 0.7105], atol=1e-12)

    # q1 = q2 = 90 deg: R_z(90) R_{-y}(90) e_z = R_z(90) (-e_x) = -e_y.
    q = np.zeros(7)
    q[0] = q[1] = np.pi / 2
    plant.SetPositions(ctx, q)
    p = _origin(plant, ctx, "lwr_link_ee", model)
    np.testing.assert_allclose(p, j2 + [0, -reach, 0], atol=1e-12)

    # Spherical wrist: J6 and J7 origins coincide for any q.
    rng = np.random.default_rng(7)
    for _ in range(20):
        plant.SetPositions(
            ctx, rng.uniform(plant.GetPositionLowerLimits(), plant.GetPositionUpperLimits())
        )
        p6 = _origin(plant, ctx, "lwr_link_6", model)
        p7 = _origin(plant, ctx, "lwr_link_7", model)
        assert np.linalg.norm(p6 - p7) < 1e-12
        assert np.linalg.norm(_origin(plant, ctx, "lwr_link_ee", model) - p7) == pytest.approx(
            0.078, abs=1e-12
        )


def test_lwr_mass_properties():
    plant, model, _ = _load_arm(LWR_URL, "lwr_link_0")
    total = _check_mass_properties(plant, model, "lwr")
    assert 15.0 <= total <= 17.0, total


# --------------------------------------------------------------------------- geometry sanity
@pytest.mark.parametrize("url,base", [(IIWA_URL, "base"), (LWR_URL, "lwr_link_0")])
def test_no_self_collision_at_zero(url, base):
    """The primitives of non-adjacent links do not overlap in the upright pose."""
    plant, model, diagram = _load_arm(url, base, with_scene_graph=True)
    ctx = diagram.CreateDefaultContext()
    pctx = plant.GetMyContextFromRoot(ctx)
    plant.SetPositions(pctx, np.zeros(plant.num_positions()))
    query = plant.get_geometry_query_input_port().Eval(pctx)
    pairs = query.ComputePointPairPenetration()
    inspector = query.inspector()
    names = [
        (
            plant.GetBodyFromFrameId(inspector.GetFrameId(p.id_A)).name(),
            plant.GetBodyFromFrameId(inspector.GetFrameId(p.id_B)).name(),
        )
        for p in pairs
    ]
    assert names == []
    # Every arm link carries collision geometry with a link-like radius.
    for bi in plant.GetBodyIndices(model):
        body = plant.get_body(bi)
        if body.default_mass() > 0:
            assert plant.GetCollisionGeometriesForBody(body), body.name()
