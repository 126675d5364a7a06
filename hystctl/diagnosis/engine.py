"""Diagnose model discrepancy: fit the base model, name the cause, measure the gain.

Procedure (:func:`diagnose`):

1. Check the data set (one material, two or more files, enough samples).
2. Hold out whole conditions (files): by default the highest-frequency drive
   (rate effects grow with frequency, so it is the hardest extrapolation), plus,
   with four or more other periodic files, the smallest-amplitude loop (static
   density effects), plus, with two or more dwell files, one dwell (creep);
   without time stamps, the smallest-amplitude loop (fit the large loops,
   predict the small one); ``holdout`` patterns override.
3. Fit the quasi-static HEM (14) (normal densities (9), (11), lambda = zeta M^2)
   on the training files: the M parameters on M alone with
   :func:`hystctl.fitting.fit_model` (3 starts, restarts), then zeta by linear
   least squares of the strain on the model's M.
4. For every catalogued cause: untestable (with the reason) if the data lack
   what it needs; else compute its fingerprint on the base residuals; a cause
   is *nominated* when the fingerprint exceeds ``nominate_z`` (``nominate_z_generic``
   for the generic fingerprints); each nominated
   extension is refitted on the training files (a failed fit is recorded as
   ``failed``).
5. A cause is accepted only when all of these hold: the held-out RMSE improves
   by at least ``min_gain`` and the paired improvement of squared residuals is
   ``holdout_z`` standard errors above zero (n_eff-corrected: well above the
   noise floor); the BIC with effective sample size n_eff = n (1-rho)/(1+rho)
   drops by ``bic_margin``; its fingerprint on the extended residuals is gone
   (:func:`fingerprint_gone`: below half, or below ``fingerprint_floor`` when it
   started above it); the fitted parameter is physically plausible (not at a
   bound, :func:`implausible`).  Data whose noise cannot be measured (the
   *misfit-dominated* regime, ``DiagnosisSettings.misfit_rho``) refit every
   testable cause and replace the z and BIC-margin gates by a material held-out
   gain on every held-out file.  If any is accepted, the base is refitted from
   each accepted extension's solution; a lower base cost means the base fit was
   stuck, and the diagnosis is redone from that start (once).  Of the accepted
   causes the one removing the most *specific* nominated fingerprints wins (so
   thermal relaxation, which removes the dwell creep, beats rate dependence,
   which cannot), then the lowest held-out RMSE; if none, the answer is ``none``.

Residuals are compared in the fit's scaled units: M residuals divided by the
data set's M range and strain residuals by its strain range (each channel
weighs the same).

Verdicts do not depend on the machine (tests/test_verdict_stability_diag.py):
the files are sorted by name first (:func:`canonical_order`), so the order they
are given in changes no sum and no tie-break; every fit runs on the evaluation
lattice of :func:`hystctl.fitting.fit_model`, so round-off (a 1e-12 change of the
data, another BLAS kernel or thread count) does not steer the relay-staircase fit
elsewhere; fits from several starts tie unless their costs differ by more than
:data:`COST_TIE` (:func:`lower_cost`; the earlier start keeps a tie); the largest
field excursion is chosen with a tolerance (:func:`~hystctl.diagnosis.catalogue.widest_file`);
and an extension that nests the base model is refitted from the base solution when
its own starts end no better than the base (:func:`_fit_extension`), so a
refit is never worse than the model it extends.
"""

from __future__ import annotations

import fnmatch
import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath

import numpy as np

from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CATALOGUE,
    CAUSES,
    NONE,
    STRAIN_NAME,
    Bounds,
    Fingerprint,
    Signals,
    build_model,
    dwell_segments,
    global_lognormal_starts,
    initial_guess,
    lognormal_starts,
    refit_failure,
    signals,
    static_structure,
)
from hystctl.diagnosis.statistics import (
    DIFFERENCE_RHO_CLIP,
    bic,
    difference_noise,
    effective_size,
    improvement_z,
)
from hystctl.errors import ConfigError, DiagnosisError, FitError, HystctlError
from hystctl.fitting import FitParameter, fit_model
from hystctl.measurements import Experiment
from hystctl.models.parameters import QuadratureSettings

MIN_SAMPLES_PER_FILE = 20

#: Fingerprints that any better-fitting loop reduces; they nominate a cause but do
#: not tell confusable causes apart.
GENERIC_FINGERPRINTS = frozenset({"lognormal_coercivity", "sensor_offset"})
MIN_TRAINING_SAMPLES = 200

#: Relative cost difference below which two fits tie (:func:`lower_cost`) [1].
COST_TIE = 1e-9


