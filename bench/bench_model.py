"""Speed of the model core: fast relay step, whole trajectory, exact inverse vs Algorithm 1.

Forward: Terfenol-D (Section 2.1), 32 x 32 quadrature, a realistic drive (a
1 Hz, 3.7e4 A/m sine with a superposed 7.3 Hz minor-loop ripple, sampled at
1 kHz; the field that gives M ~ 4e5 A/m).  Inverse: the Figure 7 signal (1 Hz,
4e5 A/m target magnetization, 1 kHz, 2 s) with Delta-H = 2 A/m, at 32 x 32 and at
the shipped 64 x 64; both inverses are warmed up and timed as the best of
:data:`hystctl.experiments.invert.TIMING_REPEATS` runs.  All ratios are measured
against a reference run in the same process.  Three references for Algorithm 1:
compiled on the same incremental relay kernel as the exact inverse (the hardest);
compiled with every forward evaluation a full O(N) sum (14), as Section 2.2 costs
it (:func:`hystctl.models.relay_kernels.algorithm1_full_sum_trajectory`); and the
published loop in plain Python over the model's ``step``.

Thermal kernel (5)-(6): the banded trajectory of
:meth:`hystctl.models.thermal.ThermalHEM.magnetization` against the plain kernel that
advances every relay at every sample (``_trajectory``, as ``step`` does), on the
diagnosis quadrature (64 x 64) at a creep width of about 1 % of the drive: a 1 Hz
major-minor drive sampled at 1 kHz, and the same with a 1 s hold at each peak (the
held samples repeat their step).  Best of five runs each, after one that compiles.
"""

from __future__ import annotations

import time

import numpy as np

from hystctl.experiments.invert import InvertConfig, run_invert
from hystctl.inverse import Algorithm1Inverse
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings, parameter_set


def _per_step(fn, n: int, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best / n * 1e6


def run() -> dict:
    model = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(32, 32))
    t = np.arange(20_000) / 1e3
    field = 3.7e4 * np.sin(2 * np.pi * t) * (1.0 + 0.3 * np.sin(2 * np.pi * 7.3 * t))
    samples = [float(h) for h in field]
    model.magnetization(field[:10])  # compile

    def fast() -> None:
        st = model.initial_state(0.0)
        step = model.step
        for h in samples:
            step(st, h)

    def reference() -> None:
        st = model.initial_state(0.0)
        step = model.step_reference
        for h in samples:
            step(st, h)

    fast()
    fast_us = _per_step(fast, field.size, 5)
    ref_us = _per_step(reference, field.size, 2)
    traj_us = _per_step(lambda: model.magnetization(field), field.size, 10)

    # Figure 7: 32 x 32, Delta-H = 2, 1 kHz, 2 s; both inverses warmed up (numba
    # compiled), then best of TIMING_REPEATS runs each.
    res = run_invert(InvertConfig())
    res64 = run_invert(InvertConfig(quadrature=QuadratureSettings(64, 64)))  # shipped config
    s = res.summary()
    # The same Algorithm 1 as a plain Python loop over model.step (the published algorithm
    # written directly), on the first 200 samples of the Figure 7 signal.
    cfg = InvertConfig()
    inv_model = HomogenizedEnergyModel(parameter_set(cfg.material), cfg.quadrature)
    algo = Algorithm1Inverse(inv_model, cfg.inverse.field_step)
    head = res.target[:200]
    st = algo.initial_state(0.0)
    t0 = time.perf_counter()
    for m_new in head:
        algo._step_generic(st, float(m_new))
    python_us = (time.perf_counter() - t0) / head.size * 1e6
    exact_us = res.exact.seconds / res.target.size * 1e6
    full_us = _algorithm1_full_sum_us(algo, res.target, res.algorithm1.field)
    return {
        "forward_step_us": fast_us,
        "forward_reference_step_us": ref_us,
        "forward_speedup_vs_reference": ref_us / fast_us,
        "forward_trajectory_step_us": traj_us,
        "inverse_speedup_vs_algorithm1": res.speedup,
        "inverse_speedup_vs_algorithm1_64x64": res64.speedup,
        "inverse_exact_us_per_sample": exact_us,
        "inverse_algorithm1_python_us_per_sample": python_us,
        "inverse_speedup_vs_algorithm1_python": python_us / exact_us,
        "inverse_algorithm1_us_per_sample": res.algorithm1.seconds / res.target.size * 1e6,
        "inverse_algorithm1_full_sum_us_per_sample": full_us,
        "inverse_speedup_vs_algorithm1_full_sum": full_us / exact_us,
        "inverse_rel_error_exact": s["exact"]["max_rel_error"],
        "inverse_rel_error_algorithm1": s["algorithm1"]["max_rel_error"],
        "inverse_rms_rel_error_exact": s["exact"]["rms_rel_error"],
        "inverse_rms_rel_error_algorithm1": s["algorithm1"]["rms_rel_error"],
        "inverse_jump_bound_rel": s["jump_bound_rel"],
        **_thermal_kernel(),
    }


