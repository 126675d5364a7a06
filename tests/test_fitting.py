"""Generic least squares (hystctl.fitting) and the HEM identifiable parametrization."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hystctl.errors import ConfigError, FitError
from hystctl.fitting import (
    FitParameter,
    fit_model,
    hem_combinations,
    hem_parametrization,
    loop_coercivity,
    positive_interval_reason,
)
from hystctl.measurements import Experiment
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings

Q16 = QuadratureSettings(16, 16)


def _loop(params=TERFENOL_D, q=Q16, amp=8e4, n=600) -> Experiment:
    t = np.arange(n) / (0.8 * n)
    h = amp * np.sin(2 * np.pi * t)
    model = HomogenizedEnergyModel(params, q)
    m = model.magnetization(h)
    return Experiment(name="loop", field=h, magnetization=m, time=t, strain=model.strain(m))


def test_m_depends_on_c_eta_mr_only_through_two_combinations() -> None:
    # (14) with eps = 0: (C, eta, M_R) -> (kC, k eta, M_R/k) leaves M unchanged.
    base = _loop()
    k = 3.7
    scaled = replace(TERFENOL_D, density_scale=k * TERFENOL_D.density_scale,
                     reciprocal_slope=k * TERFENOL_D.reciprocal_slope,
                     remanence=TERFENOL_D.remanence / k)
    np.testing.assert_allclose(_loop(scaled).magnetization, base.magnetization, rtol=1e-12)


def test_full_fit_finds_the_c_eta_mr_null_direction() -> None:
    # Fitting C, eta and M_R together: the SVD must report their product direction.
    exp = _loop()

    def build(v):
        return HomogenizedEnergyModel(replace(TERFENOL_D, density_scale=v["C"],
                                              reciprocal_slope=v["eta"], remanence=v["M_R"]), Q16)

    pars = [FitParameter("C", 2.6e-8, 1e-9, 1e-6), FitParameter("eta", 13.0, 1.0, 100.0),
            FitParameter("M_R", 3.5e4, 1e3, 1e6)]
    res = fit_model(build, pars, [exp], use_strain=False)
    nulls = res.identifiability.null_directions
    assert len(nulls) == 1 and nulls[0].relative_singular_value < 1e-6
    loads = nulls[0].loadings
    # Null direction in log coordinates is (1, 1, -1)/sqrt(3).
    np.testing.assert_allclose([loads["C"], loads["eta"], loads["M_R"]],
                               np.array([1, 1, -1]) / np.sqrt(3), atol=1e-3)
    assert all(res.confidence[n] is None for n in ("C", "eta", "M_R"))
    # The identifiable combinations are recovered exactly from noise-free data.
    v = res.values
    assert v["C"] / v["eta"] == pytest.approx(TERFENOL_D.density_scale / 14.0, rel=1e-6)
    assert v["C"] * v["M_R"] == pytest.approx(TERFENOL_D.density_scale * 3.7e4, rel=1e-6)


def test_hem_parametrization_reproduces_the_model() -> None:
    build = hem_parametrization(TERFENOL_D, Q16)
    m = build(hem_combinations(TERFENOL_D)).magnetization(_loop().field)
    np.testing.assert_allclose(m, _loop().magnetization, rtol=1e-12)
    with pytest.raises(ConfigError, match="kernel_strain"):
        hem_parametrization(replace(TERFENOL_D, kernel_strain=1e-4))


def test_linear_parameter_interval_covers_the_truth() -> None:
    # zeta enters the strain linearly, so its Jacobian interval is exact: over 20
    # noise seeds a 95 % interval must cover the truth about 19 times.  Binomial:
    # P(at most 15 of 20 | p = 0.95) ~ 0.3 %, so requiring >= 16 rarely fails by chance
    # (the seeds are fixed anyway) yet catches a mis-scaled covariance.
    fixed = {k: v for k, v in hem_combinations(TERFENOL_D).items() if k != "zeta"}
    build = hem_parametrization(TERFENOL_D, Q16)
    clean = _loop()
    covered = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        noisy = clean.strain + 0.005 * np.ptp(clean.strain) * rng.standard_normal(len(clean))
        res = fit_model(build, [FitParameter("zeta", 3e-15, 1e-16, 1e-13)],
                        [clean.with_(strain=noisy)], fixed=fixed)
        covered += abs(res.values["zeta"] - 4.5e-15) <= res.confidence["zeta"]
        assert res.rmse["strain"].percent < 0.6  # the noise is 0.5 % of range
    assert covered >= 16, covered


def test_unconverged_fit_raises_with_cost() -> None:
    exp = _loop()
    with pytest.raises(FitError, match="final cost"):
        fit_model(hem_parametrization(TERFENOL_D, Q16),
                  [FitParameter("zeta", 3e-15, 1e-16, 1e-13),
                   FitParameter("b", 5e7, 1e6, 1e10)], [exp],
                  fixed={k: v for k, v in hem_combinations(TERFENOL_D).items()
                         if k not in ("zeta", "b")}, max_nfev=1)


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(initial=5.0, lower=1.0, upper=2.0), "outside"),
    (dict(initial=1.0, lower=2.0, upper=1.0), "below"),
    (dict(initial=1.0, lower=0.0, upper=2.0), "log parameter"),
])
def test_bad_fit_parameter(kwargs, fragment) -> None:
    with pytest.raises(ConfigError, match=fragment):
        FitParameter("p", **kwargs)


def test_loop_coercivity_of_a_shifted_line() -> None:
    h = np.linspace(-10, 10, 21)
    exp = Experiment(name="x", field=np.concatenate([h, h[::-1]]),
                     magnetization=np.concatenate([h - 2.5, h[::-1] + 2.5]))
    assert loop_coercivity(exp) == pytest.approx(2.5)


def test_observable_parametrization_reproduces_the_model() -> None:
    # (14) rewritten as M = chi (H + <H_e>_w) + M_irr <Delta>_w is an identity, so the
    # observable builder at hem_observables(p) must give p's M and strain to round-off
    # (1e-12: a few ulps through C = chi eta / sum(w), M_R = M_irr / (C sum(w))).
    from hystctl.fitting import hem_observable_parametrization, hem_observables

    ref = _loop()
    model = hem_observable_parametrization(TERFENOL_D, Q16)(hem_observables(TERFENOL_D, Q16))
    m = model.magnetization(ref.field)
    np.testing.assert_allclose(m, ref.magnetization, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(model.strain(m), ref.strain, rtol=1e-12)
    with pytest.raises(ConfigError, match="kernel_strain"):
        hem_observable_parametrization(replace(TERFENOL_D, kernel_strain=1e-4))


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.8])
def test_autocorrelation_factor_of_ar1(rho: float) -> None:
    # AR(1) x_t = rho x_{t-1} + e_t has rho_l = rho^l, so the integrated
    # autocorrelation 1 + 2 sum rho^l = (1 + rho)/(1 - rho) (closed form; the sum
    # stops at max_lag = 20 where rho^21 < 1e-2).  With 4 x 50000 samples the
    # estimated rho_l have standard error ~ 1/sqrt(2e5) ~ 2e-3 each; summed over
    # up to 20 lags (times 2) that is < 0.1 absolute, hence the tolerance below.
    from hystctl.fitting import autocorrelation_factor

    rng = np.random.default_rng(7)
    segs = []
    for _ in range(4):
        e = rng.standard_normal(50_000)
        x = np.empty_like(e)
        x[0] = e[0] / np.sqrt(1 - rho**2)
        for t in range(1, e.size):
            x[t] = rho * x[t - 1] + e[t]
        segs.append(x)
    expected = (1 + rho) / (1 - rho)
    assert autocorrelation_factor(segs) == pytest.approx(expected, abs=0.1 + 0.03 * expected)


def test_variable_projection_amplitudes_are_the_least_squares_optimum() -> None:
    # For a fixed shape (Hc_bar, b, b_bar), (14) is linear in chi, M_irr and the
    # strain linear in zeta.  Noiseless data at the true shape: the projected
    # amplitudes are the truth and the cost is 0 (round-off, 1e-9 relative).
    from hystctl.fitting import HEMVariableProjection, hem_observables

    truth = hem_observables(TERFENOL_D, Q16)
    exp = _loop()
    vp = HEMVariableProjection(TERFENOL_D, Q16, [exp])
    proj = vp.project(truth)
    for name in ("chi", "M_irr", "zeta"):
        assert proj.values[name] == pytest.approx(truth[name], rel=1e-9), name
    assert proj.cost < 1e-20
    # Noisy data at a shape off the truth: the projected amplitudes must equal the
    # generic least-squares optimum of fit_model over (chi, M_irr, zeta) with the
    # shape held (same scaled cost).  With the shape held the residuals are smooth in
    # the amplitudes, so fit_model runs with a small finite-difference step (1e-7)
    # and ftol = xtol = 1e-10: agreement to 1e-6 relative in the values, 1e-9 in the
    # cost is expected.
    from hystctl.fitting import hem_observable_parametrization

    rng = np.random.default_rng(3)
    noise = 0.005 * rng.standard_normal((2, len(exp)))
    noisy = exp.with_(magnetization=exp.magnetization + noise[0] * np.ptp(exp.magnetization),
                      strain=exp.strain + noise[1] * np.ptp(exp.strain))
    shape = {"Hc_bar": 500.0, "b": 1.2e8, "b_bar": 7.5e8}
    vp = HEMVariableProjection(TERFENOL_D, Q16, [noisy])
    proj = vp.project(shape)
    pars = [FitParameter(n, truth[n], truth[n] / 10, truth[n] * 10)
            for n in ("chi", "M_irr", "zeta")]
    res = fit_model(hem_observable_parametrization(TERFENOL_D, Q16), pars, [noisy],
                    fixed=shape, ftol=1e-10, xtol=1e-10, gtol=1e-10, max_nfev=200,
                    diff_step=1e-7)
    for name in ("chi", "M_irr", "zeta"):
        assert proj.values[name] == pytest.approx(res.values[name], rel=1e-6), name
    assert proj.cost == pytest.approx(res.cost, rel=1e-9)


def test_projected_search_finds_the_shape_of_noiseless_data() -> None:
    # Global search (grid + Nelder-Mead) on noiseless data must land in the true
    # basin: the widths b, b_bar within 2 % (the grid spans factors 400-600 and the
    # data determine the widths to ~0.1 % without noise; 2 % allows for the relay
    # staircase of a 16 x 16 quadrature).
    from hystctl.fitting import HEMVariableProjection, hem_shape_grid

    exp = _loop()
    vp = HEMVariableProjection(TERFENOL_D, Q16, [exp])
    best = vp.search(hem_shape_grid([exp], TERFENOL_D, points=(4, 8, 10)), refine=2)[0]
    assert best.values["b"] == pytest.approx(1e8, rel=0.02)
    assert best.values["b_bar"] == pytest.approx(8e8, rel=0.02)


@pytest.mark.parametrize(("value", "half", "refused"), [
    (755.5, 790.0, True),    # configs/fit-steel.yaml's old b: 755 +- 790 reaches -34
    (1.0, 1.0, True),        # reaching exactly zero is refused too
    (268.6, 1056.8, True),   # the default fit's old Hc_bar +- 1.1e3
    (1e8, 7.8e6, False),     # a well-determined b: 8 % half-width
    (1.0, 0.999, False),
])
def test_positive_interval_rule(value: float, half: float, refused: bool) -> None:
    # A positive quantity's +- interval that reaches zero or below is never reported.
    why = positive_interval_reason(value, half)
    assert (why is not None) == refused
    if refused:
        assert "reaching below zero" in why and f"{half:.3g}" in why


def test_a_fit_is_the_same_digit_for_digit_on_one_thread_and_on_four() -> None:
    # The Jacobian's columns (and the covariance's central differences) are independent
    # model runs evaluated on hystctl.runtime.evaluation_threads threads; each run is
    # computed by one thread from the same inputs, so the fit must not change in any
    # digit with the thread count (exact equality: there is no tolerance to give).
    from hystctl.runtime import evaluation_threads, evaluations_limited

    exp = _loop()
    noisy = exp.with_(magnetization=exp.magnetization + 50.0 * np.sin(7.0 * exp.field / 8e4))
    build = hem_parametrization(TERFENOL_D, Q16)
    start = hem_combinations(TERFENOL_D)
    pars = [FitParameter(k, 1.2 * start[k], 0.1 * start[k], 10.0 * start[k])
            for k in ("Hc_bar", "b")]
    fixed = {k: v for k, v in start.items() if k not in ("Hc_bar", "b")}
    runs = []
    for threads in (1, 4):
        with evaluations_limited(threads):
            assert evaluation_threads() == threads
            runs.append(fit_model(build, pars, [noisy], fixed=fixed, use_strain=False,
                                  lattice=None))
    one, four = runs
    assert one.values == four.values and one.nfev == four.nfev
    np.testing.assert_array_equal(one.jacobian, four.jacobian)
    np.testing.assert_array_equal(one.covariance, four.covariance)
