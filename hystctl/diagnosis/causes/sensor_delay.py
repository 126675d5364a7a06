"""``sensor_delay``: the output observed at t - tau_d (a constant time lag).

Owns the delay's bounds (from the sample step), the plausibility check (a small positive
lag), the model-free score (the loop growth with frequency, where the lag test does not
prefer a dynamic loss) and the model step.
"""

from __future__ import annotations

from collections.abc import Sequence

from hystctl.diagnosis.causes.base import (
    RATE_CONTROL,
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

MAX_LAG_CYCLES = 0.1
"""A plausible sensor lag is under this fraction of the fastest drive period [1]."""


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
    if d <= 0 or (fmax and not d * fmax < MAX_LAG_CYCLES):
        return [f"delay {d:.3g} s is not a small positive sensor lag"]
    return []


def delay_search_range(train: Sequence[Experiment], bounds: tuple[float, float]
                       ) -> tuple[float, float]:
    """The delay ``bounds`` [s] narrowed, for the joint density fit, to where a delay is
    both visible and plausible: from a hundredth of the shortest sample step (a smaller
    shift changes no sample by more than round-off of the interpolation) to
    :data:`MAX_LAG_CYCLES` of the fastest drive period (:func:`plausible`'s limit);
    ``bounds`` as given where the two do not overlap [s]."""
    lo, hi = bounds
    fmax = fastest_frequency(train)
    lo2 = max(lo, 1e-2 * min_dt(train))
    hi2 = min(hi, MAX_LAG_CYCLES / fmax) if fmax else hi
    return (lo2, hi2) if lo2 < hi2 else (lo, hi)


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
    control=RATE_CONTROL,
)
