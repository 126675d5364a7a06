"""A toy cause, registered by a test (tests/test_plugin_cause.py) with no other file
changed: a field sensor with a constant bias, H_rec = H_true + h_0.

It owns everything a cause owns: its parameter and bounds, fingerprint, testability,
model, plausibility check and generator hook.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from hystctl.diagnosis.catalogue import Cause, ExtraParameter, Fingerprint, Signals
from hystctl.diagnosis.coordinates import Bounds
from hystctl.diagnosis.statistics import regression_t
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel

NAME = "field_bias"


class FieldBias(HysteresisModel):
    """The model of the true response read through a biased field sensor: the model sees
    H_rec - h_0."""

    def __init__(self, inner: HysteresisModel, bias: float) -> None:
        self.inner, self.bias = inner, float(bias)

    def initial_state(self, field: float = 0.0) -> Any:
        return self.inner.initial_state(field - self.bias)

    def step(self, state: Any, field: float, dt: float = 0.0) -> float:
        return self.inner.step(state, field - self.bias, dt)

    def magnetization(self, field, time=None, state=None) -> np.ndarray:
        return self.inner.magnetization(np.asarray(field, float) - self.bias, time, state)

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        return self.inner.strain(magnetization)

    def parameters_dict(self) -> dict[str, Any]:
        return {"inner": self.inner.parameters_dict(), "field_bias": self.bias}


def _chi(s: Signals) -> np.ndarray:
    dh = np.gradient(np.asarray(s.experiment.field, float))
    dm = np.gradient(s.m_model)
    return np.where(np.abs(dh) > 0, dm / np.where(dh == 0, 1.0, dh), 0.0)


def fingerprint(sig: Sequence[Signals]) -> Fingerprint:
    """r = M(H - h_0) - M(H) ~ -h_0 dM/dH: the t of the residual on -chi."""
    coef, t = regression_t([s.residual for s in sig], [-_chi(s)[:, None] for s in sig],
                           per_segment_intercept=False)
    return Fingerprint(float(abs(t[0])), float(coef[0]),
                       f"residual ~ -h_0 dM/dH: h_0 ~ {coef[0]:.3g} A/m, t = {t[0]:.1f}")


def bounds(es: Sequence[Experiment], base: dict[str, float], fp: Fingerprint) -> Bounds:
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < 0.1 * hmax else 0.0
    return Bounds(init, -0.2 * hmax, 0.2 * hmax, log=False)


def plausible(values: dict[str, float], es: Sequence[Experiment]) -> list[str]:
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    return ([] if abs(values["field_bias"]) < 0.1 * hmax
            else ["field bias over 10 % of the field amplitude"])


def inject(e: Experiment, values: dict[str, float]) -> Experiment:
    return replace(e, field=np.asarray(e.field, float) + values["field_bias"])


def truth(rng: np.random.Generator, es: Sequence[Experiment]) -> dict[str, float]:
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    return {"field_bias": float(rng.choice([-1.0, 1.0]) * rng.uniform(0.02, 0.04) * hmax)}


CAUSE = Cause(
    NAME, "M-H loops", "residual against -dM/dH", "FieldBias: the model sees H - h_0",
    (ExtraParameter("field_bias", "A/m", bounds),), fingerprint,
    lambda all_e, train: None, extend=lambda model, v: FieldBias(model, v["field_bias"]),
    plausible=plausible, inject=inject, truth=truth,
)
