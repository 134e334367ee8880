"""The weights of the placement cost's terms (loadable from YAML)."""

import math
import numbers
from dataclasses import dataclass, fields

from drake_collab.exceptions import ConfigError, shown
from drake_collab.schema.choices import HUMAN_TERMS, HumanTermKind


@dataclass
class CostWeights:
    """Weights of the placement cost (loadable with ``yaml_load_typed``).

    The frame terms are sums over the N frames of the demonstration; the
    defaults were chosen on 40–200-frame handovers so that no term drowns the
    others (BUILD_NOTES.md shows how). The default human term is the log of the
    paper's density: the paper's ``"density"`` is flat (zero gradient) wherever
    the random start lands far from every mode.

    Attributes:
        accuracy: α_acc [1/m²], on Σ‖x_n − x̃_n‖².
        orientation: α_orient [1/rad²], on Σ angle².
        human: α_hum [m² for the xy density, m³ for xyz], on the density at x*.
        joints: α_joints, on the normalised joint-limit term (dimensionless).
        workspace: α_ws [1/m²], on Σ‖x_n − x_center‖².
        human_term: ``"density"`` (the paper's) or ``"log_density"`` (its
            gradient does not vanish far from the modes).
        comfort: α_comfort, on max(0, d − comfort_radius)², d the human start's
            Mahalanobis distance [σ] to the nearest mixture component: zero
            wherever humans work, a wall outside (beyond the paper; 0 turns it off).
        comfort_radius: where the wall starts [σ]: 1.8, inside the 2σ ellipse that
            counts as "where humans work", so that the answer stays inside it
            (at 2σ the wall already costs 400) even when other terms pull.
        tempo: α_tempo, on Σ_n Σ_j max(0, |q̇_nj|/q̇max_j − 1)², q̇ the IK answers'
            joint speeds at the demonstrated timing (central differences): a
            placement where the arm keeps the partner's tempo needs no slowing
            down (beyond the paper; BUILD_NOTES says what it buys).
        clearance: α_clear [1/m²], on Σ_n Σ_pairs max(0, margin − d)², d the
            clearance of the arm's links (capsules) from the cell and from the
            partner (see :class:`~drake_collab.drake.clearance.ClearanceConfig`): 1 mm
            inside the margin on one frame costs 1, as 1 mm of missed target does.
    """

    accuracy: float = 1.0e6
    orientation: float = 100.0
    human: float = 2.0
    joints: float = 0.05
    workspace: float = 0.5
    human_term: HumanTermKind = "log_density"
    comfort: float = 1.0e4
    comfort_radius: float = 1.8
    tempo: float = 0.0
    clearance: float = 1.0e5

    @classmethod
    def paper(cls) -> "CostWeights":
        """The paper's terms exactly: its density (not its log), no comfort wall."""
        return cls(human_term="density", comfort=0.0, tempo=0.0, clearance=0.0)

    def validate(self) -> "CostWeights":
        for f in fields(self):
            if f.name == "human_term":
                continue
            value = getattr(self, f.name)
            if not (isinstance(value, numbers.Real) and math.isfinite(value) and float(value) >= 0):
                raise ConfigError(
                    f"CostWeights.{f.name} must be a finite number >= 0, got {shown(value)}"
                )
        if self.comfort_radius <= 0:
            raise ConfigError(
                f"CostWeights.comfort_radius must be > 0 [σ], got {shown(self.comfort_radius)}"
            )
        if self.human_term not in HUMAN_TERMS:
            raise ConfigError(
                f"CostWeights.human_term must be one of {HUMAN_TERMS}, got {self.human_term!r}"
            )
        return self
