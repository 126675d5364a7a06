"""diagnose on generated data sets with one hidden effect (hystctl.diagnosis.synthetic).

Effects are hidden at a seeded random moderate strength (RMS change 1.5-3x the
noise level, 0.3 % of range; thermal creep 0.075-0.15x; lognormal b in
U(0.7, 1.0), ``synthetic.LOGNORMAL_SPREAD_RANGE``) with base parameters varied 10 %
around the paper's Terfenol-D set (Section 2.1).  Fast tests: the statistics, the
generator, the holdout rule, a clean set, a delay set, bad input, a failing candidate fit.
Slow test
(``make test-slow``): the false-positive rate over 20 null seeds (half AR(1)), as
``hystctl diagnose-sweep`` runs them; every catalogued effect over 3 seeds
is named in tests/test_verdict_stability_diag.py, with its stability variants.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis import engine
from hystctl.diagnosis.catalogue import CATALOGUE, Fingerprint, coercive_moments, lognormal_match
from hystctl.diagnosis.engine import DiagnosisSettings, choose_holdout, diagnose, strain_fit
from hystctl.diagnosis.stages import base as base_stage
from hystctl.diagnosis.stages import candidates as candidate_stage
from hystctl.diagnosis.statistics import difference_noise, effective_size, improvement_z
from hystctl.diagnosis.sweep import sweep
from hystctl.diagnosis.synthetic import EFFECTS, SyntheticSpec, generate
from hystctl.errors import ConfigError, DiagnosisError, FitError
from hystctl.models.parameters import TERFENOL_D

CATALOGUED = ("rate_dependence", "thermal_relaxation", "lognormal_coercivity",
              "quartic_magnetostriction", "sensor_delay", "sensor_offset")


def test_effective_size_of_ar1() -> None:
    # AR(1) with rho = 0.8: n_eff = n (1 - rho) / (1 + rho) = n / 9 (to sampling error)
    rng = np.random.default_rng(0)
    e = np.zeros(20000)
    for k in range(1, e.size):
        e[k] = 0.8 * e[k - 1] + rng.standard_normal()
    assert effective_size([e]) == pytest.approx(20000 / 9, rel=0.1)


def test_improvement_z_is_small_for_equal_models() -> None:
    rng = np.random.default_rng(1)
    r = rng.standard_normal(1000)
    assert abs(improvement_z(r, r, [slice(0, 1000)])) < 1e-9


def test_generator_hides_one_effect_and_is_seeded() -> None:
    a = generate(SyntheticSpec(effect="sensor_delay", seed=3))
    b = generate(SyntheticSpec(effect="sensor_delay", seed=3))
    assert len(a.experiments) == 7
    assert 8000 <= sum(len(e) for e in a.experiments) <= 11000
    np.testing.assert_array_equal(a.experiments[0].magnetization, b.experiments[0].magnetization)
    assert a.strength["delay"] > 0
    assert set(EFFECTS) >= set(CATALOGUED) | {"none"}


def test_holdout_default_is_highest_frequency_smallest_loop_and_a_dwell() -> None:
    ds = generate(SyntheticSpec(seed=0))
    idx, why = choose_holdout(ds.experiments, [])
    assert [ds.experiments[i].name for i in idx] == ["major_16Hz", "minor_moderate_1Hz",
                                                     "dwell_b"]
    assert "highest" in why and "smallest" in why and "dwell" in why


def test_lognormal_moment_match() -> None:
    # (10) is a lognormal with ln Hc ~ N(ln Hc_bar + 2 b^2, 2 b^2); matching the mean and
    # variance of the paper's truncated normal (9) must reproduce them on the relay grid.
    # Tolerance 3 %: the 4-sigma truncation of both grids removes ~1-2 % of the variance.
    from dataclasses import replace

    mean, var = coercive_moments(TERFENOL_D)
    hbar, b = lognormal_match(mean, var)
    p = replace(TERFENOL_D, coercive_density="lognormal", coercive_log_spread=b,
                coercive_field_mean=hbar)
    m2, v2 = coercive_moments(p)
    assert m2 == pytest.approx(mean, rel=0.03)
    assert v2 == pytest.approx(var, rel=0.06)  # variance: twice the relative error


def test_strain_fit_recovers_quartic_coefficients() -> None:
    # noise-free strain lambda = zeta M^2 + gamma_2 M^4 at the model's own M: the linear
    # least squares must return both to round-off (rel 1e-6)
    ds = generate(SyntheticSpec(effect="quartic_magnetostriction", seed=4, noise_level=0.0))
    p = ds.params
    from hystctl.diagnosis.catalogue import DIAGNOSIS_QUADRATURE as Q
    from hystctl.models.densities import relay_grid

    tot = float(relay_grid(p, Q).weights.sum())
    values = {"coercive_field_mean": p.coercive_field_mean,
              "coercive_width": (p.coercive_spread / 2) ** 0.5,
              "interaction_width": (p.interaction_spread / 2) ** 0.5,
              "irreversible_magnetization": p.density_scale * p.remanence * tot,
              "reversible_susceptibility": p.density_scale * tot / p.reciprocal_slope}
    from hystctl.diagnosis.catalogue import build_model

    model = build_model("none", {**values, "magnetoelastic_coupling": 1.0}, Q)
    exps = [e.with_(strain=p.magnetoelastic_coupling * m**2 + ds.strength[
        "quartic_coefficient"] * m**4) for e in ds.experiments
        for m in [model.magnetization(e.field, e.time)]]
    got = strain_fit("quartic_magnetostriction", values, exps, Q)
    assert got["magnetoelastic_coupling"] == pytest.approx(p.magnetoelastic_coupling, rel=1e-6)
    assert got["quartic_coefficient"] == pytest.approx(ds.strength["quartic_coefficient"],
                                                       rel=1e-6)


def test_thermal_generator_creeps_in_holds() -> None:
    # the hidden thermal effect must show as creep within the holds (the quasi-static
    # model is constant there); the generator reports its RMS in noise sigmas, drawn
    # from U(1.5, 3) * 0.05 unless the creep peaks lower
    ds = generate(SyntheticSpec(effect="thermal_relaxation", seed=5))
    assert 0.02 < ds.strength["creep_rms_over_noise"] <= 0.16


def test_generic_fingerprints_keep_the_higher_nomination_bar() -> None:
    # defaults measured in the README sweep: specific fingerprints nominate at t > 2
    # (AR(1) power), the generic ones (static structure, mean residual) at t > 3; a
    # non-positive bar is a config error naming the field
    s = DiagnosisSettings()
    assert s.nominate_z < s.nominate_z_generic
    assert engine.GENERIC_FINGERPRINTS == {"lognormal_coercivity", "sensor_offset"}
    with pytest.raises(ConfigError, match="nominate_z_generic"):
        DiagnosisSettings(nominate_z_generic=0.0)


@pytest.mark.parametrize("rho", [0.0, 0.8])
def test_difference_noise_sees_through_a_smooth_misfit(rho: float) -> None:
    # AR(1) noise of known sigma plus a smooth misfit 3x larger (a 1-cycle sine over
    # 600 samples, like a moderate loop-shape error): the difference estimator must
    # recover sigma and rho; 10 % is about 4 standard errors at n = 6000 for these rho.
    # (A 10x misfit biases it up by 20 % at rho 0.8: hence "upper bound" in the evidence.)
    rng = np.random.default_rng(5)
    n, sigma = 600, 1.0
    segs = []
    for _ in range(10):
        w = rng.standard_normal(n)
        e = np.empty(n)
        e[0] = w[0]
        for k in range(1, n):
            e[k] = rho * e[k - 1] + np.sqrt(1 - rho**2) * w[k]
        segs.append(3 * sigma * np.sin(2 * np.pi * np.arange(n) / n) + sigma * e)
    est, rho_est = difference_noise(segs)
    assert est == pytest.approx(sigma, rel=0.10)
    assert rho_est == pytest.approx(rho, abs=0.05)
    # the residual-based lag-1 rule counts the misfit as correlated noise: it keeps
    # about 10 % of the samples even where the noise is white
    assert effective_size(segs) < 0.15 * n * 10


def test_implausible_parameters_are_named() -> None:
    # the physical-plausibility gate (engine.implausible): limits from its docstring;
    # the test sets' hidden effects sit far inside them, values far outside must fail
    es = generate(SyntheticSpec(seed=0)).experiments  # f_max = 16 Hz
    mrange = float(np.ptp(np.concatenate([e.magnetization for e in es])))
    assert engine.implausible("rate_dependence", {"time_constant": 1e-6}, es) == []
    assert engine.implausible("rate_dependence", {"time_constant": 1e-2}, es)  # 2 pi f tau 1
    assert engine.implausible("sensor_delay", {"delay": 2e-4}, es) == []
    assert engine.implausible("sensor_delay", {"delay": -1e-4}, es)
    assert engine.implausible("sensor_delay", {"delay": 0.01}, es)  # 0.16 of a period
    mmax = float(np.max(np.abs(np.concatenate([e.magnetization for e in es]))))
    g1 = 1e-15
    assert engine.implausible("quartic_magnetostriction", {
        "magnetoelastic_coupling": g1, "quartic_coefficient": -0.1 * g1 / mmax**2}, es) == []
    assert engine.implausible("quartic_magnetostriction", {
        "magnetoelastic_coupling": g1, "quartic_coefficient": 0.8 * g1 / mmax**2}, es)
    assert engine.implausible("sensor_offset", {"offset": 0.01 * mrange}, es) == []
    assert engine.implausible("sensor_offset", {"offset": 0.2 * mrange}, es)


@pytest.mark.slow  # a whole diagnosis (about 25 s); the bar itself is a settings method
def test_generic_bar_is_applied_by_the_engine(monkeypatch) -> None:
    # a generic fingerprint (sensor_offset) at 2.5 is above nominate_z (2) but not
    # above nominate_z_generic (3): the engine must leave it "not nominated"
    from dataclasses import replace

    entry = CATALOGUE["sensor_offset"]

    def fake(sig):
        fp = entry.fingerprint(sig)
        return Fingerprint(2.5, fp.estimate, fp.note)

    monkeypatch.setitem(CATALOGUE, "sensor_offset", replace(entry, fingerprint=fake))
    r = diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments)
    row = {c.cause: c for c in r.candidates}["sensor_offset"]
    assert row.status == "not nominated" and "<= 3" in row.reason


def test_fingerprint_gone_rule() -> None:
    # above the floor (4) it need only fall under the floor or halve; under the floor
    # it must halve (else a fingerprint of 3 that does not move would count as gone)
    s = DiagnosisSettings()
    assert engine.fingerprint_gone(10.0, 4.9, s) and not engine.fingerprint_gone(10.0, 5.1, s)
    assert engine.fingerprint_gone(6.0, 3.9, s) and not engine.fingerprint_gone(6.0, 4.1, s)
    assert not engine.fingerprint_gone(3.0, 2.9, s) and engine.fingerprint_gone(3.0, 1.4, s)
    assert not engine.fingerprint_gone(-3.9, -3.1, s)  # a negative statistic is no signal


@pytest.mark.slow  # fast form: tests/test_diagnosis_stages.py (the same forced regime)
def test_misfit_regime_refits_every_testable_cause_and_needs_a_material_gain(
        monkeypatch) -> None:
    # force the regime on a clean null set (as if its noise could not be measured):
    # every testable cause is refitted, none gains 25 % on held-out data, answer none
    monkeypatch.setattr(base_stage, "difference_noise", lambda segs: (1e-6, 0.95))
    r = diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments)
    assert r.regime == "misfit-dominated"
    assert r.cause == "none"
    testable = [c for c in r.candidates if c.status not in ("untestable", "not tested")]
    assert testable and all(c.status in ("rejected", "failed") for c in testable)
    # the decision rule, not the regime, rejects them: none clears over every file
    assert all(not c.judgement.cleared for c in testable if c.judgement is not None)
    with pytest.raises(ConfigError, match="misfit_rho"):
        DiagnosisSettings(misfit_rho=0.99)
    with pytest.raises(ConfigError, match="misfit_ratio"):
        DiagnosisSettings(misfit_ratio=1.0)
    with pytest.raises(ConfigError, match="misfit_gain"):
        DiagnosisSettings(misfit_gain=0.0)


@pytest.mark.slow  # fast form: the null fixture of tests/test_diagnosis_stages.py
def test_none_on_clean_white_noise() -> None:
    r = diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments)
    assert r.cause == "none", [c.row() for c in r.candidates]
    # white noise is measurable from the differences: the noise-floor regime
    assert r.regime == "noise floor" and r.noise_rho_M < 0.2


@pytest.mark.slow  # the fast form: tests/test_verdict_stability_diag.py, the same set
def test_sensor_delay_found() -> None:
    r = diagnose(generate(SyntheticSpec(effect="sensor_delay", seed=1)).experiments)
    assert r.cause == "sensor_delay", [c.row() for c in r.candidates]
    assert 0 < r.gain <= 1


def test_untestable_without_time_or_strain() -> None:
    ds = generate(SyntheticSpec(effect="none", seed=2))
    bare = [e.with_(time=None, strain=None) for e in ds.experiments]
    r = diagnose(bare, DiagnosisSettings(causes=["lognormal_coercivity"]))
    status = {c.cause: c.status for c in r.candidates}
    for cause in ("rate_dependence", "sensor_delay", "thermal_relaxation",
                  "quartic_magnetostriction"):
        assert status[cause] == "untestable"
    assert "untestable" in r.evidence


def test_bad_data_sets() -> None:
    ds = generate(SyntheticSpec(seed=0)).experiments
    with pytest.raises(DiagnosisError, match="single file"):
        diagnose(ds[:1])
    mixed = [ds[0], ds[1].with_(metadata={**ds[1].metadata, "material": "steel"})]
    with pytest.raises(DiagnosisError, match="mixes materials"):
        diagnose(mixed)
    # a file with no material line beside labelled ones cannot be shown to match
    unlabelled = [ds[0], ds[1].with_(metadata={k: v for k, v in ds[1].metadata.items()
                                               if k != "material"})]
    with pytest.raises(DiagnosisError, match="no '# material:' line"):
        diagnose(unlabelled)
    short = [e.with_(field=e.field[:12], magnetization=e.magnetization[:12], time=e.time[:12],
                     strain=e.strain[:12]) for e in ds[:3]]
    with pytest.raises(DiagnosisError, match="too short"):
        diagnose(short)


def _fail_for_delay(monkeypatch, function: str, exc: Exception) -> None:
    """Make <function>, as the candidate stage calls it, raise ``exc`` for the
    sensor_delay candidate only."""
    real = getattr(candidate_stage, function)

    def broken(cause, *args, **kwargs):
        if cause == "sensor_delay":
            raise exc
        return real(cause, *args, **kwargs)

    monkeypatch.setattr(candidate_stage, function, broken)


def test_failed_candidate_fit_is_marked_not_dropped(monkeypatch) -> None:
    _fail_for_delay(monkeypatch, "fit_extension", FitError("simulated failure"))
    # two causes tested (the failure path does not depend on the rest; no static
    # validation without density_shape): a third of a whole diagnosis
    r = diagnose(generate(SyntheticSpec(effect="sensor_delay", seed=1)).experiments,
                 DiagnosisSettings(causes=["sensor_delay", "rate_dependence"]))
    row = {c.cause: c for c in r.candidates}["sensor_delay"]
    assert row.status == "failed" and "simulated failure" in row.reason
    assert r.cause != "sensor_delay"
    if r.cause == "none":
        assert "failed fits: sensor_delay" in r.evidence


@pytest.mark.slow  # two whole diagnoses; test_failed_candidate_fit_is_marked_not_dropped is fast
@pytest.mark.parametrize("where", ["fit", "held-out simulation"])
def test_any_candidate_error_is_marked_failed_never_crashes(monkeypatch, where) -> None:
    # an unexpected exception type (KeyError) in the fit, or an error raised while the
    # extended model simulates the held-out files, must mark the row failed; the run
    # still answers, and the other candidates keep their rows
    ds = generate(SyntheticSpec(effect="sensor_delay", seed=1)).experiments
    if where == "fit":
        _fail_for_delay(monkeypatch, "fit_extension", KeyError("no such parameter"))
    else:
        _fail_for_delay(monkeypatch, "model_fit", RuntimeError("held-out file diverged"))
    r = diagnose(ds)
    rows = {c.cause: c for c in r.candidates}
    assert rows["sensor_delay"].status == "failed"
    assert ("no such parameter" if where == "fit" else "held-out file diverged") in (
        rows["sensor_delay"].reason)
    assert set(rows) == set(engine.CANDIDATES)
    assert r.cause != "sensor_delay"


# -- slow: the confusion-matrix runs (hystctl diagnose-sweep) ---------------
# Every catalogued effect at 3 seeds (1000-1002), white noise, is diagnosed in
# tests/test_verdict_stability_diag.py (test_each_catalogued_effect_is_named_stably):
# each set must be named, and named again with the data perturbed by 1e-12, the files
# reversed, another BLAS thread count and another OpenBLAS kernel.  The lognormal b is
# drawn from U(0.7, 1.0): at U(0.35, 0.6) what a refitted normal cannot absorb is about
# 0.2 noise sigmas, below the 64 x 64 grid's own floor, and 2 of 3 seeds were missed
# (synthetic.LOGNORMAL_SPREAD_RANGE, README "Model discrepancy").


@pytest.mark.slow
def test_null_false_positive_rate(tmp_path) -> None:
    # 20 null seeds (2000-2019), alternately AR(1) (rho 0.8) and white noise, diagnosed
    # in one sweep so the rate is judged on all 20 together: the bar is a
    # false-positive rate of 5 % or less, i.e. at most 1 of 20.  The README's sweep runs
    # 60 null seeds; these are its first 20.
    from hystctl.runs import Store, diagnosis_runner

    runner = diagnosis_runner(Store(tmp_path / "store"), workers=2)
    result = sweep(generators=("hem",), seeds=0, null_seeds=20, jobs=2,
                   runner=runner).generators["hem"]
    assert result.null_runs == 20
    assert result.false_positive_rate <= 0.05, result.matrix["none"]


@pytest.mark.parametrize("value", [0.0, -0.5, 1.5])
def test_fingerprint_fraction_is_validated(value: float) -> None:
    # The check used to sit after a return in nomination_bar and never ran.
    with pytest.raises(ConfigError, match="fingerprint_fraction"):
        DiagnosisSettings(fingerprint_fraction=value)
    assert DiagnosisSettings(fingerprint_fraction=1.0).fingerprint_fraction == 1.0
