"""Where study tasks run: in this process, on a local process pool, or on a Dask cluster.

Every executor maps one picklable, module-level function over tasks and yields (task, result
or the exception it raised) as tasks finish, with a bounded number in flight so memory stays
flat however many tasks there are. `run_tasks` adds the retry rule on top, the same for every
executor: a task that raises is run once more, and if it fails again its error is returned for
the caller to record (status `failed`), never raised, so one bad task loses no other rows.

- SerialExecutor: in this process (one worker; debugging, tests).
- LocalExecutor: concurrent.futures.ProcessPoolExecutor with fork, one worker per core by
  default (fork: ~0.15 ms per task here, spawn and forkserver re-import the package). Workers
  ignore SIGINT, so Ctrl-C reaches only the parent, which stops them.
- DaskExecutor: a dask.distributed Client on a scheduler address (`tcp://HOST:8786`), or on a
  Client given by the caller (tests use a LocalCluster). Needs the `cluster` extra.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, cast

__all__ = [
    "DaskExecutor",
    "Executor",
    "LocalExecutor",
    "SerialExecutor",
    "TaskFailure",
    "make_executor",
    "run_tasks",
]

T = TypeVar("T")
_END = object()


@dataclass(frozen=True)
class TaskFailure:
    """A task that raised on every attempt: the last error as text."""

    error: str
    attempts: int


class Executor(Protocol):
    """Runs fn over tasks; yields (task, result or exception) in completion order."""

    workers: int

    def imap(
        self, fn: Callable[[T], Any], tasks: Iterable[T], in_flight: int | None = None
    ) -> Iterator[tuple[T, Any]]: ...

    def close(self) -> None: ...


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def run_tasks(
    executor: Executor, fn: Callable[[T], Any], tasks: Iterable[T], retries: int = 1
) -> Iterator[tuple[T, Any]]:
    """fn over tasks on executor; a failing task is retried `retries` times, after the first
    pass, and then yielded with a TaskFailure instead of a result. Retries run one task at a
    time, so a task that kills its worker cannot take a task that was running beside it down
    with it a second time."""
    failed: list[tuple[T, BaseException]] = []
    for task, outcome in executor.imap(fn, tasks):
        if isinstance(outcome, BaseException):
            failed.append((task, outcome))
        else:
            yield task, outcome
    for _ in range(retries):
        if not failed:
            break
        again, failed = [t for t, _ in failed], []
        for task, outcome in executor.imap(fn, again, in_flight=1):
            if isinstance(outcome, BaseException):
                failed.append((task, outcome))
            else:
                yield task, outcome
    for task, exc in failed:
        yield task, TaskFailure(_describe(exc), retries + 1)


class SerialExecutor:
    """Every task in this process, one after another."""

    workers = 1

    def imap(
        self, fn: Callable[[T], Any], tasks: Iterable[T], in_flight: int | None = None
    ) -> Iterator[tuple[T, Any]]:
        for task in tasks:
            try:
                yield task, fn(task)
            except KeyboardInterrupt:
                raise
            except Exception as exc:
                yield task, exc

    def close(self) -> None:
        pass


def _ignore_sigint() -> None:
    """A worker leaves Ctrl-C to the parent, and dies quietly on SIGTERM: the fork inherited the
    parent's handler, which raises KeyboardInterrupt and printed a traceback from the worker."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


class LocalExecutor:
    """A process pool (fork) of `workers` processes, default one per core. A worker that dies
    breaks the pool: every task in flight on it fails (run_tasks retries them, one at a time)
    and the next tasks go to a new pool."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self._pool: ProcessPoolExecutor | None = None

    def _new_pool(self) -> ProcessPoolExecutor:
        context = multiprocessing.get_context("fork")
        return ProcessPoolExecutor(self.workers, mp_context=context, initializer=_ignore_sigint)

    def imap(
        self, fn: Callable[[T], Any], tasks: Iterable[T], in_flight: int | None = None
    ) -> Iterator[tuple[T, Any]]:
        pending: dict[Future[Any], tuple[Any, ProcessPoolExecutor]] = {}
        source: Iterator[Any] = iter(tasks)
        limit = in_flight or 2 * self.workers
        exhausted = False
        try:
            while True:
                while not exhausted and len(pending) < limit:
                    task = next(source, _END)
                    if task is _END:
                        exhausted = True
                        break
                    if self._pool is None:
                        self._pool = self._new_pool()
                    pending[self._pool.submit(fn, cast(T, task))] = (task, self._pool)
                if not pending:
                    return
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in done:
                    task, pool = pending.pop(future)
                    exc = future.exception()
                    if isinstance(exc, BrokenProcessPool) and pool is self._pool:
                        self._pool = None
                        pool.shutdown(wait=False)
                    yield task, exc if exc is not None else future.result()
        except BaseException:
            self.close(kill=True)
            raise

    def close(self, kill: bool = False) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        if kill:
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()
        pool.shutdown(wait=not kill, cancel_futures=True)


class DaskExecutor:
    """Tasks on a dask.distributed cluster. address: `tcp://HOST:8786` of a running scheduler;
    or client: an existing Client (not closed here). Dask re-runs the tasks of a worker that
    dies; a task whose workers keep dying raises KilledWorker, recorded as its error."""

    def __init__(self, address: str | None = None, client: Any = None) -> None:
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - depends on the install
            raise ImportError(
                "the Dask executor needs dask.distributed: pip install 'delta_sim[cluster]'"
            ) from None
        self._own = client is None
        self.client = client if client is not None else Client(address, timeout=30)
        info = self.client.scheduler_info()
        self.workers = max(1, sum(w.get("nthreads", 1) for w in info["workers"].values()))

    def imap(
        self, fn: Callable[[T], Any], tasks: Iterable[T], in_flight: int | None = None
    ) -> Iterator[tuple[T, Any]]:
        from distributed import as_completed

        source: Iterator[Any] = iter(tasks)
        pending: dict[Any, Any] = {}
        flow = as_completed(with_results=False)
        limit = in_flight or 2 * self.workers
        exhausted = False

        def refill() -> None:
            nonlocal exhausted
            while not exhausted and len(pending) < limit:
                task = next(source, _END)
                if task is _END:
                    exhausted = True
                    return
                future = self.client.submit(fn, task, pure=False)
                pending[future.key] = task
                flow.add(future)

        refill()
        for future in flow:
            task = pending.pop(future.key)
            if future.status == "error":
                yield task, future.exception()
            else:
                yield task, future.result()
            future.release()
            refill()

    def close(self) -> None:
        if self._own:
            self.client.close()


def make_executor(scheduler: str | None = None, workers: int | None = None) -> Executor:
    """Dask when a scheduler address is given; else a local pool (serial for one worker)."""
    if scheduler:
        return DaskExecutor(scheduler)
    if workers == 1:
        return SerialExecutor()
    return LocalExecutor(workers)
