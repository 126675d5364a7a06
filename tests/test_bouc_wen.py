"""The Bouc-Wen generator: integrator, loop physics, material scales, effects, lab
conditions, the CLI and the sweep's wiring.

Every set here is small (7 files, about 9.5k samples, 0.01-0.2 s each once the kernels
are compiled); the numbers each test checks say where they come from.
"""

from __future__ import annotations

import json
import math
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import find_peaks

from hystctl.cli import main
from hystctl.diagnosis import sweep as sw
from hystctl.diagnosis.catalogue import CAUSES, NONE
from hystctl.diagnosis.generators import bouc_wen as bw
from hystctl.diagnosis.generators.conditions import LabConditions
from hystctl.diagnosis.synthetic import SyntheticSpec, drives, dwell_creep
from hystctl.io.data import read_dataset

NOISE = 0.003
"""BWSpec's default noise level: sigma = NOISE x the channel's range [1]."""


def _material(seed: int, **spec):
    """(params, amplitude, coercive field, dwell field) as generate draws them."""
    return bw.random_material(np.random.default_rng(seed), bw.BWSpec(seed=seed, **spec))


def _conds(ds: bw.BWDataset) -> list:
    """The true drives of a set made without lab conditions (its field is the drive)."""
    return [(e.name, e.time, e.field, float(e.metadata["frequency_Hz"]),
             e.metadata["waveform"]) for e in ds.experiments]


def _major(p: bw.BWParameters, amplitude: float, cycles: int = 3, n: int = 2000):
    """(H, M) of ``cycles`` quasi-static sine periods of amplitude ``amplitude``."""
    h = amplitude * np.sin(2 * np.pi * np.arange(cycles * n + 1) / n)
    return h, bw.magnetization((p,), (1.0,), h, np.zeros(h.size))


def test_static_integrator_converges() -> None:
    # The default substep bound (|dz| <= 2e-3 per RK4 substep) against one 20 times
    # finer on a whole drive set: measured 3e-8 M_s apart at most over 4 seeds
    # (the kink of |z|^n at z = 0 for n near 1 is the largest term); 1e-6 leaves room.
    for seed in (0, 3):
        p, amplitude, _, dwell = _material(seed)
        for _, t, h, _, _ in drives(amplitude, 600, dwell):
            coarse = bw.magnetization((p,), (1.0,), h, t)
            fine = bw.magnetization((p,), (1.0,), h, t, substep=bw.SUBSTEP / 20)
            assert np.max(np.abs(coarse - fine)) < 1e-6 * p.saturation


def test_dynamic_step_is_first_order_in_time() -> None:
    # The implicit Bertotti step is backward Euler in time (as the JA generator's): on
    # the 16 Hz major loop of a calibrated rate_dependence set, the error against a
    # 19 200-samples-per-period run halves with the time step (measured 4.5e-3, 2.2e-3,
    # 1.0e-3 M_s at 600, 1200, 2400 samples per period).
    ds = bw.generate(bw.BWSpec(seed=1000, effect="rate_dependence"))
    p, a, f = ds.params, ds.amplitude, 16.0

    def loop(n: int) -> tuple[np.ndarray, np.ndarray]:
        t = np.arange(2 * n + 1) / (n * f)
        return t, bw.magnetization((p,), (1.0,), a * np.sin(2 * np.pi * f * t), t)

    ref_t, ref = loop(19200)
    errors = [float(np.max(np.abs(m - np.interp(t, ref_t, ref)))) / p.saturation
              for t, m in (loop(n) for n in (600, 1200, 2400))]
    assert errors[0] < 1e-2
    assert errors[0] / errors[1] > 1.8 and errors[1] / errors[2] > 1.8


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 7])
def test_loops_close_saturate_and_dissipate(seed: int) -> None:
    # A major loop from the demagnetized state (seeds 0-7 measured): the 2nd and 3rd
    # periods coincide to 2e-5 M_s (z nears its bound 1 geometrically; n near 1 is the
    # slowest), far below the 3e-3 noise; the tip reaches the drawn 0.85-0.93 M_s where
    # the susceptibility has fallen to 2-8 % of the loop's steepest; the loop runs
    # counterclockwise, its integral of H dM 1.07-1.72 M_s H_max > 0 (dissipative); M
    # rises on every branch.
    p, amplitude, _, _ = _material(seed)
    h, m = _major(p, amplitude)
    second, third = m[2000:4001], m[4000:6001]
    assert np.max(np.abs(second - third)) < 1e-4 * p.saturation
    assert 0.84 * p.saturation < np.max(third) < 0.94 * p.saturation
    hh = h[4000:6001]
    chi = np.diff(third) / np.diff(hh)
    tip = int(np.argmax(hh))
    assert abs(chi[tip - 3]) < 0.15 * np.max(np.abs(chi))
    loss = float(np.sum(0.5 * (hh[1:] + hh[:-1]) * np.diff(third)))
    assert loss > 0.5 * p.saturation * amplitude
    assert np.all(chi >= 0.0)