@dataclass(frozen=True)
class DiagnosisSettings:
    """Settings of ``hystctl diagnose`` (config section ``diagnose``).

    Attributes
    ----------
    holdout : list of str
        Glob patterns of held-out files (matched against file name, stem and
        experiment name; a pattern with a '/' against the end of the file's path,
        part by part); empty for the default rule [-].
    causes : list of str
        Causes to test, from the catalogue [-].
    quadrature_points : int
        Relays per density axis of the diagnosis fits (multiple of 8) [-].
    nominate_z : float
        Fingerprint above which a cause is nominated and refitted [1]; only a
        refit, the held-out gates decide.  Below 3 because correlated (AR(1)) noise
        shrinks n_eff and with it a moderate effect's fingerprint (docs/diagnosis.md).
    nominate_z_generic : float
        The same for the generic fingerprints (:data:`GENERIC_FINGERPRINTS`: static
        structure, mean residual) [1].  They respond to any misfit of the base loop,
        including a base fit stuck in a poor minimum, so they keep a higher bar
        (docs/diagnosis.md).
    fingerprint_floor : float
        A fingerprint below this after the refit counts as gone [1].
    holdout_z : float
        Required z of the paired held-out improvement [1].
    min_gain : float
        Required relative reduction of the held-out RMSE, a small floor [1]; the
        noise-floor test is ``holdout_z`` (the MSE reduction in units of the
        sampling error of the held-out MSE, n_eff-corrected, per channel changed).
    bic_margin : float
        Required BIC drop (effective sample size) on the training files [1].
    fingerprint_fraction : float
        The fingerprint must fall below this fraction of its base value (or below
        ``fingerprint_floor`` when it started above it; :func:`fingerprint_gone`)
        once the extension is fitted [1].
    max_nfev : int
        Evaluation budget of each least-squares fit [-].
    base_starts : int
        Starting points of the base fit, 1 to 3 (see :func:`base_starts`) [-].
    restarts : int
        Most restarts of the best fit from its own solution (base and every
        extension alike), while each lowers the cost by more than 0.1 %.  The relay
        staircase makes least squares stop early on flat steps; a restart resets
        the trust region.  The thermal refit, the most expensive, gets at most one [-].
    lognormal_log_spreads : list of float
        Extra starts of the lognormal refit (besides the moment-matched one): b of
        (10) at the fitted normal's mean coercive field [1].  They span 0.3-1.1 so
        that wide lognormal densities are not refitted in a local minimum at a small
        b (docs/diagnosis.md).
    misfit_rho : float
        The *misfit-dominated* regime holds when the noise's lag-1 coefficient from
        the residual's differences (:func:`~hystctl.diagnosis.statistics.difference_noise`)
        reaches this clip (the residual is smooth even from one sample to the next,
        so no noise floor can be measured) [1] ...
    misfit_ratio : float
        ... and the base model's held-out M residual is at least this many times that
        (upper-bound) noise estimate [1]: 1.5 means more than 55 % of its variance is
        misfit even if the noise were as large as its upper bound.  Then every
        n_eff-based test is void (n_eff falls to a few samples per loop), so every
        testable cause is refitted and one is accepted on a *material* held-out gain
        instead: ...
    misfit_gain : float
        ... at least this relative held-out RMSE gain, with every held-out file
        improved, the BIC not worse, the fingerprint gate and a plausible parameter
        [1].  The default is several times the largest held-out gain of any nominated
        candidate on the null sets of the sweep (docs/diagnosis.md).
    """

    holdout: list[str] = field(default_factory=list)
    causes: list[str] = field(default_factory=lambda: list(CAUSES))
    quadrature_points: int = 64
    nominate_z: float = 2.0
    nominate_z_generic: float = 3.0
    fingerprint_floor: float = 4.0
    holdout_z: float = 3.0
    min_gain: float = 0.02
    bic_margin: float = 10.0
    fingerprint_fraction: float = 0.5
    max_nfev: int = 300
    base_starts: int = 3
    restarts: int = 3
    lognormal_log_spreads: list[float] = field(
        default_factory=lambda: [0.3, 0.55, 0.8, 1.1])
    misfit_rho: float = 0.95
    misfit_ratio: float = 1.5
    misfit_gain: float = 0.25

    def __post_init__(self) -> None:
        bad = [c for c in self.causes if c not in CATALOGUE]
        if bad:
            raise ConfigError(
                f"DiagnosisSettings.causes: unknown cause(s) {bad}; use some of {', '.join(CAUSES)}"
            )
        if self.quadrature_points < 8 or self.quadrature_points % 8:
            raise ConfigError(
                f"DiagnosisSettings.quadrature_points = {self.quadrature_points} must be a "
                "multiple of 8, at least 8"
            )
        for name in ("nominate_z", "nominate_z_generic", "fingerprint_floor", "holdout_z",
                     "bic_margin", "max_nfev"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"DiagnosisSettings.{name} must be positive")
        if not 0 <= self.min_gain < 1:
            raise ConfigError("DiagnosisSettings.min_gain must be in [0, 1)")
        if self.restarts < 0:
            raise ConfigError("DiagnosisSettings.restarts must be >= 0")
        if not 1 <= self.base_starts <= 3:
            raise ConfigError("DiagnosisSettings.base_starts must be 1, 2 or 3")
        if not 0 < self.misfit_rho <= DIFFERENCE_RHO_CLIP:
            raise ConfigError(f"DiagnosisSettings.misfit_rho must be in "
                              f"(0, {DIFFERENCE_RHO_CLIP:g}] ({DIFFERENCE_RHO_CLIP:g} is the "
                              "clip of the difference estimator)")
        if not self.misfit_ratio > 1 or not 0 < self.misfit_gain < 1:
            raise ConfigError("DiagnosisSettings: need misfit_ratio > 1 and 0 < misfit_gain < 1")
        if self.lognormal_log_spreads and min(self.lognormal_log_spreads) <= 0:
            raise ConfigError("DiagnosisSettings.lognormal_log_spreads: give positive b "
                              "values, e.g. [0.3, 0.55]")
        if not 0 < self.fingerprint_fraction <= 1:
            raise ConfigError(f"DiagnosisSettings.fingerprint_fraction = "
                              f"{self.fingerprint_fraction!r} must be in (0, 1], e.g. 0.5")

    def nomination_bar(self, cause: str) -> float:
        """Fingerprint above which ``cause`` is nominated (generic ones: the higher bar) [1]."""
        return self.nominate_z_generic if cause in GENERIC_FINGERPRINTS else self.nominate_z

    @property
    def quadrature(self) -> QuadratureSettings:
        n = self.quadrature_points
        return QuadratureSettings(n, n, 8, 4.0)


@dataclass
class ModelFit:
    """A fitted model and its errors.

    Attributes
    ----------
    cause : str
        ``"none"`` for the base model, else the cause [-].
    values : dict
        Fitted values (diagnosis coordinates, SI) [unit of each].
    fit_rmse, holdout_rmse : float
        Scaled RMSE (fraction of the channel range) on training / held-out files [1].
    fit_rmse_M, holdout_rmse_M : float
        RMSE of M on training / held-out files [A/m].
    residuals : dict
        File name -> (M residual [A/m], strain residual [1] or None), data - model.
    nfev : int
        Model evaluations of the fit [-].
    seconds : float
        Wall time of the fit [s].
    """

    cause: str
    values: dict[str, float]
    fit_rmse: float
    holdout_rmse: float
    fit_rmse_M: float
    holdout_rmse_M: float
    residuals: dict[str, tuple[np.ndarray, np.ndarray | None]]
    model_M: dict[str, np.ndarray]
    nfev: int
    seconds: float


@dataclass
class Candidate:
    """One row of the candidate table."""

    cause: str
    status: str  # accepted | rejected | failed | untestable | not nominated
    reason: str
    fingerprint: float | None = None
    fingerprint_after: float | None = None
    holdout_rmse: float | None = None
    criterion: float | None = None  # BIC(extended) - BIC(base), effective sample size
    holdout_z: float | None = None
    gain: float | None = None  # on the channel the extension changes (see gain_channel)
    gain_on: str = "M"
    values: dict[str, float] = field(default_factory=dict)
    fit: ModelFit | None = None
    explains: list[str] = field(default_factory=list)
    train_signals: list | None = field(default=None, repr=False)

    @property
    def accepted(self) -> bool:
        return self.status == "accepted"

    def row(self) -> dict:
        """The JSON row: cause, holdout_rmse, criterion, accepted, status and details."""
        return {
            "cause": self.cause,
            "holdout_rmse": self.holdout_rmse,
            "criterion": self.criterion,
            "accepted": self.accepted,
            "status": self.status,
            "reason": self.reason,
            "fingerprint": self.fingerprint,
            "fingerprint_after": self.fingerprint_after,
            "holdout_z": self.holdout_z,
            "gain": self.gain,
            "gain_on": self.gain_on,
            "explains": list(self.explains),
            "parameters": {k: v for k, v in self.values.items()
                           if k not in BASE_NAMES and k != STRAIN_NAME},
        }


