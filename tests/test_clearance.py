"""Clearances: exact SceneGraph numbers (clearance.py) and the batched approximation.

Known answers use a probe arm whose shapes make the distances computable by hand:
joint 1 about z at the base, joint 2 about y at z = 1 m, a capsule link (radius
0.05 m, axis along x from 0.1 m to 0.5 m), joint 3 about y at x = 0.6 m and a
sphere (radius 0.04 m) 0.1 m beyond it; link 1 carries a sphere (radius 0.05 m)
at z = 1.2 m, non-adjacent to the tip sphere.
"""

import dataclasses
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import Box, Capsule, Cylinder, Sphere
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.clearance import (
    ClearanceApproximation,
    Obstacles,
    clearance_penalty,
    segment_box,
    segment_point,
    segment_segment,
)
from drake_collab.drake.clearance import (
    cell_clearance,
    handover_frames,
    human_clearance,
    partner_bodies,
    partner_geometry,
    robot_bodies,
    robot_geometries,
    self_clearance,
)
from drake_collab.drake.robot import load_robot
from drake_collab.exceptions import ConfigError, InvalidInputError
from drake_collab.schema.cell import (
    BoxObstacle,
    Cell,
    CylinderObstacle,
    Pedestal,
    SphereObstacle,
    Table,
)
from drake_collab.schema.clearance import HandoverZone

_INERTIA = (
    '<inertial><mass value="1"/>'
    '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
)
_LIMIT = '<limit lower="-3.2" upper="3.2" velocity="1" effort="1"/>'
PROBE_URDF = f"""<?xml version="1.0"?>
<robot name="probe" xmlns:drake="http://drake.mit.edu">
  <link name="base"/>
  <link name="link1">{_INERTIA}
    <collision name="head"><origin xyz="0 0 1.7"/><geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <axis xyz="0 0 1"/>{_LIMIT}</joint>
  <link name="link2">{_INERTIA}
    <collision name="arm"><origin xyz="0.3 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.05" length="0.4"/></geometry></collision>
  </link>
  <joint name="j2" type="revolute"><origin xyz="0 0 1.0"/><parent link="link1"/>
    <child link="link2"/><axis xyz="0 1 0"/>{_LIMIT}</joint>
  <link name="link3">{_INERTIA}
    <collision name="tip"><origin xyz="0.1 0 0"/><geometry><sphere radius="0.04"/></geometry>
    </collision>
  </link>
  <joint name="j3" type="revolute"><origin xyz="0.6 0 0"/><parent link="link2"/>
    <child link="link3"/><axis xyz="0 1 0"/>{_LIMIT}</joint>
</robot>
"""

# Top at 0.7 m, 0.3 m thick, wide enough to lie under every posture used.
PROBE_TABLE = Table(center=[0.5, 0.0], size=[3.0, 3.0], height=0.7, thickness=0.3)


@pytest.fixture(scope="module")
def probe_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("probe") / "probe.urdf"
    path.write_text(PROBE_URDF)
    return path


@pytest.fixture(scope="module")
def probe(probe_file: Path):
    return load_robot(
        probe_file, end_effector="link3", cell=Cell(tables=[PROBE_TABLE], work_spots=[])
    )


@pytest.fixture(scope="module")
def bare_probe(probe_file: Path):
    return load_robot(probe_file, end_effector="link3")


@pytest.fixture(scope="module")
def iiwa_cell():
    cell = Cell(
        tables=[Table(center=[0.65, 0.0], size=[0.6, 0.9], height=0.45)],
        cylinders=[CylinderObstacle(center=[0.0, 0.65, 0.8], radius=0.05, length=1.2)],
        spheres=[SphereObstacle(center=[-0.55, 0.0, 0.9], radius=0.1)],
        pedestal=Pedestal(radius=0.2, height=0.5),
        work_spots=[],
    )
    return load_robot("iiwa14", cell=cell)


@pytest.fixture(scope="module")
def iiwa_approximation(iiwa_cell):
    return ClearanceApproximation(iiwa_cell)


