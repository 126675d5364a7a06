"""Compiled kernels of the relay model (14): fast step, whole trajectory, exact inverse.

The relays of the discretized population (14) switch up at H_c - H_e and down at
-H_c - H_e (8).  Both threshold sets are kept sorted, with permutation arrays
back to the row-major relay index, so a step from H_prev to H touches only the
relays whose thresholds lie in the crossed interval: (H_prev, H] when the field
rises, [H, H_prev) when it falls.  This relies on the invariant every state made
by ``initial_state`` and the steps keeps: relays with an up threshold <= field
are up, relays with a down threshold >= field are down.

The irreversible sum S = sum_ij w_ij Delta_ij is kept incrementally (a flip
changes it by +-2 w_ij).  To stop floating-point drift from accumulating over
long runs, S is recomputed exactly (one O(N) pass) whenever the number of flips
since the last exact sum exceeds N: the amortized cost stays O(1) per flip and
the rounding error stays at the level of a single N-term sum.

Arrays shared by all kernels
----------------------------
thresholds : (2, N) float64
    Row 0: up thresholds sorted ascending; row 1: down thresholds sorted ascending [A/m].
perm : (2, N) int64
    Relay index of each sorted threshold (row 0 for up, row 1 for down).
weights : (N,) float64
    Relay weights w_ij of (14), row-major [A^2/m^2].
orientation : (N,) float64
    Relay orientations Delta_ij = +-1, mutated in place [1].
cache : (2,) float64
    cache[0]: the irreversible sum S, NaN when unknown; cache[1]: flips since
    S was last computed exactly.  Mutated in place.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def irreversible_sum(weights: np.ndarray, orientation: np.ndarray) -> float:
    """Exact (one-pass) S = sum w_ij Delta_ij of (14) [A^2/m^2]."""
    s = 0.0
    for k in range(weights.size):
        s += weights[k] * orientation[k]
    return s


@njit(cache=True)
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


@njit(cache=True)
def _first_not_less(a: np.ndarray, x: float) -> int:
    """Index of the first element of sorted ``a`` not less than ``x`` (searchsorted left)."""
    lo = 0
    hi = a.size
    while lo < hi:
        mid = (lo + hi) >> 1
        if a[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _current_sum(weights: np.ndarray, orientation: np.ndarray, cache: np.ndarray) -> float:
    s = cache[0]
    if s != s:  # NaN: unknown, recompute
        s = irreversible_sum(weights, orientation)
        cache[0] = s
        cache[1] = 0.0
    return s


@njit(cache=True)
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


@njit(cache=True)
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
    n = weights.size
    flips = 0
    if field > field_prev:
        up = thresholds[0]
        k = _first_greater(up, field_prev)
        while k < n and up[k] <= field:
            r = perm[0, k]
            if orientation[r] < 0.0:
                orientation[r] = 1.0
                s += 2.0 * weights[r]
                flips += 1
            k += 1
    elif field < field_prev:
        down = thresholds[1]
        k = _first_not_less(down, field_prev) - 1
        while k >= 0 and down[k] >= field:
            r = perm[1, k]
            if orientation[r] > 0.0:
                orientation[r] = -1.0
                s -= 2.0 * weights[r]
                flips += 1
            k -= 1
    if flips == 0:
        return s
    return _commit(weights, orientation, cache, s, flips)


@njit(cache=True)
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


@njit(cache=True)
def exact_inverse_step(
    thresholds: np.ndarray,
    perm: np.ndarray,
    weights: np.ndarray,
    orientation: np.ndarray,
    cache: np.ndarray,
    field_prev: float,
    slope: float,
    offset: float,
    jump_scale: float,
    target: float,
    nearest: bool,
) -> tuple[float, float]:
    """Field [A/m] at which (14) reaches ``target`` [A/m] along the branch from ``field_prev``.

    Between switching events (14) is affine in H with slope ``slope``; the walk
    goes through the sorted thresholds of the relays that switch in the
    direction of the target, solving each affine segment exactly.  If the target
    lies inside a jump, the switching field is returned: with ``nearest`` the
    side of the jump nearer the target (the threshold itself, relays switched,
    or the float just before it, relays not switched), otherwise always the
    switched side.  The relay state is advanced to the returned field exactly
    as :func:`advance` would.  Returns ``(field, M(field))``.
    """
    s = _current_sum(weights, orientation, cache)
    n = weights.size
    h = field_prev
    flips = 0
    m = slope * h + offset + jump_scale * s
    if target > m:
        up = thresholds[0]
        k = _first_greater(up, h)
        while True:
            hs = (target - offset - jump_scale * s) / slope
            if hs < h:  # round-off: never step back across a threshold just passed
                hs = h
            if k >= n or hs < up[k]:
                h = hs
                break
            h = up[k]
            k_end = k
            ds = 0.0
            while k_end < n and up[k_end] == h:
                r = perm[0, k_end]
                if orientation[r] < 0.0:
                    ds += 2.0 * weights[r]
                k_end += 1
            m_before = slope * h + offset + jump_scale * s
            m_after = slope * h + offset + jump_scale * (s + ds)
            if m_after >= target and nearest and target - m_before < m_after - target:
                h = np.nextafter(h, -np.inf)  # stay below the switch
                break
            for kk in range(k, k_end):
                r = perm[0, kk]
                if orientation[r] < 0.0:
                    orientation[r] = 1.0
                    s += 2.0 * weights[r]
                    flips += 1
            k = k_end
            if m_after >= target:
                break  # the target lies inside this jump
    elif target < m:
        down = thresholds[1]
        k = _first_not_less(down, h) - 1
        while True:
            hs = (target - offset - jump_scale * s) / slope
            if hs > h:
                hs = h
            if k < 0 or hs > down[k]:
                h = hs
                break
            h = down[k]
            k_end = k
            ds = 0.0
            while k_end >= 0 and down[k_end] == h:
                r = perm[1, k_end]
                if orientation[r] > 0.0:
                    ds -= 2.0 * weights[r]
                k_end -= 1
            m_before = slope * h + offset + jump_scale * s
            m_after = slope * h + offset + jump_scale * (s + ds)
            if m_after <= target and nearest and m_before - target < target - m_after:
                h = np.nextafter(h, np.inf)  # stay above the switch
                break
            for kk in range(k, k_end, -1):
                r = perm[1, kk]
                if orientation[r] > 0.0:
                    orientation[r] = -1.0
                    s -= 2.0 * weights[r]
                    flips += 1
            k = k_end
            if m_after <= target:
                break
    if flips > 0:
        s = _commit(weights, orientation, cache, s, flips)
    return h, slope * h + offset + jump_scale * s


@njit(cache=True)
def exact_inverse_trajectory(
    thresholds: np.ndarray,
    perm: np.ndarray,
    weights: np.ndarray,
    orientation: np.ndarray,
    cache: np.ndarray,
    field_prev: float,
    slope: float,
    offset: float,
    jump_scale: float,
    targets: np.ndarray,
    nearest: bool,
    out_field: np.ndarray,
    out_magnetization: np.ndarray,
) -> None:
    """:func:`exact_inverse_step` over a whole target signal [A/m]."""
    h = field_prev
    for k in range(targets.size):
        h, m = exact_inverse_step(
            thresholds, perm, weights, orientation, cache, h, slope, offset, jump_scale,
            targets[k], nearest,
        )
        out_field[k] = h
        out_magnetization[k] = m