@dataclass
class DiagnosisResult:
    """Outcome of :func:`diagnose`.

    Attributes
    ----------
    cause : str
        Chosen cause or ``"none"`` [-].
    evidence : str
        One sentence a person can read [-].
    holdout : list of str
        Held-out files [-].
    holdout_reason : str
        Why those were held out [-].
    training : list of str
        Training files [-].
    base : ModelFit
    extended : ModelFit
        The chosen model's fit (the base fit when ``cause == "none"``).
    candidates : list of Candidate
    gain : float
        Relative reduction of the held-out RMSE (all channels, as ``base`` and
        ``extended`` report it) by the chosen model, in [0, 1] [1].
    noise_M : float
        Measurement noise of M from the base residuals' sample-to-sample differences
        (:func:`~hystctl.diagnosis.statistics.difference_noise`) [A/m].
    noise_rho_M : float
        Its lag-1 coefficient; at the 0.95 clip the differences are dominated by a
        smooth misfit, and ``noise_M`` is an upper bound [1].
    regime : str
        ``"noise floor"`` (the gates test against the measured noise) or
        ``"misfit-dominated"`` (see ``DiagnosisSettings.misfit_rho``) [-].
    gain_channel : float
        The chosen candidate's gain on the channel its extension changes (the one
        the acceptance gates test; the strain alone for a quartic term) [1].
    fingerprints : dict
        Data for the fingerprint plots [various].
    settings : DiagnosisSettings
    seconds : float
        Wall time [s].
    """

    cause: str
    evidence: str
    holdout: list[str]
    holdout_reason: str
    training: list[str]
    base: ModelFit
    extended: ModelFit
    candidates: list[Candidate]
    gain: float
    gain_channel: float
    noise_M: float
    noise_rho_M: float
    regime: str
    experiments: list[Experiment]
    fingerprints: dict
    settings: DiagnosisSettings
    seconds: float

    def summary(self) -> dict:
        """The ``--json`` object."""
        return {
            "cause": self.cause,
            "candidates": [c.row() for c in self.candidates],
            "base": {"fit_rmse": self.base.fit_rmse, "holdout_rmse": self.base.holdout_rmse,
                     "fit_rmse_M_A_per_m": self.base.fit_rmse_M,
                     "holdout_rmse_M_A_per_m": self.base.holdout_rmse_M},
            "extended": {"fit_rmse": self.extended.fit_rmse,
                         "holdout_rmse": self.extended.holdout_rmse,
                         "fit_rmse_M_A_per_m": self.extended.fit_rmse_M,
                         "holdout_rmse_M_A_per_m": self.extended.holdout_rmse_M},
            "gain": self.gain,
            "gain_channel": self.gain_channel,
            "noise_M_A_per_m": self.noise_M,
            "noise_rho_M": self.noise_rho_M,
            "regime": self.regime,
            "extended_holdout_over_noise": (self.extended.holdout_rmse_M / self.noise_M
                                            if self.noise_M > 0 else None),
            "holdout": self.holdout,
            "holdout_reason": self.holdout_reason,
            "evidence": self.evidence,
            "rmse_units": "fraction of the data set's range of each channel (M, strain)",
            "seconds": self.seconds,
        }


# --------------------------------------------------------------------------------------
def file_label(e: Experiment) -> str:
    """Name of an experiment's file (or its experiment name) [-]."""
    return Path(e.source).name if e.source else e.name


def check_dataset(experiments: Sequence[Experiment]) -> None:
    """One material, two or more files, enough samples; else DiagnosisError."""
    if len(experiments) < 2:
        where = file_label(experiments[0]) if experiments else "the data set"
        raise DiagnosisError(
            f"{where}: a single file leaves nothing to hold out; give two or more files "
            "of one material under different drive conditions"
        )
    materials = {e.material.strip().lower() for e in experiments if e.material.strip()}
    if len(materials) > 1:
        listing = ", ".join(f"{file_label(e)}: {e.material!r}" for e in experiments)
        raise DiagnosisError(
            f"the data set mixes materials ({listing}); diagnose one material at a time"
        )
    unlabelled = [file_label(e) for e in experiments if not e.material.strip()]
    if materials and unlabelled:
        # a file without a material line cannot be shown to be the same material
        raise DiagnosisError(
            f"{', '.join(unlabelled)}: no '# material:' line, but other files name "
            f"{sorted(materials)[0]!r}; add the material line to every file (or to none)"
        )
    for e in experiments:
        if len(e) < MIN_SAMPLES_PER_FILE:
            raise DiagnosisError(
                f"{file_label(e)}: {len(e)} samples are too short to fit; give at least "
                f"{MIN_SAMPLES_PER_FILE} per file"
            )
        if float(np.ptp(e.field)) <= 0:
            raise DiagnosisError(f"{file_label(e)}: the field H is constant; nothing to fit")


def canonical_order(experiments: Sequence[Experiment]) -> list[Experiment]:
    """The files sorted by name (then source path, experiment name) [-].

    Every sum over files, the concatenated residual vector of each fit and each
    tie-break then see one order whatever order the files were given in, so the
    order of the command line or of ``generate`` cannot change a verdict.
    """
    return sorted(experiments, key=lambda e: (file_label(e), e.source or "", e.name))


def _matches(e: Experiment, pattern: str) -> bool:
    # file name, stem, experiment name, or the path as given (a pattern with a folder,
    # e.g. "run2/*.csv", matches the end of the file's path)
    names = {file_label(e), Path(file_label(e)).stem, e.name}
    if any(fnmatch.fnmatch(n, pattern) for n in names):
        return True
    if "/" not in pattern or not e.source:
        return False
    # PurePath.match compares from the right, part by part ('*' never crosses a '/')
    return PurePosixPath(Path(e.source).as_posix()).match(pattern)


