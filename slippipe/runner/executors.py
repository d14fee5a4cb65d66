"""Executors of a batch (in-process, local processes, Dask) and run_batch: one TrialResult per task from each alike."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from functools import partial

from ..errors import SlippipeError
from .results import TrialResult


#: The thread pools a worker keeps at one thread: the batch is parallel across trials, not inside one.
_ONE_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")


def _worker_init() -> None:  # pragma: no cover - runs in worker processes
    """Keep each worker on one thread: the batch is parallel across trials, not inside one.

    Too late for a library loaded before (unpickling this function imports slippipe, hence numpy and its
    OpenBLAS); :func:`_start_forkserver` gives the workers the variables from their start.
    """
    for var in _ONE_THREAD_VARS:
        os.environ.setdefault(var, "1")


@contextmanager
def _one_thread_environ():
    """The thread variables of :data:`_ONE_THREAD_VARS` set to 1 where unset, for processes started inside."""
    added = [v for v in _ONE_THREAD_VARS if v not in os.environ]
    os.environ.update({v: "1" for v in added})
    try:
        yield
    finally:
        for v in added:
            os.environ.pop(v, None)


def _start_forkserver() -> None:
    """Start the forkserver (if not running yet) with one thread per library.

    Every worker is forked from it and imports numpy (the forkserver itself imports ``__main__``, which may
    import numpy): OpenBLAS reads ``OPENBLAS_NUM_THREADS`` when numpy loads it, so a worker started without
    it runs two BLAS threads, and two workers four on two cores.
    """
    from multiprocessing import forkserver

    with _one_thread_environ():
        forkserver.ensure_running()


class InProcessExecutor:
    """Run the tasks one after the other in this process."""

    name = "in-process"

    def map_unordered(self, fn: Callable, tasks: Sequence) -> Iterable[tuple[int, object]]:
        """Yield ``(index, result)`` as each task finishes; a task that raises gives its exception."""
        for i, task in enumerate(tasks):
            try:
                yield i, fn(task)
            except Exception as exc:  # noqa: BLE001 - reported like a failed worker task
                yield i, exc

    def close(self) -> None:
        """Nothing to release."""


class ProcessExecutor:
    """Run the tasks in `jobs` local worker processes (``--jobs N``)."""

    name = "processes"

    def __init__(self, jobs: int):
        self.jobs = int(jobs)
        self._pool = None

    def _get_pool(self):
        """The worker pool, started once and reused by every batch until :meth:`close`."""
        if self._pool is None:
            import multiprocessing as mp

            method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
            if method == "forkserver":
                _start_forkserver()
            ctx = mp.get_context(method)
            self._pool = ProcessPoolExecutor(max_workers=self.jobs, mp_context=ctx, initializer=_worker_init)
        return self._pool

    def map_unordered(self, fn: Callable, tasks: Sequence) -> Iterable[tuple[int, object]]:
        """Yield ``(index, result)`` as each task finishes; a dead worker gives an exception object."""
        from concurrent.futures.process import BrokenProcessPool

        pool = self._get_pool()
        futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        broken = False
        try:
            for fut in as_completed(futures):
                try:
                    yield futures[fut], fut.result()
                except BrokenProcessPool as exc:  # a worker died: this pool cannot take more work
                    broken = True
                    yield futures[fut], exc
                except Exception as exc:  # noqa: BLE001 - a task's worker failed
                    yield futures[fut], exc
        finally:
            if broken:
                self.close()
            else:
                for fut in futures:   # a batch stopped early (fail-fast, Ctrl-C) leaves no queued work
                    fut.cancel()

    def close(self) -> None:
        """Stop the worker processes."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskExecutor:
    """Run the tasks on a Dask distributed cluster (``--scheduler ADDRESS`` or ``--scheduler local``).

    Parameters
    ----------
    address : str
        Scheduler address (``tcp://host:8786``), or ``"local"`` to start a
        :class:`dask.distributed.LocalCluster` of `n_workers` processes.
    n_workers : int, default 2
        Workers of a local cluster.
    """

    name = "dask"

    def __init__(self, address: str, *, n_workers: int = 2):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError:
            raise SlippipeError("--scheduler needs Dask: pip install 'slippipe[dask]'.") from None
        t0 = time.perf_counter()
        self._cluster = None
        if address == "local":
            # the scheduler and the dashboard on free ports (":0"): None would take 8787, which another batch or
            # suite on the machine may hold
            self._cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True,
                                         scheduler_port=0, dashboard_address=":0", silence_logs=40)
            self._client = Client(self._cluster)
        else:
            try:
                self._client = Client(address, timeout="10s")
            except OSError as exc:
                raise SlippipeError(f"--scheduler {address}: cannot connect ({exc}). Start a scheduler "
                                    "(`dask scheduler`) or pass --scheduler local.") from None
        self.startup_s = time.perf_counter() - t0

    def map_unordered(self, fn: Callable, tasks: Sequence) -> Iterable[tuple[int, object]]:
        """Yield ``(index, result)`` as each task finishes; a failed task gives its exception."""
        from dask.distributed import as_completed as dask_completed

        futures = {self._client.submit(fn, task, pure=False, retries=0): i for i, task in enumerate(tasks)}
        for fut in dask_completed(list(futures)):
            i = futures[fut]
            try:
                yield i, fut.result()
            except Exception as exc:  # noqa: BLE001 - a task raised or its worker died
                yield i, exc

    def close(self) -> None:
        """Close the client (and the local cluster)."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_executor(*, jobs: int = 1, scheduler: str | None = None):
    """The executor for ``--jobs`` / ``--scheduler``."""
    if scheduler:
        return DaskExecutor(scheduler, n_workers=max(jobs, 2) if scheduler == "local" else 2)
    if jobs > 1:
        return ProcessExecutor(jobs)
    return InProcessExecutor()


def _task_size(describe: Callable, task) -> int:
    """Bytes of a task's input file (0 when it cannot be known): the batch's balance key."""
    try:
        return os.path.getsize(describe(task)[0])
    except (OSError, TypeError, ValueError, IndexError):
        return 0


def run_batch(fn: Callable, tasks: Sequence, *, describe: Callable[[object], tuple[str, str]],
              executor=None, on_result: Callable[[TrialResult], None] | None = None,
              fail_fast: bool = False) -> list[TrialResult]:
    """Run ``fn(task)`` for every task and collect one :class:`TrialResult` each.

    Parameters
    ----------
    fn : callable
        Module-level function ``fn(task) -> TrialResult`` (picklable for process and Dask executors).
    tasks : sequence
        One task per trial.
    describe : callable
        ``describe(task) -> (source, trial_id)``, for the result of a task whose worker died.
    executor : executor or None, default None
        :class:`InProcessExecutor` (default), :class:`ProcessExecutor` or :class:`DaskExecutor`.
    on_result : callable, optional
        Called with each result as it arrives (progress bars).
    fail_fast : bool, default False
        Stop at the first failed trial (tasks then run one after the other, in this process).

    Returns
    -------
    list of TrialResult
        In the order of `tasks` (only those run, with `fail_fast`).
    """
    results: list[TrialResult | None] = [None] * len(tasks)
    if fail_fast or executor is None:
        executor = InProcessExecutor()
    # parallel executors get the largest trials first, so that no long trial starts last (the batch
    # ends when its slowest worker does); results are still returned in the order of `tasks`
    order = list(range(len(tasks))) if isinstance(executor, InProcessExecutor) else \
        sorted(range(len(tasks)), key=lambda i: -_task_size(describe, tasks[i]))
    for j, r in executor.map_unordered(fn, [tasks[i] for i in order]):
        i = order[j]
        if isinstance(r, BaseException):
            source, tid = describe(tasks[i])
            r = TrialResult(str(source), tid, "failed", error=f"{source}: worker failed ({type(r).__name__}: {r})",
                            internal=True)
        results[i] = r
        if on_result:
            on_result(r)
        if fail_fast and r.status == "failed":
            break
    return [r for r in results if r is not None]


def call_batch(fn: Callable, tasks: Sequence, *, describe: Callable, jobs: int = 1, scheduler: str | None = None,
               executor=None, on_result: Callable[[TrialResult], None] | None = None,
               fail_fast: bool = False) -> list[TrialResult]:
    """Run a per-trial function over many trials with the chosen executor (:func:`run_batch`).

    `executor`, when given, is used and left open; otherwise one is made for ``jobs``/``scheduler``
    (:func:`make_executor`) and closed at the end.
    """
    own = executor is None
    ex = make_executor(jobs=jobs, scheduler=scheduler) if own else executor
    try:
        return run_batch(fn, tasks, describe=describe, executor=ex, on_result=on_result, fail_fast=fail_fast)
    finally:
        if own:
            ex.close()


def partial_task(fn: Callable, **kwargs) -> Callable:
    """A picklable ``fn(task, **kwargs)`` for :func:`run_batch`."""
    return partial(fn, **kwargs)
