"""The Dask side of a sweep, on the client: which scheduler, connecting, submitting, collecting.

Dask is imported only here and only when a sweep has something to run
(``pip install drake-collab[scale]``).
"""

from __future__ import annotations

import contextlib
import logging
import os
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any

from drake_collab.exceptions import DrakeCollabError, InvalidInputError
from drake_collab.sweep.rows import RobustRow, SummaryRow
from drake_collab.sweep.specs import JobTask, RobustTask
from drake_collab.sweep.tasks import run_job_task, run_robust_task

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "connect",
    "cores",
    "failure",
    "run_tasks",
    "workers_of",
]

_ONE_THREAD = {
    name: "1"
    for name in (
        "OMP_NUM_THREADS",
        "OPENBLAS_NUM_THREADS",
        "MKL_NUM_THREADS",
        "BLIS_NUM_THREADS",
        "VECLIB_MAXIMUM_THREADS",
        "NUMEXPR_NUM_THREADS",
    )
}
# A scheduler restart cancels every task; a job is resubmitted this many times at most.
_MAX_RESUBMISSIONS = 3


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise DrakeCollabError(
            "run_sweep needs Dask distributed: pip install 'drake-collab[scale]' "
            "(or 'dask[distributed]')"
        ) from err
    return distributed


@contextlib.contextmanager
def connect(client: Client | str | None, n_workers: int) -> Iterator[Client]:
    """The user's client, a client of the scheduler at an address, or a new LocalCluster's."""
    distributed = _distributed()
    if isinstance(client, distributed.Client):
        yield client
        return
    if isinstance(client, str):
        try:
            own = distributed.Client(client, set_as_default=False, timeout=30)
        except OSError as err:
            raise InvalidInputError(f"cannot reach the Dask scheduler at {client}: {err}") from err
        try:
            yield own
        finally:
            own.close()
        return
    if client is not None:
        raise InvalidInputError(
            f"client must be a distributed.Client, a scheduler address or None, got "
            f"{type(client).__name__}"
        )
    # BLAS threads are set before the workers start (threadpoolctl inside the task
    # covers users' clusters); no dashboard: a fixed port would clash between sweeps.
    cluster = distributed.LocalCluster(
        n_workers=n_workers,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        env=dict(_ONE_THREAD),
        silence_logs=logging.ERROR,
    )
    try:
        local = distributed.Client(cluster, set_as_default=False)
        try:
            # Ctrl-C in a terminal reaches every process of the group: the client
            # alone handles it (and closes the cluster), the workers stay quiet.
            local.register_plugin(_ignore_interrupts(), name="drake_collab-sweep-ignore-sigint")
            yield local
        finally:
            local.close()
    finally:
        cluster.close()


def _ignore_interrupts() -> Any:
    """A Dask worker plugin: the worker process ignores SIGINT (the sweep's client handles it)."""
    from distributed import WorkerPlugin

    class IgnoreInterrupts(WorkerPlugin):
        def setup(self, worker: object) -> None:
            import signal

            if threading.current_thread() is threading.main_thread():
                signal.signal(signal.SIGINT, signal.SIG_IGN)

    return IgnoreInterrupts()


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def failure(task: JobTask | RobustTask, message: str) -> SummaryRow | RobustRow:
    """The row of a task that Dask could not run to its end."""
    if isinstance(task, RobustTask):
        return RobustRow.of(task.labels, task.members, "failed", error=message)
    return SummaryRow.of(task.name, task.labels, "failed", error=message)


def run_tasks(
    client: Client,
    tasks: Sequence[JobTask | RobustTask],
    record: Callable[[JobTask | RobustTask, SummaryRow | RobustRow], None],
    bar: Any,
    retries: int,
    *,
    on_progress: Callable[[], None],
) -> None:
    """Submit ``tasks`` and ``record(task, row)`` each outcome as it arrives."""
    distributed = _distributed()
    from distributed.scheduler import KilledWorker

    dask: Any = client
    token = uuid.uuid4().hex[:8]
    by_key: dict[str, tuple[JobTask | RobustTask, int]] = {}
    failed = 0

    def submit(task: JobTask | RobustTask, attempt: int) -> Any:
        if isinstance(task, RobustTask):
            # A group solves every take at each step: it goes first, so it does not
            # start last and finish long after the single takes.
            key = f"drake_collab-sweep-robust-{task.name}-{token}-{attempt}"
            future = dask.submit(
                run_robust_task, task, key=key, pure=False, retries=retries, priority=1
            )
        else:
            key = f"drake_collab-sweep-{task.name}-{token}-{attempt}"
            future = dask.submit(run_job_task, task, key=key, pure=False, retries=retries)
        by_key[key] = (task, attempt)
        return future

    futures = [submit(task, 0) for task in tasks]
    queue = distributed.as_completed(futures, loop=dask.loop, with_results=False)
    try:
        for future in queue:
            task, attempt = by_key.pop(future.key)
            outcome: SummaryRow | RobustRow
            if future.status == "cancelled":
                if attempt < _MAX_RESUBMISSIONS:
                    # A scheduler restart (client.restart) cancels every task: run it again.
                    queue.add(submit(task, attempt + 1))
                    continue
                outcome = failure(task, f"cancelled {attempt + 1} times by the scheduler")
            elif future.status == "error":
                err = future.exception()
                if isinstance(err, KilledWorker):
                    outcome = failure(
                        task,
                        "the workers running this job died repeatedly (killed by the OS, out "
                        f"of memory, a crash in native code?): {err}",
                    )
                else:
                    outcome = failure(task, f"{type(err).__name__}: {err}")
            else:
                outcome = future.result()
            future.release()
            record(task, outcome)
            bar.update(1)
            if outcome.status == "failed":
                failed += 1
                bar.set_postfix(failed=failed)
            on_progress()
    except BaseException:
        dask.cancel([f for f in futures if not f.done()] + list(queue.futures))
        raise


def workers_of(client: Client) -> int:
    """The worker threads of a cluster."""
    dask: Any = client
    return sum(dask.nthreads().values())
