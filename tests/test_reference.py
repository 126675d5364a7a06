"""The Figure 1b reference trajectory: phases, timings, and rejected timings."""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.errors import ConfigError
from hystctl.simulation.reference import ReferenceTrajectory


def test_phases_follow_figure_1b() -> None:
    # Numbers: the defaults of ReferenceTrajectory (rest to 0.1 s, ramp to 0.5 s, hold to
    # 1.0 s, 1 Hz sine of 1e-4 m peak-to-peak about 5e-5 m).  Exact arithmetic, so
    # tolerances are round-off.
    ref = ReferenceTrajectory()
    t = np.array([0.0, 0.05, 0.3, 0.5, 0.75, 1.0, 1.25, 1.75, 2.0])
    r = ref(t)
    assert r[0] == 0.0 and r[1] == 0.0  # rest
    assert r[2] == pytest.approx(0.5 * 5e-5)  # half-way up the linear ramp
    assert r[3] == pytest.approx(5e-5) and r[4] == pytest.approx(5e-5)  # hold
    assert r[5] == pytest.approx(5e-5)  # stroke starts at the hold position
    assert r[6] == pytest.approx(1e-4)  # quarter period: apogee
    assert r[7] == pytest.approx(0.0, abs=1e-18)  # three quarters: bottom
    assert ref.magnitude == pytest.approx(1e-4)  # the paper's reference magnitude
    assert ref.metrics_start == pytest.approx(2.0)
    masks = ref.phase_masks(t)
    assert masks["hold"].tolist() == [False, False, False, True, True, False, False, False,
                                      False]
    assert masks["metrics"].tolist() == [False] * 8 + [True]


def test_stroke_is_periodic_at_its_frequency() -> None:
    ref = ReferenceTrajectory(stroke_frequency=50.0, ramp_end=0.2, milling_start=0.3, end_time=0.5)
    t = np.linspace(0.3, 0.48, 50)
    np.testing.assert_allclose(ref(t), ref(t + 0.02), atol=1e-15)


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"ramp_start": -0.1}, "negative"),
        ({"ramp_start": 0.6, "ramp_end": 0.5}, "overlap"),
        ({"ramp_end": 1.2, "milling_start": 1.0}, "overlap"),
        ({"milling_start": 4.5, "end_time": 4.0}, "overlap"),
        ({"end_time": 1.5}, "no milling after the first period"),
        ({"stroke": 0.0}, "positive"),
        ({"stroke_frequency": float("nan")}, "finite"),
    ],
)
def test_bad_timings_are_one_line_config_errors(kwargs: dict, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        ReferenceTrajectory(**kwargs)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)
