"""The Jiles-Atherton generator: integrator against solve_ivp, loop physics, data sets."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import CAUSES
from hystctl.diagnosis.generators import jiles_atherton as ja

#: A soft material of moderate squareness (alpha keeps 1 - alpha X > 0.5).
PARAMS = ja.JAParameters(saturation=1.0e6, shape=800.0, coupling=0.3 * 500 / 2.0e6,
                         pinning=500.0, reversibility=0.1)
AMPLITUDE = 6 * 800.0 + 2 * 500.0


def _sine(f: float, cycles: float, n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(cycles * n) + 1) / (n * f)
    return t, AMPLITUDE * np.sin(2 * np.pi * f * t)


def _reference_static(p: ja.JAParameters, h: np.ndarray) -> np.ndarray:
    """solve_ivp (DOP853, rtol 1e-13) of dM/dH_s on each monotone piece of ``h``."""
    vec = p.vector()
    m = np.empty_like(h)
    m[0] = 0.0 if h[0] == 0 else np.nan
    turns = np.flatnonzero(np.diff(np.sign(np.diff(h)))) + 1
    edges = [0, *turns.tolist(), h.size - 1]
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        delta = 1.0 if h[b] > h[a] else -1.0
        sol = solve_ivp(lambda x, y, d=delta: [ja.susceptibility(y[0], x, d, vec)],
                        (h[a], h[b]), [m[a]], t_eval=h[a:b + 1], rtol=1e-13,
                        atol=1e-9 * p.saturation, method="DOP853")
        m[a:b + 1] = sol.y[0]
    return m


def test_static_integrator_matches_solve_ivp():
    # Reference: scipy's adaptive DOP853 at rtol 1e-13 on the same ODE, piece by
    # piece.  The clipped susceptibility has a kink after each turn (where
    # M_an - M_irr changes sign), where the fixed-substep RK4 is first order
    # locally: measured 4e-7 M_s; 1e-5 M_s leaves room for other platforms.
    # (RK45 at atol 1e-6 M_s is itself 7e-5 M_s off at the kink: not a reference.)
    t, h = _sine(1.0, 1.25, 200)
    model = ja.JilesAthertonModel((PARAMS,), (1.0,))
    m = model.magnetization(h)
    ref = _reference_static(PARAMS, h)
    assert np.max(np.abs(m - ref)) < 1e-5 * PARAMS.saturation


def _reference_dynamic(p: ja.JAParameters, f: float, t_eval: np.ndarray) -> np.ndarray:
    """Radau on the (M, H_s) system: dM/dt = D^-1(H(t) - H_s), dH_s/dt = (dM/dt) / chi."""
    vec = p.vector()

    def inverse_dynamic(y: float) -> float:
        mag = abs(y)
        u = 2 * mag / (p.excess + math.sqrt(p.excess**2 + 4 * p.classical * mag)) if mag else 0.0
        return math.copysign(u * u, y)

    def rhs(t, y):
        rate = inverse_dynamic(AMPLITUDE * math.sin(2 * math.pi * f * t) - y[1])
        chi = ja.susceptibility(y[0], y[1], 1.0 if rate >= 0 else -1.0, vec)
        return [rate, rate / max(chi, 1e-12)]

    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [0.0, 0.0], t_eval=t_eval, method="Radau",
                    rtol=1e-8, atol=[1e-6 * p.saturation, 1e-6 * AMPLITUDE], max_step=1e-3 / f)
    return sol.y[0]


def test_dynamic_integrator_converges_to_solve_ivp():
    # The Bertotti step is backward Euler in time: the error against Radau
    # (rtol 1e-8) must fall in proportion to dt (measured 4.3e-4 -> 1.05e-4 M_s
    # for dt / 4; > 2.5 allows for the static part's own error) and be below
    # 5e-4 M_s at 2400 samples per cycle.
    p = replace(PARAMS, classical=2e-7, excess=2e-3)
    errors = []
    for n in (600, 2400):
        t, h = _sine(16.0, 1.25, n)
        m = ja.JilesAthertonModel((p,), (1.0,)).magnetization(h, t)
        ref = _reference_dynamic(p, 16.0, t)
        errors.append(float(np.max(np.abs(m - ref))))
    assert errors[1] < 5e-4 * p.saturation
    assert errors[0] / errors[1] > 2.5


def test_quasi_static_loop_closes_and_branches_are_monotone():
    t, h = _sine(1.0, 3.25)
    model = ja.JilesAthertonModel((PARAMS,), (1.0,))
    m = model.magnetization(h)
    n = 600
    # the major loop repeats itself after the first cycle (to 1e-3 M_s)
    assert np.max(np.abs(m[n // 4 + n:n // 4 + 2 * n] - m[n // 4 + 2 * n:n // 4 + 3 * n])) \
        < 1e-3 * PARAMS.saturation
    # M never moves against the field on a quasi-static branch
    assert np.all(np.diff(m) * np.diff(h) >= -1e-9 * PARAMS.saturation)


def test_step_matches_trajectory():
    p = replace(PARAMS, classical=1e-7, excess=1e-3, creep_exponent=0.05)
    t, h = _sine(4.0, 0.6, 300)
    h = np.concatenate([h, np.full(40, h[-1])])
    t = np.concatenate([t, t[-1] + (np.arange(40) + 1) * (t[1] - t[0])])
    model = ja.JilesAthertonModel((p,), (1.0,))
    whole = model.magnetization(h, t)
    st = model.initial_state(float(h[0]))
    dts = np.concatenate(([0.0], np.diff(t)))
    stepped = np.array([model.step(st, float(x), float(d)) for x, d in zip(h, dts, strict=True)])
    np.testing.assert_allclose(stepped, whole, rtol=0, atol=1e-9 * p.saturation)


def _area(p: ja.JAParameters, f: float) -> float:
    t, h = _sine(f, 2.25)
    m = ja.JilesAthertonModel((p,), (1.0,)).magnetization(h, t)
    from hystctl.measurements import Experiment

    exp = Experiment("loop", h, m, time=t, metadata={"frequency_Hz": str(f)})
    return evidence.loop_metrics(exp, replicates=2).energy_per_cycle.value


def test_dynamic_terms_widen_the_loop_with_frequency():
    static = [_area(PARAMS, f) for f in (1.0, 4.0, 16.0)]
    np.testing.assert_allclose(static, static[0], rtol=1e-6)  # rate independent
    for dyn in ({"classical": 2e-7}, {"excess": 2e-3}):
        areas = [_area(replace(PARAMS, **dyn), f) for f in (1.0, 4.0, 16.0)]
        assert areas[0] > static[0] and np.all(np.diff(areas) > 0), dyn


def test_creep_relaxes_toward_the_anhysteretic_in_holds():
    p = replace(PARAMS, creep_exponent=0.05)
    t = np.arange(1000) * 1e-3
    h = np.interp(t, [0.0, 0.1, 0.2, 1.0], [0.0, -AMPLITUDE, 0.2 * AMPLITUDE, 0.2 * AMPLITUDE])
    m_creep = ja.JilesAthertonModel((p,), (1.0,)).magnetization(h, t)
    m_static = ja.JilesAthertonModel((PARAMS,), (1.0,)).magnetization(h, t)
    hold = t >= 0.2
    assert np.ptp(m_static[hold]) == 0.0
    drift = m_creep[hold] - m_creep[hold][0]
    assert drift[-1] > 0  # on the ascending branch below the anhysteretic: creeps up
    assert np.all(np.diff(m_creep[hold]) >= 0)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_material_scales_are_honoured(seed):
    rng = np.random.default_rng(seed)
    spec = ja.JASpec(coercive_range=(10.0, 1.0e4), saturation_range=(3e4, 3e6))
    p, amplitude = ja.random_material(rng, spec)
    assert 10.0 <= p.pinning <= 1.0e4 and 3e4 <= p.saturation <= 3e6
    assert amplitude == pytest.approx(6 * p.shape + 2 * p.pinning)


def test_generated_set_follows_the_material_scale():
    # a fixed scale: the measured coercive field is of the order of k (JA's H_c is a
    # fraction of k set by a, alpha and c) and the major loop nears saturation
    spec = ja.JASpec(seed=5, coercive_range=(2000.0, 2000.0), saturation_range=(1e6, 1e6))
    ds = ja.generate(spec)
    assert [e.name for e in ds.experiments] == ["major_1Hz", "major_4Hz", "major_16Hz",
                                               "minor_moderate_1Hz", "minor_biased_1Hz",
                                               "dwell_a", "dwell_b"]
    major = evidence.loop_metrics(ds.experiments[0], replicates=20)
    assert 0.2 * 2000.0 < major.coercive_field.value < 2.0 * 2000.0
    assert 0.6e6 < major.magnetization_amplitude.value < 1.0e6


def test_generate_is_deterministic_per_seed():
    a = ja.generate(ja.JASpec(effect="sensor_offset", seed=11))
    b = ja.generate(ja.JASpec(effect="sensor_offset", seed=11))
    c = ja.generate(ja.JASpec(effect="sensor_offset", seed=12))
    for x, y in zip(a.experiments, b.experiments, strict=True):
        np.testing.assert_array_equal(x.magnetization, y.magnetization)
        np.testing.assert_array_equal(x.strain, y.strain)
    assert a.strength == b.strength
    assert not np.array_equal(a.experiments[0].magnetization, c.experiments[0].magnetization)


@pytest.mark.parametrize("effect", [c for c in CAUSES if c != "lognormal_coercivity"])
def test_each_effect_is_hidden_at_the_drawn_size(effect):
    # the strength is scaled until the effect's RMS change is U(1.5, 3) noise sigmas
    ds = ja.generate(ja.JASpec(effect=effect, seed=4))
    assert 1.5 * 0.95 <= ds.strength["effect_rms_over_noise"] <= 3.0 * 1.05


def test_two_phase_pinning_is_a_different_loop():
    ds = ja.generate(ja.JASpec(effect="lognormal_coercivity", seed=4))
    assert 1.0 / 6.0 <= ds.strength["pinning_ratio"] <= 1.0 / 3.0
    assert ds.strength["effect_rms_over_noise"] > 3.0  # a change of loop shape, not subtle


def test_bad_spec_is_rejected_by_name():
    with pytest.raises(ValueError, match="JASpec.effect"):
        ja.JASpec(effect="eddy")
    with pytest.raises(ValueError, match="JAParameters.pinning"):
        ja.JAParameters(pinning=-1.0)
