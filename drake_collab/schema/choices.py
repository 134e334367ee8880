"""The closed sets of strings a setting takes, as ``Literal`` types and as tuples.

Drake's YAML reader knows ``str`` but not ``Literal``, so a dataclass field that
YAML loads is annotated with the alias (``method: Method``): mypy reads the
``Literal``, the YAML reader ``str``; each ``validate()`` checks the value against
the tuple. The tuple is derived from the ``Literal``, so the two never disagree.
"""

from typing import TYPE_CHECKING, Literal, get_args

__all__ = [
    "BACKENDS",
    "DIRECTIONS",
    "HUMAN_TERMS",
    "IK_MODES",
    "IK_SOLVERS",
    "METHODS",
    "ROLES",
    "STAGE_STARTS",
    "Backend",
    "Direction",
    "HumanTermKind",
    "IkMode",
    "IkSolver",
    "Method",
    "Role",
    "StageStarts",
]

MethodLiteral = Literal["default", "paper"]
BackendLiteral = Literal["drake", "batch"]
HumanTermLiteral = Literal["density", "log_density"]
IkModeLiteral = Literal["constrained", "soft"]
IkSolverLiteral = Literal["auto", "snopt", "ipopt"]
DirectionLiteral = Literal["auto", "steepest", "bfgs", "lbfgsb"]
RoleLiteral = Literal["recorded", "swapped"]
StageStartsLiteral = Literal["warm", "cold", "both"]

METHODS: tuple[str, ...] = get_args(MethodLiteral)
BACKENDS: tuple[str, ...] = get_args(BackendLiteral)
HUMAN_TERMS: tuple[str, ...] = get_args(HumanTermLiteral)
IK_MODES: tuple[str, ...] = get_args(IkModeLiteral)
IK_SOLVERS: tuple[str, ...] = get_args(IkSolverLiteral)
DIRECTIONS: tuple[str, ...] = get_args(DirectionLiteral)
ROLES: tuple[str, ...] = get_args(RoleLiteral)
STAGE_STARTS: tuple[str, ...] = get_args(StageStartsLiteral)

if TYPE_CHECKING:
    Method = MethodLiteral
    Backend = BackendLiteral
    HumanTermKind = HumanTermLiteral
    IkMode = IkModeLiteral
    IkSolver = IkSolverLiteral
    Direction = DirectionLiteral
    Role = RoleLiteral
    StageStarts = StageStartsLiteral
else:  # what Drake's YAML reader sees in the dataclasses' annotations
    Method = Backend = HumanTermKind = IkMode = IkSolver = Direction = Role = StageStarts = str
