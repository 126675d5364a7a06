"""The lognormal coercive density (10) against the normal (9): moments and starts.

The coercive-field moments of a fitted density (:func:`coercive_moments`),
the lognormal of (10) with a given mean or matching a mean and variance
(:func:`lognormal_for_mean`, :func:`lognormal_match`), and the starts of the
lognormal refit: the base solution mapped into (10) (:func:`lognormal_start`,
:func:`lognormal_starts`) or read off the data alone
(:func:`global_lognormal_starts`).  Moved out of
:mod:`hystctl.diagnosis.catalogue`, which still re-exports them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.coordinates import BASE_NAMES, DIAGNOSIS_QUADRATURE, hem_parameters
from hystctl.diagnosis.guess import initial_guess
from hystctl.measurements import Experiment
from hystctl.models.densities import relay_grid
from hystctl.models.parameters import HEMParameters, QuadratureSettings


def coercive_moments(params: HEMParameters, n: int = 256) -> tuple[float, float]:
    """Mean [A/m] and variance [A^2/m^2] of the coercive-field marginal of (14).

    Taken from the truncated, discretized density that the relay grid uses.
    """
    grid = relay_grid(params, QuadratureSettings(n, 8, 8, params_truncation(params)))
    w = grid.weights.sum(axis=1)
    hc = grid.coercive_fields
    mean = float(np.sum(w * hc) / np.sum(w))
    return mean, float(np.sum(w * (hc - mean) ** 2) / np.sum(w))


def params_truncation(params: HEMParameters) -> float:
    """Truncation (in standard deviations) of the diagnosis grids [1]."""
    return DIAGNOSIS_QUADRATURE.truncation


def lognormal_for_mean(mean: float, log_spread: float) -> float:
    """Parameter H_c-bar of (10) whose density has mean coercive field ``mean`` [A/m].

    Density (10), exp(-(ln(H_c / H_c-bar) / (2 b))^2) in dH_c, is a lognormal
    with ln H_c ~ N(ln H_c-bar + s^2, s^2), s^2 = 2 b^2; its mean is
    H_c-bar exp(1.5 s^2).
    """
    return mean * math.exp(-3.0 * log_spread**2)


def lognormal_match(mean: float, var: float) -> tuple[float, float]:
    """(H_c-bar [A/m], b [1]) of (10) with the given coercive mean and variance.

    Moment matching: s^2 = ln(1 + var / mean^2), b = s / sqrt(2).
    """
    s2 = math.log1p(var / mean**2)
    b = math.sqrt(s2 / 2.0)
    return lognormal_for_mean(mean, b), b


def base_moments(base: dict[str, float]) -> tuple[float, float]:
    """Mean and variance of the coercive field of the base's normal density (9)."""
    return coercive_moments(hem_parameters(base, "normal", 0.5, DIAGNOSIS_QUADRATURE))


def lognormal_start(base: dict[str, float], log_spread: float | None = None) -> dict[str, float]:
    """Base values mapped to the lognormal coordinates of (10), keeping the mean H_c.

    The lognormal density gets the mean coercive field of the fitted normal (9)
    and, with ``log_spread`` None, its variance too (moment matching); else the
    given b.  A normal fitted to lognormal data is narrower than the lognormal
    (it fits the steep part), so a moment-matched start alone can sit far from
    the data's b: the engine also starts from fixed b values.
    """
    mean, var = base_moments(base)
    hbar, b = lognormal_match(mean, var)
    if log_spread is not None:
        b = float(log_spread)
        hbar = lognormal_for_mean(mean, b)
    v = {k: x for k, x in base.items() if k != "coercive_width"}
    v["coercive_field_mean"] = hbar
    v["log_spread"] = float(np.clip(b, 0.03, 1.5))
    return v


def lognormal_starts(base: dict[str, float], spreads: Sequence[float]) -> list[dict[str, float]]:
    """Starts of the lognormal refit: the base solution mapped into (10) (issue 10, item 5).

    First :func:`lognormal_start` with the fitted normal's coercive mean and
    variance (moment matching), then the same mean at each b of ``spreads``.
    The mapping is not exact (a truncated normal is no lognormal), so these can
    all end above the base's training cost; then :func:`global_lognormal_starts`.
    """
    out: list[dict[str, float]] = []
    for b in (None, *spreads):
        st = lognormal_start(base, b)
        if st not in out:
            out.append(st)
    return out


def global_lognormal_starts(train: Sequence[Experiment],
                            spreads: Sequence[float]) -> list[dict[str, float]]:
    """Starts of the lognormal refit from the data alone, one per b of ``spreads``.

    :func:`initial_guess` on ``train`` gives the loop's own coercive field,
    interaction width, irreversible magnetization and high-field slope (fields
    from the data's H, magnetizations from its M, never a material default); the
    density's median exp(ln H_c-bar + 2 b^2) is put at the loop's coercive field.
    """
    guess = initial_guess(train)
    hc = guess["coercive_field_mean"].initial
    data = {n: guess[n].initial for n in BASE_NAMES if n != "coercive_width"}
    out: list[dict[str, float]] = []
    for b in spreads:
        b = float(np.clip(b, 0.03, 1.5))
        st = {**data, "coercive_field_mean": hc * math.exp(-2.0 * b * b), "log_spread": b}
        if st not in out:
            out.append(st)
    return out
