"""Running the restarts: in this process, or shared among forked worker processes."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, replace

import numpy as np
from tqdm.auto import tqdm

from drake_collab.batch import compiled, compiled_path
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


# One evaluator for every start, or one per start (e.g. warm and cold search stages).
Evaluators = CostEvaluator | Sequence[CostEvaluator]


def _per_start(evaluator: Evaluators, count: int) -> list[CostEvaluator]:
    if isinstance(evaluator, CostEvaluator):
        return [evaluator] * count
    if len(evaluator) != count:
        raise ValueError(f"{len(evaluator)} evaluators for {count} starts")
    return list(evaluator)


def _restarts_in_series(
    evaluator: Evaluators,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    callback: PlacementCallback | None,
    bar: tqdm,
    labels: list[int] | None = None,
) -> list[RestartRun]:
    runs = []
    evaluators = _per_start(evaluator, len(starts))
    for k, theta0 in enumerate(starts):
        restart = k if labels is None else labels[k]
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
            path, final = evaluators[k].descend(theta0, bounds, descent, max_iterations,
                                                on_iteration)  # fmt: skip
        except Stopped as stop:
            runs.append(RestartRun(*stop.args))
            break
        bar.update(max_iterations - done)
        runs.append(RestartRun(path, final))
    return runs


# What a worker process needs for every restart it runs. It is set once per
# process by the pool's initializer and inherited through fork (never
# pickled: a MultibodyPlant cannot be); the parent never reads it.
_WORKER_JOB: tuple[list[CostEvaluator], PlacementBounds, DescentConfig, int] | None = None


def _start_worker(
    evaluators: list[CostEvaluator],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
) -> None:
    global _WORKER_JOB
    _WORKER_JOB = (evaluators, bounds, descent, max_iterations)


def _run_restart(k: int, theta0: np.ndarray) -> RestartRun:
    """Restart ``k`` in a worker process; its work is counted and sent back with it."""
    assert _WORKER_JOB is not None, "the worker's initializer did not run"
    evaluators, bounds, descent, max_iterations = _WORKER_JOB
    evaluator = evaluators[k]
    cost = evaluator.cost
    evaluations, solves = cost.evaluations, cost.frame_solves
    path, final = evaluator.descend(theta0, bounds, descent, max_iterations, lambda *args: True)
    return RestartRun(path, final, cost.evaluations - evaluations, cost.frame_solves - solves)


def _restarts_in_processes(
    evaluator: Evaluators,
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
    # The workers inherit the compiled IK loops (per frame, smooth path) through the fork.
    compiled.warm_up()
    compiled_path.warm_up_path()
    context = multiprocessing.get_context("fork")
    runs: list[RestartRun | None] = [None] * len(starts)
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=context,
        initializer=dying_with_parent(_start_worker),
        initargs=(_per_start(evaluator, len(starts)), bounds, descent, max_iterations),
    ) as pool:
        futures = {pool.submit(_run_restart, i, theta): i for i, theta in enumerate(starts)}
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
    evaluator: Evaluators,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    callback: PlacementCallback | None,
    bar: tqdm,
    labels: list[int] | None = None,
) -> list[RestartRun]:
    """One descent from each start, by ``evaluator`` (or by the start's own, a list as long
    as ``starts``); ``labels``: the restarts' numbers the callback is told (default 0, 1, …)."""
    if workers > 1 and len(starts) > 1:
        return _restarts_in_processes(
            evaluator, starts, bounds, descent, max_iterations, min(workers, len(starts)), bar
        )
    return _restarts_in_series(
        evaluator, starts, bounds, descent, max_iterations, callback, bar, labels
    )


def pruned_restarts(
    evaluator: Evaluators,
    starts: list[np.ndarray],
    bounds: PlacementBounds,
    descent: DescentConfig,
    max_iterations: int,
    workers: int,
    callback: PlacementCallback | None,
    bar: tqdm,
    *,
    prune_at: list[int],
    keep: int,
    kinds: Sequence[int] | None = None,
) -> list[RestartRun]:
    """The restarts by successive halving: all descend to the first of ``prune_at``
    (iterations), then the better half of those still descending (never fewer than
    ``keep``) go on to the next, and so on up to ``max_iterations``.

    A restart set aside keeps its partial descent (its end point stays a candidate);
    one that stopped by itself (converged) is not continued but still ranks. Every
    continuation starts its descent afresh from where the last one ended (no BFGS
    memory carried over). With no marks below ``max_iterations`` this is one
    :func:`run_restarts`. ``kinds`` (one label per start, e.g. warm or cold): each
    kind is halved among its own, never below ``keep`` of it.
    """
    marks = [m for m in prune_at if 0 < m < max_iterations] + [max_iterations]
    evaluators = _per_start(evaluator, len(starts))
    groups = list(kinds) if kinds is not None else [0] * len(starts)
    runs: list[RestartRun | None] = [None] * len(starts)
    descending = list(range(len(starts)))
    done = 0
    for mark in marks:
        resumed = [runs[i] for i in descending]
        thetas = [starts[i] if run is None else run.history.thetas[-1]
                  for i, run in zip(descending, resumed, strict=True)]  # fmt: skip
        more = run_restarts([evaluators[i] for i in descending], thetas, bounds, descent,
                            mark - done, workers, callback, bar, labels=descending)  # fmt: skip
        # (The callback can stop the restarts in series early: fewer runs came back.)
        for i, run, new in zip(descending, resumed, more, strict=False):
            runs[i] = new if run is None else run.continued_by(new, f"continued at {done}")
        done = mark
        if any(run.stopped for run in more):
            return [run for run in runs if run is not None]  # the ones that ran, in order
        if mark == max_iterations:
            break
        going = [i for i, new in zip(descending, more, strict=True)
                 if new.history.stop_reason == "max_iterations"]  # fmt: skip
        kept: list[int] = []
        aside: list[int] = []
        # Each kind of start is halved among its own (a warm φ does not rank cold basins).
        for kind in sorted(set(groups[i] for i in going)):
            ranked = sorted((i for i in going if groups[i] == kind),
                            key=lambda i: _final_total(runs[i]))  # fmt: skip
            survivors = min(len(ranked), max(keep, (len(ranked) + 1) // 2))
            kept += ranked[:survivors]
            aside += ranked[survivors:]
        # Those converged or set aside run no more: their part of the bar is done.
        bar.update((len(descending) - len(kept)) * (max_iterations - done))
        for i in aside:
            run = runs[i]
            assert run is not None
            runs[i] = RestartRun(
                replace(run.history, stop_reason=f"{run.history.stop_reason}; set aside at "
                        f"{done} iterations (the worse half)"),
                run.final, run.evaluations, run.frame_solves,
            )  # fmt: skip
        descending = sorted(kept)
        if not descending:
            break
    assert all(run is not None for run in runs)
    return runs  # type: ignore[return-value]


def _final_total(run: RestartRun | None) -> float:
    assert run is not None
    return float(run.final.total)
