"""Physics checks on the columns of a data file (:func:`check_physics`): magnitudes no
magnetic material reaches are a unit error, refused with the likely unit and the
conversion."""

from __future__ import annotations

import numpy as np

from hystctl.io.data.messages import _fail
from hystctl.measurements import MU0

MAX_FLUX_DENSITY = 3.0
"""Largest ``|B|`` a data file may hold [T]: above the saturation flux density of every
magnetic material (FeCo, the largest, 2.4 T) with a margin for the applied field's own
mu0*H; 1.5 T in mT is 1500, in gauss 15000 (:func:`check_physics`)."""


MAX_MAGNETIZATION = 3.0e6
"""Largest ``|M|`` a data file may hold [A/m]: 1.5 times the largest saturation
magnetization (FeCo, 1.95e6 A/m); the generators of :mod:`hystctl.diagnosis` draw
materials up to 3e6 A/m (:func:`check_physics`)."""


MAX_SUSCEPTIBILITY = 1.0e6
"""Largest secant susceptibility ``(max M - min M) / (max H - min H)`` of a data file
[-]: the largest relative permeabilities, of supermalloy and annealed metallic glasses,
are about 1e6, and a secant slope across a loop is below the largest differential one.
The soft ferrite and steel of ``shared/data/measured`` reach 2e4, the generated sets of
:mod:`hystctl.diagnosis` 1.3e5; the same loops with H in kA/m 3e6 to 2e7
(:func:`check_physics`)."""


def check_physics(columns: dict[str, np.ndarray], row_lines: list[int], source: str,
                  header_line: int) -> None:
    """Refuse magnitudes no magnetic material reaches: a column in the wrong unit.

    Parameters
    ----------
    columns : dict of str to ndarray
        The file's columns by symbol (``H`` and ``M`` or ``B``), in the header's units.
    row_lines : list of int
        The line number of each row, for the message.
    source : str
        The file, for the message.
    header_line : int
        The header's line number (a rule on a whole column names it).

    Raises
    ------
    DataFormatError
        One line naming the file and line, the column, its likely unit and the
        conversion: ``|B|`` over :data:`MAX_FLUX_DENSITY`, ``|M|`` over
        :data:`MAX_MAGNETIZATION`, or a secant susceptibility over
        :data:`MAX_SUSCEPTIBILITY` (H likely in kA/m).

    Examples
    --------
    >>> import numpy as np
    >>> H = np.linspace(-80.0, 80.0, 12)  # ferrite loop, field in A/m
    >>> check_physics({"H": H, "B": 4e-3 * H}, list(range(2, 14)), "f.csv", 1)
    >>> check_physics({"H": H, "B": 4.0 * H}, list(range(2, 14)), "f.csv", 1)
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    hystctl.errors.DataFormatError: f.csv:2: column 'B' reaches |B| = 320 T, ...like mT...
    """
    if "B" in columns:
        _check_flux_density(columns["B"], row_lines, source)
    if "M" in columns:
        _check_magnetization(columns["M"], row_lines, source)
    field = columns["H"]
    magnetization = columns["M"] if "M" in columns else columns["B"] / MU0 - field
    span_h, span_m = float(np.ptp(field)), float(np.ptp(magnetization))
    chi = span_m / span_h
    if chi > MAX_SUSCEPTIBILITY:
        raise _fail(source, header_line,
                    f"column 'H' spans only {span_h:.4g} A/m while M changes by {span_m:.4g} "
                    f"A/m: a susceptibility of {chi:.3g}, above the {MAX_SUSCEPTIBILITY:g} "
                    "of the softest materials; H looks like kA/m (or Oe, or mu0*H in mT), "
                    "not A/m: convert H to A/m (kA/m: multiply by 1000)")


def _first_beyond(values: np.ndarray, bound: float) -> tuple[int, float]:
    """The index of the first value beyond ``bound`` in magnitude (-1 if none), and the
    largest magnitude."""
    beyond = np.flatnonzero(np.abs(values) > bound)
    return (int(beyond[0]) if beyond.size else -1), float(np.max(np.abs(values)))


def _check_flux_density(flux: np.ndarray, row_lines: list[int], source: str) -> None:
    k, largest = _first_beyond(flux, MAX_FLUX_DENSITY)
    if k < 0:
        return
    unit, factor = ("mT", 1e3) if largest <= 1e3 * MAX_FLUX_DENSITY else ("gauss (G)", 1e4)
    raise _fail(source, row_lines[k],
                f"column 'B' reaches |B| = {largest:.4g} T, beyond the {MAX_FLUX_DENSITY:g} T "
                f"of any magnetic material (FeCo saturates at 2.4 T); B looks like {unit}: "
                f"convert it to T (divide by {factor:g})")


def _check_magnetization(magnetization: np.ndarray, row_lines: list[int],
                         source: str) -> None:
    k, largest = _first_beyond(magnetization, MAX_MAGNETIZATION)
    if k < 0:
        return
    # below MAX_MAGNITUDE["M"] = 1e8 A/m, so the likely error is a factor of 1000
    raise _fail(source, row_lines[k],
                f"column 'M' reaches |M| = {largest:.4g} A/m, beyond the "
                f"{MAX_MAGNETIZATION:g} A/m of any material (FeCo saturates at 1.95e6 A/m); "
                "M looks 1000 times too large (a column in mA/m, or computed from B in mT): "
                "convert it to A/m (divide by 1000)")
