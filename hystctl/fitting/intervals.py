"""Interval arithmetic of the fits: degrees of freedom, residual variance, t-quantile,
autocorrelation inflation, the positive-interval rule and the profile likelihood.

Every 95 % interval that :func:`hystctl.fitting.fit_model` and the HEM fit procedure
(:mod:`hystctl.fitting.procedure`) report is computed with these functions, so the
rules are stated once:

* residual variance s^2 = sum r^2 / (m - r) (m residuals, r the numerical rank of the
  Jacobian; at least one degree of freedom);
* a delta-method half-width is t_{0.975, m - r} sqrt(g^T cov g);
* a positive quantity whose symmetric interval reaches zero has none
  (:func:`positive_interval_reason`);
* a profile-likelihood interval ends where the cost rises by 0.5 chi2_1(0.95) s^2
  kappa (kappa: :func:`autocorrelation_factor`), interpolated in the signed root
  (:func:`profile_crossing`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats


def positive_interval_reason(value: float, half: float) -> str | None:
    """Why a symmetric 95 % half-width of a positive quantity means nothing, else None.

    A positive quantity (every log-fitted parameter, and every product or ratio
    of them) whose interval ``value +- half`` reaches zero or below is weakly
    determined: the linearization behind the half-width does not hold over
    such a range, and half of the interval is unphysical.  Every reporting
    path (:func:`hystctl.fitting.fit_model` for fitted parameters,
    :func:`hystctl.fitting.procedure.fit_hem` for derived quantities) applies this
    one rule.
    """
    if value > 0 and not half < value:
        return (f"weakly determined: the 95 % interval would be +-{half:.3g} around "
                f"{value:.4g}, reaching below zero, so it is not reported")
    return None


def autocorrelation_factor(segments: Sequence[np.ndarray], max_lag: int = 20) -> float:
    """Variance inflation of a mean-square from autocorrelated residuals [1].

    ``kappa = 1 + 2 sum_{l=1}^{L} rho_l`` (the integrated autocorrelation time),
    with rho_l the lag-l autocorrelation pooled over ``segments`` (one per
    channel and experiment) and L the first lag where rho turns negative (at
    most ``max_lag``).  Clipped below at 1: white residuals give 1; residuals
    dominated by a smooth model misfit give kappa >> 1, and the intervals
    widen by sqrt(kappa).
    """
    segs = [np.asarray(s, dtype=float) - np.mean(s) for s in segments if len(s) > max_lag + 1]
    if not segs:
        return 1.0
    var = sum(float(s @ s) for s in segs)
    if var <= 0:
        return 1.0
    total = 0.0
    for lag in range(1, max_lag + 1):
        rho = sum(float(s[:-lag] @ s[lag:]) for s in segs) / var
        if rho <= 0:
            break
        total += rho
    return max(1.0, 1.0 + 2.0 * total)


#: Two-sided coverage of every reported interval (the t and chi2 quantiles below) [1].
COVERAGE = 0.95


def degrees_of_freedom(residuals: int, rank: int) -> int:
    """m - r residual degrees of freedom, at least 1 [-]."""
    return max(residuals - rank, 1)


def residual_variance(sum_of_squares: float, dof: int) -> float:
    """s^2 = sum r^2 / dof [residual units^2]."""
    return sum_of_squares / dof


def t_quantile(dof: int) -> float:
    """Student-t quantile of a two-sided :data:`COVERAGE` interval at ``dof`` [1]."""
    return float(stats.t.ppf(0.975, dof))


def chi2_quantile() -> float:
    """chi2_1 quantile of :data:`COVERAGE`: the likelihood-ratio bound of one parameter [1]."""
    return float(stats.chi2.ppf(0.95, 1))


def delta_half_width(gradient: np.ndarray, covariance: np.ndarray, dof: int) -> float:
    """Delta-method half-width t sqrt(g^T cov g) of a derived quantity [its unit]."""
    return t_quantile(dof) * math.sqrt(max(float(gradient @ covariance @ gradient), 0.0))


@dataclass(frozen=True)
class Profile:
    """Profile likelihood of one weakly determined parameter.

    Attributes
    ----------
    name : str
        Profiled parameter (paper symbol) [-].
    values, costs : ndarray
        Fixed values [SI] and the refitted cost 0.5 sum r^2 at each [1].
    threshold : float
        Cost rise that bounds the 95 % interval, 0.5 chi2_1(0.95) s^2 kappa [1].
    lower, upper : float or None
        Interval end points [SI]; lower 0 where the profile stays below the
        threshold down to the physical limit, upper None where it does up to
        the largest value tried (then the parameter is not identifiable).
    """

    name: str
    values: np.ndarray
    costs: np.ndarray
    threshold: float
    lower: float | None
    upper: float | None


def profile_crossing(anchor: float, points: Sequence[tuple[float, float]],
                     scale: float) -> float | None:
    """Where the signed root sqrt(rise / scale) reaches chi2_1(0.95)^0.5, walking outwards.

    ``points`` are (value, cost rise) ordered away from ``anchor`` (the estimate);
    None when no point rises that far [unit of the values].
    """
    crit = math.sqrt(chi2_quantile())
    prev_v, prev_r = anchor, 0.0
    for v, rise in points:
        r = math.sqrt(max(rise, 0.0) / scale)
        if r >= crit:
            return prev_v + (crit - prev_r) / (r - prev_r) * (v - prev_v)
        prev_v, prev_r = v, max(prev_r, r)
    return None


def profile_interval(estimate: float, points: Sequence[tuple[float, float]],
                     scale: float) -> tuple[float, float | None]:
    """(lower, upper) of a positive parameter's profile interval from (value, rise) points.

    lower is 0 where the profile stays below the threshold down to the physical limit;
    upper None where it does up to the largest value tried [unit of the values].
    """
    below = sorted([(v, r) for v, r in points if v < estimate], key=lambda t: -t[0])
    above = sorted([(v, r) for v, r in points if v > estimate], key=lambda t: t[0])
    lo = profile_crossing(estimate, below, scale)
    hi = profile_crossing(estimate, above, scale)
    return (0.0 if lo is None else max(lo, 0.0)), hi


Report = tuple[tuple[float, float | None] | None, dict | None, float | None, str | None]
"""(interval, one-sided bound, +- half-width, reason) of one reported quantity."""


def profile_report(name: str, value: float, profile: Profile) -> Report:
    """How a profiled positive quantity is reported: (interval, one-sided bound, +-, reason).

    A symmetric half-width is given only for a two-sided interval whose larger side,
    mirrored, stays above zero: a one-sided interval is a bound, not a +-.
    """
    pr = profile
    if pr.lower == 0.0 and pr.upper is None:
        return None, None, None, (
            f"not identifiable: its profile likelihood stays within {pr.threshold:.3g} of "
            f"the best cost over all values tried ({pr.values.min():.4g} to "
            f"{pr.values.max():.4g})")
    if pr.upper is None:
        return (pr.lower, None), {"lower": pr.lower, "upper": None}, None, (
            f"lower bound only: {name} >= {pr.lower:.4g} (95 % profile interval "
            f"[{pr.lower:.4g}, inf): the profile stays within the threshold up to the "
            f"largest value tried, {pr.values.max():.4g})")
    if pr.lower == 0.0:
        return (0.0, pr.upper), {"lower": None, "upper": pr.upper}, None, (
            f"upper bound only: {name} <= {pr.upper:.4g} (95 % profile interval "
            f"[0, {pr.upper:.4g}]: the profile stays within the threshold down to 0, so no "
            "+- half-width is given)")
    half = max(pr.upper - value, value - pr.lower)
    if positive_interval_reason(value, half) is None:
        return (pr.lower, pr.upper), None, half, None
    return (pr.lower, pr.upper), None, None, (
        f"asymmetric profile interval [{pr.lower:.4g}, {pr.upper:.4g}] (see intervals); "
        f"its larger side as a +- half-width, {half:.3g}, would reach below zero")
