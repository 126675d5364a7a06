"""``lognormal_coercivity``: the coercive density (10) instead of the normal (9).

The lognormal spread b replaces the normal width.  Owns b's bounds, the starts (the
fitted normal's mean and variance mapped into (10), and the same mean at fixed b: a
multi-start), the retry from global starts when the refit ends no better than the base
(the mapping from a truncated normal is not exact), the map back to the base
coordinates and the static density's HEM parameters.
"""

from __future__ import annotations

import math

import numpy as np

from hystctl.diagnosis.causes.base import Cause, ExtraParameter, always, in_minor_loops
from hystctl.diagnosis.coordinates import BASE_NAMES, DIAGNOSIS_QUADRATURE, Bounds, hem_parameters
from hystctl.diagnosis.fingerprints import fingerprint_lognormal
from hystctl.diagnosis.lognormal import (
    base_moments,
    coercive_moments,
    global_lognormal_starts,
    lognormal_match,
    lognormal_starts,
)

NAME = "lognormal_coercivity"


def lognormal_bounds(es, base, fp) -> Bounds:
    # start at the b that matches the mean and variance of the fitted normal (9)
    _, b = lognormal_match(*base_moments(base))
    return Bounds(float(np.clip(b, 0.03, 1.5)), 0.01, 2.0)


def static_density(values, quadrature=DIAGNOSIS_QUADRATURE):
    """The HEM parameters of the lognormal density at ``values``."""
    v = dict(values)
    v.setdefault("coercive_width", 1.0)
    return hem_parameters(v, "lognormal", values["log_spread"], quadrature)


def to_base(values: dict[str, float]) -> dict[str, float]:
    """The lognormal density (10) as the normal (9) of the same mean and standard
    deviation [SI]."""
    v = {k: x for k, x in values.items() if k in BASE_NAMES}
    p = hem_parameters({**values, "coercive_width": 1.0}, "lognormal", values["log_spread"])
    mean, var = coercive_moments(p)
    v["coercive_field_mean"] = mean
    v["coercive_width"] = math.sqrt(var)
    return v


def starts(base_values, log_spreads):
    return lognormal_starts(base_values, log_spreads)


def retry_starts(train, log_spreads):
    return global_lognormal_starts(train, log_spreads)


CAUSE = Cause(
    NAME, "M-H loops",
    "static residual structure against H on the slowest loops",
    "coercive density (10) instead of (9)",
    (ExtraParameter("log_spread", "1", lognormal_bounds),),
    fingerprint_lognormal, always, replaces=("coercive_width",),
    kind="static", generic_fingerprint=True, starts=starts, retry_starts=retry_starts,
    to_base=to_base, static_density=static_density, shows_in=in_minor_loops,
)
