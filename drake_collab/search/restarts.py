"""Running the restarts: in this process, or shared among forked worker processes."""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from drake_collab.cost.breakdown import CostBreakdown
from drake_collab.exceptions import (
    DrakeCollabError,
    WorkerError,
)
from drake_collab.geometry.placement import Placement, PlacementBounds
from drake_collab.results.history import RestartHistory
from drake_collab.schema.solvers import DescentConfig
from drake_collab.search.callback import PlacementCallback
from drake_collab.search.descent import Stopped
from drake_collab.search.methods import CostEvaluator
from drake_collab.search.workers import dying_with_parent


@dataclass
class RestartRun:
    """One restart's outcome, as a worker process sends it back."""

    history: RestartHistory
    final: CostBreakdown
    evaluations: int = 0
    frame_solves: int = 0

    @property
    def stopped(self) -> bool:
        return self.history.stop_reason == "callback"

    def refined_by(self, fine: RestartRun) -> RestartRun:
        """This keyframe run continued by its full-resolution refinement."""
        return self.continued_by(fine, "refined on all frames", coarse=True)

    def continued_by(self, more: RestartRun, label: str, *, coarse: bool = False) -> RestartRun:
        """This run continued by ``more`` (a refinement, a repair phase), its reason labelled.

        ``coarse``: this run's iterates are the keyframe stage's.
        """
        path = RestartHistory(
            np.vstack([self.history.thetas, more.history.thetas[1:]]),
            np.concatenate([self.history.costs, more.history.costs[1:]]),
            f"{self.history.stop_reason}; {label}: {more.history.stop_reason}",
            coarse_iterates=len(self.history.costs) if coarse else self.history.coarse_iterates,
        )
        return RestartRun(
            path,
            more.final,
            self.evaluations + more.evaluations,
            self.frame_solves + more.frame_solves,
        )


def random_starts(bounds: PlacementBounds, restarts: int, seed: int) -> list[np.ndarray]:
    """The restarts' random starts θ0 (x [m], y [m], yaw [rad]): ``restarts`` draws from
    ``bounds`` by ``numpy.random.default_rng(seed)`` (what ``optimize_placement`` uses)."""
    rng = np.random.default_rng(seed)
    return [bounds.sample(rng) for _ in range(restarts)]


def worker_count(workers: int | None, restarts: int, callback: object) -> int:
    if callback is not None or "fork" not in multiprocessing.get_all_start_methods():
        return 1
    if workers is None:
        workers = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else (os.cpu_count() or 1)
        )
    return max(1, min(int(workers), restarts))


def _restarts_in_series(
    evaluator: CostEvaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    callback: PlacementCallback | None,
    bar: tqdm,
) -> list[RestartRun]:
    runs = []
    for restart, theta0 in enumerate(starts):
        done = 0

        def on_iteration(iteration: int, theta: np.ndarray, value: float,
                         restart: int = restart) -> bool | None:  # fmt: skip
            nonlocal done
            done += 1
            bar.update(1)
            bar.set_postfix(restart=restart + 1, cost=f"{value:.4g}")
            if callback is not None:
                return callback(restart, iteration, Placement.from_array(theta), value)
            return True

        try:
            path, final = evaluator.descend(theta0, bounds, descent, max_iterations, on_iteration)
        except Stopped as stop:
            runs.append(RestartRun(*stop.args))
            break
        bar.update(max_iterations - done)
        runs.append(RestartRun(path, final))
    return runs


# What a worker process needs for every restart it runs. It is set once per
# process by the pool's initializer and inherited through fork (never
# pickled: a MultibodyPlant cannot be); the parent never reads it.
_WORKER_JOB: tuple[CostEvaluator, PlacementBounds, DescentConfig, int] | None = None


def _start_worker(
    evaluator: CostEvaluator, bounds: PlacementBounds, descent: DescentConfig, max_iterations: int
) -> None:
    global _WORKER_JOB
    _WORKER_JOB = (evaluator, bounds, descent, max_iterations)


def _run_restart(theta0: np.ndarray) -> RestartRun:
    """One restart in a worker process; its work is counted and sent back with it."""
    assert _WORKER_JOB is not None, "the worker's initializer did not run"
    evaluator, bounds, descent, max_iterations = _WORKER_JOB
    cost = evaluator.cost
    evaluations, solves = cost.evaluations, cost.frame_solves
    path, final = evaluator.descend(theta0, bounds, descent, max_iterations, lambda *args: True)
    return RestartRun(path, final, cost.evaluations - evaluations, cost.frame_solves - solves)


def _restarts_in_processes(
    evaluator: CostEvaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    bar: tqdm,
) -> list[RestartRun]:
    """Restarts shared among forked processes, each taken by the next free worker.

    A worker killed by the operating system (out of memory, a crash in native
    code) breaks the pool: that is an error here, never a hang.
    """
    context = multiprocessing.get_context("fork")
    runs: list[RestartRun | None] = [None] * len(starts)
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=dying_with_parent(_start_worker),
        initargs=(evaluator, bounds, descent, max_iterations),
    ) as pool:
        futures = {pool.submit(_run_restart, theta): i for i, theta in enumerate(starts)}
        try:
            for future in as_completed(futures):
                runs[futures[future]] = future.result()
                bar.update(max_iterations)
        except BrokenProcessPool as err:
            raise WorkerError(
                "a worker process died while running the restarts (killed by the operating "
                "system, e.g. out of memory, or crashed in native code); rerun with "
                "workers=1 to run them in this process"
            ) from err
        except DrakeCollabError:
            raise
        except Exception as err:  # noqa: BLE001 - any failure inside a worker
            raise WorkerError(f"a restart failed in a worker process: {err!r}") from err
        finally:
            for future in futures:
                future.cancel()
    assert all(run is not None for run in runs)
    return runs  # type: ignore[return-value]


def run_restarts(
    evaluator: CostEvaluator,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    callback: PlacementCallback | None,
    bar: tqdm,
) -> list[RestartRun]:
    if workers > 1 and len(starts) > 1:
        return _restarts_in_processes(
            evaluator, starts, bounds, descent, max_iterations, min(workers, len(starts)), bar
        )
    return _restarts_in_series(evaluator, starts, bounds, descent, max_iterations, callback, bar)
