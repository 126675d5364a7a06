"""Model-free evidence: loop metrics, Bertotti separation, Rayleigh fit, hold drift."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hystctl.diagnosis import evidence as ev
from hystctl.diagnosis.generators import jiles_atherton as ja
from hystctl.diagnosis.synthetic import drives
from hystctl.fitting import loop_coercivity
from hystctl.measurements import MU0, Experiment

PARAMS = ja.JAParameters(saturation=1.0e6, shape=800.0, coupling=0.3 * 500 / 2.0e6,
                         pinning=500.0, reversibility=0.1)
AMPLITUDE = 6 * 800.0 + 2 * 500.0
FREQUENCIES = (1.0, 2.0, 4.0, 8.0, 16.0)
N = 600


def _loops(p: ja.JAParameters, noise: float = 0.002, seed: int = 0) -> list[Experiment]:
    """Sine loops (2.25 cycles) at FREQUENCIES with white noise of ``noise`` x range."""
    rng = np.random.default_rng(seed)
    model = ja.JilesAthertonModel((p,), (1.0,))
    out = []
    for f in FREQUENCIES:
        t = np.arange(int(2.25 * N) + 1) / (N * f)
        h = AMPLITUDE * np.sin(2 * np.pi * f * t)
        m = model.magnetization(h, t)
        m = m + noise * np.ptp(m) * rng.standard_normal(m.size)
        out.append(Experiment(f"{f:g}Hz", h, m, time=t, metadata={"frequency_Hz": f"{f:g}"}))
    return out


def _truth(p: ja.JAParameters) -> tuple[float, float]:
    t = np.arange(N + 1) / N + 0.25  # one period from the top of a 1 Hz sine
    return ja.bertotti_coefficients(p, AMPLITUDE * np.sin(2 * np.pi * t), t, 1.0)


@pytest.mark.parametrize("classical, excess", [(0.3, 0.0), (0.2, 0.2)])
def test_bertotti_coefficients_are_recovered_within_their_intervals(classical, excess):
    # The dynamic fields are set to a fraction of k at the 16 Hz peak rate.  The
    # truth is the first-order energy of each term on the quasi-static loop
    # (bertotti_coefficients); the fit must contain it, and must not call the
    # absent term present (its interval reaches 0).
    static = _loops(PARAMS, noise=0.0)[0]
    rate = 16.0 * float(np.max(np.abs(np.diff(static.magnetization) / np.diff(static.time))))
    p = replace(PARAMS, classical=classical * 500 / rate, excess=excess * 500 / math.sqrt(rate))
    sep = ev.loss_separation([ev.loop_metrics(e) for e in _loops(p)])
    w_cl, w_exc = _truth(p)
    assert sep.classical.contains(w_cl) and sep.excess.contains(w_exc)
    if excess == 0.0:
        assert sep.excess.lower == 0.0 and sep.classical.lower > 0.5 * w_cl
    else:
        assert sep.excess.lower > 0.0 and sep.classical.lower > 0.0
    assert sep.hysteresis.contains(ev.loop_metrics(static, replicates=2).energy_per_cycle.value)


def test_rate_independent_loops_show_no_rate_dependence():
    loops = [ev.loop_metrics(e) for e in _loops(PARAMS, seed=1)]
    sep = ev.loss_separation(loops)
    assert sep.classical.lower == 0.0 and sep.excess.lower == 0.0
    assert abs(ev.rate_contrast(loops).z_score) < 3.0


def test_rate_contrast_on_generated_sets():
    # the JA 7-file set: the three major loops differ only by frequency
    dyn = ja.generate(ja.JASpec(effect="rate_dependence", seed=2))
    null = ja.generate(ja.JASpec(effect="none", seed=2))
    z_dyn = ev.rate_contrast([ev.loop_metrics(e) for e in dyn.experiments[:3]]).z_score
    z_null = ev.rate_contrast([ev.loop_metrics(e) for e in null.experiments[:3]]).z_score
    assert z_dyn > 5.0 and abs(z_null) < 3.0


def test_loop_metrics_of_an_analytic_loop():
    # branches M = M_s tanh((H +- H_c) / w): coercive field H_c, remanence
    # M_s tanh(H_c / w), area 2 mu0 M_s w [ln cosh((a + H_c)/w) - ln cosh((a - H_c)/w)]
    ms, hc, w, a = 1.0e6, 100.0, 60.0, 400.0
    t = np.linspace(0.0, 1.0, 4001)
    h = a * np.cos(2 * np.pi * t)
    m = ms * np.tanh((h + np.where(t <= 0.5, hc, -hc)) / w)
    lm = ev.loop_metrics(Experiment("analytic", h, m, time=t, metadata={"frequency_Hz": "1"}),
                         replicates=5)
    area = 2 * MU0 * ms * w * (math.log(math.cosh((a + hc) / w))
                               - math.log(math.cosh((a - hc) / w)))
    assert lm.energy_per_cycle.value == pytest.approx(area, rel=1e-4)  # trapezoid, 4000 steps
    assert lm.coercive_field.value == pytest.approx(hc, rel=1e-3)  # local line, curvature
    assert lm.remanence.value == pytest.approx(ms * math.tanh(hc / w), rel=1e-3)
    assert lm.centre.value == pytest.approx(0.0, abs=1e-9 * ms)
    assert lm.magnetization_amplitude.value == pytest.approx(ms * math.tanh((a + hc) / w))
    assert lm.cycles == 1 and lm.frequency == 1.0


def test_closed_cycles_of_the_drive_layout():
    conds = drives(1.0e4, 600)
    counts = [len(ev.closed_cycles(h)) for _, _, h, _, _ in conds]
    # 2 periods from 0: one top-to-top cycle; the biased loop runs 2.25 periods: two
    assert counts == [1, 1, 1, 1, 2, 0, 0]
    with pytest.raises(ValueError, match="no complete field cycle"):
        ev.loop_metrics(Experiment("dwell", conds[5][2], np.zeros(conds[5][2].size)))


def test_hold_drift_sees_creep_and_not_noise():
    creep = ja.generate(ja.JASpec(effect="thermal_relaxation", seed=3))
    null = ja.generate(ja.JASpec(effect="none", seed=3))
    z = [d.slope.value / d.slope.standard_error
         for e in creep.experiments[5:] for d in ev.hold_drift(e)]
    z0 = [d.slope.value / d.slope.standard_error
          for e in null.experiments[5:] for d in ev.hold_drift(e)]
    assert len(z) == len(z0) == 4  # two holds in each dwell file
    assert max(abs(x) for x in z) > 5.0
    assert max(abs(x) for x in z0) < 4.0


def test_bad_input_is_named():
    loops = [ev.loop_metrics(e, replicates=5) for e in _loops(PARAMS)[:2]]
    with pytest.raises(ValueError, match="cannot determine 3 loss terms"):
        ev.loss_separation(loops)
    with pytest.raises(ValueError, match="use a non-empty subset"):
        ev.loss_separation(loops, terms=("eddy",))
    with pytest.raises(ValueError, match="holds need a time column"):
        ev.hold_drift(Experiment("x", np.zeros(20), np.zeros(20)))


# -- measured loops (../shared) ---------------------------------------------------------

def _measured(measured_dir, name):
    from hystctl.io.data import read_dataset

    return read_dataset(sorted((measured_dir / name).glob("*.csv")))


def test_measured_loop_metrics(measured_dir):
    for name in ("mnzn-ferrite", "m130-27s-steel"):
        for e in _measured(measured_dir, name):
            lm = ev.loop_metrics(e)
            h, m = e.field, e.magnetization
            # the area against the shoelace formula of the closed (H, M) polygon
            shoelace = 0.5 * abs(float(np.sum(h[:-1] * m[1:] - h[1:] * m[:-1])))
            assert lm.energy_per_cycle.value == pytest.approx(MU0 * shoelace, rel=0.02)
            # mid-height width against the zero crossings of M (centres are < 2 % of M_max)
            assert lm.coercive_field.value == pytest.approx(loop_coercivity(e), rel=0.05)
            assert lm.energy_per_cycle.lower <= lm.energy_per_cycle.value \
                <= lm.energy_per_cycle.upper


def test_rayleigh_fit_on_the_ferrite_small_loops(measured_dir):
    # Loops 1 and 2 (H_max 8 and 16 A/m).  With two loops the fits are exact:
    # the loss exponent is log(W2/W1)/log(2), measured 2.43 with an interval
    # that excludes 3, and chi_a falls with H_max (nu < 0): at 8 A/m this ferrite
    # is already past its Rayleigh region, which the fit reports as inconsistent.
    loops = [ev.loop_metrics(e) for e in _measured(measured_dir, "mnzn-ferrite")[:2]]
    fit = ev.rayleigh_fit(loops)
    w1, w2 = (lp.energy_per_cycle.value for lp in loops)
    h1, h2 = fit.amplitudes
    assert fit.loss_exponent.value == pytest.approx(math.log(w2 / w1) / math.log(h2 / h1))
    assert not fit.loss_exponent.contains(3.0)
    assert fit.rayleigh_constant.upper < 0.0
    assert not fit.consistent


@pytest.mark.parametrize("effect, expected", [
    ("sensor_delay", "sensor_delay"),
    ("rate_dependence", "rate_dependence"),
    ("none", "none"),
])
def test_lag_discrimination_tells_delay_from_dynamic_loss(effect, expected):
    # JA sets, 1 Hz against 16 Hz major loop, white noise.  Measured at seeds 1-4:
    # delay log ratios -13 to -18, dynamic +13 to +20, nulls |.| < 1.2 with no
    # lag needed; with AR(1) noise two of four dynamic sets stay 'undecided' and
    # nothing is confused.
    ds = ja.generate(ja.JASpec(effect=effect, seed=2))
    result = ev.lag_discrimination(ds.experiments[0], ds.experiments[2])
    assert result.preferred == expected
    if effect == "sensor_delay":
        # (f_fast - f_slow) tau_d fitted: the hidden delay to within 20 %
        assert result.delay == pytest.approx(ds.strength["delay"], rel=0.2)


def test_lag_discrimination_needs_two_rates():
    loops = _loops(PARAMS, seed=2)
    with pytest.raises(ValueError, match="the second faster"):
        ev.lag_discrimination(loops[2], loops[0])


@pytest.mark.slow
def test_lag_discrimination_never_confuses_delay_and_dynamic_loss():
    # Both generators, seeds 1-6, white and AR(1) noise: a delay is never called
    # dynamic loss or the reverse, and a null never needs a lag.  ('undecided'
    # is allowed: it nominates both, and the refits decide.)
    from hystctl.diagnosis.synthetic import SyntheticSpec, generate

    wrong = {"sensor_delay": {"rate_dependence", "none"},
             "rate_dependence": {"sensor_delay", "none"},
             "none": {"sensor_delay", "rate_dependence", "undecided"}}
    bad = []
    for effect, forbidden in wrong.items():
        for seed in range(1, 7):
            for noise in ("white", "ar1"):
                sets = [ja.generate(ja.JASpec(effect=effect, seed=seed, noise=noise))]
                if noise == "white" and seed <= 2:
                    sets.append(generate(SyntheticSpec(effect=effect, seed=seed)))
                for ds in sets:
                    r = ev.lag_discrimination(ds.experiments[0], ds.experiments[2])
                    if r.preferred in forbidden:
                        bad.append((effect, seed, noise, type(ds).__name__, r.preferred))
    assert bad == []


def test_lag_verdict_survives_round_off():
    ds = ja.generate(ja.JASpec(effect="sensor_delay", seed=2))
    rng = np.random.default_rng(0)
    slow, fast = (e.with_(magnetization=e.magnetization * (1 + 1e-12 * rng.standard_normal(len(e))))
                  for e in (ds.experiments[0], ds.experiments[2]))
    a = ev.lag_discrimination(ds.experiments[0], ds.experiments[2])
    b = ev.lag_discrimination(slow, fast)
    assert a.preferred == b.preferred
    assert b.log_evidence == pytest.approx(a.log_evidence, rel=1e-6)


@pytest.mark.parametrize("effect", ["none", "rate_dependence", "sensor_delay",
                                    "thermal_relaxation", "sensor_offset"])
def test_collect_hints_at_the_hidden_cause(effect):
    # JA 7-file sets (seed 1, white noise): the model-free evidence alone names the
    # four causes it can see, and nothing for a null
    ds = ja.generate(ja.JASpec(effect=effect, seed=1))
    summary = ev.collect(ds.experiments)
    assert summary.hinted == (() if effect == "none" else (effect,))
    assert len(summary.rate_groups) == 1 and len(summary.rate_groups[0].loops) == 3
    assert len(summary.holds) == 4 and len(summary.loops) == 5


@pytest.mark.slow
def test_collect_never_hints_a_wrong_cause():
    # seeds 1-6, white and AR(1): a hint is the hidden cause or, where the lag
    # test is undecided, the other lag cause; nulls and the causes model-free
    # evidence cannot see (quartic strain, density shape) hint nothing.
    allowed = {"rate_dependence": {"rate_dependence", "sensor_delay"},
               "sensor_delay": {"sensor_delay", "rate_dependence"},
               "thermal_relaxation": {"thermal_relaxation"},
               "sensor_offset": {"sensor_offset"}}
    bad, missed = [], []
    for effect in ("none", "rate_dependence", "sensor_delay", "thermal_relaxation",
                   "sensor_offset", "quartic_magnetostriction", "lognormal_coercivity"):
        for seed in range(1, 7):
            for noise in ("white", "ar1"):
                ds = ja.generate(ja.JASpec(effect=effect, seed=seed, noise=noise))
                hinted = set(ev.collect(ds.experiments).hinted)
                if hinted - allowed.get(effect, set()):
                    bad.append((effect, seed, noise, sorted(hinted)))
                if effect in allowed and effect not in hinted:
                    missed.append((effect, seed, noise))
    assert bad == []
    assert len(missed) <= 2, missed


def test_the_loop_centre_comes_from_the_widest_loops_not_a_minor_loop() -> None:
    # A symmetric minor loop entered from a major loop's branch sits off M = 0 in a
    # material without any offset: on Bouc-Wen null 2001 its centre is 3.3 kA/m, 39
    # standard errors, while the three major loops' are within 1 standard error of 0
    # (measured 2026-12-24).  Pooled with them it hinted a sensor offset (score 32.7,
    # threshold 5); from the major loops alone it does not.  On Bouc-Wen offset set 1000
    # (hidden -5897 A/m) the minor loop pulled the pooled centre to -1617 A/m; the
    # major loops give it to within their 95 % interval (+-663 A/m here).
    from hystctl.diagnosis import sweep

    null = sweep.dataset("bw", sweep.synthetic_spec(sweep.null_spec(1, generator="bw")))
    summary = ev.collect(null.experiments)
    assert summary.scores["sensor_offset"] < ev.HINT_THRESHOLD
    shifted = sweep.dataset("bw", sweep.synthetic_spec(
        sweep.effect_spec("sensor_offset", 0, generator="bw")))
    centre = ev.collect(shifted.experiments).centre
    assert centre.lower <= shifted.strength["offset"] <= centre.upper
    assert "sensor_offset" in ev.collect(shifted.experiments).hinted
