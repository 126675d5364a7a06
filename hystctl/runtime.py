"""Pinned numerics: BLAS/OpenMP thread counts and what the run's arithmetic ran on.

Different thread counts split a BLAS reduction differently, so the last digits of a
result depend on them; oversubscribed threads on a loaded machine also make a small
dense solve many times slower.  Every ``hystctl`` command therefore runs inside
:func:`pinned_threads` (one thread unless ``--threads`` or ``HYSTCTL_THREADS`` says
otherwise), and every result stores :func:`numerics_provenance`: the thread count,
each BLAS library's vendor, kernel and version, and the numpy / scipy versions.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol

from hystctl.errors import ConfigError

THREADS_ENV = "HYSTCTL_THREADS"
"""Environment variable holding the default thread count of every command [-]."""

DEFAULT_THREADS = 1
"""Threads per BLAS/OpenMP pool when neither ``--threads`` nor the variable is set [-]."""

THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
"""Set for the duration of :func:`pinned_threads`, so worker processes inherit the count."""

_pinned: int | None = None

MAX_EVALUATION_THREADS = 8
"""Most threads :func:`evaluation_threads` gives [-]."""

_evaluations: int | None = None


def evaluation_threads() -> int:
    """Threads that evaluate independent model runs at once (a finite-difference
    Jacobian's columns) [-].

    The runs are independent and each is computed by one thread from the same inputs,
    so the results are the same, digit for digit, for any count; only the wall time
    changes.  The count of an enclosing :func:`evaluations_limited`, else that of
    :func:`pinned_threads` (``--threads N``, ``HYSTCTL_THREADS``; at most the cores this
    process may use and :data:`MAX_EVALUATION_THREADS`), else 1: as for BLAS, a
    command uses one core unless told otherwise, so parallel workers (a batch, a sweep,
    pytest-xdist) never oversubscribe the machine.
    """
    if _evaluations is not None:
        return _evaluations
    if _pinned is None:
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(_pinned, cores, MAX_EVALUATION_THREADS))


@contextlib.contextmanager
def evaluations_limited(threads: int = 1) -> Iterator[int]:
    """Evaluate model runs on at most ``threads`` threads inside the block
    (:func:`evaluation_threads`).

    Examples
    --------
    >>> from hystctl.runtime import evaluation_threads, evaluations_limited
    >>> with evaluations_limited(1):
    ...     evaluation_threads()
    1
    """
    global _evaluations
    previous = _evaluations
    _evaluations = max(1, int(threads))
    try:
        yield _evaluations
    finally:
        _evaluations = previous


def requested_threads(value: str | int | None = None) -> int:
    """The thread count from ``value``, else ``HYSTCTL_THREADS``, else 1.

    Raises a one-line :class:`ConfigError` naming the source for anything but a
    positive integer.
    """
    source = "--threads"
    if value is None:
        value, source = os.environ.get(THREADS_ENV), THREADS_ENV
    if value is None or value == "":
        return DEFAULT_THREADS
    try:
        n = int(str(value).strip())
    except ValueError:
        n = 0
    if n < 1 or n > 4096:
        text = str(value)[:40]
        raise ConfigError(f"{source} = {text!r} must be a positive integer number of "
                          "threads, e.g. 1 (the default) or the number of cores")
    return n


@contextlib.contextmanager
def pinned_threads(threads: int = DEFAULT_THREADS) -> Iterator[int]:
    """Limit every BLAS and OpenMP pool to ``threads`` for the duration of the block.

    The loaded pools are limited through threadpoolctl; the environment variables of
    :data:`THREAD_VARIABLES` are set too (and restored afterwards), so that processes
    started inside the block (batch workers) start with the same count.  Every command
    runs inside it (one thread unless ``--threads N`` or ``HYSTCTL_THREADS``).

    Parameters
    ----------
    threads : int
        Threads of every pool inside the block [-].

    Yields
    ------
    int
        ``threads``.

    Examples
    --------
    >>> from hystctl import SynthConfig, pinned_threads, run_synth
    >>> with pinned_threads(1):  # as `hystctl synth` runs
    ...     result = run_synth(SynthConfig(), "h2", "ii")
    >>> result.analysis.stable
    True
    """
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS, so the limit reaches it too)
    from threadpoolctl import threadpool_limits

    global _pinned
    previous = _pinned
    saved = {k: os.environ.get(k) for k in THREAD_VARIABLES}
    os.environ.update({k: str(int(threads)) for k in THREAD_VARIABLES})
    try:
        with threadpool_limits(limits=int(threads)):
            _pinned = int(threads)
            yield int(threads)
    finally:
        _pinned = previous
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def numerics_provenance() -> dict[str, Any]:
    """Flat attributes describing the arithmetic: threads, BLAS libraries, versions.

    ``threads_requested`` is the pinned count (-1 when the code runs outside
    :func:`pinned_threads`, e.g. as a library); ``blas`` lists each loaded BLAS as
    ``vendor version kernel threads``, sorted (the load order varies).
    """
    import numpy as np
    import scipy
    from threadpoolctl import threadpool_info

    pools = threadpool_info()
    blas_pools = [p for p in pools if p.get("user_api") == "blas"]
    blas = sorted(f"{p.get('internal_api', '?')} {p.get('version', '?')} "
                  f"{p.get('architecture', '?')} threads={p.get('num_threads', '?')}"
                  for p in blas_pools)  # sorted: the load order varies from run to run
    openmp = [int(p.get("num_threads", -1)) for p in pools if p.get("user_api") == "openmp"]
    return {
        "threads_requested": -1 if _pinned is None else _pinned,
        "blas": "; ".join(blas) or "none found",
        "blas_threads": max((int(p.get("num_threads", -1)) for p in blas_pools), default=-1),
        "openmp_threads": max(openmp, default=-1),
        "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE", ""),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }


# -- the run contract: one Runner type and one failure policy ----------------------------
class Job(Protocol):
    """One pure run: a picklable value whose :meth:`execute` returns plain JSON data.

    A study run (:class:`hystctl.experiments.study.StudyRun`), a design of ``study
    robust`` (:class:`hystctl.experiments.study.DesignRun`) and a set of the diagnosis
    sweep (:class:`hystctl.diagnosis.sweep.SweepSet`) are jobs.
    """

    def execute(self) -> dict[str, Any]: ...


#: Runs jobs and returns one plain-data summary per job, in job order; a job that raised
#: comes back as ``{"error": "Type: message"}`` (:func:`failure`), never as an exception.
#: :func:`in_process` runs them here; the run engine (:mod:`hystctl.runs`) runs the same
#: jobs on local worker processes or a Dask cluster, content-addressed, with the same
#: summaries.  The one runner type of every study, the weight search and the sweep.
Runner = Callable[[Sequence[Job]], list[dict]]


def failure(exc: BaseException) -> str:
    """The one-line record of a failed run: ``"Type: first line of the message"``."""
    return f"{type(exc).__name__}: {exc}".splitlines()[0]


def guarded(job: Job) -> dict[str, Any]:
    """``job.execute()``, or ``{"error": ...}`` if it raised an :class:`Exception`: the one
    failure policy (a failed run is recorded and the batch goes on; an interrupt or a
    stop signal is not an ``Exception`` and still stops it)."""
    try:
        return job.execute()
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the batch goes on
        return {"error": failure(exc)}


def in_process(progress: Callable[[int], None] | None = None, threads: int | None = None
               ) -> Runner:
    """The :data:`Runner` that runs the jobs here, one after another (:func:`guarded`),
    calling ``progress(1)`` after each; with ``threads``, inside :func:`pinned_threads`."""
    def run(jobs: Sequence[Job]) -> list[dict]:
        out = []
        with pinned_threads(threads) if threads else contextlib.nullcontext():
            for job in jobs:
                out.append(guarded(job))
                if progress is not None:
                    progress(1)
        return out
    return run
