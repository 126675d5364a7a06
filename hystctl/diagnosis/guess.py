"""The base model's first guess from the data: starting values and bounds.

:func:`initial_guess` reads the starting values and bounds of the base
coordinates (:data:`~hystctl.diagnosis.coordinates.BASE_NAMES`, and the
magnetoelastic coupling where there is strain) off the file with the largest
field excursion (:func:`widest_file`), for any material and any scale.  Moved
out of :mod:`hystctl.diagnosis.catalogue`, which still re-exports both.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hystctl.diagnosis.coordinates import HELD_FIELD, STRAIN_NAME, Bounds
from hystctl.measurements import Experiment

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
    chi_hi = max(_high_field_slope(h, m, hmax), 1e-3 * mmax / hmax)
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
    strain = _strain_guess(experiments)
    if strain is not None:
        guess[STRAIN_NAME] = strain
    return guess


def _high_field_slope(h: np.ndarray, m: np.ndarray, hmax: float) -> float:
    """Slope dM/dH of the top 15 % of |H| (each tip's own, their median, when both tips
    have one); 0 when the top holds too few distinct fields."""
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
    return chi_hi


def _strain_guess(experiments: Sequence[Experiment]) -> Bounds | None:
    """The magnetostriction coefficient's start and bounds from the files with strain;
    None when none has it."""
    strains = [(x.magnetization, x.strain) for x in experiments if x.strain is not None]
    if not strains:
        return None
    mm = np.concatenate([a for a, _ in strains])
    ss = np.concatenate([b for _, b in strains])
    zeta = float(np.sum(ss * mm**2) / max(np.sum(mm**4), 1e-300))
    zeta = abs(zeta) if zeta != 0 else 1e-15
    return Bounds(zeta, zeta / 100.0, zeta * 100.0)
