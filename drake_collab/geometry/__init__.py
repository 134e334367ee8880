"""Geometry in numpy: rotations, planar placements θ = (x, y, yaw), capsules.

The lowest layer above ``exceptions``: no Drake diagram, no demonstration.
"""

from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.geometry.rotations import quaternion_angle, rotation_angle, wrap_angle

__all__ = ["Placement", "PlacementBounds", "quaternion_angle", "rotation_angle", "wrap_angle"]
