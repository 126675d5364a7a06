"""Synthesis speed: hystctl vs slycot (SLICOT) on a problem both solve, and the full CLI run.

Problem: the default weights of configs/synth.yaml, case ii, with eps_e = 1e-3
(slycot's sb10ad does not return a stabilizing controller at the paper's 1e-8;
sb10hd does).  Ratios < 1 mean hystctl is faster.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import slycot

from hystctl.control.synthesis import h2_synthesis, hinf_synthesis
from hystctl.experiments.synth import SynthConfig, prepare, synthesize, vary

REPO = Path(__file__).resolve().parents[1]


def _best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run() -> dict:
    cfg = vary(SynthConfig(), "weights.error.pole", 1e-3)
    _, gp, _ = prepare(cfg, "ii")
    G = gp.system()
    n = G.n
    t_h2 = _best(lambda: h2_synthesis(gp, cfg.synthesis), repeat=7)
    t_h2_ref = _best(lambda: slycot.sb10hd(n, 5, 3, 1, 1, G.A, G.B, G.C, G.D), repeat=7)
    _, h2_inf = synthesize(gp, "h2", cfg.synthesis)
    # hystctl: bisection from the H2 design's norm to rel_tol 1e-3, plus the controller
    t_inf = _best(lambda: hinf_synthesis(gp, cfg.synthesis, gamma_start=h2_inf), repeat=3)
    # slycot: sb10ad's own gamma iteration from the same upper bound, tolerance 1e-3
    t_inf_ref = _best(lambda: slycot.sb10ad(n, 5, 3, 1, 1, 1.01 * h2_inf, G.A, G.B, G.C, G.D,
                                            job=1, gtol=1e-3), repeat=3)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run([str(Path(sys.executable).parent / "hystctl"), "synth", "--hinf",
                        str(REPO / "configs" / "synth.yaml"), "--out", f"{tmp}/s.h5", "--json"],
                       check=True, capture_output=True)
        t_cli = time.perf_counter() - t0
    return {
        "synth_h2_s": t_h2,
        "synth_h2_slycot_s": t_h2_ref,
        "synth_h2_vs_slycot_ratio": t_h2 / t_h2_ref,
        "synth_hinf_s": t_inf,
        "synth_hinf_slycot_s": t_inf_ref,
        "synth_hinf_vs_slycot_ratio": t_inf / t_inf_ref,
        "synth_hinf_cli_s": t_cli,
    }
