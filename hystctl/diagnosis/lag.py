"""Model-free lag test between two loops, and the Bertotti loop integrals.

* :func:`lag_discrimination` -- whether a faster loop differs from a slower
  one by a time delay (sensor) or by a field lag that follows dM/dt (dynamic
  loss), as a log likelihood ratio (:class:`LagDiscrimination`);
* :func:`bertotti_integrals` -- the integrals over a loop that turn the loss
  separation's coefficients (:mod:`hystctl.diagnosis.loss`) into the
  coefficients of that dynamic field.

Part of the model-free evidence (:mod:`hystctl.diagnosis.evidence`, which
re-exports these names).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from hystctl.diagnosis.catalogue import by_lag
from hystctl.diagnosis.coordinates import clamped_holds, noisy_field
from hystctl.diagnosis.loops import closed_cycles, noise_residual
from hystctl.fitting import autocorrelation_factor
from hystctl.measurements import MU0, Experiment


@dataclass(frozen=True)
class LagDiscrimination:
    """Which lag explains a faster loop: a pure time delay or a rate-dependent field.

    The slower loop, transformed by one parameter, predicts the faster one:

    * delay: M_fast(phi) = M_slow(phi - (f_fast - f_slow) tau_d), the same time
      lag at every point of the loop (a sensor delay);
    * dynamic: M_fast(H) = M_slow,branch(H - c sgn(x)|x|^p) with x = dM/dt of
      the fast loop and p = 1 (classical) or 1/2 (excess), whichever fits
      better: a field lag that follows dM/dt, large on the steep part of the loop and
      nothing near saturation (dynamic loss).

    Attributes
    ----------
    slow_frequency, fast_frequency : float
        The two loops compared [Hz].
    delay : float
        Fitted tau_d [s].
    delay_rms : float
        RMS misfit of the delay transform [A/m].
    dynamic_coefficient : float
        Fitted c [(A/m) (A/(m s))^(-p)].
    dynamic_exponent : float
        p of the better dynamic form [1].
    dynamic_rms : float
        RMS misfit of the dynamic transform [A/m].
    log_evidence : float
        n_eff / 2 ln(RSS_delay / RSS_dynamic), the log likelihood ratio of the
        two one-parameter explanations with n_eff the sample count over the
        residuals' integrated autocorrelation time; > 0 favours dynamic loss [1].
    lag_evidence : float
        The same log ratio of no lag at all (the slower loop as it is) against
        the better of the two [1].
    preferred : str
        ``"none"`` (lag_evidence below :data:`STRONG_EVIDENCE`: the loops agree
        without a lag), else the cause of the ``dynamic`` lag signature (its record's
        ``lag``: ``rate_dependence``) where log_evidence > STRONG_EVIDENCE, that of the
        ``delay`` signature (``sensor_delay``) where it is < -STRONG_EVIDENCE, or
        ``"undecided"`` [-].
    """

    slow_frequency: float
    fast_frequency: float
    delay: float
    delay_rms: float
    dynamic_coefficient: float
    dynamic_exponent: float
    dynamic_rms: float
    log_evidence: float
    lag_evidence: float
    preferred: str


STRONG_EVIDENCE = 5.0
"""|log likelihood ratio| above which one lag is preferred (Jeffreys: 'strong', e^5) [1]."""


def _one_cycle(experiment: Experiment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, H, M) of the last complete cycle of a timed periodic experiment."""
    cycles = closed_cycles(experiment.field)
    if not cycles or experiment.time is None:
        raise ValueError(f"{experiment.source or experiment.name}: a lag comparison needs a "
                         "complete cycle and a time column")
    a, b = cycles[-1]
    return (np.asarray(experiment.time[a:b + 1], float), np.asarray(experiment.field[a:b + 1],
            float), np.asarray(experiment.magnetization[a:b + 1], float))


