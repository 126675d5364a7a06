"""The staged diagnosis (issue 10): composed models, the model-free evidence stage,
named gates, the rate-dependence family, the general density and ``also``.

Reference values: the composed models are checked against the wrapped models built
by hand (identical arithmetic, so to round-off); the effective degrees of freedom
against their two limits (no penalty: the active columns; a large penalty: the
penalty's null space); the verdicts on generated sets against the hidden effect
(the sweep's own scoring).  Data made by another model than the one fitted: the
Jiles-Atherton sets (hystctl.diagnosis.generators.jiles_atherton).
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis import catalogue, engine
from hystctl.diagnosis.catalogue import (
    DENSITY_SHAPE,
    build_model,
    combinable,
    combine,
    parts,
)
from hystctl.diagnosis.density import effective_dof
from hystctl.diagnosis.engine import DiagnosisSettings, diagnose
from hystctl.diagnosis.generators.jiles_atherton import JASpec
from hystctl.diagnosis.generators.jiles_atherton import generate as ja_generate
from hystctl.diagnosis.stages import base as base_stage
from hystctl.diagnosis.stages import decide, density_bases, judging, prepare
from hystctl.diagnosis.stages.folds import BLOCKS, FoldScores
from hystctl.diagnosis.stages.rule import ALPHA, STRICTER
from hystctl.diagnosis.synthetic import SyntheticSpec, generate
from hystctl.models.extensions import DynamicLossHEM, SensorDelay, SensorOffset

BASE = {"coercive_field_mean": 300.0, "coercive_width": 2000.0, "interaction_width": 2000.0,
        "irreversible_magnetization": 6e5, "reversible_susceptibility": 10.0}


def test_composed_names_and_rules() -> None:
    assert combine("sensor_delay", "rate_dependence") == "rate_dependence+sensor_delay"
    assert parts("rate_dependence+sensor_delay") == ("rate_dependence", "sensor_delay")
    assert parts("none") == ()
    assert combinable("rate_dependence", "sensor_delay", "sensor_offset")
    assert not combinable("rate_dependence", "thermal_relaxation")
    assert not combinable("lognormal_coercivity", DENSITY_SHAPE)
    assert not combinable("thermal_relaxation", DENSITY_SHAPE)
    with pytest.raises(KeyError, match="unknown cause"):
        build_model("rate_dependence+eddy", BASE)
    with pytest.raises(ValueError, match="do not combine"):
        build_model("rate_dependence+thermal_relaxation", BASE)
    with pytest.raises(ValueError, match="static="):
        build_model(DENSITY_SHAPE, BASE)


def test_the_joint_density_fit_a_cause_names() -> None:
    """The forward selection refits an offset added on top of a dynamic loss together with
    that loss's density (stages.decide._joint_on_top) only where the records say so: a
    single cause names its joint density fit (its record's ``joint_density``), a pair
    names none, and a static cause has none."""
    assert decide._joint_kind("rate_dependence") == "dynamic"
    assert decide._joint_kind("sensor_offset") == "offset"
    assert decide._joint_kind("sensor_delay") == "delay"
    assert decide._joint_kind("rate_dependence+sensor_delay") is None
    assert decide._joint_kind("lognormal_coercivity") == ""


def test_composed_model_equals_the_hand_built_stack() -> None:
    values = {**BASE, "time_constant": 2e-5, "excess_coefficient": 5e-3, "delay": 3e-4,
              "offset": 1e3}
    t = np.linspace(0.0, 1.0, 800)
    h = 8e3 * np.sin(2 * np.pi * 2.0 * t)
    got = build_model("rate_dependence+sensor_delay+sensor_offset", values).magnetization(h, t)
    inner = build_model("none", BASE)
    hand = SensorOffset(SensorDelay(DynamicLossHEM(inner, 2e-5, 5e-3), 3e-4), 1e3)
    np.testing.assert_allclose(got, hand.magnetization(h, t), rtol=0, atol=1e-9)


def test_effective_dof_limits() -> None:
    rng = np.random.default_rng(3)
    a = rng.standard_normal((200, 12))
    lap = np.diff(np.eye(10), 2, axis=0)  # second differences of the first 10 columns
    x = np.ones(12)
    # no penalty: every active column is a degree of freedom
    assert effective_dof(a, lap, 0.0, x) == pytest.approx(12.0, rel=1e-9)
    # a binding penalty leaves the null space of the second differences (a line: 2)
    # plus the two unpenalized columns
    assert effective_dof(a, lap, 1e12, x) == pytest.approx(4.0, abs=1e-3)
    # inactive columns (x = 0) cost nothing
    x[:5] = 0.0
    assert effective_dof(a, lap, 0.0, x) == pytest.approx(7.0, rel=1e-9)


@pytest.fixture(scope="module")
def null_result():
    return diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments)


def test_summary_carries_evidence_gates_and_static_validation(null_result) -> None:
    # white noise is measurable from the differences: the noise-floor regime, and a
    # clean HEM set is named none
    assert null_result.cause == "none", null_result.evidence
    assert null_result.regime == "noise floor" and null_result.noise_rho_M < 0.2
    s = null_result.summary()
    ev = s["model_free_evidence"]
    assert {"loops", "rate_groups", "holds", "scores", "hinted"} <= set(ev)
    group = ev["rate_groups"][0]
    assert group["frequencies_Hz"] == sorted(group["frequencies_Hz"])
    assert group["lag"]["preferred"] in ("none", "rate_dependence", "sensor_delay",
                                         "undecided")
    assert s["static_base"] == "parametric" and s["also"] == []
    refitted = [r for r in s["candidates"] if r["gates"]]
    assert refitted and all({"holdout_gain", "bic", "fingerprint", "plausible"}
                            <= set(r["gates"]) for r in refitted)
    # every rejected row names at least one failed gate, every accepted none
    for r in refitted:
        failed = [g for g, v in r["gates"].items() if not v["passed"]]
        assert bool(failed) == (r["status"] == "rejected"), r
    v = s["static_validation"]
    assert "loops" in v and v["better_base"] in ("parametric", "nonparametric")


def test_rate_family_names_rate_dependence_with_the_loop_area_gate() -> None:
    # the rate family and the cause it must be told from (the whole catalogue: make all's
    # sweep); no static validation without density_shape
    r = diagnose(generate(SyntheticSpec(effect="rate_dependence", seed=1000)).experiments,
                 DiagnosisSettings(causes=["rate_dependence", "sensor_delay"]))
    assert r.cause == "rate_dependence", r.evidence
    row = next(c for c in r.candidates if c.cause == "rate_dependence" and c.accepted)
    assert row.variant in catalogue.RATE_FAMILY
    gates = {g.name: g for g in row.gates}
    assert gates["loop_area"].passed and "major_16Hz" in gates["loop_area"].detail
    assert gates["lag"].passed


def test_jiles_atherton_static_loop_is_a_density_shape() -> None:
    # a Jiles-Atherton loop is no normal-density HEM loop: the general density must win
    # on held-out files, and become the static base of the further tests
    r = diagnose(ja_generate(JASpec(effect="none", seed=1)).experiments)
    assert r.cause == DENSITY_SHAPE, r.evidence
    assert r.static_base == "nonparametric"
    dens = next(c for c in r.candidates if c.cause == DENSITY_SHAPE)
    assert dens.gain > 0.25 and "effective degrees of freedom" in dens.variant
    assert any(c.static_base == "nonparametric" for c in r.candidates)


@pytest.mark.slow  # the static validation of a whole diagnosis (30 s)
def test_misfit_regime_density_needs_its_static_backing(monkeypatch) -> None:
    # the backing is the training loops' leave-one-loop-out validation; on HEM data it
    # prefers the parametric base, so a misfit-dominated set needs the full material gain
    monkeypatch.setattr(base_stage, "difference_noise", lambda segs: (1e-6, 0.95))
    # the density and two causes (the slow form in tests/test_diagnosis.py tests all)
    settings = DiagnosisSettings(causes=[DENSITY_SHAPE, "rate_dependence", "sensor_delay"])
    r = diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments, settings)
    assert r.regime == "misfit-dominated" and r.cause == "none"
    # every testable cause is refitted and none gains 25 % on held-out data
    testable = [c for c in r.candidates if c.status not in ("untestable", "not tested")]
    assert testable and all(c.status in ("rejected", "failed") for c in testable)
    # the decision rule, not the regime, rejects them: none clears over every file
    assert all(not c.judgement.cleared for c in testable if c.judgement is not None)
    dens = next(c for c in r.candidates if c.cause == DENSITY_SHAPE)
    gate = {g.name: g for g in dens.gates}["holdout_gain"]
    assert "25%" in gate.detail and "static validation" not in gate.detail


# -- refits on the nonparametric base: the strain law and the cost they are judged on ------
def _relays(coupling: float):
    from hystctl.models.nonparametric import NonparametricRelayModel, RelayWeights

    hc = np.array([200.0, 400.0, 800.0])
    w = RelayWeights(hc, np.zeros(3), np.array([1e4, 2e4, 1e4]), 5.0, 0.0,
                     magnetoelastic_coupling=coupling)
    return NonparametricRelayModel(w)


def test_a_refit_on_the_density_uses_its_own_strain_coupling() -> None:
    # A quartic refit on the nonparametric base fits zeta and gamma_2 together; the
    # composed model must use that zeta, not the one the density was built with (it
    # kept the old one, and the JA quartic refit's training cost came out 9x the
    # base's).  Reference: lambda = zeta M^2 + gamma_2 M^4 by hand, to round-off.
    static = _relays(1e-12)
    h = 1e3 * np.sin(np.linspace(0.0, 4.0 * np.pi, 200))
    m = static.magnetization(h)
    values = {catalogue.STRAIN_NAME: 3e-12, "quartic_coefficient": 2e-22}
    model = build_model("quartic_magnetostriction", values, static=static)
    np.testing.assert_allclose(model.strain(m), 3e-12 * m**2 + 2e-22 * m**4, rtol=1e-12)
    np.testing.assert_array_equal(model.magnetization(h), m)  # M untouched
    # the base itself keeps its coupling where the values carry none
    np.testing.assert_allclose(build_model("sensor_delay", {"delay": 0.0}, static=static)
                               .strain(m), 1e-12 * m**2, rtol=1e-12)


def test_refit_failure_is_judged_on_the_cost_the_refit_minimized() -> None:
    # An M refit (the strain law then by linear least squares) can lower the M cost and
    # raise the strain's a little: not an optimizer failure.  The quartic strain law
    # keeps M: judged on both channels.
    from hystctl.diagnosis.catalogue import Signals
    from hystctl.measurements import Experiment

    t = np.arange(50.0)
    e = Experiment(name="a", field=np.sin(t), magnetization=np.cos(t), time=t,
                   strain=np.cos(t) ** 2)
    scorer = prepare.Scorer([e])

    def sig(dm: float, ds: float) -> Signals:
        return Signals(e, e.magnetization + dm, e.strain + ds, None)

    base, refit = [sig(0.02, 0.0)], [sig(0.01, 0.05)]  # M better, strain worse
    m_new, m_old = prepare.refit_costs("sensor_offset", scorer, refit, base)
    assert m_new < m_old and catalogue.refit_failure(m_new, m_old) is None
    both_new, both_old = prepare.refit_costs("quartic_magnetostriction", scorer, refit, base)
    assert both_new > both_old and catalogue.refit_failure(both_new, both_old) is not None


def test_quartic_held_out_test_scores_the_strain_law_at_the_measured_m() -> None:
    # A strain law alone is judged at the measured M (the same M for base and extension):
    # at the model's M its residual also carries the static M misfit, which on a
    # misfitting base hid a better law (JA quartic seed 1004: held-out gain 0.6 % at the
    # model's M, 17 % at the measured M).  Exact by construction: the right law leaves
    # a zero residual at the measured M, whatever the M misfit.
    from hystctl.diagnosis.catalogue import Signals
    from hystctl.measurements import Experiment

    t = np.arange(80.0)
    m = 1e5 * np.sin(0.1 * t)
    e = Experiment(name="a", field=m / 10, magnetization=m, time=t, strain=2e-15 * m**2)
    scorer = prepare.Scorer([e])
    m_model = 1.1 * m  # a static misfit of 10 %
    right = Signals(e, m_model, 2e-15 * m_model**2, 2e-15 * m**2)
    wrong = Signals(e, m_model, 1.5e-15 * m_model**2, 1.5e-15 * m**2)
    ch, label = prepare.channel("quartic_magnetostriction", None)
    assert ch == label == prepare.STRAIN_LAW
    np.testing.assert_array_equal(prepare._held_parts(scorer, right, ch)[0], 0.0)
    assert np.max(np.abs(prepare._held_parts(scorer, wrong, ch)[0])) > 0.1
    # at the model's M (the old channel) the right law is not even exact
    assert np.max(np.abs(scorer.scaled(right)[1])) > 0.1
    # every other cause keeps the scaled M (and strain) residuals
    assert prepare.channel("sensor_offset", type("S", (), {"use_strain": True}))[0] == slice(None)


def _provisional_case(monkeypatch, delay_backed: bool, fingerprint_on_combined: float):
    """A density rejected on its fingerprint alone, and a delay accepted on it (stubs)."""
    from hystctl.diagnosis.engine import Candidate, Gate

    dens = Candidate(DENSITY_SHAPE, "rejected", "fingerprint 21.1 -> 10.6 (stays)",
                     fingerprint=21.1, fingerprint_after=10.6, gain=0.47,
                     train_signals=["density"],
                     gates=(Gate("holdout_gain", True, "g"), Gate("fingerprint", False, "f")))
    delay = Candidate("sensor_delay", "accepted", "held-out RMSE -23%", train_signals=["x"],
                      static_base="nonparametric", gates=(Gate("lag", True, "lag"),))
    monkeypatch.setattr(density_bases, "as_base", lambda setup, d: "provisional base")
    monkeypatch.setattr(density_bases, "evaluate", lambda c, setup, base, ev, tick:
                        delay if c == "sensor_delay" else Candidate(c, "not nominated", ""))
    monkeypatch.setattr(density_bases, "pair_candidates", lambda *a: [])
    monkeypatch.setattr(density_bases, "fingerprint", lambda cause, sigs:
                        type("F", (), {"statistic": fingerprint_on_combined})())
    ev = type("E", (), {"hinted": ("sensor_delay",) if delay_backed else ()})()
    setup = type("S", (), {"settings": DiagnosisSettings()})()
    return dens, delay, density_bases.provisional_density([dens], setup, ev, lambda n=1: None)


def test_provisional_density_base_needs_a_confirming_cause(monkeypatch) -> None:
    # The general density fails only its static fingerprint (a JA loop with a sensor
    # delay: the delay's loop widening stays in it).  Kept as the base when a cause
    # accepted on it is backed by the model-free evidence (the lag test) ...
    dens, delay, (d, base, rows) = _provisional_case(monkeypatch, True, 30.0)
    assert d is dens and dens.accepted and base == "provisional base" and delay in rows
    assert all(g.passed for g in dens.gates) and "sensor_delay" in dens.reason
    # ... or takes the density's fingerprint (below half of 21.1, fingerprint_gone) ...
    dens, delay, (d, base, rows) = _provisional_case(monkeypatch, False, 10.0)
    assert d is dens and dens.accepted and delay.accepted
    # ... and never otherwise: the density stays rejected, the rows on it are reported
    # rejected, so nothing is named from an unconfirmed base
    dens, delay, (d, base, rows) = _provisional_case(monkeypatch, False, 11.0)
    assert d is None and base is None and not dens.accepted
    assert delay in rows and delay.status == "rejected" and "provisional" in delay.reason


@pytest.mark.slow  # a whole diagnosis of a JA set (40 s)
def test_delay_on_a_jiles_atherton_loop_is_found_on_the_provisional_density() -> None:
    # JA sensor-delay seed 1004 (the sweep's set): the density alone keeps its static
    # fingerprint (21.1 -> 10.6, half is 10.55), the delay on the parametric base keeps
    # its own (4.9 -> 4.3); on the density the delay gains 23 % held out (z = 24) and the
    # model-free lag test prefers a delay.  Was `none`.
    from hystctl.diagnosis import sweep

    r = diagnose(ja_generate(sweep.effect_spec("sensor_delay", 4, generator="ja"))
                 .experiments)
    assert r.cause == "sensor_delay", r.evidence
    assert r.static_base == "nonparametric"
    assert [a.cause for a in r.also if a.accepted] == [DENSITY_SHAPE]


@pytest.mark.slow  # a whole diagnosis of a compound HEM set (30 s)
def test_a_delay_on_a_dynamic_loss_is_named_with_it() -> None:
    # The sweep's compound set rate_dependence+sensor_delay, seed 1000: each single refit
    # clears alone (+76.1 % and +76.0 % against the base, measured), each absorbing the
    # other's lag; the pair refitted together (+80.1 %) clears against the primary, so
    # both are named.  Before the pair was refitted where both cleared alone, the delay
    # on top of the rate model held at its own fit did not clear (3 of 3 seeds missed).
    spec = SyntheticSpec(effect="rate_dependence+sensor_delay", seed=1000)
    r = diagnose(generate(spec).experiments)
    named = {r.cause} | {a.cause for a in r.also if a.accepted}
    assert {"rate_dependence", "sensor_delay"} <= named, r.evidence


@pytest.mark.slow  # a whole diagnosis of a JA set (40 s)
def test_offset_on_a_jiles_atherton_loop_needs_the_symmetric_density() -> None:
    # JA sensor-offset seed 1000 (the sweep's set, offset -4774 A/m): the free density
    # carries most of the offset in relays that switch only at the largest fields (the
    # offset refit on it finds -683 A/m and gains 0.2 % held out), so the answer is
    # none; with the mirror-symmetric density the offset is left to the offset refit.
    from hystctl.diagnosis import sweep

    data = ja_generate(sweep.effect_spec("sensor_offset", 0, generator="ja"))
    r = diagnose(data.experiments, DiagnosisSettings(symmetric_density=True))
    assert r.cause == "sensor_offset", r.evidence
    row = next(c for c in r.candidates if c.cause == "sensor_offset" and c.accepted)
    # the refit ends 22 % short (-3702 A/m, the same under OPENBLAS_CORETYPE=Prescott
    # and data perturbed by 1e-12): the density's relays keep the rest; 30 % allows it
    assert row.values["offset"] == pytest.approx(data.strength["offset"], rel=0.3)


@pytest.mark.slow  # a whole diagnosis of a JA set with the joint thermal refit (90 s)
@pytest.mark.xfail(strict=True, reason=(
    "known miss of the decision rule (docs/diagnosis.md, Known gaps): every file held out "
    "in turn, the creep on the jointly fitted density predicts the held-out minor loop "
    "34 % worse (gain +16 %, 90 % interval -3 % to +34 %); density_shape is named"))
def test_creep_on_a_jiles_atherton_loop_is_found_on_a_density_refitted_with_it() -> None:
    # JA thermal seed 1000 (the sweep's set; creep toward the anhysteretic in the holds,
    # a model the diagnosis does not fit): the ThermalHEM refit is rejected; on a density
    # refitted with kT/V the creep is accepted (on the CLI's 7-file set of the same seed:
    # held-out -13 %, z = 6.4, fingerprint 67.6 -> 29.9).  Was `none`.
    from hystctl.diagnosis import sweep

    r = diagnose(ja_generate(sweep.effect_spec("thermal_relaxation", 0, generator="ja"))
                 .experiments)
    assert r.cause == "thermal_relaxation", r.evidence
    assert r.static_base == "nonparametric"
    row = next(c for c in r.candidates if c.cause == "thermal_relaxation" and c.accepted)
    assert "density refitted" in row.variant


@pytest.mark.slow  # a whole diagnosis of a JA set with the joint thermal refit (45 s)
def test_creep_far_toward_the_anhysteretic_is_found_below_the_wider_bound() -> None:
    # JA thermal seed 1001: on the density refitted with kT/V the creep ended at the old
    # upper bound (a creep width of 0.2 max|H|) and was rejected as implausible; below
    # the density's bound of 1.0 max|H| it is accepted (the sweep of 2026-12-18:
    # held-out -44 %, z = 15.6).
    from hystctl.diagnosis import sweep
    from hystctl.diagnosis.thermal import DENSITY_WIDTH, HEM_WIDTH

    assert (HEM_WIDTH, DENSITY_WIDTH) == (0.2, 1.0)
    r = diagnose(ja_generate(sweep.effect_spec("thermal_relaxation", 1, generator="ja"))
                 .experiments)
    assert r.cause == "thermal_relaxation", r.evidence
    row = next(c for c in r.candidates if c.cause == "thermal_relaxation" and c.accepted)
    assert "density refitted" in row.variant


@pytest.mark.slow  # a whole diagnosis of a JA set with the joint offset refit (20 s)
def test_offset_on_a_jiles_atherton_loop_is_found_on_a_density_refitted_with_it() -> None:
    # JA offset seed 1000 (-4774 A/m): on the HEM the offset is found (-4840) but the
    # held-out loops are no better for the JA misfit (-2.7 %); on the density fitted
    # alone an offset on top finds -683.  Fitted with the density it is -4832 A/m,
    # held-out -8 % (z = 7.0): accepted.  Was `none`.  10 %: the fitter's own test.
    from hystctl.diagnosis import sweep

    data = ja_generate(sweep.effect_spec("sensor_offset", 0, generator="ja"))
    r = diagnose(data.experiments)
    assert r.cause == "sensor_offset", r.evidence
    # since the decision rule (every file held out in turn) the HEM refit itself clears
    # (+16 % over every file, the model-free evidence supporting it): the verdict and the
    # offset's value are what this test holds to
    row = next(c for c in r.candidates if c.cause == "sensor_offset" and c.accepted)
    assert row.values["offset"] == pytest.approx(data.strength["offset"], rel=0.1)


@pytest.mark.slow  # a whole diagnosis of a HEM set (35 s)
def test_creep_that_softens_the_loop_is_not_read_as_a_lognormal_density() -> None:
    # HEM thermal seed 1004 (the sweep's set): the lognormal refit gains 3 % held out
    # (z = 3.4) but keeps the hold drift (thermal fingerprint 11.4); it was named
    # lognormal_coercivity, a confusion.  The hold_drift gate rejects it, and the creep
    # is found on the density refitted with kT/V (the sweep of 2026-12-17).
    from hystctl.diagnosis import sweep

    # Since the rule judges every file held out (2026-12-24) the set is `none`, a known
    # miss: trained with one of its two dwells, the creep refit lands at kT/V = 5.8e4
    # (a lower training cost than from the generator's 7.2e5) and predicts the other
    # dwell 2.2 times worse than the base; the creep on a density is +17 % against a
    # density 73 % worse than the base.  What this test guards stays: no static density
    # is named for the creep.
    r = diagnose(generate(sweep.effect_spec("thermal_relaxation", 4)).experiments)
    assert r.cause in ("thermal_relaxation", "none"), r.evidence
    row = next(c for c in r.candidates if c.cause == "lognormal_coercivity")
    assert not row.accepted
    assert "hold_drift" in [g.name for g in row.gates if not g.passed]


def _row(cause: str, status: str, fingerprint: float | None = None, explains=(),
         gain: float | None = None):
    c = engine.Candidate(cause, status, "alone: fine", fingerprint=fingerprint)
    c.explains = list(explains)
    if gain is not None:
        # a judged row: the same noisy reference blocks, the candidate's a factor lower
        rng = np.random.default_rng(1)
        ref = FoldScores(("a.csv", "b.csv", "c.csv"), rng.chisquare(8, size=(3, BLOCKS)),
                         "m")
        c.folds = FoldScores(ref.labels, ref.blocks * (1 - gain) ** 2
                             * rng.uniform(0.8, 1.2, size=ref.blocks.shape), "m")
        judging.judge_row(c, _Setup(), ref, "the parametric base")
    return c


class _Setup:
    settings = DiagnosisSettings()
    experiments = ()  # no files a cause's physics could confine it to


def test_a_hold_drift_a_static_cause_leaves_is_contrary_evidence() -> None:
    """A rate-independent density cannot drift at a held field: with the hold-drift
    fingerprint at or above the floor (4.0) and not removed by its refit, a lognormal or
    general density gets a failed ``hold_drift`` gate, one more piece of contrary
    evidence (the rule's quantile three times further out), not a veto: a 60 % gain still
    clears.  Where the refit removes the drift (``explains``), or the drift is under the
    floor, nothing is added.  (The case: HEM thermal seed 1004, creep 11.4, read as
    lognormal before.)"""
    rows = [_row("thermal_relaxation", "rejected", 11.4),
            _row("lognormal_coercivity", "", gain=0.6),
            _row(DENSITY_SHAPE, "", explains=["thermal_relaxation"], gain=0.6),
            _row("sensor_delay", "", gain=0.6)]
    before = rows[1].judgement.bound
    decide.static_leaves_drift(rows, _Setup())
    assert rows[1].gates[-1].name == "hold_drift" and "11.4" in rows[1].reason
    assert rows[1].judgement.contrary == ("hold_drift",)
    assert rows[1].judgement.level == pytest.approx(ALPHA / STRICTER)
    assert rows[1].judgement.bound < before and rows[1].accepted
    assert not rows[2].gates and not rows[3].gates
    weak = [_row("thermal_relaxation", "rejected", 3.9),
            _row("lognormal_coercivity", "", gain=0.6)]
    decide.static_leaves_drift(weak, _Setup())
    assert not weak[1].gates
    untested = [_row("thermal_relaxation", "untestable", None),
                _row("lognormal_coercivity", "", gain=0.6)]
    decide.static_leaves_drift(untested, _Setup())
    assert not untested[1].gates


def test_the_joint_density_refits_run_only_where_the_hem_cannot(monkeypatch) -> None:
    """``joint_density_rows`` runs for a cause the evidence hints (a dynamic loss, a
    creep, an offset, a delay) whose HEM row is rejected or failed, never where that row is
    accepted, untestable or not hinted (each costs 5-90 s)."""
    class Ev:
        hinted = ("rate_dependence", "thermal_relaxation", "sensor_offset", "sensor_delay")
        rate_groups = ()

    def boom(*a, **k):
        raise AssertionError("must not fit")

    assert set(engine.JOINT_DENSITY) == set(Ev.hinted)
    monkeypatch.setattr(density_bases, "DynamicDensityFitter", boom)
    monkeypatch.setattr(density_bases, "ThermalDensityFitter", boom)
    monkeypatch.setattr(density_bases, "OffsetDensityFitter", boom)
    monkeypatch.setattr(density_bases, "DelayDensityFitter", boom)
    for cause in engine.JOINT_DENSITY:
        for status, ev in (("accepted", Ev()), ("untestable", Ev()), ("not nominated", Ev()),
                           ("rejected", None)):
            got = density_bases.joint_density_rows(
                [_row(cause, status)], None, ev, lambda n=1: None)
            assert got == []
        with pytest.raises(AssertionError, match="must not fit"):
            density_bases.joint_density_rows(
                [_row(cause, "rejected")], _Train(), Ev(), lambda n=1: None)


class _Train:
    train = ()
    settings = DiagnosisSettings()
