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
