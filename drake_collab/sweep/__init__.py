"""Many placements at once on Dask distributed (``drake-collab sweep``), and their report.

``from drake_collab import sweep`` gives :func:`run_sweep`, :func:`load_sweep`, :class:`Job` and
the rest of the sweep's public names. The modules, lowest first (each imports only those
before it):

- :mod:`~drake_collab.sweep.jobs`: :class:`Job`, roles, cell layouts, job names, labels;
- :mod:`~drake_collab.sweep.rows`: the rows of ``summary.csv`` and ``robust.csv``
  (:class:`~drake_collab.sweep.rows.SummaryRow`, :class:`~drake_collab.sweep.rows.RobustRow`);
- :mod:`~drake_collab.sweep.config`: the sweep file (:class:`SweepConfig`);
- :mod:`~drake_collab.sweep.specs`: what travels to a worker;
- :mod:`~drake_collab.sweep.records`: what a result stores for a rerun;
- :mod:`~drake_collab.sweep.prepare`: jobs into tasks, the inputs' hashes;
- :mod:`~drake_collab.sweep.robust`: the groups of takes;
- :mod:`~drake_collab.sweep.tasks`: what runs on a worker;
- :mod:`~drake_collab.sweep.folder`: the sweep's folder;
- :mod:`~drake_collab.sweep.cluster`: Dask: the scheduler, submitting, collecting;
- :mod:`~drake_collab.sweep.analysis`, :mod:`~drake_collab.sweep.figures`,
  :mod:`~drake_collab.sweep.report`: the report's numbers, plots and page;
- :mod:`~drake_collab.sweep.runner`: :func:`run_sweep`;
- :mod:`~drake_collab.sweep.command`: the command line.
"""

from drake_collab.sweep.command import add_sweep_arguments, run_sweep_command
from drake_collab.sweep.config import SweepCell, SweepConfig, SweepJob, load_sweep
from drake_collab.sweep.jobs import CELL_LAYOUTS, ROLES, Job
from drake_collab.sweep.runner import SweepInterrupted, SweepSummary, run_sweep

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
