"""What runs on a Dask worker: a job (:func:`run_job_task`), a group (:func:`run_robust_task`).

Both are module-level functions, so Dask pickles them by reference
(``drake_collab.sweep.tasks.run_job_task``). Neither raises for the job's own
errors: each returns its row, ``status="failed"`` with the error where it failed.

Each worker process builds a robot once per (thread, robot source, cell) — a
Robot is not thread-safe — and fits a workspace model once per (file, seed).
Measured: a robot with its cell 10-35 ms, EM on 1000 points 0.13 s; small
against a job (seconds), but paid once per process instead of once per job.
"""

from __future__ import annotations

import contextlib
import inspect
import os
import socket
import threading
import time
import traceback
import warnings
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, TypeVar

from drake_collab.exceptions import ConfigError
from drake_collab.sweep.records import (
    JobRecord,
    RobustRecord,
    finished_robust_row,
    finished_row,
)
from drake_collab.sweep.rows import RobustRow, SummaryRow, one_line
from drake_collab.sweep.specs import JobTask, RobustTask, Take

if TYPE_CHECKING:
    from drake_collab.drake.robot import Robot
    from drake_collab.motion.demo import CollaborativeDemo
    from drake_collab.results.multi_take import MultiTakeResult
    from drake_collab.results.placement_result import PlacementResult
    from drake_collab.schema.scenario import Scenario
    from drake_collab.workspace.model import HumanWorkspaceModel

__all__ = ["run_job_task", "run_robust_task"]

_K = TypeVar("_K", bound=Hashable)
_V = TypeVar("_V")

_ROBOTS: OrderedDict[tuple[int, str], Robot] = OrderedDict()
_MODELS: OrderedDict[tuple[str, int], HumanWorkspaceModel] = OrderedDict()
_CACHE_SIZE = 8
_cache_lock = threading.Lock()


def _cached(cache: OrderedDict[_K, _V], key: _K, build: Callable[[], _V]) -> _V:
    with _cache_lock:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    value = build()
    with _cache_lock:
        cache[key] = value
        while len(cache) > _CACHE_SIZE:
            cache.popitem(last=False)
    return value


def _robot_for(scenario: Scenario) -> Robot:
    source = scenario.robot
    if source is None:
        raise ConfigError("the job's scenario names no robot")
    key = (threading.get_ident(), repr((source, scenario.cell)))

    def build() -> Robot:
        from drake_collab.drake.robot import load_robot

        return load_robot(source, cell=scenario.cell)

    return _cached(_ROBOTS, key, build)


def _workspace_for(task: JobTask | RobustTask, seed: int) -> HumanWorkspaceModel:
    from drake_collab.io import load_points
    from drake_collab.workspace.model import HumanWorkspaceModel

    def build() -> HumanWorkspaceModel:
        if task.workspace.lower().endswith(".json"):
            return HumanWorkspaceModel.load(task.workspace)
        return HumanWorkspaceModel(random_state=seed).fit(load_points(task.workspace))

    return _cached(_MODELS, (task.workspace_sha, seed), build)


def _demo_for(task: JobTask | Take) -> CollaborativeDemo:
    from drake_collab.io import load_demo
    from drake_collab.motion.demo import CollaborativeDemo

    demo = load_demo(task.demo, human=task.human_body, robot=task.robot_body, max_gap=task.max_gap)
    if task.role == "swapped":
        if hasattr(demo, "swapped"):
            return demo.swapped()
        return CollaborativeDemo(human=demo.robot, robot=demo.human, name=demo.name)
    return demo


def _measure(result: PlacementResult, name: str, reduce: str = "min") -> float | None:
    """A measure others add to PlacementResult (attribute or method), reduced to one number."""
    import numpy as np

    value = getattr(result, name, None)
    if value is None:
        return None
    if callable(value):
        value = value()
    for attribute in ("minimum", "min", "value"):
        if not isinstance(value, int | float | np.ndarray | list | tuple) and hasattr(
            value, attribute
        ):
            value = getattr(value, attribute)
            value = value() if callable(value) else value
            break
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return None
    if array.size == 0 or not np.any(np.isfinite(array)):
        return None
    return float(np.nanmin(array) if reduce == "min" else np.nanmean(array))


