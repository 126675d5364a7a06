"""The exact inverse of the relay model (14), compiled: the field at which M reaches the
target, found threshold by threshold along the branch (no field step)."""

from __future__ import annotations

import numpy as np
from numba import njit

from hystctl.models.relay_kernels.step import _commit, _current_sum, _first_greater, _first_not_less


# Exempt from the size rules (C901, PLR0915): the exact inverse's bracket search and its
# threshold-by-threshold walk are one compiled loop over the relay state, updated in
# place; split into helpers, that state would pass through every call of the hot loop.
# Checked by round trips through the forward model and against invert()
# (tests/test_inverse.py).
@njit(cache=True, nogil=True)
def exact_inverse_step(  # noqa: C901, PLR0915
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
) -> tuple[float, float, int]:
    """Field [A/m] at which (14) reaches ``target`` [A/m] along the branch from ``field_prev``.

    Between switching events (14) is affine in H with slope ``slope``; the walk
    goes through the sorted thresholds of the relays that switch in the
    direction of the target, solving each affine segment exactly.  If the target
    lies inside a jump, the switching field is returned: with ``nearest`` the
    side of the jump nearer the target (the threshold itself, relays switched,
    or the float just before it, relays not switched), otherwise always the
    switched side.  The relay state is advanced to the returned field exactly
    as :func:`advance` would.  Returns ``(field, M(field), thresholds)``: the
    number of distinct switching fields the walk stopped at [-].
    """
    s = _current_sum(weights, orientation, cache)
    n = weights.size
    h = field_prev
    flips = 0
    crossed = 0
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
            crossed += 1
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
            crossed += 1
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
    return h, slope * h + offset + jump_scale * s, crossed


@njit(cache=True, nogil=True)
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
) -> int:
    """:func:`exact_inverse_step` over a whole target signal [A/m]; returns the thresholds met."""
    h = field_prev
    total = 0
    for k in range(targets.size):
        h, m, c = exact_inverse_step(
            thresholds, perm, weights, orientation, cache, h, slope, offset, jump_scale,
            targets[k], nearest,
        )
        out_field[k] = h
        out_magnetization[k] = m
        total += c
    return total