def _phase(t: np.ndarray, h: np.ndarray, frequency: float) -> np.ndarray:
    """The drive's phase at each sample of one cycle [cycles]: f (t - t_0) less the phase
    of the field's fundamental, a least-squares estimate over the cycle.

    The cycle begins at a top of the field (:func:`closed_cycles`), but under field noise
    that sample moves by several samples (a sine's top is flat: 0.2 % of the range of
    noise hides about 9 of 600 samples), more than a sensor delay of a few samples; the
    fundamental's phase averages the noise over the cycle.  On a noiseless drive whose
    top is a sample it is that sample, to round-off.
    """
    u = (t - t[0]) * frequency
    x = h[:-1] - float(np.mean(h[:-1]))  # the closing sample repeats the first
    angle = 2 * np.pi * u[:-1]
    # H ~ cos(2 pi u - theta)
    theta = math.atan2(float(x @ np.sin(angle)), float(x @ np.cos(angle)))
    return u - theta / (2 * np.pi)


#: Window of the periodic smoothing of a noisy field over one cycle in the lag test
#: [fraction of the cycle's samples].
LAG_FIELD_SMOOTHING = 1 / 20


def _lag_cycle(experiment: Experiment) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, H, M) of the cycle the lag test compares; a noisy field channel
    (:func:`~hystctl.diagnosis.coordinates.noisy_field`) denoised, a noiseless one as it is.

    The dynamic transform reads the slow loop's branch at the fast loop's field, so field
    noise times the loop's slope enters it twice, while the delay transform does not read
    H at all: under 0.5 % field noise the delay fitted rate sets better (JA rate 1002 and
    1004, BW rate 1000: a delay or undecided).  The field is denoised as the model is fed
    it (:func:`~hystctl.diagnosis.coordinates.clamped_holds`), then over the cycle, which
    is periodic, by a quadratic Savitzky-Golay filter of :data:`LAG_FIELD_SMOOTHING` of
    it (29 of 600 samples: 0.28 of white noise left; a sine moves by 2e-6 of its
    amplitude, a triangle's corner by 1.8 %, alike in both loops of one field path).
    """
    t, h, m = _one_cycle(clamped_holds(experiment))
    if noisy_field(np.asarray(experiment.field, dtype=float)) == 0:
        return t, h, m
    window = 2 * int(LAG_FIELD_SMOOTHING * (h.size - 1) / 2) + 1
    if window >= 5:
        ring = signal.savgol_filter(h[:-1], window, 2, mode="wrap")  # last repeats first
        h = np.append(ring, ring[0])
    return t, h, m


def _branch_lookup(h_ref, m_ref, h_query, descending):
    """M of the reference cycle's descending (or ascending) branch at fields ``h_query``."""
    k = int(np.argmin(h_ref))
    hb, mb = (h_ref[:k + 1][::-1], m_ref[:k + 1][::-1]) if descending else (h_ref[k:], m_ref[k:])
    order = np.argsort(hb, kind="stable")
    return np.interp(h_query, hb[order], mb[order])


def _fit_scalar(cost, upper: float) -> tuple[float, float]:
    """argmin and min of a one-parameter cost on [0, upper] (grid, then bounded Brent)."""
    grid = np.linspace(0.0, upper, 41)
    values = [cost(x) for x in grid]
    k = int(np.argmin(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if hi <= lo:
        return float(grid[k]), float(values[k])
    sol = optimize.minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-6 * upper})
    return (float(sol.x), float(sol.fun)) if sol.fun < values[k] else \
        (float(grid[k]), float(values[k]))


def lag_discrimination(slow: Experiment, fast: Experiment) -> LagDiscrimination:
    """Compare a time delay with a dM/dt-following field lag between two frequencies."""
    f_slow, f_fast = slow.frequency, fast.frequency
    if not (f_slow and f_fast and f_fast > f_slow):
        raise ValueError("lag_discrimination needs two periodic loops, the second faster")
    ts, hs, ms = _lag_cycle(slow)
    tf, hf, mf = _lag_cycle(fast)
    ms = ms - noise_residual(ms, ms.size)  # interpolating noisy samples would average noise
    phase_s = _phase(ts, hs, f_slow)
    phase_f = _phase(tf, hf, f_fast)
    smooth = mf - noise_residual(mf, mf.size)
    rate = np.gradient(smooth, tf)
    desc = np.arange(mf.size) <= int(np.argmin(hf))

    def delayed(tau):
        return np.interp(phase_f - (f_fast - f_slow) * tau, phase_s, ms, period=1.0)

    def lagged(c, p):
        hq = hf - c * np.sign(rate) * np.abs(rate) ** p
        out = np.empty_like(hq)
        out[desc] = _branch_lookup(hs, ms, hq[desc], True)
        out[~desc] = _branch_lookup(hs, ms, hq[~desc], False)
        return out

    def rss(pred):
        return float(np.sum((pred - mf) ** 2))

    tau, rss_delay = _fit_scalar(lambda x: rss(delayed(x)), 0.25 / f_fast)
    span = float(np.ptp(hf))
    fits = []
    for p in (1.0, 0.5):
        c_max = 0.5 * span / max(float(np.max(np.abs(rate))) ** p, 1e-300)
        c, value = _fit_scalar(lambda x, p=p: rss(lagged(x, p)), c_max)
        fits.append((value, p, c))
    rss_dyn, p_best, c_best = min(fits)
    kappa = autocorrelation_factor([lagged(c_best, p_best) - mf, delayed(tau) - mf])
    n_eff = mf.size / kappa

    def log_ratio(a, b):
        return 0.5 * n_eff * math.log(max(a, 1e-300) / max(b, 1e-300))

    log_ev = log_ratio(rss_delay, rss_dyn)
    log_lag = log_ratio(rss(delayed(0.0)), min(rss_delay, rss_dyn))
    preferred = ("none" if log_lag < STRONG_EVIDENCE else
                 by_lag("dynamic") if log_ev > STRONG_EVIDENCE else
                 by_lag("delay") if log_ev < -STRONG_EVIDENCE else "undecided")
    return LagDiscrimination(float(f_slow), float(f_fast), tau,
                             math.sqrt(rss_delay / mf.size), c_best, p_best,
                             math.sqrt(rss_dyn / mf.size), log_ev, log_lag, preferred)


def bertotti_integrals(experiment: Experiment) -> tuple[float, float]:
    """The loop integrals that turn loss-separation coefficients into field coefficients.

    Over one cycle of phase phi = f t (the last complete one, M smoothed as in
    :func:`noise_residual`), a dynamic field k_cl dM/dt + k_exc sgn(dM/dt)
    |dM/dt|^(1/2) adds k_cl f I_cl + k_exc f^(1/2) I_exc to the energy per
    cycle to first order.  So the coefficients of :func:`loss_separation` map
    onto a model's as k_cl = W_cl / I_cl and k_exc = W_exc / I_exc: starting
    values for :class:`~hystctl.models.extensions.DynamicLossHEM`'s tau and g.

    Returns
    -------
    I_cl : float
        mu0 oint (dM/dphi)^2 dphi [J/m^3] (W_cl / I_cl is k_cl in [s]).
    I_exc : float
        mu0 oint |dM/dphi|^(3/2) dphi [J/m^3 (A/m)^(-1/2)] (W_exc / I_exc is k_exc
        in [(A/m) (A/(m s))^(-1/2)]).
    """
    t, _, m = _one_cycle(experiment)
    m = m - noise_residual(m, m.size)
    phi = (t - t[0]) * float(experiment.frequency)
    rate = np.diff(m) / np.diff(phi)
    dphi = np.diff(phi)
    return MU0 * float(np.sum(rate**2 * dphi)), MU0 * float(np.sum(np.abs(rate) ** 1.5 * dphi))
