"""Many placements at once on Dask distributed (``drake-collab sweep``), and their report.

``from drake_collab import sweep`` gives :func:`run_sweep`, :func:`load_sweep`, :class:`Job` and
the rest of :mod:`drake_collab.sweep.runner`'s public names.
"""

from drake_collab.sweep.runner import (
    CELL_LAYOUTS,
    ROLES,
    Job,
    SweepCell,
    SweepConfig,
    SweepInterrupted,
    SweepJob,
    SweepSummary,
    add_sweep_arguments,
    load_sweep,
    run_sweep,
    run_sweep_command,
)

__all__ = [
    "CELL_LAYOUTS",
    "ROLES",
    "Job",
    "SweepCell",
    "SweepConfig",
    "SweepInterrupted",
    "SweepJob",
    "SweepSummary",
    "add_sweep_arguments",
    "load_sweep",
    "run_sweep",
    "run_sweep_command",
]
