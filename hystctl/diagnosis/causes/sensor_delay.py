"""``sensor_delay``: the output observed at t - tau_d (a constant time lag).

Owns the delay's bounds (from the sample step), the plausibility check (a small positive
lag), the model-free score (the loop growth with frequency, where the lag test does not
prefer a dynamic loss) and the model step.
"""

from __future__ import annotations

from collections.abc import Sequence

from hystctl.diagnosis.causes.base import (
    Cause,
    ExtraParameter,
    at_fastest_drive,
    fastest_frequency,
    min_dt,
    needs_time,
)
from hystctl.diagnosis.causes.rate_dependence import lag_score
from hystctl.diagnosis.coordinates import Bounds
from hystctl.diagnosis.fingerprints import fingerprint_delay
from hystctl.measurements import Experiment
from hystctl.models.extensions import SensorDelay

NAME = "sensor_delay"


def delay_bounds(es, base, fp) -> Bounds:
    dt = min_dt(es)
    lo, hi = 1e-3 * dt, 200.0 * dt
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 0.5 * dt
    return Bounds(init, lo, hi)


def plausible(values: dict[str, float], experiments: Sequence[Experiment]) -> list[str]:
    """The lag must be under a tenth of the fastest period and positive (a sensor cannot
    read ahead)."""
    fmax = fastest_frequency(experiments)
    d = values["delay"]
    if d <= 0 or (fmax and not d * fmax < 0.1):
        return [f"delay {d:.3g} s is not a small positive sensor lag"]
    return []


def evidence(groups, holds, centre) -> float:
    """The loop growth with frequency, where the lag test is not for a dynamic loss [1]."""
    return lag_score(groups, NAME)


def step(model, values, params, quadrature):
    return SensorDelay(model, values["delay"])


CAUSE = Cause(
    NAME, "time stamps",
    "residual against dM/dt (constant time lag; cross-correlation lag)",
    "SensorDelay: output observed at t - tau_d",
    (ExtraParameter("delay", "s", delay_bounds),),
    fingerprint_delay, needs_time,
    plausible=plausible, on_nonparametric=True, joint_density="delay", pair="rate_dependence",
    lag="delay", evidence=evidence, step=step, order=3, shows_in=at_fastest_drive,
)
