"""The one description of a placement problem: :class:`Scenario`, and its YAML files.

A scenario says which robot, which cell, which weights, bounds, IK and solver
settings, tool offset, restarts, seed and workers; :func:`optimize_placement`
takes it (``scenario=``), every saved result carries it, and
``PlacementResult.load(path).scenario`` gives it back typed. It loads through
``pydrake.common.yaml.yaml_load_typed``; every field is optional::

    robot: {name: iiwa14}        # or {name: my_arm, url: package://..., end_effector: tool0,
                                 #     packages: {my_pkg: /path/to/my_pkg}}
    cell: {tables: [{center: [0.5, 0.85], size: [1.6, 0.7], height: 0.75}]}
    weights: {accuracy: 1.0e6, human: 2.0, human_term: log_density}
    bounds: {x: [-1.5, 1.5], y: [-1.5, 1.5], yaw: [-3.141592653589793, 3.141592653589793]}
    ik: {position_weight: 1.0e4, rest_posture_weight: 0.01}   # the soft-IK objective
    batch: {max_iterations: 100, tolerance: 1.0e-6}           # the batched solver
    descent: {initial_step: 0.1}
    tool_offset: {translation: [0.0, 0.0, 0.05], rotation: !Rpy {deg: [0, 0, 90]}}
    restarts: 8
    seed: 0
    workers: null        # null: one process per core
    keyframes: 40        # null: search on every frame, cold
    stage_starts: both   # the keyframe stage's IK: warm, cold, or both (every other restart)
    prune_at: [5, 15]    # set the worse half of the restarts aside after 5, then 15 iterations
                         # (default []: every restart descends to its end)
    starts: [[0.4, -0.2, 0.8]]   # also start here, [x m, y m, yaw rad] (default: none)
"""

# No `from __future__ import annotations` here: Drake's YAML reader needs the
# fields' real types.

import difflib
import math
import numbers
import os
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TypeVar

import numpy as np
import yaml
from pydrake.common.schema import Transform
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform

from drake_collab._files import atomic_write
from drake_collab._paths import not_a_file
from drake_collab.exceptions import ConfigError, InvalidInputError, shown
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.geometry.transforms import rigid_transform
from drake_collab.schema.batch_ik import BatchIkConfig
from drake_collab.schema.cell import Cell
from drake_collab.schema.choices import METHODS, STAGE_STARTS, Method, StageStarts
from drake_collab.schema.clearance import ClearanceConfig
from drake_collab.schema.requirements import RequirementsConfig
from drake_collab.schema.robot_source import RobotSource
from drake_collab.schema.solvers import DescentConfig, IkConfig, placement_ik_config
from drake_collab.schema.weights import CostWeights

__all__ = ["METHODS", "BoundsConfig", "Scenario", "load_scenario", "save_scenario"]


@dataclass
class BoundsConfig:
    """The search box: x, y [m] and yaw [rad] as [lo, hi] pairs (yaw over 2π: free)."""

    x: list[float] = field(default_factory=lambda: [-1.5, 1.5])
    y: list[float] = field(default_factory=lambda: [-1.5, 1.5])
    yaw: list[float] = field(default_factory=lambda: [-math.pi, math.pi])

    def to_bounds(self) -> PlacementBounds:
        """The :class:`~drake_collab.PlacementBounds` these numbers describe."""
        try:
            return PlacementBounds(x=_pair(self.x), y=_pair(self.y), yaw=_pair(self.yaw))
        except (ValueError, TypeError) as err:
            raise ConfigError(f"bounds: {err}") from err

    @classmethod
    def from_bounds(cls, bounds: PlacementBounds) -> "BoundsConfig":
        return cls(x=list(bounds.x), y=list(bounds.y), yaw=list(bounds.yaw))


def _pair(values: list[float]) -> tuple[float, float]:
    if len(values) != 2:
        raise ConfigError(f"bounds need [lo, hi], got {shown(values)}")
    return float(values[0]), float(values[1])


