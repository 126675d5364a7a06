"""The run engine's loop (:func:`run_batch`): skip what the store holds, run the rest in
this process, a local process pool or a Dask cluster, store each record as it completes."""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any

from hystctl.errors import BatchError
from hystctl.runs.store import Store
from hystctl.runs.task import DONE, Task, run_one
from hystctl.runs.workers import (
    _end_workers,
    capped_workers,
    init_worker,
    start_method,
    stop_on_signals,
)


@dataclass
class BatchOutcome:
    """What a batch did: the records in task order, and how many it computed."""

    records: list[dict[str, Any]]
    computed: int
    reused: int

    @property
    def failed(self) -> int:
        return sum(r["status"] != DONE for r in self.records)


class _Plan:
    """The bookkeeping of one batch: which tasks the store already holds, which stand
    for another task with the same key, and every record by task index."""

    def __init__(self, store: Store, advance: Callable[[int], None]) -> None:
        self.store, self.advance = store, advance
        self.tasks: list[Task] = []
        self.records: dict[int, dict[str, Any]] = {}
        self.same: dict[str, list[int]] = {}  # key -> the tasks it stands for
        self.computed = 0

    def pending(self, tasks: Iterable[Task]) -> Iterator[tuple[int, Task]]:
        """(index, task) of each task to compute, as ``tasks`` yields them: a task the
        store holds, or a repeat of one already pending, is not computed again."""
        for task in tasks:
            i = len(self.tasks)
            self.tasks.append(task)
            key = task.key
            record = self.store.done(key)
            if record is not None:
                self.records[i] = record
                self.advance(1)
            elif key in self.same:
                self.same[key].append(i)
                first = self.same[key][0]
                if first in self.records:  # its run already completed
                    self.records[i] = self.records[first]
                    self.advance(1)
            else:
                self.same[key] = [i]
                self.computed += 1
                yield i, task

    def done(self, i: int, record: dict[str, Any]) -> None:
        """Store the record of task ``i`` and give it to every task it stands for."""
        task = self.tasks[i]
        self.store.put(task, record)
        for j in self.same[task.key]:
            self.records[j] = record
        self.advance(len(self.same[task.key]))

    def outcome(self) -> BatchOutcome:
        n = len(self.tasks)
        return BatchOutcome([self.records[i] for i in range(n)], self.computed,
                            n - self.computed)


def run_batch(tasks: Iterable[Task], store: Store, *, workers: int = 1,
              scheduler: str | None = None, numba_cache: str | None = None,
              progress: Callable[[int], None] | None = None) -> BatchOutcome:
    """Run every task whose record is missing; return all records in task order.

    Tasks with the same key (the same run asked for twice) are run once.  ``tasks``
    may be a generator: each task is submitted as soon as it is made, so the local
    pool starts its workers while the rest of the batch is still being prepared.

    ``workers`` local processes (1: in this process), or the Dask distributed cluster
    at ``scheduler``.  Each record is stored as soon as its run completes, so a batch
    killed halfway keeps what it finished.
    """
    plan = _Plan(store, progress or (lambda n: None))
    # a SIGTERM or SIGHUP while the tasks are still being made stops the batch as one
    # during the runs does (:class:`Stopped`), not by the signal's default action
    with stop_on_signals():
        for i, record in _execute(plan.pending(tasks), workers, scheduler, numba_cache):
            plan.done(i, record)
    return plan.outcome()


def _execute(pending: Iterator[tuple[int, Task]], workers: int, scheduler: str | None,
             numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    """(index, record) of each pending task, in completion order."""
    first = next(pending, None)
    if first is None:
        return
    todo = itertools.chain([first], pending)
    if scheduler or workers <= 1:
        todo = list(todo)  # every task made (and its config checked) before any run
    if scheduler:
        yield from _on_dask(todo, scheduler, numba_cache)
    elif workers <= 1:
        from hystctl.runtime import pinned_threads

        with pinned_threads(1):  # one BLAS thread, as on every worker
            for i, task in todo:
                yield i, run_one(task)
    else:  # streamed: the workers start while the rest of the tasks are made
        yield from _on_local_pool(todo, capped_workers(workers), numba_cache)


def _on_local_pool(todo: Iterable[tuple[int, Task]], workers: int,
                   numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    """The local process pool.  The workers die with this process: each asks the kernel
    for SIGKILL when its parent dies (:func:`die_with_parent`, which covers a SIGKILL of
    the parent), and SIGTERM or SIGHUP of the parent stops the batch (:class:`Stopped`),
    whose cleanup ends every worker before the signal's exit; so does SIGINT.

    The workers start as :func:`start_method` says: forked (copies of this process,
    all started at the first run) or spawned (one per submitted run while none is
    idle, up to ``workers``)."""
    method = start_method()
    ctx = multiprocessing.get_context(method)
    counter = ctx.Value("i", 0)
    pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=init_worker,
                                  initargs=(numba_cache, counter, os.getpid(),
                                            method == "fork"))
    try:  # SIGTERM / SIGHUP raise Stopped here: run_batch's stop_on_signals
        futures = {pool.submit(run_one, task): i for i, task in todo}
        for fut in cf.as_completed(futures):
            yield futures[fut], fut.result()
    except cf.process.BrokenProcessPool:
        _end_workers(pool)
        raise BatchError("a batch worker process died (killed, out of memory or over a "
                         "file-size limit); the runs it finished are kept in the store: "
                         "rerun the same command to compute the rest") from None
    except BaseException:
        _end_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _on_dask(todo: Iterable[tuple[int, Task]], scheduler: str,
             numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    from distributed import Client, as_completed

    with Client(scheduler, timeout="30s") as client:
        client.run(init_worker, numba_cache)
        futures = {client.submit(run_one, task, key=f"hystctl-{task.key}", pure=False): i
                   for i, task in todo}
        for fut in as_completed(list(futures)):
            yield futures[fut], fut.result()
