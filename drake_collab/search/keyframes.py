"""The cheaper problems the search solves first: keyframes, and the plain joint limits."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from drake_collab.cost.placement_cost import PlacementCost
from drake_collab.search.evaluator import AnyCost, for_each_take


def keyframe_cost(cost: AnyCost, keyframes: int | None) -> AnyCost | None:
    """φ on ``keyframes`` evenly spread frames, its frame sums scaled to all N frames.

    With N ≤ keyframes every frame is kept (the search stage then differs from
    the refinement only by its warm starts, where ``Scenario.stage_starts`` asks for them).
    The human term depends only on the first frame, which is always kept.
    A summed cost: each take on its own keyframes.
    """
    if keyframes is None:
        return None
    count = int(keyframes)
    return for_each_take(cost, lambda take: _keyframes_of(take, count))


def _keyframes_of(cost: PlacementCost, keyframes: int) -> PlacementCost:
    demo = cost.demo
    if demo.num_frames <= keyframes:
        return cost
    index = np.unique(np.round(np.linspace(0, demo.num_frames - 1, keyframes)).astype(int))
    scale = demo.num_frames / len(index)
    w = cost.weights
    weights = replace(
        w,
        accuracy=w.accuracy * scale,
        orientation=w.orientation * scale,
        joints=w.joints * scale,
        workspace=w.workspace * scale,
        tempo=w.tempo * scale,
        clearance=w.clearance * scale,
    )
    return cost.variant(demo=demo.resample_at(demo.times[index]), weights=weights)


def relaxed_cost(cost: PlacementCost) -> PlacementCost:
    """The same φ with the IK answers inside the plain joint limits (no margin)."""
    return cost.variant(ik_config=replace(cost.ik_config, joint_margin=0.0))
