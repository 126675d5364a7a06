"""A cause registered from the test folder is diagnosed with no other file changed
(tests/toy_cause.py: a biased field sensor).

The registry (hystctl.diagnosis.catalogue.register) is the only entry point: the toy
brings its parameter, fingerprint, model, plausibility check and generator hook; the
generator puts the effect into a null set; diagnose names it through the same decision
rule as every built-in cause.
"""

from __future__ import annotations

import pytest

from hystctl.diagnosis import catalogue, sweep
from hystctl.diagnosis.engine import DiagnosisSettings, diagnose
from hystctl.diagnosis.synthetic import SyntheticSpec, generate

from . import toy_cause


@pytest.fixture
def registered():
    catalogue.register(toy_cause.CAUSE)
    yield toy_cause.NAME
    catalogue.unregister(toy_cause.NAME)


# A small, quick set (200 samples a period, a 32-point quadrature) and the toy beside two
# built-in causes that a field bias could be mistaken for (a sensor offset on M, a
# sensor delay): the verdict must be the toy, by the rule, not by elimination.
SETTINGS = dict(causes=[toy_cause.NAME, "sensor_offset", "sensor_delay"],
                quadrature_points=32)


def test_registered_cause_is_diagnosed(registered) -> None:
    data = generate(SyntheticSpec(effect=registered, seed=3, samples_per_cycle=200))
    assert abs(data.strength["field_bias"]) > 0
    r = diagnose(data.experiments, DiagnosisSettings(**SETTINGS))
    assert r.cause == registered, r.evidence
    row = next(c for c in r.candidates if c.cause == registered)
    assert row.judgement is not None and row.judgement.cleared
    # the fitted bias is the injected one to within 10 % (noise 1 %, a 32-point grid)
    assert row.values["field_bias"] == pytest.approx(data.strength["field_bias"], rel=0.1)


def test_registered_cause_is_not_named_on_a_null(registered) -> None:
    data = generate(SyntheticSpec(effect="none", seed=2001, samples_per_cycle=200))
    r = diagnose(data.experiments, DiagnosisSettings(**SETTINGS))
    assert r.cause == "none", r.evidence


def test_registry_refuses_a_taken_name() -> None:
    with pytest.raises(ValueError, match="taken"):
        catalogue.register(catalogue.CATALOGUE["sensor_offset"])
    with pytest.raises(ValueError, match="built in"):
        catalogue.unregister("sensor_offset")


def test_unregistered_cause_is_unknown() -> None:
    with pytest.raises(Exception, match="field_bias"):
        SyntheticSpec(effect=toy_cause.NAME)
    assert toy_cause.NAME not in sweep.CATALOGUED
