"""Run many independent tasks on all cores, or on a Dask cluster, and stream their outcomes.

:func:`run_tasks` is the one executor of the project's batch work (``quadgs simulate --sweep``,
the analyzer's evaluation). It takes a plain top-level function and picklable tasks, and yields
one :class:`Outcome` per task as it finishes, in completion order:

- locally (``cluster=None``) on a process pool of ``processes`` workers (default: every core);
  the workers are started with ``spawn``, so a parent that runs threads (a zenoh session, a
  progress bar's monitor) cannot leave a forked child holding one of its locks;
- on a Dask distributed cluster (``cluster="tcp://host:8786"``, a running scheduler with its
  workers; the workers must be able to import the function's module).

A task that raises is run once more (``retries``, default 1); if it fails again its Outcome
carries the error text instead of a result. Nothing is dropped: every task yields exactly one
Outcome, and the caller decides what a failure means.
"""

from __future__ import annotations

import multiprocessing
import os
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from typing import Any

from quadgs.errors import QuadgsError


class ClusterError(QuadgsError, OSError):
    """The Dask scheduler named by ``--cluster`` cannot be reached or used."""


@dataclass(frozen=True)
class Outcome:
    """What became of one task.

    Attributes
    ----------
    index : int
        The task's position in the input.
    task : object
        The task itself.
    result : object or None
        What the function returned (None when it failed every attempt).
    error : str or None
        The last attempt's exception, ``"Type: message"``; None on success.
    attempts : int
        How many times the task ran (1, or 2 after a retry).
    wall_s : float
        Seconds the successful (or last) attempt took inside the worker [s].
    """

    index: int
    task: Any
    result: Any
    error: str | None
    attempts: int
    wall_s: float

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class _Attempt:
    result: Any
    error: str | None
    wall_s: float


def _attempt(fn: Callable[[Any], Any], task: Any) -> _Attempt:
    """Run one attempt in the worker; an exception comes back as text, not as a crash."""
    started = time.perf_counter()
    try:
        return _Attempt(fn(task), None, time.perf_counter() - started)
    except Exception as exc:  # a task's failure is data for the caller, whatever it is
        last = traceback.extract_tb(exc.__traceback__)[-1:]
        where = f" ({last[0].filename}:{last[0].lineno})" if last else ""
        error = f"{type(exc).__name__}: {exc}{where}"
        return _Attempt(None, error, time.perf_counter() - started)


def default_processes() -> int:
    """Worker processes for the local pool: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Iterable[Any],
    *,
    cluster: str | None = None,
    processes: int | None = None,
    retries: int = 1,
    progress: Callable[[Outcome], object] | None = None,
    connect_timeout_s: float = 10.0,
) -> Iterator[Outcome]:
    """Run ``fn(task)`` for every task; yield an :class:`Outcome` per task as each finishes.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled by reference to the workers).
    tasks : iterable
        Picklable arguments, one call each.
    cluster : str, optional
        A Dask scheduler address (``tcp://127.0.0.1:8786``); None runs a local process pool.
    processes : int, optional
        Local pool size (default :func:`default_processes`); ``1`` runs in this process, which
        is what a debugger or a profiler wants.
    retries : int
        Extra attempts for a task that raised (default 1).
    progress : callable, optional
        Called with each Outcome as it is yielded (e.g. to advance a progress bar).
    connect_timeout_s : float
        How long to wait for the Dask scheduler to answer [s].
    """
    items = list(tasks)
    if cluster is not None:
        outcomes = _run_dask(fn, items, cluster, retries, connect_timeout_s)
    elif (processes or default_processes()) <= 1 or len(items) <= 1:
        outcomes = _run_inline(fn, items, retries)
    else:
        outcomes = _run_pool(fn, items, processes or default_processes(), retries)
    for outcome in outcomes:
        if progress is not None:
            progress(outcome)
        yield outcome


def _run_inline(fn: Callable[[Any], Any], items: list[Any], retries: int) -> Iterator[Outcome]:
    for index, task in enumerate(items):
        for attempt in range(1, retries + 2):
            done = _attempt(fn, task)
            if done.error is None or attempt == retries + 1:
                yield Outcome(index, task, done.result, done.error, attempt, done.wall_s)
                break


def _run_pool(
    fn: Callable[[Any], Any], items: list[Any], processes: int, retries: int
) -> Iterator[Outcome]:
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=processes, mp_context=context) as pool:
        pending: dict[Future[_Attempt], tuple[int, int]] = {
            pool.submit(_attempt, fn, task): (index, 1) for index, task in enumerate(items)
        }
        while pending:
            finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                index, attempt = pending.pop(future)
                done = _future_attempt(future)
                if done.error is not None and attempt <= retries:
                    pending[pool.submit(_attempt, fn, items[index])] = (index, attempt + 1)
                    continue
                yield Outcome(index, items[index], done.result, done.error, attempt, done.wall_s)


def _future_attempt(future: Future[_Attempt]) -> _Attempt:
    """A worker that died (killed, out of memory) is a failed attempt, not a lost task."""
    try:
        return future.result()
    except Exception as exc:
        return _Attempt(None, f"{type(exc).__name__}: {exc} (the worker process failed)", 0.0)


def _run_dask(
    fn: Callable[[Any], Any], items: list[Any], address: str, retries: int, timeout_s: float
) -> Iterator[Outcome]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ClusterError(
            "--cluster needs dask.distributed: pip install 'quadgs[cluster]'"
        ) from exc
    try:
        client = Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise ClusterError(f"no Dask scheduler answers at {address}: {exc}") from exc
    with client:
        futures = {}
        for index, task in enumerate(items):
            future = client.submit(_attempt, fn, task, pure=False, key=f"quadgs-{index}-1")
            futures[future] = (index, 1)
        stream = as_completed(futures)
        for future in stream:
            index, attempt = futures.pop(future)
            done = _dask_attempt(future)
            if done.error is not None and attempt <= retries:
                again = client.submit(
                    _attempt, fn, items[index], pure=False, key=f"quadgs-{index}-{attempt + 1}"
                )
                futures[again] = (index, attempt + 1)
                stream.add(again)
                continue
            yield Outcome(index, items[index], done.result, done.error, attempt, done.wall_s)


def _dask_attempt(future: Any) -> _Attempt:
    """A worker lost by the cluster (the scheduler gives up on the key) is a failed attempt."""
    try:
        return future.result()
    except Exception as exc:
        return _Attempt(None, f"{type(exc).__name__}: {exc} (the Dask worker failed)", 0.0)