def _thermal_kernel() -> dict:
    """The banded thermal trajectory over the plain one (module doc), loops and holds."""
    from hystctl.diagnosis.thermal import kt_for_width
    from hystctl.models import thermal

    model = thermal.ThermalHEM(TERFENOL_D, QuadratureSettings(64, 64),
                               thermal.ThermalParameters(
                                   kt_for_width(400.0, TERFENOL_D.reciprocal_slope), 1e-9))
    t = np.arange(2000) / 1e3
    loops = 3.7e4 * np.sin(2 * np.pi * t) * (1.0 + 0.3 * np.sin(2 * np.pi * 7.3 * t))
    peaks = np.sin(2 * np.pi * np.arange(1000) / 1e3) * 3e4
    held = np.concatenate([peaks[:250], np.full(1000, peaks[249]), peaks[250:750],
                           np.full(1000, peaks[749]), peaks[750:]])
    out: dict = {}
    for name, field in (("loops", loops), ("holds", held)):
        time_ = np.arange(field.size) / 1e3
        dts = np.diff(time_, prepend=0.0)
        constants = (*model.switching_constants(), model.slope, model.offset,
                     model.jump_scale)

        def plain(f=field, d=dts, c=constants) -> np.ndarray:
            m = np.empty(f.size)
            thermal._trajectory(*model._relays(), model.initial_state(0.0).x_plus, f, d,
                                *c, m)
            return m

        def banded(f=field, ts=time_) -> np.ndarray:
            return model.magnetization(f, ts)

        best = {}
        for label, fn in (("plain", plain), ("banded", banded)):
            fn()
            best[label] = _per_step(fn, field.size, 5)
        diff = np.max(np.abs(banded() - plain())) / np.ptp(plain())
        out[f"thermal_banded_speedup_vs_plain_{name}"] = best["plain"] / best["banded"]
        out[f"thermal_banded_us_per_sample_{name}"] = best["banded"]
        out[f"thermal_banded_max_rel_difference_{name}"] = float(diff)
    return out


def _algorithm1_full_sum_us(algo: Algorithm1Inverse, target: np.ndarray,
                            reference_field: np.ndarray) -> float:
    """us per sample of Algorithm 1 with full-sum (14) evaluations (best of 3, warm)."""
    best = float("inf")
    for _ in range(4):  # the first run compiles
        t0 = time.perf_counter()
        h = algo.invert_full_sum(target)
        best = min(best, time.perf_counter() - t0)
    # it is the same algorithm: the same fields as the incremental Algorithm 1
    if not np.allclose(h, reference_field, rtol=0.0, atol=1e-6 * np.max(np.abs(reference_field))):
        raise RuntimeError("full-sum Algorithm 1 disagrees with the incremental one")
    return best / target.size * 1e6
