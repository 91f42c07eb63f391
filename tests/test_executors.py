"""Executors: the retry rule, and the same study giving bit-identical rows in this process, on
the local process pool and on a real Dask LocalCluster (2 worker processes started here)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from delta_sim.study.executors import LocalExecutor, SerialExecutor, TaskFailure, run_tasks
from delta_sim.study.runner import run_study
from delta_sim.study.spec import parse_study
from delta_sim.study.tasks import RunTask, run_task

ROOT = Path(__file__).parent.parent
BASE = str(ROOT / "scenarios" / "disturbance.yaml")


def small_study():
    return parse_study(
        {
            "name": "ex",
            "scenario": BASE,
            "set": {"duration": 0.2, "noise.q_std": 1e-3},
            "controllers": ["pd", "fuzzy_pid"],
            "random": {
                "samples": 4,
                "seed": 1,
                "parameters": {
                    "plant.payload": {"dist": "uniform", "low": 0.0, "high": 0.2},
                    "disturbances[0].profile.start": {"dist": "uniform", "low": 0.0, "high": 0.1},
                },
            },
            "runs_per_task": 2,
        },
        "<ex>",
    )


_CALLS: dict[int, int] = {}


def flaky(x: int) -> int:
    _CALLS[x] = _CALLS.get(x, 0) + 1
    if x == 2 and _CALLS[x] == 1:
        raise ValueError("once")
    if x == 3:
        raise ValueError("always")
    return 10 * x


def test_run_tasks_retries_once_then_reports_the_error() -> None:
    _CALLS.clear()
    out = dict(run_tasks(SerialExecutor(), flaky, [1, 2, 3, 4]))
    assert out[1] == 10 and out[2] == 20 and out[4] == 40
    assert out[3] == TaskFailure("ValueError: always", 2)
    assert _CALLS == {1: 1, 2: 2, 3: 2, 4: 1}


def test_local_pool_equals_this_process_bit_for_bit(tmp_path) -> None:
    serial = run_study(small_study(), tmp_path / "serial", SerialExecutor(), False)
    pool = run_study(small_study(), tmp_path / "pool", LocalExecutor(2), False)
    assert pq.read_table(serial.parquet_path).equals(pq.read_table(pool.parquet_path))


def fails_for_s00002(task: RunTask) -> list[dict]:
    if any(v.key == "s00002" for v in task.variants):
        raise RuntimeError("injected on a worker")
    return run_task(task)


@pytest.fixture(scope="module")
def dask_client():
    """A real cluster: 2 worker processes (not threads), so every task and row crosses a
    process boundary by pickling as on remote machines, and each worker has its own MuJoCo
    and numpy state; one thread each, as one worker per core would run."""
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
        worker_dashboard_address=None, silence_logs=40,
    )  # fmt: skip
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_dask_cluster_equals_the_local_pool_bit_for_bit(tmp_path, dask_client) -> None:
    from delta_sim.study.executors import DaskExecutor

    local = run_study(small_study(), tmp_path / "local", LocalExecutor(2), False)
    dask = run_study(small_study(), tmp_path / "dask", DaskExecutor(client=dask_client), False)
    assert dask.summary["status"]["complete"] == 8
    assert pq.read_table(local.parquet_path).equals(pq.read_table(dask.parquet_path))
    assert local.rows == dask.rows


def test_a_task_failing_on_a_dask_worker_is_recorded_failed(tmp_path, dask_client) -> None:
    from delta_sim.study.executors import DaskExecutor

    outcome = run_study(
        small_study(), tmp_path, DaskExecutor(client=dask_client), False, task_fn=fails_for_s00002
    )
    failed = [r for r in outcome.rows if r["status"] == "failed"]
    assert {r["run_id"] for r in failed} == {"s00002/pd", "s00002/fuzzy_pid"}
    assert all(r["error"] == "RuntimeError: injected on a worker" for r in failed)
    assert outcome.summary["status"]["complete"] == 6


def dies_on_3(x: int) -> int:
    if x == 3:
        os._exit(1)  # the worker process dies, as in a segfault or an OOM kill
    time.sleep(0.05)
    return 10 * x


def test_a_worker_that_dies_loses_no_other_task() -> None:
    executor = LocalExecutor(2)
    try:
        out = dict(run_tasks(executor, dies_on_3, [1, 2, 3, 4, 5, 6]))
    finally:
        executor.close()
    assert {k: v for k, v in out.items() if k != 3} == {1: 10, 2: 20, 4: 40, 5: 50, 6: 60}
    assert isinstance(out[3], TaskFailure) and "BrokenProcessPool" in out[3].error
