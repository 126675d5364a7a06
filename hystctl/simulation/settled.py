"""The settled (periodic steady-state) error of the milling phase.

The windowed metric of :func:`hystctl.simulation.closed_loop.milling_metrics`
is the peak over the milling phase after its first period, to ``end_time``
(2-4 s by default).  The slowest closed-loop poles (the 1 Hz W_r mode, time
constant of a few seconds) have not decayed by then, so that window still
holds part of the start-up transient.  The settled metric is the peak of one
milling period once the run has reached its periodic steady state: the stroke
(1 Hz) and the sensor tone (60 Hz) repeat every stroke period, so the forced
response does too once the transient has gone.

It is found by running the milling phase long enough: per-period peaks
p_1, p_2, ... (period k spans [milling_start + (k-1) P, milling_start + k P))
up to a cap of N periods.  The run counts as settled when the peaks from some
period k to the cap all agree within ``tolerance`` (max - min <= tolerance x
max) and that settled tail is at least ``window`` periods long; ``periods`` is
the first such k, so it says how long the milling phase had to be extended.
The relays of (14) and the inverse's field step make the steady state periodic
only up to a jitter of a few per cent from period to period, so the settled
peak is the largest over the settled tail and the RMS is over that tail.
Requiring the whole tail to agree, not one pair or a short run of periods,
keeps an intermittent (chaotic, tone-locked) oscillation whose peaks happen to
repeat for a few periods from being called settled.  A run that never does (or
too small a cap) is reported as not settled, with the peak and RMS of its last
``window`` periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.simulation.reference import ReferenceTrajectory


@dataclass(frozen=True)
class SettledMetrics:
    """Peak and RMS of one milling period at the periodic steady state.

    Attributes
    ----------
    max_error_um : float
        Peak |r - y| over the settled tail (the last ``window`` periods if not
        settled); NaN for an unstable run [um].
    rms_error_um : float
        RMS of r - y over the same periods [um].
    settled : bool
        The per-period peaks agree within ``tolerance`` from period ``periods`` to the
        cap, over at least ``window`` periods [-].
    periods : int
        First period of the settled tail, i.e. how many milling periods it took to
        settle (the number simulated when not settled) [-].
    max_periods : int
        The cap on the milling periods [-].
    tolerance : float
        Largest relative spread (max - min) / max of the settled tail's peaks [1].
    window : int
        Fewest periods the settled tail must span [-].
    meets_tolerance : bool
        Settled, stable and ``max_error_um`` <= the milling tolerance [-].
    period_max_error_um : ndarray
        Peak |r - y| of every complete milling period simulated [um].
    """

    max_error_um: float
    rms_error_um: float
    settled: bool
    periods: int
    max_periods: int
    tolerance: float
    window: int
    meets_tolerance: bool
    period_max_error_um: np.ndarray

    def scalars(self) -> dict[str, float | int | bool]:
        """Every field but the per-period array (for attributes and JSON)."""
        return {"max_error_um": self.max_error_um, "rms_error_um": self.rms_error_um,
                "settled": self.settled, "periods": self.periods,
                "max_periods": self.max_periods, "tolerance": self.tolerance,
                "window": self.window, "meets_tolerance": self.meets_tolerance}


def period_peaks(t: np.ndarray, e: np.ndarray, reference: ReferenceTrajectory
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Peak |e| and RMS of e [um] of each complete milling period in ``t``."""
    rel = (np.asarray(t, dtype=float) - reference.milling_start) / reference.period
    # round-off guard: a sample at exactly k periods belongs to period k + 1
    index = np.floor(rel + 1e-9).astype(np.int64)
    complete = int(np.floor(rel[-1] + 1e-9)) if t.size else 0
    peaks, rms = [], []
    for k in range(complete):
        sel = index == k
        if not np.any(sel):
            break
        peaks.append(float(np.max(np.abs(e[sel]))) * 1e6)
        rms.append(float(np.sqrt(np.mean(e[sel] ** 2))) * 1e6)
    return np.array(peaks), np.array(rms)


def settle(t: np.ndarray, e: np.ndarray, reference: ReferenceTrajectory, *,
           tolerance: float, window: int, max_periods: int, milling_tolerance_um: float,
           unstable: bool) -> SettledMetrics:
    """The settled metrics of a run over ``max_periods`` milling periods (module docstring).

    Parameters
    ----------
    t, e : ndarray
        Sample times [s] and tracking error r - y [m] of the long run.
    reference : ReferenceTrajectory
        Its reference (milling start and period).
    tolerance : float
        Relative agreement of the settled tail's per-period peaks [1].
    window : int
        Fewest periods in the settled tail (>= 2) [-].
    max_periods : int
        The cap the run was simulated to [-].
    milling_tolerance_um : float
        The milling tolerance the settled peak is judged against [um].
    unstable : bool
        The long run diverged (nothing settles then) [-].
    """
    peaks, rms = period_peaks(t, e, reference)
    if unstable or peaks.size == 0:
        return SettledMetrics(math.nan, math.nan, False, int(peaks.size), int(max_periods),
                              float(tolerance), int(window), False, peaks)
    # the first period holds the hold-to-stroke switch: never part of the steady state
    first = peaks.size - 1
    lo = hi = peaks[-1]
    for k in range(peaks.size - 2, 0, -1):  # grow the tail backwards from the cap
        lo, hi = min(lo, peaks[k]), max(hi, peaks[k])
        if hi - lo > tolerance * hi:
            break
        first = k
    settled = peaks.size - first >= window
    tail = slice(first if settled else max(peaks.size - window, 0), peaks.size)
    peak = float(np.max(peaks[tail]))
    tail_rms = float(np.sqrt(np.mean(rms[tail] ** 2)))  # equal-length periods
    return SettledMetrics(peak, tail_rms, bool(settled),
                          int(first + 1) if settled else int(peaks.size), int(max_periods),
                          float(tolerance), int(window),
                          bool(settled and peak <= milling_tolerance_um), peaks)
