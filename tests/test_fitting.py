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
