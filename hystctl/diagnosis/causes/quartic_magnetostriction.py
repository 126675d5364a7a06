"""``quartic_magnetostriction``: lambda = gamma_1 M^2 + gamma_2 M^4 (the strain channel).

Only the strain law changes: the M parameters stay those of the base fit and gamma_1,
gamma_2 are a linear least-squares fit, judged at the measured M.  Owns gamma_2's bounds,
the plausibility check (a correction to the quadratic law) and the model step.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.causes.base import (
    STRAIN,
    Cause,
    ExtraParameter,
    all_magnetization,
    needs_strain,
)
from hystctl.diagnosis.coordinates import STRAIN_NAME, Bounds
from hystctl.diagnosis.fingerprints import fingerprint_quartic
from hystctl.measurements import Experiment
from hystctl.models.extensions import QuarticMagnetostriction

NAME = "quartic_magnetostriction"


def quartic_bounds(es, base, fp) -> Bounds:
    mmax = max(float(np.max(np.abs(e.magnetization))) for e in es)
    zeta = base.get(STRAIN_NAME, 1e-15)
    span = 5.0 * zeta / mmax**2
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


def plausible(values: dict[str, float], experiments: Sequence[Experiment]) -> list[str]:
    """|gamma_2| M_max^2 < 0.5 gamma_1: a correction to the quadratic law, not a
    replacement."""
    g1, g2 = values.get(STRAIN_NAME, 0.0), values["quartic_coefficient"]
    mmax = float(np.max(np.abs(all_magnetization(experiments))))
    if g1 <= 0 or not abs(g2) * mmax**2 < 0.5 * g1:
        return [f"|gamma_2| M_max^2 / gamma_1 = {abs(g2) * mmax**2 / max(g1, 1e-300):.2g}"
                " >= 0.5 (not a correction to lambda = gamma_1 M^2)"]
    return []


def step(model, values, params, quadrature):
    return QuarticMagnetostriction(model, values["quartic_coefficient"])


CAUSE = Cause(
    NAME, "strain",
    "strain residual at the measured M against M^4",
    "lambda = gamma_1 M^2 + gamma_2 M^4",
    (ExtraParameter("quartic_coefficient", "m^4/A^4", quartic_bounds),),
    fingerprint_quartic, needs_strain,
    plausible=plausible, channel=STRAIN, on_nonparametric=True, fit="linear", step=step,
    order=2,
)