def choose_holdout(
    experiments: Sequence[Experiment], patterns: Sequence[str]
) -> tuple[list[int], str]:
    """Indices of the held-out files and the reason."""
    if patterns:
        idx = [i for i, e in enumerate(experiments) if any(_matches(e, p) for p in patterns)]
        if not idx:
            raise DiagnosisError(
                f"--holdout {' '.join(patterns)} matches no file; files are: "
                + ", ".join(file_label(e) for e in experiments)
            )
        if len(idx) == len(experiments):
            raise DiagnosisError(
                f"--holdout {' '.join(patterns)} matches every file; leave some to fit"
            )
        return idx, f"chosen by --holdout {' '.join(patterns)}"
    timed = [i for i, e in enumerate(experiments)
             if e.time is not None and e.frequency is not None and e.frequency > 0]
    freqs = {experiments[i].frequency for i in timed}
    dwells = [i for i, e in enumerate(experiments)
              if e.time is not None and dwell_segments(e)]
    if len(freqs) >= 2:
        fmax = max(freqs)
        top = [i for i in timed if experiments[i].frequency == fmax]
        i = max(top, key=lambda k: float(np.ptp(experiments[k].field)))
        idx, why = [i], (
            f"the highest drive frequency ({fmax:g} Hz): rate effects grow with frequency, "
            "so predicting it from slower drives is the hardest test"
        )
        periodic = [k for k in timed if k != i]
        if len(periodic) >= 4:
            # the smallest-amplitude loop too: static (density) effects show in how the
            # model carries from large loops to small ones, not at a higher frequency
            small = min(periodic, key=lambda k: (float(np.max(np.abs(experiments[k].field))),
                                                 file_label(experiments[k])))
            idx.append(small)
            why += (f"; and the smallest-amplitude loop ({file_label(experiments[small])}):"
                    " static effects show in carrying large loops over to small ones")
        others = [k for k in dwells if k != i]
        if len(others) >= 2:
            # a dwell too, so after-effects are tested on held-out data; one stays in
            # training for the dwell fingerprint
            d = max(others, key=lambda k: file_label(experiments[k]))
            idx.append(d)
            why += (f"; and one of the {len(others)} dwell files "
                    f"({file_label(experiments[d])}): creep must be predicted in a hold "
                    "the fit has not seen")
        return idx, why
    amps = [float(np.ptp(e.field)) for e in experiments]
    i = int(np.argmin(amps))
    return [i], (
        "the smallest-amplitude loop: fit the larger loops and predict the small one "
        "(no set of frequencies to extrapolate in)"
    )


# --------------------------------------------------------------------------------------
class _Scorer:
    """Scaled residuals and RMSEs of a model on the data set."""

    def __init__(self, experiments: Sequence[Experiment]) -> None:
        self.experiments = list(experiments)
        self.m_range = float(np.ptp(np.concatenate([e.magnetization for e in experiments])))
        strains = [e.strain for e in experiments if e.strain is not None]
        self.s_range = float(np.ptp(np.concatenate(strains))) if strains else 0.0

    def scaled(self, sig: Signals) -> list[np.ndarray]:
        parts = [sig.residual / self.m_range]
        e = sig.experiment
        if e.strain is not None and sig.strain_model is not None and self.s_range > 0:
            parts.append((e.strain - sig.strain_model) / self.s_range)
        return parts

    def rmse(self, sigs: Sequence[Signals]) -> tuple[float, float]:
        if not sigs:
            return math.nan, math.nan
        parts = [p for s in sigs for p in self.scaled(s)]
        allr = np.concatenate(parts)
        m = np.concatenate([s.residual for s in sigs])
        return float(np.sqrt(np.mean(allr**2))), float(np.sqrt(np.mean(m**2)))


def _fit_parameters(
    guess: dict[str, Bounds], start: dict[str, float], names: Sequence[str]
) -> list[FitParameter]:
    out = []
    for n in names:
        b = guess[n]
        lo, hi = b.lower, b.upper
        x = start.get(n, b.initial)
        if b.log:
            lo, hi = min(lo, x / 10.0), max(hi, x * 10.0)
        x = float(np.clip(x, lo, hi))
        out.append(FitParameter(n, x, lo, hi, log=b.log))
    return out


def _model_fit(
    cause: str, values: dict[str, float], quad: QuadratureSettings, scorer: _Scorer,
    train: Sequence[Experiment], hold: Sequence[Experiment], nfev: int, seconds: float,
) -> tuple[ModelFit, list[Signals], list[Signals]]:
    model = build_model(cause, values, quad)
    st = signals(model, train)
    sh = signals(model, hold)
    fr, fm = scorer.rmse(st)
    hr, hm = scorer.rmse(sh)
    res = {}
    mm = {}
    for s in st + sh:
        e = s.experiment
        sr = (e.strain - s.strain_model) if (e.strain is not None and
                                             s.strain_model is not None) else None
        res[file_label(e)] = (s.residual, sr)
        mm[file_label(e)] = s.m_model
    return ModelFit(cause, dict(values), fr, hr, fm, hm, res, mm, nfev, seconds), st, sh


def _training_stats(scorer: _Scorer, sigs: Sequence[Signals]) -> tuple[float, int, list]:
    parts = [p for s in sigs for p in scorer.scaled(s)]
    allr = np.concatenate(parts)
    return float(allr @ allr), int(allr.size), parts


def _fingerprint(cause: str, sig: Sequence[Signals]) -> Fingerprint:
    return CATALOGUE[cause].fingerprint(sig)


def _at_bound(p: FitParameter, value: float) -> bool:
    z, lo, hi = p.to_z(value), p.to_z(p.lower), p.to_z(p.upper)
    return min(z - lo, hi - z) < 0.01 * (hi - lo)


def fingerprint_gone(before: float, after: float, settings: DiagnosisSettings) -> bool:
    """Has a refit removed a fingerprint?  ``after`` below half of ``before`` [1] ...

    ... or below ``fingerprint_floor`` when ``before`` was at or above that floor
    (a large fingerprint need only fall under the floor).  A fingerprint that was
    already under the floor must still halve: below it, "under the floor" would
    hold without any change.
    """
    half = settings.fingerprint_fraction * before
    if before >= settings.fingerprint_floor:
        return after < max(settings.fingerprint_floor, half)
    return before > 0 and after < half


def implausible(cause: str, values: dict[str, float],
                experiments: Sequence[Experiment]) -> list[str]:
    """Physical-plausibility checks of an extension's fitted parameters (besides bounds).

    * ``rate_dependence``: the loss time constant must be a small correction at the
      fastest drive, 2 pi f_max tau < 0.1 (else the "quasi-static" base is not);
    * ``sensor_delay``: the lag must be under a tenth of the fastest period and
      positive (a sensor cannot read ahead);
    * ``quartic_magnetostriction``: |gamma_2| M_max^2 < 0.5 gamma_1, a correction to
      the quadratic law, not a replacement;
    * ``sensor_offset``: |offset| under 10 % of the M range.

    The hidden effects of the test sets sit far inside these (2 pi f tau ~ 1e-3,
    delay ~ 0.3 % of a period, quartic 5-10 %, offset ~ 1 % of range).  Returns the
    reasons for failing; empty when plausible.
    """
    freqs = [e.frequency for e in experiments if e.frequency]
    fmax = max(freqs) if freqs else None
    m_all = np.concatenate([np.asarray(e.magnetization, dtype=float) for e in experiments])
    out = []
    if cause == "rate_dependence" and fmax:
        x = 2.0 * math.pi * fmax * values["time_constant"]
        if not x < 0.1:
            out.append(f"2 pi f_max tau = {x:.2g} >= 0.1 (not a small dynamic loss)")
    if cause == "sensor_delay":
        d = values["delay"]
        if d <= 0 or (fmax and not d * fmax < 0.1):
            out.append(f"delay {d:.3g} s is not a small positive sensor lag")
    if cause == "quartic_magnetostriction":
        g1, g2 = values.get(STRAIN_NAME, 0.0), values["quartic_coefficient"]
        mmax = float(np.max(np.abs(m_all)))
        if g1 <= 0 or not abs(g2) * mmax**2 < 0.5 * g1:
            out.append(f"|gamma_2| M_max^2 / gamma_1 = {abs(g2) * mmax**2 / max(g1, 1e-300):.2g}"
                       " >= 0.5 (not a correction to lambda = gamma_1 M^2)")
    if cause == "sensor_offset":
        if not abs(values["offset"]) < 0.1 * float(np.ptp(m_all)):
            out.append("offset over 10 % of the M range")
    return out


