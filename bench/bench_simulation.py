"""Closed-loop milling speed: per-sample cost and real-time factor at the control rate.

The compiled loop (controller + inverse filter + forward model + exact plant update in
one numba function) is compared with a plain Python loop over the same sampled system
built from the public objects (hystctl.inverse.Algorithm1Inverse, the model's compiled
step, numpy matrix products for the controller and the plant), in this process.
The controller is always the synthesized H2 case ii design: read from
results/synth-h2-ii.h5 where ``make synth`` wrote it, else synthesized here with the
orchestration ``hystctl synth`` runs (configs/synth.yaml).  The output names which
controller was timed (kind, design, states, source); there is no stand-in, so a
real-time factor is never reported for anything but the real design.
"""

from __future__ import annotations

import time

import numpy as np

from hystctl.control.plant import plant_system
from hystctl.control.statespace import zoh
from hystctl.experiments.simulate import SimulateConfig, run_simulation
from hystctl.inverse import Algorithm1Inverse
from hystctl.models.hem import HomogenizedEnergyModel


def _controller():
    """(controller, source): the H2 case ii design from results/ (the default
    ``controllers.results_dir``), or synthesized now from configs/synth.yaml."""
    from hystctl.cli.app import obtain_controller

    return obtain_controller(SimulateConfig(), "h2", "ii", None)


def _python_loop(cfg: SimulateConfig, ctrl, seconds: float) -> float:
    """Wall time per sample [s] of the plain loop (case ii)."""
    rate = cfg.loop.control_rate
    dt = 1.0 / rate
    plant = plant_system(cfg.transducer)
    ap, bp = zoh(plant, dt)
    ac, bc = zoh(ctrl.system, dt)
    model = HomogenizedEnergyModel(cfg.material, cfg.quadrature)
    inv = Algorithm1Inverse(model, cfg.loop.inverse_field_step)
    ist = inv.initial_state(0.0)
    pst = model.initial_state(0.0)
    n = int(seconds * rate)
    t = np.arange(n) * dt
    r = cfg.reference(t)
    s = cfg.noise(t)
    x = np.zeros(2)
    xc = np.zeros(ac.shape[0])
    start = time.perf_counter()
    for k in range(n):
        y = float(plant.C[0] @ x)
        e = r[k] - y - s[k]
        u = float(ctrl.C[0] @ xc + ctrl.D[0, 0] * e)
        xc = ac @ xc + bc[:, 0] * e
        h = inv.step(ist, u)
        m = model.step(pst, h)
        x = ap @ x + bp[:, 0] * m
    return (time.perf_counter() - start) / n


def run() -> dict:
    cfg = SimulateConfig()
    ctrl, source = _controller()
    run_simulation(cfg, "case-ii", ctrl)  # compile / load the numba cache
    out: dict = {"controller": f"{ctrl.kind}-ii", "controller_kind": ctrl.kind,
                 "controller_design": "ii", "controller_source": source,
                 "controller_states": int(ctrl.A.shape[0]),
                 "control_rate_hz": cfg.loop.control_rate,
                 "inverse_field_step_A_per_m": cfg.loop.inverse_field_step}
    for case in ("case-i", "case-ii", "case-iii"):
        best = min((run_simulation(cfg, case, ctrl) for _ in range(3)),
                   key=lambda res: res.wall_time)
        tag = case.replace("-", "_")
        out[f"{tag}_us_per_sample"] = best.wall_time / best.t.size * 1e6
        out[f"{tag}_realtime_factor"] = best.realtime_factor
        if case == "case-ii":
            out["case_ii_forward_evals_per_sample"] = best.forward_evaluations / best.t.size
    python_us = _python_loop(cfg, ctrl, 0.25) * 1e6
    out["python_loop_case_ii_us_per_sample"] = python_us
    out["compiled_vs_python_speedup"] = python_us / out["case_ii_us_per_sample"]
    out["meets_50x_realtime"] = bool(out["case_ii_realtime_factor"] >= 50.0)
    return out
