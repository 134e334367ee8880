"""Many placements at once: demonstrations × cells × robots × roles, on Dask distributed.

A cell designer decides a layout from many takes: 100 takes, 10 candidate
layouts, 2 arms and both role assignments are 4,000 placements. Each one is a
:class:`~drake_collab.sweep.jobs.Job` (file paths and a few settings);
:func:`run_sweep` runs them on a Dask cluster — by default a ``LocalCluster``
on this machine (one process per core, one thread each, BLAS limited to one
thread, the restarts inside a job serial), or a user's ``Client`` /
scheduler address::

    from drake_collab.sweep import Job, run_sweep

    jobs = [
        Job(f"take{k:02d}-{cell}", demo=f"takes/take{k:02d}.npz",
            workspace=f"cells/{cell}_points.csv", cell=cell, scenario="scenario.yaml")
        for k in range(100) for cell in ("table_left", "table_right")
    ]
    summary = run_sweep(jobs, "sweep_out/")            # or client="tcp://scheduler:8786"
    print(summary)                                     # computed / skipped / failed

What travels to a worker is a task (:mod:`drake_collab.sweep.specs`): the
job's paths, the scenario as YAML text and a hash (≈ 2 kB pickled); never a
plant or a demonstration. The paths must be readable from every worker (on a
real cluster: a shared file system), and so must ``out_dir``, where the
workers write the results. Each worker process builds a robot once (a
per-process cache keyed by the robot's source and its cell) and reuses it for
every job that names it (:mod:`drake_collab.sweep.tasks`).

Resumable and safe:

- each job writes ``out_dir/<name>.npz`` through :meth:`PlacementResult.save`
  (atomic: a job killed half-way leaves no result and no temporary file once
  the sweep ends), with its scenario inside;
- the result's ``metadata.sweep`` holds the inputs' hash (see
  :mod:`drake_collab.sweep.prepare`) and the job's summary row
  (:mod:`drake_collab.sweep.records`); a job whose result holds the same hash
  is skipped without starting a worker; a result with another hash is
  recomputed and replaced;
- a job that raises is recorded (``SweepSummary.failed``, ``.errors``) and the
  others go on; a worker that dies mid-job (killed, out of memory, a crash in
  native code) has its job rescheduled by Dask on another worker (up to
  ``distributed.scheduler.allowed-failures`` deaths, then it is reported as
  failed), and jobs cancelled by a scheduler restart are resubmitted;
- Ctrl-C cancels what is running and raises :class:`SweepInterrupted` after
  writing the summary of what finished; rerunning the same sweep picks up the
  rest.

What the user reads: ``out_dir/summary.csv`` (one row per job, see
:class:`~drake_collab.sweep.rows.SummaryRow`) and ``out_dir/index.html`` (best
cell per demonstration, best robot per cell, spread of θ across takes, with
PNG plots beside it); see :mod:`drake_collab.sweep.report`.

Robust placement across takes (``run_sweep(..., robust=True)``, ``robust: true``
in the sweep file, ``--robust``): the jobs that share cell, robot, role,
workspace file (its bytes) and scenario are the takes of one group; each group
of two or more takes is one more task, one θ for all of them with the cost
summed over the takes (:mod:`drake_collab.sweep.robust`). Each take is read
as its job reads it (its role applied); the group's result is the folder
``out_dir/robust/<cell>__<robot>__<role>/`` (:class:`~drake_collab.MultiTakeResult`,
written whole or not at all), resumable like a job (its hash: the takes'
input hashes and the group's labels). ``out_dir/robust.csv`` (see
:class:`~drake_collab.sweep.rows.RobustRow`) sets each group against the sum
of its takes' own optima, and ``index.html`` shows both per take.

The command line, ``drake-collab sweep SWEEP.yaml --out DIR [--scheduler ADDRESS]
[--workers N]``, is :mod:`drake_collab.sweep.command`.

Needs ``dask[distributed]`` (``pip install drake-collab[scale]``).
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from drake_collab.exceptions import DrakeCollabError, InvalidInputError, shown
from drake_collab.sweep.analysis import RobustGroup, compare_with_takes
from drake_collab.sweep.cluster import check_client, connect, cores, run_tasks, workers_of
from drake_collab.sweep.folder import claim, remove_temporaries
from drake_collab.sweep.jobs import Job, check_jobs, labels_of
from drake_collab.sweep.prepare import Preparer
from drake_collab.sweep.records import finished_robust_row, finished_row
from drake_collab.sweep.robust import left_out, robust_groups, seeded
from drake_collab.sweep.rows import (
    DONE,
    RobustRow,
    SummaryRow,
    one_line,
    write_robust_csv,
    write_summary_csv,
)
from drake_collab.sweep.specs import ROBUST_DIR, JobTask, RobustTask

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["SweepInterrupted", "SweepSummary", "run_sweep"]

# summary.csv is rewritten while the sweep runs at most this often [s], so even a
# client killed with SIGKILL leaves an up-to-date table behind.
_CSV_PERIOD = 10.0


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_sweep`; ``summary`` says what finished (results are kept)."""

    def __init__(self, summary: SweepSummary) -> None:
        super().__init__(
            f"sweep interrupted: {len(summary.computed)} computed, {len(summary.skipped)} "
            f"skipped, {len(summary.failed)} failed, {len(summary.not_run)} not run; "
            "run the same sweep again to continue"
        )
        self.summary = summary