def _slowdown(result: PlacementResult, robot: Robot) -> float | None:
    """How much slower than the demonstration the arm must go (``result.retime()``), if offered."""
    method = getattr(result, "retime", None)
    if not callable(method):
        return None
    parameters = inspect.signature(method).parameters
    retiming = method(robot=robot) if "robot" in parameters else method()
    slowdown = getattr(retiming, "slowdown", None)
    return None if slowdown is None else float(slowdown)


def _joined(notes: Sequence[str]) -> str | None:
    return "; ".join(dict.fromkeys(notes)) or None


def _summary_row(
    result: PlacementResult, task: JobTask, robot: Robot, notes: list[str]
) -> SummaryRow:
    import numpy as np

    theta = result.theta
    cost = result.cost
    orientation = np.asarray(result.orientation_error, dtype=float)
    human_start = result.placed_demo.human.positions[0]
    row = replace(
        SummaryRow.of(task.name, task.labels, "computed"),
        x_m=float(theta.x),
        y_m=float(theta.y),
        yaw_rad=float(theta.yaw),
        cost_total=float(cost.total),
        cost_accuracy=float(cost.accuracy),
        cost_orientation=float(cost.orientation),
        cost_human=float(cost.human),
        cost_joints=float(cost.joints),
        cost_workspace=float(cost.workspace),
        frames_reached=int(np.sum(result.reachable)),
        frames=int(len(result.reachable)),
        max_position_error_m=float(np.max(result.position_error)),
        max_orientation_error_rad=(
            float(np.nanmax(orientation)) if np.any(np.isfinite(orientation)) else None
        ),
        human_start_x_m=float(human_start[0]),
        human_start_y_m=float(human_start[1]),
        min_joint_margin=_measure(result, "joint_margin"),
        human_comfort=_measure(result, "human_comfort", reduce="mean"),
        min_clearance_m=_measure(result, "clearance"),
        min_human_clearance_m=_measure(result, "human_clearance"),
    )
    try:
        slowdown = _slowdown(result, robot)
    except Exception as err:  # noqa: BLE001 - an optional measure must not fail the job
        slowdown = None
        notes.append(f"retime failed: {one_line(err)}")
    return replace(row, slowdown=slowdown, notes=_joined(notes))


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


@contextlib.contextmanager
def _placing() -> Iterator[list[warnings.WarningMessage]]:
    """BLAS at one thread (the batched solver's systems are 7×7), every warning recorded.

    Drake's C++ assertion failures (``SystemExit``, which would kill the Dask
    worker) become a job error naming the cause.
    """
    from threadpoolctl import threadpool_limits

    from drake_collab._drake_guard import drake_failures

    with threadpool_limits(limits=1), drake_failures("placing the job"), \
            warnings.catch_warnings(record=True) as caught:  # fmt: skip
        warnings.simplefilter("always")
        yield caught


def _notes(caught: list[warnings.WarningMessage]) -> list[str]:
    return [" ".join(str(w.message).split()) for w in caught]


_Row = TypeVar("_Row", SummaryRow, RobustRow)


def _failed(row: _Row, started: float, error: str) -> _Row:
    """``row`` marked failed with ``error``, the traceback being handled and the wall time."""
    return replace(
        row,
        status="failed",
        wall_time_s=time.perf_counter() - started,
        error=error,
        traceback=traceback.format_exc(limit=8),
    )


