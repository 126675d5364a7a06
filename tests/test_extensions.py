"""Each model extension reduces to the base model at zero strength, and acts when on."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.models.extensions import (
    QuarticMagnetostriction,
    RateDependentHEM,
    SensorDelay,
    SensorOffset,
    lognormal_coercivity,
    quasi_static,
)
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

Q = QuadratureSettings(32, 32, 8, 4.0)
T = np.linspace(0.0, 0.5, 600)
H = 8e4 * np.sin(2 * np.pi * 4.0 * T)


@pytest.fixture(scope="module")
def base():
    return quasi_static(TERFENOL_D, Q)


def test_zero_strength_is_the_base_model(base) -> None:
    # exact reductions: the extension code path with strength 0 must give the base
    # model to round-off (1e-6 A/m on M ~ 5e5 A/m)
    m0 = base.magnetization(H, T)
    for ext in (RateDependentHEM(base, 0.0), SensorDelay(base, 0.0),
                QuarticMagnetostriction(base, 0.0), SensorOffset(base, 0.0)):
        np.testing.assert_allclose(ext.magnetization(H, T), m0, atol=1e-6)
        np.testing.assert_allclose(ext.strain(m0), base.strain(m0), rtol=1e-12)


def test_rate_sweep_matches_step_by_step(base) -> None:
    ext = RateDependentHEM(base, 2e-5)
    whole = ext.magnetization(H, T)
    st = ext.initial_state(float(H[0]))
    dts = np.concatenate(([0.0], np.diff(T)))
    steps = np.array([ext.step(st, float(h), float(d)) for h, d in zip(H, dts, strict=True)])
    np.testing.assert_allclose(steps, whole, atol=1e-6)


def test_rate_dependence_widens_the_loop_with_frequency(base) -> None:
    # loop area |sum M dH| must grow with frequency for tau > 0 (eddy-current loss)
    ext = RateDependentHEM(base, 2e-5)
    areas = []
    for f in (1.0, 16.0):
        t = np.arange(1200) / (600 * f)
        h = 8e4 * np.sin(2 * np.pi * f * t)
        m = ext.magnetization(h, t)
        areas.append(abs(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(h))))
    assert areas[1] > 1.05 * areas[0]


def test_delay_is_a_time_shift(base) -> None:
    ext = SensorDelay(base, 0.01)
    m0 = base.magnetization(H, T)
    m = ext.magnetization(H, T)
    # 0.01 s is 12 samples of 1/1199 s... compare against the interpolated base
    np.testing.assert_allclose(m, np.interp(T - 0.01, T, m0), atol=1e-9)
    st = ext.initial_state(float(H[0]))
    dts = np.concatenate(([0.0], np.diff(T)))
    steps = np.array([ext.step(st, float(h), float(d)) for h, d in zip(H, dts, strict=True)])
    np.testing.assert_allclose(steps, m, atol=1e-6)


def test_quartic_strain() -> None:
    base = quasi_static(TERFENOL_D, Q)
    m = np.array([0.0, 1e5, 5e5])
    ext = QuarticMagnetostriction(base, -1e-28)
    np.testing.assert_allclose(ext.strain(m), TERFENOL_D.magnetoelastic_coupling * m**2
                               - 1e-28 * m**4)


def test_lognormal_small_spread_tends_to_normal() -> None:
    # (10) with small b tends to a normal (9) with coercive_spread = 4 mean^2 b^2
    # (std of ln Hc is sqrt(2) b); at b = 0.05 the densities differ by O(b): 2 % of range
    from dataclasses import replace

    mean, b = 3e4, 0.05
    p = replace(TERFENOL_D, coercive_field_mean=mean, coercive_spread=4 * mean**2 * b**2)
    m_norm = quasi_static(p, Q).magnetization(H)
    m_log = lognormal_coercivity(p, Q, b).magnetization(H)
    assert np.sqrt(np.mean((m_log - m_norm) ** 2)) < 0.02 * np.ptp(m_norm)
