"""``sensor_offset``: M_obs = M + offset (a constant offset of the M reading).

Owns the offset's bounds, the plausibility check (under 10 % of the M range), the
model-free score (the symmetric loops' centre off zero), its negative control (the
offset taken off the loops whose centre no history moves) and the model step; the
strain follows the true magnetization, not the reading.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.causes.base import (
    Cause,
    Control,
    ExtraParameter,
    all_magnetization,
    always,
    centred_loops,
)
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


def _centred_loops(experiments: Sequence[Experiment]) -> dict[str, dict[int, None]]:
    """The loops whose centre no history moves (:func:`~.causes.base.centred_loops`, the
    model-free evidence's loop centre comes from the same loops)."""
    return {"centred loops": dict.fromkeys(centred_loops(experiments))}


def _without_offset(model, e: Experiment, _) -> np.ndarray:
    """The model's reading of ``e`` with its sensor offset taken off [A/m]."""
    m, layer = model.magnetization(e.field, e.time), model
    while not isinstance(layer, SensorOffset):
        layer = layer.inner  # the offset wraps the model (its step is the outermost)
    return m - layer.offset


CONTROL = Control("the same model without its offset on the centred loops that span the "
                  "widest field", _centred_loops, _without_offset)
"""The negative control of an offset: an offset is the same on every file, so it must
gain on the loops whose centre no history moves; one that fits the history-dependent
centres of minor loops and dwells and worsens the centred major loops (Bouc-Wen null
2006: +46 % on a dwell, -3 to -4.5 % on each major loop) does not beat the model
without it there."""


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
    control=CONTROL,
)