def _top_z(shape, X_WG: RigidTransform) -> float:
    """The highest z [m] of a shape (its support point along +z)."""
    R, p = X_WG.rotation().matrix(), X_WG.translation()
    if isinstance(shape, Sphere):
        return p[2] + shape.radius()
    if isinstance(shape, (Cylinder, Capsule)):
        uz = abs(R[2, 2])
        cap = (
            shape.radius() if isinstance(shape, Capsule) else shape.radius() * math.sqrt(1 - uz**2)
        )
        return p[2] + 0.5 * shape.length() * uz + cap
    assert isinstance(shape, Box)
    half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
    return p[2] + float(np.abs(R[2]) @ half)


# --------------------------------------------------------------------------- cell: known answers
def test_probe_above_the_table_clears_it_by_the_measured_height(probe):
    # Level arm at z = 1 m: the capsule's underside is at 0.95 m, the table top at 0.7 m.
    q = np.array([[0.0, 0.0, 0.0], [1.3, 0.0, 0.0], [-2.0, 0.0, -0.4]])  # tip tilted up
    np.testing.assert_allclose(cell_clearance(probe, q), 0.25, atol=1e-3)
    # Arm tilted down by 0.2 rad, tip level again: the tip sphere's centre is at the height
    # of joint 3, 1 − 0.6 sin 0.2 (lower than the capsule's underside, 1 − 0.5 sin 0.2 − 0.05).
    tilted = cell_clearance(probe, [0.0, 0.2, -0.2])
    np.testing.assert_allclose(tilted, [1.0 - 0.6 * math.sin(0.2) - 0.04 - 0.7], atol=1e-3)


def test_probe_through_the_table_is_negative_by_the_depth(probe):
    # Tilted 30° down: the tip sphere's centre at z = 1 − 0.7 sin 30° = 0.65, 0.05 below the
    # top; its signed distance is −(0.05 + 0.04).
    d = cell_clearance(probe, [0.0, math.radians(30.0), 0.0])
    np.testing.assert_allclose(d, [-0.09], atol=1e-3)


def test_iiwa_under_a_ceiling_box_clears_it_by_the_gap_above_its_top():
    # A thin box over the upright arm (q = 0), bottom face at 1.45 m: the clearance is
    # that height minus the highest point of the arm's collision shapes.
    ceiling = Cell(boxes=[BoxObstacle(center=[0.0, 0.0, 1.5], size=[2.0, 2.0, 0.1])], work_spots=[])
    robot = load_robot("iiwa14", cell=ceiling)
    q = np.zeros(7)
    query = robot.query_object(q)
    inspector = query.inspector()
    top = max(
        _top_z(inspector.GetShape(g), query.GetPoseInWorld(g)) for g in robot_geometries(robot)
    )
    np.testing.assert_allclose(cell_clearance(robot, q), [1.45 - top], atol=1e-3)


def test_cell_clearance_needs_the_cell_in_the_diagram(bare_probe):
    with pytest.raises(InvalidInputError, match=r"load_robot\(\.\.\., cell=cell\)"):
        cell_clearance(bare_probe, np.zeros(3))
    with pytest.raises(InvalidInputError, match="no model instance 'shelf'"):
        cell_clearance(bare_probe, np.zeros(3), cell_geometry="shelf")


def test_postures_of_the_wrong_shape_or_not_finite_are_refused(probe):
    with pytest.raises(InvalidInputError, match=r"shape \(N, 3\).*j1, j2, j3"):
        cell_clearance(probe, np.zeros((4, 2)))
    q = np.zeros((3, 3))
    q[2, 1] = np.nan
    with pytest.raises(InvalidInputError, match="frame 2 is not finite"):
        self_clearance(probe, q)


