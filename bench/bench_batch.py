"""Batch throughput of the run engine (hystctl.runs): 1 against 2 local workers.

The same sweep (the Section 4 case ii loop, 4 s at 1 Hz, 64 x 64 relays, with the
halved-step and no-tone re-runs: three closed loops per run; 24 runs over the bias
field) runs into a fresh store with 1 worker (in this process) and with 2 worker
processes, interleaved twice; the headline is the ratio of the throughputs (runs per
second) in the same process, ``batch_speedup_2_vs_1``.  The 2-worker time includes
starting the pool (spawn, imports, numba cache loads), as a user's batch pays it;
``batch_pool_start_s`` is the time of a 2-run batch of trivial runs on 2 workers, about
what starting the pool costs (it is not subtracted: what the trivial batch loads is not
exactly what the real one does).  On a shared 2-core machine the ratio is indicative
only.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

from hystctl.cli.batch import build_tasks
from hystctl.control.controller import Controller
from hystctl.experiments.simulate import SimulateConfig
from hystctl.io.config import from_mapping, to_mapping
from hystctl.runs import Store, controller_record, run_batch

RUN = {"checks": {"halved_step": True, "convergence_probes": 0, "no_tone": True,
                  "settled": False, "ensemble": "never"}}
TRIVIAL = {"reference": {"ramp_start": 0.001, "ramp_end": 0.002, "milling_start": 0.003,
                         "end_time": 0.01, "stroke_frequency": 200.0},
           "quadrature": {"coercive_points": 8, "interaction_points": 8},
           "checks": {"halved_step": False, "no_tone": False, "settled": False,
                      "ensemble": "never"}}
RUNS = 24


def _tasks(config: dict = RUN, runs: int = RUNS) -> list:
    import numpy as np

    ki = 3e12
    pi = Controller.from_matrices(np.zeros((1, 1)), np.ones((1, 1)), [[ki]],
                                  [[ki / (2 * np.pi * 100.0)]], "h2", 1.0)
    base = to_mapping(from_mapping(SimulateConfig, config))
    fields = [float(x) for x in np.linspace(0.0, 2.5e4, runs)]
    return build_tasks("simulate", {"case": "case-ii", "kind": "h2"}, base, "<bench>",
                       {"loop.bias_field": fields}, 1, controller_record(pi))


def _elapsed(workers: int, tasks: list) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        outcome = run_batch(tasks, Store(Path(tmp)), workers=workers)
        elapsed = time.perf_counter() - t0
    assert outcome.computed == len(tasks) and outcome.failed == 0
    return elapsed


def run() -> dict:
    tasks, trivial = _tasks(), _tasks(TRIVIAL, 2)
    _elapsed(1, tasks[:2])  # warm-up: numba kernels compiled, caches on disk
    one, two, start = [], [], []
    for _ in range(2):
        one.append(_elapsed(1, tasks))
        two.append(_elapsed(2, tasks))
        start.append(_elapsed(2, trivial))
    pool = statistics.median(start)
    return {
        "batch_runs": RUNS,
        "batch_runs_per_s_1_worker": RUNS / statistics.median(one),
        "batch_runs_per_s_2_workers": RUNS / statistics.median(two),
        "batch_speedup_2_vs_1": statistics.median(a / b for a, b in zip(one, two, strict=True)),
        "batch_pool_start_s": pool,
    }
