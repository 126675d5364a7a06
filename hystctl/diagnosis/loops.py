"""Model-free measurements of one loop, with their intervals.

* :func:`loop_metrics` -- per loop (:class:`LoopMetrics`): energy per cycle
  mu0 (-oint M dH), the coercive field (half the loop's field width at its
  mid-height), the remanence (half its height at its mid-field), the loop
  centre and the magnetization amplitude, each an :class:`Estimate` with a
  95 % interval;
* :func:`closed_cycles` -- the complete cycles of a field history, and
  :func:`cycle_energy`, the energy per cycle of a model's prediction;
* :func:`same_path_groups` -- the loops along one field path at two or more rates;
* the noise model behind the intervals: :func:`noise_residual`,
  :func:`noise_model`, :func:`ar1_noise`.

Part of the model-free evidence (:mod:`hystctl.diagnosis.evidence`, which
re-exports these names).

Intervals
---------
Per loop: a parametric bootstrap over the noise.  The residual of M about a
Savitzky-Golay smoothing along the samples (window about 1/30 of a cycle,
quadratic: short enough to follow the loop) is taken as filtered AR(1) noise;
its variance and lag-1 autocorrelation, corrected for what the smoothing
removes (:func:`noise_model`), give the noise's sigma and rho.  Replicates add
fresh AR(1) noise to the smoothing and recompute the metrics; the interval is
the 2.5-97.5 % percentile range of :data:`BOOTSTRAP_REPLICATES` replicates from
a fixed seed, re-centred on the estimate from the data.  (Resampling the
residual itself would miss the slow part of correlated noise that the
smoothing absorbs, and give intervals several times too narrow for AR(1)
noise.)  The smoothing's own bias at sharp corners goes into the residual,
which makes the intervals conservative, never optimistic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import signal, stats

from hystctl.measurements import MU0, Experiment

BOOTSTRAP_REPLICATES = 200
"""Replicates of the per-loop noise bootstrap [-]."""

LEVEL = 0.95
"""Coverage of every interval [1]."""


@dataclass(frozen=True)
class Estimate:
    """A value with its 95 % interval (all in the quantity's own unit).

    Attributes
    ----------
    value : float
        Point estimate [unit of the quantity].
    lower, upper : float
        Interval end points [unit of the quantity].
    """

    value: float
    lower: float
    upper: float

    @property
    def standard_error(self) -> float:
        """Half-width of the interval over the normal quantile: a standard error [unit]."""
        return (self.upper - self.lower) / (2.0 * stats.norm.ppf(0.5 + LEVEL / 2))

    def contains(self, x: float) -> bool:
        return self.lower <= x <= self.upper

    def as_dict(self) -> dict[str, float]:
        return {"value": self.value, "lower": self.lower, "upper": self.upper}


@dataclass(frozen=True)
class LoopMetrics:
    """Model-free descriptors of one loop (mean over its complete cycles).

    Attributes
    ----------
    name : str
        Experiment name [-].
    frequency : float or None
        Drive frequency [Hz] (None for quasi-static data without one).
    field_amplitude : float
        Half the field range of the cycles, H_max [A/m].
    energy_per_cycle : Estimate
        W = -mu0 oint M dH, the loop area [J/m^3].
    coercive_field : Estimate
        Half the field width of the loop at mid-height (max M + min M) / 2 [A/m].
    remanence : Estimate
        Half the loop's magnetization height at mid-field (max H + min H) / 2 [A/m].
    centre : Estimate
        Mean of the two branches at mid-field [A/m] (0 for a symmetric, offset-free loop).
    magnetization_amplitude : Estimate
        Half the magnetization range of the cycles [A/m].
    cycles : int
        Complete cycles used [-].
    interval_method : str
        How the intervals were made [-].
    """

    name: str
    frequency: float | None
    field_amplitude: float
    energy_per_cycle: Estimate
    coercive_field: Estimate
    remanence: Estimate
    centre: Estimate
    magnetization_amplitude: Estimate
    cycles: int
    interval_method: str


def closed_cycles(field: np.ndarray, tolerance: float = 0.01) -> list[tuple[int, int]]:
    """Index ranges [start, stop] (inclusive) of the complete cycles of a field history.

    A cycle runs from one top turning point of H to the next, the tops being
    local maxima (end points included) within ``tolerance`` of the field
    range below max H, with a bottom between them within ``tolerance`` above
    the lowest field after the first top (so a biased drive's initial ramp from
    0 does not count).
    """
    h = np.asarray(field, dtype=float)
    span = float(np.ptp(h))
    if h.size < 3 or span <= 0:
        return []
    top = float(h.max()) - tolerance * span
    d = np.sign(np.diff(h))
    nz = np.flatnonzero(d)
    peaks = [int(nz[0])] if d[nz[0]] < 0 else []  # the history starts at a top
    for a, b in zip(nz[:-1], nz[1:], strict=True):
        if d[a] > 0 > d[b]:
            peaks.append(int(b))
    if d[nz[-1]] > 0:
        peaks.append(h.size - 1)
    peaks = [p for p in peaks if h[p] >= top]
    if not peaks:
        return []
    bottom = float(h[peaks[0]:].min()) + tolerance * span  # after any initial ramp
    return [(a, b) for a, b in zip(peaks[:-1], peaks[1:], strict=True)
            if float(h[a:b + 1].min()) <= bottom]


def _branch_value(x: np.ndarray, y: np.ndarray, level: float) -> float:
    """y at x = level by a local straight line through the samples nearest in x."""
    k = int(np.clip(x.size // 25, 3, 25))
    if x.size < 2:
        return math.nan
    idx = np.argsort(np.abs(x - level), kind="stable")[:min(k, x.size)]
    dx = x[idx] - level
    ys = y[idx]
    sxx = float(dx @ dx) - float(dx.sum()) ** 2 / dx.size
    if sxx <= 0:
        return float(np.mean(ys))
    slope = (float(dx @ ys) - float(dx.sum()) * float(ys.sum()) / dx.size) / sxx
    return float(ys.mean() - slope * dx.mean())  # the line's value at dx = 0


def _cycle_metrics(h: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(W [J/m^3], Hc, Mr, centre, M amplitude [A/m]) of one cycle starting at a top."""
    w = -MU0 * float(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(h)))
    k = int(np.argmin(h))
    desc, asc = slice(0, k + 1), slice(k, h.size)
    m_mid = 0.5 * (float(m.max()) + float(m.min()))
    h_mid = 0.5 * (float(h.max()) + float(h.min()))
    hc = 0.5 * (_branch_value(m[asc], h[asc], m_mid) - _branch_value(m[desc], h[desc], m_mid))
    m_down = _branch_value(h[desc], m[desc], h_mid)
    m_up = _branch_value(h[asc], m[asc], h_mid)
    return np.array([w, hc, 0.5 * (m_down - m_up), 0.5 * (m_down + m_up), 0.5 * np.ptp(m)])