def _is_int(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


@dataclass
class Scenario:
    """One placement problem's settings (see the module docstring for the YAML form).

    Attributes:
        robot: which robot (a shipped name, or a model URL with its packages and
            end-effector frame); None for a robot built in code
            (``Robot.from_plant``), which a result cannot rebuild by itself.
        cell: the robot's surroundings (tables, boxes, walls); None: an empty cell.
        weights: the cost's α's.
        bounds: the search box; None: :func:`~drake_collab.search.optimizer.default_bounds`.
        ik: the soft-IK objective (weights, tolerances) and Drake IK's settings.
        batch: the batched solver's settings (iterations, tolerance, ...).
        descent: the descent's settings.
        tool_offset: X_EH, the demonstrated wrist frame H in the end-effector frame
            E (translation [m], rotation); None: H = E.
        z_offset: fixed height [m] added to the demonstration.
        x_center: workspace centre p_W [m]; None: the robot's shoulder.
        method: ``"default"`` or ``"paper"``.
        restarts: random starts (≥ 1); seed: their seed (≥ 0).
        workers: processes the restarts are shared among; None: one per core.
        max_iterations: descent iterations per restart at most (≥ 0).
        keyframes: frames of the search stage (≥ 2); None: no search stage.
        stage_starts: where the search stage's IK starts each frame at every
            evaluation: ``"warm"``, from its answer at the restart's last accepted θ
            (fewer solver iterations, but φ then depends on the path the descent
            took, and frames can stay on a worse branch of the arm's IK);
            ``"cold"``, from the rest posture along the path, as everywhere else (φ
            depends on θ alone); ``"both"`` (the default): every other restart warm,
            from the first, and the refinement finishes the best of each in turn
            (several takes together always start cold).
            Measured on the paper's problem: warm φ* 1.709, cold −6.295 (BUILD_NOTES,
            "Cold search stage"); cold alone missed the comfort requirement once on
            the real KTH take where warm met it.
        refine: restarts finished on every frame after the search stage (≥ 1).
        prune_at: iterations of the search stage after which the worse half of the
            restarts still descending is set aside (successive halving; never below
            ``refine`` restarts), increasing; [] (the default) keeps every restart
            descending. The restarts set aside stay candidates of the requirements'
            search. Measured: [5, 15] takes 2.3–3.4× fewer evaluations and finds the
            same φ* on the paper's problem, a lower one on the product's, but a
            worse one (+8 %) on ``make demo``'s, where the restart that wins looks
            worst early on (BUILD_NOTES, "Successive halving").
        starts: placements the search starts from besides the random restarts,
            each [x m, y m, yaw rad] inside the bounds (a take's own θ*, say,
            for one placement of several takes); each is finished on every frame.
        clearance: the margins kept from the cell and the partner, the handover zone.
        requirements: what makes an answer usable, met in their order
            (:class:`~drake_collab.schema.requirements.RequirementsConfig`).
        check_plausible: check the inputs look like people's wrists in metres
            (heights, extents: a warning) and that the workspace model and the
            demonstration are on one scale (within ×20, else an error: mm beside
            m, say). False: "I mean it", no check.

    Every field can be given to :func:`~drake_collab.optimize_placement` by name as an
    override (``optimize_placement(demo, model, scenario, restarts=4, cell=cell)``); the
    rules are those of :meth:`with_overrides`. ``robot=`` there takes a built
    :class:`~drake_collab.Robot` or, for this field, a :class:`RobotSource`.
    """

    robot: RobotSource | None = field(default_factory=RobotSource)
    cell: Cell | None = None
    weights: CostWeights = field(default_factory=CostWeights)
    bounds: BoundsConfig | None = None
    ik: IkConfig = field(default_factory=placement_ik_config)
    batch: BatchIkConfig = field(default_factory=BatchIkConfig)
    descent: DescentConfig = field(default_factory=DescentConfig)
    tool_offset: Transform | None = None
    z_offset: float = 0.0
    x_center: list[float] | None = None
    method: Method = "default"
    restarts: int = 8
    seed: int = 0
    workers: int | None = None
    max_iterations: int = 100
    keyframes: int | None = 40
    stage_starts: StageStarts = "both"
    refine: int = 2
    prune_at: list[int] = field(default_factory=list)
    starts: list[list[float]] = field(default_factory=list)
    clearance: ClearanceConfig = field(default_factory=ClearanceConfig)
    requirements: RequirementsConfig = field(default_factory=RequirementsConfig)
    check_plausible: bool = True

    def validate(self) -> "Scenario":  # noqa: C901 (one flat check per field)
        """Raise :class:`ConfigError` naming the first bad field; return self."""
        sections: dict[str, type] = {
            "weights": CostWeights,
            "ik": IkConfig,
            "batch": BatchIkConfig,
            "descent": DescentConfig,
            "clearance": ClearanceConfig,
            "requirements": RequirementsConfig,
        }
        for name, kind in sections.items():
            value = getattr(self, name)
            if not isinstance(value, kind):
                raise ConfigError(
                    f"{name} must be a {kind.__name__} section (a mapping), got {shown(value)}"
                )
            value.validate()  # type: ignore[attr-defined]
        for name, kind in (("robot", RobotSource), ("cell", Cell), ("bounds", BoundsConfig)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ConfigError(f"{name} must be a mapping or null, got {shown(value)}")
        if self.robot is not None:
            self.robot.validate()
        if self.cell is not None:
            self.cell.validate()
        if self.bounds is not None:
            self.bounds.to_bounds()
        if self.ik.mode != "soft":
            raise ConfigError("ik.mode must be 'soft': the placement cost uses soft IK")
        if self.method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.stage_starts not in STAGE_STARTS:
            raise ConfigError(
                f"stage_starts must be one of {STAGE_STARTS}, got {shown(self.stage_starts)}"
            )
        counts = {
            "restarts": (self.restarts, 1),
            "seed": (self.seed, 0),
            "max_iterations": (self.max_iterations, 0),
            "refine": (self.refine, 1),
        }
        for name, (value, least) in counts.items():
            if not _is_int(value) or value < least:
                raise ConfigError(f"{name} must be an integer >= {least}, got {shown(value)}")
        if self.seed >= 2**63:
            raise ConfigError(f"seed must be below 2**63, got {self.seed}")
        for name, least in (("workers", 1), ("keyframes", 2)):
            value = getattr(self, name)
            if value is not None and (not _is_int(value) or value < least):
                raise ConfigError(
                    f"{name} must be an integer >= {least} or null, got {shown(value)}"
                )
        if not _is_real(self.z_offset) or not math.isfinite(self.z_offset):
            raise ConfigError(f"z_offset must be a finite number [m], got {shown(self.z_offset)}")
        if self.x_center is not None:
            center = np.asarray(self.x_center, dtype=object)
            if center.shape != (3,) or not all(_is_real(v) and math.isfinite(v) for v in center):
                raise ConfigError(
                    f"x_center must be 3 finite numbers [m], got {shown(self.x_center)}"
                )
        if self.tool_offset is not None:
            self.tool_offset_transform()
        if not isinstance(self.check_plausible, bool):
            raise ConfigError(
                f"check_plausible must be true or false, got {self.check_plausible!r}"
            )
        prune = self.prune_at
        if (
            not isinstance(prune, list)
            or not all(_is_int(v) and v >= 1 for v in prune)
            or any(b <= a for a, b in zip(prune, prune[1:], strict=False))
        ):
            raise ConfigError(
                f"prune_at must be a list of increasing iteration counts >= 1 "
                f"(e.g. [5, 15]; [] for none), got {shown(prune)}"
            )
        if not isinstance(self.starts, list):
            raise ConfigError(f"starts must be a list of [x, y, yaw], got {shown(self.starts)}")
        for k, start in enumerate(self.starts):
            values = np.asarray(start, dtype=object)
            if values.shape != (3,) or not all(_is_real(v) and math.isfinite(v) for v in values):
                raise ConfigError(
                    f"starts[{k}] must be 3 finite numbers [x m, y m, yaw rad], got {shown(start)}"
                )
        return self

    # ----------------------------------------------------------- conversions
    def tool_offset_transform(self) -> RigidTransform | None:
        """X_EH as a ``RigidTransform`` (None: no offset)."""
        if self.tool_offset is None:
            return None
        if not isinstance(self.tool_offset, Transform):
            raise ConfigError(f"tool_offset must be a Transform mapping, got {self.tool_offset!r}")
        if self.tool_offset.base_frame not in (None, ""):
            raise ConfigError(
                "tool_offset is X_EH in the end-effector frame; leave its base_frame empty, "
                f"got {self.tool_offset.base_frame!r}"
            )
        try:
            if not self.tool_offset.IsDeterministic():
                raise ConfigError("tool_offset must be deterministic (no random distributions)")
            X = self.tool_offset.GetDeterministicValue()
        except (RuntimeError, TypeError, ValueError) as err:
            raise ConfigError(f"tool_offset: {err}") from err
        try:
            return rigid_transform(X)
        except InvalidInputError as err:
            raise ConfigError(str(err)) from None

    def placement_bounds(self) -> PlacementBounds | None:
        """The search box (None: the default box around the robot)."""
        return None if self.bounds is None else self.bounds.to_bounds()

    def with_overrides(self, **overrides: object) -> "Scenario":
        """A copy with the given fields replaced: the one way a caller changes a setting.

        * A name must be a field (``ik_config`` and ``batch_config`` are taken for
          ``ik`` and ``batch``); an unknown one is a :class:`ConfigError` naming it.
        * None keeps the scenario's own value (so a caller can pass an optional
          argument through), except for ``keyframes``, where None means no
          keyframe stage.
        * Values in the caller's types are converted: ``bounds`` a
          :class:`~drake_collab.PlacementBounds`, ``tool_offset`` a
          ``RigidTransform`` or 4×4 array [m], ``x_center`` an array [m],
          ``starts`` Placements or (x [m], y [m], yaw [rad]) triples, numpy integers.

        The copy is not validated: :meth:`validate` (or :meth:`canonical`) does that.
        """
        known = {f.name for f in fields(self)}
        given: dict[str, object] = {}
        for name, value in overrides.items():
            key = _ALIASES.get(name, name)
            if key not in known:
                close = difflib.get_close_matches(name, sorted(known | set(_ALIASES)), n=1)
                raise ConfigError(
                    f"Scenario has no field {name!r}"
                    + (f" (did you mean {close[0]!r}?)" if close else "")
                    + f"; its fields are {', '.join(sorted(known))}"
                )
            if value is None and key != "keyframes":
                continue
            if key in given:
                raise ConfigError(f"{key!r} given twice (as {name!r} too)")
            given[key] = _converted(key, value)
        return replace(self, **given)  # type: ignore[arg-type]

    def to_yaml(self) -> str:
        """The scenario as YAML text (what :func:`save_scenario` writes)."""
        text = yaml_dump_typed(self)
        # Drake's writer leaves out a None; where the default is not None
        # (keyframes), leaving it out would read back as the default.
        defaults = Scenario()
        for f in fields(self):
            if getattr(self, f.name) is None and getattr(defaults, f.name) is not None:
                text += f"{f.name}: null\n"
        return text

    @classmethod
    def from_yaml(cls, text: str, *, source: str = "scenario") -> "Scenario":
        """Parse and validate YAML text; errors name ``source`` (a file name, say)."""
        return parse_typed_yaml(text, cls, source=source, what="scenario")

    def canonical(self) -> "Scenario":
        """This scenario after one trip through YAML: exactly what a result stores.

        The tool offset's rotation is written as roll-pitch-yaw degrees; running
        the canonical form makes a rerun from a saved result bit-identical.
        """
        return Scenario.from_yaml(self.validate().to_yaml())


# Keyword names earlier releases used for two fields.
_ALIASES = {"ik_config": "ik", "batch_config": "batch"}


def _converted(name: str, value: object) -> object:
    """An override in the caller's type as the field's type (see Scenario.with_overrides)."""
    if name == "bounds" and isinstance(value, PlacementBounds):
        return BoundsConfig.from_bounds(value)
    if name == "tool_offset":
        return as_transform(value)
    if name == "x_center":
        center = np.asarray(value, dtype=float)
        if center.shape != (3,) or not np.all(np.isfinite(center)):
            raise InvalidInputError(f"x_center must be 3 finite numbers [m], got {shown(value)}")
        return center.tolist()
    if name == "starts":
        return as_starts(value)
    if name == "z_offset" and _is_real(value):
        return float(value)  # type: ignore[arg-type]
    if _is_int(value):
        return int(value)  # type: ignore[call-overload]
    return value


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split()) or type(err).__name__


def _which_key(schema: type, text: str, err: BaseException) -> str:
    """Drake's loader often does not say where a value is wrong: find the top-level key."""
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as syntax:
        return f"YAML syntax error: {_one_line(syntax)}"
    if document is not None and not isinstance(document, dict):
        return (
            f"the file must be a mapping of settings (key: value), got a {type(document).__name__}"
        )
    for key, value in (document or {}).items():
        try:
            yaml_load_typed(schema=schema, data=yaml.safe_dump({key: value}))
        except Exception as key_err:  # noqa: BLE001
            return f"key '{key}': {_one_line(key_err)}"
    return _one_line(err)


_Typed = TypeVar("_Typed")

# A settings file nested deeper than this is not a settings file (and would make the
# recursive YAML readers fail with a RecursionError).
MAX_YAML_DEPTH = 64


@dataclass
class _Open:
    """A YAML collection being read: where it is, and (a mapping) the keys seen so far."""

    where: str
    keys: dict[str, int] | None  # None: a sequence
    expect_key: bool = True
    key: str = ""
    index: int = 0

    def child(self) -> str:
        """The place of the node that comes next in this collection."""
        if self.keys is None:
            return f"{self.where}[{self.index}]"
        return f"{self.where}.{self.key}" if self.where else self.key


def _check_yaml_structure(text: str, source: str, what: str) -> bool:
    """Refuse duplicate keys (at any depth) and absurd nesting; return False for an empty file.

    YAML readers keep the last of two equal keys without a word (``restarts: 1``
    then ``restarts: 2`` is 2). PyYAML's event parser is not recursive, so this
    runs on any text; the recursive readers run only after it.
    """
    stack: list[_Open] = []
    nodes = 0
    try:
        for event in yaml.parse(text, Loader=yaml.SafeLoader):
            if isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                stack.pop()
                continue
            if not isinstance(event, yaml.NodeEvent):
                continue
            nodes += 1
            line = event.start_mark.line + 1
            where = ""
            if stack:
                parent = stack[-1]
                if parent.keys is None:
                    where = parent.child()
                    parent.index += 1
                elif parent.expect_key:
                    parent.expect_key = False
                    parent.key = event.value if isinstance(event, yaml.ScalarEvent) else "?"
                    if isinstance(event, yaml.ScalarEvent) and event.value != "<<":
                        if event.value in parent.keys:
                            inside = f" (in '{parent.where}')" if parent.where else ""
                            raise ConfigError(
                                f"{source}: key '{event.value}'{inside} appears twice, on lines "
                                f"{parent.keys[event.value]} and {line}; a YAML reader would "
                                "silently keep the last one"
                            )
                        parent.keys[event.value] = line
                else:
                    where = parent.child()
                    parent.expect_key = True
            if isinstance(event, yaml.CollectionStartEvent):
                if len(stack) >= MAX_YAML_DEPTH:
                    raise ConfigError(
                        f"{source}, line {line}: nested more than {MAX_YAML_DEPTH} levels deep; "
                        f"a {what} is a few levels deep"
                    )
                mapping = isinstance(event, yaml.MappingStartEvent)
                stack.append(_Open(where, {} if mapping else None))
            elif nodes == 1 and isinstance(event, yaml.ScalarEvent):
                # A document that is one scalar: null (`~`, `null`, nothing) is an empty file.
                if event.value in ("", "~", "null", "Null", "NULL") and event.implicit[0]:
                    nodes = 0
    except yaml.YAMLError as err:
        raise ConfigError(
            f"{source}: not a valid {what}: YAML syntax error: {_one_line(err)}"
        ) from err
    return nodes > 0


def parse_typed_yaml(text: str, schema: type[_Typed], *, source: str, what: str) -> _Typed:
    """``text`` read into the dataclass ``schema`` and validated (its ``validate()``).

    Errors are :class:`ConfigError` naming ``source`` and, where Drake's reader
    does not say, the top-level key. Duplicate keys and nesting deeper than
    :data:`MAX_YAML_DEPTH` are refused; an empty (or comment-only) text is the
    default ``schema()`` (every field is optional).
    """
    if not isinstance(text, str):
        raise ConfigError(f"{source}: expected YAML text, got {type(text).__name__}")
    if not _check_yaml_structure(text, source, what):
        text = "{}"
    try:
        value = yaml_load_typed(schema=schema, data=text)
    except Exception as err:  # noqa: BLE001 - Drake and PyYAML raise many kinds
        raise ConfigError(f"{source}: not a valid {what}: {_which_key(schema, text, err)}") from err
    try:
        return value.validate()
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}") from err


