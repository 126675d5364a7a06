"""The fingerprints of the catalogued causes, computed from a model's residuals.

A fingerprint is a z-like number, large when the effect is present and
unexplained by the model; each cause of :mod:`hystctl.diagnosis.catalogue`
names its own.  This module holds the derived signals of a model prediction
(:class:`Signals`, :func:`signals`, :func:`drive_frequencies`), the
:class:`Fingerprint` record and every ``fingerprint_*`` statistic with its
helpers (:func:`dwell_drift`, :func:`static_structure`); the catalogue
re-exports them.

Fingerprints (r = data - model, hat-quantities from the model):

* ``rate_dependence`` -- joint regression of r_M on -chi dM/dt (rate: the
  relays see H - tau dM/dt, so r ~ -tau chi dM/dt with chi = dM/dH), -dM/dt
  (delay) and chi sign(dH/dt) (a static widening the base fit may have
  absorbed); statistic: t of the first coefficient.  Needs time stamps and two
  or more drive frequencies.
* ``sensor_delay`` -- same regression, t of the -dM/dt coefficient: a pure time
  shift has the same lag in time everywhere on the loop, a rate effect a lag
  tau chi that is large only where the loop is steep.  Needs time stamps.
* ``thermal_relaxation`` -- drift during dwells (field held) against log time,
  signed by the direction of the last field change, skipping the first 3 samples
  of each dwell (fast transients of rate or delay); t of the slope.  Needs time
  stamps and a dwell.
* ``quartic_magnetostriction`` -- strain residual against M, taken at the
  measured M (strain - lambda(M_data)), regressed on M^2 and M^4; |t| of M^4.
  Only the strain-M relation: a density change moves the M-H loop, not this.
  Needs strain.
* ``lognormal_coercivity`` -- the static, rate-independent part of r_M: binned
  means of r_M against H on each branch, from the slowest drives only; an
  F-like z of the bin means against the within-bin scatter (n_eff-corrected).
* ``sensor_offset`` -- the mean of r_M over all data, t with n_eff.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hystctl.diagnosis.coordinates import HELD_FIELD, dwell_segments, held
from hystctl.diagnosis.statistics import effective_size, regression_t
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel


# --------------------------------------------------------------------------------------
# Derived signals of a model prediction, shared by the fingerprints
# --------------------------------------------------------------------------------------
@dataclass
class Signals:
    """Per experiment: data, model prediction and derived rates.

    Attributes
    ----------
    experiment : Experiment
    m_model : ndarray
        Model magnetization [A/m].
    strain_model : ndarray or None
        Model strain at the model's M [1].
    strain_at_data : ndarray or None
        Model strain relation evaluated at the measured M [1].
    """

    experiment: Experiment
    m_model: np.ndarray
    strain_model: np.ndarray | None
    strain_at_data: np.ndarray | None

    @property
    def residual(self) -> np.ndarray:
        """r_M = M_data - M_model [A/m]."""
        return self.experiment.magnetization - self.m_model

    def rates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(dM_model/dt [A/m/s], chi = dM/dH [1], dH/dt [A/m/s]) or None without time."""
        t = self.experiment.time
        if t is None:
            return None
        h = self.experiment.field
        dmdt = np.gradient(self.m_model, t)
        dhdt = np.gradient(h, t)
        dm = np.gradient(self.m_model)
        dh = np.gradient(h)
        # held, or a step within round-off of zero: no slope to divide by (a noisy
        # record's clamped hold is constant, but its first and last samples can fail the
        # noise-aware test of ``held``, and 0 / 0 made chi NaN there)
        small = held(h) | (np.abs(dh) <= HELD_FIELD * max(float(np.max(np.abs(h))), 1e-300))
        chi = np.where(small, 0.0, dm / np.where(small, 1.0, dh))
        chi = np.clip(chi, 0.0, None)
        return dmdt, chi, dhdt


def signals(model: HysteresisModel, experiments: Sequence[Experiment]) -> list[Signals]:
    """Run ``model`` along every experiment."""
    out = []
    for e in experiments:
        m = model.magnetization(e.field, e.time)
        s_model = s_data = None
        if e.strain is not None:
            try:
                s_model = model.strain(m)
                s_data = model.strain(e.magnetization)
            except NotImplementedError:
                pass
        out.append(Signals(e, m, s_model, s_data))
    return out