# --------------------------------------------------------------------------- self: known answers
def test_self_clearance_between_non_adjacent_links(probe):
    # The head sphere (link 1) at (0, 0, 1.7), r 0.05; the tip sphere (link 3) r 0.04.
    q = [[0.0, 0.0, -math.pi / 2], [0.0, -math.pi / 2, math.pi], [0.0, -math.pi / 2, 0.0]]
    expected = [
        math.hypot(0.6, 0.6) - 0.09,  # tip pointing up: centre (0.6, 0, 1.1)
        0.2 - 0.09,  # arm straight up, tip folded back down: centre (0, 0, 1.5)
        -0.09,  # arm and tip straight up: the tip's centre is the head's
    ]
    # The arm capsule passes through the head there, but links 1 and 2 are adjacent: filtered.
    np.testing.assert_allclose(self_clearance(probe, q), expected, atol=1e-3)


def test_self_clearance_respects_the_models_filters(iiwa):
    # The iiwa's wrist links 5–7 are filtered; at the rest posture no unfiltered pair touches.
    d = self_clearance(iiwa, iiwa.rest_posture)
    assert d.shape == (1,) and 0.0 < d[0] < 0.5


def test_self_clearance_on_named_pairs_counts_those_pairs_only(probe, iiwa):
    q = [[0.0, 0.0, -math.pi / 2], [0.0, -math.pi / 2, 0.0]]
    every = self_clearance(probe, q)
    # Links 1 and 3 are the probe's only unfiltered pair, named in either order.
    for pairs in ([("link1", "link3")], [("link3", "link1")]):
        np.testing.assert_array_equal(self_clearance(probe, q, pairs=pairs), every)
    # None named, or only a pair Drake filters (adjacent links): nothing is counted.
    for pairs in ([], [("link1", "link2")]):
        assert np.isinf(self_clearance(probe, q, pairs=pairs)).all()
    # The pairs the search checks (three or more joints apart): farther than every
    # unfiltered pair where two links two joints apart are the closest.
    pairs = ClearanceApproximation(iiwa).self_pair_bodies
    chain = [body.name() for body in robot_bodies(iiwa)]
    assert pairs and all(abs(chain.index(a) - chain.index(b)) >= 3 for a, b in pairs)
    postures = iiwa.random_positions(np.random.default_rng(3), 40)
    searched = self_clearance(iiwa, postures, pairs=pairs)
    unfiltered = self_clearance(iiwa, postures)
    assert np.any(searched > unfiltered + 1e-3)


def test_a_robot_whose_search_checks_no_self_pair_is_reported_on_every_pair(bare_probe):
    # The probe's only unfiltered pair (links 1 and 3) is two joints apart: the search
    # keeps no pair clear, so the result reports Drake's every pair, not "nothing to check".
    from drake_collab import PlacementBounds, Trajectory, optimize_placement  # noqa: PLC0415

    assert ClearanceApproximation(bare_probe).self_pair_bodies == []
    q = np.array([[0.0, -math.pi / 2, 0.0], [0.0, -math.pi / 2, 0.1]])  # the tip in the head
    path = Trajectory(
        [0.0, 1.0], np.array([bare_probe.end_effector_pose(x).translation() for x in q])
    )
    pinned = PlacementBounds(x=(-1e-3, 1e-3), y=(-1e-3, 1e-3), yaw=(-1e-3, 1e-3))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the folded tip: requirements unmet, said)
        result = optimize_placement(path, robot=bare_probe, bounds=pinned, restarts=1,
                                    max_iterations=1, workers=1, progress=False)  # fmt: skip
    assert result.self_clearance is not None
    np.testing.assert_array_equal(result.self_clearance, self_clearance(bare_probe, result.q))
    assert np.isfinite(result.self_clearance).all()


