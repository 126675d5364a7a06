"""Compiled kernels of the relay model (14): the one implementation of its physics.

Everything that moves relays lives here and is shared: the model's fast step
and trajectory (:mod:`hystctl.models.hem`), Algorithm 1 and the exact inverse
(:mod:`hystctl.inverse`), and the closed-loop engine
(:mod:`hystctl.simulation.kernels`, whose numba loop calls these functions).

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
slope, offset, jump_scale : float
    The affine map of (14): M = slope * H + offset + jump_scale * S.
"""

from __future__ import annotations

import math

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


# -- the dynamic field of Bertotti's loss separation ----------------------------------
# The relays see the effective field h = H - D(x), D(x) = tau x + g sgn(x)|x|^(1/2), with
# x = (M(h) - M_prev) / dt the magnetization rate over the step (see
# hystctl.models.extensions.DynamicLossHEM).  D is increasing in x, so along a branch the
# root h is unique and lies between the previous effective field and H.


@njit(cache=True, nogil=True)
def dynamic_segment_root(target, base, m_prev, slope, dt, a, tau, g):
    """Effective field h on one affine segment M = slope h + base of the sweep.

    Solves h = target - tau x - g sgn(x)|x|^(1/2) with x = (slope h + base - m_prev)/dt.
    With g = 0 that is linear (a = tau/dt); otherwise, with u = |x|^(1/2), the
    quadratic (dt + slope tau) u^2 + slope g u = |slope target + base - m_prev|,
    whose positive root is taken in the cancellation-free form.
    """
    if g == 0.0:
        return (target - a * (base - m_prev)) / (1.0 + a * slope)
    rhs = slope * target + base - m_prev
    p = dt + slope * tau
    q = slope * g
    mag = abs(rhs)
    u = 2.0 * mag / (q + math.sqrt(q * q + 4.0 * p * mag)) if mag > 0.0 else 0.0
    return target - math.copysign(tau * u * u + g * u, rhs)


@njit(cache=True, nogil=True)
def dynamic_residual(h, target, offset, js, m_prev, slope, dt, a, tau, g):
    """h + D(dM/dt) - target at h on the segment M = slope h + offset + js: >= 0 where
    the root lies below h."""
    if g == 0.0:
        return h + a * (slope * h + offset + js - m_prev) - target
    x = (slope * h + offset + js - m_prev) / dt
    return h + tau * x + math.copysign(g * math.sqrt(abs(x)), x) - target


@njit(cache=True, nogil=True)
def dynamic_field(m_new: float, m_prev: float, dt: float, tau: float, g: float) -> float:
    """D(x) [A/m] of the step from ``m_prev`` to ``m_new`` [A/m] over ``dt`` [s]."""
    x = (m_new - m_prev) / dt
    return tau * x + math.copysign(g * math.sqrt(abs(x)), x)


@njit(cache=True, nogil=True)
def dynamic_advance(  # noqa: PLR0913
    thresholds: np.ndarray,
    perm: np.ndarray,
    weights: np.ndarray,
    orientation: np.ndarray,
    cache: np.ndarray,
    field_prev: float,
    m_prev: float,
    slope: float,
    offset: float,
    jump_scale: float,
    field: float,
    dt: float,
    tau: float,
    g: float,
) -> tuple[float, float]:
    """One step of the rate-dependent relay model to the applied field H = ``field``.

    ``field_prev`` is the previous EFFECTIVE field (the relay state's field) and
    ``m_prev`` its M [A/m].  Solves h + D((M(h) - m_prev) / dt) = H along the
    branch, walking the sorted thresholds between ``field_prev`` and H: M(h) is
    affine between them (:func:`dynamic_segment_root` per segment); where the
    root falls on a jump the relays at that threshold switch and h stays there
    (error at most one relay's jump), as in the relay sweep of
    :mod:`hystctl.models.extensions`.  The state is advanced to h.  With
    tau = g = 0 (or dt = 0) it is :func:`advance` to H.  Returns (h, M(h)).
    """
    if not (dt > 0.0 and (tau > 0.0 or g > 0.0)):
        s = advance(thresholds, perm, weights, orientation, cache, field_prev, field)
        return field, slope * field + offset + jump_scale * s
    s = _current_sum(weights, orientation, cache)
    a = tau / dt
    flips = 0
    h = field_prev
    if field > field_prev:
        up = thresholds[0]
        k = _first_greater(up, field_prev)
        while True:
            h = dynamic_segment_root(field, offset + jump_scale * s, m_prev, slope, dt, a,
                                     tau, g)
            if k >= up.size or h < up[k]:
                break
            nxt = up[k]
            s, f, k = _rise(thresholds, perm, weights, orientation, k, nxt, s, True)
            flips += f
            if dynamic_residual(nxt, field, offset, jump_scale * s, m_prev, slope, dt, a,
                                tau, g) >= 0.0:
                h = nxt  # the root sits on this threshold's jump
                break
    elif field < field_prev:
        down = thresholds[1]
        k = _first_not_less(down, field_prev) - 1
        while True:
            h = dynamic_segment_root(field, offset + jump_scale * s, m_prev, slope, dt, a,
                                     tau, g)
            if k < 0 or h > down[k]:
                break
            nxt = down[k]
            s, f, k = _fall(thresholds, perm, weights, orientation, k, nxt, s, True)
            flips += f
            if dynamic_residual(nxt, field, offset, jump_scale * s, m_prev, slope, dt, a,
                                tau, g) <= 0.0:
                h = nxt
                break
    if flips:
        s = _commit(weights, orientation, cache, s, flips)
    return h, slope * h + offset + jump_scale * s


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