def test_minor_loops_lie_inside_the_major_loop() -> None:
    # The moderate and the biased minor loop of generated noise-free sets (1 Hz,
    # amplitudes 0.45 and 0.2 of the major, synthetic.drives) against the major loop's
    # branches, simulated on a 20 000-point ramp (so interpolating them is exact to
    # ~1e-7 M_s): never outside them by more than the integrator's 1e-6 M_s.
    for seed in (0, 4, 7):
        ds = bw.generate(bw.BWSpec(seed=seed, noise_level=0.0))
        p, a = ds.params, ds.amplitude
        ramp = np.linspace(-a, a, 20000)
        h = np.concatenate([np.linspace(0, a, 2000), ramp[::-1], ramp])
        m = bw.magnetization((p,), (1.0,), h, np.zeros(h.size))
        desc = m[2000:22000][::-1]  # at the fields of ``ramp``
        asc = m[22000:]
        for e in ds.experiments[3:5]:
            lower, upper = np.interp(e.field, ramp, asc), np.interp(e.field, ramp, desc)
            assert np.all(e.magnetization >= lower - 1e-6 * p.saturation)
            assert np.all(e.magnetization <= upper + 1e-6 * p.saturation)
            assert np.ptp(e.magnetization) < 0.9 * np.ptp(m)


def test_coercive_field_spans_the_requested_decades() -> None:
    # The major-loop coercive field measured on generated (noise-free) 1 Hz loops, at
    # both ends of the default range (soft ferrite 10 A/m .. hard 50 kA/m): h_s is set
    # so that the normalized loop has the drawn H_c, measured within 0.011 % here (the
    # 1 Hz file's 600 samples per period interpolate the zero crossing); 1 % is asked.
    assert bw.BWSpec().coercive_range == (10.0, 5.0e4)
    measured = []
    for rng_ in ((10.0, 12.0), (4.0e4, 5.0e4)):
        for seed in (0, 1, 2):
            ds = bw.generate(bw.BWSpec(seed=seed, noise_level=0.0, coercive_range=rng_))
            e = ds.experiments[0]
            h, m = e.field[600:], e.magnetization[600:]  # the second period
            k = np.flatnonzero(np.sign(m[:-1]) != np.sign(m[1:]))
            hc = np.mean([abs(h[i] - m[i] * (h[i + 1] - h[i]) / (m[i + 1] - m[i])) for i in k])
            assert hc == pytest.approx(ds.coercive_field, rel=0.01)
            assert rng_[0] * 0.99 <= hc <= rng_[1] * 1.01
            measured.append(hc)
    assert max(measured) / min(measured) > 3000  # 10 A/m to 40 kA/m: 3.5 decades


def _sizes(ds: bw.BWDataset) -> float:
    """The effect's RMS change on its channel, in noise sigmas, measured here afresh."""
    conds = _conds(ds)
    base = bw.context(replace(ds.params, classical=0.0, excess=0.0, creep=0.0), conds)
    truth = bw.HOOKS[ds.effect].truth(base, ds.strength)
    clean = base.clean
    m_sigma = NOISE * np.ptp(np.concatenate([c[0] for c in clean]))
    s_sigma = NOISE * np.ptp(np.concatenate([c[1] for c in clean]))
    if ds.effect == "thermal_relaxation":
        return dwell_creep(truth, clean, conds) / m_sigma
    if ds.effect == "quartic_magnetostriction":
        d = np.concatenate([a[1] - b[1] for a, b in zip(truth, clean, strict=True)])
        x = np.concatenate([c[0] for c in clean]) ** 2
        d = d - x * (x @ d) / (x @ x)
        return float(np.sqrt(np.mean(d**2))) / s_sigma
    d = np.concatenate([a[0] - b[0] for a, b in zip(truth, clean, strict=True)])
    return float(np.sqrt(np.mean(d**2))) / m_sigma


@pytest.mark.parametrize("effect", [c for c in CAUSES if c != "lognormal_coercivity"])
@pytest.mark.parametrize("seed", [1000, 1003])
def test_each_effect_changes_its_channel_by_the_target(effect: str, seed: int) -> None:
    # The size measured here from the hidden strength (noise-free truth minus the clean
    # response; for the strain the part orthogonal to M^2, for creep the within-hold
    # change of synthetic.dwell_creep) against the drawn target U(1.5, 3) sigmas: the
    # calibration stops within 1 % (measured 0-0.7 %; creep after 10 bisections, 0.02 %);
    # 30 % is asked.
    ds = bw.generate(bw.BWSpec(seed=seed, effect=effect))
    target = ds.strength["target_over_noise"]
    assert 1.5 <= target <= 3.0
    assert _sizes(ds) == pytest.approx(target, rel=0.3)
    assert ds.strength["effect_rms_over_noise"] == pytest.approx(target, rel=0.3)


