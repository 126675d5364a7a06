"""diagnose on generated data sets with one hidden effect (hystctl.diagnosis.synthetic).

Effects are hidden at a seeded random moderate strength (RMS change 1.5-3x the
noise level, 0.3 % of range) with base parameters varied 10 % around the paper's
Terfenol-D set (Section 2.1).  Detection currently works for sensor_delay (the
fast test); the full catalogue sweep and the null false-positive rate are slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis.engine import DiagnosisSettings, choose_holdout, diagnose
from hystctl.diagnosis.statistics import effective_size, improvement_z
from hystctl.diagnosis.synthetic import EFFECTS, SyntheticSpec, generate
from hystctl.errors import DiagnosisError

CATALOGUED = ("rate_dependence", "thermal_relaxation", "lognormal_coercivity",
              "quartic_magnetostriction", "sensor_delay")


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


def test_holdout_default_is_the_highest_frequency() -> None:
    ds = generate(SyntheticSpec(seed=0))
    idx, why = choose_holdout(ds.experiments, [])
    assert [ds.experiments[i].name for i in idx] == ["major_16Hz"]
    assert "highest" in why


def test_none_on_clean_white_noise() -> None:
    r = diagnose(generate(SyntheticSpec(effect="none", seed=1)).experiments)
    assert r.cause == "none", [c.row() for c in r.candidates]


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
    short = [e.with_(field=e.field[:12], magnetization=e.magnetization[:12], time=e.time[:12],
                     strain=e.strain[:12]) for e in ds[:3]]
    with pytest.raises(DiagnosisError, match="too short"):
        diagnose(short)


@pytest.mark.slow
@pytest.mark.parametrize("effect", CATALOGUED)
def test_each_catalogued_effect_is_named(effect: str) -> None:
    r = diagnose(generate(SyntheticSpec(effect=effect, seed=11)).experiments)
    assert r.cause == effect, [c.row() for c in r.candidates]


@pytest.mark.slow
def test_null_false_positive_rate() -> None:
    # >= 20 null seeds, half white and half AR(1) (rho 0.8) noise; rate must be <= 5 %
    wrong = 0
    for seed in range(20):
        noise = "white" if seed % 2 else "ar1"
        r = diagnose(generate(SyntheticSpec(effect="none", seed=100 + seed,
                                            noise=noise)).experiments)
        wrong += r.cause != "none"
    assert wrong / 20 <= 0.05
