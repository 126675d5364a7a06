"""Model-free drift of M during holds: :func:`holds` and :func:`hold_drift`.

A quasi-static model is constant while the field is held; the drift of M
against log time during each hold (:class:`HoldDrift`) is the model-free
evidence of thermal relaxation.  Its interval: ordinary least squares in ln t
with the variance widened by the residuals' integrated autocorrelation time.
Part of the model-free evidence (:mod:`hystctl.diagnosis.evidence`, which
re-exports these names).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

from hystctl.diagnosis.coordinates import hold_runs
from hystctl.diagnosis.loops import LEVEL, Estimate
from hystctl.fitting import autocorrelation_factor
from hystctl.measurements import Experiment


@dataclass(frozen=True)
class HoldDrift:
    """Drift of M during one hold, M = M_0 + s ln(1 + (t - t_0) / dt).

    Attributes
    ----------
    field : float
        Held field [A/m].
    start_time : float
        t_0, the first held sample [s].
    duration : float
        Length of the hold [s].
    slope : Estimate
        s, the change of M per e-fold of the time since the hold began [A/m].
    total_change : float
        Fitted change of M over the hold [A/m].
    """

    field: float
    start_time: float
    duration: float
    slope: Estimate
    total_change: float


def holds(field: np.ndarray, min_samples: int = 10) -> list[tuple[int, int]]:
    """Index ranges [start, stop] (inclusive) where the field is held: the holds of
    :func:`hystctl.diagnosis.coordinates.hold_runs`, the ones the creep model and its
    fingerprint see (steps within ``HELD_FIELD`` of max|H| or one ADC step on a
    noiseless record; the noise-aware test on a record with field noise).

    One definition for the evidence and the model: a tighter one here (it was 1e-12 of
    the range) broke each 2.5 s hold of a Bouc-Wen null into 40 pieces under round-off
    noise of 1e-12 on the field, and the pieces' drifts hinted a creep that the
    unperturbed set did not.
    """
    return [(a, b - 1) for a, b in hold_runs(np.asarray(field, dtype=float), min_samples)]


def hold_drift(experiment: Experiment, skip: int = 3) -> list[HoldDrift]:
    """:class:`HoldDrift` of each hold of a timed experiment (first ``skip`` samples dropped)."""
    if experiment.time is None:
        raise ValueError(f"{experiment.source or experiment.name}: holds need a time column")
    t, m = np.asarray(experiment.time, float), np.asarray(experiment.magnetization, float)
    out = []
    for a, b in holds(experiment.field):
        ts, ms = t[a + skip:b + 1], m[a + skip:b + 1]
        if ts.size < 5:
            continue
        dt = float(np.median(np.diff(t[a:b + 1])))
        x = np.log1p((ts - t[a]) / dt)
        design = np.column_stack([np.ones_like(x), x])
        coef, *_ = np.linalg.lstsq(design, ms, rcond=None)
        resid = ms - design @ coef
        dof = ts.size - 2
        s2 = float(resid @ resid) / dof * autocorrelation_factor([resid])
        cov = s2 * np.linalg.inv(design.T @ design)
        half = stats.t.ppf(0.5 + LEVEL / 2, dof) * math.sqrt(cov[1, 1])
        slope = float(coef[1])
        out.append(HoldDrift(float(experiment.field[a]), float(t[a]), float(t[b] - t[a]),
                             Estimate(slope, slope - half, slope + half),
                             slope * float(x[-1] - x[0])))
    return out
