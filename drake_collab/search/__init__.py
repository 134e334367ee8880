"""The search over θ: descents (steepest, BFGS, L-BFGS-B), keyframes, restarts,
:func:`~drake_collab.search.optimizer.optimize_placement` and
:func:`~drake_collab.search.roles.optimize_roles`.
"""
