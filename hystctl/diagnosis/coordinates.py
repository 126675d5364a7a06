"""Diagnosis coordinates: the base parametrization, parameter bounds, held fields.

Shared by the catalogue (:mod:`hystctl.diagnosis.catalogue`) and the candidates
built beside it (:mod:`hystctl.diagnosis.thermal`), so neither imports the other
for these.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from hystctl.measurements import Experiment
from hystctl.models.densities import relay_grid
from hystctl.models.parameters import HEMParameters, QuadratureSettings

#: Quadrature of the diagnosis fits: 64 x 64 relays.  The compiled sweep visits only
#: the relays a step switches, so the cost is nearly independent of the grid, and the
#: staircase error of 16 x 16 (about 1.2 % of the M range for Terfenol-D, measured
#: against 256 x 256) would exceed the effects being looked for; 64 x 64 gives 0.13 %.
DIAGNOSIS_QUADRATURE = QuadratureSettings(64, 64, 8, 4.0)


# --------------------------------------------------------------------------------------
# The base parametrization: normalized densities, physical amplitudes
# --------------------------------------------------------------------------------------
BASE_NAMES = (
    "coercive_field_mean",
    "coercive_width",
    "interaction_width",
    "irreversible_magnetization",
    "reversible_susceptibility",
)
STRAIN_NAME = "magnetoelastic_coupling"


def hem_parameters(
    values: dict[str, float],
    coercive_density: str = "normal",
    log_spread: float = 0.5,
    quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE,
) -> HEMParameters:
    """HEMParameters from the diagnosis coordinates.

    The densities are normalized (C = 1 / sum of the weights of (14)) so that
    ``irreversible_magnetization`` is C M_R sum(w) [A/m] (the irreversible part at
    saturation) and ``reversible_susceptibility`` is C sum(w) / eta [1]; the
    widths are standard deviations, b = 2 width^2 of (9) and (11) [A/m].
    """
    p1 = HEMParameters(
        coercive_field_mean=values["coercive_field_mean"],
        remanence=1.0,
        reciprocal_slope=1.0,
        coercive_spread=2.0 * values["coercive_width"] ** 2,
        interaction_spread=2.0 * values["interaction_width"] ** 2,
        density_scale=1.0,
        magnetoelastic_coupling=values.get(STRAIN_NAME, 1e-15),
        coercive_density=coercive_density,
        coercive_log_spread=log_spread,
    )
    total = float(relay_grid(p1, quadrature).weights.sum())
    c = 1.0 / total
    return replace(
        p1,
        density_scale=c,
        remanence=values["irreversible_magnetization"],
        reciprocal_slope=1.0 / values["reversible_susceptibility"],
    )


@dataclass(frozen=True)
class Bounds:
    """Initial value and bounds of one fitted parameter [unit of the parameter]."""

    initial: float
    lower: float
    upper: float
    log: bool = True


#: A field step below this fraction of max|H| is a held field [1].  Every test of
#: "is H moving" uses it, never an exact zero: round-off in a file (or noise on a
#: held field) must not move a sample between held and moving.
HELD_FIELD = 1e-6


def held(h: np.ndarray) -> np.ndarray:
    """Samples where the field is held: |central difference| <= HELD_FIELD max|H| [-]."""
    h = np.asarray(h, dtype=float)
    return np.abs(np.gradient(h)) <= HELD_FIELD * max(float(np.max(np.abs(h))), 1e-300)


def dwell_segments(e: Experiment, min_samples: int = 20) -> list[tuple[int, int]]:
    """Index ranges [i0, i1) where the field is held (|dH| <= HELD_FIELD max|H|) [-]."""
    h = e.field
    hold = np.abs(np.diff(h)) <= HELD_FIELD * max(float(np.max(np.abs(h))), 1e-300)
    out = []
    k = 0
    n = hold.size
    while k < n:
        if hold[k]:
            j = k
            while j < n and hold[j]:
                j += 1
            if j - k + 1 >= min_samples:
                out.append((k, j + 1))
            k = j
        else:
            k += 1
    return out
