"""Worker processes that die with their parent, and a SIGTERM that stops them.

The restarts run in forked worker processes (``ProcessPoolExecutor``). A
parent killed by SIGKILL (a batch scheduler's time-out, the OOM killer) runs
no Python at all, so the workers would live on, burning CPU and holding the
pool's pipes. :func:`dying_with_parent` wraps a pool's initializer so that
each worker asks Linux to SIGKILL it when its parent dies
(``prctl(PR_SET_PDEATHSIG, SIGKILL)``), then checks that the parent is still
the process that started it (it may have died before the request was made).
Elsewhere than Linux only the check is made.

:func:`stop_on_sigterm` makes SIGTERM (what ``kill`` and schedulers send
first) unwind the parent like Ctrl-C, after killing the pool's workers so that
the pool's shutdown does not wait for their restarts to finish: temporary
files are removed on the way out (:class:`Terminated`).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from types import FrameType
from typing import Any

__all__ = ["Terminated", "die_with_parent", "dying_with_parent", "kill_workers", "stop_on_sigterm"]

_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


class Terminated(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error
    """SIGTERM arrived: the run unwinds (``finally`` blocks run) and exits 128 + 15."""

    exit_status = 128 + signal.SIGTERM


def die_with_parent(parent_pid: int) -> None:
    """In a child process: be SIGKILLed when the parent dies; exit now if it already has."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    # The parent may have died between the fork and the request above: the child
    # then belongs to another process (init, a subreaper) and would never be told.
    if os.getppid() != parent_pid:
        os._exit(1)


def _initialize(parent_pid: int, initializer: Callable[..., object] | None, *args: Any) -> None:
    die_with_parent(parent_pid)
    if initializer is not None:
        initializer(*args)


def dying_with_parent(initializer: Callable[..., object] | None = None) -> Callable[..., None]:
    """A pool initializer that runs :func:`die_with_parent`, then ``initializer(*initargs)``.

    Call it in the process that makes the pool (its pid is the parent's)::

        ProcessPoolExecutor(..., initializer=dying_with_parent(_start_worker), initargs=...)
    """
    return functools.partial(_initialize, os.getpid(), initializer)


def kill_workers() -> list[int]:
    """SIGKILL every live child process started by :mod:`multiprocessing`; their pids."""
    killed = []
    for child in multiprocessing.active_children():
        with contextlib.suppress(OSError, ValueError, AttributeError):
            child.kill()
            if child.pid is not None:
                killed.append(child.pid)
    return killed


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    kill_workers()
    raise Terminated


@contextlib.contextmanager
def stop_on_sigterm() -> Iterator[None]:
    """Inside the block SIGTERM kills the worker processes and raises :class:`Terminated`.

    Only in the main thread (signal handlers can be set only there); the
    previous handler is restored on leaving.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
