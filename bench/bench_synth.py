"""Synthesis speed: hystctl vs slycot (SLICOT) on a problem both solve, and the full CLI run.

Problem: the default weights of configs/synth.yaml, case ii, with eps_e = 1e-3
(slycot's sb10ad does not return a stabilizing controller at the paper's 1e-8;
sb10hd does).  Ratios < 1 mean hystctl is faster.

The machines are shared and noisy, so each comparison runs hystctl and slycot
*interleaved* (ours, slycot, ours, slycot, ...) and reports the median time of each,
the median of the paired ratios (the headline ``*_ratio`` key) and the spread of
those ratios (``*_ratio_min`` / ``*_ratio_max``); ``*_runs`` says how many pairs.
The comparison runs in a child process with one BLAS / OpenMP thread
(``synth_blas_threads``): on a loaded 2-core machine a multithreaded OpenBLAS makes
slycot's many small calls oversubscribe the cores (measured: sb10hd 0.77 s instead of
5 ms, a meaningless ratio of 0.01), so only single-threaded ratios compare the
algorithms.  The CLI time is measured as a user runs it (default threads).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import slycot

from hystctl.control.synthesis import h2_synthesis, hinf_synthesis
from hystctl.experiments.synth import SynthConfig, prepare, synthesize, vary

REPO = Path(__file__).resolve().parents[1]


def _time(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _paired(ours, ref, runs: int, prefix: str) -> dict:
    """Interleaved timings of ``ours`` and ``ref``: medians and the paired-ratio spread."""
    ours(), ref()  # warm-up (imports, first-call allocations), not timed
    t_ours, t_ref = [], []
    for _ in range(runs):
        t_ours.append(_time(ours))
        t_ref.append(_time(ref))
    ratios = [a / b for a, b in zip(t_ours, t_ref, strict=True)]
    return {
        f"{prefix}_s": statistics.median(t_ours),
        f"{prefix}_slycot_s": statistics.median(t_ref),
        f"{prefix}_vs_slycot_ratio": statistics.median(ratios),
        f"{prefix}_vs_slycot_ratio_min": min(ratios),
        f"{prefix}_vs_slycot_ratio_max": max(ratios),
        f"{prefix}_runs": runs,
    }


def timings(runs_h2: int = 9, runs_hinf: int = 7) -> dict:
    """The interleaved hystctl / slycot comparison, in this process."""
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    G = gp.system()
    n = G.nstates
    out = _paired(lambda: h2_synthesis(gp, cfg.synthesis),
                  lambda: slycot.sb10hd(n, 5, 3, 1, 1, G.A, G.B, G.C, G.D), runs_h2, "synth_h2")
    _, h2_inf = synthesize(gp, "h2", cfg.synthesis)
    # hystctl: bisection from the H2 design's norm to rel_tol 1e-3, plus the controller;
    # slycot: sb10ad's own gamma iteration from the same upper bound, tolerance 1e-3
    out |= _paired(lambda: hinf_synthesis(gp, cfg.synthesis, gamma_start=h2_inf),
                   lambda: slycot.sb10ad(n, 5, 3, 1, 1, 1.01 * h2_inf, G.A, G.B, G.C, G.D,
                                         job=1, gtol=1e-3), runs_hinf, "synth_hinf")
    return out


def run(runs_cli: int = 3) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    child = subprocess.run([sys.executable, "-m", "bench.bench_synth", "--timings"], cwd=REPO,
                           env=env, check=True, capture_output=True, text=True)
    out = json.loads(child.stdout)
    out["synth_blas_threads"] = 1
    cli = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(runs_cli):
            t0 = time.perf_counter()
            subprocess.run([str(Path(sys.executable).parent / "hystctl"), "synth", "--hinf",
                            str(REPO / "configs" / "synth.yaml"), "--out", f"{tmp}/s.h5",
                            "--json"], check=True, capture_output=True)
            cli.append(time.perf_counter() - t0)
    out["synth_hinf_cli_s"] = statistics.median(cli)
    out["synth_hinf_cli_runs"] = runs_cli
    return out


if __name__ == "__main__":
    print(json.dumps(timings() if "--timings" in sys.argv else run(), indent=2))
