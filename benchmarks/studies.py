"""Study throughput: runs per second, cost per run-step against raw mj_step, Dask overhead.

    python benchmarks/studies.py [--samples N] [--fuzzy-runs N] [--fuzzy-duration S]

Everything timed from this process, time.perf_counter and CPU time (this process plus its
pool workers, getrusage), medians where repeated. Prints:

(a) raw ``mujoco.mj_step`` of the robustness study's plant (realistic, RK4, 1 ms), single
    thread: median of 15 blocks of 1000 steps, wall and CPU, timed again before each
    measurement;
(b) the first N samples of studies/robustness.yaml (all four controllers, 4 s runs) in this
    process alone and on the local process pool (one worker per core): runs per second, the
    whole study's projected time, wall and CPU time per simulated run-step / raw mj_step;
(c) a Fuzzy-PID Monte Carlo of 256 runs (payload drawn per run) on the pool: the same ratios
    (the issue's target: wall per run-step <= 1.0x raw on 2 cores);
(d) the Dask path: a LocalCluster of one worker per core (processes, one thread each), per-task
    overhead of a task that does nothing (beside the local pool's), and the robustness subset
    through it;
(e) Dask scaling: the same subset on a LocalCluster of one worker, the speed-up of the
    cluster of one worker per core over it (the speed issue's target: >= 1.8x with two), and
    the scheduler's per-task overhead of (d) as a fraction of a task's work (target < 2 %).

On a shared machine the wall ratios move with the load; the CPU ratios are the cost.
Not part of the test suite (the VM is shared and noisy: quote ratios measured in one run).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import mujoco
import numpy as np

from delta_sim.plant.plant import Plant
from delta_sim.study.executors import DaskExecutor, Executor, LocalExecutor, SerialExecutor
from delta_sim.study.runner import run_study
from delta_sim.study.spec import Study, load_study, parse_study
from delta_sim.study.tasks import runs_per_task_for

ROOT = Path(__file__).resolve().parents[1]
ROBUSTNESS = ROOT / "studies" / "robustness.yaml"


def raw_step_us(study: Study) -> tuple[float, float]:
    """Median wall and CPU time (us) of one mj_step of the study's base plant."""
    plant = Plant(study.base.plant_spec())
    model, data = plant.model, plant.data
    for _ in range(200):
        mujoco.mj_step(model, data)
    walls, cpus = [], []
    for _ in range(15):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(1000):
            mujoco.mj_step(model, data)
        walls.append((time.perf_counter() - t0) / 1000)
        cpus.append((time.process_time() - c0) / 1000)
    return statistics.median(walls) * 1e6, statistics.median(cpus) * 1e6


def cpu_seconds() -> float:
    """CPU time of this process and of its children that have been waited for (s)."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def subset(study: Study, samples: int, name: str) -> Study:
    """The study with its first `samples` Monte Carlo samples (same seed: same samples)."""
    data = study.spec.model_dump(mode="json", exclude_none=True)
    data["name"] = name
    data["scenario"] = study.base_data
    data["set"] = {}
    data.pop("controllers", None)
    data["random"]["samples"] = samples
    return parse_study(data, f"{study.source} (first {samples} samples)")


def timed(study: Study, executor: Executor) -> tuple[float, float, int]:
    """Wall and CPU time (s, this process and its pool workers) of the whole study through
    executor, and its number of runs."""
    with tempfile.TemporaryDirectory() as out:
        t0, c0 = time.perf_counter(), cpu_seconds()
        outcome = run_study(study, Path(out), executor, show_progress=False)
        wall, cpu = time.perf_counter() - t0, cpu_seconds() - c0
    return wall, cpu, len(outcome.rows)


def report(
    label: str, runs: int, steps: int, wall: float, cpu: float, raw: float, raw_cpu: float
) -> str:
    """One line: rate, wall and CPU per run-step and their ratios to the raw step."""
    n = runs * steps
    return (
        f"{label}: {runs} runs x {steps} steps in {wall:.1f} s = {runs / wall:.2f} runs/s; "
        f"per run-step {wall / n * 1e6:.1f} us wall = {wall / n * 1e6 / raw:.2f}x raw "
        f"({raw:.1f} us), {cpu / n * 1e6:.1f} us CPU = {cpu / n * 1e6 / raw_cpu:.2f}x raw CPU "
        f"({raw_cpu:.1f} us)"
    )


def noop(task: int) -> int:
    """A task that does nothing: what remains is the executor's own cost."""
    return task


def dask_overhead(executor: DaskExecutor, tasks: int) -> float:
    """Wall time per trivial task (ms) through the executor, after a warm-up."""
    list(executor.imap(noop, range(20)))
    t0 = time.perf_counter()
    list(executor.imap(noop, range(tasks)))
    return (time.perf_counter() - t0) / tasks * 1e3