# --------------------------------------------------------------------------- human: known answers
def test_human_sphere_and_capsules_known_answers(bare_probe):
    level = np.zeros((1, 3))
    # Wrist sphere (r 0.06) 0.3 m beside the capsule's middle: 0.3 − 0.05 − 0.06.
    hand = [[0.3, 0.3, 1.0]]
    np.testing.assert_allclose(
        human_clearance(bare_probe, level, human=hand, exempt_frames=()), [0.19], atol=1e-3
    )
    # A vertical forearm (r 0.045) 0.2 m beside the capsule, ending 0.05 m below its axis;
    # the hand capsule (r 0.05) continues it up to 0.05 m above; the wrist sphere far away.
    bodies = {"p/RFArm": [[0.3, 0.2, 0.6]], "p/RHand": [[0.3, 0.2, 0.95]]}
    far = [[3.0, 0.0, 1.0]]
    forearm_gap = math.hypot(0.2, 0.05)
    for segment_radius, expected in (
        (None, 0.2 - 0.05 - 0.05),  # the hand capsule
        (0.02, 0.2 - 0.05 - 0.02),
        ({"forearm": 0.1, "hand": 0.01}, forearm_gap - 0.05 - 0.1),  # now the forearm
    ):
        d = human_clearance(
            bare_probe, level, human=far, bodies=bodies, segment_radius=segment_radius,
            exempt_frames=(),
        )  # fmt: skip
        np.testing.assert_allclose(d, [expected], atol=1e-3)


def test_exact_human_clearance_matches_distance_to_point(iiwa):
    # The wrist sphere against Drake's own point query on the robot's scene graph.
    rng = np.random.default_rng(7)
    q = iiwa.random_positions(rng, 6)
    hand = rng.uniform([-0.5, -0.5, 0.3], [0.8, 0.8, 1.2], size=(6, 3))
    d = human_clearance(iiwa, q, human=hand, hand_radius=0.0, exempt_frames=())
    ours = set(robot_geometries(iiwa))
    for k in range(6):
        query = iiwa.query_object(q[k])
        expected = min(
            r.distance for r in query.ComputeSignedDistanceToPoint(hand[k]) if r.id_G in ours
        )
        assert d[k] == pytest.approx(expected, abs=1e-6)


def test_handover_zone_exempts_the_end_effector_only_while_the_hand_is_in_it(bare_probe):
    # The hand comes in along x to touch the tip sphere (centre (0.7, 0, 1), r 0.04).
    x = np.linspace(2.0, 0.8, 7)
    hand = np.column_stack([x, np.zeros(7), np.ones(7)])
    q = np.zeros((7, 3))
    strict = human_clearance(bare_probe, q, human=hand, exempt_frames=())
    np.testing.assert_allclose(strict, x - 0.7 - 0.1, atol=1e-3)
    zone = HandoverZone(radius=0.25)
    relaxed = human_clearance(bare_probe, q, human=hand, handover_zone=zone)
    # The closest approach is the last frame: the zone centre is midway between the hand
    # (0.8, 0, 1) and the end effector (link3's origin, 0.6, 0, 1).
    inside, center = handover_frames(hand, np.tile([0.6, 0.0, 1.0], (7, 1)), zone)
    np.testing.assert_allclose(center, [0.7, 0.0, 1.0])
    assert inside.tolist() == [False] * 6 + [True]
    np.testing.assert_allclose(relaxed[:6], strict[:6], atol=1e-9)
    # In the zone only the capsule link counts: its end (0.5, 0, 1) is 0.3 from the hand.
    np.testing.assert_allclose(relaxed[6], 0.3 - 0.05 - 0.06, atol=1e-3)
    # An explicit centre far away exempts nothing.
    away = human_clearance(
        bare_probe, q, human=hand, handover_zone=HandoverZone(radius=0.25, center=[5, 5, 5])
    )
    np.testing.assert_allclose(away, strict, atol=1e-9)


def test_handover_zone_loads_from_yaml_and_checks_itself():
    zone = yaml_load_typed(schema=HandoverZone, data="radius: 0.3\ncenter: [0.5, 0.0, 1.0]\n")
    assert zone.validate().radius == 0.3 and zone.center == [0.5, 0.0, 1.0]
    with pytest.raises(ConfigError, match="radius must be finite and >= 0"):
        HandoverZone(radius=-0.1).validate()
    with pytest.raises(ConfigError, match="center must be 3 finite numbers"):
        HandoverZone(center=[0.0, 1.0]).validate()


