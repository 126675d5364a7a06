"""Model-free fits across loops: loss separation, rate contrast, Rayleigh law.

* :func:`loss_separation` -- Bertotti's separation of the energy per cycle,
  W(f) = W_hyst + W_cl f + W_exc sqrt(f) (doi:10.1109/20.43994), by weighted
  non-negative least squares over loops at different frequencies;
* :func:`rate_contrast` -- the growth of the loop area from the lowest to the
  highest frequency, in units of its standard error;
* :func:`rayleigh_fit` -- the Rayleigh region of small loops: amplitude
  susceptibility chi_a = chi_i + nu H_max and W = (4/3) mu0 nu H_max^3
  (Bertotti, Hysteresis in Magnetism, 1998, ch. 12), with the power-law
  exponent of W(H_max) (3 in the Rayleigh region).

Each works on the per-loop measurements of :mod:`hystctl.diagnosis.loops`.
Part of the model-free evidence (:mod:`hystctl.diagnosis.evidence`, which
re-exports these names).

Intervals: a parametric bootstrap that redraws each loop's value from a normal
with that loop's bootstrap standard error (widened by sqrt(chi^2 / dof) where
the fit has residual degrees of freedom and misfits them), refitted with the
same constraints.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

from hystctl.diagnosis.loops import LEVEL, Estimate, LoopMetrics
from hystctl.measurements import MU0

FIT_REPLICATES = 1000
"""Replicates of the parametric bootstrap of the fits across loops [-]."""

LOSS_TERMS = ("hysteresis", "classical", "excess")


def _weighted_fit(design: np.ndarray, y: np.ndarray, sigma: np.ndarray,
                  nonnegative: Sequence[bool]) -> np.ndarray:
    """Weighted least squares with a lower bound 0 where ``nonnegative`` (BVLS)."""
    lower = np.where(np.asarray(nonnegative), 0.0, -np.inf)
    a = design / sigma[:, None]
    b = y / sigma
    if not np.any(np.isfinite(lower)):
        return np.linalg.lstsq(a, b, rcond=None)[0]
    return optimize.lsq_linear(a, b, bounds=(lower, np.inf), method="bvls").x


def _bootstrap_fit(design, y, sigma, nonnegative, seed, replicates=FIT_REPLICATES):
    """Point fit, replicate fits and the sigma-scale factor of a weighted fit."""
    coef = _weighted_fit(design, y, sigma, nonnegative)
    dof = y.size - design.shape[1]
    chi2 = float(np.sum(((design @ coef - y) / sigma) ** 2))
    scale = math.sqrt(chi2 / dof) if dof > 0 and chi2 > dof else 1.0
    rng = np.random.default_rng(seed)
    reps = np.array([_weighted_fit(design, y + scale * sigma * rng.standard_normal(y.size),
                                   sigma, nonnegative) for _ in range(replicates)])
    return coef, reps, chi2, dof


def _estimates(coef: np.ndarray, reps: np.ndarray) -> list[Estimate]:
    q = 100.0 * np.array([0.5 - LEVEL / 2, 0.5 + LEVEL / 2])
    lo, hi = np.percentile(reps, q, axis=0)
    return [Estimate(float(c), float(min(c, a)), float(max(c, b)))
            for c, a, b in zip(coef, lo, hi, strict=True)]


def _sigmas(estimates: Sequence[Estimate]) -> np.ndarray:
    """Standard errors, floored at 1e-9 of the largest |value| (noise-free data) [unit]."""
    se = np.array([e.standard_error for e in estimates])
    floor = 1e-9 * max(abs(e.value) for e in estimates) + 1e-300
    return np.maximum(se, floor)


@dataclass(frozen=True)
class LossSeparation:
    """Bertotti separation of the energy per cycle, W(f) = W_hyst + W_cl f + W_exc sqrt(f).

    Attributes
    ----------
    hysteresis : Estimate or None
        W_hyst, the quasi-static loss [J/m^3] (None where not fitted).
    classical : Estimate or None
        W_cl, the classical (eddy-current) coefficient [J/(m^3 Hz)].
    excess : Estimate or None
        W_exc, the excess-loss coefficient [J/(m^3 Hz^(1/2))].
    frequencies : tuple of float
        Drive frequencies of the loops used [Hz].
    energies : tuple of float
        Their energies per cycle [J/m^3].
    chi2 : float
        Weighted residual sum of squares [1].
    dof : int
        Residual degrees of freedom (loops minus fitted terms) [-].
    """

    hysteresis: Estimate | None
    classical: Estimate | None
    excess: Estimate | None
    frequencies: tuple[float, ...]
    energies: tuple[float, ...]
    chi2: float
    dof: int

    def predict(self, frequency: float) -> float:
        """W at ``frequency`` [Hz] from the point estimates [J/m^3]."""
        total = 0.0
        for term, basis in zip((self.hysteresis, self.classical, self.excess),
                               (1.0, frequency, math.sqrt(frequency)), strict=True):
            total += 0.0 if term is None else term.value * basis
        return total


def loss_separation(loops: Sequence[LoopMetrics], terms: Sequence[str] = LOSS_TERMS,
                    seed: int = 0) -> LossSeparation:
    """Fit W(f) over ``loops`` (same field path, different frequencies), terms >= 0.

    ``terms`` is a subset of ``("hysteresis", "classical", "excess")``; with
    three loops and all three terms the fit is exact and the intervals come
    from the loops' own intervals alone.
    """
    unknown = set(terms) - set(LOSS_TERMS)
    if unknown or not terms:
        raise ValueError(f"terms {sorted(unknown) or list(terms)}: use a non-empty subset of "
                         f"{', '.join(LOSS_TERMS)}")
    if any(lp.frequency is None or lp.frequency <= 0 for lp in loops):
        raise ValueError("loss separation needs every loop's drive frequency (> 0 Hz)")
    if len(loops) < len(terms):
        raise ValueError(f"{len(loops)} loops cannot determine {len(terms)} loss terms")
    f = np.array([lp.frequency for lp in loops], dtype=float)
    columns = {"hysteresis": np.ones_like(f), "classical": f, "excess": np.sqrt(f)}
    design = np.column_stack([columns[t] for t in terms])
    w = np.array([lp.energy_per_cycle.value for lp in loops])
    sigma = _sigmas([lp.energy_per_cycle for lp in loops])
    coef, reps, chi2, dof = _bootstrap_fit(design, w, sigma, [True] * len(terms), seed)
    est = dict(zip(terms, _estimates(coef, reps), strict=True))
    return LossSeparation(est.get("hysteresis"), est.get("classical"), est.get("excess"),
                          tuple(f.tolist()), tuple(w.tolist()), chi2, dof)


@dataclass(frozen=True)
class RateContrast:
    """Growth of the loop from the lowest to the highest drive frequency.

    Attributes
    ----------
    low_frequency, high_frequency : float
        The two frequencies compared [Hz].
    energy_growth : Estimate
        W(high) - W(low) [J/m^3].
    relative_growth : float
        W(high) / W(low) - 1 [1].
    coercive_growth : Estimate
        H_c(high) - H_c(low) [A/m].
    z_score : float
        energy_growth over its standard error [1]; a rate-independent model gives 0.
    """

    low_frequency: float
    high_frequency: float
    energy_growth: Estimate
    relative_growth: float
    coercive_growth: Estimate
    z_score: float


def difference_estimate(a: Estimate, b: Estimate) -> Estimate:
    """b - a with the standard errors added in quadrature (independent loops)."""
    d = b.value - a.value
    half = stats.norm.ppf(0.5 + LEVEL / 2) * math.hypot(a.standard_error, b.standard_error)
    return Estimate(d, d - half, d + half)


def rate_contrast(loops: Sequence[LoopMetrics]) -> RateContrast:
    """:class:`RateContrast` between the lowest- and highest-frequency loops."""
    ranked = sorted((lp for lp in loops if lp.frequency), key=lambda lp: lp.frequency)
    if len(ranked) < 2 or ranked[0].frequency == ranked[-1].frequency:
        raise ValueError("a rate contrast needs loops at two or more drive frequencies")
    lo, hi = ranked[0], ranked[-1]
    growth = difference_estimate(lo.energy_per_cycle, hi.energy_per_cycle)
    se = max(growth.standard_error, 1e-300)
    return RateContrast(float(lo.frequency), float(hi.frequency), growth,
                        hi.energy_per_cycle.value / lo.energy_per_cycle.value - 1.0,
                        difference_estimate(lo.coercive_field, hi.coercive_field),
                        growth.value / se)


@dataclass(frozen=True)
class RayleighFit:
    """The Rayleigh law over loops of increasing amplitude.

    Attributes
    ----------
    initial_susceptibility : Estimate
        chi_i of chi_a = chi_i + nu H_max [1].
    rayleigh_constant : Estimate
        nu from the amplitude susceptibility [m/A].
    loss_constant : Estimate
        nu from the loss, W = (4/3) mu0 nu H_max^3 [m/A] (equals the above in
        the Rayleigh region).
    loss_exponent : Estimate
        n of W proportional to H_max^n (3 in the Rayleigh region) [1].
    amplitudes : tuple of float
        H_max of the loops used [A/m].
    """

    initial_susceptibility: Estimate
    rayleigh_constant: Estimate
    loss_constant: Estimate
    loss_exponent: Estimate
    amplitudes: tuple[float, ...]

    @property
    def consistent(self) -> bool:
        """Both nu intervals overlap and the exponent interval contains 3."""
        a, b = self.rayleigh_constant, self.loss_constant
        return a.lower <= b.upper and b.lower <= a.upper and self.loss_exponent.contains(3.0)


def rayleigh_fit(loops: Sequence[LoopMetrics], seed: int = 0) -> RayleighFit:
    """Fit the Rayleigh law to two or more loops of different amplitude (small loops)."""
    if len({lp.field_amplitude for lp in loops}) < 2:
        raise ValueError("a Rayleigh fit needs loops at two or more field amplitudes")
    hm = np.array([lp.field_amplitude for lp in loops])
    chi_a = np.array([lp.magnetization_amplitude.value for lp in loops]) / hm
    chi_se = _sigmas([lp.magnetization_amplitude for lp in loops]) / hm
    coef, reps, _, _ = _bootstrap_fit(np.column_stack([np.ones_like(hm), hm]), chi_a, chi_se,
                                      [True, False], seed)
    chi_i, nu = _estimates(coef, reps)
    w = np.array([lp.energy_per_cycle.value for lp in loops])
    w_se = _sigmas([lp.energy_per_cycle for lp in loops])
    design = (4.0 / 3.0) * MU0 * hm[:, None] ** 3
    c2, r2, _, _ = _bootstrap_fit(design, w, w_se, [True], seed + 1)
    (nu_w,) = _estimates(c2, r2)
    positive = w > 0
    if positive.sum() < 2:
        raise ValueError("a Rayleigh fit needs two or more loops with a positive area")
    logd = np.column_stack([np.ones(positive.sum()), np.log(hm[positive])])
    c3, r3, _, _ = _bootstrap_fit(logd, np.log(w[positive]), w_se[positive] / w[positive],
                                  [False, False], seed + 2)
    exponent = _estimates(c3, r3)[1]
    return RayleighFit(chi_i, nu, nu_w, exponent, tuple(hm.tolist()))