@dataclass
class SweepSummary:
    """What :func:`run_sweep` did.

    Attributes:
        out_dir: the sweep's folder.
        computed, skipped, failed, not_run: job names (in job order); ``skipped``
            jobs had a result with the same inputs; ``not_run`` is non-empty only
            after an interruption.
        errors: job name → the error that failed it.
        rows: one :class:`~drake_collab.sweep.rows.SummaryRow` per job (the
            columns of ``summary.csv``; also readable as a mapping by column).
        wall_time: seconds the sweep took.
        workers: worker threads of the cluster that ran it (0: nothing ran).
        summary_csv, index_html: the files written.
        robust: whether one placement per group of takes was asked for
            (``run_sweep(robust=True)``).
        robust_computed, robust_skipped, robust_failed, robust_not_run: robust
            group names (``out_dir/robust/<group>/``), as for jobs.
        robust_errors: group name → the error that failed it.
        robust_rows: one :class:`~drake_collab.sweep.rows.RobustRow` per group
            (the columns of ``robust.csv``).
        robust_csv: ``out_dir/robust.csv`` (None without ``robust``).
    """

    out_dir: Path
    computed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)
    not_run: list[str] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)
    rows: list[SummaryRow] = field(default_factory=list)
    wall_time: float = 0.0
    workers: int = 0
    summary_csv: Path | None = None
    index_html: Path | None = None
    robust: bool = False
    robust_computed: list[str] = field(default_factory=list)
    robust_skipped: list[str] = field(default_factory=list)
    robust_failed: list[str] = field(default_factory=list)
    robust_not_run: list[str] = field(default_factory=list)
    robust_errors: dict[str, str] = field(default_factory=dict)
    robust_rows: list[RobustRow] = field(default_factory=list)
    robust_csv: Path | None = None

    @property
    def ok(self) -> bool:
        """Every job and every robust group has a result (computed now or before)."""
        return not (self.failed or self.not_run or self.robust_failed or self.robust_not_run)

    def __str__(self) -> str:
        lines = [
            f"sweep {self.out_dir}: {len(self.computed)} computed, {len(self.skipped)} skipped, "
            f"{len(self.failed)} failed"
            + (f", {len(self.not_run)} not run" if self.not_run else "")
            + f" in {self.wall_time:.1f} s"
            + (f" on {self.workers} workers" if self.workers else "")
        ]
        for name in self.failed:
            lines.append(f"  failed {name}: {self.errors.get(name, '')}")
        if self.robust:
            groups = len(self.robust_rows)
            lines.append(
                f"  robust placement: {groups} group{'s' if groups != 1 else ''} of >= 2 takes: "
                f"{len(self.robust_computed)} computed, {len(self.robust_skipped)} skipped, "
                f"{len(self.robust_failed)} failed"
                + (f", {len(self.robust_not_run)} not run" if self.robust_not_run else "")
            )
            for name in self.robust_failed:
                lines.append(f"  failed robust {name}: {self.robust_errors.get(name, '')}")
        if self.index_html is not None:
            lines.append(f"  -> {self.index_html}")
        return "\n".join(lines)


def _joined_notes(*notes: str | None) -> str | None:
    return "; ".join(n for n in notes if n) or None


