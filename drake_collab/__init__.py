"""drake_collab: from a human-human demonstration to an optimal human-robot one, on Drake."""

from drake_collab._version import __version__
from drake_collab.exceptions import (
    ConfigError,
    DataFormatError,
    DrakeCollabError,
    FrameNotFoundError,
    GapTooLongError,
    InvalidInputError,
    NotFittedError,
    RobotModelError,
)
from drake_collab.ik import (
    IkConfig,
    IkResult,
    TrajectoryIkResult,
    rotation_angle,
    solve_ik,
    solve_trajectory_ik,
)
from drake_collab.robot import Robot, load_robot, models_path, register_package

__all__ = [
    "__version__",
    "ConfigError",
    "DataFormatError",
    "DrakeCollabError",
    "FrameNotFoundError",
    "GapTooLongError",
    "InvalidInputError",
    "NotFittedError",
    "RobotModelError",
    # robot and IK
    "IkConfig",
    "IkResult",
    "Robot",
    "TrajectoryIkResult",
    "load_robot",
    "models_path",
    "register_package",
    "rotation_angle",
    "solve_ik",
    "solve_trajectory_ik",
]
