"""Batch scaling of the run engine (hystctl.runs) on a realistic batch: the 200-draw
mismatch study (case ii, the H2 design of configs/synth.yaml, the 3 s horizon of
configs/study.yaml: 201 closed loops), at 1 worker (in this process) and 2 workers.

Headline: ``batch_speedup_2_vs_1``, the ratio of the two wall times in the same process
(each into a fresh store, the 2-worker time including starting its pool: spawn,
imports, numba cache loads, as a user's batch pays it; the 1-worker run follows a
2-draw warm-up, so both start with the kernels compiled on disk).  The rows of the two
runs must be the same (:func:`hystctl.runs.results_of`), else the bench fails.

Beside it, where the time goes, each measured on its own (they depend on the machine's
load less than the ratio does):

* ``batch_run_s``: one draw's closed loop, in this process;
* ``batch_cpu_s_1_worker``, ``batch_cpu_s_2_workers``: the CPU seconds of each (this
  process and its workers): what the second worker costs beyond the work, whatever
  the load;
* ``batch_pool_start_s``: a 2-task batch of trivial runs on 2 workers, started as
  :func:`hystctl.runs.start_method` says (``batch_start_method``; fork on Linux), and
  ``batch_pool_start_spawn_s`` the same with spawned workers (imports, numba cache
  seeding and loads in each);
* ``batch_first_run_extra_s``: a fresh process's first draw minus its second (the lazy
  imports and numba cache loads a worker pays once);
* ``batch_prepare_ms``, ``batch_key_ms``, ``batch_pickle_ms``, ``batch_parse_ms``: per
  task, the parent's task of a run (config mapping, resource check, controller record),
  its content key, pickling it and the worker's config parse;
* ``batch_load_1min``: the 1-minute load average over the bench (2 cores: above 2, the
  ratio is depressed by other work on the machine).

``HYSTCTL_BENCH_DRAWS`` (default 200) and ``HYSTCTL_BENCH_REPEATS`` (default 3) size it:
the ratio is the median over that many interleaved pairs of runs (one pair measured
1.78 and, on the same quiet machine, 2.27).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hystctl.experiments import study as st
from hystctl.experiments.simulate import SimulateConfig
from hystctl.experiments.synth import SynthConfig, run_synth
from hystctl.io.config import from_mapping, load_config
from hystctl.runs import (
    START_METHOD_ENV,
    Store,
    engine_runner,
    results_of,
    run_batch,
    start_method,
    study_task,
)

ROOT = Path(__file__).resolve().parents[1]
DRAWS = int(os.environ.get("HYSTCTL_BENCH_DRAWS", "200"))
REPEATS = int(os.environ.get("HYSTCTL_BENCH_REPEATS", "3"))
TRIVIAL = {"reference": {"ramp_start": 0.001, "ramp_end": 0.002, "milling_start": 0.003,
                         "end_time": 0.01, "stroke_frequency": 200.0},
           "quadrature": {"coercive_points": 8, "interaction_points": 8},
           "checks": {"halved_step": False, "no_tone": False, "settled": False,
                      "ensemble": "never"}}

#: A fresh process: its first draw and its second [s] (the script is this module's own).
FIRST_RUN = """
import sys, time
from bench.bench_batch import _setup
cfg, sim, ctrl, jobs = _setup(3)
t = time.perf_counter(); jobs[1].execute(); first = time.perf_counter() - t
t = time.perf_counter(); jobs[2].execute(); second = time.perf_counter() - t
print(first, second)
"""


def _setup(draws: int = DRAWS) -> tuple:
    """(study config, loop, controller, the study's runs) of the mismatch study."""
    cfg = load_config(st.StudyConfig, ROOT / "configs/study.yaml")
    cfg = dataclasses.replace(cfg, mismatch=dataclasses.replace(cfg.mismatch, draws=draws))
    sim = load_config(SimulateConfig, ROOT / cfg.simulate_config)
    ctrl = run_synth(load_config(SynthConfig, ROOT / "configs/synth.yaml"), "h2",
                     "ii").synthesis.controller
    jobs: list = []

    def capture(runs: list) -> list[dict]:
        jobs.extend(runs)
        return [{"max_error_um": 0.0, "meets_tolerance": True}] * len(runs)

    st.run_mismatch(cfg, sim, ctrl, runner=capture)
    return cfg, sim, ctrl, jobs


def _cpu() -> float:
    """CPU seconds of this process and its finished children [s]."""
    return sum(resource.getrusage(w).ru_utime + resource.getrusage(w).ru_stime
               for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))


