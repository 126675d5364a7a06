"""``thermal_relaxation``: the thermally activated kernel (5)-(6) (ThermalHEM).

Only kT/V is fitted (:mod:`hystctl.diagnosis.thermal`): its bounds and a scanned start
come from the data's field scale, and the restarts are capped (the kernel is costly).
Owns the model-free score (M drifting in the holds), the model step, its negative
control (each hold flat: a refutation test) and that it needs the parametric densities
(it combines with no nonparametric density).
"""

from __future__ import annotations

import numpy as np

from hystctl.diagnosis.causes.base import Cause, Control, in_holds, needs_dwell
from hystctl.diagnosis.coordinates import dwell_segments
from hystctl.diagnosis.fingerprints import fingerprint_thermal
from hystctl.diagnosis.thermal import build_thermal, scan_start, thermal_parameters
from hystctl.measurements import Experiment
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


def _dwell_files(experiments) -> dict[str, dict[int, None]]:
    """The files with a hold (the one variant of :data:`CONTROL`)."""
    return {"the files with a hold": {k: None for k, e in enumerate(experiments)
                                      if in_holds(e, experiments)}}


def flat_holds(m: np.ndarray, e: Experiment) -> np.ndarray:
    """``m`` with each hold of ``e`` (:func:`~hystctl.diagnosis.coordinates.dwell_segments`)
    replaced by its mean over the hold [A/m]."""
    out = np.array(m, dtype=float)
    for i0, i1 in dwell_segments(e):
        out[i0:i1] = out[i0:i1].mean()
    return out


def _without_drift_in_holds(model, e: Experiment, _) -> np.ndarray:
    """The model's M of ``e``, each hold flat at the model's own mean over it [A/m]."""
    return flat_holds(model.magnetization(e.field, e.time), e)


CONTROL = Control("the same model with each hold flat at its mean", _dwell_files,
                  _without_drift_in_holds, refutes=True)
"""The negative control of a creep, a refutation test (``Control.refutes``): what only
thermal relaxation predicts is that M drifts while the field is held.  The creep also
reshapes the driven loops (on the sweep's HEM creep sets that is most of its held-out
gain, the drift in the holds 1.5-3 noise sigmas), so the row need not beat the model
with its holds flat; but where that flat model predicts the holds better, the data
refute the drift, and the gain is a reshaping of the loops by a kT/V that relaxes
within the first samples of a hold (Bouc-Wen null 2007: +25 % against the base, the
model with flat holds 3 % better than it on the dwell files).  The control does not
look at the data: the level is the model's."""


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
    control=CONTROL,
)