def run_job_task(task: JobTask) -> SummaryRow:
    """One job, on a worker: load, place, save atomically; never raises for the job's own errors."""
    started = time.perf_counter()
    worker = _worker_name()
    try:
        # A result lost with a dead worker's memory is recomputed by Dask: the
        # file may already be there.
        stored = finished_row(task)
        if stored is not None:
            return replace(stored, status="computed", worker=worker)
        from drake_collab.schema.scenario import Scenario
        from drake_collab.search.optimizer import optimize_placement

        with _placing() as caught:
            scenario = Scenario.from_yaml(task.scenario_yaml, source=f"job {task.name}")
            robot = _robot_for(scenario)
            demo = _demo_for(task)
            model = _workspace_for(task, scenario.seed)
            result = optimize_placement(demo, model, scenario, robot=robot, progress=False)
            row = replace(
                _summary_row(result, task, robot, _notes(caught)),
                worker=worker,
                wall_time_s=time.perf_counter() - started,
            )
            record = JobRecord(
                job=task.name,
                inputs_hash=task.inputs_hash,
                demo=task.demo,
                workspace=task.workspace,
                role=task.role,
                row=row,
            )
            result.metadata = replace(result.metadata, sweep=record.to_json())
            result.save(task.result_path, overwrite=True)
        return row
    except Exception as err:  # noqa: BLE001 - every job error is reported, the sweep goes on
        row = replace(SummaryRow.of(task.name, task.labels), worker=worker)
        return _failed(row, started, f"{type(err).__name__}: {one_line(err)}")


def _robust_row(result: MultiTakeResult, task: RobustTask, notes: list[str]) -> RobustRow:
    """The group's own numbers (the per-take comparison is added on the client)."""
    import numpy as np

    theta = result.theta
    margins = [_measure(take, "joint_margin") for take in result.takes]
    numbers = [m for m in margins if m is not None]
    return replace(
        RobustRow.of(task.labels, task.members, "computed"),
        x_m=float(theta.x),
        y_m=float(theta.y),
        yaw_rad=float(theta.yaw),
        robust_cost_total=float(result.cost.total),
        take_costs=tuple(float(c) for c in result.take_costs),
        all_reached=bool(result.all_reached),
        frames_reached=int(sum(int(np.sum(t.reachable)) for t in result.takes)),
        frames=int(sum(len(t.reachable) for t in result.takes)),
        max_position_error_m=float(max(np.max(t.position_error) for t in result.takes)),
        min_joint_margin=min(numbers) if numbers else None,
        notes=_joined(notes),
    )


def _optimize_takes(
    demos: list[CollaborativeDemo], model: HumanWorkspaceModel, robot: Robot, scenario: Scenario
) -> MultiTakeResult:
    """``optimize_placement`` for several takes at once (one θ, the cost summed over them)."""
    from drake_collab.search.optimizer import optimize_placement

    return optimize_placement(demos, model, scenario, robot=robot, progress=False, workers=1)


def run_robust_task(task: RobustTask) -> RobustRow:
    """One placement for every take of a group, on a worker; never raises for its own errors."""
    started = time.perf_counter()
    worker = _worker_name()
    stage = "preparing"
    try:
        stored = finished_robust_row(task)
        if stored is not None:
            return replace(stored, status="computed", worker=worker)
        from drake_collab.schema.scenario import Scenario

        with _placing() as caught:
            scenario = Scenario.from_yaml(task.scenario_yaml, source=f"robust group {task.name}")
            robot = _robot_for(scenario)
            demos = []
            for take in task.takes:
                stage = f"take {take.name}"
                demos.append(_demo_for(take))
            stage = "workspace"
            model = _workspace_for(task, scenario.seed)
            stage = "placement"
            result = _optimize_takes(demos, model, robot, scenario)
            row = replace(
                _robust_row(result, task, _notes(caught)),
                worker=worker,
                wall_time_s=time.perf_counter() - started,
            )
            record = RobustRecord(
                group=task.name,
                inputs_hash=task.inputs_hash,
                takes=tuple(task.members),
                row=row,
            ).to_json()
            for take_result in result.takes:
                take_result.metadata = replace(take_result.metadata, sweep=record)
            stage = "saving"
            result.save(task.result_path, overwrite=True)
        return row
    except Exception as err:  # noqa: BLE001 - every group error is reported, the sweep goes on
        where = f" ({stage})" if stage not in ("placement", "saving") else ""
        row = replace(RobustRow.of(task.labels, task.members), worker=worker)
        return _failed(row, started, f"{type(err).__name__}{where}: {one_line(err)}")