def _study(cfg, sim, ctrl, workers: int) -> tuple[float, float, list[dict]]:
    """Wall time, CPU time and rows of the study into a fresh store on ``workers``."""
    with tempfile.TemporaryDirectory() as tmp:
        runner = engine_runner(Store(Path(tmp) / "store"), workers=workers,
                               numba_cache=str(Path(tmp) / "numba-cache"))
        c0, t0 = _cpu(), time.perf_counter()
        result = st.run_mismatch(cfg, sim, ctrl, runner=runner)
        return time.perf_counter() - t0, _cpu() - c0, result.rows


def _pool_start(jobs: list, method: str | None = None) -> float:
    """Wall time of a 2-task batch of trivial runs on 2 workers started by ``method``."""
    trivial = [dataclasses.replace(j, config=from_mapping(SimulateConfig, TRIVIAL))
               for j in jobs[:2]]
    tasks = [study_task(j, i) for i, j in enumerate(trivial)]
    before = os.environ.get(START_METHOD_ENV)
    if method:
        os.environ[START_METHOD_ENV] = method
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            run_batch(tasks, Store(Path(tmp)), workers=2, numba_cache=str(Path(tmp) / "nc"))
            return time.perf_counter() - t0
    finally:
        if before is None:
            os.environ.pop(START_METHOD_ENV, None)
        else:
            os.environ[START_METHOD_ENV] = before


def _per_task_ms(jobs: list) -> dict[str, float]:
    n = len(jobs)
    t0 = time.perf_counter()
    tasks = [study_task(j, i) for i, j in enumerate(jobs)]
    t1 = time.perf_counter()
    for t in tasks:
        _ = t.key
    t2 = time.perf_counter()
    blobs = [pickle.dumps(t) for t in tasks]
    t3 = time.perf_counter()
    for t in tasks:
        from_mapping(SimulateConfig, t.config, "<bench>")
    t4 = time.perf_counter()
    return {"batch_prepare_ms": (t1 - t0) / n * 1e3, "batch_key_ms": (t2 - t1) / n * 1e3,
            "batch_pickle_ms": (t3 - t2) / n * 1e3, "batch_task_bytes": len(blobs[0]),
            "batch_parse_ms": (t4 - t3) / n * 1e3}


def _first_run_extra() -> float:
    out = subprocess.run([sys.executable, "-c", FIRST_RUN], cwd=ROOT, check=True,
                         capture_output=True, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}).stdout.split()
    return float(out[-2]) - float(out[-1])


def run() -> dict:
    load0 = os.getloadavg()[0]
    cfg, sim, ctrl, jobs = _setup()
    small = dataclasses.replace(cfg, mismatch=dataclasses.replace(cfg.mismatch, draws=2))
    _study(small, sim, ctrl, 1)  # warm-up: the kernels compiled, caches on disk
    t0 = time.perf_counter()
    jobs[1].execute()
    one_run = time.perf_counter() - t0
    one, two, cpu1, cpu2 = [], [], [], []
    for _ in range(REPEATS):
        t1, c1, rows1 = _study(cfg, sim, ctrl, 1)
        t2, c2, rows2 = _study(cfg, sim, ctrl, 2)
        assert [results_of(r) for r in rows1] == [results_of(r) for r in rows2], \
            "1 and 2 workers gave different rows"
        one.append(t1)
        two.append(t2)
        cpu1.append(c1)
        cpu2.append(c2)
    out = {
        "batch_runs": len(jobs),
        "batch_study_s_1_worker": statistics.median(one),
        "batch_study_s_2_workers": statistics.median(two),
        "batch_speedup_2_vs_1": statistics.median(a / b for a, b in zip(one, two, strict=True)),
        "batch_cpu_s_1_worker": statistics.median(cpu1),
        "batch_cpu_s_2_workers": statistics.median(cpu2),
        "batch_start_method": start_method(),
        "batch_run_s": one_run,
        "batch_pool_start_s": _pool_start(jobs),
        "batch_pool_start_spawn_s": _pool_start(jobs, "spawn"),
        "batch_first_run_extra_s": _first_run_extra(),
        **_per_task_ms(jobs),
    }
    out["batch_load_1min"] = (load0 + os.getloadavg()[0]) / 2
    return out
