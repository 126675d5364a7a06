"""A cause's negative control on Bouc-Wen sets (stages.rule.against_control).

Data: the Bouc-Wen generator (:mod:`hystctl.diagnosis.generators.bouc_wen`), a
hysteresis family that shares no code with the HEM the diagnosis fits.  A null set
has no rate effect by construction (the generator's truth), so an excess-loss row that
gains against the base must fail its control; a set with a hidden loss must pass it.
The constructed-sum checks of the control's arithmetic are in tests/test_rule.py.
"""

from __future__ import annotations

import pytest

from hystctl.diagnosis import sweep
from hystctl.diagnosis.engine import diagnose
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.runtime import evaluations_limited, pinned_threads

RATE_ONLY = DiagnosisSettings(causes=["rate_dependence"])


def _rate_row(spec):
    es = sweep.dataset("bw", sweep.synthetic_spec(spec)).experiments
    with pinned_threads(1), evaluations_limited(1):
        r = diagnose(es, RATE_ONLY)
    rows = [c for c in r.candidates if c.cause == "rate_dependence"
            and c.judgement is not None and getattr(c, "static_base", "") == "parametric"]
    return r, rows[0]


def test_an_excess_loss_on_a_bouc_wen_null_fails_its_negative_control() -> None:
    """BW null 2024 (measured: +3.6 % against the base, 90 % interval +2.7 to +4.4 %,
    clears that test; against itself with each loop at the other rates -0.0 %, the
    rule's 2 % bar far off): the excess term reshapes the static loop, not the change
    with the rate."""
    r, row = _rate_row(sweep.null_spec(24, generator="bw"))
    j = row.judgement
    assert j.gain >= j.min_gain and j.bound > 0 and not j.one_file
    assert j.control is not None and not j.control.cleared
    assert abs(j.control.gain) < 0.02
    assert not j.cleared and r.cause == "none"
    assert "does not come from its physics" in row.reason


@pytest.mark.slow
def test_a_bouc_wen_dynamic_loss_beats_its_negative_control() -> None:
    """BW rate 1003 (measured, causes limited to the rate family as here and in a full
    diagnosis alike: +30.1 % against the base, +28.2 % against its control, 90 %
    interval +19.0 to +35.9 %; the bar of +10 % is under that interval's lower end)."""
    r, row = _rate_row(sweep.effect_spec("rate_dependence", 3, generator="bw"))
    j = row.judgement
    assert j.control is not None and j.control.cleared and j.control.gain > 0.1
    assert r.cause == "rate_dependence"


THERMAL_ONLY = DiagnosisSettings(causes=["thermal_relaxation"])


def _thermal_rows(spec):
    es = sweep.dataset("bw", sweep.synthetic_spec(spec)).experiments
    with pinned_threads(1), evaluations_limited(1):
        r = diagnose(es, THERMAL_ONLY)
    return r, [c for c in r.candidates if c.cause == "thermal_relaxation"
               and c.judgement is not None]


@pytest.mark.slow
def test_a_creep_on_a_bouc_wen_null_is_refuted_by_its_flat_holds() -> None:
    """BW null 2007 (measured in a full diagnosis, 2026-12-25: the creep +25 to +32 %
    against the base, 90 % interval from +21 %, on every file but one; the same model
    with each hold flat at its own mean there predicts the dwell files 3.0 % better,
    quantile +0.9 %).  The Bouc-Wen holds do not drift; the kT/V relaxes within the
    first samples of a hold and reshapes the loops.  Before the refutation test this set
    was named `thermal_relaxation`."""
    r, rows = _thermal_rows(sweep.null_spec(7, generator="bw"))
    parametric = next(c for c in rows if c.static_base == "parametric")
    j = parametric.judgement
    assert j.clears_reference and j.gain > 0.2  # it gains, and would clear alone
    assert j.control is not None and j.control.refutation
    assert j.control.gain > 0.02 and j.control.bound > 0  # the flat holds predict better
    assert not j.cleared and "refute" in parametric.reason
    assert r.cause == "none"


@pytest.mark.slow
def test_a_bouc_wen_creep_is_not_refuted_by_its_flat_holds() -> None:
    """BW thermal 1000 (measured in a full diagnosis: +50.1 % against the base; the
    model with flat holds 12.6 % worse on the dwell files, its quantile -20.5 %)."""
    r, rows = _thermal_rows(sweep.effect_spec("thermal_relaxation", 0, generator="bw"))
    parametric = next(c for c in rows if c.static_base == "parametric")
    j = parametric.judgement
    assert j.control is not None and j.control.refutation and j.control.gain < -0.05
    assert j.cleared and r.cause == "thermal_relaxation"