def test_partner_geometry_and_its_errors():
    hand = np.zeros((4, 3))
    bodies = {
        "taker/RUArm": np.tile([0.0, -0.2, 1.4], (4, 1)),
        "taker/RightForearm": np.tile([0.0, -0.2, 1.1], (4, 1)),
        "taker/r_hand": np.tile([0.0, -0.2, 0.85], (4, 1)),
        "baton": np.ones((4, 3)),
    }
    partner = partner_geometry(hand, bodies=bodies)
    assert partner.capsule_names == (
        "taker/RUArm-RFArm", "taker/RFArm-RHand", "taker/RHand-tip",
    )  # fmt: skip
    np.testing.assert_allclose(partner.capsule_radii, [0.055, 0.045, 0.05])
    # The hand capsule continues the forearm 0.10 m beyond the wrist.
    np.testing.assert_allclose(partner.capsule_ends[0, 2, 1], [0.0, -0.2, 0.75])
    assert list(partner_bodies({**bodies, "giver/head": hand}, "taker")) == list(bodies)[:3]
    with pytest.raises(InvalidInputError, match=r"no body named 'nobody/\.\.\.'"):
        partner_bodies(bodies, "nobody")
    with pytest.raises(InvalidInputError, match=r"human must have shape \(N, 3\)"):
        partner_geometry(np.zeros((4, 2)))
    with pytest.raises(
        InvalidInputError, match=r"bodies\['taker/RUArm'\] has 3 frames, expected 4"
    ):
        partner_geometry(hand, bodies={"taker/RUArm": np.zeros((3, 3))})
    with pytest.raises(InvalidInputError, match="hand_radius must be finite and >= 0"):
        partner_geometry(hand, hand_radius=-0.01)
    with pytest.raises(InvalidInputError, match=r"unknown segment kinds \['elbow'\]"):
        partner_geometry(hand, segment_radius={"elbow": 0.05})


def test_human_clearance_errors(bare_probe):
    with pytest.raises(InvalidInputError, match="human has 2 frames but q has 3"):
        human_clearance(bare_probe, np.zeros((3, 3)), human=np.zeros((2, 3)))
    with pytest.raises(InvalidInputError, match="exempt_frames: no frame 'gripper'"):
        human_clearance(bare_probe, np.zeros(3), human=[[1.0, 0, 0]], exempt_frames=["gripper"])
    with pytest.raises(InvalidInputError, match="sequence of frame names, got the string"):
        human_clearance(bare_probe, np.zeros(3), human=[[1.0, 0, 0]], exempt_frames="link3")


def test_kth_taker_has_thirteen_capsules_of_body_size(realdata):
    folder = realdata / "kth_handover_sample"
    segments = ["hip", "ab", "chest", "neck", "head"] + [
        f"{s}{p}" for s in "LR" for p in ("Shoulder", "UArm", "FArm", "Hand")
    ]
    bodies = {
        f"taker/{s}": np.loadtxt(folder / f"taker_{s}_pose_saved.csv", delimiter=",", skiprows=1)[
            ::40, :3
        ]
        for s in segments
    }
    partner = partner_geometry(bodies["taker/RHand"], bodies=bodies)
    assert len(partner.capsule_names) == 13
    lengths = dict(
        zip(
            partner.capsule_names,
            np.linalg.norm(np.diff(partner.capsule_ends, axis=2)[:, :, 0], axis=-1).mean(axis=0),
            strict=True,
        )
    )
    assert 0.2 < lengths["taker/RUArm-RFArm"] < 0.4  # an upper arm
    assert 0.2 < lengths["taker/RFArm-RHand"] < 0.35  # a forearm