def diagnose(
    experiments: Sequence[Experiment],
    settings: DiagnosisSettings | None = None,
    progress: Callable[[int], None] | None = None,
    _extra_starts: Sequence[dict[str, float]] = (),
) -> DiagnosisResult:
    """Fit the base model, test every catalogued cause, choose one or ``none``.

    Parameters
    ----------
    experiments : sequence of Experiment
        One material under several drive conditions (two or more files).
    settings : DiagnosisSettings or None
        Holdout patterns, thresholds and the quadrature; defaults if None.
    progress : callable or None
        Called with 1 after each fit (for a progress bar).

    Returns
    -------
    DiagnosisResult

    Raises
    ------
    DiagnosisError
        For a data set that cannot be diagnosed (mixed materials, one file,
        too short); FitError if the base model itself cannot be fitted.
    """
    t_start = _time.perf_counter()
    settings = settings or DiagnosisSettings()
    tick = progress or (lambda n=1: None)
    experiments = canonical_order(experiments)
    check_dataset(experiments)
    hold_idx, hold_reason = choose_holdout(experiments, settings.holdout)
    hold = [experiments[i] for i in hold_idx]
    train = [e for i, e in enumerate(experiments) if i not in hold_idx]
    n_train = sum(len(e) for e in train)
    if n_train < MIN_TRAINING_SAMPLES:
        raise DiagnosisError(
            f"the training files hold {n_train} samples, too few to fit the base model; "
            f"give at least {MIN_TRAINING_SAMPLES}"
        )
    quad = settings.quadrature
    scorer = _Scorer(experiments)
    use_strain = all(e.strain is not None for e in experiments)
    guess = initial_guess(train)
    base_names = list(BASE_NAMES) + ([STRAIN_NAME] if use_strain else [])
    m_names = list(BASE_NAMES)
    fixed = {STRAIN_NAME: 1e-15}  # placeholder while M is fitted; zeta comes after

    # -- 1. base fit ---------------------------------------------------------------------
    # The M-H loop does not depend on the strain coefficients, so the M parameters
    # are fitted on M alone and lambda = zeta M^2 is then a linear least-squares fit
    # of the strain on the model's M.  A joint fit would let a strain misfit (e.g. a
    # quartic term) bend the M parameters, and the bent loop would then show as
    # M-H structure (a false lognormal fingerprint).
    t0 = _time.perf_counter()
    base_res = None
    errors = []
    for start in [*base_starts(guess)[: settings.base_starts], *_extra_starts]:
        try:
            res = fit_model(
                lambda v: build_model(NONE, v, quad), _fit_parameters(guess, start, m_names),
                train, use_strain=False, max_nfev=settings.max_nfev, fixed=fixed, lattice=None,
            )
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if base_res is None or lower_cost(res, base_res):
            base_res = res
    tick(1)
    if base_res is None:
        raise FitError(f"the base model could not be fitted from any start: {errors[0]}")
    base_res = restarted_fit(lambda v: build_model(NONE, v, quad), base_res, train,
                             settings.restarts, settings.max_nfev, fixed)
    base_values = {**base_res.fixed, **base_res.values}
    if use_strain:
        base_values.update(strain_fit(NONE, base_values, train, quad))
    base_fit, base_st, base_sh = _model_fit(
        NONE, base_values, quad, scorer, train, hold, base_res.nfev,
        _time.perf_counter() - t0,
    )
    rss0, n0, parts0 = _training_stats(scorer, base_st)
    n_eff = effective_size(parts0)
    # the noise floor from the training files only: held-out data never steer the regime
    noise_M, noise_rho = difference_noise([sg.residual for sg in base_st])
    misfit_regime = bool(
        noise_rho >= settings.misfit_rho and noise_M > 0
        and base_fit.holdout_rmse_M >= settings.misfit_ratio * noise_M)

    # -- 2. candidates ---------------------------------------------------------------------
    candidates: list[Candidate] = []
    fp_data: dict = {}
    for cause in CAUSES:
        entry = CATALOGUE[cause]
        why = entry.testable(experiments, train)
        if why:
            candidates.append(Candidate(cause, "untestable", why))
            continue
        if cause not in settings.causes:
            candidates.append(Candidate(cause, "not tested", "excluded by the settings"))
            continue
        try:
            fp = _fingerprint(cause, base_st)
        except Exception as exc:  # a fingerprint that cannot be computed is a failed test
            candidates.append(Candidate(cause, "failed", f"fingerprint failed: {exc}"))
            continue
        cand = Candidate(cause, "rejected", "", fingerprint=fp.statistic)
        bar = settings.nomination_bar(cause)
        if not fp.statistic > bar and not misfit_regime:
            cand.status = "not nominated"
            cand.reason = f"fingerprint {fp.statistic:.1f} <= {bar:g}: {fp.note}"
            candidates.append(cand)
            continue
        try:
            t0 = _time.perf_counter()
            try:
                ext_values, nfev, params = _fit_extension(
                    cause, fp, guess, base_values, base_names, train, quad, use_strain, fixed,
                    settings, base_fit_cost=base_res.cost,
                )
            except Exception as exc:  # noqa: BLE001 - a failed fit is a failed candidate
                cand.status = "failed"
                cand.reason = (f"extended fit failed: {type(exc).__name__}: "
                               f"{' '.join(str(exc).split())}")
                candidates.append(cand)
                tick(1)
                continue
            tick(1)
            fit, st, sh = _model_fit(cause, ext_values, quad, scorer, train, hold, nfev,
                                     _time.perf_counter() - t0)
            cand.fit = fit
            cand.train_signals = st
            cand.values = ext_values
            cand.holdout_rmse = fit.holdout_rmse
            rss1, _, _ = _training_stats(scorer, st)
            if failure := refit_failure(rss1, rss0):
                cand.status, cand.reason, cand.train_signals = "failed", failure, None
                candidates.append(cand)
                continue
            dk = len(entry.extra) - len(entry.replaces)
            cand.criterion = bic(rss1, n0, n_eff, len(base_names) + dk) - bic(
                rss0, n0, n_eff, len(base_names))
            # held-out test on the channel the extension changes (strain only for quartic)
            ch = slice(None)
            if cause == "quartic_magnetostriction":
                ch, cand.gain_on = slice(1, 2), "strain"
            elif use_strain:
                cand.gain_on = "M and strain"
            b_list = [p for s in base_sh for p in scorer.scaled(s)[ch]]
            e_list = [p for s in sh for p in scorer.scaled(s)[ch]]
            b_parts, e_parts = np.concatenate(b_list), np.concatenate(e_list)
            gain = 1.0 - math.sqrt(np.mean(e_parts**2) / np.mean(b_parts**2))
            cand.gain = float(gain)
            bounds_, k = [], 0
            for p in e_list:
                bounds_.append(slice(k, k + p.size))
                k += p.size
            cand.holdout_z = improvement_z(b_parts, e_parts, bounds_)
            after = _fingerprint(cause, st)
            cand.fingerprint_after = after.statistic
            extra_params = [p for p in params if p.name not in base_names]
            at_bound = [p.name for p in extra_params if _at_bound(p, ext_values[p.name])]
            fails = []
            if misfit_regime:
                # no measurable noise floor: a material gain on every held-out file
                worse = [file_label(a.experiment) for a, b in zip(base_sh, sh, strict=True)
                         if sum(float(x @ x) for x in scorer.scaled(b)[ch])
                         >= sum(float(x @ x) for x in scorer.scaled(a)[ch])]
                if not gain >= settings.misfit_gain:
                    fails.append(f"held-out gain {gain:.1%} < {settings.misfit_gain:.0%} "
                                 "(misfit-dominated: a material gain is needed)")
                if worse:
                    fails.append(f"held-out {', '.join(worse)} not improved")
                if not cand.criterion < 0:
                    fails.append(f"BIC change {cand.criterion:+.1f} >= 0")
            else:
                if not gain >= settings.min_gain:
                    fails.append(f"held-out gain {gain:.1%} < {settings.min_gain:.0%}")
                if not cand.holdout_z > settings.holdout_z:
                    fails.append(f"held-out improvement z = {cand.holdout_z:.1f} <= "
                                 f"{settings.holdout_z:g} (within the noise)")
                if not cand.criterion < -settings.bic_margin:
                    fails.append(f"BIC change {cand.criterion:+.1f} > "
                                 f"-{settings.bic_margin:g}")
            nominated_alone = fp.statistic > bar
            if nominated_alone and not fingerprint_gone(fp.statistic, after.statistic, settings):
                fails.append(f"fingerprint stays ({fp.statistic:.1f} -> {after.statistic:.1f})")
            elif not nominated_alone and not after.statistic < max(fp.statistic, bar):
                # refitted only because of the misfit-dominated regime: its fingerprint
                # was never raised, so it must not rise past the nomination bar
                fails.append(f"fingerprint rises ({fp.statistic:.1f} -> "
                             f"{after.statistic:.1f})")
            if at_bound:
                fails.append(f"{', '.join(at_bound)} at a bound (implausible)")
            fails.extend(implausible(cause, ext_values, experiments))
            strength = ", ".join(f"{p.name} = {ext_values[p.name]:.3g}" for p in extra_params)
            if fails:
                cand.status = "rejected"
                cand.reason = "; ".join(fails) + (f" ({strength})" if strength else "")
            else:
                cand.status = "accepted"
                cand.reason = (f"held-out RMSE -{gain:.0%} (z = {cand.holdout_z:.1f}), BIC "
                               f"{cand.criterion:+.0f}, fingerprint {fp.statistic:.1f} -> "
                               f"{after.statistic:.1f}" + (f"; {strength}" if strength else ""))
        except Exception as exc:  # noqa: BLE001 - one candidate never crashes the run
            # anything after the fit (simulating the held-out files, the fingerprint,
            # the statistics) that fails marks this candidate failed, as a failed fit does
            cand = Candidate(cause, "failed", f"evaluation failed: {type(exc).__name__}: "
                             f"{' '.join(str(exc).split())}", fingerprint=fp.statistic)
        candidates.append(cand)

    # -- 3. confusable causes: which nominated fingerprints does each extension remove?
    # A cause that leaves another nominated specific fingerprint standing (rate
    # dependence leaves the dwell creep of thermal relaxation; a lognormal density
    # leaves a strain-M^4 residual and a dM/dt lag) explains less than one that
    # removes both.  The static-structure and mean-residual fingerprints are generic
    # (any loop-shape misfit shows there, and any better loop removes them), so they
    # do not count; ties go to the lowest held-out RMSE.
    nominated = {c.cause: c.fingerprint for c in candidates
                 if c.fingerprint is not None and c.status not in ("not nominated", "failed")
                 and c.fingerprint > settings.nomination_bar(c.cause)}
    for c in candidates:
        if c.train_signals is None:
            continue
        for other, before in nominated.items():
            try:
                now = _fingerprint(other, c.train_signals).statistic
            except Exception:  # noqa: BLE001 - a fingerprint that fails explains nothing
                continue
            if fingerprint_gone(before, now, settings):
                c.explains.append(other)
        c.train_signals = None
    accepted = [c for c in candidates if c.accepted]
    if accepted and not _extra_starts:
        # Was the base fit stuck?  Refit the base from each accepted extension's
        # solution mapped back to the base coordinates; if that finds a lower base
        # cost, the comparison was unfair to the base: redo the diagnosis with it.
        back = [base_coordinates(c.cause, c.values) for c in accepted]
        better = None
        for st in back:
            try:
                res = fit_model(
                    lambda v: build_model(NONE, v, quad), _fit_parameters(guess, st, m_names),
                    train, use_strain=False, max_nfev=settings.max_nfev, fixed=fixed, lattice=None,
                )
                res = restarted_fit(lambda v: build_model(NONE, v, quad), res, train,
                                    settings.restarts, settings.max_nfev, fixed)
            except HystctlError:
                continue
            if res.cost < base_res.cost * (1.0 - 1e-3) and (
                    better is None or lower_cost(res, better)):
                better = res
        if better is not None:
            again = diagnose(experiments, settings, progress,
                             _extra_starts=[dict(better.values)])
            again.seconds = _time.perf_counter() - t_start
            return again
    def adequacy(fit: ModelFit, who: str) -> str:
        if not noise_M > 0:
            return ""
        ratio = fit.holdout_rmse_M / noise_M
        bound = noise_rho >= DIFFERENCE_RHO_CLIP
        text = (f"; {who} held-out M residual is {'at least ' if bound else ''}"
                f"{ratio:.1f}x the noise floor "
                f"({noise_M:.3g} A/m from sample-to-sample differences"
                + (", an upper bound: the differences are still dominated by a smooth "
                   "misfit" if bound else "") + ")")
        if ratio >= 2.0:
            text += (", so structure remains that no testable cause explains on held-out "
                     "data" if who.startswith("the base") else ", so structure remains")
        return text

    if accepted:
        # rank: most *specific* fingerprints removed, then the lowest held-out RMSE
        best = min(accepted, key=lambda c: (
            -sum(x not in GENERIC_FINGERPRINTS for x in c.explains), c.holdout_rmse))
        cause = best.cause
        extended = best.fit
        gain = (float(np.clip(1.0 - best.holdout_rmse / base_fit.holdout_rmse, 0.0, 1.0))
                if base_fit.holdout_rmse > 0 else 0.0)
        gain_channel = float(np.clip(best.gain, 0.0, 1.0))
        others = [c.cause for c in accepted if c is not best]
        evidence = (
            f"{cause} explains the discrepancy: {best.reason}"
            + (f"; its fit also removes the fingerprints of "
               f"{', '.join(x for x in best.explains if x != cause)}"
               if len(best.explains) > 1 else "")
            + (f"; also accepted but removing fewer specific fingerprints or with a higher "
               f"held-out RMSE: "
               f"{', '.join(others)}" if others else "")
            + adequacy(extended, "the extended model's")
            + (f"; accepted in the misfit-dominated regime (no measurable noise floor: a "
               f"held-out gain >= {settings.misfit_gain:.0%} on every held-out file replaced "
               "the noise-floor z and BIC margin)" if misfit_regime else "")
            + "."
        )
    else:
        cause = NONE
        extended = base_fit
        gain = gain_channel = 0.0
        untestable = [c.cause for c in candidates if c.status == "untestable"]
        failed = [c.cause for c in candidates if c.status == "failed"]
        evidence = (
            f"No extension earns its keep: the base model's held-out RMSE is "
            f"{base_fit.holdout_rmse:.2%} of range"
            + ("" if not untestable else
               f"; untestable here: {', '.join(untestable)} (see the table for what each needs)")
            + ("" if not failed else f"; failed fits: {', '.join(failed)}")
            + adequacy(base_fit, "the base model's")
            + (f"; misfit-dominated (no measurable noise floor): every testable cause was "
               f"refitted and none gained {settings.misfit_gain:.0%} on every held-out file"
               if misfit_regime else "")
            + "."
        )
    fp_data = fingerprint_data(base_st + base_sh, extended, quad)
    try:
        # the lognormal fingerprint's own view: binned residual per branch (training)
        centres, up, down, z = static_structure(base_st)
        fp_data["static"] = {"H": centres, "rising": up, "falling": down, "z": z}
    except (ValueError, ArithmeticError):
        pass
    fp_data["untestable"] = {c.cause: c.reason for c in candidates if c.status == "untestable"}
    return DiagnosisResult(
        cause=cause, evidence=evidence, holdout=[file_label(e) for e in hold],
        holdout_reason=hold_reason, training=[file_label(e) for e in train],
        base=base_fit, extended=extended, candidates=candidates, gain=gain,
        gain_channel=gain_channel, noise_M=noise_M, noise_rho_M=noise_rho,
        regime="misfit-dominated" if misfit_regime else "noise floor",
        experiments=experiments, fingerprints=fp_data, settings=settings,
        seconds=_time.perf_counter() - t_start,
    )


