"""The dynamic field of Bertotti's loss separation, compiled: one rate-dependent step of
the relay model (:func:`dynamic_advance`) and its pieces.

The relays see the effective field h = H - D(x), D(x) = tau x + g sgn(x)|x|^(1/2), with
x = (M(h) - M_prev) / dt the magnetization rate over the step (see
hystctl.models.extensions.DynamicLossHEM).  D is increasing in x, so along a branch the
root h is unique and lies between the previous effective field and H."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hystctl.models.relay_kernels.step import (
    _commit,
    _current_sum,
    _fall,
    _first_greater,
    _first_not_less,
    _rise,
    advance,
)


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
