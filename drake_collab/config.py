"""Scenario files: everything ``optimize_placement`` takes, as YAML.

A scenario loads through ``pydrake.common.yaml.yaml_load_typed`` into
dataclasses; every field is optional and defaults to the library's default::

    weights: {accuracy: 1.0e4, human: 5.0, human_term: log_density}
    bounds: {x: [-1.5, 1.5], y: [-1.5, 1.5], yaw: [-3.14159, 3.14159]}  # yaw free
    ik: {position_weight: 1000.0, rest_posture_weight: 0.01}
    descent: {initial_step: 0.1}
    tool_offset: {xyz: [0.0, 0.0, 0.05], rpy: [0.0, 0.0, 0.0]}
    restarts: 8
    seed: 0
    max_iterations: 100
    z_offset: 0.0
    keyframes: 40        # null: search on every frame, cold
    workers: null        # null: one process per core
"""

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from drake_collab.cost import CostWeights, placement_ik_config
from drake_collab.descent import DescentConfig
from drake_collab.exceptions import ConfigError
from drake_collab.ik import IkConfig
from drake_collab.optimizer import METHODS
from drake_collab.placement import PlacementBounds

__all__ = ["BoundsConfig", "Scenario", "ToolOffset", "load_scenario", "save_scenario"]


@dataclass
class ToolOffset:
    """X_EH: the demonstrated wrist frame H in the end-effector frame E.

    Attributes:
        xyz: p_EH [m].
        rpy: roll, pitch, yaw of R_EH [rad].
    """

    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])

    def to_transform(self) -> RigidTransform:
        xyz, rpy = np.asarray(self.xyz, float), np.asarray(self.rpy, float)
        if xyz.shape != (3,) or rpy.shape != (3,) or not np.all(np.isfinite(np.r_[xyz, rpy])):
            raise ConfigError(f"tool_offset needs 3 finite xyz [m] and 3 rpy [rad], got {self}")
        return RigidTransform(RollPitchYaw(rpy), xyz)


@dataclass
class BoundsConfig:
    """The search box: x, y [m] and yaw [rad] as [lo, hi] pairs."""

    x: list[float] = field(default_factory=lambda: [-1.5, 1.5])
    y: list[float] = field(default_factory=lambda: [-1.5, 1.5])
    yaw: list[float] = field(default_factory=lambda: [-np.pi, np.pi])

    def to_bounds(self) -> PlacementBounds:
        try:
            return PlacementBounds(x=tuple(self.x), y=tuple(self.y), yaw=tuple(self.yaw))
        except ValueError as err:
            raise ConfigError(f"bounds: {err}") from err


@dataclass
class Scenario:
    """One placement problem's settings. ``bounds: None`` means the default box."""

    weights: CostWeights = field(default_factory=CostWeights)
    ik: IkConfig = field(default_factory=placement_ik_config)
    descent: DescentConfig = field(default_factory=DescentConfig)
    bounds: BoundsConfig | None = None
    tool_offset: ToolOffset | None = None
    restarts: int = 8
    seed: int = 0
    max_iterations: int = 100
    z_offset: float = 0.0
    x_center: list[float] | None = None
    method: str = "default"
    keyframes: int | None = 40
    refine: int = 2
    workers: int | None = None

    def validate(self) -> "Scenario":
        self.weights.validate()
        self.ik.validate()
        self.descent.validate()
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.restarts < 1 or self.max_iterations < 0:
            raise ConfigError("restarts must be >= 1 and max_iterations >= 0")
        if (self.keyframes is not None and self.keyframes < 2) or self.refine < 1:
            raise ConfigError("keyframes must be >= 2 (or null) and refine >= 1")
        if self.workers is not None and self.workers < 1:
            raise ConfigError("workers must be >= 1 (or null: one per core)")
        if self.x_center is not None and (
            len(self.x_center) != 3 or not np.all(np.isfinite(self.x_center))
        ):
            raise ConfigError(f"x_center must be 3 finite numbers [m], got {self.x_center}")
        if self.bounds is not None:
            self.bounds.to_bounds()
        if self.tool_offset is not None:
            self.tool_offset.to_transform()
        return self

    def optimize_kwargs(self) -> dict:
        """Keyword arguments for :func:`~drake_collab.optimize_placement`."""
        return dict(
            weights=self.weights,
            ik_config=self.ik,
            descent=self.descent,
            bounds=None if self.bounds is None else self.bounds.to_bounds(),
            tool_offset=None if self.tool_offset is None else self.tool_offset.to_transform(),
            restarts=self.restarts,
            seed=self.seed,
            max_iterations=self.max_iterations,
            z_offset=self.z_offset,
            x_center=None if self.x_center is None else list(self.x_center),
            method=self.method,
            keyframes=self.keyframes,
            refine=self.refine,
            workers=self.workers,
        )


def load_scenario(path) -> "Scenario":
    """Read a scenario YAML file; unknown keys and bad values are errors naming the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such scenario file")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except RuntimeError as err:
        raise ConfigError(f"{path}: {err}") from err
    try:
        return scenario.validate()
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from err


def save_scenario(scenario: Scenario, path, *, overwrite: bool = False) -> Path:
    """Write a scenario as YAML (refuses to replace an existing file unless told)."""
    path = Path(path)
    if path.exists() and not overwrite:
        raise ConfigError(f"{path} exists; pass overwrite=True to replace it")
    path.write_text(yaml_dump_typed(scenario))
    return path
