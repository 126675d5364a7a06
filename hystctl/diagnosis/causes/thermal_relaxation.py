"""``thermal_relaxation``: the thermally activated kernel (5)-(6) (ThermalHEM).

Only kT/V is fitted (:mod:`hystctl.diagnosis.thermal`): its bounds and a scanned start
come from the data's field scale, and the restarts are capped (the kernel is costly).
Owns the model-free score (M drifting in the holds), the model step, and that it needs
the parametric densities (it combines with no nonparametric density).
"""

from __future__ import annotations

from hystctl.diagnosis.causes.base import Cause, in_holds, needs_dwell
from hystctl.diagnosis.fingerprints import fingerprint_thermal
from hystctl.diagnosis.thermal import build_thermal, scan_start, thermal_parameters
from hystctl.models.nonparametric import NonparametricRelayModel

NAME = "thermal_relaxation"


def scan(train, base_values, density, quadrature) -> dict:
    """kT/V: {name: (bounds, scanned start)} [A^2/m^2]."""
    return {name: (b, scan_start(train, base_values, b, quadrature, static=density))
            for name, b in thermal_parameters(train, base_values, density).items()}


def evidence(groups, holds, centre) -> float:
    """The steepest drift of M against log time in a hold, in standard errors [1]."""
    if not holds:
        return 0.0
    return max(abs(d.slope.value) / max(d.slope.standard_error, 1e-300) for d in holds)


def step(model, values, params, quadrature):
    return build_thermal(params, quadrature, values,
                         model if isinstance(model, NonparametricRelayModel) else None)


CAUSE = Cause(
    NAME, "time stamps and a dwell (field held)",
    "dwell drift against log time",
    "ThermalHEM: thermally activated kernel (5)-(6)",
    (),
    fingerprint_thermal, needs_dwell,
    kind="dynamic", parametric_only=True, joint_density="thermal", hold_drift=True,
    evidence=evidence, scan=scan, max_restarts=1, step=step, order=1, shows_in=in_holds,
)