def base_starts(guess: dict[str, Bounds]) -> list[dict[str, float]]:
    """Starting points of the base fit (the relay fit has local minima).

    The loop's coercivity can come from the mean coercive field or from a wide,
    truncated coercive density (the paper's Terfenol-D set has mean 300 A/m and
    width 7 kA/m), and its steepness from either width, so three starts span
    those readings of the same loop; the best fit wins.
    """
    hc = guess["coercive_field_mean"].initial
    w = guess["coercive_width"].initial
    sigma = math.sqrt(2.0) * w
    return [
        {},
        {"coercive_field_mean": 0.1 * hc, "coercive_width": 1.25 * hc,
         "interaction_width": max(math.sqrt(max(sigma**2 - (1.25 * hc) ** 2, 0.0)), 0.5 * w)},
        {"coercive_field_mean": hc, "coercive_width": 0.3 * hc, "interaction_width": sigma},
    ]


def base_coordinates(cause: str, values: dict[str, float]) -> dict[str, float]:
    """An extension's fitted values mapped to a start of the base model [SI].

    Extra parameters are dropped; a lognormal density (10) becomes the normal (9)
    with its mean and standard deviation.
    """
    v = {k: x for k, x in values.items() if k in BASE_NAMES}
    if cause == "lognormal_coercivity":
        from hystctl.diagnosis.catalogue import coercive_moments, hem_parameters

        p = hem_parameters({**values, "coercive_width": 1.0}, "lognormal",
                           values["log_spread"])
        mean, var = coercive_moments(p)
        v["coercive_field_mean"] = mean
        v["coercive_width"] = math.sqrt(var)
    return v