@contextlib.contextmanager
def dask_cluster(workers: int) -> Iterator[DaskExecutor]:
    """A LocalCluster of `workers` processes of one thread each, as the executor of a study."""
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        ) as cluster,
        Client(cluster) as client,
    ):
        yield DaskExecutor(client=client)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=12, help="robustness samples (x 4 runs)")
    parser.add_argument("--fuzzy-runs", type=int, default=256)
    parser.add_argument("--fuzzy-duration", type=float, default=0.5, help="s per Fuzzy-PID run")
    parser.add_argument("--no-dask", action="store_true")
    args = parser.parse_args()
    cores = os.cpu_count() or 1
    print(
        f"machine: {platform.processor() or platform.machine()}, {cores} cores, python "
        f"{platform.python_version()}, numpy {np.__version__}, mujoco {mujoco.__version__}"
    )

    robust = load_study(ROBUSTNESS)
    steps = round(robust.base.duration * robust.base.control_rate) + 1
    small = subset(robust, args.samples, "bench_robustness")
    raw, raw_cpu = raw_step_us(robust)
    print(f"(a) raw mj_step of the robustness plant: {raw:.1f} us wall, {raw_cpu:.1f} us CPU")

    executors: list[tuple[str, Callable[[], Executor]]] = [
        ("this process alone", SerialExecutor),
        (f"local pool x{cores}", lambda: LocalExecutor(cores)),
    ]
    for label, make in executors:
        raw, raw_cpu = raw_step_us(robust)
        wall, cpu, runs = timed(small, make())
        print(report(f"(b) robustness.yaml, {label}", runs, steps, wall, cpu, raw, raw_cpu))
        whole = robust.count() * len(robust.base.controllers) / (runs / wall)
        print(f"    whole study (800 runs) at this rate: ~{whole / 60:.1f} min")

    fuzzy = parse_study(
        {
            "name": "bench_fuzzy_pid",
            "scenario": robust.base_data,
            "set": {"duration": args.fuzzy_duration},
            "controllers": ["fuzzy_pid"],
            "random": {
                "samples": args.fuzzy_runs,
                "seed": 1,
                "parameters": {"plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.2}},
            },
            "runs_per_task": 16,
        },
        "<bench>",
    )
    fsteps = round(args.fuzzy_duration * robust.base.control_rate) + 1
    raw, raw_cpu = raw_step_us(robust)
    wall, cpu, runs = timed(fuzzy, LocalExecutor(cores))
    print(
        report(f"(c) Fuzzy-PID Monte Carlo, pool x{cores}", runs, fsteps, wall, cpu, raw, raw_cpu)
    )
    verdict = "met" if wall / (runs * fsteps) * 1e6 / raw <= 1.0 else "NOT met"
    print(f"    target <= 1.0x raw mj_step per run-step (wall) on {cores} cores: {verdict}")

    if args.no_dask:
        return
    with dask_cluster(cores) as executor:
        pool = LocalExecutor(cores)
        overhead = dask_overhead(executor, 400)
        local = dask_overhead(pool, 400)  # type: ignore[arg-type]
        pool.close()
        print(
            f"(d) per trivial task: Dask LocalCluster x{cores} {overhead:.2f} ms, local pool "
            f"{local:.2f} ms"
        )
        raw, _ = raw_step_us(robust)
        wall, _, runs = timed(small, executor)
        per_step = wall / (runs * steps) * 1e6
        print(
            f"(d) robustness.yaml on the LocalCluster: {runs} runs in {wall:.1f} s = "
            f"{runs / wall:.2f} runs/s; per run-step {per_step:.1f} us wall = "
            f"{per_step / raw:.2f}x raw ({raw:.1f} us)"
        )
        size = runs_per_task_for(small, executor, None)
        task_s = wall * cores / math.ceil(runs / size)
    # One worker on one core: the cluster's processes inherit this affinity, and a study on a
    # single worker gives its batches one thread per core it may run on.
    everything = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {min(everything)})
    try:
        with dask_cluster(1) as one_worker:
            one, _, _ = timed(small, one_worker)
    finally:
        os.sched_setaffinity(0, everything)
    print(
        f"(e) Dask scaling: the subset on 1 worker in {one:.1f} s, on {cores} in {wall:.1f} s: "
        f"{one / wall:.2f}x (target >= 1.8x with 2); tasks of {size} runs take {task_s:.2f} s of "
        f"a worker, the scheduler's {overhead:.2f} ms per task is "
        f"{overhead / 1e3 / task_s * 100:.2f} % of that (target < 2 %)"
    )
    sys.stdout.flush()


if __name__ == "__main__":
    main()
