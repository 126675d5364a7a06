"""Weights of Section 3.2: design, balancing, bad specs."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from hystctl.control.statespace import freqresp_of, gramians
from hystctl.control.weights import (
    BandPassWeight,
    ButterworthWeight,
    DisturbanceIIIWeight,
    ErrorWeight,
    ReferenceWeight,
    SensorNoiseWeight,
    SensorToneWeight,
    WeightsConfig,
    design_weights,
    realize,
)
from hystctl.errors import ConfigError


def _zpk_response(spec, f):
    # Independent reference: scipy's zpk design evaluated with freqs_zpk, normalized
    # to the same pass-band peak (on the same grid) as the realization.
    if isinstance(spec, BandPassWeight):
        f1, f2 = spec.edges
        z, p, k = scipy.signal.cheby1(spec.order, spec.ripple, [2 * np.pi * f1, 2 * np.pi * f2],
                                      btype="bandpass", analog=True, output="zpk")
    else:
        z, p, k = scipy.signal.butter(spec.order, 2 * np.pi * spec.cutoff, btype=spec.btype,
                                      analog=True, output="zpk")
    return scipy.signal.freqs_zpk(z, p, k, worN=2 * np.pi * f)[1]


@pytest.mark.parametrize("spec", [
    BandPassWeight(center=60.0, bandwidth=10.0, order=6, ripple=0.5, gain=2.0),
    BandPassWeight(center=1.0, bandwidth=1.0, order=6, ripple=0.5, gain=1.0),
    ButterworthWeight(cutoff=2000.0, order=4, gain=3.0, btype="highpass"),
    ButterworthWeight(cutoff=10.0, order=4, gain=1.0, btype="lowpass"),
])
def test_realization_matches_zpk_design(spec) -> None:
    # Shape must match scipy's zpk evaluation; the overall gain is normalized
    # differently (peak = gain), so compare after fitting one scalar.  Agreement to
    # 1e-7 relative: both are exact evaluations, the balanced cascade adds rounding.
    f = np.logspace(-2, 4, 400)
    sys = realize(spec)
    ours = freqresp_of(sys, f)[:, 0, 0]
    ref = _zpk_response(spec, f)
    scale = ours[np.argmax(np.abs(ref))] / ref[np.argmax(np.abs(ref))]
    np.testing.assert_allclose(ours, scale * ref, rtol=1e-7, atol=1e-9 * np.abs(ours).max())
    states = 2 * spec.order if isinstance(spec, BandPassWeight) else spec.order
    assert sys.nstates == states
    # peak = gain (band-pass: pass band; high-pass: at high f; low-pass: at DC); 1 %
    # because the 400-point log grid can straddle a narrow Chebyshev ripple peak.
    assert np.abs(ours).max() == pytest.approx(spec.gain, rel=1e-2)


def test_realization_is_balanced() -> None:
    # Balanced: Wc = Wo = diag(Hankel singular values); 1e-8 relative (Lyapunov rounding).
    sys = realize(BandPassWeight(center=1.0, bandwidth=1.0, order=6, ripple=0.5, gain=1.0))
    Wc, Wo = gramians(sys)
    np.testing.assert_allclose(Wc, Wo, atol=1e-8 * np.abs(Wc).max())
    np.testing.assert_allclose(Wc, np.diag(np.diag(Wc)), atol=1e-8 * np.abs(Wc).max())


def test_band_edges_and_error_weight() -> None:
    f1, f2 = BandPassWeight(center=60.0, bandwidth=10.0).edges
    assert f2 - f1 == pytest.approx(10.0) and np.sqrt(f1 * f2) == pytest.approx(60.0)
    ws = design_weights(WeightsConfig(), "ii")
    # W_e(0) = gamma_e / eps_e = 1.8e14 exactly (paper's W_e), D = 0 (Section 3.1)
    assert freqresp_of(ws.W_e, [0.0])[0, 0, 0].real == pytest.approx(1.8e6 / 1e-8, rel=1e-12)
    assert ws.W_e.D[0, 0] == 0.0
    assert ws.W_n.D[0, 0] == pytest.approx(WeightsConfig().sensor_noise.gain, rel=1e-9)
    assert design_weights(WeightsConfig(), "iii").W_d.nstates == 4


@pytest.mark.parametrize("make, field", [
    (lambda: BandPassWeight(bandwidth=-1.0), "bandwidth"),
    (lambda: BandPassWeight(order=0), "order"),
    (lambda: BandPassWeight(center=0.0), "center"),
    (lambda: ButterworthWeight(cutoff=-5.0), "cutoff"),
    (lambda: ButterworthWeight(order=0), "order"),
    (lambda: ButterworthWeight(btype="bandstop"), "btype"),
    (lambda: ErrorWeight(pole=-1.0), "pole"),
    (lambda: ErrorWeight(gain=0.0), "gain"),
])
def test_bad_weight_specs(make, field) -> None:
    with pytest.raises(ConfigError, match=field):
        make()


@pytest.mark.parametrize("spec, key", [
    # pass the field checks, but cannot be realized in double precision (measured: the
    # balanced realization refused them as unstable / non-minimal)
    (SensorToneWeight(bandwidth=1e-4), "weights.sensor_tone.bandwidth"),
    (ReferenceWeight(order=12, ripple=0.5), "weights.reference.order"),
    (SensorToneWeight(order=12, ripple=50.0), "weights.sensor_tone.order"),
    (DisturbanceIIIWeight(cutoff=1e-4, order=12), "weights.disturbance_iii.cutoff"),
])
def test_unrealizable_weight_is_config_error(spec, key) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        realize(spec)


def test_messages_name_config_keys() -> None:
    with pytest.raises(ConfigError, match=r"^weights\.reference\.bandwidth = -1"):
        ReferenceWeight(bandwidth=-1.0)
    with pytest.raises(ConfigError, match=r"^weights\.sensor_noise\.cutoff = 1e\+08 Hz"):
        SensorNoiseWeight(cutoff=1e8)
    with pytest.raises(ConfigError, match=r"^weights\.control"):
        WeightsConfig(control=-1.0)
