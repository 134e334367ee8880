"""Robust placement across takes: the sweep's groups of takes and what each group starts from.

The jobs that share cell, robot, role, workspace file (its bytes) and scenario
are the takes of one group; each group of two or more takes is one more task,
one θ for all of them with the cost summed over the takes, written as the
folder ``out_dir/robust/<cell>__<robot>__<role>/``.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

from drake_collab.sweep.jobs import NAME, GroupLabels, Job, labels_of, safe_name
from drake_collab.sweep.rows import DONE, SummaryRow
from drake_collab.sweep.specs import FORMAT, ROBUST_DIR, JobTask, RobustTask, Take

__all__ = ["group_name", "left_out", "robust_groups", "seeded"]


def group_name(labels: Sequence[str]) -> str:
    """A safe file name from a group's cell, robot and role labels."""
    name = "__".join(safe_name(p) for p in labels if p) or "takes"
    if not NAME.fullmatch(name):
        name = ("g" + name)[:128]
    return name


def robust_groups(tasks: Sequence[JobTask], out_dir: Path) -> list[RobustTask]:
    """The sweep's takes of one cell, robot, role, workspace and scenario, where >= 2.

    Jobs with the same inputs (the same take twice) count once. Groups are in
    the order of their first job; each is named ``<cell>__<robot>__<role>``,
    with a short hash of its shared inputs where those labels would repeat
    (ignoring case, as for job names).
    """
    members: dict[str, dict[str, JobTask]] = {}
    for task in tasks:
        members.setdefault(task.group_key, {}).setdefault(task.inputs_hash, task)
    groups = [list(takes.values()) for takes in members.values() if len(takes) >= 2]
    names = [group_name([g[0].labels.cell, g[0].labels.robot, g[0].labels.role]) for g in groups]
    repeated = {n.lower() for n in names if sum(m.lower() == n.lower() for m in names) > 1}
    out = []
    for name, group in zip(names, groups, strict=True):
        first = group[0]
        if name.lower() in repeated:
            name = f"{name[:118]}__{first.group_key[:8]}"
        labels = GroupLabels(
            group=name,
            cell=first.labels.cell,
            robot=first.labels.robot,
            role=first.labels.role,
            workspace=first.labels.workspace,
        )
        inputs = {
            "format": FORMAT,
            "kind": "robust",
            "labels": [labels.cell, labels.robot, labels.role],
            "takes": [t.inputs_hash for t in group],
        }
        out.append(
            RobustTask(
                name=name,
                takes=tuple(
                    Take(t.name, t.demo, t.human_body, t.robot_body, t.max_gap, t.role)
                    for t in group
                ),
                workspace=first.workspace,
                workspace_sha=first.workspace_sha,
                scenario_yaml=first.scenario_yaml,
                inputs_hash=hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest(),
                result_path=str(out_dir / ROBUST_DIR / name),
                labels=labels,
            )
        )
    return out


def seeded(group: RobustTask, rows: Mapping[str, SummaryRow]) -> RobustTask:
    """The group started also from each take's own θ*, as its finished job found it.

    One layout for every take is then at least as good, in Σφ, as the best of
    the takes' own layouts (up to the descent's tolerance), whatever basin the
    random restarts find. The starts enter the group's inputs hash.
    """
    from drake_collab.schema.scenario import Scenario

    starts = []
    for take in group.takes:
        row = rows.get(take.name)
        if row is None or row.status not in DONE:
            continue
        theta = [row.x_m, row.y_m, row.yaw_rad]
        numbers = [float(v) for v in theta if v is not None]
        if len(numbers) == 3 and all(math.isfinite(v) for v in numbers):
            starts.append(numbers)
    if not starts:
        return group
    scenario = Scenario.from_yaml(group.scenario_yaml, source=f"robust group {group.name}")
    scenario.starts = [*scenario.starts, *starts]
    digest = hashlib.sha256(
        json.dumps({"inputs": group.inputs_hash, "starts": starts}).encode()
    ).hexdigest()
    return replace(group, scenario_yaml=scenario.to_yaml(), inputs_hash=digest)


def left_out(group: RobustTask, unprepared: Sequence[Job]) -> list[str]:
    """Jobs that failed before running but carry the group's cell, robot, role and workspace."""
    names = []
    for job in unprepared:
        labels = labels_of(job)
        ours = group.labels
        if (labels.cell, labels.robot, labels.role, labels.workspace) == (
            ours.cell,
            ours.robot,
            ours.role,
            ours.workspace,
        ):
            names.append(job.name)
    return names
