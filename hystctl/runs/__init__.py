"""The run engine of every batch: pure runs of (command, config, seed), content-addressed.

Layer: orchestration above :mod:`hystctl.experiments` (it runs the experiments' jobs)
and beside the file edges of :mod:`hystctl.io` (config, data, files); numerics and
experiments never import it (``tests/test_layers.py``).  What they share with it is the
run contract of :mod:`hystctl.runtime`: the one :data:`~hystctl.runtime.Runner` type,
the one failure policy (:func:`~hystctl.runtime.guarded`: a run that raises an
``Exception`` is recorded as ``{"error": "Type: message"}`` and the batch goes on) and
the in-process runner (:func:`~hystctl.runtime.in_process`).  :func:`engine_runner` is
the same contract on the engine: the study runs, the weight search's designs and the
diagnosis sweep's sets all run through it, and give the same summaries.

A :class:`Task` is one run: a batchable command (``simulate``, ``synth`` or ``fit``), its
positional choices (the case, the controller kind), its full config as a plain mapping,
the seed, and for ``simulate`` the controller's matrices.  :func:`execute` is a pure
function of the task: it rebuilds the config dataclass, runs the orchestration, and
returns the command's own JSON summary (what ``hystctl <command> --json`` prints).

Content-addressed results.  Each task's key is the SHA-256 of its canonical JSON (the
command, the choices, the config, the seed, the controller, the package version and the
digest of the package's source, :func:`package_digest`).
:class:`Store` keeps one JSON record per key (``<dir>/<key[:2]>/<key>.json``, written
to a temporary file and renamed), so a repeated or resumed batch skips every run whose
record exists, parses and holds the same key with ``status: done``; a batch killed
halfway and started again computes only what is missing and ends with the same table.
A run that raises is recorded with its error (``status: failed``) and the batch goes
on; a failed run is tried again by the next batch.

Executors.  :func:`run_batch` submits the runs to local worker processes
(``workers``; 1 runs them in this process) or, with ``scheduler``, to a Dask distributed
cluster (``distributed.Client(scheduler)``).  Each worker process pins BLAS to one
thread (threadpoolctl) and gets its own numba cache directory before the numerics are
imported.  Progress is reported per completed future.  The records are the same
whichever executor ran them: every run is a pure function of its task.

Modules: :mod:`.task` (the task, its key, :func:`execute`), :mod:`.store` (the
records), :mod:`.engine` (:func:`run_batch` and its executors), :mod:`.workers` (the
worker processes) and :mod:`.runners` (what the studies and the diagnosis sweep are
handed); every name of ``__all__`` is importable from here.
"""


from __future__ import annotations

from hystctl.runs.engine import BatchOutcome, run_batch
from hystctl.runs.runners import (
    design_runner,
    design_task,
    diagnosis_runner,
    diagnosis_task,
    engine_runner,
    simulate_runner,
    study_task,
    summaries,
)
from hystctl.runs.store import RECORD_MAX_BYTES, RECORD_SHAPE, Store, record_digest
from hystctl.runs.task import (
    BATCHABLE,
    DONE,
    FAILED,
    TIMING_KEYS,
    Task,
    controller_record,
    execute,
    file_hashes,
    package_digest,
    results_of,
    run_one,
)
from hystctl.runs.workers import (
    START_METHOD_ENV,
    STOP_SIGNALS,
    available_cores,
    capped_workers,
    die_with_parent,
    init_worker,
    seed_numba_cache,
    start_method,
    stop_on_signals,
)
from hystctl.runtime import Job, Runner, failure, guarded, in_process

__all__ = [
    "BATCHABLE",
    "BatchOutcome",
    "DONE",
    "FAILED",
    "Job",
    "RECORD_MAX_BYTES",
    "RECORD_SHAPE",
    "Runner",
    "START_METHOD_ENV",
    "STOP_SIGNALS",
    "Store",
    "TIMING_KEYS",
    "Task",
    "available_cores",
    "capped_workers",
    "controller_record",
    "design_runner",
    "design_task",
    "diagnosis_runner",
    "diagnosis_task",
    "die_with_parent",
    "engine_runner",
    "execute",
    "failure",
    "file_hashes",
    "guarded",
    "in_process",
    "init_worker",
    "package_digest",
    "record_digest",
    "results_of",
    "run_batch",
    "run_one",
    "seed_numba_cache",
    "simulate_runner",
    "start_method",
    "stop_on_signals",
    "study_task",
    "summaries",
]
