"""Measurement conditions of a real lab: noise on the field channel, quantization, slow
drift; holds found under them, and a noise estimate that steep switching cannot inflate.

The data are the generators' own (the HEM set of hystctl.diagnosis.synthetic and the
independent Jiles-Atherton one), with the conditions of
hystctl.diagnosis.generators.conditions on top.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hystctl.diagnosis import coordinates as co
from hystctl.diagnosis import evidence as ev
from hystctl.diagnosis.generators import jiles_atherton as ja
from hystctl.diagnosis.generators.conditions import LabConditions, conditions_rng, record
from hystctl.diagnosis.statistics import difference_noise
from hystctl.diagnosis.synthetic import SyntheticSpec, generate


def _set(generator: str, **conditions: float):
    spec = SyntheticSpec(seed=2, effect="thermal_relaxation", **conditions)
    return (generate(spec) if generator == "hem" else ja.generate(ja.spec_from_synthetic(spec))
            ).experiments


def test_no_condition_leaves_the_record_bit_for_bit() -> None:
    # The conditions draw from a stream of their own: every shipped sweep set is the
    # same data as before they existed.
    plain = _set("hem")
    zero = generate(SyntheticSpec(seed=2, effect="thermal_relaxation", field_noise=0.0))
    for a, b in zip(plain, zero.experiments, strict=True):
        assert np.array_equal(a.field, b.field)
        assert np.array_equal(a.magnetization, b.magnetization)


def test_each_condition_does_what_it_says() -> None:
    rng = conditions_rng(5)
    h = np.linspace(-1e5, 1e5, 4001)
    m = np.tanh(h / 3e4) * 1e6
    ranges = (float(np.ptp(h)), float(np.ptp(m)), 1.0)
    noisy, _, _ = record(h, m, None, LabConditions(field_noise=0.005), rng, ranges)
    assert math.isclose(np.std(noisy - h), 0.005 * ranges[0], rel_tol=0.05)
    _, drifted, _ = record(h, m, None, LabConditions(drift=0.02), rng, ranges)
    assert math.isclose(abs(drifted[-1] - m[-1]), 0.02 * ranges[1], rel_tol=1e-9)
    step = 3e-5 * ranges[0]
    quantized, _, _ = record(h, m, None, LabConditions(quantization=3e-5), rng, ranges)
    assert np.allclose(quantized / step, np.round(quantized / step), atol=1e-6)
    with pytest.raises(ValueError, match="field_noise"):
        LabConditions(field_noise=-0.1)


@pytest.mark.parametrize(("generator", "field_noise", "quantization"), [
    ("hem", 0.001, 0.0), ("hem", 0.01, 3e-5), ("ja", 0.005, 0.0), ("ja", 0.0, 3e-5)])
def test_holds_are_found_under_field_noise_and_quantization(
        generator: str, field_noise: float, quantization: float) -> None:
    # Each set has two dwell files with two 625-sample holds each, and five loop files
    # (sines and triangles) with none: the audit's field noise of 0.1-1 % of the range
    # made every hold vanish under the old exact-step rule.  Four corners of the grid
    # (both generators x 0, 0.1, 0.5, 1 % x quantization 0, 3e-5) checked here; the
    # whole grid, 3 seeds each, found every hold and no false one when the thresholds
    # were chosen (coordinates.NOISY_HOLD_SAMPLES).
    for e in _set(generator, field_noise=field_noise, quantization=quantization):
        want = 2 if e.name.startswith("dwell") else 0
        segments = co.dwell_segments(e)
        assert len(segments) == want, (e.name, segments)
        assert all(b - a > 500 for a, b in segments), (e.name, segments)
        assert len(ev.holds(e.field)) == want, e.name
        if want:
            held = co.held(e.field)
            inside = np.concatenate([held[a + 10:b - 10] for a, b in segments])
            assert inside.mean() > 0.95  # nearly every sample inside a hold is held



@pytest.mark.parametrize("generator", ["hem", "ja", "bw"])
def test_the_holds_of_evidence_and_model_agree_under_round_off(generator: str) -> None:
    # BW null 2000 named thermal_relaxation under 1e-12 N(0, 1) relative noise on its
    # channels (the verdict-stability test's perturbation): the evidence's holds used a
    # 1e-12-of-the-range step rule, so its four 2.5 s holds became 40-odd pieces, whose
    # drifts hinted a creep (score 1.0 -> 9.4).  The model's holds (dwell_segments)
    # never moved.  Both now read the same holds, with and without the round-off.
    from hystctl.diagnosis.sweep import dataset, null_spec

    rng = np.random.default_rng(0)
    for e in dataset(generator, null_spec(0)).experiments:
        jittered = e.field * (1.0 + 1e-12 * rng.standard_normal(e.field.size))
        want = [(a, b - 1) for a, b in co.dwell_segments(e, 10)]
        assert ev.holds(e.field) == want, e.name
        assert ev.holds(jittered) == want, e.name
        assert [(a, b - 1) for a, b in co.dwell_segments(e.with_(field=jittered), 10)] == want


def test_a_noiseless_record_keeps_the_exact_step_rule() -> None:
    for e in _set("hem"):
        tol = co.HELD_FIELD * float(np.max(np.abs(e.field)))
        assert np.array_equal(co.held(e.field), np.abs(np.gradient(e.field)) <= tol)
        assert co.exact_record(e.field)


def test_the_field_noise_estimate_is_the_true_noise() -> None:
    # The generator's field noise is 0.5 % of the set's clean field range.  The MAD of
    # 1200 third differences scatters by about 5 % per file (measured over 5 seeds x 7
    # files: 0.92-1.14, mean 1.003), so each file within 20 % and their mean within 5 %.
    clean = _set("hem")
    sigma = 0.005 * np.ptp(np.concatenate([e.field for e in clean]))
    ratios = [co.field_noise(e.field) / sigma for e in _set("hem", field_noise=0.005)]
    assert all(abs(r - 1.0) < 0.2 for r in ratios)
    assert abs(float(np.mean(ratios)) - 1.0) < 0.05


def _ar1(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    return ev.ar1_noise(rng, n, 1.0, rho)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_switching_spikes_do_not_inflate_the_noise_estimate(rho: float) -> None:
    # Unit-sigma AR(1) noise plus a smooth 10-sigma misfit plus, every 150 samples, a
    # 3-sample jump of 15-25 sigma (a misfit at steep switching): the estimate stays
    # within 12 % of 1 and rho within 0.08 (4 x 1200 samples: the MAD's own spread is a
    # few %).  The variance-based estimate it replaced gave over 3x here.
    rng = np.random.default_rng(11)
    t = np.linspace(0.0, 1.0, 1200)
    segments = []
    for _ in range(4):
        x = _ar1(rng, t.size, rho) + 10.0 * np.sin(2 * np.pi * t)
        for k in range(0, t.size, 150):
            x[k:k + 3] += (20.0, -25.0, 15.0)
        segments.append(x)
    sigma, got_rho = difference_noise(segments)
    assert abs(sigma - 1.0) < 0.12 and abs(got_rho - rho) < 0.08
    spiky = np.concatenate([np.diff(s) for s in segments])
    plain = math.sqrt(float(spiky @ spiky) / spiky.size / (2.0 * (1.0 - got_rho)))
    assert plain > 3.0  # what a variance would have said


def test_a_noisy_field_is_denoised_before_the_model_sees_it() -> None:
    # The model is fed the field: each hold is set to its median, the rest smoothed
    # (Savitzky-Golay, 15 samples: white noise to about 0.45 of itself).  A noiseless
    # record is passed through as it is.
    plain = _set("hem")
    for e in plain:
        assert co.clamped_holds(e) is e
    clean = {e.name: e.field for e in plain}
    for e in _set("hem", field_noise=0.005):
        d = co.clamped_holds(e)
        for a, b in co.dwell_segments(e):
            assert np.ptp(d.field[a:b]) == 0.0
        noise_before = np.std(e.field - clean[e.name])
        noise_after = np.std(d.field - clean[e.name])
        assert noise_after < 0.6 * noise_before


def test_the_model_slope_is_finite_at_the_ends_of_a_clamped_hold() -> None:
    # Bouc-Wen thermal 1000 with 0.5 % field noise: the denoised field of dwell_b is
    # constant through each hold (clamped_holds), but 13 samples at the holds' ends fail
    # the noise-aware test of `held`, so chi = dM/dH was 0 / 0 there (NaN, and a
    # RuntimeWarning in every diagnosis of such a set).  Any finite M stands in for the
    # model's here: the slope must be finite wherever the field does not move.
    from hystctl.diagnosis.fingerprints import Signals
    from hystctl.diagnosis.generators import bouc_wen as bw

    spec = bw.spec_from_synthetic(SyntheticSpec(effect="thermal_relaxation", seed=1000,
                                                field_noise=0.005))
    e = co.clamped_holds(next(x for x in bw.generate(spec).experiments if x.name == "dwell_b"))
    flat = np.gradient(e.field) == 0
    assert (flat & ~co.held(e.field)).sum() > 0  # the case this test is about is there
    m = np.cumsum(np.abs(np.diff(e.field, prepend=e.field[0])))  # M moves where H does
    _, chi, _ = Signals(e, m, None, None).rates()
    assert np.all(np.isfinite(chi)) and np.all(chi[flat] == 0)


@pytest.mark.parametrize(("generator", "effect", "seed"), [
    ("bw", "sensor_delay", 1003), ("ja", "sensor_delay", 1002), ("hem", "sensor_delay", 1000),
    ("bw", "rate_dependence", 1000), ("ja", "rate_dependence", 1002),
    ("ja", "rate_dependence", 1004), ("hem", "rate_dependence", 1001)])
def test_the_lag_test_reads_through_field_noise(generator: str, effect: str, seed: int) -> None:
    # 0.5 % noise on the field channel, 1 Hz against 16 Hz major loops.  Before: the
    # cycle's phase came from the sample at the drive's top, which the noise moves by
    # several samples (more than a delay of 3-5 samples), so the fitted delay was 0 or
    # 2-4 times the truth (BW delay 1003 and JA delay 1002 preferred no lag or a rate
    # lag, the sweep then naming rate_dependence for a delay); and the rate transform
    # read the slow branch at the noisy fast field, so BW rate 1000 preferred a delay,
    # and with the field denoised as the model is fed it JA rate 1002 still did (JA rate
    # 1004, HEM rate 1001: undecided).  Now the phase is the field's fundamental and a
    # noisy field is smoothed over the periodic cycle too (lag._lag_cycle).  Measured:
    # delays 0.74-1.14 of the truth under the noise; within 1 % without it.
    from hystctl.diagnosis.lag import lag_discrimination
    from hystctl.diagnosis.sweep import FROM_SYNTHETIC, dataset

    for noise, tolerance in ((0.005, 0.35), (0.0, 0.02)):
        spec = SyntheticSpec(effect=effect, seed=seed, samples_per_cycle=600, field_noise=noise)
        d = dataset(generator, FROM_SYNTHETIC[generator](spec))
        files = {e.name: e for e in d.experiments}
        lag = lag_discrimination(files["major_1Hz"], files["major_16Hz"])
        assert lag.preferred == effect, (noise, lag)
        if effect == "sensor_delay":
            assert abs(lag.delay / d.strength["delay"] - 1) < tolerance, (noise, lag.delay)
