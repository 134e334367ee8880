"""Which partner should the robot replace? Both assignments placed, best first.

The paper chooses by hand which of the two people the robot stands in for.
:func:`optimize_roles` places the demonstration both ways (the robot doing
the recorded robot part, and the robot doing the other partner's part) and
ranks the answers: first by the requirements an engineer and the partner need
(every frame reached, every joint clear of its limits, the human where humans
work), then by φ, which compares across the two because both use the same
weights and the same frame count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from drake_collab.drake.robot import Robot
from drake_collab.exceptions import InvalidInputError
from drake_collab.motion.demo import CollaborativeDemo
from drake_collab.results.placement_result import PlacementResult
from drake_collab.schema.choices import ROLES, Role
from drake_collab.schema.scenario import Scenario
from drake_collab.search.optimizer import optimize_placement
from drake_collab.workspace.density import WorkspaceDensity

__all__ = ["ROLES", "RoleResult", "optimize_roles", "requirements_met"]


@dataclass(frozen=True)
class RoleResult:
    """One role assignment and its placement.

    Attributes:
        role: ``"recorded"`` (the robot does the demo's robot part) or
            ``"swapped"`` (it does the other partner's part).
        robot_part: what the robot does, from the demo's metadata
            (``robot_role``, e.g. ``"giver"``) when known, else the role.
        result: the placement.
    """

    role: Role
    robot_part: str
    result: PlacementResult

    @property
    def requirements(self) -> int:
        """How many of the three requirements the answer meets (see :func:`requirements_met`)."""
        return sum(requirements_met(self.result).values())


def requirements_met(
    result: PlacementResult, *, joint_margin: float | None = None, comfort: float = 2.0
) -> dict[str, bool]:
    """Whether every frame is reached, every joint keeps ``joint_margin`` [rad] (default:
    the scenario's IK margin) and the human starts within ``comfort`` [σ] of where humans work."""
    if joint_margin is None:
        joint_margin = 0.0 if result.scenario is None else result.scenario.ik.joint_margin
    human = result.human_comfort
    return {
        "every frame reached": bool(result.reachable.all()),
        "joints clear of their limits": bool(result.joint_margin.min() >= joint_margin - 1e-9),
        "human where humans work": bool(np.isnan(human) or human <= comfort),
    }


def optimize_roles(
    demo: CollaborativeDemo,
    workspace_model: WorkspaceDensity,
    scenario: Scenario | None = None,
    *,
    robot: Robot | None = None,
    **options: Any,
) -> list[RoleResult]:
    """Place ``demo`` with the robot in either partner's role; both results, best first.

    Args:
        demo: the human–human demonstration (positions [m]).
        workspace_model: where humans work in the cell (see :func:`optimize_placement`).
        scenario: the problem (see :func:`optimize_placement`), the same for both roles.
        robot: the robot (default: the scenario's).
        options: the other keyword arguments of :func:`optimize_placement`
            (``terms=``, ``progress=``, and Scenario fields: ``restarts=``, ``seed=``, ...).
    """
    if not isinstance(demo, CollaborativeDemo):
        raise InvalidInputError(f"demo must be a CollaborativeDemo, got {type(demo).__name__}")
    answers = []
    assignments: tuple[tuple[Role, CollaborativeDemo], ...] = (
        ("recorded", demo),
        ("swapped", demo.swapped()),
    )
    for role, part in assignments:
        result = optimize_placement(part, workspace_model, scenario, robot=robot, **options)
        label = str((part.metadata or {}).get("robot_role", role))
        answers.append(RoleResult(role, label, result))
    return sorted(answers, key=lambda a: (-a.requirements, a.result.cost.total))
