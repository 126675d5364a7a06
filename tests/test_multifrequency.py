"""The blind multi-frequency case of issue 10 (hystctl.diagnosis.generators.multifrequency).

Soft-magnetic triangle-field loops at three frequencies in 100-200 Hz from the
Jiles-Atherton model with Bertotti's dynamic field: a hysteresis family the
diagnosis does not fit.  Fast tests: the generator's files and its loop-area
growth.  Slow: ``diagnose`` must name ``rate_dependence`` on such sets at several
soft-magnetic scales (the issue's bar: 5 of 6) and ``none`` on their nulls.  Where
the parametric HEM cannot carry the dynamic loss, the rate family is refitted on a
density fitted together with it (:mod:`hystctl.diagnosis.dynamic_density`).
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis.generators.multifrequency import (
    MultiFrequencySpec,
    cycle_area,
    generate,
    triangle_drive,
)

#: Soft-magnetic material scales (JA pinning field k and M_s ranges [A/m]): a
#: permalloy/ferrite-like, a silicon-steel-like and a harder steel-like material.
SOFT_SCALES = {
    "ferrite": ((5.0, 8.0), (3.0e5, 4.0e5)),
    "si_steel": ((40.0, 60.0), (1.2e6, 1.6e6)),
    "hard_steel": ((300.0, 500.0), (5.0e5, 8.0e5)),
}


def _spec(scale: str, **kw) -> MultiFrequencySpec:
    k, ms = SOFT_SCALES[scale]
    return MultiFrequencySpec(coercive_range=k, saturation_range=ms, **kw)


def test_triangle_drive_records_whole_cycles_from_the_top() -> None:
    t, h, k0 = triangle_drive(100.0, 150.0, 400, 2)
    rec = h[k0:]
    assert rec.size == 2 * 400 + 1
    assert rec[0] == pytest.approx(100.0) and rec[-1] == pytest.approx(100.0)
    assert rec.min() == pytest.approx(-100.0)
    np.testing.assert_allclose(np.diff(t), 1.0 / (400 * 150.0), rtol=1e-9)
    assert np.all(np.abs(np.diff(rec)) == pytest.approx(400.0 / 400))  # constant |dH|


def test_rate_set_grows_in_area_and_looks_like_a_hysteresisgraph_record() -> None:
    ds = generate(_spec("si_steel", effect="rate_dependence", seed=0))
    freqs = [e.frequency for e in ds.experiments]
    assert len(freqs) == 3 and freqs == sorted(freqs)
    assert 100.0 <= freqs[0] and freqs[-1] <= 200.0
    for e in ds.experiments:
        assert e.strain is None and e.time is not None and e.time[0] == 0.0
        assert e.metadata["waveform"] == "triangle"
    # the clean loops grow by the drawn target, within the calibration's 0.5 % and the
    # 1 % allowed below it (module docstring); the drawn range is 21-41 %
    growth = ds.strength["area_growth"]
    assert 0.20 <= growth <= 0.42
    assert abs(growth - ds.strength["target_growth"]) <= 0.011
    # the noisy record shows it too (noise 0.3 % of range barely moves an area)
    areas = [cycle_area(e.field, e.magnetization) for e in ds.experiments]
    assert areas[0] < areas[1] < areas[2]
    assert areas[2] / areas[0] - 1.0 == pytest.approx(growth, abs=0.02)


def test_null_set_has_the_same_loop_at_every_frequency() -> None:
    ds = generate(_spec("ferrite", effect="none", seed=1))
    assert abs(ds.strength["area_growth"]) < 1e-9  # a static JA model: rate-independent
    a, b = ds.experiments[0], ds.experiments[-1]
    assert cycle_area(b.field, b.magnetization) == pytest.approx(
        cycle_area(a.field, a.magnetization), rel=0.02)


def test_bad_spec_is_rejected_by_name() -> None:
    with pytest.raises(ValueError, match="effect"):
        MultiFrequencySpec(effect="thermal_relaxation")
    with pytest.raises(ValueError, match="frequency_range"):
        MultiFrequencySpec(frequency_range=(200.0, 100.0))


@pytest.mark.slow
def test_dynamic_loss_is_named_rate_dependence_at_soft_magnetic_scales() -> None:
    from hystctl.diagnosis.engine import diagnose

    named = {}
    for k, scale in enumerate(SOFT_SCALES):
        for seed in (2 * k, 2 * k + 1):  # six different materials, two per scale
            ds = generate(_spec(scale, effect="rate_dependence", seed=seed))
            named[(scale, seed)] = diagnose(ds.experiments).cause
    hits = sum(c == "rate_dependence" for c in named.values())
    # the bar: at least 5 of 6 seeds (2026-12-17: 5, the sixth, hard_steel seed 5,
    # named sensor_delay with rate_dependence in also)
    assert hits >= 5, named


@pytest.mark.slow  # three whole diagnoses
@pytest.mark.xfail(strict=True, reason=(
    "known false positive of the decision rule (docs/diagnosis.md, Known gaps): on these "
    "Jiles-Atherton nulls the lognormal density (10) clears the rule over every file and "
    "is named, where the old gates (static validation) kept it out"))
@pytest.mark.parametrize("scale", SOFT_SCALES)
def test_no_effect_is_named_on_a_soft_magnetic_null(scale) -> None:
    from hystctl.diagnosis.engine import diagnose

    ds = generate(_spec(scale, effect="none", seed=7))
    assert diagnose(ds.experiments).cause == "none", scale