def test_effects_have_their_physical_signature() -> None:
    # rate: the dynamic loss grows with frequency (loop areas 1 < 4 < 16 Hz); delay: a
    # fraction of a sample at 1 Hz up to a few at 16 Hz (seeds 1000-1003: 0.11-0.27 and
    # 1.8-4.3 samples); creep: in a hold, the change is linear in ln(1 + tau / t_0) for
    # the small S calibrated (correlation measured 0.9996; > 0.99 asked).
    ds = bw.generate(bw.BWSpec(seed=1000, effect="rate_dependence"))
    truth = bw.HOOKS["rate_dependence"].truth(bw.context(ds.params, _conds(ds)), ds.strength)
    areas = []
    for (_, _, h, _, _), (m, _) in list(zip(_conds(ds), truth, strict=True))[:3]:
        n = h.size // 2
        areas.append(float(np.sum(0.5 * (h[n + 1:] + h[n:-1]) * np.diff(m[n:]))))
    assert areas[0] < areas[1] < areas[2]

    delay = bw.generate(bw.BWSpec(seed=1000, effect="sensor_delay")).strength["delay"]
    dt16 = 1.0 / (16.0 * 600)
    assert 0.1 < delay / dt16 < 10.0

    ds = bw.generate(bw.BWSpec(seed=1000, effect="thermal_relaxation"))
    conds = _conds(ds)
    ctx = bw.context(replace(ds.params, creep=0.0), conds)
    creep = bw.HOOKS["thermal_relaxation"].truth(ctx, ds.strength)
    _, t, h, _, _ = conds[5]
    d = creep[5][0] - ctx.clean[5][0]
    held = np.flatnonzero(np.abs(np.diff(h)) == 0) + 1
    first = held[: int(np.argmax(np.diff(held) > 1))] if np.any(np.diff(held) > 1) else held
    tau = t[first] - t[first[0] - 1]
    assert np.corrcoef(np.log1p(tau / ds.params.creep_time), d[first])[0, 1] > 0.99


def test_second_phase_makes_the_coercive_spread_bimodal() -> None:
    # lognormal_coercivity is a softer second phase (kappa 1/6-1/3), drawn rather than
    # scaled (as the JA generator's): the ascending branch's susceptibility has two peaks,
    # at the soft phase's and the main phase's coercive field (measured at 0.18-0.36 and
    # 1.0-1.1 H_c), where the one-phase loop has one.
    for seed in (0, 1):
        ds = bw.generate(bw.BWSpec(seed=seed, effect="lognormal_coercivity"))
        assert ds.strength["effect_rms_over_noise"] > 1.5
        e = ds.experiments[0]
        conds = [(e.name, e.time, e.field, 1.0, "sine")]
        truth = bw.HOOKS[ds.effect].truth(bw.context(ds.params, conds), ds.strength)[0][0]
        clean = bw.context(ds.params, conds).clean[0][0]
        i = np.arange(450, 751)  # t = 0.75-1.25 s: the ascending branch from -a to a
        counts = []
        for m in (truth, clean):
            chi = np.gradient(m[i], e.field[i])
            counts.append(len(find_peaks(chi, prominence=0.05 * chi.max())[0]))
        assert counts == [2, 1]


def test_none_is_the_clean_response_plus_noise() -> None:
    # Without noise the null set is the clean response bit for bit; with it, M minus the
    # clean response is white noise of sigma = 0.003 x the M range (the sample estimate
    # over ~9.5k samples: within 5 %) and mean ~0 (within 4 standard errors).
    quiet = bw.generate(bw.BWSpec(seed=5, noise_level=0.0))
    clean = bw.context(quiet.params, _conds(quiet)).clean
    for e, (m, lam) in zip(quiet.experiments, clean, strict=True):
        assert np.array_equal(e.magnetization, m) and np.array_equal(e.strain, lam)
    noisy = bw.generate(bw.BWSpec(seed=5))
    d = np.concatenate([e.magnetization - m for e, (m, _) in
                        zip(noisy.experiments, clean, strict=True)])
    sigma = NOISE * np.ptp(np.concatenate([c[0] for c in clean]))
    assert np.std(d) == pytest.approx(sigma, rel=0.05)
    assert abs(np.mean(d)) < 4 * sigma / math.sqrt(d.size)
    assert noisy.strength == {} and noisy.effect == NONE


