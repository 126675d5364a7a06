"""The forward step of the relay model (14): move the relays whose thresholds the field
crosses, keeping the irreversible sum S incrementally and free of drift; M along a field
path (:func:`trajectory`), and the relay states summed into cells (:func:`cell_states`).
The arrays are those of :mod:`hystctl.models.relay_kernels`."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def irreversible_sum(weights: np.ndarray, orientation: np.ndarray) -> float:
    """Exact (one-pass) S = sum w_ij Delta_ij of (14) [A^2/m^2]."""
    s = 0.0
    for k in range(weights.size):
        s += weights[k] * orientation[k]
    return s


@njit(cache=True, nogil=True)
def _first_greater(a: np.ndarray, x: float) -> int:
    """Index of the first element of sorted ``a`` greater than ``x`` (searchsorted right)."""
    lo = 0
    hi = a.size
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] <= x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True, nogil=True)
def _first_not_less(a: np.ndarray, x: float) -> int:
    """Index of the first element of sorted ``a`` not less than ``x`` (searchsorted left).

    For finite floats a >= x exactly when a > the float just below x.
    """
    return _first_greater(a, np.nextafter(x, -np.inf))


@njit(cache=True, nogil=True)
def _current_sum(weights: np.ndarray, orientation: np.ndarray, cache: np.ndarray) -> float:
    s = cache[0]
    if s != s:  # NaN: unknown, recompute
        s = irreversible_sum(weights, orientation)
        cache[0] = s
        cache[1] = 0.0
    return s


@njit(cache=True, nogil=True)
def _commit(
    weights: np.ndarray, orientation: np.ndarray, cache: np.ndarray, s: float, flips: int
) -> float:
    """Store S after ``flips`` flips; recompute it exactly once drift could matter."""
    total = cache[1] + flips
    if total > weights.size:
        s = irreversible_sum(weights, orientation)
        total = 0.0
    cache[0] = s
    cache[1] = total
    return s


@njit(cache=True, nogil=True)
def _rise(thresholds, perm, weights, orientation, k, field, s, commit):
    """Relays of sorted up thresholds k, k+1, ... <= ``field`` go up (8).

    Returns (S after, flips, index of the first up threshold > field).  With
    ``commit`` False the orientations are left as they are (a look-ahead).
    """
    up = thresholds[0]
    n = up.size
    flips = 0
    while k < n and up[k] <= field:
        r = perm[0, k]
        if orientation[r] < 0.0:
            if commit:
                orientation[r] = 1.0
            s += 2.0 * weights[r]
            flips += 1
        k += 1
    return s, flips, k


@njit(cache=True, nogil=True)
def _fall(thresholds, perm, weights, orientation, k, field, s, commit):
    """Relays of sorted down thresholds k, k-1, ... >= ``field`` go down (8).

    Returns (S after, flips, index of the last down threshold < field, or -1).
    """
    down = thresholds[1]
    flips = 0
    while k >= 0 and down[k] >= field:
        r = perm[1, k]
        if orientation[r] > 0.0:
            if commit:
                orientation[r] = -1.0
            s -= 2.0 * weights[r]
            flips += 1
        k -= 1
    return s, flips, k


@njit(cache=True, nogil=True)
def advance(
    thresholds: np.ndarray,
    perm: np.ndarray,
    weights: np.ndarray,
    orientation: np.ndarray,
    cache: np.ndarray,
    field_prev: float,
    field: float,
) -> float:
    """Move the relays from ``field_prev`` to ``field`` [A/m]; return S [A^2/m^2]."""
    s = _current_sum(weights, orientation, cache)
    flips = 0
    if field > field_prev:
        k = _first_greater(thresholds[0], field_prev)
        s, flips, k = _rise(thresholds, perm, weights, orientation, k, field, s, True)
    elif field < field_prev:
        k = _first_not_less(thresholds[1], field_prev) - 1
        s, flips, k = _fall(thresholds, perm, weights, orientation, k, field, s, True)
    if flips == 0:
        return s
    return _commit(weights, orientation, cache, s, flips)


@njit(cache=True, nogil=True)
def trajectory(
    thresholds: np.ndarray,
    perm: np.ndarray,
    weights: np.ndarray,
    orientation: np.ndarray,
    cache: np.ndarray,
    field_prev: float,
    fields: np.ndarray,
    slope: float,
    offset: float,
    jump_scale: float,
    out: np.ndarray,
) -> None:
    """M (14) along ``fields`` [A/m] from a state at ``field_prev``; written to ``out``."""
    h_prev = field_prev
    for k in range(fields.size):
        h = fields[k]
        s = advance(thresholds, perm, weights, orientation, cache, h_prev, h)
        out[k] = slope * h + offset + jump_scale * s
        h_prev = h


@njit(cache=True, nogil=True)
def cell_states(up, down, cell, share, orientation, fields, out):  # noqa: PLR0913
    """Relay orientations along ``fields``, summed into cells: ``out[k, cell[r]] +=
    share[r] * orientation_r(k)`` (the columns of a relay population with one weight per
    cell, its relays' shares ``share``); ``orientation`` is the initial state, advanced.

    The same switching rule as :func:`hystctl.models.nonparametric.relay_states` (up at
    H >= up threshold, down at H <= down threshold, else unchanged), in one pass of n R
    steps instead of its (n, R) cumulative maxima.
    """
    for k in range(fields.size):
        h = fields[k]
        for r in range(orientation.size):
            if h >= up[r]:
                orientation[r] = 1.0
            elif h <= down[r]:
                orientation[r] = -1.0
            out[k, cell[r]] += share[r] * orientation[r]
