"""Synthetic recordings that look like real takes, for tutorials, tests and benchmarks.

We ship no recordings, so everything here is generated: a two-person handover
(:func:`handover`), the paper's toy cases (:func:`circle`, :func:`line`) and a
human's hand positions while working in a robot cell (:func:`workspace_recording`;
cells are described by :class:`~drake_collab.schema.cell.Cell`). Every random thing takes
``seed`` (an int, a ``numpy.random.Generator`` or None) and is reproducible for a
fixed int seed.

Hand motions follow minimum-jerk profiles (Flash & Hogan 1985):
x(τ) = x0 + (x1 − x0)(10τ³ − 15τ⁴ + 6τ⁵), τ ∈ [0, 1].
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial.transform import Rotation, Slerp

from drake_collab.exceptions import InvalidInputError, shown
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import Trajectory

# Cell and Table live in drake_collab.schema.cell; re-exported here for older callers.
from drake_collab.schema.cell import Cell, Table

__all__ = [
    "Cell",
    "Table",
    "circle",
    "handover",
    "line",
    "minimum_jerk",
    "occlude",
    "workspace_recording",
]

# Default hand orientation of the toy cases, relative to Rz(heading): Ry(−90°), i.e. the
# hand's z axis points back along −heading (towards the demonstrator) and its x axis up.
# A robot placed across from the person then holds its flange pointing away from its base.
TOY_ORIENTATION = (np.sqrt(0.5), 0.0, -np.sqrt(0.5), 0.0)

# Orientation noise of a marker-based rigid body: position noise over ~5 cm marker spacing.
_MARKER_SPACING = 0.05


def minimum_jerk(tau: npt.ArrayLike) -> np.ndarray:
    """The minimum-jerk profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ (unitless) clipped to [0, 1]."""
    x = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


def _rng(seed: int | np.random.Generator | None) -> np.random.Generator:
    return np.random.default_rng(seed)


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise InvalidInputError(f"{name} must be positive and finite, got {shown(value)}")
    return value


def _time_grid(duration: float, rate_hz: float) -> np.ndarray:
    duration = _positive("duration", duration)
    rate_hz = _positive("rate_hz", rate_hz)
    n = int(round(duration * rate_hz)) + 1
    if n < 2:
        raise InvalidInputError(
            f"duration={duration} s at rate_hz={rate_hz} Hz gives fewer than 2 samples"
        )
    return np.arange(n) / rate_hz


def _vec(name: str, value: npt.ArrayLike, size: int) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be {size} finite numbers, got {shown(value)}")
    return arr


def _yaw(angle: float) -> Rotation:
    return Rotation.from_euler("z", angle)


def _add_noise(
    traj_p: np.ndarray, traj_q: np.ndarray | None, noise: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray | None]:
    if noise < 0 or not np.isfinite(noise):
        raise InvalidInputError(f"noise must be a non-negative std [m], got {shown(noise)}")
    if noise == 0:
        return traj_p, traj_q
    p = traj_p + rng.normal(0.0, noise, traj_p.shape)
    if traj_q is None:
        return p, None
    jitter = Rotation.from_rotvec(rng.normal(0.0, noise / _MARKER_SPACING, (len(traj_q), 3)))
    q = (Rotation.from_quat(traj_q, scalar_first=True) * jitter).as_quat(scalar_first=True)
    return p, q


# -- the handover -----------------------------------------------------------------------------


def _segment_profile(t: np.ndarray, start: float, stop: float) -> np.ndarray:
    return minimum_jerk((t - start) / (stop - start))


def _hand(
    t: np.ndarray,
    duration: float,
    rest: np.ndarray,
    meet: np.ndarray,
    back: np.ndarray,
    R_rest: Rotation,
    R_meet: Rotation,
    R_back: Rotation,
    yaw: float,
    phases: tuple[float, float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """Rest → meet (reach), hold, meet → back (retract); min-jerk in position and slerp."""
    reach0, reach1, ret0, ret1 = (f * duration for f in phases)
    s_reach = _segment_profile(t, reach0, reach1)[:, None]
    s_ret = _segment_profile(t, ret0, ret1)[:, None]
    p = rest + (meet - rest) * s_reach + (back - meet) * s_ret
    key = Rotation.concatenate([R_rest, R_meet, R_back])
    # Slerp along the same min-jerk profile: u in [0, 1] reaching, [1, 2] retracting.
    u = s_reach[:, 0] + s_ret[:, 0]
    R_local = Slerp([0.0, 1.0, 2.0], key)(u)
    return p, (_yaw(yaw) * R_local).as_quat(scalar_first=True)


def handover(
    *,
    duration: float = 2.0,
    rate_hz: float = 120.0,
    distance: float = 0.8,
    heading: float = 0.0,
    origin: npt.ArrayLike = (0.0, 0.0),
    height: float = 1.0,
    noise: float = 0.001,
    seed: int | np.random.Generator | None = 0,
    giver: str = "robot",
) -> CollaborativeDemo:
    """A two-person object handover, as wrist poses in the demonstration frame D.

    Args:
        duration: length of the take [s] (real handovers take 1–3 s).
        rate_hz: sample rate [Hz].
        distance: distance between the two people's bodies [m].
        heading: direction from giver to receiver, about z [rad].
        origin: floor point midway between the two people (x, y) [m]; the
            object changes hands above it.
        height: height of the handover point [m].
        noise: std of the Gaussian sensor noise on positions [m]; orientations get
            noise / 0.05 m [rad] (a rigid body's marker spacing). 0 gives exact data.
        seed: random seed (int, Generator or None).
        giver: which part gives the object, "robot" or "human".

    The people face each other. Each right wrist starts 0.25 m below the handover
    height, 0.2 m in front of its body, reaches to within 4 cm of the handover
    point with a minimum-jerk profile (the giver first), holds, and retracts (the
    receiver takes the object towards itself). During the reach the giver's palm
    turns up and the receiver's palm turns down towards the object, slerped with
    the same profile. The robot part's wrist path spans about 0.35 m, and the human
    part's first sample is where the human's hand starts (x*). Occlusions are not
    added here (a demo is gap-free); see :func:`occlude`.
    """
    if giver not in ("robot", "human"):
        raise InvalidInputError(f"giver must be 'robot' or 'human', got {giver!r}")
    distance = _positive("distance", distance)
    height = _positive("height", height)
    o = _vec("origin", origin, 2)
    heading = float(heading)
    t = _time_grid(duration, rate_hz)
    duration = float(t[-1])
    rng = _rng(seed)

    u = np.array([np.cos(heading), np.sin(heading), 0.0])  # giver → receiver
    left = np.array([-np.sin(heading), np.cos(heading), 0.0])  # giver's left
    meet = np.array([o[0], o[1], height])
    body_g = meet - 0.5 * distance * u
    body_r = meet + 0.5 * distance * u
    drop = np.array([0.0, 0.0, -0.25])
    # Right hands: on the giver's right (-left) and on the receiver's right (+left).
    rest_g = body_g + 0.2 * u - 0.18 * left + drop
    rest_r = body_r - 0.2 * u + 0.18 * left + drop
    meet_g = meet - 0.04 * u - 0.02 * left
    meet_r = meet + 0.04 * u + 0.02 * left
    back_r = body_r - 0.22 * u + 0.15 * left + np.array([0.0, 0.0, -0.2])

    # Hand frames in each person's own frame (x forward, z up): palm normal = hand z.
    palm_in = Rotation.from_euler("x", -90, degrees=True)  # relaxed: palm faces the midline
    palm_up = Rotation.from_euler("xy", [-15, -10], degrees=True)  # presenting the object
    palm_down = Rotation.from_euler("xy", [-160, 10], degrees=True)  # grasping from above
    palm_carry = Rotation.from_euler("x", -130, degrees=True)
    q_g: np.ndarray | None
    q_r: np.ndarray | None
    p_g, q_g = _hand(t, duration, rest_g, meet_g, rest_g, palm_in, palm_up, palm_in,
                     heading, (0.05, 0.45, 0.60, 0.95))  # fmt: skip
    p_r, q_r = _hand(t, duration, rest_r, meet_r, back_r, palm_in, palm_down, palm_carry,
                     heading + np.pi, (0.15, 0.50, 0.65, 1.00))  # fmt: skip
    p_g, q_g = _add_noise(p_g, q_g, noise, rng)
    p_r, q_r = _add_noise(p_r, q_r, noise, rng)
    giver_traj, receiver_traj = Trajectory(t, p_g, q_g), Trajectory(t, p_r, q_r)
    robot, human = (giver_traj, receiver_traj) if giver == "robot" else (receiver_traj, giver_traj)
    metadata = {
        "generator": "drake_collab.synthetic.handover",
        "duration": duration,
        "rate_hz": float(rate_hz),
        "distance": distance,
        "heading": heading,
        "origin": o.tolist(),
        "height": height,
        "noise": float(noise),
        "seed": seed if isinstance(seed, int) or seed is None else repr(seed),
        "giver": giver,
    }
    return CollaborativeDemo(human, robot, name="synthetic handover", metadata=metadata)


def occlude(
    trajectory: Trajectory,
    *,
    num_gaps: int = 1,
    gap_frames: int = 5,
    seed: int | np.random.Generator | None = 0,
) -> Trajectory:
    """Remove ``num_gaps`` runs of ``gap_frames`` consecutive interior samples (occlusions).

    The result has time gaps of (gap_frames + 1) sample periods; writing it with
    :func:`drake_collab.io.save_motive_csv` gives blank cells there, like Motive.
    ``num_gaps`` and ``gap_frames`` are counts (gaps, samples); ``seed`` is a random seed.
    """
    num_gaps, gap_frames = int(num_gaps), int(gap_frames)
    if num_gaps < 0 or gap_frames < 1:
        raise InvalidInputError("num_gaps must be >= 0 and gap_frames >= 1")
    n = trajectory.num_frames
    # Each gap needs its own frames plus one kept sample after it; keep both ends.
    slots = (n - 2) // (gap_frames + 1)
    if num_gaps > slots:
        raise InvalidInputError(
            f"{num_gaps} gaps of {gap_frames} frames do not fit into {n} samples"
        )
    rng = _rng(seed)
    chosen = np.sort(rng.choice(slots, size=num_gaps, replace=False))
    # Spread the slots over the trajectory so gaps never touch each other or the ends.
    spare = (n - 2) - slots * (gap_frames + 1)
    offsets = np.sort(rng.integers(0, spare + 1, size=num_gaps))
    keep = np.ones(n, dtype=bool)
    for slot, extra in zip(chosen, offsets, strict=True):
        start = 1 + slot * (gap_frames + 1) + extra
        keep[start : start + gap_frames] = False
    return trajectory._select(keep)


# -- the paper's toy cases --------------------------------------------------------------------


def _constant_orientation(
    orientation: npt.ArrayLike | None, heading: float, n: int
) -> np.ndarray | None:
    if orientation is None:
        return None
    q = _vec("orientation", orientation, 4)
    if np.linalg.norm(q) < 1e-12:
        raise InvalidInputError("orientation must be a non-zero quaternion (w, x, y, z)")
    R = _yaw(heading) * Rotation.from_quat(q, scalar_first=True)
    return np.tile(R.as_quat(scalar_first=True), (n, 1))


def circle(
    *,
    center: npt.ArrayLike = (0.0, 0.0, 1.0),
    radius: float = 0.15,
    heading: float = 0.0,
    duration: float = 4.0,
    rate_hz: float = 50.0,
    plane: str = "vertical",
    turns: float = 1.0,
    orientation: npt.ArrayLike | None = TOY_ORIENTATION,
    noise: float = 0.0,
    seed: int | np.random.Generator | None = None,
) -> Trajectory:
    """A hand drawing a circle at constant speed, the paper's first toy case.

    Args:
        center: circle centre (x, y, z) [m].
        radius: [m].
        heading: the direction the demonstrator faces, about z [rad].
        duration: [s]; rate_hz: [Hz].
        plane: "vertical" (default: the plane facing ``heading``, i.e. containing z and
            the demonstrator's left) or "horizontal".
        turns: number of revolutions.
        orientation: constant hand orientation (w, x, y, z) relative to Rz(heading);
            default Ry(−90°): the hand's z axis along −heading (the plane's normal,
            towards the demonstrator), its x axis up. None: position-only.
        noise: position noise std [m]; seed: random seed.

    The circle starts on the demonstrator's left (vertical) or ahead (horizontal)
    and turns counter-clockwise as seen from the demonstrator (vertical) or from above.
    """
    c = _vec("center", center, 3)
    radius = _positive("radius", radius)
    t = _time_grid(duration, rate_hz)
    forward = np.array([np.cos(heading), np.sin(heading), 0.0])
    left = np.array([-np.sin(heading), np.cos(heading), 0.0])
    if plane == "vertical":
        e1, e2 = left, np.array([0.0, 0.0, 1.0])
    elif plane == "horizontal":
        e1, e2 = forward, left
    else:
        raise InvalidInputError(f"plane must be 'vertical' or 'horizontal', got {plane!r}")
    phase = 2.0 * np.pi * float(turns) * t / t[-1]
    p = c + radius * (np.cos(phase)[:, None] * e1 + np.sin(phase)[:, None] * e2)
    q = _constant_orientation(orientation, heading, len(t))
    p, q = _add_noise(p, q, float(noise), _rng(seed))
    return Trajectory(t, p, q)


def line(
    *,
    start: npt.ArrayLike,
    end: npt.ArrayLike,
    duration: float = 2.0,
    rate_hz: float = 50.0,
    profile: str = "minimum_jerk",
    heading: float = 0.0,
    orientation: npt.ArrayLike | None = TOY_ORIENTATION,
    noise: float = 0.0,
    seed: int | np.random.Generator | None = None,
) -> Trajectory:
    """A straight hand motion from ``start`` to ``end`` [m], the paper's second toy case.

    Args:
        start, end: (x, y, z) [m].
        duration: [s]; rate_hz: [Hz].
        profile: "minimum_jerk" (rest to rest) or "constant" (constant speed).
        heading, orientation: the constant hand orientation Rz(heading)·R(orientation),
            orientation as (w, x, y, z), default as in :func:`circle`; None: position-only.
        noise: position noise std [m]; seed: random seed.
    """
    a, b = _vec("start", start, 3), _vec("end", end, 3)
    t = _time_grid(duration, rate_hz)
    tau = t / t[-1]
    if profile == "minimum_jerk":
        s = minimum_jerk(tau)
    elif profile == "constant":
        s = tau
    else:
        raise InvalidInputError(f"profile must be 'minimum_jerk' or 'constant', got {profile!r}")
    p = a + (b - a) * s[:, None]
    q = _constant_orientation(orientation, heading, len(t))
    p, q = _add_noise(p, q, float(noise), _rng(seed))
    return Trajectory(t, p, q)


# -- recordings in a cell --------------------------------------------------------------------


def workspace_recording(
    cell: Cell,
    *,
    num_points: int = 2000,
    work_spots: npt.ArrayLike | None = None,
    rate_hz: float = 30.0,
    seed: int | np.random.Generator | None = 0,
) -> np.ndarray:
    """Hand positions (N, 3) [m] of a person working in ``cell``.

    Args:
        cell: the robot cell.
        num_points: number of samples N.
        work_spots: (K, 3) spots [m] to work at (default: ``cell.work_spots``).
        rate_hz: sample rate of the simulated recording [Hz].
        seed: random seed.

    The hand moves between randomly chosen spots (each visit lands within ~5 cm of the
    spot) with minimum-jerk motions of 0.5–1.2 s, then works there for 0.5–2 s in small
    minimum-jerk moves of ~3 cm, with 3 mm sensor noise. Samples that would fall on a
    table's footprint are dropped, so none ever does.
    """
    num_points = int(num_points)
    if num_points < 1:
        raise InvalidInputError(f"num_points must be >= 1, got {num_points}")
    rate_hz = _positive("rate_hz", rate_hz)
    spots = np.asarray(cell.work_spots if work_spots is None else work_spots, dtype=float)
    if spots.ndim != 2 or spots.shape[1] != 3 or len(spots) == 0:
        raise InvalidInputError(f"work_spots must have shape (K, 3), got {spots.shape}")
    if cell.contains_table(spots).any():
        raise InvalidInputError("a work spot lies on a table's footprint")
    rng = _rng(seed)
    dt = 1.0 / rate_hz

    def move(a: np.ndarray, b: np.ndarray, seconds: float) -> np.ndarray:
        s = minimum_jerk(np.arange(1, max(int(round(seconds / dt)), 1) + 1) * dt / seconds)
        return a + (b - a) * s[:, None]

    chunks, count = [], 0
    current = int(rng.integers(len(spots)))
    hand = spots[current] + rng.normal(0.0, [0.05, 0.05, 0.03])
    for _ in range(100 * num_points):  # a generous bound; every loop adds samples
        if count >= num_points:
            break
        if len(spots) > 1:
            current = int(rng.choice([k for k in range(len(spots)) if k != current]))
        target = spots[current] + rng.normal(0.0, [0.05, 0.05, 0.03])
        path = [move(hand, target, rng.uniform(0.5, 1.2))]
        hand = target
        dwell = rng.uniform(0.5, 2.0)
        while dwell > 0:
            step_s = rng.uniform(0.3, 0.6)
            nudge = target + rng.normal(0.0, 0.03, 3)
            path.append(move(hand, nudge, step_s))
            hand = nudge
            dwell -= step_s
        pts = np.vstack(path)
        pts = pts + rng.normal(0.0, 0.003, pts.shape)
        pts = pts[~cell.contains_table(pts)]
        chunks.append(pts)
        count += len(pts)
    return np.vstack(chunks)[:num_points]
