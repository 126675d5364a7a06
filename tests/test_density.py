"""The nonparametric relay density: model, NNLS fit with a CV-chosen penalty, real loops."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis.density import (
    DensitySettings,
    fit_density,
    heldout_error,
    leave_one_out,
    leave_one_out_chosen,
    predict_loop,
    smoothness_operator,
)
from hystctl.measurements import Experiment
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.nonparametric import (
    NonparametricRelayModel,
    RelayWeights,
    data_grid,
    relay_states,
)
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings


def _hem_as_relays(model: HomogenizedEnergyModel) -> RelayWeights:
    """The HEM (14) as free relay weights: W = jump_scale w, chi = slope, M_0 = offset."""
    g = model.grid
    hc, he = np.meshgrid(g.coercive_fields, g.interaction_fields, indexing="ij")
    return RelayWeights(hc.ravel(), he.ravel(), model.jump_scale * g.weights.ravel(),
                        model.slope, model.offset)


def _random_walk(n: int, amplitude: float, seed: int) -> np.ndarray:
    steps = np.random.default_rng(seed).standard_normal(n)
    return amplitude * np.sin(np.cumsum(steps) / 10.0) * np.linspace(1.0, 0.3, n)


def test_compiled_model_matches_the_vectorized_states():
    hc, he = data_grid(1.0e4, 1.0e3, 8, 17)
    w = np.random.default_rng(1).uniform(0.0, 100.0, hc.size)
    relays = RelayWeights(hc, he, w, 2.0, 5.0)
    h = _random_walk(3000, 1.2e4, 2)
    expected = 2.0 * h + 5.0 + relay_states(relays, h) @ w
    m = NonparametricRelayModel(relays).magnetization(h)
    np.testing.assert_allclose(m, expected, rtol=0, atol=1e-9 * np.sum(w))


def test_the_hem_is_a_special_case():
    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(16, 16, 8, 4.0))
    h = _random_walk(2000, 1.0e5, 3)
    m = NonparametricRelayModel(_hem_as_relays(hem)).magnetization(h)
    np.testing.assert_allclose(m, hem.magnetization(h), rtol=0, atol=1e-9 * 1e6)


def _forcs(amplitude: float, reversals: np.ndarray, n: int = 15) -> np.ndarray:
    """First-order reversal curves: +A -> h_r -> +A for each reversal field h_r."""
    parts = [np.array([amplitude])]
    for hr in reversals:
        parts += [np.linspace(amplitude, hr, n)[1:], np.linspace(hr, amplitude, n)[1:]]
    return np.concatenate(parts)


def test_recovers_a_known_weight_pattern_from_hem_data():
    # HEM data on FORCs (which determine every relay weight of a Preisach model),
    # fitted on the HEM's own grid with a negligible penalty: the weights must
    # come back.  Tolerance 1e-3 of the largest weight: the NNLS is exact on
    # noise-free data up to relays no FORC set separates (none at this spacing).
    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(8, 8, 8, 4.0))
    truth = _hem_as_relays(hem)
    amp = 1.05 * float(np.max(np.abs(truth.up_thresholds)))
    thresholds = np.sort(np.concatenate([truth.down_thresholds, truth.up_thresholds]))
    mids = 0.5 * (thresholds[1:] + thresholds[:-1])
    exps = []
    for k in range(3):
        h = _forcs(amp, mids[k::3])
        exps.append(Experiment(f"forc{k}", h, hem.magnetization(h)))
    fit = fit_density(exps, DensitySettings(penalties=(1e-12, 1e-11), history="as_recorded",
                                            max_samples=10**6,
                                            initial_orientation="positive"),
                      grid=(truth.coercive_fields, truth.interaction_fields))
    scale = float(np.max(truth.weights))
    np.testing.assert_allclose(fit.weights.weights, truth.weights, rtol=0, atol=1e-3 * scale)
    assert fit.weights.susceptibility == pytest.approx(truth.susceptibility, rel=1e-3)


def _concentric(model, amplitudes, noise: float, seed: int) -> list[Experiment]:
    rng = np.random.default_rng(seed)
    out = []
    for a in amplitudes:
        h = a * np.cos(np.linspace(0.0, 2 * np.pi, 201))  # one cycle from the top
        # one cycle run before the recorded one: the cyclic steady state
        m = model.magnetization(h, None, _after(model, h, model.initial_state(float(h[0]))))
        out.append(Experiment(f"A={a:g}", h, m + noise * np.ptp(m) * rng.standard_normal(m.size)))
    return out


def _after(model, h, state):
    st = state.copy()
    for x in h:
        model.step(st, float(x))
    return st


def test_cross_validation_picks_a_finite_penalty_and_weights_stay_non_negative():
    # HEM loops at four amplitudes with 0.3 % noise, fitted on the data grid
    # (not the HEM's): too small a penalty fits the noise, too large flattens the
    # density, so the CV minimum lies inside the penalty grid.
    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(64, 64, 8, 4.0))
    exps = _concentric(hem, (1.5e4, 3e4, 6e4, 1.2e5), 0.003, 4)
    settings = DensitySettings(penalties=tuple(10.0**k for k in range(-6, 5, 2)), refine=False)
    fit = fit_density(exps, settings)
    k = settings.penalties.index(fit.penalty)
    assert 0 < k < len(settings.penalties) - 1
    assert np.all(fit.weights.weights >= 0.0) and fit.weights.susceptibility >= 0.0
    assert max(fit.fit_error.values()) < 2.0  # % of each loop's range
    inside = fit.heldout_error
    assert inside["A=30000"] < 3.0 and inside["A=60000"] < 3.0


def test_each_fold_is_scored_at_a_penalty_its_own_file_did_not_choose():
    # leave_one_out_chosen: fold k's penalty minimizes the mean held-out error of the
    # *other* folds; its prediction is then leave_one_out's at that penalty (the same
    # system, an independent call), and the choice needs no training split
    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(32, 32, 8, 4.0))
    exps = _concentric(hem, (2e4, 5e4, 1.2e5), 0.003, 5)
    settings = DensitySettings(penalties=(1e-3, 1e-1, 1e1), refine=False,
                               history="as_recorded", weighting="pooled")
    m, chosen = leave_one_out_chosen(exps, settings)
    assert len(m) == 3 and set(chosen) <= set(settings.penalties)
    for k, p in enumerate(chosen):
        ref = leave_one_out(exps, settings, p)[k]
        np.testing.assert_allclose(m[k], ref, rtol=0, atol=1e-9 * np.ptp(ref))
    with pytest.raises(ValueError, match="three or more"):
        leave_one_out_chosen(exps[:2], settings)


def test_smoothness_operator_annihilates_linear_weights():
    hc, he = data_grid(100.0, 10.0, 6, 11)
    lap = smoothness_operator(hc, he)
    assert lap.shape[1] == hc.size and lap.shape[0] > 0
    ic = np.searchsorted(np.unique(hc), hc).astype(float)
    ie = np.searchsorted(np.unique(he), he).astype(float)
    np.testing.assert_allclose(lap @ (3.0 * ic - 2.0 * ie + 1.0), 0.0, atol=1e-12)
    assert np.all(np.abs(lap @ (ic**2)) >= 0) and np.any(lap @ (ic**2) != 0)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="DensitySettings.history"):
        DensitySettings(history="steady")
    with pytest.raises(ValueError, match="DensitySettings.weighting"):
        DensitySettings(weighting="equal")
    with pytest.raises(ValueError, match="relay weights must be >= 0"):
        RelayWeights(np.ones(2), np.zeros(2), np.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="two or more loops"):
        fit_density([Experiment("one", np.ones(20), np.ones(20))])


# -- measured loops (../shared) ---------------------------------------------------------

def _measured(measured_dir, name):
    from hystctl.io.data import read_dataset

    return read_dataset(sorted((measured_dir / name).glob("*.csv")))


def test_ferrite_loop_inside_the_fitted_range_is_predicted_within_3_percent(measured_dir):
    # Issue 10's target: fit loops 1, 2, 4 (8, 16, 80 A/m), predict loop 3 (40 A/m)
    # within 3 % of its own M range.  Measured 1.31 % (the parametric HEM base fitted
    # to the same three loops: 2.95 %); the training loops within 2 %.
    loops = _measured(measured_dir, "mnzn-ferrite")
    fit, err = heldout_error([loops[0], loops[1], loops[3]], loops[2])
    assert err < 3.0
    assert max(fit.fit_error.values()) < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("name, held, measured", [
    ("mnzn-ferrite", 1, 2.52),     # parametric base on loops 1, 3, 4: 5.43 %
    ("m130-27s-steel", 1, 1.90),   # parametric base on loops 1, 3: 6.90 %
])
def test_every_inside_loop_is_predicted_within_3_percent(measured_dir, name, held, measured):
    loops = _measured(measured_dir, name)
    train = [e for k, e in enumerate(loops) if k != held]
    fit, err = heldout_error(train, loops[held])
    assert err < 3.0, f"{name} loop {held + 1}: {err:.2f} % (measured {measured} %)"


@pytest.mark.slow
def test_penalty_choice_survives_round_off(measured_dir):
    # the house rule: data perturbed at 1e-12 must not move the CV choice
    loops = _measured(measured_dir, "mnzn-ferrite")
    rng = np.random.default_rng(0)
    shaken = [e.with_(magnetization=e.magnetization * (1 + 1e-12 * rng.standard_normal(len(e))))
              for e in loops]
    a, b = fit_density(loops), fit_density(shaken)
    assert a.penalty == b.penalty
    np.testing.assert_allclose(list(a.fit_error.values()), list(b.fit_error.values()), rtol=1e-6)


def test_dynamic_loss_wraps_the_relay_population_like_the_hem():
    from hystctl.models.extensions import DynamicLossHEM

    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(16, 16, 8, 4.0))
    relays = NonparametricRelayModel(_hem_as_relays(hem))
    t = np.arange(1201) / (600 * 8.0)
    h = 1.0e5 * np.sin(2 * np.pi * 8.0 * t)
    for tau, g in ((3e-7, 0.0), (0.0, 1.5e-3), (2e-7, 1e-3)):
        np.testing.assert_allclose(DynamicLossHEM(relays, tau, g).magnetization(h, t),
                                   DynamicLossHEM(hem, tau, g).magnetization(h, t),
                                   rtol=0, atol=1e-8 * 8e5)
    with pytest.raises(NotImplementedError, match="no strain model"):
        relays.strain(np.ones(3))


def test_mirror_expansion_pairs_each_relay_with_its_image():
    from hystctl.diagnosis.density import mirror_expansion

    hc, he = data_grid(1.0e4, 1.0e3, 8, 17)
    e = mirror_expansion(hc, he)
    assert np.all(e.sum(axis=0) >= 1) and np.all(e.sum(axis=1) == 1)  # a partition
    for col in e.T:
        idx = np.flatnonzero(col)
        assert len(set(np.round(hc[idx], 6))) == 1
        np.testing.assert_allclose(he[idx], -he[idx][::-1], atol=1e-6)
    # only the H_e = 0 relays stand alone
    alone = [int(np.flatnonzero(c)[0]) for c in e.T if c.sum() == 1]
    np.testing.assert_allclose(he[alone], 0.0, atol=1e-6)


def test_a_symmetric_density_leaves_a_constant_offset_in_the_residual():
    # Symmetric major loops (whole cycles of a symmetric drive) of a symmetric density
    # plus a constant sensor offset c.  A density with tied mirror weights gives loops
    # point-symmetric about the origin, whose mean over whole cycles is zero, so the
    # least-squares fit leaves c in the mean residual (to the noise: 0.3 % of range
    # over ~2,000 samples gives ~1e-4 of range; 10 % of c allows the penalty's bias).
    # Its weights are tied exactly.
    hem = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(64, 64, 8, 4.0))
    exps = _concentric(hem, (1.5e4, 3e4, 6e4, 1.2e5), 0.003, 4)
    c = 0.02 * float(np.ptp(np.concatenate([x.magnetization for x in exps])))
    shifted = [Experiment(x.name, x.field, x.magnetization + c) for x in exps]
    fit = fit_density(shifted, DensitySettings(symmetric=True))
    w = fit.weights
    mirror = {(round(a, 3), round(b, 3)): v for a, b, v in
              zip(w.coercive_fields, w.interaction_fields, w.weights, strict=True)}
    for a, b, v in zip(w.coercive_fields, w.interaction_fields, w.weights, strict=True):
        assert mirror[(round(a, 3), round(-b, 3))] == v
    r = np.concatenate([x.magnetization - predict_loop(w, x, cyc)
                        for x, cyc in zip(shifted, fit.cyclic, strict=True)])
    assert abs(float(np.mean(r)) - c) < 0.1 * c
