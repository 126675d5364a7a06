"""Physics checks of a closed-loop run against the data its models were fitted to.

A model fitted to measured loops is only known over the field and magnetization its
data reached: a run that drives the rod (or its inverse) further extrapolates the
model.  A model fitted without strain data keeps the reference magnetostriction
constant zeta of (14)'s strain law (Terfenol-D's unless the fit's config says
otherwise), which then stands for a material it was never measured on.  Neither stops
the run; each is one line stored in the result (``warnings``) and shown by the CLI and
the report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.models.parameters import TERFENOL_D

#: The magnetostriction constant a fit without strain data keeps: Terfenol-D's, the
#: default reference of ``hystctl fit`` [m^2/A^2].
DEFAULT_MAGNETOELASTIC_COUPLING = TERFENOL_D.magnetoelastic_coupling


@dataclass(frozen=True)
class FittedData:
    """What a model file's data covered, as far as the checks need it.

    Attributes
    ----------
    source : str
        The model reference (file, with its ``#part``) [-].
    field_peak : float
        Largest |H| of the data the model was fitted to [A/m].
    magnetization_peak : float
        Largest |M| of that data [A/m].
    has_strain : bool
        Whether any of that data has a strain column [-].
    magnetoelastic_coupling : float
        The model's zeta [m^2/A^2].
    """

    source: str
    field_peak: float
    magnetization_peak: float
    has_strain: bool
    magnetoelastic_coupling: float


def _peak(values: np.ndarray) -> float:
    """max |x| over the finite samples; NaN where none is finite."""
    finite = np.abs(np.asarray(values, dtype=float))
    finite = finite[np.isfinite(finite)]
    return float(finite.max()) if finite.size else math.nan


def range_warnings(role: str, data: FittedData, field: np.ndarray,
                   magnetization: np.ndarray) -> list[str]:
    """One line where the run drove |H| or |M| past the largest value of the data.

    ``role`` names the model's place in the loop (``rod``, ``inverse``); ``field`` and
    ``magnetization`` are the run's H and M [A/m] (H is NaN in case i).
    """
    past = []
    for symbol, peak, reach in (("M", _peak(magnetization), data.magnetization_peak),
                                ("H", _peak(field), data.field_peak)):
        if math.isfinite(peak) and math.isfinite(reach) and reach > 0 and peak > reach:
            past.append(f"|{symbol}| reaches {peak / 1e3:.4g} kA/m, {peak / reach:.2f}x the "
                        f"data's largest {reach / 1e3:.4g} kA/m")
    if not past:
        return []
    return [f"the {role} is driven past the data its model {data.source} was fitted to "
            f"({'; '.join(past)}): the model is extrapolated there"]


def strain_warning(role: str, data: FittedData) -> list[str]:
    """One line where ``data`` had no strain and its model keeps the default zeta."""
    if data.has_strain or not math.isclose(data.magnetoelastic_coupling,
                                           DEFAULT_MAGNETOELASTIC_COUPLING, rel_tol=1e-9):
        return []
    return [f"the {role}'s model {data.source} was fitted without strain data: its "
            f"magnetostriction constant zeta = {data.magnetoelastic_coupling:g} m^2/A^2 is "
            "the default (Terfenol-D's), not this material's; fit strain data or set "
            "model.magnetoelastic_coupling in the fit config"]


#: The models each case runs: case i has a linear input relation (no model in the loop),
#: case ii the rod and the inverse filter, case iii the rod (the inverse model only
#: gives kappa).
IN_THE_LOOP = {"case-i": (), "case-ii": ("rod", "inverse"), "case-iii": ("rod",)}


def physics_warnings(case: str, models: dict[str, FittedData], field: np.ndarray,
                     magnetization: np.ndarray) -> list[str]:
    """Every warning of a ``case`` run whose model files' data are ``models`` (role
    ``rod`` or ``inverse`` -> data), one line each.

    The range is checked for the models in the loop (:data:`IN_THE_LOOP`), on the
    run's own H and M [A/m]: the rod is driven by them and the inverse asked for the
    same magnetization.  The strain check is made for every model file.
    """
    out: list[str] = []
    for role, data in models.items():
        if role in IN_THE_LOOP.get(case, ()):
            out += range_warnings(role, data, field, magnetization)
        out += strain_warning(role, data)
    return list(dict.fromkeys(out))