def run_sweep(  # noqa: C901 (its phases share state through closures)
    jobs: Iterable[Job],
    out_dir: str | os.PathLike[str],
    *,
    client: Client | str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    retries: int = 2,
    report: bool = True,
    robust: bool = False,
) -> SweepSummary:
    """Run every job not already done on a Dask cluster; write ``summary.csv`` and ``index.html``.

    Args:
        jobs: the placements (:class:`Job`), names unique.
        out_dir: the sweep's folder (new, empty, or a previous run's: finished
            jobs with the same inputs are skipped); results are
            ``out_dir/<name>.npz``. Must be writable from every worker.
        client: None (a ``LocalCluster`` on this machine: processes, one thread
            each), a ``distributed.Client`` (left open), a scheduler address
            (``"tcp://host:8786"``, ``"host:8786"``, ``"inproc://..."``) or a
            scheduler file (the JSON ``dask scheduler --scheduler-file`` writes).
        n_workers: processes of the local cluster (default: the cores, at most
            the jobs to run); only with ``client=None``.
        progress: show a progress bar over jobs.
        retries: Dask's retries of a task whose call itself raised (a job's own
            errors are caught and reported, not retried; a worker's death is
            rescheduled by Dask independently of this).
        report: write ``index.html`` and its plots (``summary.csv`` is always written).
        robust: also find one placement for every group of >= 2 takes that share
            cell, robot, role, workspace file and scenario
            (``optimize_placement`` of the takes together, the cost summed over
            them): one more task per group, written atomically as
            ``out_dir/robust/<group>/`` (:class:`~drake_collab.MultiTakeResult`),
            skipped when there with the same inputs; ``out_dir/robust.csv``
            compares each with its takes' own optima.

    Raises:
        InvalidInputError: bad jobs (types, repeated names), an ``out_dir`` that
            holds files but is not a sweep's, n_workers with a client, a
            scheduler that does not answer (within 10 s).
        ConfigError: a scheduler address that is not one (at once).
        SweepInterrupted: on Ctrl-C, after the summary of what finished is written.
    """
    from tqdm import tqdm

    from drake_collab.sweep.report import write_report

    started = time.perf_counter()
    jobs = check_jobs(jobs)
    if n_workers is not None:
        if client is not None:
            raise InvalidInputError("n_workers sizes the local cluster: do not pass it with client")
        if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
            raise InvalidInputError(f"n_workers must be an integer >= 1, got {shown(n_workers)}")
    if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
        raise InvalidInputError(f"retries must be an integer >= 0, got {retries!r}")
    if not isinstance(robust, bool):
        raise InvalidInputError(f"robust must be True or False, got {robust!r}")
    target = check_client(client)
    out = Path(out_dir).resolve()
    claim(out)
    summary = SweepSummary(out_dir=out, robust=robust)
    rows: dict[str, SummaryRow] = {}
    preparer = Preparer(out)
    prepared: list[JobTask] = []
    pending: list[JobTask | RobustTask] = []
    for job in jobs:
        try:
            task = preparer.task(job)
        except DrakeCollabError as err:
            rows[job.name] = SummaryRow.of(job.name, labels_of(job), "failed", one_line(err))
            continue
        prepared.append(task)
        stored = finished_row(task)
        if stored is not None:
            rows[job.name] = replace(stored, status="skipped")
        else:
            rows[job.name] = SummaryRow.of(job.name, task.labels)
            pending.append(task)

    groups = robust_groups(prepared, out) if robust else []
    robust_rows = {group.name: RobustRow.of(group.labels, group.members) for group in groups}
    unprepared = [job for job in jobs if rows[job.name].status == "failed"]
    group_names = [group.name for group in groups]
    remove_temporaries(out, [job.name for job in jobs], group_names)

    csv_path = out / "summary.csv"
    robust_csv_path = out / "robust.csv"

    def ordered_rows() -> list[SummaryRow]:
        return [rows[job.name] for job in jobs]

    def record(task: JobTask | RobustTask, row: SummaryRow | RobustRow) -> None:
        if isinstance(row, RobustRow):
            robust_rows[task.name] = row
        else:
            rows[task.name] = row

    def finish() -> SweepSummary:
        # Nothing of ours writes into out_dir any more: the last temporaries can go.
        remove_temporaries(out, [job.name for job in jobs], group_names)
        for task in pending:
            # Written by a worker whose answer never reached us (Ctrl-C, say).
            if isinstance(task, RobustTask):
                if robust_rows[task.name].status == "not run":
                    done_robust = finished_robust_row(task)
                    if done_robust is not None:
                        record(task, replace(done_robust, status="computed"))
            elif rows[task.name].status == "not run":
                done_job = finished_row(task)
                if done_job is not None:
                    record(task, replace(done_job, status="computed"))
        for job in jobs:
            row = rows[job.name]
            _tally(row.status, summary.computed, summary.skipped, summary.failed,
                   summary.not_run).append(job.name)  # fmt: skip
            if row.status == "failed":
                summary.errors[job.name] = row.error or ""
        summary.rows = ordered_rows()
        summary.summary_csv = write_summary_csv(summary.rows, csv_path)
        if robust:
            by_name = {row.name: row for row in summary.rows}
            summary.robust_rows = []
            for group in groups:
                group_row = robust_rows[group.name]
                counted = _tally(group_row.status, summary.robust_computed,
                                 summary.robust_skipped, summary.robust_failed,
                                 summary.robust_not_run)  # fmt: skip
                counted.append(group.name)
                if group_row.status == "failed":
                    summary.robust_errors[group.name] = group_row.error or ""
                missing = left_out(group, unprepared)
                if missing:
                    note = f"left out (failed before running): {', '.join(missing)}"
                    group_row = replace(group_row, notes=_joined_notes(group_row.notes, note))
                members = [by_name[t.name] for t in group.takes]
                summary.robust_rows.append(compare_with_takes(group_row, members))
            summary.robust_csv = write_robust_csv(summary.robust_rows, robust_csv_path)
        summary.wall_time = time.perf_counter() - started
        return summary

    last_write = [time.monotonic()]

    def write_now_and_then() -> None:
        if time.monotonic() - last_write[0] >= _CSV_PERIOD:
            last_write[0] = time.monotonic()
            write_summary_csv(ordered_rows(), csv_path)

    def plan_groups() -> list[RobustTask]:
        """After the takes: each group seeded with its takes' θ*; a stored one is skipped."""
        planned = []
        for i, group in enumerate(groups):
            groups[i] = group = seeded(group, rows)
            stored_group = finished_robust_row(group)
            if stored_group is not None:
                record(group, replace(stored_group, status="skipped"))
                bar.update(1)
            else:
                planned.append(group)
        return planned

    done_before = sum(1 for row in rows.values() if row.status in ("skipped", "failed"))
    bar: Any = tqdm(
        total=len(jobs) + len(groups),
        initial=done_before,
        disable=not progress,
        desc="sweep",
        unit="task",
        dynamic_ncols=True,
    )
    try:
        with contextlib.ExitStack() as stack:
            connected: list[Client] = []

            def dask_client() -> Client:
                if not connected:
                    n_local = min(n_workers or cores(), len(pending) + len(groups))
                    connected.append(stack.enter_context(connect(target, n_local)))
                    summary.workers = workers_of(connected[0])
                return connected[0]

            if pending:
                run_tasks(
                    dask_client(), pending, record, bar, retries, on_progress=write_now_and_then
                )
            # The groups start from their takes' own θ*: they run once the takes are done.
            planned = plan_groups()
            if planned:
                pending.extend(planned)
                run_tasks(
                    dask_client(), planned, record, bar, retries, on_progress=write_now_and_then
                )
    except KeyboardInterrupt:
        bar.close()
        finish()
        raise SweepInterrupted(summary) from None
    finally:
        bar.close()
    finish()
    if report:
        loaded = None
        if robust:
            summary.robust_rows, loaded = _load_robust(out, summary.robust_rows)
        summary.index_html = write_report(summary.rows, out, robust=loaded)
    return summary


def _tally(
    status: str,
    computed: list[str],
    skipped: list[str],
    failed: list[str],
    not_run: list[str],
) -> list[str]:
    """The summary's list a task of ``status`` is counted in (any other status: not run)."""
    return {"computed": computed, "skipped": skipped, "failed": failed}.get(status, not_run)


def _load_robust(
    out_dir: Path, robust_rows: Sequence[RobustRow]
) -> tuple[list[RobustRow], list[RobustGroup]]:
    """Each group's result read back (None where it has none or it is damaged), and its row.

    A group whose folder cannot be read has a note saying so in its row.
    """
    from drake_collab.results.multi_take import MultiTakeResult

    rows = []
    groups = []
    for row in robust_rows:
        result = None
        if row.status in DONE:
            try:
                result = MultiTakeResult.load(out_dir / ROBUST_DIR / row.group)
            except DrakeCollabError as err:
                note = f"result unreadable: {one_line(err)}"
                row = replace(row, notes=_joined_notes(row.notes, note))
        rows.append(row)
        groups.append(RobustGroup(row=row, result=result))
    return rows, groups
