"""``rate_dependence``: Bertotti's dynamic field on the relays (doi:10.1109/20.43994).

The relays see H - tau dM/dt - g sgn(dM/dt) |dM/dt|^(1/2): classical (eddy-current)
loss, excess (domain-wall) loss or both (:data:`RATE_FAMILY`, fitted member by member).
Owns the loss time constant's unit and bounds, the family, the plausibility checks,
the model-free score (the loop growth with frequency along one field path, where the
lag test does not prefer a constant delay) and the model step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.causes.base import (
    RATE_CONTROL,
    Cause,
    ExtraParameter,
    at_fastest_drive,
    fastest_frequency,
    min_dt,
    needs_frequencies,
)
from hystctl.diagnosis.coordinates import Bounds
from hystctl.diagnosis.fingerprints import fingerprint_rate
from hystctl.measurements import Experiment
from hystctl.models.extensions import DynamicLossHEM

NAME = "rate_dependence"


def tau_unit(es: Sequence[Experiment]) -> float:
    """The data's own unit of the loss time constant tau of H - tau dM/dt [s].

    tau dM/dt is a field, so tau scales as time x field / magnetization: one
    sample step times range(H) / range(M).  Bounds in this unit are the same
    for every material scale (a Terfenol-D set's unit is about dt / 8).
    """
    h_range = max(float(np.ptp(e.field)) for e in es)
    m_range = max(float(np.ptp(e.magnetization)) for e in es)
    return min_dt(es) * h_range / max(m_range, 1e-300)


def tau_bounds(es, base, fp) -> Bounds:
    # loop-widening time constant: from ~1e-6 of the data's unit to many of them
    unit = tau_unit(es)
    lo, hi = 1e-6 * unit, 1e4 * unit
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 1e-3 * unit
    return Bounds(init, lo, hi)


def max_rate(es) -> float:
    """Largest |dM/dt| of the timed data [A/(m s)] (moving samples only)."""
    out = 0.0
    for e in es:
        if e.time is None:
            continue
        dt = np.diff(e.time)
        ok = dt > 0
        if np.any(ok):
            out = max(out, float(np.percentile(np.abs(np.diff(e.magnetization)[ok] / dt[ok]),
                                               99)))
    return out or 1.0


def excess_bounds(es, base, fp) -> Bounds:
    # excess-loss coefficient g: the dynamic field g |dM/dt|^(1/2) at the data's own
    # largest rate from 1e-7 to 0.5 of the field amplitude (a correction, not the loop)
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    hi = 0.5 * hmax / math.sqrt(max_rate(es))
    return Bounds(1e-3 * hi, 1e-7 * hi, hi)


#: The rate-dependence family (Bertotti's dynamic field, doi:10.1109/20.43994): the
#: extra parameters each member fits.  ``classical``: H - tau dM/dt (eddy currents);
#: ``excess``: H - g sgn(dM/dt) |dM/dt|^(1/2) (domain-wall dynamics); ``both``.
RATE_FAMILY: dict[str, tuple[ExtraParameter, ...]] = {
    "classical": (ExtraParameter("time_constant", "s", tau_bounds),),
    "excess": (ExtraParameter("excess_coefficient", "(A/m) (A/(m s))^(-1/2)",
                              excess_bounds),),
}
RATE_FAMILY["both"] = RATE_FAMILY["classical"] + RATE_FAMILY["excess"]


def plausible(values: dict[str, float], experiments: Sequence[Experiment]) -> list[str]:
    """The loss time constant must be a small correction at the fastest drive,
    2 pi f_max tau < 0.1 (else the "quasi-static" base is not), and the excess field
    g |dM/dt|^(1/2) at the data's largest rate under half the field amplitude."""
    out = []
    fmax = fastest_frequency(experiments)
    if fmax:
        x = 2.0 * math.pi * fmax * values.get("time_constant", 0.0)
        if not x < 0.1:
            out.append(f"2 pi f_max tau = {x:.2g} >= 0.1 (not a small dynamic loss)")
    if values.get("excess_coefficient", 0.0) > 0:
        h_exc = values["excess_coefficient"] * math.sqrt(max_rate(experiments))
        hmax = max(float(np.max(np.abs(e.field))) for e in experiments)
        if not h_exc < 0.5 * hmax:
            out.append(f"excess field {h_exc:.3g} A/m at the largest dM/dt is not a small "
                       f"correction to the field amplitude {hmax:.3g} A/m")
    return out


def lag_score(groups, signature: str) -> float:
    """The largest loop-growth z of the rate groups whose lag test does not prefer the
    other signature (the lag test's preferred cause, or undecided) [1]."""
    score = 0.0
    for grp in groups:
        if grp.lag.preferred in (signature, "undecided"):
            score = max(score, grp.contrast.z_score)
    return score


def evidence(groups, holds, centre) -> float:
    """The loop growth with frequency, where the lag test is not for a delay [1]."""
    return lag_score(groups, NAME)


def step(model, values, params, quadrature):
    """The relays driven by the dynamic field at ``values``."""
    return DynamicLossHEM(model, values.get("time_constant", 0.0),
                          values.get("excess_coefficient", 0.0))


CAUSE = Cause(
    NAME, "time stamps and drives at two or more frequencies",
    "residual against chi dM/dt (loop widening ~ tau chi^2 dH/dt)",
    "DynamicLossHEM: relays driven by H - tau dM/dt - g sgn(dM/dt)|dM/dt|^(1/2) "
    "(classical, excess or both: RATE_FAMILY)",
    RATE_FAMILY["classical"],
    fingerprint_rate, needs_frequencies,
    plausible=plausible, kind="dynamic", on_nonparametric=True, joint_density="dynamic",
    pair="sensor_delay", lag="dynamic", evidence=evidence, family=RATE_FAMILY, step=step,
    order=1, shows_in=at_fastest_drive, control=RATE_CONTROL,
)