def drive_frequencies(experiments: Sequence[Experiment]) -> list[float]:
    """Distinct positive drive frequencies of the timed experiments [Hz]."""
    fs = {round(e.frequency, 9) for e in experiments
          if e.time is not None and e.frequency is not None and e.frequency > 0}
    return sorted(fs)


# --------------------------------------------------------------------------------------
# Fingerprints
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Fingerprint:
    """A fingerprint statistic and what it estimates.

    Attributes
    ----------
    statistic : float
        z-like statistic; large when the effect is present and unexplained [1].
    estimate : float or None
        Rough strength of the effect it implies (starting value of the fit)
        [unit of the extension parameter].
    note : str
        One-line reading of the statistic [-].
    """

    statistic: float
    estimate: float | None
    note: str


def _dynamic_regression(sig: Sequence[Signals]) -> tuple[np.ndarray, np.ndarray] | None:
    ys, xs = [], []
    for s in sig:
        rates = s.rates()
        if rates is None:
            continue
        dmdt, chi, dhdt = rates
        moving = ~held(s.experiment.field)
        if np.count_nonzero(moving) < 10:
            continue
        x = np.column_stack([-chi * dmdt, -dmdt, chi * np.sign(dhdt)])[moving]
        ys.append(s.residual[moving])
        xs.append(x)
    if not ys:
        return None
    return regression_t(ys, xs)


def fingerprint_rate(sig: Sequence[Signals]) -> Fingerprint:
    reg = _dynamic_regression(sig)
    if reg is None:
        return Fingerprint(0.0, None, "no timed data")
    coef, t = reg
    return Fingerprint(float(t[0]), float(max(coef[0], 0.0)) or None,
                       f"residual ~ -tau chi dM/dt: tau ~ {coef[0]:.3g} s, t = {t[0]:.1f}")


def fingerprint_delay(sig: Sequence[Signals]) -> Fingerprint:
    reg = _dynamic_regression(sig)
    if reg is None:
        return Fingerprint(0.0, None, "no timed data")
    coef, t = reg
    return Fingerprint(float(t[1]), float(max(coef[1], 0.0)) or None,
                       f"residual ~ -tau_d dM/dt: tau_d ~ {coef[1]:.3g} s, t = {t[1]:.1f}")


