"""The run engine's loop (:func:`run_batch`): skip what the store holds, run the rest in
this process, a local process pool or a Dask cluster, store each record as it completes."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from hystctl.errors import BatchError
from hystctl.runs.store import Store
from hystctl.runs.task import DONE, Task, run_one
from hystctl.runs.workers import _end_workers, capped_workers, init_worker, stop_on_signals


@dataclass
class BatchOutcome:
    """What a batch did: the records in task order, and how many it computed."""

    records: list[dict[str, Any]]
    computed: int
    reused: int

    @property
    def failed(self) -> int:
        return sum(r["status"] != DONE for r in self.records)


def run_batch(tasks: list[Task], store: Store, *, workers: int = 1,
              scheduler: str | None = None, numba_cache: str | None = None,
              progress: Callable[[int], None] | None = None) -> BatchOutcome:
    """Run every task whose record is missing; return all records in task order.

    Tasks with the same key (the same run asked for twice) are run once.

    ``workers`` local processes (1: in this process), or the Dask distributed cluster
    at ``scheduler``.  Each record is stored as soon as its run completes, so a batch
    killed halfway keeps what it finished.
    """
    advance = progress or (lambda n: None)
    records: dict[int, dict[str, Any]] = {}
    todo: list[int] = []
    same: dict[str, list[int]] = {}  # key -> the tasks it stands for (one run each key)
    for i, task in enumerate(tasks):
        record = store.done(task.key)
        if record is not None:
            records[i] = record
            advance(1)
        elif task.key in same:
            same[task.key].append(i)
        else:
            same[task.key] = [i]
            todo.append(i)
    for i, record in _execute(tasks, todo, workers, scheduler, numba_cache):
        store.put(tasks[i], record)
        for j in same[tasks[i].key]:
            records[j] = record
        advance(len(same[tasks[i].key]))
    return BatchOutcome([records[i] for i in range(len(tasks))], len(todo),
                        len(tasks) - len(todo))


def _execute(tasks: list[Task], todo: list[int], workers: int, scheduler: str | None,
             numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    """(index, record) of each task in ``todo``, in completion order."""
    if not todo:
        return
    if scheduler:
        yield from _on_dask(tasks, todo, scheduler, numba_cache)
    elif workers <= 1:
        from hystctl.runtime import pinned_threads

        with pinned_threads(1):  # one BLAS thread, as on every worker
            for i in todo:
                yield i, run_one(tasks[i])
    else:
        yield from _on_local_pool(tasks, todo, min(capped_workers(workers), len(todo)),
                                  numba_cache)


def _on_local_pool(tasks: list[Task], todo: list[int], workers: int,
                   numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    """The local process pool.  The workers die with this process: each asks the kernel
    for SIGKILL when its parent dies (:func:`die_with_parent`, which covers a SIGKILL of
    the parent), and SIGTERM or SIGHUP of the parent stops the batch (:class:`Stopped`),
    whose cleanup ends every worker before the signal's exit; so does SIGINT."""
    ctx = multiprocessing.get_context("spawn")
    counter = ctx.Value("i", 0)
    pool = cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=init_worker,
                                  initargs=(numba_cache, counter, os.getpid()))
    try:
        with stop_on_signals():
            futures = {pool.submit(run_one, tasks[i]): i for i in todo}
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


def _on_dask(tasks: list[Task], todo: list[int], scheduler: str,
             numba_cache: str | None) -> Iterable[tuple[int, dict[str, Any]]]:
    from distributed import Client, as_completed

    with Client(scheduler, timeout="30s") as client:
        client.run(init_worker, numba_cache)
        futures = {client.submit(run_one, tasks[i], key=f"hystctl-{tasks[i].key}",
                                 pure=False): i for i in todo}
        for fut in as_completed(list(futures)):
            yield futures[fut], fut.result()
