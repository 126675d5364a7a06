"""Speed of ``diagnose`` on a generated 7-file, ~9,500-sample data set (aim: 60 s).

Two sets: sensor_delay hidden (a fast refit) and thermal_relaxation hidden (the
slowest candidate: the thermal kernel (5)-(6) is evaluated for all relays each
sample; the slowest kind of sweep set, whose seconds are reported as
``diagnose_slowest_set_seconds``).  Both include every file held out in turn (the
decision rule).  Ratios are against one forward evaluation of the base model.  The
thermal set is diagnosed twice: in-process, and written to CSV files, read back
(in the sorted order ``hystctl diagnose DIR`` reads them) and diagnosed again;
``diagnose_thermal_same_from_files`` says whether both name the same cause.  The
thermal set is also diagnosed with its model runs on two threads (``--threads 2``,
:func:`hystctl.runtime.evaluation_threads`): ``diagnose_thermal_2_threads_seconds``,
the ratio to one thread, and whether the verdicts agree to the last digit.

The slowest set of the diagnosis sweep (:data:`SLOWEST_SWEEP_SET`: a Bouc-Wen creep set,
whose creep refits keep most relays thermally active at every sample) is diagnosed on
two threads, as ``hystctl diagnose --threads 2`` on 2 cores would:
``diagnose_slowest_sweep_set_seconds`` and its ratio to one forward evaluation of the
base model over that set.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

from hystctl.diagnosis.engine import diagnose
from hystctl.diagnosis.synthetic import SyntheticSpec, generate
from hystctl.io.data import read_dataset, write_experiment
from hystctl.models.extensions import quasi_static
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings
from hystctl.runtime import evaluations_limited

SLOWEST_SWEEP_SET = ("bw", "thermal_relaxation", 1)
"""(generator, hidden effect, index) of the slowest set of ``hystctl sweep diagnosis``
(:func:`hystctl.diagnosis.sweep.effect_spec`; seed 1001), measured on the full sweep."""


def _one_forward_evaluation(experiments) -> float:
    """Seconds of one forward evaluation of the base model over ``experiments``: the
    reference of the ratios [s]: the fastest of five runs, after one that loads the
    compiled kernels (the first run of a fresh process loads them from numba's cache,
    about 20 times one run, and made the ratio depend on what ran before it)."""
    model = quasi_static(TERFENOL_D, QuadratureSettings(64, 64, 8, 4.0))
    best = math.inf
    for k in range(6):
        t0 = time.perf_counter()
        for e in experiments:
            model.magnetization(e.field, e.time)
        if k:
            best = min(best, time.perf_counter() - t0)
    return best


def _slowest_sweep_set() -> dict:
    """Seconds of :data:`SLOWEST_SWEEP_SET` on 2 threads, and over one forward evaluation."""
    from hystctl.diagnosis import sweep

    g, effect, k = SLOWEST_SWEEP_SET
    exps = sweep.dataset(g, sweep.synthetic_spec(sweep.effect_spec(effect, k, generator=g))
                         ).experiments
    ref = _one_forward_evaluation(exps)
    t0 = time.perf_counter()
    with evaluations_limited(2):
        r = diagnose(exps)
    wall = time.perf_counter() - t0
    return {"diagnose_slowest_sweep_set": f"{g} {effect} {k}",
            "diagnose_slowest_sweep_set_seconds": wall,
            "diagnose_slowest_sweep_set_over_one_forward_evaluation": wall / max(ref, 1e-9),
            "diagnose_slowest_sweep_set_under_60_s": wall < 60.0,
            "diagnose_slowest_sweep_set_cause": r.cause}


def run() -> dict:
    ds = generate(SyntheticSpec(effect="sensor_delay", seed=1))
    n = sum(len(e) for e in ds.experiments)
    ref = _one_forward_evaluation(ds.experiments)
    t0 = time.perf_counter()
    r = diagnose(ds.experiments)
    wall = time.perf_counter() - t0
    th = generate(SyntheticSpec(effect="thermal_relaxation", seed=1))
    t0 = time.perf_counter()
    with evaluations_limited(1):
        rt = diagnose(th.experiments)
    wall_t = time.perf_counter() - t0
    t0 = time.perf_counter()
    with evaluations_limited(2):
        rt2 = diagnose(th.experiments)
    wall_t2 = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        for e in th.experiments:
            write_experiment(Path(tmp) / f"{e.name}.csv", e)
        from_files = diagnose(read_dataset(tmp)).cause
    return {"diagnose_samples": n, "diagnose_files": len(ds.experiments),
            "diagnose_seconds": wall, "diagnose_under_2_minutes": wall < 120.0,
            "diagnose_over_one_forward_evaluation": wall / max(ref, 1e-9),
            "diagnose_cause_found": r.cause,
            "diagnose_thermal_seconds": wall_t,
            "diagnose_thermal_under_2_minutes": wall_t < 120.0,
            "diagnose_thermal_over_one_forward_evaluation": wall_t / max(ref, 1e-9),
            "diagnose_thermal_2_threads_seconds": wall_t2,
            "diagnose_thermal_2_threads_over_1_thread": wall_t2 / max(wall_t, 1e-9),
            "diagnose_thermal_2_threads_same_verdicts": rt2.verdicts() == rt.verdicts(),
            "diagnose_slowest_set_seconds": max(wall, wall_t),
            "diagnose_slowest_set_2_threads_seconds": max(wall, wall_t2),
            "diagnose_slowest_set_under_60_s": max(wall, wall_t) < 60.0,
            "diagnose_thermal_cause_found": rt.cause,
            "diagnose_thermal_cause_from_files": from_files,
            "diagnose_thermal_same_from_files": from_files == rt.cause,
            **_slowest_sweep_set()}