def test_lab_conditions_come_on_top() -> None:
    # Every LabConditions field zero (through a SyntheticSpec, as the sweep makes it):
    # bit for bit the set without conditions.  Field noise alone: the field changes, M
    # not at all (the holds, hence the creep, come from the true drive; the conditions
    # draw from their own stream); drift alone: M changes by a straight line only.
    plain = bw.generate(bw.BWSpec(seed=2, effect="thermal_relaxation"))
    zero = bw.generate(bw.spec_from_synthetic(SyntheticSpec(
        seed=2, effect="thermal_relaxation", field_noise=0.0, quantization=0.0, drift=0.0)))
    assert zero.spec.conditions == LabConditions()
    for a, b in zip(plain.experiments, zero.experiments, strict=True):
        for name in ("field", "magnetization", "strain", "time"):
            assert np.array_equal(getattr(a, name), getattr(b, name))
    noisy_h = bw.generate(replace(plain.spec, conditions=LabConditions(field_noise=0.005)))
    drift = bw.generate(replace(plain.spec, conditions=LabConditions(drift=0.01)))
    assert noisy_h.strength == plain.strength == drift.strength
    for a, b, c in zip(plain.experiments, noisy_h.experiments, drift.experiments,
                       strict=True):
        assert not np.array_equal(a.field, b.field)
        assert np.array_equal(a.magnetization, b.magnetization)
        line = c.magnetization - a.magnetization
        assert np.allclose(np.diff(line, 2), 0.0, atol=1e-9 * np.ptp(a.magnetization))


def test_generation_is_fast_and_deterministic() -> None:
    # The slowest effect (the implicit Bertotti step at every sample, calibrated in up
    # to 6 rounds) takes 0.2 s on one core once compiled; 5 s is asked (10 s in the issue).
    bw.generate(bw.BWSpec(seed=1, effect="rate_dependence"))  # compile (or load) kernels
    t0 = time.perf_counter()
    a = bw.generate(bw.BWSpec(seed=1, effect="rate_dependence"))
    assert time.perf_counter() - t0 < 5.0
    b = bw.generate(bw.BWSpec(seed=1, effect="rate_dependence"))
    assert a.strength == b.strength and a.params == b.params
    assert sum(e.field.size for e in a.experiments) > 9000
    for x, y in zip(a.experiments, b.experiments, strict=True):
        assert np.array_equal(x.magnetization, y.magnetization)
        assert x.metadata["generator"] == "bouc-wen"


def test_bad_input_is_rejected_by_name() -> None:
    with pytest.raises(ValueError, match=re.escape("beta >= |gamma|")):
        bw.BWParameters(beta=1.0, gamma=2.0)
    with pytest.raises(ValueError, match="stiffness"):
        bw.BWParameters(stiffness=0.0)
    with pytest.raises(ValueError, match="BWSpec.effect"):
        bw.BWSpec(effect="eddy")
    with pytest.raises(ValueError, match="ranges"):
        bw.BWSpec(coercive_range=(10.0, 1.0))


def test_the_sweep_knows_the_generator() -> None:
    # bw is a generator of the sweep (a foreign static family, like ja) and its specs
    # convert to and from the SyntheticSpec that config files carry, conditions included.
    assert sw.GENERATORS == ("hem", "ja", "bw") and "bw" in sw.FOREIGN_STATIC
    assert sw.SweepSettings().generators == sw.BOTH == ("hem", "ja")
    # six seeds of each catalogued effect and of both compounds, and 40 nulls
    assert sw.SweepSettings(generators=("bw",)).runs() == (6 + 2) * 6 + 40
    spec = sw.effect_spec("sensor_delay", 0, generator="bw")
    assert isinstance(spec, bw.BWSpec) and spec.seed == 1000
    lab = replace(spec, conditions=LabConditions(0.001, 3e-5, 0.01))
    assert bw.spec_from_synthetic(sw.synthetic_spec(lab)) == lab
    assert isinstance(sw.null_spec(0, generator="bw"), bw.BWSpec)
    assert sw.is_correct(NONE, "density_shape", "bw")
    ds = sw.dataset("bw", sw.synthetic_spec(spec))
    assert ds.experiments[0].metadata["generator"] == "bouc-wen"
    assert sw.generator_set("all") == sw.GENERATORS
    assert sw.generator_set("both") == ("hem", "ja")


def test_cli_writes_a_readable_bw_set(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bw"
    assert main(["diagnose-synth", str(out), "--generator", "bw", "--seed", "3",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["generator"] == "bw" and len(summary["files"]) == 7
    exps = read_dataset(out)
    assert len(exps) == 7
    assert {e.metadata["generator"] for e in exps} == {"bouc-wen"}
    assert all(np.all(np.isfinite(e.magnetization)) for e in exps)
