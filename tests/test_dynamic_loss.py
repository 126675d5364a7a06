"""The dynamic-loss family: classical (tau dM/dt) and excess (g sgn|dM/dt|^(1/2)) fields."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis import evidence as ev
from hystctl.measurements import Experiment
from hystctl.models.extensions import (
    DynamicLossHEM,
    ExcessLossHEM,
    RateDependentHEM,
    quasi_static,
)
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

#: 128 x 128 relays: coarser grids make the area respond in relay-sized steps to
#: small dynamic fields (32 x 32 gave a 1 -> 4 Hz ratio of 1.9 for tau = 1e-7 s).
BASE = quasi_static(TERFENOL_D, QuadratureSettings(128, 128, 8, 4.0))
AMPLITUDE = 1.0e5
FREQUENCIES = (1.0, 2.0, 4.0, 8.0, 16.0)


def _drive(f: float, n: int = 600, cycles: float = 2.25):
    t = np.arange(int(cycles * n) + 1) / (n * f)
    return t, AMPLITUDE * np.sin(2 * np.pi * f * t)


def _area(model, f: float) -> float:
    t, h = _drive(f)
    exp = Experiment("loop", h, model.magnetization(h, t), time=t,
                     metadata={"frequency_Hz": str(f)})
    return ev.loop_metrics(exp, replicates=2).energy_per_cycle.value


def test_zero_coefficients_are_the_quasi_static_model():
    t, h = _drive(4.0)
    m0 = BASE.magnetization(h)
    for model in (DynamicLossHEM(BASE), ExcessLossHEM(BASE, 0.0), RateDependentHEM(BASE, 0.0)):
        # the sweep kernel sums the flips in its own order: equal to round-off
        np.testing.assert_allclose(model.magnetization(h, t), m0, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(DynamicLossHEM(BASE, 3e-7).magnetization(h, t),
                                  RateDependentHEM(BASE, 3e-7).magnetization(h, t))


def test_steps_match_the_trajectory():
    t, h = _drive(16.0, 200, 1.0)
    model = DynamicLossHEM(BASE, 1e-7, 2e-4)
    st = model.initial_state(float(h[0]))
    dts = np.concatenate(([0.0], np.diff(t)))
    stepped = [model.step(st, float(x), float(d)) for x, d in zip(h, dts, strict=True)]
    np.testing.assert_allclose(stepped, model.magnetization(h, t), rtol=0, atol=1e-9 * 8e5)


def test_coefficients_are_validated():
    with pytest.raises(ValueError, match="excess_coefficient"):
        ExcessLossHEM(BASE, -1.0)
    with pytest.raises(ValueError, match="time_constant"):
        DynamicLossHEM(BASE, float("nan"))
    assert ExcessLossHEM(BASE, 3e-4).extension_parameters() == {"excess_coefficient": 3e-4}


@pytest.mark.parametrize("model, exponent", [
    (RateDependentHEM(BASE, 3e-7), 1.0),
    (ExcessLossHEM(BASE, 1.5e-3), 0.5),
])
def test_loop_area_grows_as_the_term_says(model, exponent):
    # W(f) - W_hyst grows as f (classical) or f^(1/2) (excess) to first order:
    # over a factor 4 in frequency the ratio of excess energies is 4^exponent.
    # Measured from 4 to 16 Hz: 4.21 and 2.06 (1 to 4 Hz: 4.31 and 2.00); the
    # relay staircase and second-order widening account for the rest: 10 %.
    w0 = _area(BASE, 1.0)
    dw = [_area(model, f) - w0 for f in (4.0, 16.0)]
    assert dw[0] > 0 and dw[1] / dw[0] == pytest.approx(4.0**exponent, rel=0.10)


@pytest.mark.parametrize("kind", ["classical", "excess"])
def test_evidence_separation_names_the_term(kind):
    # loops of the model from 1/16 Hz (nearly quasi-static: it pins W_hyst, which the
    # excess term's sqrt(f) otherwise trades against) to 16 Hz with 0.005 % white
    # noise: the Bertotti separation must find the term that is there and leave
    # the other at 0
    model = RateDependentHEM(BASE, 1e-6) if kind == "classical" else ExcessLossHEM(BASE, 5e-3)
    rng = np.random.default_rng(7)
    exps = []
    for f in (0.0625, *FREQUENCIES):
        t, h = _drive(f)
        m = model.magnetization(h, t)
        m = m + 5e-5 * np.ptp(m) * rng.standard_normal(m.size)
        exps.append(Experiment(f"{f:g}", h, m, time=t, metadata={"frequency_Hz": f"{f:g}"}))
    loops = [ev.loop_metrics(e) for e in exps]
    sep = ev.loss_separation(loops)
    present, absent = (sep.classical, sep.excess) if kind == "classical" else \
        (sep.excess, sep.classical)
    assert present.lower > 0.0
    assert absent.lower == 0.0
    assert sep.hysteresis.contains(_area(BASE, 1.0))
    # the separation mapped back onto the model's coefficient (a refit's start):
    # measured 0.94e-6 for tau = 1e-6 s and 5.11e-3 for g = 5e-3; 15 % allowed
    i_cl, i_exc = ev.bertotti_integrals(exps[0])
    estimate = sep.classical.value / i_cl if kind == "classical" else sep.excess.value / i_exc
    truth = model.time_constant if kind == "classical" else model.excess_coefficient
    assert estimate == pytest.approx(truth, rel=0.15)