def lower_cost(new, old) -> bool:
    """Is fit ``new`` (a FitResult or a cost) better than ``old``, by more than
    :data:`COST_TIE` (relative)?

    Costs that agree to round-off are a tie, and a tie keeps the earlier fit, so
    which start wins never depends on the last digits of a sum.
    """
    a, b = (getattr(x, "cost", x) for x in (new, old))
    return a < b * (1.0 - COST_TIE)


def restarted_fit(build, res, train: Sequence[Experiment], restarts: int, max_nfev: int,
                  fixed: dict[str, float]):
    """Restart a least-squares fit from its own solution while that lowers the cost.

    Returns the best :class:`hystctl.fitting.FitResult` (its ``nfev`` counts all runs).
    """
    total = res.nfev
    for _ in range(restarts):
        params = []
        for p in res.parameters:
            x = float(np.clip(res.values[p.name], p.lower, p.upper))
            params.append(replace(p, initial=x))
        try:
            new = fit_model(build, params, train, use_strain=False, max_nfev=max_nfev,
                            fixed=fixed, lattice=None)
        except HystctlError:
            break
        total += new.nfev
        improved = new.cost < res.cost * (1.0 - 1e-3)
        if lower_cost(new, res):
            res = new
        if not improved:
            break
    return replace(res, nfev=total)


def strain_fit(
    cause: str, values: dict[str, float], train: Sequence[Experiment],
    quad: QuadratureSettings,
) -> dict[str, float]:
    """Linear least squares of the strain on the model's M: zeta (and gamma_2 for quartic).

    lambda = zeta M^2 (+ gamma_2 M^4) is linear in its coefficients once M is
    given, so these need no iterative fit [1, m^4/A^4].
    """
    model = build_model(cause, {**values, STRAIN_NAME: values.get(STRAIN_NAME, 1e-15),
                                **({"quartic_coefficient": 0.0}
                                   if cause == "quartic_magnetostriction" else {})}, quad)
    ms, ss = [], []
    for e in train:
        if e.strain is None:
            continue
        m = model.magnetization(e.field, e.time)
        if cause == "sensor_offset":
            # the strain follows the true magnetization, not the offset reading
            m = m - values["offset"]
        ms.append(m)
        ss.append(e.strain)
    if not ms:
        return {}
    m = np.concatenate(ms)
    y = np.concatenate(ss)
    cols = [m**2] + ([m**4] if cause == "quartic_magnetostriction" else [])
    a = np.column_stack(cols)
    scale = np.sqrt(np.sum(a**2, axis=0))
    scale[scale == 0] = 1.0
    coef = np.linalg.lstsq(a / scale, y, rcond=None)[0] / scale
    out = {STRAIN_NAME: float(abs(coef[0])) or 1e-15}
    if cause == "quartic_magnetostriction":
        if coef[0] <= 0:
            raise FitError("the strain fit gives zeta <= 0 with a quartic term; the strain "
                           "is not a magnetostriction lambda = gamma_1 M^2 + gamma_2 M^4")
        out["quartic_coefficient"] = float(coef[1])
    return out


