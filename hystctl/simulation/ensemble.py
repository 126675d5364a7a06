"""Ensembles of a closed-loop run whose peak is not a converged number.

A run whose halved-step change exceeds the convergence threshold is a
marginal, tone-locked oscillation: its peak moves with the control step, the
round-off of the machine and the phase of the sensor tone, so one run is one
sample of a distribution.  Such a case is run as an ensemble instead:

* member i (i = 0 .. n-1) has the sensor-tone phase phi_0 + 2 pi i / n (phi_0:
  the configured phase), and for i > 0 the plant starts from a round-off-level
  perturbation of rest, (y, y') = eps (R z_1, R w_n z_2) with R the reference's
  largest |r|, w_n the plant's natural frequency and z ~ N(0, 1) drawn from
  numpy's default generator seeded with (seed, i), so members are reproducible;
  member 0 is the run itself;
* every member runs at each of the given control rates (the control rate and
  twice it).

The ensemble gives the median, min and max of the members' milling peaks, and
a verdict only when every member agrees: ``pass`` (all within the tolerance),
``fail`` (none; an unstable member fails), otherwise ``undetermined``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Verdict of an ensemble (or of a single run) against the milling tolerance.
PASS, FAIL, UNDETERMINED, UNSTABLE = "pass", "fail", "undetermined", "unstable"


@dataclass(frozen=True)
class MemberSetup:
    """How one ensemble member differs from the run itself.

    Attributes
    ----------
    index : int
        Member number; 0 is the unperturbed run [-].
    tone_phase : float
        Phase of the sensor tone at t = 0 [rad].
    initial_state : ndarray
        Plant state (y [m], y' [m/s]) at t = 0 [SI].
    """

    index: int
    tone_phase: float
    initial_state: np.ndarray


def member_setups(n: int, base_phase: float, relative: float, seed: int,
                  magnitude: float, natural_frequency: float) -> list[MemberSetup]:
    """The n members' tone phases and initial states (module docstring).

    Parameters
    ----------
    n : int
        Members per control rate [-].
    base_phase : float
        The configured tone phase phi_0 [rad].
    relative : float
        eps, the relative size of the initial-state perturbation [1].
    seed : int
        Seed of the perturbations (the config's seed) [-].
    magnitude : float
        Scale of y, the reference's largest |r| [m].
    natural_frequency : float
        Scale of y' / y, the plant's natural frequency [rad/s].
    """
    setups = []
    for i in range(n):
        phase = math.remainder(base_phase + 2.0 * math.pi * i / n, 2.0 * math.pi)
        if i == 0:
            x0 = np.zeros(2)
            phase = base_phase
        else:
            z = np.random.default_rng([int(seed), i]).standard_normal(2)
            x0 = relative * magnitude * np.array([z[0], natural_frequency * z[1]])
        setups.append(MemberSetup(i, float(phase), x0))
    return setups


@dataclass(frozen=True)
class Ensemble:
    """The members of one ensemble, one entry per (control rate, member).

    Attributes
    ----------
    control_rate : ndarray
        Rate of each member [Hz].
    member : ndarray
        Member number (its tone phase and initial state, :class:`MemberSetup`) [-].
    tone_phase : ndarray
        Tone phase [rad].
    initial_y : ndarray
        Initial plant displacement [m].
    initial_velocity : ndarray
        Initial plant velocity [m/s].
    max_error_um : ndarray
        Milling peak (windowed metric); NaN for an unstable member [um].
    rms_error_um : ndarray
        Milling RMS [um].
    hold_max_error_um : ndarray
        Peak |r - y| during the hold [um].
    meets_tolerance : ndarray
        Stable and within the tolerance [-].
    unstable : ndarray
        Diverged [-].
    tolerance_um : float
        The milling tolerance [um].
    relative_perturbation : float
        eps of the initial-state perturbation [1].
    seed : int
        Seed of the perturbations [-].
    note : str
        Rates that could not be run, with the reason; empty when all ran [-].
    """

    control_rate: np.ndarray
    member: np.ndarray
    tone_phase: np.ndarray
    initial_y: np.ndarray
    initial_velocity: np.ndarray
    max_error_um: np.ndarray
    rms_error_um: np.ndarray
    hold_max_error_um: np.ndarray
    meets_tolerance: np.ndarray
    unstable: np.ndarray
    tolerance_um: float
    relative_perturbation: float
    seed: int
    note: str = ""

    @property
    def n(self) -> int:
        """Number of members run, over all rates [-]."""
        return int(self.max_error_um.size)

    def stats(self, rate: float | None = None, column: str = "max_error_um"
              ) -> dict[str, float | int]:
        """Median, min, max of the stable members' ``column`` [um], n, unstable count.

        ``column``: ``max_error_um`` (the peak, default), ``rms_error_um`` or
        ``hold_max_error_um``; over all rates unless ``rate`` is given.
        """
        sel = np.ones(self.n, bool) if rate is None else self.control_rate == rate
        peaks = getattr(self, column)[sel]
        ok = peaks[np.isfinite(peaks)]
        if ok.size == 0:
            return {"median": math.nan, "min": math.nan, "max": math.nan,
                    "n": int(peaks.size), "unstable": int(np.sum(self.unstable[sel]))}
        return {"median": float(np.median(ok)), "min": float(ok.min()), "max": float(ok.max()),
                "n": int(peaks.size), "unstable": int(np.sum(self.unstable[sel]))}

    @property
    def verdict(self) -> str:
        """``pass`` / ``fail`` when every member agrees, else ``undetermined``.

        An ensemble with a rate that could not run (``note``) is ``undetermined``.
        """
        if self.n == 0 or self.note:
            return UNDETERMINED
        if bool(np.all(self.meets_tolerance)):
            return PASS
        if not bool(np.any(self.meets_tolerance)):
            return FAIL
        return UNDETERMINED

    def summary(self) -> dict[str, object]:
        """JSON form: ``ensemble_max_error_um`` {median, min, max, n}, per rate, verdict."""
        rates = sorted({float(r) for r in self.control_rate})
        return {"ensemble_max_error_um": self.stats(),
                "ensemble_rms_error_um": self.stats(column="rms_error_um"),
                "ensemble_hold_max_error_um": self.stats(column="hold_max_error_um"),
                "ensemble_by_rate": {f"{r:g}": self.stats(r) for r in rates},
                "ensemble_verdict": self.verdict,
                "ensemble_members_passing": int(np.sum(self.meets_tolerance)),
                "ensemble_relative_perturbation": self.relative_perturbation,
                "ensemble_seed": self.seed, "ensemble_note": self.note}


def single_verdict(meets_tolerance: bool, unstable: bool) -> str:
    """Verdict of one run: ``pass``, ``fail`` or ``unstable``."""
    if unstable:
        return UNSTABLE
    return PASS if meets_tolerance else FAIL
