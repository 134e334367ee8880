"""Batched soft inverse kinematics: many frames at once (numpy, and a compiled loop).

The placement cost solves soft IK of the arm over hundreds of frames for many
candidate placements; one Drake ``InverseKinematics`` program per frame costs
milliseconds. This package solves a whole batch of frames together: every step
of its solver is a fixed number of numpy operations on arrays over the frames.

It minimises *exactly* the objective of :func:`drake_collab.solve_ik` in soft
mode (the same weights, read from an :class:`~drake_collab.IkConfig`)::

    f(q) = w_p ‖p_WE(q) − p*‖² + 2 w_o (1 − cos θ(q)) + w_r ‖q − q_rest‖²,
    lower_limits ≤ q ≤ upper_limits,

θ the angle between R_WE(q) and R* — Drake's ``AddPositionCost`` (C = w_p I),
``AddOrientationCost`` (c = 2 w_o) and ``AddQuadraticErrorCost`` (Q = w_r I).
Its answers can therefore be polished or checked by Drake, and on reachable
targets both land on the same local optimum from the same seed.

The solver is a projected Levenberg–Marquardt method per frame (own damping,
own stopping test, frames converge independently): Gauss–Newton steps on the
residual whose squared norm is f while they make fast progress, exact Newton
steps (analytic second derivatives of the kinematics) once they do not —
which is what makes unreachable targets (large residuals, stretched arm)
converge in tens of iterations instead of crawling. Joint limits: bound
joints whose gradient points outwards are frozen, steps are clipped into the
box, so answers always lie inside the limits.

Modules, one concept each:

* ``chain``: :class:`KinematicChain` reads the serial chain (revolute and
  prismatic joints, any axes, any fixed offsets) from the robot's
  ``MultibodyPlant``; batched forward kinematics and Jacobians.
* ``objective``: f, its gradient and its (Gauss–Newton and exact) Hessian.
* ``levenberg_marquardt``: the projected LM loop, damping, the linear solves, in
  numpy over the frames (the reference).
* ``compiled``: the same loop compiled with numba, one frame after another (the
  one the solvers use: numpy's per-call overhead was its cost at tens of frames).
* ``solve``: :func:`solve_batch` (B independent frames, random restarts) and
  :func:`solve_trajectory_batch` (a path as positions + (w, x, y, z)
  quaternions, like :func:`drake_collab.solve_trajectory_ik`); :class:`BatchIkResult`.
* ``path``: :func:`solve_path_batch`, a path kept on one IK branch (branch repair).
* ``smooth``: :func:`solve_smooth_path`, a path's frames solved together with a
  smoothness term (and optionally a hinge on each joint's step), banded Newton
  steps; :class:`PathCoupling` couples the per-frame sensitivities.
* ``sensitivities``: :func:`ik_sensitivities` differentiates the soft-IK
  optimum q*(p*, R*) with respect to the target (implicit differentiation of
  ∇f = 0 with the exact Hessian), for analytic gradients of costs built on IK
  answers; the solvers return it with ``sensitivities=True``.
* ``config``: :class:`BatchIkConfig`, the solver's settings as the placement
  cost and scenario files give them.

Units: metres, radians; rotation matrices R_WE map E coordinates to world.
Internally arrays are batch-last ((3, B), (3, 3, B), ...), so every numpy
operation is a long contiguous loop over the frames; the public API is
batch-first.
"""

from drake_collab.batch.chain import KinematicChain
from drake_collab.batch.path import solve_path_batch
from drake_collab.batch.sensitivities import IkSensitivities, ik_sensitivities
from drake_collab.batch.smooth import PathCoupling, solve_smooth_path
from drake_collab.batch.solve import BatchIkResult, solve_batch, solve_trajectory_batch
from drake_collab.schema.batch_ik import BatchIkConfig

__all__ = [
    "BatchIkConfig",
    "BatchIkResult",
    "IkSensitivities",
    "KinematicChain",
    "PathCoupling",
    "ik_sensitivities",
    "solve_batch",
    "solve_path_batch",
    "solve_smooth_path",
    "solve_trajectory_batch",
]
