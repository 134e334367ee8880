"""Readers and writers of recordings and demonstrations.

``load_demo`` and ``load_points`` choose the reader from the file
(:mod:`drake_collab.io.formats`); the format modules are ``tabular`` (the
project's CSV/NPZ files and other datasets' pose tables), ``motive`` (OptiTrack
Motive CSV exports), ``c3d`` and ``bvh`` (BVH skeletons, one person per file).
"""

from drake_collab.io.bvh import BvhJoint, BvhTake, load_bvh, load_demo_bvh, read_bvh, save_bvh
from drake_collab.io.c3d import load_c3d
from drake_collab.io.formats import is_motive_export, load_demo, load_points
from drake_collab.io.motive import (
    MotiveTake,
    load_demo_motive,
    load_motive_csv,
    load_motive_markers,
    read_motive_csv,
    save_motive_csv,
)
from drake_collab.io.tabular import (
    load_demo_csv,
    load_demo_npz,
    load_pose_csv,
    load_trajectory_csv,
    load_trajectory_npz,
    save_demo_csv,
    save_demo_npz,
    save_points,
    save_trajectory_csv,
    save_trajectory_npz,
)

__all__ = [
    "BvhJoint",
    "BvhTake",
    "MotiveTake",
    "is_motive_export",
    "load_bvh",
    "load_c3d",
    "load_demo",
    "load_demo_bvh",
    "load_demo_csv",
    "load_demo_motive",
    "load_demo_npz",
    "load_motive_csv",
    "load_motive_markers",
    "load_points",
    "load_pose_csv",
    "load_trajectory_csv",
    "load_trajectory_npz",
    "read_bvh",
    "read_motive_csv",
    "save_bvh",
    "save_demo_csv",
    "save_demo_npz",
    "save_motive_csv",
    "save_points",
    "save_trajectory_csv",
    "save_trajectory_npz",
]