def _all_cycles(h: np.ndarray, m: np.ndarray, cycles) -> np.ndarray:
    return np.mean([_cycle_metrics(h[a:b + 1], m[a:b + 1]) for a, b in cycles], axis=0)


def cycle_energy(field: np.ndarray, magnetization: np.ndarray) -> float:
    """W = -mu0 oint M dH averaged over the complete cycles of ``field`` [J/m^3].

    The same measure as :attr:`LoopMetrics.energy_per_cycle`, for a model's
    prediction along a measured field history (no interval: no noise).
    """
    h = np.asarray(field, float)
    cycles = closed_cycles(h)
    if not cycles:
        raise ValueError("no complete field cycle to measure a loop on")
    return float(_all_cycles(h, np.asarray(magnetization, float), cycles)[0])


SMOOTHING_ORDER = 2
"""Polynomial order of the Savitzky-Golay smoothing behind the noise residual [-]."""


def _window(samples_per_cycle: int, n: int) -> int:
    """Odd smoothing window of about 1/30 cycle (>= 5, <= n) [-]."""
    window = max(5, (samples_per_cycle // 30) | 1)
    return min(window, n - (1 - n % 2))


def noise_residual(magnetization: np.ndarray, samples_per_cycle: int) -> np.ndarray:
    """M minus its Savitzky-Golay smoothing (window ~ 1/30 cycle, quadratic) [A/m]."""
    m = np.asarray(magnetization, dtype=float)
    window = _window(samples_per_cycle, m.size)
    if window < 5:
        return np.zeros_like(m)
    return m - signal.savgol_filter(m, window, SMOOTHING_ORDER, mode="interp")


def ar1_noise(rng: np.random.Generator, n: int, sigma: float, rho: float) -> np.ndarray:
    """Stationary AR(1) noise of standard deviation ``sigma`` and lag-1 coefficient ``rho``."""
    w = rng.standard_normal(n)
    if rho == 0.0:
        return sigma * w
    w[1:] *= math.sqrt(1.0 - rho * rho)
    return sigma * signal.lfilter([1.0], [1.0, -rho], w)


def noise_model(residual: np.ndarray, window: int) -> tuple[float, float]:
    """(sigma [A/m], rho [1]) of AR(1) noise that leaves ``residual`` after the smoothing.

    The residual is the noise passed through k = delta - (Savitzky-Golay kernel),
    whose autocovariance is gamma_r(l) = sum_d a(d) sigma^2 rho^|l - d| with
    a = k (*) k.  A short window removes the slow part of correlated noise, so
    the residual's own spread and correlation understate it; matching the
    residual's lag-1 autocorrelation to gamma_r(1) / gamma_r(0) gives rho, and
    its variance over gamma_r(0) / sigma^2 gives sigma.
    """
    k = -signal.savgol_coeffs(window, SMOOTHING_ORDER)
    k[window // 2] += 1.0
    a = np.correlate(k, k, mode="full")
    d = np.arange(-(window - 1), window)
    rhos = np.linspace(0.0, 0.98, 99)
    g0 = np.array([np.sum(a * r ** np.abs(d)) for r in rhos])
    g1 = np.array([np.sum(a * r ** np.abs(1 - d)) for r in rhos])
    inner = residual[window:-window] if residual.size > 4 * window else residual
    inner = inner - inner.mean()
    var = float(inner @ inner) / max(inner.size, 1)
    if var <= 0:
        return 0.0, 0.0
    r1 = float(inner[:-1] @ inner[1:]) / (var * max(inner.size - 1, 1))
    curve = np.maximum.accumulate(g1 / g0)
    rho = float(np.interp(r1, curve, rhos))
    return math.sqrt(var / float(np.interp(rho, rhos, g0))), rho


def loop_metrics(experiment: Experiment, seed: int = 0,
                 replicates: int = BOOTSTRAP_REPLICATES) -> LoopMetrics:
    """:class:`LoopMetrics` of a periodic experiment (see the module docstring).

    Raises ValueError where the field history has no complete cycle.
    """
    h, m = np.asarray(experiment.field, float), np.asarray(experiment.magnetization, float)
    cycles = closed_cycles(h)
    if not cycles:
        raise ValueError(f"{experiment.source or experiment.name}: no complete field cycle "
                         "(top - bottom - top) to measure a loop on")
    per_cycle = int(np.mean([b - a for a, b in cycles]))
    value = _all_cycles(h, m, cycles)
    resid = noise_residual(m, per_cycle)
    smooth = m - resid
    sigma, rho = noise_model(resid, _window(per_cycle, m.size))
    rng = np.random.default_rng(seed)
    reps = np.array([_all_cycles(h, smooth + ar1_noise(rng, m.size, sigma, rho), cycles)
                     for _ in range(replicates)])
    q = 100.0 * np.array([0.5 - LEVEL / 2, 0.5 + LEVEL / 2])
    lo, hi = np.percentile(reps, q, axis=0)
    # centre the bootstrap spread on the estimate from the data themselves
    shift = value - np.median(reps, axis=0)
    est = [Estimate(float(v), float(min(v, a + s)), float(max(v, b + s)))
           for v, a, b, s in zip(value, lo, hi, shift, strict=True)]
    amp = 0.5 * float(np.mean([np.ptp(h[a:b + 1]) for a, b in cycles]))
    return LoopMetrics(
        experiment.name, experiment.frequency, amp, *est, cycles=len(cycles),
        interval_method=f"parametric AR(1) bootstrap of the noise (sigma {sigma:.4g} A/m, "
                        f"rho {rho:.3f}; {replicates} replicates, seed {seed})")


def same_path_groups(experiments: Sequence[Experiment], tolerance: float = 0.01
                     ) -> list[list[int]]:
    """Indices of periodic experiments sharing amplitude, bias and waveform (2+ rates)."""
    keys = [key for k, e in enumerate(experiments) if (key := _path_key(k, e)) is not None]
    groups = _group_by_path(keys, tolerance)
    freq = {k: f for k, *_, f in keys}
    return [sorted(g, key=lambda k: freq[k]) for g in groups if len({freq[k] for k in g}) > 1]


def _path_key(k: int, e: Experiment) -> tuple | None:
    """(index, amplitude, bias, waveform, frequency) of a timed periodic experiment; None
    for any other."""
    f = e.frequency
    if not f or f <= 0 or e.time is None or not closed_cycles(e.field):
        return None
    h = np.asarray(e.field, float)
    return (k, 0.5 * float(np.ptp(h)), 0.5 * float(h.max() + h.min()),
            e.metadata.get("waveform", ""), f)


def _group_by_path(keys: Sequence[tuple], tolerance: float) -> list[list[int]]:
    """The indices of ``keys`` grouped by waveform, amplitude and bias (each within
    ``tolerance`` of the group's first amplitude)."""
    groups: list[list[int]] = []
    for k, amp, bias, wave, _ in keys:
        for g in groups:
            _, amp0, bias0, wave0, _ = next(x for x in keys if x[0] == g[0])
            if wave == wave0 and abs(amp - amp0) <= tolerance * amp0 \
                    and abs(bias - bias0) <= tolerance * amp0:
                g.append(k)
                break
        else:
            groups.append([k])
    return groups


def symmetric_drive(e: Experiment) -> bool:
    """A drive centred on H = 0 (its field extremes cancel to 1 % of the span)."""
    return abs(float(np.max(e.field) + np.min(e.field))) <= 0.01 * float(np.ptp(e.field))