# --------------------------------------------------------------------------- chain link frames
def test_chain_link_frames_match_drake(iiwa):
    chain = KinematicChain.from_robot(iiwa)
    q = iiwa.random_positions(np.random.default_rng(2), 5)
    R, p, axes, origins = chain.link_frames(q)
    for k in range(5):
        iiwa.set_positions(q[k])
        for i, joint in enumerate(iiwa.joints):
            X = joint.frame_on_child().CalcPoseInWorld(iiwa.context)
            np.testing.assert_allclose(R[k, i], X.rotation().matrix(), atol=1e-12)
            np.testing.assert_allclose(p[k, i], X.translation(), atol=1e-12)
            X_F = joint.frame_on_parent().CalcPoseInWorld(iiwa.context)
            np.testing.assert_allclose(origins[k, i], X_F.translation(), atol=1e-12)
            axis = X_F.rotation().matrix() @ joint.revolute_axis()
            np.testing.assert_allclose(axes[k, i], axis, atol=1e-12)


# --------------------------------------------------------------------------- the approximation
def test_kernels_known_answers():
    A, B = np.array([0.0, 0, 0]), np.array([1.0, 0, 0])
    d, s, n = segment_point(A, B, np.array([0.25, 0.5, 0.0]))
    assert d == pytest.approx(0.5) and s == pytest.approx(0.25)
    np.testing.assert_allclose(n, [0, -1, 0])
    d, s, t, n = segment_segment(A, B, np.array([0.5, -1, 0.3]), np.array([0.5, 1, 0.3]))
    assert d == pytest.approx(0.3) and s == pytest.approx(0.5) and t == pytest.approx(0.5)
    # Crossing segments touch: the normal is their common perpendicular.
    d, s, t, n = segment_segment(A, B, np.array([0.5, -1, 0.0]), np.array([0.5, 1, 0.0]))
    assert d == pytest.approx(0.0) and abs(n[2]) == pytest.approx(1.0)
    # A unit box rotated 90° about z, centred 2 m along x: the segment's end is 1.5 m away.
    R = RollPitchYaw(0, 0, math.pi / 2).ToRotationMatrix().matrix()
    d, s, n = segment_box(A, B, np.array([2.5, 0, 0]), R, np.array([0.5, 0.5, 0.5]))
    assert d == pytest.approx(1.0) and s == pytest.approx(1.0)
    np.testing.assert_allclose(n, [-1, 0, 0], atol=1e-12)
    # Through the box: the deepest point is the box centre's projection, 0.5 deep.
    d, s, _ = segment_box(
        A, np.array([3.0, 0, 0]), np.array([2.0, 0, 0]), np.eye(3), np.full(3, 0.5)
    )
    assert d == pytest.approx(-0.5, abs=1e-7)


def test_approximation_is_exact_where_the_shapes_are(probe):
    approximation = ClearanceApproximation(probe)
    q = np.random.default_rng(4).uniform(-1.0, 1.0, size=(40, 3))
    exact = cell_clearance(probe, q)
    np.testing.assert_allclose(approximation.cell_clearance(q).distance, exact, atol=1e-6)


def test_approximation_is_conservative_against_drake_on_random_postures(
    iiwa_cell, iiwa_approximation
):
    q = iiwa_cell.random_positions(np.random.default_rng(11), 60)
    exact = cell_clearance(iiwa_cell, q)
    approx = iiwa_approximation.cell_clearance(q).distance
    apart = exact > 0
    assert apart.sum() > 20
    # The capsules and the cell's stand-ins cover the true shapes.
    assert np.all(approx[apart] <= exact[apart] + 1e-6)
    # ... by at most a capsule's overshoot past a cylinder's end.
    assert np.max(exact[apart] - approx[apart]) < 0.12
    # A penetration seen by Drake is a penetration here too.
    assert np.all(approx[~apart] < 0.0)


def test_human_approximation_is_conservative_against_the_exact_clearance(iiwa):
    rng = np.random.default_rng(5)
    q = iiwa.random_positions(rng, 12)
    hand = rng.uniform([-0.6, -0.6, 0.3], [0.9, 0.9, 1.3], size=(12, 3))
    bodies = {
        "p/RUArm": hand + [0.05, 0.25, 0.25],
        "p/RFArm": hand + [0.02, 0.12, 0.1],
        "p/RHand": hand,
    }
    exact = human_clearance(iiwa, q, human=hand, bodies=bodies)
    approximation = ClearanceApproximation(iiwa)
    partner = partner_geometry(hand, bodies=bodies)
    approx = approximation.human_clearance(q, partner).distance
    apart = exact > 0
    assert apart.sum() >= 6
    assert np.all(approx[apart] <= exact[apart] + 1e-6)
    assert np.max(exact[apart] - approx[apart]) < 0.12


