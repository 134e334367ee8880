"""Signed distances by Drake's SceneGraph, with their gradients in the robot's joints.

:mod:`drake_collab.drake.clearance` reports the exact clearances; the batched
capsules (:mod:`drake_collab.batch.clearance`) give the search fast ones that cover
the links, so they are up to a few centimetres short (the UR10e's links: 1–4 cm
under a 5 cm margin on paths Drake finds 5–10 cm clear). A program that holds a
margin as a constraint needs the exact value and its gradient: for a pair whose
witness points are C_a on A and C_b on B with unit normal n̂ from B to A,
∂d/∂q = n̂ᵀ (J_Ca − J_Cb), the witness points' translational Jacobians (envelope
theorem: only their motion counts). Meshes are their convex hulls, as Drake's
proximity engine takes them. Units: m, rad.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.geometry import GeometryId
from pydrake.multibody.tree import JacobianWrtVariable

from drake_collab.drake.clearance import cell_geometries, check_postures, robot_geometries
from drake_collab.drake.robot import Robot

__all__ = ["ExactClearances"]


class ExactClearances:
    """Per frame, the soft minimum of the robot's signed distances to the cell and
    between the given pairs of its own links, with d/dq.

    Args:
        robot: the robot, in a diagram holding the cell if ``cell`` is True.
        cell: measure the robot–cell pairs (every geometry not the robot's).
        self_pairs: pairs of link (body) names whose distance counts; empty: none.
        max_distance: pairs farther apart are not measured [m]; a frame with none
            gets ``max_distance`` and a zero gradient.
    """

    def __init__(
        self,
        robot: Robot,
        *,
        cell: bool,
        self_pairs: Collection[tuple[str, str]],
        max_distance: float,
    ) -> None:
        self.robot = robot
        plant = robot.plant
        assert robot.scene_graph is not None
        inspector = robot.scene_graph.model_inspector()
        ours = set(robot_geometries(robot))
        self._cell: set[GeometryId] = set(cell_geometries(robot)) if cell else set()
        self._body: dict[GeometryId, object] = {
            g: plant.GetBodyFromFrameId(inspector.GetFrameId(g)) for g in ours
        }
        self._X_BG = {g: inspector.GetPoseInFrame(g) for g in ours}
        self._pairs = {frozenset(pair) for pair in self_pairs}
        self.max_distance = float(max_distance)
        self.measures_cell = bool(cell)
        self.measures_self = bool(self._pairs)

    def _jacobian(self, geometry: GeometryId, p_GC: np.ndarray) -> np.ndarray:
        """The translational Jacobian (3, n) of the point C fixed on geometry's body."""
        body = self._body[geometry]
        p_BC = self._X_BG[geometry].multiply(p_GC)
        plant = self.robot.plant
        J = plant.CalcJacobianTranslationalVelocity(
            self.robot.context, JacobianWrtVariable.kQDot, body.body_frame(),  # type: ignore[attr-defined]
            p_BC, plant.world_frame(), plant.world_frame(),
        )  # fmt: skip
        return np.asarray(J)[:, self.robot.position_indices]

    def evaluate(
        self, q: npt.ArrayLike, *, smoothing: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """At q (N, n) [rad]: cell (N,) [m], d cell/dq (N, n), self (N,), d self/dq (N, n),
        each the soft minimum −τ log Σ exp(−d/τ) over its pairs (τ = ``smoothing`` [m]:
        at most the minimum, within τ log P of it)."""
        q = check_postures(self.robot, q)
        N, n = q.shape
        tau = float(smoothing)
        out = [np.full(N, self.max_distance), np.zeros((N, n))]
        out += [np.full(N, self.max_distance), np.zeros((N, n))]
        ours = self._body
        for k in range(N):
            query = self.robot.query_object(q[k])
            groups: tuple[list[Any], list[Any]] = ([], [])
            for pair in query.ComputeSignedDistancePairwiseClosestPoints(self.max_distance):
                a, b = pair.id_A in ours, pair.id_B in ours
                if a and b:
                    names = frozenset((ours[pair.id_A].name(), ours[pair.id_B].name()))  # type: ignore[attr-defined]
                    if names in self._pairs:
                        groups[1].append(pair)
                elif (a and pair.id_B in self._cell) or (b and pair.id_A in self._cell):
                    groups[0].append(pair)
            for g, pairs in enumerate(groups):
                if not pairs:
                    continue
                d = np.array([p.distance for p in pairs])
                low = d.min()
                weights = np.exp(-(d - low) / tau)
                total = weights.sum()
                out[2 * g][k] = low - tau * math.log(total)
                weights /= total
                grad = np.zeros(n)
                for w, pair in zip(weights, pairs, strict=True):
                    if w < 1e-12:
                        continue
                    nhat = np.asarray(pair.nhat_BA_W)
                    if pair.id_A in ours:
                        grad += w * (nhat @ self._jacobian(pair.id_A, pair.p_ACa))
                    if pair.id_B in ours:
                        grad -= w * (nhat @ self._jacobian(pair.id_B, pair.p_BCb))
                out[2 * g + 1][k] = grad
        return out[0], out[1], out[2], out[3]
