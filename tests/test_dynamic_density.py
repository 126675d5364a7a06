"""The joint density + dynamic-loss fit (hystctl.diagnosis.dynamic_density).

Data: the issue-10 blind generator (Jiles-Atherton + Bertotti dynamic field,
:mod:`hystctl.diagnosis.generators.multifrequency`), a hysteresis family the
diagnosis does not fit, at a silicon-steel scale.  The references are the data's own
loop areas (model-free) and the generator's noise level, never a value of our fit.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis import density as dens
from hystctl.diagnosis.dynamic_density import (
    DynamicDensityFitter,
    effective_field,
    smeared_grid,
    smoothed_rate,
)
from hystctl.diagnosis.evidence import cycle_energy
from hystctl.diagnosis.generators.multifrequency import MultiFrequencySpec, generate

SETTINGS = dens.DensitySettings(history="as_recorded", weighting="pooled")


@pytest.fixture(scope="module")
def steel():
    """Three loops at 100-200 Hz, silicon-steel scale (pinning 40-60 A/m, M_s 1.2-1.6e6)."""
    ds = generate(MultiFrequencySpec(effect="rate_dependence", seed=2,
                                     coercive_range=(40.0, 60.0),
                                     saturation_range=(1.2e6, 1.6e6)))
    exps = sorted(ds.experiments, key=lambda e: e.frequency)
    return ds, exps[:2], exps[2]


def test_one_sub_relay_per_cell_is_the_density_grid(steel) -> None:
    _, train, _ = steel
    g = smeared_grid(train, SETTINGS, sub=1)
    cells = dens.data_cells(train, SETTINGS)
    # the same positions, through asinh and back (round-off only)
    np.testing.assert_allclose(g.coercive_fields, cells.coercive_fields, rtol=1e-12)
    np.testing.assert_allclose(g.interaction_fields, cells.interaction_fields, rtol=1e-12,
                               atol=1e-12 * float(np.max(np.abs(cells.interaction_fields))))
    np.testing.assert_array_equal(g.expand, np.eye(cells.coercive_fields.size))


def test_sub_relays_conserve_each_cells_weight_and_can_switch(steel) -> None:
    _, train, _ = steel
    g = smeared_grid(train, SETTINGS, sub=4)
    np.testing.assert_allclose(g.expand.sum(axis=0), 1.0, rtol=1e-12)  # no weight lost
    assert np.all((g.expand > 0).sum(axis=1) == 1)  # each sub-relay in one cell
    h_max = max(float(np.max(np.abs(e.field))) for e in train)
    assert np.all(g.coercive_fields > 0)
    assert np.all(g.coercive_fields + np.abs(g.interaction_fields) <= h_max * (1 + 1e-9))
    assert g.coercive_fields.size > 8 * g.expand.shape[1]  # most of the 16 are kept


def test_smoothed_rate_follows_the_true_rate_through_the_noise() -> None:
    """A closed loop M = M_s sin(2 pi f t) with 0.3 % noise (the generator's level): the
    raw rate's error is about half the signal; the smoothed one has under a third of the
    raw error and no bias: its regression on the exact 2 pi f M_s cos(2 pi f t) has slope
    1 within 2 % (the Savitzky-Golay bias at 11 of the 500 samples a cycle is about
    0.5 %; the noise's share of the slope about 1 %)."""
    from hystctl.measurements import Experiment

    f, n = 150.0, 1000
    t = np.arange(n + 1) / (500 * f)
    m_s = 1e6
    m = m_s * np.sin(2 * np.pi * f * t) + np.random.default_rng(0).normal(0, 0.003 * 2 * m_s,
                                                                         n + 1)
    h = 100.0 * np.cos(2 * np.pi * f * t)  # starts and ends at its maximum: a closed loop
    e = Experiment(name="sine.csv", field=h, magnetization=m, time=t)
    exact = 2 * np.pi * f * m_s * np.cos(2 * np.pi * f * t)
    scale = float(np.sqrt(np.mean(exact**2)))
    raw = float(np.sqrt(np.mean((np.gradient(m, t) - exact) ** 2))) / scale
    smooth = float(np.sqrt(np.mean((smoothed_rate(e) - exact) ** 2))) / scale
    r = smoothed_rate(e)
    assert smooth < raw / 3
    assert float(r @ exact / (exact @ exact)) == pytest.approx(1.0, abs=0.02)
    np.testing.assert_allclose(effective_field(e, exact, 1e-8, 0.0), h - 1e-8 * exact)


@pytest.mark.slow
def test_density_with_dynamics_predicts_the_held_out_loop_area(steel) -> None:
    """The blind case of issue 10: fitted at the two lower frequencies, the classical
    member must predict the growth of the loop area to the highest frequency within the
    data's own growth x (1 +- 15 %: the engine's loop-area gate on this set allowed
    3.7 points of 27, 14 %, measured 2026-12-17; the fit gave +26.8 % for +27.0 %), and
    its held-out RMSE must come down to the noise (the generator's 0.3 % of the range;
    2x allows for the model-form error)."""
    ds, train, held = steel
    fitter = DynamicDensityFitter(train, {"time_constant": 1e-8})
    static = fitter.static()
    fit = fitter.fit("classical", [{"time_constant": 1e-8}],
                     {"time_constant": (1e-10, 1e-6)})
    assert fit.cost < static.cost
    w = lambda m, e: cycle_energy(e.field, m)  # noqa: E731
    data = w(held.magnetization, held) / w(train[0].magnetization, train[0]) - 1.0
    model = fit.model()
    grown = (w(model.magnetization(held.field, held.time), held)
             / w(model.magnetization(train[0].field, train[0].time), train[0]) - 1.0)
    assert grown == pytest.approx(data, rel=0.15), (grown, data)
    span = float(np.ptp(np.concatenate([e.magnetization for e in (*train, held)])))
    rmse = float(np.sqrt(np.mean((model.magnetization(held.field, held.time)
                                  - held.magnetization) ** 2))) / span
    assert rmse < 2 * 0.003
    # the static density misses the dynamic loss: measured 1.82 % against 0.32 % for the
    # refit (2026-12-17), 5.7x; 3x leaves room for another machine's optimum
    s_rmse = float(np.sqrt(np.mean((static.model().magnetization(held.field, held.time)
                                    - held.magnetization) ** 2))) / span
    assert s_rmse > 3 * rmse


@pytest.mark.slow
def test_coarse_relays_lose_the_dynamic_loss(steel) -> None:
    """Why the cells are spread (module docstring): at the same tau, one relay per cell
    grows the loop by much less than 4 x 4 sub-relays do (measured +12 % against +22 %,
    a ratio of 0.55; the bound 0.75 is the claim "much less" with that margin)."""
    _, train, held = steel
    grown = {}
    for sub in (1, 4):
        fitter = DynamicDensityFitter(train, {"time_constant": 2e-8}, sub=sub)
        model = fitter.at(2e-8, 0.0).model()
        grown[sub] = (cycle_energy(held.field, model.magnetization(held.field, held.time))
                      / cycle_energy(train[0].field, model.magnetization(train[0].field,
                                                                         train[0].time)) - 1)
    assert grown[1] < 0.75 * grown[4], grown


def test_bad_variant_and_bounds_are_refused(steel) -> None:
    _, train, _ = steel
    fitter = DynamicDensityFitter(train[:2], {})
    with pytest.raises(ValueError, match="variant"):
        fitter.fit("quadratic", [], {})
    with pytest.raises(ValueError, match="lower < upper"):
        fitter.fit("classical", [], {"time_constant": (1e-6, 1e-8)})


# --------------------------------------------------------------------------------------
# thermal relaxation on free relays (hystctl.models.thermal.ThermalRelays)
# --------------------------------------------------------------------------------------
def _hold_history():
    """A major loop of the paper's Terfenol-D, then a 2 s hold near the steep part [A/m], [s]."""
    t = np.linspace(0.0, 1.0, 400)
    h = 8e4 * np.sin(2 * np.pi * t)
    th = 1.0 + np.geomspace(1e-4, 2.0, 200)
    return np.concatenate([h, np.full(200, 1.5e4)]), np.concatenate([t, th])


def test_thermal_relays_equal_thermal_hem_on_its_own_relays() -> None:
    """The free-weight kernel against ThermalHEM (an independent assembly of the same (6)):
    the HEM's relays, its slope, offset and jump scale as weights, and eta kT/V for
    kT/V (the rates depend on the product only, module docstring), to round-off."""
    from hystctl.models.nonparametric import RelayWeights
    from hystctl.models.parameters import HEMParameters, QuadratureSettings
    from hystctl.models.thermal import ThermalHEM, ThermalParameters, ThermalRelays

    params = HEMParameters()
    hem = ThermalHEM(params, QuadratureSettings(16, 16, 8, 4.0), ThermalParameters(2e3, 1e-9))
    w = RelayWeights(hem.relay_coercive_fields, hem.relay_interaction_fields,
                     hem.jump_scale * hem.relay_weights, hem.slope, hem.offset, "demagnetized")
    free = ThermalRelays(w, ThermalParameters(params.reciprocal_slope * 2e3, 1e-9))
    h, t = _hold_history()
    ref = hem.magnetization(h, t)
    np.testing.assert_allclose(free.magnetization(h, t), ref, rtol=0,
                               atol=1e-10 * float(np.ptp(ref)))
    assert abs(ref[-1] - ref[400]) > 1e-4 * float(np.ptp(ref))  # it does creep in the hold


def test_population_design_is_the_thermal_model_linear_in_the_weights() -> None:
    """For fixed kT/V, M = chi H + sum_j W_j column_j exactly: the design's columns times
    random weights equal the compiled model run with those weights (the reason the
    weights are a linear fit at each kT/V)."""
    from hystctl.models.base import time_steps
    from hystctl.models.nonparametric import RelayWeights, initial_orientation
    from hystctl.models.thermal import ThermalParameters, ThermalRelays, population_design

    rng = np.random.default_rng(3)
    cells = RelayWeights(np.geomspace(2e2, 3e4, 12), rng.uniform(-3e4, 3e4, 12), np.zeros(12),
                         0.0, 0.0, "demagnetized")
    sub = np.repeat(np.arange(12), 3)
    fine = RelayWeights(cells.coercive_fields[sub] * rng.uniform(0.9, 1.1, 36),
                        cells.interaction_fields[sub], np.zeros(36), 0.0, 0.0, "demagnetized")
    share = np.full(36, 1.0 / 3.0)
    h, t = _hold_history()
    x0 = 0.5 * (initial_orientation(fine, float(h[0])) + 1.0)
    cols = np.zeros((h.size, 12))
    population_design(fine.coercive_fields, fine.interaction_fields, sub, share, x0, h,
                      np.ascontiguousarray(time_steps(h.size, t)), 1.0, 5e5, 1e-9, cols)
    weights, chi = rng.uniform(0, 1e4, 12), 3.0
    model = ThermalRelays(RelayWeights(fine.coercive_fields, fine.interaction_fields,
                                       weights[sub] / 3.0, chi, 0.0, "demagnetized"),
                          ThermalParameters(5e5, 1e-9))
    np.testing.assert_allclose(cols @ weights + chi * h, model.magnetization(h, t),
                               rtol=0, atol=1e-9 * float(np.sum(weights)))


def test_cell_columns_are_the_sub_relay_states_times_expand(steel) -> None:
    """The compiled pass (relay_kernels.cell_states) against the vectorized reference:
    relay_states of every sub-relay times the dense spreading matrix, to round-off."""
    from hystctl.models.nonparametric import relay_states

    _, train, _ = steel
    g = smeared_grid(train, SETTINGS, sub=4)
    h = np.asarray(train[0].field, dtype=float)
    ref = relay_states(g.relays(np.zeros(g.n_cells), 0.0), h) @ g.expand
    np.testing.assert_allclose(g.columns(h), ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(g.relays(np.arange(g.n_cells, dtype=float), 0.0).weights,
                               g.expand @ np.arange(g.n_cells, dtype=float), rtol=1e-15)


def test_offset_fitted_with_the_density_is_the_hidden_one() -> None:
    """A sensor offset on a Jiles-Atherton loop (the sweep's offset seed 1003: -1012 A/m,
    2 noise sigmas of RMS change, a hysteresis family the diagnosis does not fit).

    Fitted alone, the density bends to carry most of it: an offset fitted on top (the
    mean residual) finds 128 A/m of it (measured).  Fitted together (one NNLS: a
    relay density is point-symmetric at the tips of a saturating loop, a constant is
    not) it is found to 2.4 % (measured -1036 A/m); 10 % allows for the noise
    (sigma 512 A/m over 20,000 samples) and the JA loop the relays approximate.  The
    joint fit nests the static one, so its training cost is not higher.
    """
    from hystctl.diagnosis import sweep
    from hystctl.diagnosis.generators.jiles_atherton import generate as ja_generate
    from hystctl.diagnosis.sensor_density import OffsetDensityFitter
    from hystctl.models.extensions import SensorOffset

    ds = ja_generate(sweep.effect_spec("sensor_offset", 3, generator="ja"))
    # the diagnosis's training files (its default held-out patterns: not these three)
    train = [e for e in ds.experiments
             if e.name not in ("major_16Hz", "minor_moderate_1Hz", "dwell_b")]
    fitter = OffsetDensityFitter(train, SETTINGS)
    static, joint = fitter.static(), fitter.fit()
    hidden = ds.strength["offset"]
    assert joint.offset == pytest.approx(hidden, rel=0.1)
    m = static.model()
    on_top = float(np.mean(np.concatenate([e.magnetization - m.magnetization(e.field, e.time)
                                           for e in train])))
    assert abs(on_top) < 0.3 * abs(hidden)
    assert static.offset == 0.0 and static.relays.offset == 0.0
    assert joint.relays.offset == 0.0 and isinstance(joint.model(), SensorOffset)
    assert joint.cost <= static.cost
    assert joint.penalty == static.penalty


@pytest.mark.slow  # about 75 s: a JA compound set generated and two profile fits
def test_offset_fitted_with_the_dynamic_density_is_the_hidden_one() -> None:
    """A dynamic loss and a sensor offset on a Jiles-Atherton set (the sweep's compound
    seed 1003: offset -1012 A/m, a family the diagnosis does not fit), the forward
    selection's joint step (stages.decide._joint_on_top): the rate profile's weights
    with the offset's two NNLS columns, at the same dynamics and the same penalty.

    Without the columns the weights bend to carry part of the offset; with them the
    offset is found to within 10 % (measured -1028 A/m, 1.6 % off: the noise and the
    JA loop the relays approximate), the fit nests the one without (training cost not
    higher) and the penalty is the one it was given.
    """
    from hystctl.diagnosis import sweep
    from hystctl.diagnosis.generators.jiles_atherton import generate as ja_generate
    from hystctl.models.extensions import SensorOffset

    ds = ja_generate(sweep.effect_spec("rate_dependence+sensor_offset", 3, generator="ja"))
    train = [e for e in ds.experiments
             if e.name not in ("major_16Hz", "minor_moderate_1Hz", "dwell_b")]
    free = DynamicDensityFitter(train, {})
    alone = free.fit("excess", [], {"excess_coefficient": (1e-6, 1.0)})
    joint = DynamicDensityFitter(train, {}, fit_offset=True,
                                 penalty=free.profile.penalty).at(
        alone.time_constant, alone.excess_coefficient)
    hidden = ds.strength["offset"]
    assert joint.offset == pytest.approx(hidden, rel=0.1)
    assert alone.offset == 0.0 and joint.relays.offset == 0.0
    assert isinstance(joint.model(), SensorOffset)
    assert joint.cost <= alone.cost
    assert joint.penalty == alone.penalty
