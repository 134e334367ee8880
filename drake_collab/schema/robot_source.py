"""Where a robot comes from, as text (:class:`RobotSource`), and the models we ship.

No ``from __future__ import annotations`` here: Drake's YAML reader reads the field types.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from drake_collab._packages import MODELS_PACKAGE
from drake_collab.exceptions import ConfigError


class ShippedModel(NamedTuple):
    """A model we ship: its URL, end-effector frame, rest posture and acceleration limits.

    ``rest_posture`` [rad] becomes the plant's default joint angles (joint name
    → angle); ``acceleration_limits`` [rad/s²] the joints' acceleration limits
    (joint name → symmetric limit).
    """

    url: str
    end_effector: str
    rest_posture: dict[str, float]
    acceleration_limits: dict[str, float]


# The rest postures are bent-elbow, wrist-bent, hand-in-front configurations:
# away from every joint limit and from the straight-arm (elbow) and aligned-wrist
# singularities, so IK regularised towards them stays well conditioned.
#
# Acceleration limits [rad/s²]. KUKA publishes none for either arm (its sheets give
# position, velocity and torque limits; the controller limits acceleration through
# torque), so these are measured / assumed values:
# - iiwa14: the per-axis limits Drake's own iiwa14 models carry
#   (drake_models/iiwa_description/urdf/iiwa14_*.urdf, `drake:acceleration`),
#   which Drake's iiwa_description README derives from the measured averages in
#   Table 4 of C. Larsen, "Including a Collaborative Robot in Digital Twin
#   Manufacturing Systems", MSc thesis, Chalmers, Gothenburg 2019:
#   8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72 rad/s² (A1..A7).
# - lwr4: we found no published or measured joint acceleration figures for the
#   LWR 4+ (searched: KUKA/FRI documentation excerpts, ROS LWR packages). The LWR 4+
#   is the iiwa's lighter (16 kg vs 30 kg) predecessor with faster axes
#   (110–204 °/s vs 75–135 °/s), so the iiwa14's measured values are used as a
#   conservative stand-in. Override with your controller's settings
#   (Robot.from_plant(acceleration_limits=...) or robot.acceleration_limits = ...).
_IIWA_ACCELERATIONS = (8.57, 8.57, 8.74, 11.36, 12.23, 15.72, 15.72)


def _per_joint(prefix: str, values: Sequence[float]) -> dict[str, float]:
    return {f"{prefix}_{k}": v for k, v in enumerate(values, start=1)}


SHIPPED_MODELS: dict[str, ShippedModel] = {
    "iiwa14": ShippedModel(
        url=f"package://{MODELS_PACKAGE}/kuka_iiwa14/iiwa14.urdf",
        end_effector="iiwa_link_ee",
        rest_posture=_per_joint("iiwa_joint", (0.0, 0.5, 0.0, -1.5, 0.0, 0.8, 0.0)),
        acceleration_limits=_per_joint("iiwa_joint", _IIWA_ACCELERATIONS),
    ),
    "lwr4": ShippedModel(
        url=f"package://{MODELS_PACKAGE}/kuka_lwr4/lwr4plus.urdf",
        end_effector="lwr_link_ee",
        rest_posture=_per_joint("lwr_joint", (0.0, -0.5, 0.0, 1.5, 0.0, -0.8, 0.0)),
        acceleration_limits=_per_joint("lwr_joint", _IIWA_ACCELERATIONS),
    ),
}


_MODEL_SUFFIXES = (".urdf", ".sdf", ".xml", ".dmd.yaml")


# --------------------------------------------------------------------------- the source
@dataclass
class RobotSource:
    """Where a robot comes from, as text: enough to rebuild it (``load_robot(source)``).

    Loadable with ``yaml_load_typed`` (e.g. ``robot: {name: lwr4}`` in a scenario).

    Args:
        name: a shipped model (``"iiwa14"``, ``"lwr4"``) when ``url`` is None;
            else a free label for the robot.
        url: a URDF/SDF file path or ``package://`` URL (None: the shipped model ``name``).
        packages: ROS packages the URL needs, name → local folder.
        end_effector: the end-effector frame (None: the shipped model's, or one
            of ``iiwa_link_ee``/``lwr_link_ee`` if the file has it).
        base_frame: the frame welded to the world origin (None: the model's root link).
    """

    name: str = "iiwa14"
    url: str | None = None
    packages: dict[str, str] = field(default_factory=dict)
    end_effector: str | None = None
    base_frame: str | None = None

    def validate(self) -> "RobotSource":
        """Check the fields; return self."""
        if not isinstance(self.name, str) or not self.name:
            raise ConfigError(f"robot.name must be a non-empty string, got {self.name!r}")
        if self.url is None:
            if self.name not in SHIPPED_MODELS:
                raise ConfigError(
                    f"robot.name '{self.name}' is not a shipped model "
                    f"({', '.join(sorted(SHIPPED_MODELS))}); give robot.url (a URDF/SDF path "
                    "or package:// URL) for another robot"
                )
        elif not isinstance(self.url, str) or not self.url:
            raise ConfigError(f"robot.url must be a non-empty string, got {self.url!r}")
        elif "://" not in self.url and not self.url.endswith(_MODEL_SUFFIXES):
            raise ConfigError(
                f"robot.url '{self.url}' is neither a package:// URL nor a model file "
                f"({', '.join(_MODEL_SUFFIXES)})"
            )
        if not isinstance(self.packages, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in self.packages.items()
        ):
            raise ConfigError(
                f"robot.packages must map package names to folders, got {self.packages!r}"
            )
        for what in ("end_effector", "base_frame"):
            value = getattr(self, what)
            if value is not None and (not isinstance(value, str) or not value):
                raise ConfigError(f"robot.{what} must be a frame name or null, got {value!r}")
        return self
