"""Solver settings, loadable from YAML: Drake IK (:class:`IkConfig`) and the descent over θ.

:func:`placement_ik_config` is the soft-IK setting the placement cost uses by default.
"""

from dataclasses import dataclass

import numpy as np

from drake_collab.exceptions import ConfigError, shown
from drake_collab.schema.choices import (
    DIRECTIONS,
    IK_MODES,
    IK_SOLVERS,
    Direction,
    IkMode,
    IkSolver,
)


@dataclass
class IkConfig:
    """Settings of one inverse-kinematics solve (loadable with ``yaml_load_typed``).

    Attributes:
        mode: ``"constrained"`` or ``"soft"`` (see the module docstring).
        position_tolerance: half-width [m] of the position box (constrained), and
            the per-axis error under which a frame counts as reached (both modes).
        orientation_tolerance: angle [rad] of the orientation constraint and of
            the success test.
        position_weight: soft mode, weight [1/m²] of the squared position error.
        orientation_weight: soft mode, weight [1/rad²] of the squared angle error
            (Drake's cost c·(1 − cos θ) with c = 2·weight, ≈ weight·θ² for small θ).
        rest_posture_weight: weight [1/rad²] of ‖q − q_rest‖² (both modes).
        solver: ``"snopt"``, ``"ipopt"`` or ``"auto"`` (SNOPT where available).
        max_iterations: Drake IK only: the solver's iteration limit (SNOPT major
            iterations, IPOPT max_iter). The batched solver (the placement
            search's default) takes its own from ``BatchIkConfig.max_iterations``.
        solver_tolerance: Drake IK only: the solver's optimality and feasibility
            tolerance. The batched solver's is ``BatchIkConfig.tolerance``.
        position_only: ignore target orientations.
        attempts: random re-seeds after a failed constrained solve.
        seed: seed of those re-seeds.
        joint_margin: the answers keep every joint this far [rad] inside its
            limits (a narrower joint keeps its middle third); 0: the limits.
    """

    mode: IkMode = "constrained"
    position_tolerance: float = 1e-4
    orientation_tolerance: float = 1e-3
    position_weight: float = 100.0
    orientation_weight: float = 1.0
    rest_posture_weight: float = 1e-4
    solver: IkSolver = "auto"
    max_iterations: int = 500
    solver_tolerance: float = 1e-7
    position_only: bool = False
    attempts: int = 20
    seed: int = 0
    joint_margin: float = 0.0

    def validate(self) -> "IkConfig":
        """Raise ``ConfigError`` on an invalid setting; return self."""
        if self.mode not in IK_MODES:
            raise ConfigError(f"IkConfig.mode must be one of {IK_MODES}, got {self.mode!r}")
        if self.solver not in IK_SOLVERS:
            raise ConfigError(f"IkConfig.solver must be one of {IK_SOLVERS}, got {self.solver!r}")
        for name in ("position_tolerance", "orientation_tolerance", "solver_tolerance"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ConfigError(f"IkConfig.{name} must be > 0, got {shown(value)}")
        for name in ("position_weight", "orientation_weight", "rest_posture_weight"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ConfigError(f"IkConfig.{name} must be >= 0, got {shown(value)}")
        if not (np.isfinite(self.joint_margin) and self.joint_margin >= 0):
            raise ConfigError(
                "IkConfig.joint_margin must be a finite angle >= 0 [rad], "
                f"got {shown(self.joint_margin)}"
            )
        if self.max_iterations < 1 or self.attempts < 0:
            raise ConfigError("IkConfig.max_iterations must be >= 1 and attempts >= 0")
        return self


@dataclass
class DescentConfig:
    """Settings of the gradient descent (loadable with ``yaml_load_typed``).

    Attributes:
        fd_step_xy: central-difference step in x and y [m].
        fd_step_yaw: central-difference step in yaw [rad].
        initial_step: RMS point displacement of a restart's first trial step [m].
        armijo: sufficient-decrease constant c in f(θ⁺) ≤ f(θ) + c·∇f·(θ⁺ − θ).
        max_backtracks: step halvings before the line search gives up.
        step_tolerance: stop when a step moves the points by less than this (RMS) [m].
        cost_tolerance: stop when |f(θ) − f(θ⁺)| ≤ cost_tolerance·max(1, |f(θ)|).
        direction: ``"steepest"`` (the paper's gradient descent, in the
            displacement metric), ``"bfgs"`` (quasi-Newton: the metric is
            learned from the gradients met, which crosses the long curved
            valleys of φ in tens of steps instead of hundreds) or ``"lbfgsb"``
            (scipy's L-BFGS-B in centroid coordinates, :mod:`drake_collab.search.lbfgs`).
            ``"auto"``: steepest for ``method="paper"``, BFGS otherwise (L-BFGS-B
            found the optimum's basin less often: BUILD_NOTES.md).
    """

    fd_step_xy: float = 1e-3
    fd_step_yaw: float = 1e-3
    initial_step: float = 0.1
    armijo: float = 1e-4
    max_backtracks: int = 12
    step_tolerance: float = 1e-4
    cost_tolerance: float = 1e-7
    direction: Direction = "auto"

    def validate(self) -> "DescentConfig":
        for name in ("fd_step_xy", "fd_step_yaw", "initial_step", "step_tolerance"):
            if not getattr(self, name) > 0:
                raise ConfigError(
                    f"DescentConfig.{name} must be > 0, got {shown(getattr(self, name))}"
                )
        if not 0 < self.armijo < 1:
            raise ConfigError(f"DescentConfig.armijo must be in (0, 1), got {shown(self.armijo)}")
        if self.max_backtracks < 1 or self.cost_tolerance < 0:
            raise ConfigError("DescentConfig.max_backtracks must be >= 1, cost_tolerance >= 0")
        if self.direction not in DIRECTIONS:
            raise ConfigError(
                f"DescentConfig.direction must be one of {DIRECTIONS}, got {self.direction!r}"
            )
        return self

    @property
    def steps(self) -> np.ndarray:
        return np.array([self.fd_step_xy, self.fd_step_xy, self.fd_step_yaw])


def placement_ik_config() -> IkConfig:
    """The soft-IK settings the placement cost uses by default.

    Position dominates (1 mm of error weighs as much as 0.57° of orientation);
    the rest-posture weight is large enough to pin down the redundant arm's
    self-motion (so the joint term is a smooth function of θ) and small enough
    to move the reached point by only a few µm. A frame counts as reached within
    1 mm per axis and 1°. The IK answers keep every joint 10° inside its limits
    (a KUKA's software limits already sit a few degrees inside the hardware
    ones): a placement that needs more reaches less, and the accuracy term says so.
    """
    return IkConfig(
        mode="soft",
        position_weight=1.0e4,
        orientation_weight=100.0,
        rest_posture_weight=1.0e-2,
        position_tolerance=1e-3,
        orientation_tolerance=np.deg2rad(1.0),
        max_iterations=200,
        solver_tolerance=1e-8,
        joint_margin=np.deg2rad(10.0),
    )
