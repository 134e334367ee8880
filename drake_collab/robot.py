"""The robot: a finalized ``MultibodyPlant`` plus what inverse kinematics needs.

A :class:`Robot` names the end-effector frame, the joints that IK may move (the
revolute/prismatic joints on the kinematic path from the world to the end
effector), their limits, a rest posture and a workspace centre. Everything
else in the plant (tables, other robots, a floating object) keeps the value it
has in the robot's context.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, FrameIndex, ModelInstanceIndex

from drake_collab.exceptions import FrameNotFoundError, InvalidInputError, RobotModelError

__all__ = [
    "Robot",
    "SHIPPED_MODELS",
    "add_robot_model",
    "load_robot",
    "models_path",
    "register_package",
]

MODELS_PACKAGE = "drake_collab_models"

# name -> (URL, end-effector frame, rest posture [rad]).
# The rest postures are bent-elbow, wrist-bent, hand-in-front configurations:
# away from every joint limit and from the straight-arm (elbow) and aligned-wrist
# singularities, so IK regularised towards them stays well conditioned.
SHIPPED_MODELS: dict[str, tuple[str, str, tuple[float, ...]]] = {
    "iiwa14": (
        f"package://{MODELS_PACKAGE}/kuka_iiwa14/iiwa14.urdf",
        "iiwa_link_ee",
        (0.0, 0.5, 0.0, -1.5, 0.0, 0.8, 0.0),
    ),
    "lwr4": (
        f"package://{MODELS_PACKAGE}/kuka_lwr4/lwr4plus.urdf",
        "lwr_link_ee",
        (0.0, -0.5, 0.0, 1.5, 0.0, -0.8, 0.0),
    ),
}


def models_path() -> Path:
    """The folder of the shipped models (the ``drake_collab_models`` package)."""
    return Path(str(resources.files(MODELS_PACKAGE)))


def register_package(package_map: PackageMap, name: str, path: str | Path) -> None:
    """Register a local ROS package folder ``path`` under ``name``.

    Drake's default package map already knows some names (``drake_models``) as
    remote archives that cannot be downloaded offline; a local folder given
    here replaces such an entry instead of failing.
    """
    path = Path(path)
    if not path.is_dir():
        raise RobotModelError(f"package '{name}': {path} is not a folder")
    if package_map.Contains(name):
        # Never GetPath() here: for a remote entry it would start a download.
        package_map.Remove(name)
    package_map.Add(name, str(path))


def _position_joints_on_path(plant: MultibodyPlant, body) -> list:
    """The 1-DoF joints from the world to ``body``, base first."""
    inboard = {}
    for joint_index in plant.GetJointIndices():
        joint = plant.get_joint(joint_index)
        inboard[int(joint.child_body().index())] = joint
    chain = []
    current = body
    world_index = int(plant.world_body().index())
    while int(current.index()) != world_index:
        joint = inboard.get(int(current.index()))
        if joint is None:
            # A free body: Drake gives it an implicit floating joint.
            raise RobotModelError(
                f"body '{current.name()}' on the way to the end effector is floating "
                "(not welded to the world): weld the robot's base before Finalize()"
            )
        if joint.num_positions() == 1:
            chain.append(joint)
        elif joint.num_positions() > 1:
            raise RobotModelError(
                f"joint '{joint.name()}' ({joint.type_name()}, {joint.num_positions()} positions) "
                "lies between the world and the end effector; only revolute and prismatic "
                "joints (and welds) are supported on the robot's chain"
            )
        current = joint.parent_body()
    return chain[::-1]


def _frame_names(plant: MultibodyPlant) -> list[str]:
    names = {plant.get_frame(FrameIndex(i)).name() for i in range(plant.num_frames())}
    return sorted(n for n in names if n)


def _find_frame(plant: MultibodyPlant, name: str, model_instance=None) -> Frame:
    try:
        if model_instance is not None:
            return plant.GetFrameByName(name, model_instance)
        return plant.GetFrameByName(name)
    except RuntimeError as err:
        if "multiple" in str(err).lower() or "ambiguous" in str(err).lower():
            raise FrameNotFoundError(
                f"end-effector frame '{name}' exists in several model instances; "
                "pass model_instance= to choose"
            ) from err
        raise FrameNotFoundError(
            f"end-effector frame '{name}' not found in the plant; frames are: "
            + ", ".join(_frame_names(plant))
        ) from err


class Robot:
    """A serial robot arm inside a finalized Drake ``MultibodyPlant``.

    Build one with :func:`load_robot` or :meth:`Robot.from_plant`.

    Attributes:
        plant: the finalized ``MultibodyPlant``.
        end_effector_frame: the frame E whose pose X_WE IK controls.
        num_joints: number of joints IK moves (the 1-DoF joints from world to E).
        joint_names: their names, base first.
        position_indices: their indices in the plant's position vector.
        lower_limits, upper_limits: position limits [rad or m], shape (num_joints,).
        velocity_limits: |q̇| limits [rad/s or m/s], shape (num_joints,).
        rest_posture: the posture IK is regularised towards [rad].
        workspace_center: p_W of the workspace centre [m] (default: the shoulder,
            the origin of the second joint's frame, which lies on that joint's axis).
        name: a short name for summaries.
    """

    def __init__(
        self,
        plant: MultibodyPlant,
        *,
        end_effector_frame: Frame | str,
        plant_context=None,
        model_instance: ModelInstanceIndex | None = None,
        rest_posture: Sequence[float] | None = None,
        workspace_center: Sequence[float] | None = None,
        name: str = "",
    ):
        if not isinstance(plant, MultibodyPlant):
            raise RobotModelError(f"expected a pydrake MultibodyPlant, got {type(plant).__name__}")
        if not plant.is_finalized():
            raise RobotModelError(
                "the MultibodyPlant is not finalized: call plant.Finalize() before making a Robot"
            )
        if isinstance(end_effector_frame, str):
            end_effector_frame = _find_frame(plant, end_effector_frame, model_instance)
        self.plant = plant
        self.end_effector_frame = end_effector_frame
        self.name = name or end_effector_frame.name()
        # The robot owns a standalone copy of the caller's context: the values of
        # all non-robot positions are taken from it, and IK never writes into the
        # caller's context.
        if plant_context is None:
            self._context = plant.CreateDefaultContext()
        else:
            plant.ValidateContext(plant_context)
            # A plant context inside a diagram cannot be cloned; copy its
            # state and parameters into a standalone one instead.
            self._context = plant.CreateDefaultContext()
            self._context.SetTimeStateAndParametersFrom(plant_context)
        joints = _position_joints_on_path(plant, end_effector_frame.body())
        if model_instance is not None:
            joints = [j for j in joints if j.model_instance() == model_instance]
        if not joints:
            raise RobotModelError(
                "no revolute or prismatic joint between the world and "
                f"'{end_effector_frame.name()}'"
            )
        self._joints = joints
        self.joint_names = [j.name() for j in joints]
        self.num_joints = len(joints)
        self.position_indices = np.array([j.position_start() for j in joints], dtype=int)
        self.velocity_indices = np.array([j.velocity_start() for j in joints], dtype=int)
        self.lower_limits = np.array([j.position_lower_limits()[0] for j in joints])
        self.upper_limits = np.array([j.position_upper_limits()[0] for j in joints])
        self.velocity_limits = np.array(
            [min(-j.velocity_lower_limits()[0], j.velocity_upper_limits()[0]) for j in joints]
        )
        self.rest_posture = (
            self._default_rest()
            if rest_posture is None
            else self._check_q(rest_posture, "rest_posture")
        )
        if np.any(self.rest_posture < self.lower_limits) or np.any(
            self.rest_posture > self.upper_limits
        ):
            raise InvalidInputError(
                f"rest_posture {np.round(self.rest_posture, 4).tolist()} is outside the joint "
                f"limits [{np.round(self.lower_limits, 4).tolist()}, "
                f"{np.round(self.upper_limits, 4).tolist()}]"
            )
        if workspace_center is None:
            shoulder = joints[1] if len(joints) > 1 else joints[0]
            self.set_positions(self.rest_posture)
            self.workspace_center = (
                shoulder.frame_on_child().CalcPoseInWorld(self._context).translation().copy()
            )
        else:
            center = np.asarray(workspace_center, dtype=float)
            if center.shape != (3,) or not np.all(np.isfinite(center)):
                raise InvalidInputError(
                    f"workspace_center must be 3 finite numbers [m], got {workspace_center!r}"
                )
            self.workspace_center = center

    # ------------------------------------------------------------------ build
    @classmethod
    def from_plant(
        cls,
        plant: MultibodyPlant,
        *,
        end_effector_frame: Frame | str,
        plant_context=None,
        model_instance: ModelInstanceIndex | None = None,
        rest_posture: Sequence[float] | None = None,
        workspace_center: Sequence[float] | None = None,
        name: str = "",
    ) -> Robot:
        """A robot inside a user's own finalized plant.

        Args:
            plant: a finalized ``MultibodyPlant``, possibly inside a Diagram with a
                SceneGraph, other bodies and model instances.
            end_effector_frame: the frame (or its name) whose pose IK controls.
            plant_context: the plant's context (e.g. from
                ``plant.GetMyContextFromRoot(diagram_context)``); every position
                that is not one of the robot's joints keeps its value here. It is
                copied, never written to. Default: the plant's default context.
            model_instance: restrict the robot's joints (and the frame lookup) to
                this model instance.
            rest_posture: posture [rad] IK is regularised towards.
            workspace_center: p_W [m] of the workspace centre (default: the shoulder).
            name: a short name for summaries (default: the model instance's name,
                else the end-effector frame's).
        """
        if not name and model_instance is not None and plant.is_finalized():
            name = plant.GetModelInstanceName(model_instance)
        return cls(
            plant,
            end_effector_frame=end_effector_frame,
            plant_context=plant_context,
            model_instance=model_instance,
            rest_posture=rest_posture,
            workspace_center=workspace_center,
            name=name,
        )

    def _default_rest(self) -> np.ndarray:
        for _, ee_name, rest in SHIPPED_MODELS.values():
            if self.end_effector_frame.name() == ee_name and self.num_joints == len(rest):
                q = np.array(rest)
                if np.all(q >= self.lower_limits) and np.all(q <= self.upper_limits):
                    return q
        # Any other arm: its posture in the given context, clipped a tenth of
        # the range inside the limits (an unknown arm has no safer guess).
        q = self.plant.GetPositions(self._context)[self.position_indices]
        lo, hi = self.lower_limits, self.upper_limits
        margin = np.where(np.isfinite(hi - lo), 0.1 * (hi - lo), 0.0)
        return np.clip(q, lo + margin, hi - margin)

    # ------------------------------------------------------------- kinematics
    @property
    def context(self):
        """The robot's own plant context (non-robot positions live here)."""
        return self._context

    def _check_q(self, q, what: str = "q") -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (self.num_joints,):
            raise InvalidInputError(
                f"{what} must have {self.num_joints} joint values ({', '.join(self.joint_names)}),"
                f" got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            raise InvalidInputError(f"{what} contains NaN or infinite values: {q.tolist()}")
        return q

    def full_positions(self, q) -> np.ndarray:
        """The plant's whole position vector with the robot's joints set to q [rad]."""
        q = self._check_q(q)
        q_full = self.plant.GetPositions(self._context).copy()
        q_full[self.position_indices] = q
        return q_full

    def set_positions(self, q) -> None:
        """Set the robot's joints to q [rad] in the robot's own context."""
        self.plant.SetPositions(self._context, self.full_positions(q))

    def end_effector_pose(self, q) -> RigidTransform:
        """X_WE at joint positions q [rad]."""
        self.set_positions(q)
        return self.end_effector_frame.CalcPoseInWorld(self._context)

    def reach(self) -> float:
        """An upper bound [m] on the distance from the shoulder to the end effector.

        The sum of the distances between consecutive joint origins from the
        second joint (the workspace centre) out to the end-effector frame: the
        length of the arm stretched straight.
        """
        self.set_positions(self.rest_posture)
        points = [
            j.frame_on_child().CalcPoseInWorld(self._context).translation()
            for j in self._joints[1:]
        ]
        points.append(self.end_effector_frame.CalcPoseInWorld(self._context).translation())
        return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))

    def within_limits(self, q, *, tolerance: float = 1e-9) -> np.ndarray:
        """Whether q (n,) or (N, n) lies inside the position limits (per row)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        ok = np.all(q >= self.lower_limits - tolerance, axis=1) & np.all(
            q <= self.upper_limits + tolerance, axis=1
        )
        return ok

    def random_positions(self, rng: np.random.Generator, num: int | None = None) -> np.ndarray:
        """Joint positions drawn uniformly inside the (finite-ised) limits [rad]."""
        lo = np.where(np.isfinite(self.lower_limits), self.lower_limits, -np.pi)
        hi = np.where(np.isfinite(self.upper_limits), self.upper_limits, np.pi)
        shape = (self.num_joints,) if num is None else (num, self.num_joints)
        return rng.uniform(lo, hi, size=shape)

    def __repr__(self) -> str:
        return (
            f"Robot({self.name!r}, {self.num_joints} joints, "
            f"end effector '{self.end_effector_frame.name()}')"
        )


def _root_body(plant: MultibodyPlant, instance: ModelInstanceIndex):
    children = {
        int(plant.get_joint(j).child_body().index()) for j in plant.GetJointIndices(instance)
    }
    roots = [plant.get_body(b) for b in plant.GetBodyIndices(instance) if int(b) not in children]
    return roots


def add_robot_model(
    plant: MultibodyPlant,
    url: str,
    *,
    base_frame: str | None = None,
    packages: Mapping[str, str | Path] | None = None,
) -> ModelInstanceIndex:
    """Parse a robot model into ``plant`` (not finalized) with its base welded to the world.

    Args:
        plant: a plant still being built (with or without a SceneGraph).
        url: a URDF/SDF path or a ``package://`` URL (our ``drake_collab_models``
            is registered).
        base_frame: the frame welded to the world origin (default: the model's
            root link; nothing is welded if the model welds itself).
        packages: extra ROS packages, name -> local folder.
    """
    parser = Parser(plant)
    register_package(parser.package_map(), MODELS_PACKAGE, models_path())
    for pkg_name, pkg_path in (packages or {}).items():
        register_package(parser.package_map(), pkg_name, pkg_path)
    try:
        if "://" in url:
            instances = parser.AddModels(url=url)
        else:
            path = Path(url)
            if not path.is_file():
                raise RobotModelError(f"robot model file not found: {path}")
            instances = parser.AddModels(file_name=str(path))
    except RuntimeError as err:
        raise RobotModelError(f"could not parse robot model {url}: {err}") from err
    instance = instances[0]
    if base_frame is not None:
        try:
            base = plant.GetFrameByName(base_frame, instance)
        except RuntimeError as err:
            raise FrameNotFoundError(f"base frame '{base_frame}' not found in {url}") from err
        plant.WeldFrames(plant.world_frame(), base, RigidTransform())
    else:
        for root in _root_body(plant, instance):
            if int(root.index()) != int(plant.world_body().index()):
                plant.WeldFrames(plant.world_frame(), root.body_frame(), RigidTransform())
                break
    return instance


def load_robot(
    name_or_path: str | Path = "iiwa14",
    *,
    end_effector: str | None = None,
    base_frame: str | None = None,
    packages: Mapping[str, str | Path] | None = None,
) -> Robot:
    """Load a robot arm into a new plant, its base welded to the world origin.

    Args:
        name_or_path: ``"iiwa14"`` (KUKA LBR iiwa 14 R820) or ``"lwr4"`` (KUKA LWR 4+),
            our shipped models; or a URDF/SDF file path or ``package://`` URL.
        end_effector: the end-effector frame name (default for shipped models:
            ``iiwa_link_ee`` / ``lwr_link_ee``; required for other files unless
            they contain one of those).
        base_frame: the frame welded to the world (default: the model's root link;
            nothing is welded if the model already welds itself).
        packages: extra ROS packages to register, name -> local folder (e.g.
            ``{"drake_models": "../shared/drake_models"}``).
    """
    text = str(name_or_path)
    if text in SHIPPED_MODELS:
        url, default_ee, _ = SHIPPED_MODELS[text]
        model_name = text
    elif "://" in text or text.endswith((".urdf", ".sdf", ".xml", ".dmd.yaml")):
        url, default_ee, model_name = text, None, Path(text).stem
    else:
        raise RobotModelError(
            f"unknown robot '{text}': use one of {', '.join(sorted(SHIPPED_MODELS))}, "
            "or a path to a URDF/SDF file, or a package:// URL"
        )
    plant = MultibodyPlant(time_step=0.0)
    instance = add_robot_model(plant, url, base_frame=base_frame, packages=packages)
    plant.Finalize()
    ee = end_effector or default_ee
    if ee is None:
        for _, known_ee, _ in SHIPPED_MODELS.values():
            if plant.HasFrameNamed(known_ee):
                ee = known_ee
                break
    if ee is None:
        raise FrameNotFoundError(
            f"{url}: name the end-effector frame with end_effector=...; frames are: "
            + ", ".join(_frame_names(plant))
        )
    robot = Robot(plant, end_effector_frame=_find_frame(plant, ee), model_instance=instance)
    robot.name = model_name
    return robot
