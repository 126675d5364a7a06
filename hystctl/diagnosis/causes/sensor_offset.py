"""``sensor_offset``: M_obs = M + offset (a constant offset of the M reading).

Owns the offset's bounds, the plausibility check (under 10 % of the M range), the
model-free score (the symmetric loops' centre off zero) and the model step; the strain
follows the true magnetization, not the reading.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.causes.base import Cause, ExtraParameter, all_magnetization, always
from hystctl.diagnosis.coordinates import Bounds
from hystctl.diagnosis.fingerprints import fingerprint_offset
from hystctl.measurements import Experiment
from hystctl.models.extensions import SensorOffset

NAME = "sensor_offset"


def offset_bounds(es, base, fp) -> Bounds:
    span = 0.2 * max(float(np.ptp(e.magnetization)) for e in es)
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


def plausible(values: dict[str, float], experiments: Sequence[Experiment]) -> list[str]:
    """|offset| under 10 % of the M range."""
    if not abs(values["offset"]) < 0.1 * float(np.ptp(all_magnetization(experiments))):
        return ["offset over 10 % of the M range"]
    return []


def evidence(groups, holds, centre) -> float:
    """The symmetric loops' centre in standard errors [1]."""
    return 0.0 if centre is None else abs(centre.value) / max(centre.standard_error, 1e-300)


def step(model, values, params, quadrature):
    return SensorOffset(model, values["offset"])


CAUSE = Cause(
    NAME, "M-H loops",
    "mean residual",
    "SensorOffset: M_obs = M + offset",
    (ExtraParameter("offset", "A/m", offset_bounds),),
    fingerprint_offset, always,
    plausible=plausible, on_nonparametric=True, joint_density="offset",
    generic_fingerprint=True, evidence=evidence, step=step, order=4, strain_of_true_m=True,
)
