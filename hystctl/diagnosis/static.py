"""Static-base validation: parametric HEM against the nonparametric relay density.

Which static (rate-independent) base should the diagnosis test its causes
against?  The one that predicts loops it was not fitted to.  For every
quasi-static loop of a set, :func:`static_validation` fits, on the *other*
loops,

* the parametric base: the homogenized energy model with normal coercive and
  interaction densities (:func:`hystctl.diagnosis.catalogue.build_model` with
  cause ``"none"``), by :func:`hystctl.fitting.fit_model` from a few starts
  scaled from the data (:func:`parametric_starts`), the best refitted from its
  own solution while that still lowers the cost (residuals in units of the
  pooled M range, as in every hystctl fit, so large loops weigh most); and
* the nonparametric base: free relay weights on the data's grid by NNLS with a
  smoothness penalty (:func:`hystctl.diagnosis.density.fit_density`); its
  penalty is chosen by cross-validation among the *training* loops only, so
  the held-out loop steers nothing,

predicts the held-out loop and scores the RMSE of M in % of that loop's own M
range (every loop counts alike, small loops included).  A held-out loop whose
amplitude lies within the training loops' amplitude range is an interpolation
("inside"); the smallest and the largest loop are extrapolations, reported but
kept apart: a static model is judged on what the measured loops can identify.
Both models are also fitted to all the loops (training errors).

Which loops.  A static model describes rate-independent loops, so only those
enter: untimed files (quasi-static by the data format), else the periodic
files at the set's lowest drive frequency.  Faster drives carry dynamic loss
and files with holds carry creep and relaxation: both are what the diagnosis
tests *against* the static base, so fitting them here would let the base
absorb them.  The amplitude of a loop is half its peak-to-peak field.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from dataclasses import field as dataclass_field

import numpy as np

from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    DIAGNOSIS_QUADRATURE,
    NONE,
    Bounds,
    build_model,
    dwell_segments,
    initial_guess,
)
from hystctl.diagnosis.density import (
    DensityFit,
    DensitySettings,
    fit_density,
    is_cyclic,
    predict_loop,
    rmse_percent,
)
from hystctl.errors import DiagnosisError, FitError, HystctlError
from hystctl.fitting import FitParameter, FitResult, fit_model, predict
from hystctl.measurements import Experiment
from hystctl.models.parameters import QuadratureSettings

PARAMETRIC = "parametric"
NONPARAMETRIC = "nonparametric"

#: Amplitudes within this relative distance count as one amplitude [1].
AMPLITUDE_TIE = 1e-6

#: The nonparametric base is preferred only when its median inside-range held-out
#: error is below (1 - this) times the parametric one [1]: with hundreds of free
#: weights it must be materially better, and a near tie (round-off) keeps the
#: parametric base instead of flipping between the two.
PREFERENCE_MARGIN = 0.1


@dataclass(frozen=True, eq=False)
class LoopValidation:
    """One quasi-static loop: training fit and leave-one-loop-out prediction.

    Attributes
    ----------
    name : str
        Experiment name [-].
    amplitude : float
        Half the loop's peak-to-peak field [A/m].
    inside : bool
        True where the amplitude lies within the range of the other loops'
        amplitudes (an interpolation), False for the smallest and largest
        loop (an extrapolation) [-].
    parametric_fit, nonparametric_fit : float
        RMSE of M of the fit to all loops, % of this loop's M range [%].
    parametric_heldout, nonparametric_heldout : float
        RMSE of M of the prediction of this loop by the fit to the others [%].
    field, magnetization : ndarray
        The loop's data: H [A/m] and M [A/m].
    parametric_prediction, nonparametric_prediction : ndarray
        The held-out predictions of M along this loop [A/m].
    """

    name: str
    amplitude: float
    inside: bool
    parametric_fit: float
    nonparametric_fit: float
    parametric_heldout: float
    nonparametric_heldout: float
    field: np.ndarray = dataclass_field(repr=False)
    magnetization: np.ndarray = dataclass_field(repr=False)
    parametric_prediction: np.ndarray = dataclass_field(repr=False)
    nonparametric_prediction: np.ndarray = dataclass_field(repr=False)

    def heldout(self, base: str) -> float:
        """Held-out error of ``base`` (``"parametric"`` or ``"nonparametric"``) [%]."""
        return self.parametric_heldout if base == PARAMETRIC else self.nonparametric_heldout


@dataclass(frozen=True, eq=False)
class StaticValidation:
    """Result of :func:`static_validation`.

    Attributes
    ----------
    loops : tuple of LoopValidation
        The quasi-static loops, sorted by name [-].
    excluded : tuple of (str, str)
        Files left out and why [-].
    selection : str
        Which loops were taken (untimed, or periodic at the lowest frequency) [-].
    parametric_values : dict
        Parametric base fitted to all loops (diagnosis coordinates) [SI].
    density : DensityFit
        Nonparametric base fitted to all loops [SI].
    seconds : float
        Wall time of the whole validation [s].
    """

    loops: tuple[LoopValidation, ...]
    excluded: tuple[tuple[str, str], ...]
    selection: str
    parametric_values: dict[str, float]
    density: DensityFit = dataclass_field(repr=False)
    seconds: float

    @property
    def inside(self) -> tuple[LoopValidation, ...]:
        """The loops held out from inside the fitted amplitude range [-]."""
        return tuple(r for r in self.loops if r.inside)

    def median_inside(self, base: str) -> float:
        """Median inside-range held-out error of ``base`` [% of each loop's range]."""
        return float(np.median([r.heldout(base) for r in self.inside]))

    def max_inside(self, base: str) -> float:
        """Largest inside-range held-out error of ``base`` [% of each loop's range]."""
        return float(max(r.heldout(base) for r in self.inside))

    @property
    def better_base(self) -> str:
        """``"nonparametric"`` where its median inside-range held-out error is below
        (1 - :data:`PREFERENCE_MARGIN`) times the parametric one, else ``"parametric"``."""
        npar, par = self.median_inside(NONPARAMETRIC), self.median_inside(PARAMETRIC)
        return NONPARAMETRIC if npar < (1.0 - PREFERENCE_MARGIN) * par else PARAMETRIC

    def summary(self) -> dict:
        """JSON-ready summary: the per-loop table and the inside-range statistics."""
        rows = [{k: getattr(r, k) for k in ("name", "amplitude", "inside", "parametric_fit",
                                             "nonparametric_fit", "parametric_heldout",
                                             "nonparametric_heldout")} for r in self.loops]
        return {
            "selection": self.selection,
            "excluded": [list(x) for x in self.excluded],
            "loops": rows,
            "median_inside": {b: self.median_inside(b) for b in (PARAMETRIC, NONPARAMETRIC)},
            "max_inside": {b: self.max_inside(b) for b in (PARAMETRIC, NONPARAMETRIC)},
            "better_base": self.better_base,
            "penalty": self.density.penalty,
            "seconds": self.seconds,
        }


def amplitude(experiment: Experiment) -> float:
    """Half the peak-to-peak field of a loop [A/m]."""
    return 0.5 * float(np.ptp(experiment.field))


def quasi_static_loops(experiments: Sequence[Experiment]
                       ) -> tuple[list[Experiment], list[tuple[str, str]], str]:
    """The rate-independent loops of a set (module docstring), sorted by name.

    Returns (loops, [(name, why left out)], a one-line description of the selection).
    """
    loops, excluded = _without_holds(experiments)
    if any(e.time is None for e in loops):
        excluded += [(e.name, "timed, in a set with untimed (quasi-static) loops")
                     for e in loops if e.time is not None]
        return [e for e in loops if e.time is None], excluded, "untimed loops"
    freqs = [e.frequency for e in loops if e.frequency is not None and e.frequency > 0]
    low = min(freqs) if freqs else math.inf
    keep = _at_lowest_frequency(loops, low, excluded)
    return keep, excluded, (f"periodic loops at the lowest drive frequency, {low:g} Hz"
                            if freqs else "no untimed or periodic loops")


def _without_holds(experiments: Sequence[Experiment]
                   ) -> tuple[list[Experiment], list[tuple[str, str]]]:
    """The experiments that hold no field, sorted by name, and (name, why) of the others."""
    loops, excluded = [], []
    for e in sorted(experiments, key=lambda x: x.name):
        if dwell_segments(e):
            excluded.append((e.name, "holds the field (creep and relaxation are not static)"))
        else:
            loops.append(e)
    return loops, excluded


def _at_lowest_frequency(loops: Sequence[Experiment], low: float,
                         excluded: list[tuple[str, str]]) -> list[Experiment]:
    """The loops driven at ``low`` [Hz]; (name, why) of each other one goes to
    ``excluded``."""
    keep = []
    for e in loops:
        if e.frequency is not None and math.isclose(e.frequency, low, rel_tol=1e-9):
            keep.append(e)
        elif e.frequency is None or e.frequency <= 0:
            excluded.append((e.name, "timed, without a drive frequency (frequency_Hz)"))
        else:
            excluded.append((e.name, f"driven at {e.frequency:g} Hz, above the lowest "
                                     f"frequency {low:g} Hz"))
    return keep


def distinct_amplitudes(loops: Sequence[Experiment]) -> list[float]:
    """The loops' amplitudes with ties (:data:`AMPLITUDE_TIE`) merged, ascending [A/m]."""
    out: list[float] = []
    for a in sorted(amplitude(e) for e in loops):
        if not out or a > out[-1] * (1.0 + AMPLITUDE_TIE):
            out.append(a)
    return out


def is_inside(held: Experiment, train: Sequence[Experiment]) -> bool:
    """Does ``held``'s amplitude lie within the training loops' amplitude range?"""
    a = [amplitude(e) for e in train]
    x = amplitude(held)
    return min(a) * (1.0 - AMPLITUDE_TIE) <= x <= max(a) * (1.0 + AMPLITUDE_TIE)




def parametric_starts(guess: dict[str, Bounds]) -> list[dict[str, float]]:
    """Starts of the parametric fit, all scaled from the data's own initial guess.

    The relay fit has local minima: a loop's coercivity can come from the mean
    coercive field or from a wide, truncated coercive density, and its steepness
    from either width.  So besides the guess (the switching spread split evenly
    between the two widths), one start puts the spread into a wide coercive
    density around a small mean, one into the interaction density around a
    narrow coercive one.
    """
    hc = guess["coercive_field_mean"].initial
    spread = math.hypot(guess["coercive_width"].initial, guess["interaction_width"].initial)
    wide = max(hc, math.sqrt(0.9) * spread)
    return [
        {},
        {"coercive_field_mean": 0.1 * hc, "coercive_width": wide,
         "interaction_width": math.sqrt(0.1) * spread},
        {"coercive_field_mean": hc, "coercive_width": 0.3 * hc, "interaction_width": spread},
    ]


def _parameters(guess: dict[str, Bounds], start: dict[str, float]) -> list[FitParameter]:
    out = []
    for name in BASE_NAMES:
        b = guess[name]
        x = start.get(name, b.initial)
        lo, hi = min(b.lower, x / 10.0), max(b.upper, x * 10.0)
        out.append(FitParameter(name, float(np.clip(x, lo, hi)), lo, hi, log=True))
    return out


def fit_parametric(train: Sequence[Experiment], quadrature: QuadratureSettings,
                   max_nfev: int, restarts: int = 2) -> FitResult:
    """The parametric base fitted to ``train`` on M (module docstring).

    Every start of :func:`parametric_starts` is fitted; the lowest cost wins (the
    earlier start on a tie), then it is restarted from its own solution while a
    restart lowers the cost by more than 0.1 % (the relay staircase stops least
    squares early on flat steps).  Raises FitError if no start converges.
    """
    guess = initial_guess(train)

    def build(v):
        return build_model(NONE, v, quadrature)

    def run(params):
        return fit_model(build, params, train, use_strain=False, max_nfev=max_nfev,
                         lattice=None)

    best, errors = None, []
    for start in parametric_starts(guess):
        try:
            res = run(_parameters(guess, start))
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if best is None or res.cost < best.cost * (1.0 - 1e-9):
            best = res
    if best is None:
        raise FitError(f"the parametric static base could not be fitted: {errors[0]}")
    for _ in range(restarts):
        try:
            new = run([replace(p, initial=float(np.clip(best.values[p.name], p.lower, p.upper)))
                       for p in best.parameters])
        except HystctlError:
            break
        improved = new.cost < best.cost * (1.0 - 1e-3)
        if new.cost < best.cost * (1.0 - 1e-9):
            best = new
        if not improved:
            break
    return best


def _predict_parametric(fit: FitResult, loop: Experiment) -> np.ndarray:
    return predict(fit.model(), loop)[0]


def _predict_density(fit: DensityFit, loop: Experiment, settings: DensitySettings) -> np.ndarray:
    return predict_loop(fit.weights, loop, is_cyclic(loop, settings.history))


def static_validation(
    experiments: Sequence[Experiment],
    quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE,
    density_settings: DensitySettings | None = None,
    max_nfev: int = 300,
) -> StaticValidation:
    """Leave-one-loop-out validation of the parametric and nonparametric static bases.

    Parameters
    ----------
    experiments : sequence of Experiment
        The data set; its quasi-static loops are used (:func:`quasi_static_loops`).
    quadrature : QuadratureSettings
        Relay grid of the parametric base (the diagnosis grid by default).
    density_settings : DensitySettings or None
        Grid and penalties of the nonparametric base; :func:`fit_density`'s
        defaults if None.
    max_nfev : int
        Most residual evaluations of each parametric least-squares run [-].

    Raises
    ------
    DiagnosisError
        Fewer than three quasi-static loops of distinct amplitude: with two, every
        held-out loop is an extrapolation and the nonparametric fit on one loop
        has no loop left to choose its penalty.
    FitError
        The parametric base cannot be fitted from any start.
    """
    t0 = _time.perf_counter()
    settings = density_settings or DensitySettings()
    loops, excluded, selection = quasi_static_loops(experiments)
    amps = distinct_amplitudes(loops)
    if len(amps) < 3:
        raise DiagnosisError(
            f"static validation needs at least 3 quasi-static loops of distinct amplitude "
            f"({selection}: {len(loops)} loop(s), {len(amps)} amplitude(s)); measure loops "
            "at three or more field amplitudes")
    par_all = fit_parametric(loops, quadrature, max_nfev)
    den_all = fit_density(loops, settings)
    rows = []
    for k, held in enumerate(loops):
        train = loops[:k] + loops[k + 1:]
        m_par = _predict_parametric(fit_parametric(train, quadrature, max_nfev), held)
        m_den = _predict_density(fit_density(train, settings), held, settings)
        rows.append(LoopValidation(
            held.name, amplitude(held), is_inside(held, train),
            rmse_percent(_predict_parametric(par_all, held), held.magnetization),
            den_all.fit_error[held.name],
            rmse_percent(m_par, held.magnetization), rmse_percent(m_den, held.magnetization),
            held.field, held.magnetization, m_par, m_den))
    return StaticValidation(tuple(rows), tuple(excluded), selection, par_all.all_values,
                            den_all, _time.perf_counter() - t0)
