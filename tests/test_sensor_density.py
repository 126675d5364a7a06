"""Sensor effects on a relay density fitted with them (hystctl.diagnosis.sensor_density).

Data: the Jiles-Atherton generator (:mod:`hystctl.diagnosis.generators.jiles_atherton`),
a hysteresis family the diagnosis does not fit.  The references are the generator's
hidden values and the model's own definition (SensorDelay), never a value of our fit.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis import density as dens
from hystctl.diagnosis import sweep
from hystctl.diagnosis.causes.sensor_delay import delay_search_range
from hystctl.diagnosis.generators.jiles_atherton import generate as ja_generate
from hystctl.diagnosis.sensor_density import DelayDensityFitter, shifted
from hystctl.models.extensions import SensorDelay

SETTINGS = dens.DensitySettings(history="as_recorded", weighting="pooled")


class _Columns:
    """A model whose output is a fixed column: SensorDelay's reading of it is the
    reference for :func:`shifted`."""

    def __init__(self, m: np.ndarray) -> None:
        self.m = m

    def magnetization(self, field, time=None, state=None):
        return self.m


@pytest.mark.parametrize("delay", [0.0, 1e-4, 3.7e-3, 0.05])
def test_shifted_reads_the_columns_as_the_sensor_delay_model(delay) -> None:
    """Uneven sample times, delays from none to past the record's start: every column
    read at t - tau_d exactly as SensorDelay reads a model's output (np.interp, the
    first value before the record starts); agreement to round-off."""
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(5e-4, 2e-3, 400))
    cols = rng.normal(size=(t.size, 5))
    got = shifted(cols, t, delay)
    for j in range(cols.shape[1]):
        ref = SensorDelay(_Columns(cols[:, j]), delay).magnetization(np.zeros(t.size), t)
        np.testing.assert_allclose(got[:, j], ref, rtol=0, atol=1e-12)


@pytest.mark.slow  # 30-45 s under make test's two workers: over its share of the budget
def test_joint_fit_finds_a_hidden_delay_on_a_foreign_loop() -> None:
    """A JA delay set (seed 1003, 1.5-3 noise sigmas of RMS change), trained on the
    diagnosis's default training files.  The delay fitted with the weights is within
    25 % of the hidden one (measured 0.91 of it, 16 evaluations; the relays'
    approximation of the JA loop and the noise, sigma 0.3 % of the range, take the
    rest), the joint fit nests the static one (training cost not higher) and holds its
    penalty."""
    ds = ja_generate(sweep.effect_spec("sensor_delay", 3, generator="ja"))
    train = [e for e in ds.experiments
             if e.name not in ("major_16Hz", "minor_moderate_1Hz", "dwell_b")]
    fitter = DelayDensityFitter(train, SETTINGS)
    static = fitter.static()
    joint = fitter.fit(delay_search_range(train, (1e-9, 1.0)))
    hidden = ds.strength["delay"]
    assert joint.delay == pytest.approx(hidden, rel=0.25)
    assert static.delay == 0.0 and isinstance(joint.model(), SensorDelay)
    assert joint.cost <= static.cost
    assert joint.penalty == static.penalty


def test_search_range_is_the_visible_and_plausible_delays() -> None:
    """From a hundredth of the shortest step to a tenth of the fastest period, inside
    the bounds; bounds that do not overlap that range are kept as given."""
    ds = ja_generate(sweep.effect_spec("sensor_delay", 3, generator="ja"))
    dt = min(float(np.min(np.diff(e.time))) for e in ds.experiments)
    fmax = max(e.frequency for e in ds.experiments if e.frequency)
    lo, hi = delay_search_range(ds.experiments, (1e-9, 1.0))
    assert lo == pytest.approx(1e-2 * dt) and hi == pytest.approx(0.1 / fmax)
    assert delay_search_range(ds.experiments, (2.0, 3.0)) == (2.0, 3.0)


@pytest.mark.parametrize("field_noise", [0.0, 0.01])
def test_fastest_drive_is_the_16_hz_loop_even_with_a_noisy_field(field_noise) -> None:
    """The sweep's 7 files (1/4/16 Hz major loops, two 1 Hz minor loops, two dwells):
    only the 16 Hz loop drives at half the fastest rate or more (4 Hz is at 1/4 of it),
    so a delay or a dynamic loss may rest on it alone; white field noise of 1 % of the
    range (the top of issue 25's 0.1-1 %) leaves that so.  The rate of a sine of
    amplitude a at f is 2 pi f a at its peak; the 95th percentile over a stride of 1 %
    of the record is within 2 % of it for the 16 Hz loop (reference: the drive's
    formula; measured 0.995 of it)."""
    from dataclasses import replace

    from hystctl.diagnosis.causes.base import at_fastest_drive, drive_rate

    rng = np.random.default_rng(11)
    ds = ja_generate(sweep.effect_spec("rate_dependence", 0, generator="ja"))
    exps = []
    for e in ds.experiments:
        span = float(np.ptp(e.field))
        exps.append(replace(e, field=e.field + rng.normal(0.0, field_noise * span, len(e))))
    fast = [e.name for e in exps if at_fastest_drive(e, exps)]
    assert fast == ["major_16Hz"]
    top = next(e for e in ds.experiments if e.name == "major_16Hz")
    peak = 2 * np.pi * 16.0 * float(np.max(np.abs(top.field)))
    assert drive_rate(top) == pytest.approx(peak, rel=0.02)
