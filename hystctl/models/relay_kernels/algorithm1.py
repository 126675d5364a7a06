"""Algorithm 1 of Section 2.2, compiled: the inverse's walk in steps of Delta-H until the
forward model (14) reaches the target, with the published O(N)-per-evaluation variant
(:func:`algorithm1_full_sum_trajectory`) for the cost comparison."""

from __future__ import annotations

import numpy as np
from numba import njit

from hystctl.models.relay_kernels.step import (
    _current_sum,
    _fall,
    _first_greater,
    _first_not_less,
    _rise,
    advance,
    irreversible_sum,
)


@njit(cache=True, nogil=True)
def algorithm1_step(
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
    field_step: float,
    max_steps: int,
) -> tuple[float, float, int, float]:
    """Algorithm 1 of Section 2.2 from the state at ``field_prev`` to M = ``target`` [A/m].

    From (H_prev, M_prev) the field is stepped by Delta-H = ``field_step`` [A/m]
    in the direction of dM = target - M_prev, evaluating (14) after every step,
    until the predicted M passes the target; H_new is interpolated linearly
    between the last two predictions.  The walk only looks ahead (its steps are
    monotone, so each step's crossed relays are disjoint from the earlier ones
    and the orientations need not change); the relay state is then advanced
    from ``field_prev`` to H_new once, exactly as :func:`advance` would.  For
    dM = 0, H_prev is returned.

    Returns ``(H_new, M(H_new), evaluations, bracket)``: bracket = |M_tmp - M_last|
    across the final step [A/m].  ``evaluations`` is -1, and the state is left
    untouched, if the target is not passed within ``max_steps`` steps.
    """
    s = _current_sum(weights, orientation, cache)
    h_last = field_prev
    m_last = slope * h_last + offset + jump_scale * s
    dm = target - m_last
    if dm == 0.0:
        return h_last, m_last, 0, 0.0
    rising = dm > 0.0
    sgn = 1.0 if rising else -1.0
    if rising:
        k = _first_greater(thresholds[0], field_prev)
    else:
        k = _first_not_less(thresholds[1], field_prev) - 1
    n = 0
    while True:
        h_tmp = h_last + field_step * sgn
        if rising:
            s, flips, k = _rise(thresholds, perm, weights, orientation, k, h_tmp, s, False)
        else:
            s, flips, k = _fall(thresholds, perm, weights, orientation, k, h_tmp, s, False)
        m_tmp = slope * h_tmp + offset + jump_scale * s
        n += 1
        if n > max_steps:
            return field_prev, m_last, -1, 0.0
        if sgn * (target - m_tmp) < 0.0:
            break
        h_last, m_last = h_tmp, m_tmp
    h_new = h_last + (target - m_last) * (h_tmp - h_last) / (m_tmp - m_last)
    s_new = advance(thresholds, perm, weights, orientation, cache, field_prev, h_new)
    return h_new, slope * h_new + offset + jump_scale * s_new, n, abs(m_tmp - m_last)


@njit(cache=True, nogil=True)
def algorithm1_trajectory(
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
    field_step: float,
    max_steps: int,
    out_field: np.ndarray,
    out_magnetization: np.ndarray,
    out_bracket: np.ndarray,
) -> int:
    """:func:`algorithm1_step` over a whole target signal [A/m].

    Returns the total forward evaluations, or -(k + 1) if sample k failed
    (the outputs then hold samples 0 .. k-1).
    """
    h = field_prev
    total = 0
    for k in range(targets.size):
        h, m, n, bracket = algorithm1_step(
            thresholds, perm, weights, orientation, cache, h, slope, offset, jump_scale,
            targets[k], field_step, max_steps,
        )
        if n < 0:
            return -(k + 1)
        out_field[k] = h
        out_magnetization[k] = m
        out_bracket[k] = bracket
        total += n
    return total


@njit(cache=True, nogil=True)
def _full_sum_at(up_of, down_of, weights, orientation, field):
    """S of (14) at ``field`` summed over every relay from its state at the walk's start.

    The walk of Algorithm 1 is monotone, so relay r is up if ``field`` >= its up
    threshold, down if ``field`` <= its down threshold, else as it was: the
    published cost of one forward evaluation, O(N), without the sorted thresholds.
    """
    s = 0.0
    for r in range(weights.size):
        o = orientation[r]
        if field >= up_of[r]:
            o = 1.0
        elif field <= down_of[r]:
            o = -1.0
        s += weights[r] * o
    return s


@njit(cache=True, nogil=True)
def algorithm1_full_sum_trajectory(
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
    field_step: float,
    max_steps: int,
    out_field: np.ndarray,
    out_magnetization: np.ndarray,
) -> int:
    """Algorithm 1 as published, compiled: every step evaluates (14) by a full sum.

    The same walk and interpolation as :func:`algorithm1_trajectory` (so the
    same fields to round-off), but each forward evaluation costs O(N) over all
    relays instead of the incremental O(crossed relays): the cost model of
    Section 2.2, used as the speed reference of the inverses.  Returns the total
    evaluations, or -(k + 1) if sample k failed.
    """
    n_rel = weights.size
    up_of = np.empty(n_rel)
    down_of = np.empty(n_rel)
    for k in range(n_rel):
        up_of[perm[0, k]] = thresholds[0, k]
        down_of[perm[1, k]] = thresholds[1, k]
    h = field_prev
    total = 0
    for k in range(targets.size):
        target = targets[k]
        # at the walk's start every relay is as stored: (14) is the plain sum
        m_last = slope * h + offset + jump_scale * irreversible_sum(weights, orientation)
        dm = target - m_last
        if dm == 0.0:
            out_field[k] = h
            out_magnetization[k] = m_last
            continue
        sgn = 1.0 if dm > 0.0 else -1.0
        h_last = h
        n = 0
        while True:
            h_tmp = h_last + field_step * sgn
            m_tmp = slope * h_tmp + offset + jump_scale * _full_sum_at(
                up_of, down_of, weights, orientation, h_tmp)
            n += 1
            if n > max_steps:
                return -(k + 1)
            if sgn * (target - m_tmp) < 0.0:
                break
            h_last, m_last = h_tmp, m_tmp
        h_new = h_last + (target - m_last) * (h_tmp - h_last) / (m_tmp - m_last)
        s_new = advance(thresholds, perm, weights, orientation, cache, h, h_new)
        h = h_new
        out_field[k] = h
        out_magnetization[k] = slope * h + offset + jump_scale * s_new
        total += n
    return total
