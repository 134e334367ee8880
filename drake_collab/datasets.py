"""Public recordings of human–human collaboration, loaded as :class:`CollaborativeDemo`.

Each loader reads one take of a dataset in its own published layout and returns it
in the toolkit's conventions (Z-up metres, seconds, quaternions (w, x, y, z)).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

from drake_collab._paths import not_a_file
from drake_collab.exceptions import DataFormatError, InvalidInputError, PlausibilityWarning
from drake_collab.io.tabular import load_pose_csv
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.motion.trajectory import Trajectory
from drake_collab.workspace.plausibility import (
    check_recording,
    check_recording_scale,
    despiked_demo,
)

__all__ = ["KTH_RATE_HZ", "KTH_ROLES", "KTH_SEGMENTS", "kth_handover"]

KTH_RATE_HZ = 120.0
KTH_ROLES = ("giver", "taker")
# The 13 upper-body segments of each person, as the files name them (FArm: forearm,
# UArm: upper arm).
KTH_SEGMENTS = (
    "hip",
    "ab",
    "chest",
    "neck",
    "head",
    "LShoulder",
    "LUArm",
    "LFArm",
    "LHand",
    "RShoulder",
    "RUArm",
    "RFArm",
    "RHand",
)


def _kth_pose(folder: Path, stem: str) -> Trajectory:
    path = folder / f"{stem}_pose_saved.csv"
    reason = not_a_file(path)
    if reason is not None and reason != "no such file":
        raise DataFormatError(reason, path=path)
    if reason is not None:
        raise DataFormatError(
            f"missing {path.name}: a KTH handover folder holds 30 CSV files "
            "(<giver|taker>_<segment>_pose_saved.csv, baton_pose_saved.csv, Wrench_*_saved.csv)",
            path=folder,
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PlausibilityWarning)  # refused below instead
        trajectory = load_pose_csv(
            path,
            rate_hz=KTH_RATE_HZ,
            columns=("x", "y", "z", "q0", "q1", "q2", "q3"),
            quaternion_order="xyzw",
            length_units="m",
        )
    try:
        # Every file of the dataset is in metres (its readme): one in millimetres is wrong.
        check_recording_scale(
            trajectory.positions,
            units="m",
            what=path.name,
            strict=True,
            hint="the KTH Handovers@RPL files are in metres; convert this one",
        )
    except InvalidInputError as err:
        raise DataFormatError(str(err), path=folder) from None
    return trajectory


def kth_handover(
    folder: str | os.PathLike[str],
    *,
    robot: str = "giver",
    check_plausible: bool = True,
    despike: bool = False,
) -> CollaborativeDemo:
    """One handover of the KTH Handovers@RPL dataset (arXiv 2304.02154, MIT licence).

    Args:
        folder: one handover's folder (e.g. ``handover_sample/``) holding the 30 CSV
            files the dataset's readme lists::

                giver_<segment>_pose_saved.csv   13 files, one per segment
                taker_<segment>_pose_saved.csv   13 files
                baton_pose_saved.csv             the handed-over baton (0.8–1.8 kg)
                Wrench_giver_saved.csv, Wrench_taker_saved.csv,
                Wrench_interaction_saved.csv     forces/torques Fx..Tz (not loaded)

            where <segment> is one of :data:`KTH_SEGMENTS` (hip, ab, chest, neck, head,
            L/R Shoulder, UArm (upper arm), FArm (forearm), Hand). Each pose file has
            the header ``x,y,z,q0,q1,q2,q3`` and one row per frame at 120 Hz with no
            time column: metres, Z-up, q0..q3 = (x, y, z, w).
        robot: which person the robot replaces, "giver" or "taker"; the robot part is
            that person's right hand, the human part the other person's right hand.
        check_plausible: warn about wrists faster than 5 m/s, segments whose files are
            copies of others (an early version of the sample had its ``*_RHand`` files
            copied from the ``*_LHand`` ones) and people of odd height
            (:func:`~drake_collab.workspace.plausibility.check_recording`).
        despike: repair the wrists' speed spikes, with a warning saying what was done
            (:func:`~drake_collab.workspace.plausibility.despiked_demo`).

    Returns a demo whose times are k / 120 s, whose ``bodies`` hold both people's 13
    segments (``"giver/RFArm"``, ``"taker/head"``, ...) and the baton (``"baton"``),
    and whose metadata names the roles (``robot_role``, ``human_role``). The take
    includes the standing still before and after the handover: see
    :meth:`CollaborativeDemo.active_segment`.
    """
    if robot not in KTH_ROLES:
        raise InvalidInputError(f"robot must be 'giver' or 'taker', got {robot!r}")
    human = "taker" if robot == "giver" else "giver"
    folder = Path(folder)
    if not folder.is_dir():
        reason = not_a_file(folder)
        if reason is not None and "symlink" in reason:
            raise DataFormatError(reason, path=folder)
        raise FileNotFoundError(f"no KTH handover folder at {folder}")
    bodies = {
        f"{person}/{segment}": _kth_pose(folder, f"{person}_{segment}")
        for person in KTH_ROLES
        for segment in KTH_SEGMENTS
    }
    bodies["baton"] = _kth_pose(folder, "baton")
    lengths = {name: traj.num_frames for name, traj in bodies.items()}
    if len(set(lengths.values())) != 1:
        counts = ", ".join(
            f"{n}: {k}" for n, k in sorted(lengths.items(), key=lambda kv: kv[1])[:3]
        )
        raise DataFormatError(
            f"the pose files have different numbers of frames ({counts}, ...); every file "
            "of one handover has one row per frame of the same take",
            path=folder,
        )
    metadata = {
        "source": str(folder),
        "dataset": "KTH Handovers@RPL",
        "frame_rate": KTH_RATE_HZ,
        "robot_role": robot,
        "human_role": human,
        "robot_body": f"{robot}/RHand",
        "human_body": f"{human}/RHand",
    }
    try:
        demo = CollaborativeDemo(
            bodies[f"{human}/RHand"],
            bodies[f"{robot}/RHand"],
            name=f"{folder.name} ({robot}: robot)",
            metadata=metadata,
            bodies=bodies,
        )
        if despike:
            demo = despiked_demo(demo, source=os.fspath(folder))
    except InvalidInputError as e:
        raise DataFormatError(str(e), path=folder) from None
    if check_plausible:
        check_recording(demo, source=os.fspath(folder))
    return demo