def _central_difference(f, x: np.ndarray, h: float = 1e-6) -> np.ndarray:
    grad = np.zeros(x.shape)
    for index in np.ndindex(x.shape[1:]):
        step = np.zeros(x.shape)
        step[(slice(None), *index)] = h
        grad[(slice(None), *index)] = (f(x + step) - f(x - step)) / (2 * h)
    return grad


def test_cell_gradient_matches_finite_differences(iiwa_cell, iiwa_approximation):
    q = iiwa_cell.random_positions(np.random.default_rng(3), 40)
    result = iiwa_approximation.cell_clearance(q)
    q = q[result.distance > 0.01]  # apart: the distance is smooth there
    analytic = iiwa_approximation.cell_clearance(q).d_dq
    numeric = _central_difference(lambda x: iiwa_approximation.cell_clearance(x).distance, q)
    np.testing.assert_allclose(analytic, numeric, atol=1e-6)
    soft = lambda x: iiwa_approximation.cell_clearance(x, smoothing=0.02)  # noqa: E731
    numeric = _central_difference(lambda x: soft(x).distance, q)
    np.testing.assert_allclose(soft(q).d_dq, numeric, atol=1e-6)
    assert np.all(soft(q).distance <= iiwa_approximation.cell_clearance(q).distance + 1e-12)


def test_human_and_penalty_gradients_match_finite_differences(iiwa, iiwa_approximation):
    rng = np.random.default_rng(8)
    q = iiwa.random_positions(rng, 40)
    hand = rng.uniform([-0.3, -0.5, 0.5], [0.8, 0.5, 1.1], size=(40, 3))
    bodies = {"p/RFArm": hand + [0.1, 0.2, -0.1], "p/RHand": hand}
    # Frames where nothing penetrates: inside a box the depth has kinks.
    partner = partner_geometry(hand, bodies=bodies)
    apart = (iiwa_approximation.cell_clearance(q).distance > 0.005) & (
        iiwa_approximation.human_clearance(q, partner, in_zone=np.zeros(40, bool)).distance > 0.005
    )
    assert apart.sum() >= 10
    q, hand = q[apart], hand[apart]
    partner = partner_geometry(hand, bodies={k: v[apart] for k, v in bodies.items()})
    out = np.zeros(len(q), dtype=bool)
    human = iiwa_approximation.human_clearance(q, partner, in_zone=out)
    numeric = _central_difference(
        lambda x: iiwa_approximation.human_clearance(x, partner, in_zone=out).distance, q
    )
    np.testing.assert_allclose(human.d_dq, numeric, atol=1e-6)

    def moved(**change: np.ndarray):
        return dataclasses.replace(partner, **change)

    numeric = _central_difference(
        lambda c: (
            iiwa_approximation.human_clearance(q, moved(sphere_centers=c), in_zone=out).distance
        ),
        partner.sphere_centers,
    )
    np.testing.assert_allclose(human.d_dsphere_centers, numeric, atol=1e-6)
    numeric = _central_difference(
        lambda e: (
            iiwa_approximation.human_clearance(q, moved(capsule_ends=e), in_zone=out).distance
        ),
        partner.capsule_ends,
    )
    np.testing.assert_allclose(human.d_dcapsule_ends, numeric, atol=1e-6)

    def penalty(x: np.ndarray) -> float:
        return iiwa_approximation.penalty(
            x, margin=0.2, partner=partner, human_margin=0.3, in_zone=out
        ).value

    result = iiwa_approximation.penalty(
        q, margin=0.2, partner=partner, human_margin=0.3, in_zone=out
    )
    assert result.value > 0
    h = 1e-6
    numeric = np.zeros(q.shape)
    for index in np.ndindex(q.shape):
        step = np.zeros(q.shape)
        step[index] = h
        numeric[index] = (penalty(q + step) - penalty(q - step)) / (2 * h)
    np.testing.assert_allclose(result.d_dq, numeric, atol=1e-6)
    value, grad = clearance_penalty(
        q, iiwa_approximation, margin=0.2, partner=partner, human_margin=0.3, in_zone=out
    )
    assert value == result.value and np.array_equal(grad, result.d_dq)