def dwell_drift(sig: Sequence[Signals]) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Per dwell: (time since the dwell began [s], residual [A/m], direction +-1)."""
    out = []
    for s in sig:
        e = s.experiment
        if e.time is None:
            continue
        for i0, i1 in dwell_segments(e):
            before = e.field[max(i0 - 5, 0)]
            direction = float(np.sign(e.field[i0] - before)) or 1.0
            tt = e.time[i0:i1] - e.time[i0] + (e.time[i0] - e.time[max(i0 - 1, 0)])
            out.append((tt, s.residual[i0:i1], direction))
    return out


def fingerprint_thermal(sig: Sequence[Signals]) -> Fingerprint:
    ys, xs = [], []
    for tt, r, d in dwell_drift(sig):
        # skip the first samples only: rate and delay transients last tau chi and
        # tau_d, far below one sample of a hold, and the early hold carries most of a
        # log-time creep
        skip = 3
        if tt.size - skip < 8:
            continue
        ys.append(r[skip:])
        xs.append((d * np.log(tt[skip:]))[:, None])
    if not ys:
        return Fingerprint(0.0, None, "no dwell")
    coef, t = regression_t(ys, xs)
    return Fingerprint(float(t[0]), None,
                       f"dwell drift {coef[0]:.3g} A/m per e-fold of time, t = {t[0]:.1f}")


def fingerprint_quartic(sig: Sequence[Signals]) -> Fingerprint:
    ys, xs = [], []
    scale = max(max(float(np.max(np.abs(s.experiment.magnetization))) for s in sig), 1e-300)
    for s in sig:
        e = s.experiment
        if e.strain is None or s.strain_model is None:
            continue
        # regress on the (noise-free) model M: measured M would bias the M^4 term
        # (errors in variables); the M misfit enters through lambda'(M) r_M, a nuisance
        mn = s.m_model / scale
        lam = s.strain_model
        slope = 2.0 * lam / np.where(s.m_model == 0, 1.0, s.m_model)
        ys.append(e.strain - lam)
        xs.append(np.column_stack([mn**2, mn**4, slope * s.residual]))
    if not ys:
        return Fingerprint(0.0, None, "no strain")
    coef, t = regression_t(ys, xs)
    gamma2 = float(coef[1]) / scale**4
    return Fingerprint(float(abs(t[1])), gamma2,
                       f"strain residual ~ M^4: gamma_2 ~ {gamma2:.3g} m^4/A^4, t = {t[1]:.1f}")


def _slow(sig: Sequence[Signals]) -> list[Signals]:
    """Experiments at the slowest periodic drive (or untimed ones): rate effects smallest."""
    untimed = [s for s in sig if s.experiment.time is None]
    if untimed:
        return untimed
    fs = [s.experiment.frequency for s in sig
          if s.experiment.frequency is not None and s.experiment.frequency > 0]
    if not fs:
        return list(sig)
    fmin = min(fs)
    return [s for s in sig if s.experiment.frequency is not None
            and 0 < s.experiment.frequency <= fmin * 1.0001]


def _bin_weights(h: np.ndarray, hmax: float, bins: int) -> np.ndarray:
    """Linear (cloud-in-cell) bin weights of each field sample, shape (n, bins) [1].

    A sample between two bin centres is shared between them in proportion to its
    distance, so every binned sum is continuous in H: a sample that sits within
    round-off of a bin edge (a sine sampled at a rational phase lands exactly on
    H_max / 2) cannot jump from one bin to the next when its last digit changes.
    """
    pos = np.clip((h + hmax) / (2.0 * hmax) * bins - 0.5, 0.0, bins - 1.0)
    lo = np.minimum(np.floor(pos).astype(int), bins - 2) if bins > 1 else np.zeros(h.size, int)
    frac = pos - lo
    w = np.zeros((h.size, bins))
    rows = np.arange(h.size)
    w[rows, lo] = 1.0 - frac
    if bins > 1:
        w[rows, lo + 1] += frac
    return w


def static_structure(sig: Sequence[Signals], bins: int = 16):
    """Binned mean residual against H per branch, from the slowest drives.

    Bins take each sample with linear weights (:func:`_bin_weights`), so the
    statistic is continuous in the data.  Returns (bin centres [A/m], mean on
    rising branch, mean on falling branch [A/m], z statistic [1]).
    """
    chosen = _slow(sig)
    hmax = max(float(np.max(np.abs(s.experiment.field))) for s in chosen)
    edges = np.linspace(-hmax, hmax, bins + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    means = np.full((2, bins), np.nan)
    total_ss = 0.0
    dof = 0
    resid_all = []
    for s in chosen:
        resid_all.append(s.residual - np.mean(s.residual))
    n_eff = effective_size(resid_all)
    r = np.concatenate([s.residual for s in chosen])
    h = np.concatenate([s.experiment.field for s in chosen])
    dh = np.concatenate([np.gradient(s.experiment.field) for s in chosen])
    still = np.concatenate([held(s.experiment.field) for s in chosen])
    n = r.size
    within = 0.0
    weights = _bin_weights(h, hmax, bins)
    for b, sel_dir in enumerate(((dh > 0) & ~still, (dh < 0) & ~still)):
        for k in range(bins):
            w = np.where(sel_dir, weights[:, k], 0.0)
            total = float(w.sum())
            if total >= 3.0:
                mu = float(w @ r) / total
                means[b, k] = mu
                # the weighted mean's variance is sigma^2 sum(w^2) / sum(w)^2: scale by
                # the effective count sum(w)^2 / sum(w^2) so each bin adds chi2(1)
                total_ss += total**2 / float(w @ w) * mu**2
                within += float(w @ (r - mu) ** 2)
                dof += 1
    if dof == 0 or within <= 0:
        return centres, means[0], means[1], 0.0
    s2 = within / max(n - dof, 1)
    # the bin means' sum of squares, in units of their n_eff-inflated variance
    chi2 = total_ss / (s2 * n / n_eff)
    z = (chi2 - dof) / math.sqrt(2.0 * dof)
    return centres, means[0], means[1], float(z)


def fingerprint_lognormal(sig: Sequence[Signals]) -> Fingerprint:
    _, _, _, z = static_structure(sig)
    return Fingerprint(z, None, f"static residual structure against H, z = {z:.1f}")


def fingerprint_offset(sig: Sequence[Signals]) -> Fingerprint:
    ys = [s.residual for s in sig]
    xs = [np.ones((y.size, 1)) for y in ys]
    coef, t = regression_t(ys, xs, per_segment_intercept=False)
    return Fingerprint(float(abs(t[0])), float(coef[0]),
                       f"mean residual {coef[0]:.3g} A/m, t = {t[0]:.1f}")
