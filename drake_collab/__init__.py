"""drake_collab: from a human-human demonstration to an optimal human-robot one, on Drake."""

from drake_collab._version import __version__
from drake_collab.batch import (
    BatchIkConfig,
    BatchIkResult,
    IkSensitivities,
    KinematicChain,
    ik_sensitivities,
    solve_batch,
    solve_path_batch,
    solve_trajectory_batch,
)
from drake_collab.cell import Cell, Table
from drake_collab.clearance import ClearanceConfig, HandoverZone
from drake_collab.config import BoundsConfig, Scenario, load_scenario, save_scenario
from drake_collab.cost import (
    CostBreakdown,
    CostWeights,
    PlacementCost,
    joint_limit_term,
    placement_ik_config,
)
from drake_collab.demo import CollaborativeDemo
from drake_collab.descent import DescentConfig, finite_difference_gradient
from drake_collab.exceptions import (
    ConfigError,
    DataFormatError,
    DrakeCollabError,
    FrameNotFoundError,
    GapTooLongError,
    InvalidInputError,
    NonFiniteCostError,
    NotFittedError,
    PlacementWarning,
    PlausibilityWarning,
    RobotModelError,
    WorkerError,
)
from drake_collab.history import RestartHistory
from drake_collab.ik import (
    IkConfig,
    IkResult,
    TrajectoryIkResult,
    solve_ik,
    solve_trajectory_ik,
)
from drake_collab.multi_take_result import MultiTakeResult
from drake_collab.optimizer import (
    default_bounds,
    final_evaluation,
    optimize_placement,
    resolve_scenario,
)
from drake_collab.placement import Placement, PlacementBounds
from drake_collab.protocols import PlacementCallback, WorkspaceDensity
from drake_collab.result import PlacementResult, VelocityCheck
from drake_collab.retime import Retiming
from drake_collab.robot import (
    Robot,
    RobotSource,
    add_robot_model,
    load_robot,
    models_path,
    register_package,
)
from drake_collab.roles import RoleResult, optimize_roles
from drake_collab.rotations import quaternion_angle, rotation_angle, wrap_angle
from drake_collab.summed_cost import SummedCost
from drake_collab.trajectory import Trajectory
from drake_collab.workspace_model import HumanWorkspaceModel

__all__ = [
    "__version__",
    "ConfigError",
    "DataFormatError",
    "DrakeCollabError",
    "FrameNotFoundError",
    "GapTooLongError",
    "InvalidInputError",
    "NonFiniteCostError",
    "NotFittedError",
    "PlacementWarning",
    "PlausibilityWarning",
    "RobotModelError",
    "WorkerError",
    # robot and IK
    "IkConfig",
    "IkResult",
    "Robot",
    "RobotSource",
    "add_robot_model",
    "TrajectoryIkResult",
    "load_robot",
    "models_path",
    "register_package",
    "rotation_angle",
    "solve_ik",
    "solve_trajectory_ik",
    # data: trajectories, demonstrations, placements, workspace model, cells
    "Cell",
    "Table",
    "CollaborativeDemo",
    "HumanWorkspaceModel",
    "Placement",
    "Trajectory",
    # placement
    "CostBreakdown",
    "CostWeights",
    "DescentConfig",
    "PlacementBounds",
    "PlacementCost",
    "PlacementResult",
    "MultiTakeResult",
    "SummedCost",
    "RestartHistory",
    "VelocityCheck",
    "default_bounds",
    "final_evaluation",
    "finite_difference_gradient",
    "joint_limit_term",
    "optimize_placement",
    "placement_ik_config",
    "quaternion_angle",
    "wrap_angle",
    # batched IK
    "BatchIkConfig",
    "BatchIkResult",
    "KinematicChain",
    "IkSensitivities",
    "ik_sensitivities",
    "solve_batch",
    "solve_path_batch",
    "solve_trajectory_batch",
    # scenario files
    "BoundsConfig",
    "PlacementCallback",
    "Scenario",
    "WorkspaceDensity",
    "resolve_scenario",
    "load_scenario",
    "save_scenario",
    # requirements, roles, timing, clearances
    "ClearanceConfig",
    "HandoverZone",
    "Retiming",
    "RoleResult",
    "optimize_roles",
]
