"""What travels to a Dask worker: a :class:`JobTask` per job, a :class:`RobustTask` per group.

Paths, labels, the scenario as YAML text and the inputs' hash (≈ 2 kB pickled);
never a plant or a demonstration. Every path must be readable from every worker.
"""

from __future__ import annotations

from dataclasses import dataclass

from drake_collab.sweep.jobs import GroupLabels, JobLabels, Role

__all__ = ["FORMAT", "ROBUST_DIR", "JobTask", "RobustTask", "Take"]

FORMAT = "drake_collab.sweep/1"
"""The sweep's format: in its folder's marker, its inputs' hashes and its stored records."""

ROBUST_DIR = "robust"
"""The folder of ``out_dir`` that holds the robust groups' results."""


@dataclass(frozen=True)
class JobTask:
    """What travels to a worker for one job: paths, labels, scenario YAML, the inputs' hash."""

    name: str
    demo: str
    workspace: str
    workspace_sha: str
    human_body: str | None
    robot_body: str | None
    max_gap: float
    role: Role
    scenario_yaml: str
    inputs_hash: str
    result_path: str
    labels: JobLabels
    # Jobs with the same key are takes of one cell: same cell, robot (and its model
    # file's bytes), role, workspace file bytes and scenario.
    group_key: str = ""


@dataclass(frozen=True)
class Take:
    """How one take of a robust group is read: its job's demonstration file and role."""

    name: str
    demo: str
    human_body: str | None
    robot_body: str | None
    max_gap: float
    role: Role


@dataclass(frozen=True)
class RobustTask:
    """What travels to a worker for one robust group: its takes, the shared inputs, a hash."""

    name: str
    takes: tuple[Take, ...]
    workspace: str
    workspace_sha: str
    scenario_yaml: str
    inputs_hash: str
    result_path: str
    labels: GroupLabels

    @property
    def members(self) -> list[str]:
        """The takes' job names, in order."""
        return [take.name for take in self.takes]