def test_penalty_is_zero_when_everything_is_clear(probe):
    approximation = ClearanceApproximation(probe)
    value, grad = clearance_penalty(np.zeros((3, 3)), approximation, margin=0.05)
    assert value == 0.0 and not grad.any()
    value, grad = clearance_penalty(np.zeros((3, 3)), approximation, margin=0.3)
    # Each frame: the capsule 0.25 and the tip sphere 0.26 above the table.
    assert value == pytest.approx(3 * (0.05**2 + 0.04**2), rel=1e-6)


def test_batched_handover_zone_matches_the_exact_one(bare_probe):
    x = np.linspace(2.0, 0.8, 7)
    hand = np.column_stack([x, np.zeros(7), np.ones(7)])
    q = np.zeros((7, 3))
    exact = human_clearance(bare_probe, q, human=hand)
    approx = ClearanceApproximation(bare_probe).human_clearance(q, partner_geometry(hand))
    np.testing.assert_allclose(approx.distance, exact, atol=1e-6)
    # A mask given to both exempts the same frames in both.
    mask = np.array([True, False] * 3 + [False])
    exact = human_clearance(bare_probe, q, human=hand, in_zone=mask)
    approx = ClearanceApproximation(bare_probe).human_clearance(
        q, partner_geometry(hand), in_zone=mask
    )
    np.testing.assert_allclose(approx.distance, exact, atol=1e-6)
    np.testing.assert_allclose(exact[::2][:3], hand[::2, 0][:3] - 0.5 - 0.11, atol=1e-3)


def test_obstacles_from_a_cell_cover_its_cylinders():
    cell = Cell(
        cylinders=[CylinderObstacle(center=[1, 0, 1], radius=0.05, length=1.0)],
        pedestal=Pedestal(radius=0.2, height=0.5),
        work_spots=[],
    )
    obstacles = Obstacles.from_cell(cell)
    # The thin column stays a capsule, the squat pedestal becomes its bounding box.
    assert obstacles.capsule_names == ("cylinder_0",) and obstacles.box_names == ("pedestal",)
    np.testing.assert_allclose(obstacles.box_half_sizes[0], [0.2, 0.2, 0.25])


def test_approximation_errors(probe, bare_probe):
    approximation = ClearanceApproximation(probe)
    with pytest.raises(InvalidInputError, match=r"shape \(N, 3\)"):
        approximation.cell_clearance(np.zeros((2, 7)))
    with pytest.raises(InvalidInputError, match="partner has 1 frames but q has 2"):
        approximation.human_clearance(np.zeros((2, 3)), partner_geometry([[1.0, 0, 0]]))
    with pytest.raises(InvalidInputError, match="partner must be a PartnerGeometry"):
        approximation.human_clearance(np.zeros((1, 3)), np.zeros((1, 3)))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="in_zone must be 2 booleans"):
        approximation.human_clearance(
            np.zeros((2, 3)), partner_geometry(np.ones((2, 3))), in_zone=[True]
        )
    with pytest.raises(InvalidInputError, match="smoothing must be a positive length"):
        approximation.cell_clearance(np.zeros(3), smoothing=-1.0)
    with pytest.raises(InvalidInputError, match="capsules must be a LinkCapsules"):
        ClearanceApproximation(probe, capsules=[1, 2])  # type: ignore[arg-type]
    # Without a cell there are no obstacles: infinite clearance, no gradient.
    free = ClearanceApproximation(bare_probe).cell_clearance(np.zeros((2, 3)))
    assert np.all(np.isinf(free.distance)) and not free.d_dq.any()
