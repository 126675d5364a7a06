"""The catalogue of physical causes: data needed, fingerprint, extension, bounds.

Every entry names one physical effect the quasi-static HEM (14) leaves out,
the data without which it cannot be tested, a *fingerprint* statistic computed
from a model's residuals (a z-like number: large when the effect is present and
unexplained), and how to build the extended model with its extra parameters.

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
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hystctl.diagnosis.coordinates import (
    BASE_NAMES,
    DIAGNOSIS_QUADRATURE,
    HELD_FIELD,
    STRAIN_NAME,
    Bounds,
    dwell_segments,
    held,
    hem_parameters,
)
from hystctl.diagnosis.statistics import effective_size, regression_t
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.densities import relay_grid
from hystctl.models.extensions import (
    DynamicLossHEM,
    QuarticMagnetostriction,
    SensorDelay,
    SensorOffset,
    quasi_static,
)
from hystctl.models.nonparametric import NonparametricRelayModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

CAUSES = (
    "rate_dependence",
    "thermal_relaxation",
    "lognormal_coercivity",
    "quartic_magnetostriction",
    "sensor_delay",
    "sensor_offset",
)
"""Catalogued causes, in table order; ``none`` is the answer when none is accepted."""

NONE = "none"

#: The general static density (nonparametric relay weights): a candidate besides the
#: catalogued causes, of which ``lognormal_coercivity`` is the parametric special case.
DENSITY_SHAPE = "density_shape"
CANDIDATES = CAUSES + (DENSITY_SHAPE,)
"""Every candidate the engine tests: the catalogue plus the general density."""

#: Field excursions within this relative distance of the largest count as a tie [1].
EXCURSION_TIE = 1e-6


def widest_file(experiments: Sequence[Experiment]) -> Experiment:
    """The file with the largest field excursion, ties broken without round-off.

    Files whose peak-to-peak field is within :data:`EXCURSION_TIE` of the largest
    tie (the synthetic major loops and dwells share one amplitude; round-off in a
    file decides nothing); of those the periodic one with the lowest drive
    frequency (the most quasi-static loop) wins, then the first in the given order.
    """
    ptp = [float(np.ptp(x.field)) for x in experiments]
    top = max(ptp)
    tied = [x for x, p in zip(experiments, ptp, strict=True) if p >= (1 - EXCURSION_TIE) * top]
    return min(tied, key=lambda x: (0, x.frequency) if x.frequency else (1, 0.0))


def initial_guess(experiments: Sequence[Experiment]) -> dict[str, Bounds]:
    """Data-driven starting values and bounds for the base model (any material, any scale).

    From the file with the largest field excursion: high-field slope (top 15 %
    of |H|) for the reversible susceptibility, M_max minus the reversible part
    for the irreversible magnetization, the |H| at sign changes of M for the
    coercive field, and the steepest slope for the width of the switching-field
    distribution (a normal CDF rising by 2 M_irr has slope 2 M_irr / (sqrt(2 pi)
    sigma)), split evenly between coercive and interaction widths.
    """
    e = widest_file(experiments)
    h, m = e.field, e.magnetization
    hmax = float(np.max(np.abs(h)))
    mmax = float(np.max(np.abs(m)))
    top = np.abs(h) > 0.85 * hmax
    chi_hi = 0.0
    if np.count_nonzero(top) >= 3 and np.ptp(h[top]) > 0:
        hs, ms = h[top], m[top]
        sign = np.sign(hs)
        chi_hi = float(np.polyfit(hs, ms - 0 * sign, 1)[0]) if np.ptp(sign) == 0 else float(
            np.sum((hs - hs.mean()) * (ms - ms.mean())) / np.sum((hs - hs.mean()) ** 2)
        )
        # with both tips present the pooled slope mixes them; use each tip's own slope
        slopes = []
        for sg in (-1.0, 1.0):
            sel = sign == sg
            if np.count_nonzero(sel) >= 3 and np.ptp(hs[sel]) > 0:
                slopes.append(float(np.polyfit(hs[sel], ms[sel], 1)[0]))
        if slopes:
            chi_hi = float(np.median(slopes))
    chi_hi = max(chi_hi, 1e-3 * mmax / hmax)
    m_irr = max(mmax - chi_hi * hmax, 0.2 * mmax)
    dh = np.diff(h)
    crossings = np.flatnonzero((np.sign(m[:-1]) != np.sign(m[1:]))
                               & (np.abs(dh) > HELD_FIELD * hmax))
    hc = float(np.median(np.abs(h[crossings]))) if crossings.size else 0.1 * hmax
    hc = float(np.clip(hc, 0.01 * hmax, 0.8 * hmax))
    big = np.abs(dh) > 1e-3 * hmax
    dm = np.diff(m)
    chi = np.abs(dm[big] / dh[big]) if np.any(big) else np.array([mmax / hmax])
    chi_max = float(np.percentile(chi, 95)) if chi.size else mmax / hmax
    sigma = 2.0 * m_irr / (math.sqrt(2 * math.pi) * max(chi_max, chi_hi * 2))
    sigma = float(np.clip(sigma, 0.02 * hmax, hmax))
    width = sigma / math.sqrt(2.0)
    guess = {
        "coercive_field_mean": Bounds(hc, 1e-3 * hmax, 2.0 * hmax),
        "coercive_width": Bounds(width, 2e-3 * hmax, 3.0 * hmax),
        "interaction_width": Bounds(width, 2e-3 * hmax, 3.0 * hmax),
        "irreversible_magnetization": Bounds(m_irr, 0.02 * m_irr, 50.0 * m_irr),
        "reversible_susceptibility": Bounds(0.7 * chi_hi, 1e-4 * chi_hi, 100.0 * chi_hi),
    }
    strains = [(x.magnetization, x.strain) for x in experiments if x.strain is not None]
    if strains:
        mm = np.concatenate([a for a, _ in strains])
        ss = np.concatenate([b for _, b in strains])
        zeta = float(np.sum(ss * mm**2) / max(np.sum(mm**4), 1e-300))
        zeta = abs(zeta) if zeta != 0 else 1e-15
        guess[STRAIN_NAME] = Bounds(zeta, zeta / 100.0, zeta * 100.0)
    return guess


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
        small = held(h)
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


# --------------------------------------------------------------------------------------
# The catalogue
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExtraParameter:
    """An extension parameter: name, unit and bounds relative to the data."""

    name: str
    unit: str
    bounds: Callable[[Sequence[Experiment], dict[str, float], Fingerprint], Bounds]


@dataclass(frozen=True)
class Cause:
    """One catalogue entry.

    Attributes
    ----------
    name : str
        Cause name, e.g. ``"rate_dependence"`` [-].
    needs : str
        The data it needs, in words [-].
    fingerprint_name : str
        What the fingerprint statistic is [-].
    extension : str
        The model extension [-].
    extra : tuple of ExtraParameter
        Parameters the extension adds [-].
    replaces : tuple of str
        Base parameters it replaces (e.g. the lognormal spread replaces the width) [-].
    extend : callable or None
        A registered cause's model: ``extend(model, values)`` wraps the model built so far
        with the effect at ``values`` (its extra parameters) [-].  The built-in causes are
        built by :func:`build_model` itself.
    plausible : callable or None
        ``plausible(values, experiments)``: its physical-plausibility complaints (empty
        when plausible), contrary evidence for the rule [-].
    inject : callable or None
        ``inject(experiment, values)``: the experiment with the effect put in (the
        generator hook of :func:`hystctl.diagnosis.synthetic.generate`) [-].
    truth : callable or None
        ``truth(rng, experiments)``: the effect's values for a generated set [SI].
    """

    name: str
    needs: str
    fingerprint_name: str
    extension: str
    extra: tuple[ExtraParameter, ...]
    fingerprint: Callable[[Sequence[Signals]], Fingerprint]
    testable: Callable[[Sequence[Experiment], Sequence[Experiment]], str | None]
    replaces: tuple[str, ...] = ()
    extend: Callable[[HysteresisModel, dict[str, float]], HysteresisModel] | None = None
    plausible: Callable[[dict[str, float], Sequence[Experiment]], list[str]] | None = None
    inject: Callable[[Experiment, dict[str, float]], Experiment] | None = None
    truth: Callable[[np.random.Generator, Sequence[Experiment]], dict[str, float]] | None = None


def _needs_time(all_e, train) -> str | None:
    if not all(e.time is not None for e in all_e):
        return "needs time stamps (a t column) in every file"
    return None


def _needs_frequencies(all_e, train) -> str | None:
    msg = _needs_time(all_e, train)
    if msg:
        return msg
    if len(drive_frequencies(all_e)) < 2:
        return "needs periodic drives at two or more frequencies (frequency_Hz metadata)"
    return None


def _needs_dwell(all_e, train) -> str | None:
    msg = _needs_time(all_e, train)
    if msg:
        return msg
    if not any(dwell_segments(e) for e in train):
        return "needs a dwell (field held for 20 or more samples) in the training files"
    return None


def _needs_strain(all_e, train) -> str | None:
    if not all(e.strain is not None for e in all_e):
        return "needs strain in every file"
    return None


def _always(all_e, train) -> str | None:
    return None


def _needs_two_training(all_e, train) -> str | None:
    if len(train) < 2:
        return "needs two or more training files (the penalty is chosen by leaving one out)"
    return None


def _min_dt(es) -> float:
    return min(float(np.min(np.diff(e.time))) for e in es if e.time is not None)


def tau_unit(es: Sequence[Experiment]) -> float:
    """The data's own unit of the loss time constant tau of H - tau dM/dt [s].

    tau dM/dt is a field, so tau scales as time x field / magnetization: one
    sample step times range(H) / range(M).  Bounds in this unit are the same
    for every material scale (a Terfenol-D set's unit is about dt / 8).
    """
    h_range = max(float(np.ptp(e.field)) for e in es)
    m_range = max(float(np.ptp(e.magnetization)) for e in es)
    return _min_dt(es) * h_range / max(m_range, 1e-300)


def _tau_bounds(es, base, fp) -> Bounds:
    # loop-widening time constant: from ~1e-6 of the data's unit to many of them
    unit = tau_unit(es)
    lo, hi = 1e-6 * unit, 1e4 * unit
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 1e-3 * unit
    return Bounds(init, lo, hi)


def max_rate(es) -> float:
    """Largest |dM/dt| of the timed data [A/(m s)] (moving samples only)."""
    out = 0.0
    for e in es:
        if e.time is None:
            continue
        dt = np.diff(e.time)
        ok = dt > 0
        if np.any(ok):
            out = max(out, float(np.percentile(np.abs(np.diff(e.magnetization)[ok] / dt[ok]),
                                               99)))
    return out or 1.0


def _excess_bounds(es, base, fp) -> Bounds:
    # excess-loss coefficient g: the dynamic field g |dM/dt|^(1/2) at the data's own
    # largest rate from 1e-7 to 0.5 of the field amplitude (a correction, not the loop)
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    hi = 0.5 * hmax / math.sqrt(max_rate(es))
    return Bounds(1e-3 * hi, 1e-7 * hi, hi)


def _delay_bounds(es, base, fp) -> Bounds:
    dt = _min_dt(es)
    lo, hi = 1e-3 * dt, 200.0 * dt
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 0.5 * dt
    return Bounds(init, lo, hi)


def _quartic_bounds(es, base, fp) -> Bounds:
    mmax = max(float(np.max(np.abs(e.magnetization))) for e in es)
    zeta = base.get(STRAIN_NAME, 1e-15)
    span = 5.0 * zeta / mmax**2
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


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


def _base_moments(base: dict[str, float]) -> tuple[float, float]:
    return coercive_moments(hem_parameters(base, "normal", 0.5, DIAGNOSIS_QUADRATURE))


def _lognormal_bounds(es, base, fp) -> Bounds:
    # start at the b that matches the mean and variance of the fitted normal (9)
    _, b = lognormal_match(*_base_moments(base))
    return Bounds(float(np.clip(b, 0.03, 1.5)), 0.01, 2.0)


def _offset_bounds(es, base, fp) -> Bounds:
    span = 0.2 * max(float(np.ptp(e.magnetization)) for e in es)
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


CATALOGUE: dict[str, Cause] = {
    "rate_dependence": Cause(
        "rate_dependence", "time stamps and drives at two or more frequencies",
        "residual against chi dM/dt (loop widening ~ tau chi^2 dH/dt)",
        "DynamicLossHEM: relays driven by H - tau dM/dt - g sgn(dM/dt)|dM/dt|^(1/2) "
        "(classical, excess or both: RATE_FAMILY)",
        (ExtraParameter("time_constant", "s", _tau_bounds),),
        fingerprint_rate, _needs_frequencies,
    ),
    "thermal_relaxation": Cause(
        "thermal_relaxation", "time stamps and a dwell (field held)",
        "dwell drift against log time",
        "ThermalHEM: thermally activated kernel (5)-(6)",
        (),
        fingerprint_thermal, _needs_dwell,
    ),
    "lognormal_coercivity": Cause(
        "lognormal_coercivity", "M-H loops",
        "static residual structure against H on the slowest loops",
        "coercive density (10) instead of (9)",
        (ExtraParameter("log_spread", "1", _lognormal_bounds),),
        fingerprint_lognormal, _always, replaces=("coercive_width",),
    ),
    "quartic_magnetostriction": Cause(
        "quartic_magnetostriction", "strain",
        "strain residual at the measured M against M^4",
        "lambda = gamma_1 M^2 + gamma_2 M^4",
        (ExtraParameter("quartic_coefficient", "m^4/A^4", _quartic_bounds),),
        fingerprint_quartic, _needs_strain,
    ),
    "sensor_delay": Cause(
        "sensor_delay", "time stamps",
        "residual against dM/dt (constant time lag; cross-correlation lag)",
        "SensorDelay: output observed at t - tau_d",
        (ExtraParameter("delay", "s", _delay_bounds),),
        fingerprint_delay, _needs_time,
    ),
    "sensor_offset": Cause(
        "sensor_offset", "M-H loops",
        "mean residual",
        "SensorOffset: M_obs = M + offset",
        (ExtraParameter("offset", "A/m", _offset_bounds),),
        fingerprint_offset, _always,
    ),
    DENSITY_SHAPE: Cause(
        DENSITY_SHAPE, "two or more training files",
        "static residual structure against H on the slowest loops",
        "nonparametric relay weights on a coercive/interaction grid (NNLS, smoothness by "
        "cross-validation)",
        (),
        fingerprint_lognormal, _needs_two_training, replaces=BASE_NAMES,
    ),
}


BUILT_IN = tuple(CATALOGUE)
"""The causes :func:`build_model` builds itself; any other is a registered plugin [-]."""


def register(cause: Cause) -> None:
    """Add a cause to the catalogue: the engine tests it beside the built-in ones.

    The cause brings its own extra parameters and bounds, fingerprint, testability,
    model (``extend``), plausibility checks and generator hook (``inject``, ``truth``);
    the pipeline needs no change.  Raises ValueError for a name already taken, a name
    with ``+`` (the composition mark) or a cause without ``extend``.
    """
    if cause.name in CATALOGUE or "+" in cause.name or cause.name == NONE:
        raise ValueError(f"cause {cause.name!r}: the name is taken or not allowed")
    if cause.extend is None:
        raise ValueError(f"cause {cause.name!r}: a registered cause needs extend(model, "
                         "values)")
    CATALOGUE[cause.name] = cause


def unregister(name: str) -> None:
    """Remove a registered cause (a built-in one stays) [-]."""
    if name in BUILT_IN:
        raise ValueError(f"{name!r} is built in")
    CATALOGUE.pop(name, None)


def candidates() -> tuple[str, ...]:
    """Every candidate the engine tests: the built-in ones, then the registered [-]."""
    return tuple(CATALOGUE)


def plugin_complaints(cause: str, values: dict[str, float],
                      experiments: Sequence[Experiment]) -> list[str]:
    """The registered parts' own plausibility complaints [-]."""
    out: list[str] = []
    for p in parts(cause):
        entry = CATALOGUE.get(p)
        if entry is not None and p not in BUILT_IN and entry.plausible is not None:
            out += entry.plausible(values, experiments)
    return out


#: The rate-dependence family (Bertotti's dynamic field, doi:10.1109/20.43994): the
#: extra parameters each member fits.  ``classical``: H - tau dM/dt (eddy currents);
#: ``excess``: H - g sgn(dM/dt) |dM/dt|^(1/2) (domain-wall dynamics); ``both``.
RATE_FAMILY: dict[str, tuple[ExtraParameter, ...]] = {
    "classical": (ExtraParameter("time_constant", "s", _tau_bounds),),
    "excess": (ExtraParameter("excess_coefficient", "(A/m) (A/(m s))^(-1/2)",
                              _excess_bounds),),
}
RATE_FAMILY["both"] = RATE_FAMILY["classical"] + RATE_FAMILY["excess"]

#: Causes that change the static (rate-independent) loop: at most one per model.
STATIC_CAUSES = ("lognormal_coercivity", DENSITY_SHAPE)
#: Causes that change the relay dynamics: at most one per model.
DYNAMIC_CAUSES = ("rate_dependence", "thermal_relaxation")


def parts(cause: str) -> tuple[str, ...]:
    """The causes of a composed name, e.g. ``"rate_dependence+sensor_delay"`` [-]."""
    return () if cause == NONE else tuple(cause.split("+"))


def combine(*causes: str) -> str:
    """The composed name of several causes, in catalogue order [-]."""
    order = {c: k for k, c in enumerate(CATALOGUE)}
    names = sorted({p for c in causes for p in parts(c)}, key=lambda c: order.get(c, 99))
    return "+".join(names) or NONE


def combinable(*causes: str) -> bool:
    """Can one model hold all these causes?  At most one static change (a density) and
    one dynamic change (rate or thermal); the thermal kernel needs the parametric
    densities, so it does not combine with the nonparametric density."""
    ps = {p for c in causes for p in parts(c)}
    return (len(ps & set(STATIC_CAUSES)) <= 1 and len(ps & set(DYNAMIC_CAUSES)) <= 1
            and not {"thermal_relaxation", DENSITY_SHAPE} <= ps)


def static_parameters(cause: str, values: dict[str, float],
                      quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE) -> HEMParameters:
    """The parametric static base of a (composed) cause at ``values``: the normal
    coercive density (9), or the lognormal (10) where ``lognormal_coercivity`` is a part."""
    if "lognormal_coercivity" in parts(cause):
        v = dict(values)
        v.setdefault("coercive_width", 1.0)
        return hem_parameters(v, "lognormal", values["log_spread"], quadrature)
    return hem_parameters(values, "normal", 0.5, quadrature)


def build_model(
    cause: str, values: dict[str, float], quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE,
    static: HysteresisModel | None = None,
) -> HysteresisModel:
    """The base model (``cause == "none"``) or a (composed) cause's extension at ``values``.

    ``static`` is the relay model to extend instead of the HEM built from ``values``
    (the nonparametric density of :mod:`hystctl.models.nonparametric`, for causes
    tested on that static base); ``density_shape`` needs it.  Composed causes
    (:func:`combine`) stack: the static density, then the dynamics (rate or
    thermal), then the strain law, the sensor delay and the sensor offset.
    """
    ps = set(parts(cause))
    unknown = ps - set(CATALOGUE)
    if unknown:
        raise KeyError(f"unknown cause {sorted(unknown)[0]!r}; known: {', '.join(CATALOGUE)}")
    if not combinable(cause):
        raise ValueError(f"{cause}: these causes do not combine in one model")
    if static is None and DENSITY_SHAPE in ps:
        raise ValueError("density_shape needs the fitted nonparametric relay model (static=)")
    params = None
    if static is not None:
        # the strain law's zeta is the values' (a refit's strain fit sets it), not the
        # one the relay model was built with
        model = (static.with_coupling(values[STRAIN_NAME])
                 if STRAIN_NAME in values and isinstance(static, NonparametricRelayModel)
                 else static)
    else:
        params = static_parameters(cause, values, quadrature)
        model = quasi_static(params, quadrature)
    if "thermal_relaxation" in ps:
        from hystctl.diagnosis.thermal import build_thermal

        model = build_thermal(params, quadrature, values,
                              model if isinstance(model, NonparametricRelayModel) else None)
    elif "rate_dependence" in ps:
        model = DynamicLossHEM(model, values.get("time_constant", 0.0),
                               values.get("excess_coefficient", 0.0))
    if "quartic_magnetostriction" in ps:
        model = QuarticMagnetostriction(model, values["quartic_coefficient"])
    if "sensor_delay" in ps:
        model = SensorDelay(model, values["delay"])
    if "sensor_offset" in ps:
        model = SensorOffset(model, values["offset"])
    for p in parts(cause):
        if p not in BUILT_IN:
            model = CATALOGUE[p].extend(model, values)
    return model


def lognormal_start(base: dict[str, float], log_spread: float | None = None) -> dict[str, float]:
    """Base values mapped to the lognormal coordinates of (10), keeping the mean H_c.

    The lognormal density gets the mean coercive field of the fitted normal (9)
    and, with ``log_spread`` None, its variance too (moment matching); else the
    given b.  A normal fitted to lognormal data is narrower than the lognormal
    (it fits the steep part), so a moment-matched start alone can sit far from
    the data's b: the engine also starts from fixed b values.
    """
    mean, var = _base_moments(base)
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


#: A refit whose training cost exceeds the base's by more than this (relative)
#: failed: it could not reach what its own start (the base solution mapped in)
#: nearly achieves [1].  Far above round-off of the cost (1e-9, COST_TIE) and far
#: below the changes a cause makes (a fingerprint of 2 noise sigmas is percents).
REFIT_TOLERANCE = 1e-3


def refit_failure(cost: float, base_cost: float) -> str | None:
    """The reason a refit is an optimizer failure, or None (issue 10, item 5).

    Every extension's starts include the base solution mapped into it, so its
    training cost ``cost`` can come out above the base's ``base_cost`` only when
    the optimizer stopped in a worse minimum (or the mapping is not exact, as
    for the lognormal density, and no start got closer).  That says nothing
    about the cause: it is reported as a failed fit, never as evidence [-].
    """
    if not (math.isfinite(cost) and cost <= base_cost * (1.0 + REFIT_TOLERANCE)):
        return (f"optimizer failure: the refit's training cost {cost:.6g} exceeds the base "
                f"model's {base_cost:.6g} (by {cost / max(base_cost, 1e-300) - 1.0:+.2%}) "
                "although its "
                "starts include the base solution; no evidence either way")
    return None
