"""The homogenized energy model (14): fast compiled step against the plain reference.

The reference is :meth:`HomogenizedEnergyModel.step_reference` (vectorized rule
(8) over every relay, written independently of the sorted-threshold walk).  The
tolerance 1e-9 is the issue's; it is applied relative to the magnetization
scale (the saturated irreversible magnetization), because both implementations
round an N-term weighted sum, whose absolute error is set by that scale and not
by the current M (which passes through zero).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hystctl.models.densities import (
    composite_gauss_legendre,
    interaction_density,
    lognormal_coercive_density,
    normal_coercive_density,
    relay_grid,
)
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings

SMALL = QuadratureSettings(coercive_points=8, interaction_points=8, points_per_panel=4)
FULL = QuadratureSettings()  # 32 x 32


@pytest.fixture(scope="module")
def model() -> HomogenizedEnergyModel:
    return HomogenizedEnergyModel(TERFENOL_D, SMALL)


@pytest.fixture(scope="module")
def model32() -> HomogenizedEnergyModel:
    return HomogenizedEnergyModel(TERFENOL_D, FULL)


def _reference(model: HomogenizedEnergyModel, field: np.ndarray) -> np.ndarray:
    st_ = model.initial_state(float(field[0]))
    return np.array([model.step_reference(st_, float(h)) for h in field])


def _drive(seed: int, n: int, amplitude: float) -> np.ndarray:
    """A random drive with many reversals and nested minor loops [A/m]."""
    rng = np.random.default_rng(seed)
    knots = rng.uniform(-amplitude, amplitude, size=n // 10 + 2)
    knots *= rng.uniform(0.05, 1.0, size=knots.size)  # minor loops of all sizes
    x = np.linspace(0, knots.size - 1, n)
    return np.interp(x, np.arange(knots.size), knots)


@given(
    seed=st.integers(0, 2**31 - 1),
    amplitude=st.floats(1e2, 6e4),
    kind=st.sampled_from(["demagnetized", "positive", "negative"]),
)
def test_fast_step_matches_reference(seed: int, amplitude: float, kind: str) -> None:
    params = HEMParameters(**{**TERFENOL_D.__dict__, "initial_orientation": kind})
    m = HomogenizedEnergyModel(params, SMALL)
    field = _drive(seed, 400, amplitude)
    ref = _reference(m, field)
    st_ = m.initial_state(float(field[0]))
    fast = np.array([m.step(st_, float(h)) for h in field])
    scale = m.saturation_irreversible
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * scale)
    # the whole-trajectory loop gives the same numbers as the per-sample fast step
    np.testing.assert_array_equal(m.magnetization(field), fast)


def test_fast_step_long_run_no_drift(model32: HomogenizedEnergyModel) -> None:
    # 20 000 samples of a 32 x 32 model through ~2000 reversals: the incremental
    # sum would drift without its periodic exact recomputation.
    field = _drive(7, 20_000, 5e4)
    fast = model32.magnetization(field)
    st_ = model32.initial_state(float(field[0]))
    ref = np.array([model32.step_reference(st_, float(h)) for h in field])
    np.testing.assert_allclose(fast, ref, rtol=0, atol=1e-9 * model32.saturation_irreversible)
    # and the state agrees relay by relay at the end
    st_fast = model32.initial_state(float(field[0]))
    for h in field:
        model32.step(st_fast, float(h))
    np.testing.assert_array_equal(st_fast.orientation, st_.orientation)


def test_magnetization_leaves_given_state_untouched(model: HomogenizedEnergyModel) -> None:
    st_ = model.initial_state(0.0)
    model.step(st_, 3e4)
    before = st_.copy()
    model.magnetization(np.linspace(3e4, -3e4, 50), state=st_)
    np.testing.assert_array_equal(st_.orientation, before.orientation)
    assert st_.field == before.field
    assert model.magnetization(np.empty(0)).size == 0


def test_copy_is_independent(model: HomogenizedEnergyModel) -> None:
    st_ = model.initial_state(0.0)
    snap = st_.copy()
    model.step(st_, 2e4)
    assert not np.array_equal(st_.orientation, snap.orientation)
    assert model.step(snap, 0.0) == pytest.approx(model.output(model.initial_state(0.0)))


def test_step_reference_then_fast_step_stays_consistent(model: HomogenizedEnergyModel) -> None:
    # Mixing the two steps on one state: step_reference invalidates the cached sum.
    field = _drive(3, 200, 4e4)
    st_a, st_b = model.initial_state(0.0), model.initial_state(0.0)
    for k, h in enumerate(field):
        a = model.step(st_a, float(h)) if k % 2 else model.step_reference(st_a, float(h))
        b = model.step_reference(st_b, float(h))
        assert a == pytest.approx(b, abs=1e-9 * model.saturation_irreversible)


@given(seed=st.integers(0, 2**31 - 1), lo=st.floats(-4e4, 4e4), span=st.floats(10.0, 4e4))
def test_minor_loops_close(seed: int, lo: float, span: float) -> None:
    # Return-point memory of the Preisach-type relay model: after any history,
    # cycling between two fields returns every relay to the same orientation from
    # the first cycle on, so M repeats (to the round-off of the incremental sum,
    # ~1e-15 of the scale; 1e-12 leaves margin).
    m = HomogenizedEnergyModel(TERFENOL_D, SMALL)
    history = _drive(seed, 100, 5e4)
    hi = lo + span
    cycle = np.concatenate([np.linspace(lo, hi, 20), np.linspace(hi, lo, 20)])
    state = m.initial_state(float(history[0]))
    for h in history:
        m.step(state, float(h))
    cycles, ends = [], []
    for _ in range(3):
        cycles.append(np.array([m.step(state, float(h)) for h in cycle]))
        ends.append(state.orientation.copy())
    np.testing.assert_array_equal(ends[0], ends[1])
    np.testing.assert_array_equal(ends[1], ends[2])
    atol = 1e-12 * m.saturation_irreversible
    np.testing.assert_allclose(cycles[1], cycles[2], rtol=0, atol=atol)
    assert cycles[0][-1] == pytest.approx(cycles[1][-1], abs=atol)


def test_determinism(model32: HomogenizedEnergyModel) -> None:
    field = _drive(11, 3000, 5e4)
    a = model32.magnetization(field)
    b = model32.magnetization(field)
    np.testing.assert_array_equal(a, b)


def test_monotone_along_branches(model32: HomogenizedEnergyModel) -> None:
    # (14) with slope > 0 and up-only switching on a rising field: M never decreases.
    up = np.linspace(-6e4, 6e4, 4001)
    out = model32.magnetization(np.concatenate([up, up[::-1]]))
    assert np.all(np.diff(out[: up.size]) > 0)
    assert np.all(np.diff(out[up.size:]) < 0)


def test_affine_between_switches(model32: HomogenizedEnergyModel) -> None:
    # Far past saturation no relay switches: M is affine with the model's slope.
    out = model32.magnetization(np.array([0.0, 2e5, 3e5, 4e5]))
    assert (out[3] - out[2]) / 1e5 == pytest.approx(model32.slope, rel=1e-9)
    # every relay up: M = slope H + offset + saturated irreversible part
    assert out[3] == pytest.approx(
        model32.slope * 4e5 + model32.offset + model32.saturation_irreversible, rel=1e-12
    )


def test_relay_arrays_are_the_grid_flattened_and_sorted(model: HomogenizedEnergyModel) -> None:
    # The public surface the inverse, loop, fit and extensions read: exact
    # reorderings of the grid, so equality is exact.
    r = model.relays
    assert np.array_equal(r.up, model.grid.up_thresholds.ravel())
    assert np.array_equal(r.down, model.grid.down_thresholds.ravel())
    assert np.array_equal(r.weights, model.grid.weights.ravel())
    assert np.array_equal(r.sorted_thresholds[0], r.up[r.order[0]])
    assert np.array_equal(r.sorted_thresholds[1], r.down[r.order[1]])
    assert np.all(np.diff(r.sorted_thresholds, axis=1) >= 0.0)
    assert r.order.dtype == np.int64 and r.sorted_thresholds.flags.c_contiguous
    expected = (r.sorted_thresholds, r.order, r.weights)
    assert all(a is b for a, b in zip(r.kernel_args, expected, strict=True))


def test_time_shape_checked(model: HomogenizedEnergyModel) -> None:
    with pytest.raises(ValueError, match="time has shape"):
        model.magnetization(np.zeros(5), time=np.zeros(4))


# --- Quadrature and densities of (12)-(14) -------------------------------------------


@pytest.mark.parametrize("per_panel", [2, 4, 8])
def test_composite_gauss_legendre_is_exact_to_degree_2n_minus_1(per_panel: int) -> None:
    # An n-point Gauss-Legendre rule integrates every polynomial of degree <= 2n - 1
    # exactly on each panel, hence the composite rule on the whole interval; at
    # degree 2n it is not.  1e-12: round-off of a few-dozen-term sum of O(10) values.
    lower, upper, panels = -1.3, 2.1, 3
    nodes, weights = composite_gauss_legendre(lower, upper, panels * per_panel, per_panel)
    assert nodes.size == panels * per_panel and np.all(np.diff(nodes) > 0)
    assert lower < nodes[0] and nodes[-1] < upper
    assert weights.sum() == pytest.approx(upper - lower, rel=1e-14)
    rng = np.random.default_rng(per_panel)
    for degree in range(2 * per_panel):
        coef = rng.normal(size=degree + 1)
        p = np.polynomial.Polynomial(coef)
        exact = p.integ()(upper) - p.integ()(lower)
        assert weights @ p(nodes) == pytest.approx(exact, rel=1e-12, abs=1e-12), degree
    # Degree 2n fails: P_n^2 (Legendre) vanishes at the n nodes of one panel on [-1, 1]
    # but integrates to 2 / (2n + 1).
    x1, w1 = composite_gauss_legendre(-1.0, 1.0, per_panel, per_panel)
    pn2 = np.polynomial.Legendre.basis(per_panel)(x1) ** 2
    assert abs(w1 @ pn2) < 1e-12
    assert abs(w1 @ pn2 - 2 / (2 * per_panel + 1)) > 0.05


def test_densities_are_equations_9_to_11() -> None:
    # (9) exp(-(Hc - Hc_bar)^2 / b), (10) exp(-[ln(Hc/Hc_bar) / 2b]^2),
    # (11) exp(-He^2 / b_bar): 1 at the centre, 1/e one "spread" away.
    mean, b, b_log, b_bar = 300.0, 1e8, 0.4, 8e8
    assert normal_coercive_density(np.array([mean]), mean, b)[0] == 1.0
    np.testing.assert_allclose(
        normal_coercive_density(np.array([mean - b**0.5, mean + b**0.5]), mean, b),
        np.exp(-1.0), rtol=1e-14)
    assert lognormal_coercive_density(np.array([mean]), mean, b_log)[0] == 1.0
    np.testing.assert_allclose(
        lognormal_coercive_density(mean * np.exp([-2 * b_log, 2 * b_log]), mean, b_log),
        np.exp(-1.0), rtol=1e-14)
    assert interaction_density(np.array([0.0]), b_bar)[0] == 1.0
    np.testing.assert_allclose(interaction_density(np.array([-b_bar**0.5, b_bar**0.5]), b_bar),
                               np.exp(-1.0), rtol=1e-14)


@pytest.mark.parametrize("truncation", [2.0, 4.0])
def test_truncation_width(truncation: float) -> None:
    # The interaction domain is [-t sigma_e, t sigma_e], sigma_e = sqrt(b_bar/2), so
    # the quadrature of (11) is the Gaussian integral over +-t standard deviations,
    # sqrt(pi b_bar) erf(t / sqrt 2) (Gaussian over 8 panels of 8 points: 1e-10);
    # the coercive domain of (9) is [max(0, Hc_bar - t sigma), Hc_bar + t sigma].
    from math import erf, sqrt

    q = QuadratureSettings(64, 64, truncation=truncation)
    grid = relay_grid(TERFENOL_D, q)
    sigma_e = sqrt(TERFENOL_D.interaction_spread / 2)
    he, ve = composite_gauss_legendre(-truncation * sigma_e, truncation * sigma_e, 64,
                                     q.points_per_panel)
    np.testing.assert_array_equal(grid.interaction_fields, he)
    mass = ve @ interaction_density(he, TERFENOL_D.interaction_spread)
    assert mass == pytest.approx(sqrt(np.pi * TERFENOL_D.interaction_spread)
                                 * erf(truncation / sqrt(2)), rel=1e-10)
    sigma = sqrt(TERFENOL_D.coercive_spread / 2)
    lower = max(0.0, TERFENOL_D.coercive_field_mean - truncation * sigma)
    upper = TERFENOL_D.coercive_field_mean + truncation * sigma
    hc, _ = composite_gauss_legendre(lower, upper, 64, q.points_per_panel)
    np.testing.assert_array_equal(grid.coercive_fields, hc)
    assert lower < hc.min() and hc.max() < upper
    # Lognormal (10): the rule runs in ln(Hc/Hc_bar) over +-t sqrt(2) b.
    logn = HEMParameters(coercive_density="lognormal", coercive_log_spread=0.5)
    hc_l = relay_grid(logn, q).coercive_fields
    half = truncation * sqrt(2) * 0.5
    x, _ = composite_gauss_legendre(-half, half, 64, q.points_per_panel)
    np.testing.assert_allclose(hc_l, logn.coercive_field_mean * np.exp(x), rtol=1e-15)
