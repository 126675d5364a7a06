"""The worker processes of a batch: one BLAS thread and a warm numba cache each, dying
with their parent, ended on a stop signal; and how many a machine gives."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import multiprocessing
import os
import shutil
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from hystctl.errors import ConfigError, OutputPathError, Stopped
from hystctl.io.files import atomic_path, make_dirs
from hystctl.runs.store import _note_to_stderr

#: Environment variable naming how local workers start: ``fork`` or ``spawn``.
START_METHOD_ENV = "HYSTCTL_START_METHOD"


def start_method() -> str:
    """How local worker processes start [-]: ``fork`` where the platform has it (a copy
    of this process: its imports and loaded kernels come with it, so a worker starts in
    milliseconds), else ``spawn`` (a fresh interpreter that imports the numerics again,
    seconds a worker); ``HYSTCTL_START_METHOD`` chooses."""
    methods = multiprocessing.get_all_start_methods()
    chosen = os.environ.get(START_METHOD_ENV, "").strip() or (
        "fork" if "fork" in methods else "spawn")
    if chosen not in ("fork", "spawn") or chosen not in methods:
        raise ConfigError(f"{START_METHOD_ENV}={chosen!r}: use "
                          f"{' or '.join(m for m in ('fork', 'spawn') if m in methods)}")
    return chosen


def init_worker(cache_root: str | None = None, counter: Any = None,
                parent: int | None = None, forked: bool = False) -> None:
    """Pin BLAS to one thread and give this worker its own numba cache directory; with
    ``parent`` (a local pool's process id), the worker dies with that process.

    The directory is ``<cache_root>/worker-<n>``, n the worker's slot (the pool's
    counter, or the Dask worker's name), so a later batch on the same machine finds
    its compiled kernels again; None keeps numba's default (shared) cache.  A
    ``forked`` worker has its parent's numba (its caches already located, its loaded
    kernels in memory) and its parent's signal handlers, which it sets back to the
    defaults a spawned worker has.
    """
    die_with_parent(parent)
    if forked:
        for sig in STOP_SIGNALS:
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGINT, signal.default_int_handler)
        cache_root = None
    if cache_root:
        slot: Any = os.getpid()
        if counter is not None:
            with counter.get_lock():
                slot = counter.value
                counter.value += 1
        else:
            try:
                from distributed import get_worker

                slot = get_worker().name
            except (ImportError, ValueError):
                pass
        cache = Path(cache_root) / f"worker-{slot}"
        make_dirs(cache)
        seed_numba_cache(cache)
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
    for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[name] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


def seed_numba_cache(cache: Path) -> int:
    """Copy the package's compiled kernels (``__pycache__/*.nbi|*.nbc``) into ``cache``
    where numba looks for them under ``NUMBA_CACHE_DIR``, so a worker's own cache
    starts warm; returns the files copied.

    numba keys a user cache directory by the source folder (``<name>_<sha1 of its
    path>``, ``numba.core.caching``) and each index by a hash of the source file, so a
    copy is used only while the source is the one it was compiled from.
    """
    package = Path(__file__).resolve().parents[1]  # hystctl/ (this is hystctl/runs/)
    copied = 0
    for pycache in package.rglob("__pycache__"):
        files = [f for f in pycache.iterdir() if f.suffix in (".nbi", ".nbc")]
        if not files:
            continue
        source = str(pycache.parent)
        target = cache / f"{pycache.parent.name}_{hashlib.sha1(source.encode()).hexdigest()}"
        make_dirs(target)
        for f in files:
            dest = target / f.name
            if dest.exists():
                continue
            try:
                with atomic_path(dest) as tmp:  # a partial copy never takes the name
                    shutil.copy2(f, tmp)
            except (OSError, OutputPathError):
                return copied  # a warm start only: the worker compiles what is missing
            copied += 1
    return copied


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity) [-]."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def capped_workers(workers: int, note: Callable[[str], None] | None = None) -> int:
    """``workers`` capped by :func:`available_cores` (more processes than cores only
    contend for them); a cap is noted in one line."""
    cores = available_cores()
    if workers <= cores:
        return workers
    (note or _note_to_stderr)(f"--workers {workers} capped at the {cores} core(s) this "
                              "machine gives the process")
    return cores


def _end_workers(pool: cf.ProcessPoolExecutor) -> None:
    """Terminate (then kill) every worker process of ``pool`` and wait for them.

    ``ProcessPoolExecutor`` (before Python 3.14) has no public way to stop running
    work: its shutdown waits for the running tasks, which could be minutes.  Its
    workers are this process's children (``multiprocessing.active_children``; a batch
    starts no other), so they are ended directly."""
    procs = multiprocessing.active_children()
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(2.0)
        if proc.is_alive():
            proc.kill()
            proc.join(2.0)
    # The pool's manager thread is joined too (bounded: its workers are dead, so it
    # only marks the futures and closes its pipes).  Left running, it races with the
    # interpreter's exit hook for pools (CPython 3.11 ``_python_exit``), which writes to
    # the thread's wake-up pipe while the thread closes it: "Exception ignored ... OSError:
    # [Errno 9] Bad file descriptor" after the batch's one-line stop message.
    # ``shutdown(wait=False)`` forgets the thread, so it is taken first.
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    if manager is not None:
        manager.join(5.0)


#: Signals that stop a batch cleanly (SIGINT already raises KeyboardInterrupt).
STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


def _raise_stopped(signum: int, frame: Any) -> None:
    raise Stopped(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Stopped` (main thread only;
    elsewhere the block changes nothing), so the batch's cleanup runs."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {sig: signal.signal(sig, _raise_stopped) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def die_with_parent(parent: int | None) -> None:
    """Have the kernel SIGKILL this process when its parent dies (Linux
    ``PR_SET_PDEATHSIG``); exit at once if ``parent`` is already gone."""
    if parent is None or not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1 = PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGKILL)
