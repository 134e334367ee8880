"""Sweep throughput: 16 jobs on a 2-worker Dask LocalCluster vs the same jobs serially.

Same run, same jobs (4 takes × 2 cells × 2 roles, handovers at ``--rate`` Hz,
``--restarts`` restarts), three ways:

1. serial: one process (this one), the robot loaded once, BLAS one thread —
   the loop a user would write (the same per-job code the workers run);
2. sweep, cold: ``run_sweep(n_workers=2)``, cluster start-up and the workers'
   first imports included (once);
3. sweep, warm: a running 2-worker cluster that has already loaded the robot
   (the steady state of a long sweep).

Serial and warm runs alternate ``--repeats`` times and the best of each is
compared (the machine is shared: the others' load changes run to run).

Also measured: the scheduler's per-task overhead (1000 no-op tasks on the warm
cluster), the bytes that travel per job (the pickled task and outcome; the
result file written and the input files read on a shared file system), and the
machine's load from other processes during each phase (psutil: total CPU busy
minus this process tree's) and its ceiling (what two processes of pure CPU
work get over one, just before and after). Prints the figures and one JSON line.

    .venv/bin/python benchmarks/sweep_benchmark.py            # ≈ 2 min on 2 cores
    .venv/bin/python benchmarks/sweep_benchmark.py --quick    # smaller jobs
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import pickle
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np


class LoadMonitor:
    """Samples, every second, the CPU cores busy outside this process tree."""

    def __init__(self) -> None:
        import psutil

        self._psutil = psutil
        self._me = psutil.Process()
        self.samples: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._procs: dict[int, Any] = {}

    def _tree_cpu(self) -> float:
        total = 0.0
        try:
            tree = [self._me, *self._me.children(recursive=True)]
        except self._psutil.Error:
            return 0.0
        for proc in tree:
            cached = self._procs.setdefault(proc.pid, proc)
            try:
                total += cached.cpu_percent(None)
            except self._psutil.Error:
                pass
        return total / 100.0

    def _run(self) -> None:
        psutil = self._psutil
        psutil.cpu_percent(None)
        self._tree_cpu()
        cores = psutil.cpu_count() or 1
        while not self._stop.wait(1.0):
            busy = psutil.cpu_percent(None) / 100.0 * cores
            self.samples.append(max(0.0, busy - self._tree_cpu()))

    def __enter__(self) -> LoadMonitor:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    @property
    def mean(self) -> float:
        return statistics.fmean(self.samples) if self.samples else float("nan")


def make_inputs(folder: Path, rate: float) -> None:
    from drake_collab import synthetic
    from drake_collab.io import save_demo_npz, save_points
    from drake_collab.schema.cell import Cell

    for k in range(4):
        demo = synthetic.handover(seed=k, heading=0.3 * k).resample(rate)
        save_demo_npz(folder / f"take{k}.npz", demo)
    for i, name in enumerate(("table_left", "table_right")):
        points = synthetic.workspace_recording(getattr(Cell, name)(), num_points=1000, seed=i)
        save_points(folder / f"{name}.csv", points)


def make_jobs(folder: Path, scenario: Any) -> list[Any]:
    from drake_collab.sweep import Job

    return [
        Job(
            f"take{k}-{cell}-{role}",
            demo=folder / f"take{k}.npz",
            workspace=folder / f"{cell}.csv",
            cell=cell,
            role=role,
            scenario=scenario,
        )
        for k in range(4)
        for cell in ("table_left", "table_right")
        for role in ("recorded", "swapped")
    ]


def run_serial(jobs: list[Any], out: Path) -> tuple[float, list[Any], int, int]:
    """The jobs one after the other in this process; the per-job code the workers run."""
    from drake_collab.sweep.prepare import Preparer
    from drake_collab.sweep.tasks import run_job_task

    out.mkdir()
    preparer = Preparer(out)
    tasks = [preparer.task(job) for job in jobs]
    started = time.perf_counter()
    cpu = time.process_time()
    outcomes = [run_job_task(task) for task in tasks]
    elapsed = time.perf_counter() - started
    SERIAL_CPU.append(time.process_time() - cpu)
    task_bytes = max(len(pickle.dumps(t)) for t in tasks)
    outcome_bytes = max(len(pickle.dumps(o)) for o in outcomes)
    return elapsed, outcomes, task_bytes, outcome_bytes


SERIAL_CPU: list[float] = []


def _spin(seconds: float, queue: Any) -> None:
    count, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        count += 1
    queue.put(count)


def machine_ceiling(seconds: float = 3.0) -> float:
    """What 2 processes of pure CPU work get over 1, on this machine, now (2.0 when idle)."""
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    counts = []
    for n in (1, 2):
        queue = context.Queue()
        procs = [context.Process(target=_spin, args=(seconds, queue)) for _ in range(n)]
        for proc in procs:
            proc.start()
        counts.append(sum(queue.get() for _ in procs))
        for proc in procs:
            proc.join()
    return counts[1] / counts[0]


def worker_cpu_seconds() -> float:
    """CPU seconds (user + system) this process has used (run on every worker)."""
    import psutil

    times = psutil.Process().cpu_times()
    return float(times.user + times.system)


def greedy_makespan(durations: list[float], workers: int) -> float:
    """Wall time of ``durations`` handed in order to the first free of ``workers``."""
    free = [0.0] * workers
    for duration in durations:
        free[free.index(min(free))] += duration
    return max(free)


def noop(i: int) -> int:
    return i


def scheduler_overhead(client: Any, count: int = 1000) -> float:
    """Seconds per task of submitting and gathering ``count`` no-op tasks."""
    started = time.perf_counter()
    futures = client.map(noop, range(count), pure=False)
    client.gather(futures)
    return (time.perf_counter() - started) / count


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rate", type=float, default=30.0, help="demo sample rate [Hz]")
    parser.add_argument("--restarts", type=int, default=2)
    parser.add_argument("--max-iterations", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=2, help="serial/parallel pairs")
    parser.add_argument("--quick", action="store_true", help="10 Hz, 1 restart, 10 iterations")
    args = parser.parse_args()
    if args.quick:
        args.rate, args.restarts, args.max_iterations = 10.0, 1, 10

    from distributed import Client, LocalCluster
    from threadpoolctl import threadpool_limits

    from drake_collab.schema.scenario import Scenario
    from drake_collab.sweep import run_sweep

    scenario = Scenario(restarts=args.restarts, max_iterations=args.max_iterations, keyframes=None)
    root = Path(tempfile.mkdtemp(prefix="sweep_benchmark_"))
    inputs = root / "inputs"
    inputs.mkdir()
    make_inputs(inputs, args.rate)
    jobs = make_jobs(inputs, scenario)
    cores = len(os.sched_getaffinity(0))
    print(
        f"{len(jobs)} jobs (handover at {args.rate:g} Hz, {args.restarts} restarts, "
        f"≤ {args.max_iterations} iterations); {cores} cores; load avg {os.getloadavg()}"
    )

    ceiling_before = machine_ceiling()
    print(f"machine ceiling (2 spinning processes vs 1): {ceiling_before:.2f}")
    with LoadMonitor() as load_cold:
        started = time.perf_counter()
        cold = run_sweep(jobs, root / "cold", n_workers=2, progress=False, report=False)
        cold_s = time.perf_counter() - started
    assert cold.computed == [job.name for job in jobs], cold.errors
    print(
        f"sweep, cold (cluster start-up included): {cold_s:.1f} s, others' load "
        f"{load_cold.mean:.2f} cores"
    )

    cluster = LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    client = Client(cluster, set_as_default=False)
    serial_times: list[float] = []
    warm_times: list[float] = []
    warm_cpu: list[float] = []
    loads: dict[str, list[float]] = {"serial": [], "warm": []}
    try:
        # Warm-up: every worker imports drake_collab and builds both cells' robots.
        run_sweep(jobs[:4], root / "warmup", client=client, progress=False, report=False)
        overhead = scheduler_overhead(client)
        # Serial and parallel runs alternate, so a change in the others' load
        # touches both; the best of each is compared.
        for repeat in range(args.repeats):
            with LoadMonitor() as load, threadpool_limits(limits=1):
                serial_s, serial_rows, task_bytes, outcome_bytes = run_serial(
                    jobs, root / f"serial{repeat}"
                )
            failed = [r["name"] for r in serial_rows if r["status"] != "computed"]
            if failed:
                raise SystemExit(f"serial jobs failed: {failed}: {serial_rows[0].get('error')}")
            serial_times.append(serial_s)
            loads["serial"].append(load.mean)
            job_times = [r["wall_time_s"] for r in serial_rows]
            print(
                f"serial #{repeat + 1}: {serial_s:.1f} s ({serial_s / len(jobs):.2f} s/job, "
                f"median {statistics.median(job_times):.2f} s, longest {max(job_times):.2f} s)"
                f", others' load {load.mean:.2f} cores"
            )
            with LoadMonitor() as load:
                before = sum(client.run(worker_cpu_seconds).values())
                client_cpu = time.process_time()
                started = time.perf_counter()
                warm = run_sweep(jobs, root / f"warm{repeat}", client=client, progress=False,
                                 report=False)  # fmt: skip
                warm_times.append(time.perf_counter() - started)
                # The scheduler lives in this process (LocalCluster): its CPU counts here.
                warm_cpu.append(
                    sum(client.run(worker_cpu_seconds).values())
                    - before
                    + time.process_time()
                    - client_cpu
                )
            assert warm.computed == [job.name for job in jobs], warm.errors
            loads["warm"].append(load.mean)
            print(
                f"sweep, warm cluster #{repeat + 1}: {warm_times[-1]:.1f} s, others' load "
                f"{load.mean:.2f} cores"
            )
    finally:
        client.close()
        cluster.close()
    ceiling_after = machine_ceiling()
    serial_s, warm_s = min(serial_times), min(warm_times)
    # Load-independent: CPU seconds the same 16 jobs cost each way, and what the
    # job durations allow two workers at best (greedy assignment in job order).
    cpu_serial, cpu_warm = min(SERIAL_CPU), min(warm_cpu)
    job_times = [r["wall_time_s"] for r in serial_rows]
    tail = sum(job_times) / (2 * greedy_makespan(job_times, 2))
    idle_estimate = 2 * tail * cpu_serial / cpu_warm
    load_serial = statistics.fmean(loads["serial"])
    load_warm = statistics.fmean(loads["warm"])

    # The same work on both sides: every job's θ* agrees to the bit.
    from drake_collab import PlacementResult

    same = all(
        np.array_equal(
            PlacementResult.load(root / "serial0" / f"{job.name}.npz").theta.to_array(),
            PlacementResult.load(root / "warm0" / f"{job.name}.npz").theta.to_array(),
        )
        for job in jobs
    )
    result_bytes = statistics.fmean(
        (root / "warm0" / f"{job.name}.npz").stat().st_size for job in jobs
    )
    input_bytes = statistics.fmean(
        Path(job.demo).stat().st_size + Path(job.workspace).stat().st_size for job in jobs
    )
    figures = {
        "benchmark": "sweep",
        "jobs": len(jobs),
        "workers": 2,
        "cores": cores,
        "rate_hz": args.rate,
        "restarts": args.restarts,
        "serial_s": round(serial_s, 2),
        "job_s_median": round(statistics.median(job_times), 3),
        "repeats": args.repeats,
        "serial_s_all": [round(t, 2) for t in serial_times],
        "sweep_warm_s_all": [round(t, 2) for t in warm_times],
        "sweep_cold_s": round(cold_s, 2),
        "sweep_warm_s": round(warm_s, 2),
        "throughput_ratio_cold": round(serial_s / cold_s, 3),
        "throughput_ratio_warm": round(serial_s / warm_s, 3),
        "machine_ceiling": [round(ceiling_before, 3), round(ceiling_after, 3)],
        "cpu_s_serial": round(cpu_serial, 2),
        "cpu_s_sweep": round(cpu_warm, 2),
        "tail_efficiency": round(tail, 3),
        "ratio_on_an_idle_machine_estimate": round(idle_estimate, 3),
        "scheduler_overhead_ms_per_task": round(1e3 * overhead, 3),
        "task_bytes": task_bytes,
        "outcome_bytes": outcome_bytes,
        "result_file_bytes": round(result_bytes),
        "input_file_bytes": round(input_bytes),
        "others_load_cores": {
            "serial": round(load_serial, 2),
            "cold": round(load_cold.mean, 2),
            "warm": round(load_warm, 2),
        },
        "same_theta": same,
    }
    print(
        f"throughput ratio: cold {figures['throughput_ratio_cold']:.2f}, warm "
        f"{figures['throughput_ratio_warm']:.2f}; scheduler overhead "
        f"{figures['scheduler_overhead_ms_per_task']:.2f} ms/task; per job: task "
        f"{task_bytes} B, outcome {outcome_bytes} B, result file {result_bytes:.0f} B, "
        f"inputs {input_bytes:.0f} B; θ* identical: {same}"
    )
    print(
        f"CPU: serial {cpu_serial:.1f} s, sweep {cpu_warm:.1f} s (workers + client + "
        f"scheduler); the job durations allow 2 workers {100 * tail:.0f} % of 2× at best; "
        f"ratio on an idle machine ≈ {idle_estimate:.2f}; machine ceiling before/after "
        f"{ceiling_before:.2f}/{ceiling_after:.2f}"
    )
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
