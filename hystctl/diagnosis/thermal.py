"""The ``thermal_relaxation`` candidate: A's ThermalHEM (5)-(6) in diagnosis coordinates.

Only kT/V is fitted: for barriers large against kT/V the switching time is
tau exp(barrier V / kT), so the attempt time tau and kT/V enter almost only
through kT ln(t / tau); tau is fixed at :data:`ATTEMPT_TIME`.  Relays creep
when their effective field is within about sqrt(2 eta kT ln(t / tau)) of
their coercive field, which sets the bounds from the data's field scale.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.coordinates import Bounds, dwell_segments, hem_parameters
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.nonparametric import NonparametricRelayModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings
from hystctl.models.thermal import ThermalHEM, ThermalParameters, ThermalRelays

ATTEMPT_TIME = 1e-9
"""Fixed attempt time tau of the switching likelihoods [s]."""

NAME = "thermal_energy_density"


def creep_width(kt: float, eta: float, seconds: float = 1.0) -> float:
    """Field distance from the threshold within which relays creep in ``seconds`` [A/m]."""
    return math.sqrt(2.0 * eta * kt * math.log(seconds / ATTEMPT_TIME))


def kt_for_width(width: float, eta: float, seconds: float = 1.0) -> float:
    """kT/V giving a creep width ``width`` [A/m] (inverse of :func:`creep_width`) [A^2/m^2]."""
    return width**2 / (2.0 * eta * math.log(seconds / ATTEMPT_TIME))


def build_thermal(params: HEMParameters | None, quadrature: QuadratureSettings,
                  values: dict[str, float],
                  static: NonparametricRelayModel | None = None) -> HysteresisModel:
    """ThermalHEM at the fitted kT/V; on a nonparametric density (``static``) its relays
    with the same kernel (:class:`~hystctl.models.thermal.ThermalRelays`, eta kT/V)."""
    thermal = ThermalParameters(values[NAME], ATTEMPT_TIME)
    if static is not None:
        return ThermalRelays(static.weights, thermal)
    return ThermalHEM(params, quadrature, thermal)


#: Widest creep of the HEM refit, as a fraction of max|H| [1].
HEM_WIDTH = 0.2

#: Widest creep of the density refit, as a fraction of max|H|: all of the driven range
#: within a second, beyond which no hysteresis is left on the data's time scale [1].
DENSITY_WIDTH = 1.0


def thermal_parameters(train: Sequence[Experiment], base: dict[str, float],
                       static: NonparametricRelayModel | None = None) -> dict[str, Bounds]:
    """Bounds of kT/V: creep widths from 1e-4 to :data:`HEM_WIDTH` of max|H| [A^2/m^2]; on
    a density (``static``), of eta kT/V with eta = 1, up to :data:`DENSITY_WIDTH`.

    The density's weights are refitted with kT/V, so its coercive fields can grow as the
    creep widens (the HEM's normal density cannot follow): the Jiles-Atherton creep sets,
    whose M relaxes far toward the anhysteretic in a hold, ended at 0.2 (seeds 1001 and
    1004) and are found below 1.0.
    """
    hmax = max(float(np.max(np.abs(e.field))) for e in train)
    eta = 1.0 if static is not None else 1.0 / base["reversible_susceptibility"]
    widest = DENSITY_WIDTH if static is not None else HEM_WIDTH
    lo, hi = kt_for_width(1e-4 * hmax, eta), kt_for_width(widest * hmax, eta)
    return {NAME: Bounds(kt_for_width(5e-3 * hmax, eta), lo, hi)}


def synthetic_thermal(params: HEMParameters, quadrature: QuadratureSettings,
                      strength: float) -> HysteresisModel:
    """Generator model: ``strength`` scales kT/V from a creep width of 0.3 % of 1e5 A/m."""
    kt = strength * kt_for_width(300.0, params.reciprocal_slope)
    return ThermalHEM(params, quadrature, ThermalParameters(kt, ATTEMPT_TIME))


def scan_start(train: Sequence[Experiment], base: dict[str, float], bounds: Bounds,
               quadrature: QuadratureSettings, points: int = 9,
               static: NonparametricRelayModel | None = None) -> float:
    """Starting kT/V: the value on a log grid whose creep best matches the dwell data.

    On the training files with a hold only, each grid value's ThermalHEM (at the
    base fit's material values) is compared with the data after removing each
    hold's mean: what is left is the creep shape the base model cannot follow.
    Creep is not monotonic in kT/V (too cold: no relay crosses; too hot: all at
    equilibrium within a sample), so a local fit from a fixed start can stall [A^2/m^2].
    """
    dwell = [e for e in train if e.time is not None and dwell_segments(e)]
    if not dwell:
        return bounds.initial
    params = None if static is not None else hem_parameters(base, "normal", 0.5, quadrature)
    best, best_cost = bounds.initial, math.inf
    for kt in np.geomspace(bounds.lower, bounds.upper, points):
        model = build_thermal(params, quadrature, {NAME: float(kt)}, static)
        cost = 0.0
        for e in dwell:
            r = e.magnetization - model.magnetization(e.field, e.time)
            for i0, i1 in dwell_segments(e):
                seg = r[i0 + 3:i1]
                cost += float(np.sum((seg - seg.mean()) ** 2))
        if cost < best_cost:
            best, best_cost = float(kt), cost
    return best
