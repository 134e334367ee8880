"""The Dask side of a sweep, on the client: which scheduler, connecting, submitting, collecting.

Dask is imported only here and only when a sweep has something to run
(``pip install drake-collab[scale]``). Checking a scheduler's address
(:func:`check_client`) needs no Dask.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import threading
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

from drake_collab.exceptions import ConfigError, DrakeCollabError, InvalidInputError
from drake_collab.sweep.rows import RobustRow, SummaryRow
from drake_collab.sweep.specs import JobTask, RobustTask
from drake_collab.sweep.tasks import run_job_task, run_robust_task

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "Scheduler",
    "check_client",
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
# How long to wait for a scheduler to answer [s]: one that is up answers in milliseconds.
_CONNECT_TIMEOUT = 10.0
# Dask's protocols; the others locate the scheduler as host:port.
_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
_HOST_PORT = re.compile(r"(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]@]+):(?P<port>[0-9]{1,5})")
_FORMS = (
    "expected tcp://HOST:PORT, HOST:PORT, another Dask protocol (tls://, ws://, wss://, ucx://, "
    "inproc://) or a scheduler file (the JSON `dask scheduler --scheduler-file` writes)"
)


@dataclass(frozen=True)
class Scheduler:
    """A Dask scheduler the user named: its address or the scheduler file that holds it."""

    address: str | None = None
    scheduler_file: str | None = None

    def __str__(self) -> str:
        return self.address or f"the scheduler file {self.scheduler_file}"


def _check_address(text: str) -> Scheduler:
    if not text.strip():
        raise ConfigError(f"scheduler address {text!r} is empty: {_FORMS}")
    if "://" in text:
        scheme, _, location = text.partition("://")
        if scheme not in _SCHEMES:
            raise ConfigError(
                f"scheduler address {text!r}: unknown protocol {scheme!r} (Dask's are "
                f"{', '.join(_SCHEMES)}); {_FORMS}"
            )
        if scheme == "inproc":
            if not location or any(c.isspace() for c in location):
                raise ConfigError(f"scheduler address {text!r}: no inproc location; {_FORMS}")
            return Scheduler(address=text)
    else:
        location = text
    match = _HOST_PORT.fullmatch(location)
    if match is not None and 1 <= int(match["port"]) <= 65535:
        return Scheduler(address=text)
    if "://" not in text and Path(text).is_file():
        return Scheduler(scheduler_file=os.fspath(Path(text).resolve()))
    if "://" not in text and text.lower().endswith(".json"):
        raise ConfigError(f"scheduler file {text} does not exist")
    raise ConfigError(f"{text!r} is not a Dask scheduler address: {_FORMS}")


def check_client(client: object) -> Client | Scheduler | None:
    """What ``run_sweep(client=...)`` names, checked before anything runs.

    A ``distributed.Client`` and None as they are; a string is a scheduler's
    address (``tcp://host:8786``, ``host:8786``, ``inproc://...``, …) or the
    path of a scheduler file, else :class:`ConfigError` at once.
    """
    if client is None or isinstance(client, Scheduler):
        return client
    if isinstance(client, str):
        return _check_address(client)
    distributed = _distributed_or_none()
    if distributed is not None and isinstance(client, distributed.Client):
        return cast("Client", client)
    raise InvalidInputError(
        f"client must be a distributed.Client, a scheduler address or None, got "
        f"{type(client).__name__}"
    )


def _distributed_or_none() -> Any:
    try:
        import distributed
    except ImportError:
        return None
    return distributed


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as err:
        raise DrakeCollabError(
            "run_sweep needs Dask distributed: pip install 'drake-collab[scale]' "
            "(or 'dask[distributed]')"
        ) from err
    return distributed


def _client_of(scheduler: Scheduler) -> Any:
    """A client of the user's scheduler, or an error naming it within ``_CONNECT_TIMEOUT``."""
    client_class: Any = _distributed().Client
    # Made in two steps, so that a client whose connection failed can still be
    # closed here: else its __del__ closes it at interpreter exit, after a 60 s
    # wait, with a traceback.
    client = client_class.__new__(client_class)
    try:
        if scheduler.scheduler_file is not None:
            client.__init__(
                scheduler_file=scheduler.scheduler_file,
                set_as_default=False,
                timeout=_CONNECT_TIMEOUT,
            )
        else:
            client.__init__(scheduler.address, set_as_default=False, timeout=_CONNECT_TIMEOUT)
    except BaseException as err:
        with contextlib.suppress(Exception):
            client.close()
        if isinstance(err, OSError | ValueError):
            raise InvalidInputError(
                f"cannot reach the Dask scheduler at {scheduler}: {err}"
            ) from err
        raise
    return client


@contextlib.contextmanager
def connect(client: Client | Scheduler | None, n_workers: int) -> Iterator[Client]:
    """The user's client, a client of the user's scheduler, or a new LocalCluster's."""
    distributed = _distributed()
    if client is not None and not isinstance(client, Scheduler):
        yield client
        return
    if isinstance(client, Scheduler):
        own = _client_of(client)
        try:
            yield own
        finally:
            own.close()
        return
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