def load_typed_yaml(path: str | os.PathLike[str], schema: type[_Typed], *, what: str) -> _Typed:
    """A YAML file read into the dataclass ``schema`` and validated; errors name the file."""
    path = Path(path)
    reason = not_a_file(path)
    if reason is not None:
        raise ConfigError(f"{path}: no such {what}" if reason == "no such file" else
                          f"{path}: not a readable {what}: {reason}")  # fmt: skip
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text (UTF-8) YAML file") from err
    except OSError as err:
        raise ConfigError(f"{path}: cannot read ({err.strerror})") from err
    if "\x00" in text:
        raise ConfigError(f"{path}: not a text YAML file (it holds NUL bytes)")
    return parse_typed_yaml(text, schema, source=str(path), what=what)


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read a scenario YAML file; unknown keys and bad values are errors naming the file."""
    return load_typed_yaml(path, Scenario, what="scenario file")


def save_scenario(
    scenario: Scenario, path: str | os.PathLike[str], *, overwrite: bool = False
) -> Path:
    """Write a scenario as YAML (refuses to replace an existing file unless told)."""
    text = scenario.validate().to_yaml()
    try:
        return atomic_write(path, lambda tmp: tmp.write_text(text, encoding="utf-8"),
                            overwrite=overwrite)  # fmt: skip
    except ConfigError:
        raise
    except InvalidInputError as err:
        raise ConfigError(str(err)) from err


def as_transform(tool_offset: object) -> Transform:
    """A user's X_EH (RigidTransform, 4×4 array or schema Transform) as a schema Transform."""
    if isinstance(tool_offset, Transform):
        return tool_offset
    return Transform(rigid_transform(tool_offset))


def as_starts(starts: object) -> list[list[float]]:
    """Placements or (x, y, yaw) triples as the scenario's ``starts`` list."""
    if isinstance(starts, np.ndarray) and starts.ndim == 2:
        starts = list(starts)
    elif isinstance(starts, Placement | np.ndarray) or not isinstance(starts, list | tuple):
        starts = [starts]
    out = []
    for k, start in enumerate(starts):
        values = start.to_array() if isinstance(start, Placement) else start
        try:
            theta = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as err:
            raise InvalidInputError(f"starts[{k}] is not (x, y, yaw): {shown(start)}") from err
        if theta.shape != (3,) or not np.all(np.isfinite(theta)):
            raise InvalidInputError(
                f"starts[{k}] must be a Placement or 3 finite numbers (x [m], y [m], yaw [rad]), "
                f"got {shown(start)}"
            )
        out.append(theta.tolist())
    return out