def _best_of_starts(cause, starts, local_guess, names, train, quad, fixed, settings):
    """Fit ``cause`` from each start: (best FitResult or None, its parameters, errors)."""
    best, best_params, errors = None, None, []
    for st in starts:
        params = _fit_parameters(local_guess, st, names)
        try:
            res = fit_model(
                lambda v: build_model(cause, v, quad), params, train, use_strain=False,
                max_nfev=settings.max_nfev, fixed={**fixed, STRAIN_NAME: 1e-15}, lattice=None,
            )
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if best is None or lower_cost(res, best):
            best, best_params = res, params
    return best, best_params, errors


def _fit_extension(
    cause, fp, guess, base_values, base_names, train, quad, use_strain, fixed, settings,
    base_fit_cost=math.inf,
):
    """Refit one extension on the training files: (values, nfev, fitted parameters).

    An extension that nests the base model (every one but the lognormal density,
    which replaces the normal one) is refitted from the base solution with its
    extra parameters off when its own starts end no better than the base fit's
    cost ``base_fit_cost``: the refit is then never worse than the base.
    """
    entry = CATALOGUE[cause]
    start = dict(base_values)
    local_guess = dict(guess)
    for extra in entry.extra:
        local_guess[extra.name] = extra.bounds(train, base_values, fp)
        start[extra.name] = local_guess[extra.name].initial
    m_names = [n for n in BASE_NAMES if n not in entry.replaces]
    extra_names = [x.name for x in entry.extra]
    if cause == "quartic_magnetostriction":
        # only the strain relation changes: the M parameters stay those of the base fit
        # and gamma_1, gamma_2 are a linear least-squares fit
        values = dict(base_values)
        values.update(strain_fit(cause, base_values, train, quad))
        params = _fit_parameters(local_guess, start, extra_names)
        return values, 1, params
    starts = [start]
    if cause == "lognormal_coercivity":
        # the base solution mapped into (10) (moment matching, then fixed b values)
        starts = [{**start, **st} for st in
                  lognormal_starts(base_values, settings.lognormal_log_spreads)]
    if cause == "thermal_relaxation":
        from hystctl.diagnosis.thermal import scan_start, thermal_parameters

        for name, b in thermal_parameters(train, base_values).items():
            local_guess[name] = b
            start[name] = scan_start(train, base_values, b, quad)
            extra_names = extra_names + [name]
    names = m_names + extra_names
    best, best_params, errors = _best_of_starts(cause, starts, local_guess, names, train,
                                                quad, fixed, settings)
    if not entry.replaces and (best is None or not lower_cost(best, base_fit_cost)):
        # never worse than the base: the extension nests the base model at its extra
        # parameters' "off" value, so refit from there (base solution mapped in)
        nested = dict(base_values)
        for name in extra_names:
            b = local_guess[name]
            nested[name] = 0.0 if not b.log and b.lower < 0.0 < b.upper else b.lower
        more, more_params, more_errors = _best_of_starts(
            cause, [nested], local_guess, names, train, quad, fixed, settings)
        errors += more_errors
        if more is not None and (best is None or lower_cost(more, best)):
            best, best_params = more, more_params
    if entry.replaces and (best is None or not lower_cost(best, base_fit_cost)):
        # the mapped starts ended above the base: global starts from the data
        more, more_params, more_errors = _best_of_starts(
            cause, [{**start, **st} for st in
                    global_lognormal_starts(train, settings.lognormal_log_spreads)],
            local_guess, names, train, quad, fixed, settings)
        errors += more_errors
        if more is not None and (best is None or lower_cost(more, best)):
            best, best_params = more, more_params
    if best is None:
        raise FitError(errors[0])
    best = restarted_fit(lambda v: build_model(cause, v, quad), best, train,
                         min(settings.restarts, 1) if cause == "thermal_relaxation"
                         else settings.restarts, settings.max_nfev,
                         {**fixed, STRAIN_NAME: 1e-15})
    values = {**best.fixed, **best.values}
    if use_strain:
        values.update(strain_fit(cause, values, train, quad))
    return values, best.nfev, best_params


def fingerprint_data(sigs: Sequence[Signals], extended: ModelFit, quad) -> dict:
    """Arrays for the fingerprint figures (no physics left for the figure code)."""
    out: dict = {"files": {}}
    for s in sigs:
        e = s.experiment
        d: dict = {"H": e.field, "residual_M": s.residual}
        if e.time is not None:
            d["t"] = e.time
            rates = s.rates()
            if rates is not None:
                d["dHdt"] = rates[2]
                d["dMdt"] = rates[0]
            # cross-correlation of the residual with the input rate, lags in samples
            r = s.residual - s.residual.mean()
            u = np.gradient(e.field, e.time)
            u = u - u.mean()
            maxlag = min(50, e.field.size // 4)
            lags = np.arange(-maxlag, maxlag + 1)
            den = math.sqrt(float(r @ r) * float(u @ u)) or 1.0
            cc = np.array([float(np.sum(r[max(0, -k):r.size - max(0, k)] *
                                        u[max(0, k):u.size - max(0, -k)])) for k in lags]) / den
            d["xcorr_lag_s"] = lags * float(np.median(np.diff(e.time)))
            d["xcorr"] = cc
            segs = dwell_segments(e)
            if segs:
                d["dwells"] = np.array(segs)
        if e.strain is not None and s.strain_at_data is not None:
            d["M"] = e.magnetization
            d["strain_residual_at_M"] = e.strain - s.strain_at_data
        if e.frequency is not None:
            d["frequency"] = e.frequency
        d["loop_area_data"] = loop_area(e.field, e.magnetization)
        d["loop_area_model"] = loop_area(e.field, s.m_model)
        ext_m = extended.model_M.get(file_label(e))
        if ext_m is not None:
            d["loop_area_extended"] = loop_area(e.field, ext_m)
            d["residual_M_extended"] = e.magnetization - ext_m
        out["files"][file_label(e)] = d
    return out


def loop_area(h: np.ndarray, m: np.ndarray) -> float:
    """Enclosed area |closed integral of M dH| over the last drive period, approximated
    by the whole signal's |sum M dH| [A^2/m^2] (energy loss per volume / mu0)."""
    return float(abs(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(h))))
