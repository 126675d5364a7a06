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

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CANDIDATES,
    CATALOGUE,
    CAUSES,
    DENSITY_SHAPE,
    NONE,
    RATE_FAMILY,
    STATIC_CAUSES,
    STRAIN_NAME,
    Bounds,
    Fingerprint,
    Signals,
    build_model,
    combinable,
    combine,
    dwell_segments,
    global_lognormal_starts,
    initial_guess,
    lognormal_starts,
    max_rate,
    parts,
    refit_failure,
    signals,
    static_structure,
)
from hystctl.diagnosis.density import DensitySettings, fit_density
from hystctl.diagnosis.dynamic_density import (
    VARIANTS,
    DynamicDensityFitter,
    OffsetDensityFitter,
    ThermalDensityFitter,
)
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.static import StaticValidation, static_validation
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
from hystctl.models.base import HysteresisModel
from hystctl.models.nonparametric import NonparametricRelayModel
from hystctl.models.parameters import QuadratureSettings

MIN_SAMPLES_PER_FILE = 20

#: Fingerprints that any better-fitting loop reduces; they nominate a cause but do
#: not tell confusable causes apart.
GENERIC_FINGERPRINTS = frozenset({"lognormal_coercivity", "sensor_offset"})
MIN_TRAINING_SAMPLES = 200

#: Relative cost difference below which two fits tie (:func:`lower_cost`) [1].
COST_TIE = 1e-9

#: Fixed while the M parameters are fitted; the strain coefficient comes after.
_M_FIXED = {STRAIN_NAME: 1e-15}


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
        Causes to test, from the catalogue [-]; without ``density_shape`` the
        leave-one-loop-out static validation (half of a diagnosis's time) is skipped.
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
        b (docs/diagnosis.md).  The same b values make the global fallback starts
        from the data alone (:func:`~hystctl.diagnosis.catalogue.global_lognormal_starts`)
        when the mapped starts end above the base's cost.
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
    symmetric_density : bool
        Tie the general density's weights at (H_c, H_e) and (H_c, -H_e), the Preisach
        symmetry of a material without a bias field (``DensitySettings.symmetric``),
        in the ``density_shape`` candidate and the static validation: the density can
        then no longer carry a sensor offset.  Off by default: in the sweep it finds
        offsets on Jiles-Atherton loops but loses other sets (docs/diagnosis.md) [-].
    """

    holdout: list[str] = field(default_factory=list)
    causes: list[str] = field(default_factory=lambda: list(CANDIDATES))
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
    symmetric_density: bool = False

    def __post_init__(self) -> None:
        bad = [c for c in self.causes if c not in CATALOGUE]
        if bad:
            raise ConfigError(
                f"DiagnosisSettings.causes: unknown cause(s) {bad}; use some of "
                f"{', '.join(CANDIDATES)}"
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


@dataclass(frozen=True)
class Gate:
    """One named acceptance test of a candidate and its outcome.

    Attributes
    ----------
    name : str
        ``holdout_gain``, ``holdout_z``, ``bic``, ``every_holdout_improved``,
        ``fingerprint``, ``plausible``, ``loop_area``, ``lag`` or (the general density,
        instead of ``bic``) ``static_validation`` [-].
    passed : bool
    detail : str
        The numbers behind it, in words [-].
    """

    name: str
    passed: bool
    detail: str


@dataclass(frozen=True)
class AlsoCause:
    """A further cause tested on top of the primary one (``DiagnosisResult.also``).

    Attributes
    ----------
    cause : str
    accepted : bool
        It still improves the held-out files on top of the model so far [-].
    detail : str
    gain : float or None
        Its held-out RMSE gain on top of the model so far [1].
    holdout_z : float or None
        The paired z of that gain [1].
    values : dict
        Its fitted extra parameters [SI].
    """

    cause: str
    accepted: bool
    detail: str
    gain: float | None = None
    holdout_z: float | None = None
    values: dict[str, float] = field(default_factory=dict)

    def row(self) -> dict:
        return {"cause": self.cause, "accepted": self.accepted, "detail": self.detail,
                "gain": self.gain, "holdout_z": self.holdout_z, "parameters": dict(self.values)}


@dataclass(frozen=True)
class _Fitted:
    """What a candidate's refit returns."""

    values: dict[str, float]
    nfev: int
    params: list
    variant: str = ""
    k_extra: int = 0
    static: HysteresisModel | None = None
    cost: float = math.nan


@dataclass
class Candidate:
    """One row of the candidate table (the gate results are an immutable tuple)."""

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
    static_base: str = "parametric"
    nominated_by: str = ""
    variant: str = ""
    gates: tuple[Gate, ...] = ()
    k_extra: int = 0
    params: list = field(default_factory=list, repr=False)
    sh: list | None = field(default=None, repr=False)
    static_model: HysteresisModel | None = field(default=None, repr=False)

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
            "static_base": self.static_base,
            "nominated_by": self.nominated_by,
            "variant": self.variant,
            "gates": {g.name: {"passed": g.passed, "detail": g.detail} for g in self.gates},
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
    also : list of AlsoCause
        Further accepted causes, each fitted on top of the primary one, with its own
        held-out gain (the static base first where the primary was tested on the
        nonparametric density) [-].
    static_base : str
        ``"parametric"`` (normal densities (9), (11)) or ``"nonparametric"`` (the
        general relay density: ``cause`` or ``also`` names ``density_shape``) [-].
    model_free : EvidenceSummary or None
        The model-free evidence (:mod:`hystctl.diagnosis.evidence`) [-].
    model_free_note : str
        Why it is missing, if it is [-].
    static_validation : StaticValidation or None
        Leave-one-loop-out errors of the parametric and the nonparametric static base
        on the quasi-static loops of every file (:mod:`hystctl.diagnosis.static`) [-].
    static_validation_note : str
        Why it is missing, if it is [-].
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
    also: list[AlsoCause] = field(default_factory=list)
    static_base: str = "parametric"
    model_free: EvidenceSummary | None = None
    model_free_note: str = ""
    static_validation: StaticValidation | None = None
    static_validation_note: str = ""

    def summary(self) -> dict:
        """The ``--json`` object."""
        return {
            "cause": self.cause,
            "also": [a.row() for a in self.also],
            "static_base": self.static_base,
            "model_free_evidence": (self.model_free.as_dict() if self.model_free is not None
                                    else {"note": self.model_free_note}),
            "static_validation": (self.static_validation.summary()
                                  if self.static_validation is not None
                                  else {"note": self.static_validation_note}),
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
    static: HysteresisModel | None = None,
) -> tuple[ModelFit, list[Signals], list[Signals]]:
    model = build_model(cause, values, quad, static=static)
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


def _refit_costs(cause: str, scorer: _Scorer, sigs: Sequence[Signals],
                 base_sigs: Sequence[Signals]) -> tuple[float, float]:
    """The training cost a refit minimized, for it and for its base (issue 10, item 5).

    Every refit fits the M parameters on M alone (then the strain law by linear least
    squares on the fitted M), so its cost is the scaled M residual's sum of squares;
    the quartic strain law keeps M and refits only the strain, so it is judged on both
    channels.  The combined cost of an M refit can rise a little with the strain
    channel, which its optimizer never saw: no failure.
    """
    if "quartic_magnetostriction" in parts(cause):
        return _training_stats(scorer, sigs)[0], _training_stats(scorer, base_sigs)[0]

    def m_cost(ss):
        return float(sum(np.sum(scorer.scaled(s)[0] ** 2) for s in ss))  # the M part

    return m_cost(sigs), m_cost(base_sigs)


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
      fastest drive, 2 pi f_max tau < 0.1 (else the "quasi-static" base is not), and
      the excess field g |dM/dt|^(1/2) at the data's largest rate under half the field
      amplitude;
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
    ps = parts(cause)
    if "rate_dependence" in ps and fmax:
        x = 2.0 * math.pi * fmax * values.get("time_constant", 0.0)
        if not x < 0.1:
            out.append(f"2 pi f_max tau = {x:.2g} >= 0.1 (not a small dynamic loss)")
    if "rate_dependence" in ps and values.get("excess_coefficient", 0.0) > 0:
        h_exc = values["excess_coefficient"] * math.sqrt(max_rate(experiments))
        hmax = max(float(np.max(np.abs(e.field))) for e in experiments)
        if not h_exc < 0.5 * hmax:
            out.append(f"excess field {h_exc:.3g} A/m at the largest dM/dt is not a small "
                       f"correction to the field amplitude {hmax:.3g} A/m")
    if "sensor_delay" in ps:
        d = values["delay"]
        if d <= 0 or (fmax and not d * fmax < 0.1):
            out.append(f"delay {d:.3g} s is not a small positive sensor lag")
    if "quartic_magnetostriction" in ps:
        g1, g2 = values.get(STRAIN_NAME, 0.0), values["quartic_coefficient"]
        mmax = float(np.max(np.abs(m_all)))
        if g1 <= 0 or not abs(g2) * mmax**2 < 0.5 * g1:
            out.append(f"|gamma_2| M_max^2 / gamma_1 = {abs(g2) * mmax**2 / max(g1, 1e-300):.2g}"
                       " >= 0.5 (not a correction to lambda = gamma_1 M^2)")
    if "sensor_offset" in ps:
        if not abs(values["offset"]) < 0.1 * float(np.ptp(m_all)):
            out.append("offset over 10 % of the M range")
    return out


@dataclass(frozen=True)
class _Setup:
    """What every stage needs: the files, the split, the scorer and the starting values."""

    experiments: list[Experiment]
    train: list[Experiment]
    hold: list[Experiment]
    hold_reason: str
    scorer: _Scorer
    guess: dict[str, Bounds]
    use_strain: bool
    base_names: list[str]
    quad: QuadratureSettings
    settings: DiagnosisSettings
    #: the training loops' static validation: None where it is impossible (fewer than
    #: three quasi-static loops), else the StaticValidation
    static_check: StaticValidation | None = None
    #: the validation on every file prefers the nonparametric density (a nomination)
    static_hint: bool = False
    #: results that do not depend on the parametric base, kept for a redo
    cache: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def static_backed(self) -> bool:
        """The training loops' leave-one-loop-out validation prefers the density."""
        return self.static_check is not None and self.static_check.better_base == \
            "nonparametric"


@dataclass(frozen=True)
class _Base:
    """A fitted static base (parametric HEM or nonparametric density) and its statistics."""

    label: str  # "parametric" | "nonparametric"
    values: dict[str, float]
    fit: ModelFit
    st: list[Signals]
    sh: list[Signals]
    rss: float
    n: int
    n_eff: float
    k: int
    cost: float
    noise_M: float
    noise_rho: float
    misfit: bool
    static: HysteresisModel | None = None  # the relay model extended (nonparametric only)
    res: object = None  # the parametric FitResult
    #: the joint density fitter of a base built by :func:`_joint_density_rows` (its
    #: rate-dependence or thermal refit fits the weights with the dynamics)
    dynamic: DynamicDensityFitter | ThermalDensityFitter | None = None


_MAX_NESTED_DIAGNOSES = 1


def _prepare(experiments: Sequence[Experiment], settings: DiagnosisSettings) -> _Setup:
    """Stage 0: canonical order, data checks, the held-out split and starting values."""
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
    use_strain = all(e.strain is not None for e in experiments)
    return _Setup(experiments, train, hold, hold_reason, _Scorer(experiments),
                  initial_guess(train), use_strain,
                  list(BASE_NAMES) + ([STRAIN_NAME] if use_strain else []),
                  settings.quadrature, settings)


def _regime(setup: _Setup, fit: ModelFit, st: Sequence[Signals]) -> tuple[float, float, bool]:
    """(noise_M, rho, misfit-dominated?) from the training residuals of a base fit."""
    s = setup.settings
    noise_M, noise_rho = difference_noise([sg.residual for sg in st])
    misfit = bool(noise_rho >= s.misfit_rho and noise_M > 0
                  and fit.holdout_rmse_M >= s.misfit_ratio * noise_M)
    return noise_M, noise_rho, misfit


def fit_base(setup: _Setup, extra_starts: Sequence[dict[str, float]] = (),
             tick: Callable[[int], None] = lambda n=1: None) -> _Base:
    """Stage 1: the quasi-static HEM (normal densities) on the training files.

    The M-H loop does not depend on the strain coefficients, so the M parameters
    are fitted on M alone and lambda = zeta M^2 is then a linear least-squares fit
    of the strain on the model's M.  A joint fit would let a strain misfit (e.g. a
    quartic term) bend the M parameters, and the bent loop would then show as
    M-H structure (a false lognormal fingerprint).
    """
    s, quad, train = setup.settings, setup.quad, setup.train
    t0 = _time.perf_counter()
    best, errors = None, []
    for start in [*base_starts(setup.guess)[: s.base_starts], *extra_starts]:
        try:
            res = fit_model(
                lambda v: build_model(NONE, v, quad),
                _fit_parameters(setup.guess, start, list(BASE_NAMES)), train,
                use_strain=False, max_nfev=s.max_nfev, fixed=_M_FIXED, lattice=None,
            )
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if best is None or lower_cost(res, best):
            best = res
    tick(1)
    if best is None:
        raise FitError(f"the base model could not be fitted from any start: {errors[0]}")
    best = restarted_fit(lambda v: build_model(NONE, v, quad), best, train, s.restarts,
                         s.max_nfev, _M_FIXED)
    values = {**best.fixed, **best.values}
    if setup.use_strain:
        values.update(strain_fit(NONE, values, train, quad))
    fit, st, sh = _model_fit(NONE, values, quad, setup.scorer, train, setup.hold, best.nfev,
                             _time.perf_counter() - t0)
    rss, n, parts = _training_stats(setup.scorer, st)
    noise_M, noise_rho, misfit = _regime(setup, fit, st)
    return _Base("parametric", values, fit, st, sh, rss, n, effective_size(parts),
                 len(setup.base_names), best.cost, noise_M, noise_rho, misfit, None, best)


def validate_static(experiments: Sequence[Experiment], quad: QuadratureSettings,
                    max_nfev: int, symmetric: bool = False
                    ) -> tuple[StaticValidation | None, str]:
    """Leave-one-loop-out validation of the two static bases on the quasi-static loops
    (:func:`hystctl.diagnosis.static.static_validation`); None and why where the data
    hold fewer than three such loops.  ``symmetric``: the density's mirror symmetry."""
    try:
        return static_validation(experiments, quad, DensitySettings(symmetric=symmetric),
                                 max_nfev=max_nfev), ""
    except (DiagnosisError, FitError, ValueError) as exc:
        return None, " ".join(str(exc).split())


def collect_evidence(setup: _Setup) -> tuple[EvidenceSummary | None, str]:
    """Stage 2: model-free evidence on every file (:func:`hystctl.diagnosis.evidence.collect`).

    Returns the summary (None where it cannot be computed) and a note.  Evidence
    uses the data alone, so the held-out files take part: it nominates causes, and
    the gates still judge every refit on held-out data.
    """
    try:
        ev = evidence.collect(setup.experiments)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return None, f"model-free evidence could not be computed: {' '.join(str(exc).split())}"
    return ev, ""


def _rate_group_of(ev: EvidenceSummary | None, name: str):
    """The rate group holding loop ``name`` and its slowest loop, or (None, None)."""
    if ev is None:
        return None, None
    for g in ev.rate_groups:
        names = [lp.name for lp in g.loops]
        if name in names:
            return g, g.loops[0]
    return None, None


def _lag_preference(ev: EvidenceSummary | None) -> str | None:
    """What the lag test of the widest-contrast rate group prefers (or None)."""
    if ev is None or not ev.rate_groups:
        return None
    g = max(ev.rate_groups, key=lambda g: g.contrast.z_score)
    return g.lag.preferred


def _evidence_starts(ev: EvidenceSummary | None, train: Sequence[Experiment]
                     ) -> list[dict[str, float]]:
    """Dynamic-loss starts from the loss separation of the training loops [SI].

    W_cl / I_cl and W_exc / I_exc (:func:`~hystctl.diagnosis.evidence.bertotti_integrals`
    of the fastest training loop) map Bertotti's energies onto tau and g; the lag
    test's coefficient gives a second start.
    """
    if ev is None:
        return []
    names = {e.name: e for e in train}
    out = []
    for g in ev.rate_groups:
        loops = [lp for lp in g.loops if lp.name in names]
        if len(loops) < 2:
            continue
        fast = names[loops[-1].name]
        start = {}
        try:
            integrals = dict(zip(("classical", "excess"), evidence.bertotti_integrals(fast),
                                 strict=True))
            for term, name in (("classical", "time_constant"),
                               ("excess", "excess_coefficient")):
                sep = evidence.loss_separation(loops, terms=("hysteresis", term))
                w = getattr(sep, term)
                if w is not None and w.value > 0 and integrals[term] > 0:
                    start[name] = w.value / integrals[term]
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            pass
        if start:
            out.append(start)
        c = g.lag.dynamic_coefficient
        if c > 0:
            out.append({"time_constant" if g.lag.dynamic_exponent == 1.0
                        else "excess_coefficient": c})
    return out


#: The held-out channel of a strain law alone: the law evaluated at the measured M.
STRAIN_LAW = "strain law at the measured M"


def _channel(cause: str, setup: _Setup) -> tuple[slice | str, str]:
    """The channel an extension changes and its label.

    A quartic term changes the strain law lambda(M) only.  Its held-out test
    evaluates the law at the measured M (the same M for the base and the
    extension, so a paired comparison): at the model's M the strain residual also
    carries the static loop's M misfit, which on a misfitting base (a
    Jiles-Atherton loop, a measured one) hides a better law.
    """
    if "quartic_magnetostriction" in parts(cause) and len(parts(cause)) == 1:
        return STRAIN_LAW, STRAIN_LAW
    return slice(None), "M and strain" if setup.use_strain else "M"


def _held_parts(sc: _Scorer, s: Signals, ch: slice | str) -> list[np.ndarray]:
    if ch != STRAIN_LAW:
        return sc.scaled(s)[ch]
    e = s.experiment
    if e.strain is None or s.strain_at_data is None or sc.s_range <= 0:
        return []
    return [(e.strain - s.strain_at_data) / sc.s_range]


def _heldout_stats(setup: _Setup, ref_sh, sh, ch) -> tuple[float, float, list[str]]:
    """(gain, paired z, held-out files not improved) of ``sh`` against ``ref_sh``."""
    sc = setup.scorer
    b_list = [p for s in ref_sh for p in _held_parts(sc, s, ch)]
    e_list = [p for s in sh for p in _held_parts(sc, s, ch)]
    b_parts, e_parts = np.concatenate(b_list), np.concatenate(e_list)
    gain = 1.0 - math.sqrt(np.mean(e_parts**2) / np.mean(b_parts**2))
    bounds_, k = [], 0
    for p in e_list:
        bounds_.append(slice(k, k + p.size))
        k += p.size
    worse = [file_label(a.experiment) for a, b in zip(ref_sh, sh, strict=True)
             if sum(float(x @ x) for x in _held_parts(sc, b, ch))
             >= sum(float(x @ x) for x in _held_parts(sc, a, ch))]
    return float(gain), improvement_z(b_parts, e_parts, bounds_), worse


def _growth(fit: ModelFit, e: Experiment, slow: Experiment) -> float:
    """The model's relative growth of the energy per cycle from ``slow`` to ``e`` [1]."""
    return (evidence.cycle_energy(e.field, fit.model_M[file_label(e)])
            / evidence.cycle_energy(slow.field, fit.model_M[file_label(slow)]) - 1.0)


def _relative_half_width(slow, loop) -> float:
    """Half-width of the 95 % interval of a training loop's energy growth from ``slow``,
    relative to that growth [1] (0 where the growth is 0)."""
    d = evidence.difference_estimate(slow.energy_per_cycle, loop.energy_per_cycle)
    return 0.5 * (d.upper - d.lower) / abs(d.value) if d.value else 0.0


def loop_area_gate(setup: _Setup, ev: EvidenceSummary | None, fit: ModelFit) -> Gate | None:
    """Does the model reproduce the held-out frequency's loop-area growth?

    For each held-out loop in a group of loops along one field path at several
    frequencies, the model's relative growth of the energy per cycle from the
    group's slowest loop, W_model(f) / W_model(f_slow) - 1, must lie inside the
    data's 95 % interval of the same growth (model-free, :mod:`~hystctl.diagnosis.evidence`),
    widened by the model's own relative error of that growth on the training loops
    of the group (its model-form error where it was fitted, carried to the held-out
    rate in proportion) and by the relative half-width of the training growths' own
    intervals (the fit could not know the growth it extrapolates from better than
    that).  The relative growth, not the absolute area, so that a static
    misfit of the loop's area (the same factor at every rate) is not held against a
    rate model.  None when no held-out loop has a slower partner.
    """
    if ev is None:
        return None
    details, ok = [], True
    by_name = {e.name: e for e in setup.experiments}
    held = {e.name for e in setup.hold}
    for e in setup.hold:
        g, slow = _rate_group_of(ev, e.name)
        if g is None or slow.name == e.name or not slow.energy_per_cycle.value > 0:
            continue
        w_s = slow.energy_per_cycle.value
        se = by_name[slow.name]
        train = [lp for lp in g.loops[1:] if lp.name not in held]
        try:
            train_err = [abs(_growth(fit, by_name[lp.name], se) / rel - 1.0)
                         for lp in train
                         if abs(rel := lp.energy_per_cycle.value / w_s - 1.0) > 0]
            growth = _growth(fit, e, se)
        except (KeyError, ValueError, ZeroDivisionError):
            continue
        loop = next(lp for lp in g.loops if lp.name == e.name)
        d = evidence.difference_estimate(slow.energy_per_cycle, loop.energy_per_cycle)
        value, half = d.value / w_s, 0.5 * (d.upper - d.lower) / w_s
        r = max(train_err, default=0.0)
        u = max((_relative_half_width(slow, lp) for lp in train), default=0.0)
        tol = half + (r + u) * abs(value)
        inside = abs(growth - value) <= tol
        ok = ok and inside
        details.append(f"loop-area growth of {file_label(e)} from {slow.frequency:g} Hz: "
                       f"model {growth:+.1%}, data {value:+.1%} +- {tol:.1%} (95 % interval "
                       f"+- {half:.1%}, widened by the model's {r:.0%} error on the training "
                       f"rates and the {u:.1%} relative interval of the training growth it "
                       "was fitted to)" + ("" if inside else " -- outside"))
    if not details:
        return None
    return Gate("loop_area", ok, "; ".join(details))


def _nomination(cause: str, fp: Fingerprint, base: _Base, ev: EvidenceSummary | None,
                settings: DiagnosisSettings, static_hint: bool = False) -> str:
    """Why ``cause`` is refitted: "fingerprint", "evidence", "static validation" (the
    general density, when the leave-one-loop-out validation on every file prefers it),
    "misfit" or "" (it is not)."""
    if fp.statistic > settings.nomination_bar(cause):
        return "fingerprint"
    if ev is not None and cause in ev.hinted:
        return "evidence"
    if cause == DENSITY_SHAPE and static_hint:
        return "static validation"
    return "misfit" if base.misfit else ""


def _extra_names(values: dict[str, float], base: _Base) -> list[str]:
    """The fitted values a candidate adds to its base [-]."""
    return [k for k in values if k not in base.values and k not in BASE_NAMES]


def _gates(cause: str, cand: Candidate, setup: _Setup, base: _Base,
           ev: EvidenceSummary | None, fp: Fingerprint, by: str) -> list[Gate]:
    """The named acceptance gates of one refitted candidate (module docstring, step 6)."""
    s = setup.settings
    ch, cand.gain_on = _channel(cause, setup)
    gain, z, worse = _heldout_stats(setup, base.sh, cand.sh, ch)
    cand.gain, cand.holdout_z = gain, z
    rss1, _, _ = _training_stats(setup.scorer, cand.train_signals)
    k1 = base.k + cand.k_extra
    cand.criterion = (bic(rss1, base.n, base.n_eff, k1)
                      - bic(base.rss, base.n, base.n_eff, base.k))
    gates = []
    area = loop_area_gate(setup, ev, cand.fit) if "rate_dependence" in parts(cause) else None
    backed = by == "evidence" or (ev is not None and any(p in ev.hinted for p in parts(cause)))
    backed = backed and (area is None or area.passed)
    if cause == DENSITY_SHAPE:
        backed = setup.static_backed
    if base.misfit:
        need = s.min_gain if backed else s.misfit_gain
        gates.append(Gate("holdout_gain", gain >= need,
                          f"held-out gain {gain:.1%} "
                          + (">=" if gain >= need else "<") + f" {need:.0%}"
                          + ("" if backed else " (misfit-dominated: a material gain is needed)")
                          + (" (misfit-dominated; the model-free evidence backs it)"
                             if backed and cause != DENSITY_SHAPE else "")
                          + (" (misfit-dominated; the leave-one-loop-out static validation "
                             "of the training loops backs it)"
                             if backed and cause == DENSITY_SHAPE else "")))
        gates.append(Gate("every_holdout_improved", not worse,
                          f"held-out {', '.join(worse)} not improved" if worse
                          else "every held-out file improved"))
        gates.append(Gate("bic", cand.criterion < 0, f"BIC change {cand.criterion:+.1f}"
                          + (" >= 0" if not cand.criterion < 0 else "")))
    else:
        gates.append(Gate("holdout_gain", gain >= s.min_gain,
                          f"held-out gain {gain:.1%}"
                          + (f" < {s.min_gain:.0%}" if not gain >= s.min_gain else "")))
        gates.append(Gate("holdout_z", z > s.holdout_z,
                          f"held-out improvement z = {z:.1f}" +
                          (f" <= {s.holdout_z:g} (within the noise)" if not z > s.holdout_z
                           else "")))
        gates.append(Gate("bic", cand.criterion < -s.bic_margin,
                          f"BIC change {cand.criterion:+.1f}"
                          + (f" > -{s.bic_margin:g}" if not cand.criterion < -s.bic_margin
                             else "")))
    if cause == DENSITY_SHAPE and setup.static_check is not None:
        # a penalized nonparametric fit has no clean parameter count: its information
        # criterion is the cross-validation itself (the training loops, leave one out)
        v = setup.static_check
        gates = [g for g in gates if g.name != "bic"]
        gates.append(Gate("static_validation", setup.static_backed,
                          "training loops left out in turn, median inside-range error "
                          f"parametric {v.median_inside('parametric'):.2f} %, nonparametric "
                          f"{v.median_inside('nonparametric'):.2f} % of each loop's range"
                          + ("" if setup.static_backed else " (not better by 10 %)")))
    gates.append(_fingerprint_gate(cause, cand, base, fp, by, s))
    at_bound = [p.name for p in cand.params if p.name not in setup.base_names
                and p.name in cand.values and _at_bound(p, cand.values[p.name])]
    bad = [f"{', '.join(at_bound)} at a bound (implausible)"] if at_bound else []
    bad += implausible(cause, cand.values, setup.experiments)
    gates.append(Gate("plausible", not bad, "; ".join(bad) or "plausible"))
    if area is not None:
        gates.append(area)
    lag = _lag_preference(ev)
    other = {"rate_dependence": "sensor_delay", "sensor_delay": "rate_dependence"}.get(cause)
    if other and lag is not None:
        gates.append(Gate("lag", lag != other,
                          f"the model-free lag test prefers {lag}"))
    return gates


def _fingerprint_gate(cause: str, cand: Candidate, base: _Base, fp: Fingerprint, by: str,
                      s: DiagnosisSettings) -> Gate:
    """A fingerprint that nominated the cause must be gone after the refit; one that did
    not (refitted on evidence or in the misfit regime) must not rise past its bar.  A
    composed cause is judged part by part on its parts' own fingerprints."""
    details, ok = [], True
    for p in parts(cause):
        before = fp if p == cause else _fingerprint(p, base.st)
        after = _fingerprint(p, cand.train_signals)
        if p == cause:
            cand.fingerprint_after = after.statistic
        bar = s.nomination_bar(p)
        raised = by == "fingerprint" if p == cause else before.statistic > bar
        if raised:
            good = fingerprint_gone(before.statistic, after.statistic, s)
        else:
            good = after.statistic < max(before.statistic, bar)
        ok = ok and good
        details.append(("" if p == cause else f"{p} ") + f"fingerprint {before.statistic:.1f} "
                       f"-> {after.statistic:.1f}"
                       + ("" if good else " (stays)" if raised else " (rises)"))
    return Gate("fingerprint", ok, "; ".join(details))


def _strength(cand: Candidate, base: _Base) -> str:
    return ", ".join(f"{k} = {cand.values[k]:.3g}" for k in _extra_names(cand.values, base))


def _evaluate(cause: str, setup: _Setup, base: _Base, ev: EvidenceSummary | None,
              tick: Callable[[int], None], nominated: str = "") -> Candidate:
    """Stage 3: one candidate against ``base``: fingerprint, nomination, refit, gates.

    ``nominated`` names the nomination where the caller made it (the row exists for
    that reason alone); else :func:`_nomination` decides."""
    s = setup.settings
    entry = CATALOGUE[cause]
    why = entry.testable(setup.experiments, setup.train)
    if why:
        return Candidate(cause, "untestable", why, static_base=base.label)
    if cause not in s.causes:
        return Candidate(cause, "not tested", "excluded by the settings",
                         static_base=base.label)
    try:
        fp = _fingerprint(cause, base.st)
    except Exception as exc:  # noqa: BLE001 - a fingerprint that cannot be computed fails
        return Candidate(cause, "failed", f"fingerprint failed: {exc}", static_base=base.label)
    cand = Candidate(cause, "rejected", "", fingerprint=fp.statistic, static_base=base.label)
    by = nominated or _nomination(cause, fp, base, ev, s, setup.static_hint)
    if not by:
        cand.status = "not nominated"
        cand.reason = f"fingerprint {fp.statistic:.1f} <= {s.nomination_bar(cause):g}: {fp.note}"
        return cand
    cand.nominated_by = by
    try:
        t0 = _time.perf_counter()
        try:
            fitted = _fit_extension(cause, fp, setup, base, ev)
        except Exception as exc:  # noqa: BLE001 - a failed fit is a failed candidate
            cand.status = "failed"
            cand.reason = (f"extended fit failed: {type(exc).__name__}: "
                           f"{' '.join(str(exc).split())}")
            tick(1)
            return cand
        tick(1)
        cand.values, nfev, cand.params = fitted.values, fitted.nfev, fitted.params
        cand.variant, cand.k_extra, cand.static_model = (fitted.variant, fitted.k_extra,
                                                          fitted.static)
        cand.fit, cand.train_signals, cand.sh = _model_fit(
            cause, cand.values, setup.quad, setup.scorer, setup.train, setup.hold, nfev,
            _time.perf_counter() - t0, static=fitted.static if fitted.static is not None
            else base.static)
        cand.holdout_rmse = cand.fit.holdout_rmse
        # (the general density is an alternative to the base, not started from it)
        failure = None if cause == DENSITY_SHAPE else refit_failure(
            *_refit_costs(cause, setup.scorer, cand.train_signals, base.st))
        if failure:
            # worse than the model it started from on its own training data: the
            # optimizer failed, which is no evidence against the cause
            cand.status, cand.reason, cand.train_signals = "failed", failure, None
            return cand
        cand.gates = tuple(_gates(cause, cand, setup, base, ev, fp, by))
        strength = _strength(cand, base)
        fails = [g.detail for g in cand.gates if not g.passed]
        variant = f" [{cand.variant}]" if cand.variant else ""
        if fails:
            cand.status = "rejected"
            cand.reason = "; ".join(fails) + (f" ({strength}{variant})" if strength else "")
        else:
            cand.status = "accepted"
            cand.reason = (f"held-out RMSE -{cand.gain:.0%} (z = {cand.holdout_z:.1f}), BIC "
                           f"{cand.criterion:+.0f}, fingerprint {fp.statistic:.1f} -> "
                           f"{cand.fingerprint_after:.1f}"
                           + (f"; {strength}{variant}" if strength else "")
                           + "".join(f"; {g.detail}" for g in cand.gates
                                     if g.name in ("loop_area", "lag")))
    except Exception as exc:  # noqa: BLE001 - one candidate never crashes the run
        # anything after the fit (simulating the held-out files, the fingerprint,
        # the statistics) that fails marks this candidate failed, as a failed fit does
        cand = Candidate(cause, "failed", f"evaluation failed: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())}", fingerprint=fp.statistic,
                         static_base=base.label)
    return cand


#: Pairs of causes that fit the same lag and are refitted together when both are
#: nominated: a sensor delay on top of a dynamic loss (and the model-free lag test
#: cannot pick one when both are present).
PAIRS = (("rate_dependence", "sensor_delay"),)


def _evaluate_pair(first: Candidate, second: Candidate, setup: _Setup, base: _Base,
                   ev: EvidenceSummary | None, tick: Callable[[int], None]) -> Candidate | None:
    """Both causes of a pair in one model, from the two single refits' solutions.

    Only when both were refitted (nominated) and the combination is not already
    explained by one of them alone (both accepted alone is left to ``also``).  The
    combined candidate passes the same gates (the loop-area gate for its rate part,
    each part's own fingerprint); the lag gate does not apply (both lags are in).
    """
    if first.fit is None or second.fit is None or (first.accepted and second.accepted):
        return None
    cause = combine(first.cause, second.cause)
    extra = RATE_FAMILY[first.variant or "classical"] + CATALOGUE[second.cause].extra
    own = [{k: v for k, v in c.values.items() if k not in BASE_NAMES and k != STRAIN_NAME}
           for c in (first, second)]
    # two starts: the first refit with the second's extra parameter added, and the second
    # refit with half the first's (each single refit absorbs part of the other's lag)
    starts = [{**first.values, **own[1]},
              {**second.values, **{k: 0.5 * v for k, v in own[0].items()}}]
    cand = Candidate(cause, "rejected", "", static_base=base.label,
                     nominated_by=f"{first.cause} and {second.cause} both refitted")
    try:
        t0 = _time.perf_counter()
        fits = [_fit_one(cause, Fingerprint(0.0, None, ""), setup, base, extra,
                         start_values=st) for st in starts]
        fitted = fits[0] if not lower_cost(fits[1].cost, fits[0].cost) else fits[1]
        cand.values, cand.params, cand.k_extra = fitted.values, fitted.params, fitted.k_extra
        cand.variant = first.variant
        cand.fit, cand.train_signals, cand.sh = _model_fit(
            cause, cand.values, setup.quad, setup.scorer, setup.train, setup.hold,
            fitted.nfev, _time.perf_counter() - t0, static=base.static)
        cand.holdout_rmse = cand.fit.holdout_rmse
        cand.gates = tuple(g for g in _gates(cause, cand, setup, base, ev,
                                             Fingerprint(0.0, None, ""), "pair")
                           if g.name != "lag")
    except Exception as exc:  # noqa: BLE001 - a failed pair is a failed candidate
        return Candidate(cause, "failed", f"combined fit failed: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())}", static_base=base.label)
    fails = [g.detail for g in cand.gates if not g.passed]
    strength = _strength(cand, base)
    cand.status = "rejected" if fails else "accepted"
    cand.reason = ("; ".join(fails) + f" ({strength})" if fails else
                   f"held-out RMSE -{cand.gain:.0%} (z = {cand.holdout_z:.1f}), BIC "
                   f"{cand.criterion:+.0f}; {strength}"
                   + "".join(f"; {g.detail}" for g in cand.gates if g.name == "loop_area"))
    return cand


def _pair_candidates(candidates: Sequence[Candidate], setup: _Setup, base: _Base,
                     ev: EvidenceSummary | None, tick) -> list[Candidate]:
    rows = {c.cause: c for c in candidates}
    out = []
    for a, b in PAIRS:
        if a in rows and b in rows and combinable(a, b):
            pair = _evaluate_pair(rows[a], rows[b], setup, base, ev, tick)
            if pair is not None:
                out.append(pair)
    return out


def _split_pair(pair: Candidate, candidates: Sequence[Candidate], setup: _Setup
                ) -> tuple[str, AlsoCause]:
    """The primary cause of an accepted pair and the other as an ``also`` entry.

    The primary is the part whose addition on top of the other gains more on the
    held-out files; the other's entry carries its own held-out gain on top of the
    primary alone.
    """
    rows = {c.cause: c for c in candidates}
    a, b = parts(pair.cause)
    ch, _ = _channel(pair.cause, setup)
    gain_b_on_a, z_b_on_a, _ = _heldout_stats(setup, rows[a].sh, pair.sh, ch)
    gain_a_on_b, z_a_on_b, _ = _heldout_stats(setup, rows[b].sh, pair.sh, ch)
    if gain_a_on_b >= gain_b_on_a:
        primary, other, gain, z = a, b, gain_b_on_a, z_b_on_a
    else:
        primary, other, gain, z = b, a, gain_a_on_b, z_a_on_b
    extras = {k: pair.values[k] for k in rows[other].values
              if k not in BASE_NAMES and k != STRAIN_NAME and k in pair.values}
    return primary, AlsoCause(other, True, f"fitted together with {primary}: held-out gain "
                              f"on top of {primary} alone {gain:.1%} (z = {z:.1f})", gain, z,
                              extras)


def _mark_explains(candidates: Sequence[Candidate], settings: DiagnosisSettings) -> None:
    """Stage 4: which nominated fingerprints does each refit remove?

    A cause that leaves another nominated specific fingerprint standing (rate
    dependence leaves the dwell creep of thermal relaxation; a lognormal density
    leaves a strain-M^4 residual and a dM/dt lag) explains less than one that
    removes both.  The static-structure and mean-residual fingerprints are generic
    (any loop-shape misfit shows there, and any better loop removes them), so they
    do not count in the ranking.
    """
    nominated = {c.cause: c.fingerprint for c in candidates
                 if c.fingerprint is not None and c.status not in ("not nominated", "failed")
                 and c.fingerprint > settings.nomination_bar(c.cause)
                 and c.static_base == "parametric" and c.cause in CAUSES}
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


#: Fingerprints that only a time-dependent model can remove: the drift at a held field.
HOLD_DRIFT = "thermal_relaxation"


def _static_leaves_drift(candidates: Sequence[Candidate], settings: DiagnosisSettings) -> None:
    """Stage 4b: a static cause is not the answer while a hold drift stays unexplained.

    A rate-independent density (``lognormal_coercivity``, ``density_shape``) cannot
    move M while the field is held, so where the hold-drift fingerprint is at or above
    ``fingerprint_floor`` on the base and is not gone after the static refit
    (:func:`_mark_explains`), the static cause may fit the loops better but it is not
    what the data show: the accepted row is rejected with a ``hold_drift`` gate.  (A
    thermal set whose creep also softens the loop otherwise reads as a lognormal one.)
    """
    drift = next((c for c in candidates if c.cause == HOLD_DRIFT
                  and c.status not in ("not nominated", "failed", "untestable", "not tested")
                  and c.static_base == "parametric" and c.fingerprint is not None), None)
    if drift is None or not drift.fingerprint >= settings.fingerprint_floor:
        return
    for c in candidates:
        if c.accepted and c.cause in STATIC_CAUSES and HOLD_DRIFT not in c.explains:
            gate = Gate("hold_drift", False,
                        f"the hold drift ({HOLD_DRIFT} fingerprint {drift.fingerprint:.1f}) "
                        "stays: a static density cannot drift at a held field")
            c.gates = (*c.gates, gate)
            c.status = "rejected"
            c.reason = f"{gate.detail}; alone: {c.reason}"


def _backed(c: Candidate, ev: EvidenceSummary | None) -> bool:
    """Is an accepted candidate backed by the model-free evidence (hinted, gates passed)?"""
    return bool(ev is not None and any(p in ev.hinted for p in parts(c.cause))
                and all(g.passed for g in c.gates if g.name in ("loop_area", "lag")))


def _rank_key(c: Candidate, ev: EvidenceSummary | None):
    return (not _backed(c, ev), -sum(x not in GENERIC_FINGERPRINTS for x in c.explains),
            c.holdout_rmse)


def rank(candidates: Sequence[Candidate], np_rows: Sequence[Candidate],
         ev: EvidenceSummary | None) -> Candidate | None:
    """Stage 5: the primary cause among the accepted candidates, or None.

    A cause accepted on the nonparametric static base (``np_rows``) beats one
    accepted only against the parametric base: it explains what remains once the
    static loop itself is right.  Within each set: backed by the model-free evidence
    first, then the most *specific* fingerprints removed (so thermal relaxation,
    which removes the dwell creep, beats rate dependence, which cannot), then the
    lowest held-out RMSE.  The general density yields to its parametric special
    case (the lognormal) when both are accepted: fewer parameters, same physics.
    """
    acc_np = [c for c in np_rows if c.accepted]
    if acc_np:
        return min(acc_np, key=lambda c: _rank_key(c, ev))
    acc = [c for c in candidates if c.accepted]
    if any(c.cause == "lognormal_coercivity" for c in acc):
        acc = [c for c in acc if c.cause != DENSITY_SHAPE]
    return min(acc, key=lambda c: _rank_key(c, ev)) if acc else None


def _add_on_top(setup: _Setup, current: Candidate, other: Candidate, base: _Base,
                static: HysteresisModel | None) -> tuple[AlsoCause, Candidate | None]:
    """Fit ``other``'s extra parameters on top of ``current`` and test the held-out gain."""
    s = setup.settings
    combined = combine(current.cause, other.cause)
    extras = [p for p in other.params if p.name not in setup.base_names
              and p.name in other.values and p.name not in current.values]
    if not extras:
        return AlsoCause(other.cause, False, "nothing to add on top"), None
    fixed = {**current.values, STRAIN_NAME: 1e-15}
    params = [replace(p, initial=float(np.clip(other.values[p.name], p.lower, p.upper)))
              for p in extras]
    res = fit_model(lambda v: build_model(combined, v, setup.quad, static=static), params,
                    setup.train, use_strain=False, max_nfev=s.max_nfev, fixed=fixed,
                    lattice=None)
    values = {**current.values, **res.values}
    if setup.use_strain:
        values.update(strain_fit(combined, values, setup.train, setup.quad, static=static))
    fit, st, sh = _model_fit(combined, values, setup.quad, setup.scorer, setup.train,
                             setup.hold, res.nfev, 0.0, static=static)
    ch, _ = _channel(other.cause, setup)
    gain, z, worse = _heldout_stats(setup, current.sh, sh, ch)
    ok = gain >= s.min_gain and (not worse if base.misfit else z > s.holdout_z)
    detail = (f"held-out gain on top of {current.cause}: {gain:.1%} (z = {z:.1f})"
              + ("" if ok else "; not enough"))
    also = AlsoCause(other.cause, ok, detail, gain, z,
                     {p.name: values[p.name] for p in extras})
    if not ok:
        return also, None
    nxt = Candidate(combined, "accepted", detail, holdout_rmse=fit.holdout_rmse,
                    values=values, fit=fit, params=list(current.params) + params,
                    gain=current.gain, holdout_z=current.holdout_z)
    nxt.sh = sh
    return also, nxt


def also_causes(setup: _Setup, best: Candidate, pool: Sequence[Candidate], base: _Base,
                ev: EvidenceSummary | None) -> tuple[list[AlsoCause], Candidate]:
    """Stage 6: further accepted causes, each added on top of the primary in rank order.

    Where both a sensor delay and a dynamic loss (or an offset) are present, each is
    accepted alone; here each further one is fitted on top of the model so far and
    kept only when it still improves the held-out files (as the primary's gates,
    against the model so far).  Returns the entries and the final combined candidate.
    """
    out, current = [], best
    static = best.static_model if best.static_model is not None else base.static
    for c in sorted((c for c in pool if c.accepted and c is not best and c.cause != best.cause
                     and len(parts(c.cause)) == 1),  # a pair's parts are tested alone
                    key=lambda c: _rank_key(c, ev)):
        if c.cause in STATIC_CAUSES and parts(current.cause) and any(
                p in STATIC_CAUSES for p in parts(current.cause)):
            continue  # an alternative density, not an addition
        if not combinable(current.cause, c.cause) or c.cause in STATIC_CAUSES:
            out.append(AlsoCause(c.cause, False, f"does not combine with {current.cause} "
                                 "in one model"))
            continue
        try:
            entry, nxt = _add_on_top(setup, current, c, base, static)
        except Exception as exc:  # noqa: BLE001 - a failed combination adds nothing
            entry, nxt = AlsoCause(c.cause, False, f"combined fit failed: "
                                   f"{' '.join(str(exc).split())}"), None
        out.append(entry)
        if nxt is not None:
            current = nxt
    return out, current


def _fit_density_shape(setup: _Setup) -> _Fitted:
    """The general static density: relay weights by NNLS, smoothness by cross-validation.

    Histories as recorded (the engine runs every model from its initial state along each
    file) and residuals in units of the pooled M range, as every other fit here.
    """
    dfit = fit_density(setup.train, DensitySettings(
        history="as_recorded", weighting="pooled",
        symmetric=setup.settings.symmetric_density))
    weights = dfit.weights
    values: dict[str, float] = {}
    if setup.use_strain:
        model = NonparametricRelayModel(weights)
        m = np.concatenate([model.magnetization(e.field, e.time) for e in setup.train])
        y = np.concatenate([e.strain for e in setup.train])
        zeta = float(abs(np.sum(y * m**2) / max(float(np.sum(m**4)), 1e-300))) or 1e-15
        weights = replace(weights, magnetoelastic_coupling=zeta)
        values[STRAIN_NAME] = zeta
    active = int(np.count_nonzero(weights.weights > 0))
    # charged at its effective degrees of freedom (the smoothness penalty binds: far
    # fewer than the active relays), which replace the base's five M parameters
    edf = int(math.ceil(dfit.effective_dof))
    return _Fitted(values, len(dfit.penalties) * len(dfit.folds), [],
                   f"{active} active relays, {dfit.effective_dof:.1f} effective degrees of "
                   f"freedom, penalty {dfit.penalty:.3g}",
                   edf - len(BASE_NAMES), NonparametricRelayModel(weights))


def _as_base(setup: _Setup, dens: Candidate) -> _Base:
    """The accepted general density as the static base of the further tests."""
    rss, n, parts_ = _training_stats(setup.scorer, dens.train_signals)
    noise_M, noise_rho, misfit = _regime(setup, dens.fit, dens.train_signals)
    k = len(setup.base_names) + dens.k_extra
    return _Base("nonparametric", dict(dens.values), dens.fit, dens.train_signals, dens.sh,
                 rss, n, effective_size(parts_), k, math.nan, noise_M, noise_rho, misfit,
                 dens.static_model)


def _profile_bounds(fp: Fingerprint, setup: _Setup, base: _Base,
                    starts: Sequence[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Bounds of tau and g for the joint density fit: the catalogue's, narrowed to two
    decades either side of the model-free starts where there are any [SI]."""
    out = {}
    for x in RATE_FAMILY["both"]:
        b = x.bounds(setup.train, base.values, fp)
        lo, hi = b.lower, b.upper
        vals = [st[x.name] for st in starts if st.get(x.name, 0.0) > 0]
        if vals:
            lo, hi = max(lo, min(vals) / 100.0), min(hi, max(vals) * 100.0)
        out[x.name] = (lo, hi) if lo < hi else (b.lower, b.upper)
    return out


def _fit_dynamic_density(fp: Fingerprint, setup: _Setup, base: _Base,
                         ev: EvidenceSummary | None) -> _Fitted:
    """The rate family on the density of ``base``, the weights refitted with the dynamics
    (:mod:`hystctl.diagnosis.dynamic_density`): classical, excess, then both from the
    better of the two; the member with the lowest training BIC wins, as on the HEM."""
    fitter = base.dynamic
    starts = _evidence_starts(ev, setup.train)
    bounds = _profile_bounds(fp, setup, base, starts)
    fits = {}
    for variant in ("classical", "excess"):
        fits[variant] = fitter.fit(variant, starts, bounds)
    one = min(fits.values(), key=lambda f: f.cost)
    fits["both"] = fitter.fit("both", [*starts, {
        "time_constant": max(one.time_constant, bounds["time_constant"][0]),
        "excess_coefficient": max(one.excess_coefficient, bounds["excess_coefficient"][0])}],
        bounds)
    both = [FitParameter(n, float(np.clip(getattr(fits["both"], n), *bounds[n])), *bounds[n],
                         log=True) for n in VARIANTS["both"]]
    if any(_at_bound(p, p.initial) for p in both):
        del fits["both"]  # one term off at its bound: a single member, less well optimized
    scored = []
    for k, (variant, f) in enumerate(fits.items()):
        st = signals(f.model(), setup.train)
        rss = _training_stats(setup.scorer, st)[0]
        scored.append((bic(rss, base.n, base.n_eff, base.k + len(VARIANTS[variant])), k,
                       variant, f))
    crit = min(x[0] for x in scored)
    _, _, variant, best = min((x for x in scored if x[0] <= crit + COST_TIE * abs(crit)),
                              key=lambda x: x[1])
    names = VARIANTS[variant]
    values = {n: getattr(best, n) for n in names}
    params = [FitParameter(n, float(np.clip(values[n], *bounds[n])), *bounds[n], log=True)
              for n in names]
    return _Fitted(values, fitter.evaluations, params, f"{variant}, density refitted",
                   len(names), best.static, best.cost)


def _fit_thermal_density(setup: _Setup, base: _Base) -> _Fitted:
    """kT/V on the density of ``base``, the weights refitted with it
    (:class:`~hystctl.diagnosis.dynamic_density.ThermalDensityFitter`)."""
    from hystctl.diagnosis.thermal import NAME, thermal_parameters

    fitter = base.dynamic
    b = thermal_parameters(setup.train, {}, base.static)[NAME]
    best = fitter.fit((b.lower, b.upper))
    kt = float(np.clip(best.thermal_energy_density, b.lower, b.upper))
    return _Fitted({NAME: kt}, fitter.evaluations,
                   [FitParameter(NAME, kt, b.lower, b.upper, log=True)], "density refitted",
                   1, best.static, best.cost)


def _fit_offset_density(setup: _Setup, base: _Base, fp: Fingerprint) -> _Fitted:
    """The offset on the density of ``base``, the weights refitted with it
    (:class:`~hystctl.diagnosis.dynamic_density.OffsetDensityFitter`), in the
    catalogue's bounds."""
    fitter = base.dynamic
    b = CATALOGUE["sensor_offset"].extra[0].bounds(setup.train, base.values, fp)
    best = fitter.fit()
    offset = float(np.clip(best.offset, b.lower, b.upper))
    return _Fitted({"offset": offset}, fitter.evaluations,
                   [FitParameter("offset", offset, b.lower, b.upper, log=False)],
                   "density refitted", 1, best.static, best.cost)


#: Causes refitted together with the density where the parametric HEM cannot carry them
#: (:func:`_joint_density_rows`).
JOINT_DENSITY = ("rate_dependence", "thermal_relaxation", "sensor_offset")


def _joint_density_rows(candidates: Sequence[Candidate], setup: _Setup,
                        ev: EvidenceSummary | None, tick: Callable[[int], None]
                        ) -> list[tuple[_Base, Candidate]]:
    """Rate dependence, thermal relaxation or a sensor offset on a density fitted with
    it, where the HEM cannot carry the effect.

    Where the model-free evidence hints a dynamic loss (the loop grows with frequency
    along one field path), a creep (M drifts in the holds) or an offset (the symmetric
    loops' centre is off zero) but the refit on the parametric HEM is not accepted, the
    HEM's static misfit may have hidden the effect or taken its parameters (issue 10's
    blind soft-magnetic sets: half the growth predicted; the Jiles-Atherton creep sets:
    the creep fingerprint barely down; its offset sets: the offset found, but the
    held-out loops no better for the misfit).  The static base is
    then the nonparametric density on the training files (the effect off), and the
    cause is tested against it with every gate, its refit fitting the weights together
    with its own parameters (:mod:`hystctl.diagnosis.dynamic_density`).  Returns (base,
    row) pairs, none where the case does not arise.
    """
    out = []
    if ev is None:
        return out
    for cause in JOINT_DENSITY:
        row = next((c for c in candidates if c.cause == cause), None)
        if row is None or row.status not in ("rejected", "failed") or cause not in ev.hinted:
            continue
        t0 = _time.perf_counter()
        try:
            if cause == "rate_dependence":
                starts = _evidence_starts(ev, setup.train)
                fitter = DynamicDensityFitter(setup.train, starts[0] if starts else {})
            elif cause == "sensor_offset":
                fitter = OffsetDensityFitter(setup.train, DensitySettings(
                    history="as_recorded", weighting="pooled",
                    symmetric=setup.settings.symmetric_density))
            else:
                fitter = ThermalDensityFitter(setup.train)
            static = fitter.static()
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out.append((None, Candidate(cause, "failed", "the density for the joint refit "
                                        f"could not be fitted: {' '.join(str(exc).split())}",
                                        static_base="nonparametric")))
            continue
        fit, st, sh = _model_fit(NONE, {}, setup.quad, setup.scorer, setup.train,
                                 setup.hold, fitter.evaluations, _time.perf_counter() - t0,
                                 static=static.static)
        rss, n, parts_ = _training_stats(setup.scorer, st)
        noise_M, noise_rho, misfit = _regime(setup, fit, st)
        k = int(math.ceil(static.effective_dof))
        dbase = _Base("nonparametric", {}, fit, st, sh, rss, n, effective_size(parts_), k,
                      static.cost, noise_M, noise_rho, misfit, static.static, dynamic=fitter)
        tick(1)
        out.append((dbase, _evaluate(cause, setup, dbase, ev, tick, nominated="evidence")))
    return out


def _fit_extension(cause: str, fp: Fingerprint, setup: _Setup, base: _Base,
                   ev: EvidenceSummary | None) -> _Fitted:
    """Refit one candidate on the training files (every member of the rate family).

    The rate family (classical, excess, both: :data:`~hystctl.diagnosis.catalogue.RATE_FAMILY`)
    is fitted member by member, from the catalogue's start, the loss-separation starts
    of the model-free evidence and the base solution with the dynamic field off; the
    member with the lowest training BIC wins (ties: the simpler, in family order).
    """
    if cause == DENSITY_SHAPE:
        if DENSITY_SHAPE not in setup.cache:
            setup.cache[DENSITY_SHAPE] = _fit_density_shape(setup)
        return setup.cache[DENSITY_SHAPE]
    if cause == "thermal_relaxation" and isinstance(base.dynamic, ThermalDensityFitter):
        return _fit_thermal_density(setup, base)
    if cause == "sensor_offset" and isinstance(base.dynamic, OffsetDensityFitter):
        return _fit_offset_density(setup, base, fp)
    if cause != "rate_dependence":
        return _fit_one(cause, fp, setup, base, CATALOGUE[cause].extra)
    if isinstance(base.dynamic, DynamicDensityFitter):
        return _fit_dynamic_density(fp, setup, base, ev)
    fits, errors = [], []
    starts = _evidence_starts(ev, setup.train)
    for variant, extra in RATE_FAMILY.items():
        try:
            fits.append((variant, _fit_one(cause, fp, setup, base, extra, starts)))
        except HystctlError as exc:
            errors.append(str(exc))
    if not fits:
        raise FitError(errors[0])
    scored = []
    for k, (variant, f) in enumerate(fits):
        st = signals(build_model(cause, f.values, setup.quad, static=base.static), setup.train)
        rss = _training_stats(setup.scorer, st)[0]
        scored.append((bic(rss, base.n, base.n_eff, base.k + f.k_extra), k, variant, f))
    crit, _, variant, best = min(scored, key=lambda x: (x[0], x[1]))
    ties = [x for x in scored if x[0] <= crit + COST_TIE * abs(crit)]
    _, _, variant, best = min(ties, key=lambda x: x[1])
    return replace(best, variant=variant, nfev=sum(f.nfev for _, f in fits))


def _starts(cause: str, start: dict[str, float], more_starts: Sequence[dict[str, float]],
            extra_names: list[str], base_values: dict[str, float],
            log_spreads: Sequence[float]) -> list[dict[str, float]]:
    """The starts of a refit: ``start`` (the same object, so a later change to it counts)
    and each of ``more_starts`` that differs from it in a positive extra parameter; for
    the lognormal density the base solution mapped into (10): the fitted normal's mean
    and variance, and the same mean at fixed b values (multi-start)."""
    if cause == "lognormal_coercivity":
        return [{**start, **st} for st in lognormal_starts(base_values, log_spreads)]
    starts = [start]
    for more in more_starts:
        st = dict(start)
        st.update({k: v for k, v in more.items() if k in extra_names and v > 0})
        if st != start:
            starts.append(st)
    return starts


def _better_of(best, best_params, errors: list[str], other):
    """(best, its parameters) of the incumbent and ``other`` (a :func:`_best_of_starts`
    triple, whose errors are appended to ``errors``)."""
    more, more_params, more_errors = other
    errors += more_errors
    if more is not None and (best is None or lower_cost(more, best)):
        return more, more_params
    return best, best_params


def _fit_one(cause: str, fp: Fingerprint, setup: _Setup, base: _Base, extra,
             more_starts: Sequence[dict[str, float]] = (),
             start_values: dict[str, float] | None = None) -> _Fitted:
    """Refit one extension with extra parameters ``extra``: (values, nfev, parameters).

    On the parametric base the M parameters are refitted with the extra ones; on the
    nonparametric base the relay weights stay and only the extra ones are fitted.  An
    extension that nests its base (every one but the lognormal density, which replaces
    the normal one) is also refitted from the base solution with its extra parameters
    off whenever its own starts end no better than the base (always on the
    nonparametric base): the refit is never worse than the base.
    """
    s, quad, train = setup.settings, setup.quad, setup.train
    replaces = {r for p in parts(cause) for r in CATALOGUE[p].replaces}
    static = base.static
    start = dict(base.values)
    local_guess = dict(setup.guess)
    for x in extra:
        local_guess[x.name] = x.bounds(train, base.values, fp)
        start[x.name] = local_guess[x.name].initial
    if start_values:
        start.update({k: v for k, v in start_values.items() if k in start})
    extra_names = [x.name for x in extra]
    m_names = [] if static is not None else [n for n in BASE_NAMES if n not in replaces]
    if cause == "quartic_magnetostriction":
        # only the strain relation changes: the M parameters stay those of the base fit
        # and gamma_1, gamma_2 are a linear least-squares fit
        values = dict(base.values)
        values.update(strain_fit(cause, base.values, train, quad, static=static))
        return _Fitted(values, 1, _fit_parameters(local_guess, start, extra_names),
                       k_extra=len(extra))
    starts = _starts(cause, start, more_starts, extra_names, base.values,
                     s.lognormal_log_spreads)
    if cause == "thermal_relaxation":
        from hystctl.diagnosis.thermal import scan_start, thermal_parameters

        density = static if isinstance(static, NonparametricRelayModel) else None
        for name, b in thermal_parameters(train, base.values, density).items():
            local_guess[name] = b
            start[name] = scan_start(train, base.values, b, quad, static=density)
            extra_names = extra_names + [name]
    names = m_names + extra_names
    fixed = {**_M_FIXED, **({k: v for k, v in base.values.items() if k != STRAIN_NAME}
                            if static is not None else {})}
    best, best_params, errors = _best_of_starts(cause, starts, local_guess, names, train,
                                                quad, fixed, s, static)
    if not replaces and (static is not None or best is None
                         or not lower_cost(best, base.cost)):
        # never worse than the base: the extension nests the base model at its extra
        # parameters' "off" value, so refit from there (base solution mapped in)
        nested = dict(base.values)
        for name in extra_names:
            b = local_guess[name]
            nested[name] = 0.0 if not b.log and b.lower < 0.0 < b.upper else b.lower
        best, best_params = _better_of(best, best_params, errors, _best_of_starts(
            cause, [nested], local_guess, names, train, quad, fixed, s, static))
    if replaces and static is None and cause == "lognormal_coercivity" and (
            best is None or not lower_cost(best, base.cost)):
        # the mapping from the fitted normal is not exact (a normal truncated at H_c = 0
        # has no lognormal twin): fall back on global starts from the data alone
        best, best_params = _better_of(best, best_params, errors, _best_of_starts(
            cause, [{**start, **st} for st in global_lognormal_starts(
                train, s.lognormal_log_spreads)], local_guess, names, train, quad, fixed, s))
    if best is None:
        raise FitError(errors[0])
    best = restarted_fit(lambda v: build_model(cause, v, quad, static=static), best, train,
                         min(s.restarts, 1) if cause == "thermal_relaxation" else s.restarts,
                         s.max_nfev, fixed)
    values = {**best.fixed, **best.values}
    if setup.use_strain:
        values.update(strain_fit(cause, values, train, quad, static=static))
    elif STRAIN_NAME in base.values:
        values[STRAIN_NAME] = base.values[STRAIN_NAME]
    return _Fitted(values, best.nfev, best_params,
                   k_extra=len(extra_names) - len(replaces), cost=best.cost)


def _best_of_starts(cause, starts, local_guess, names, train, quad, fixed, settings,
                    static=None):
    """Fit ``cause`` from each start: (best FitResult or None, its parameters, errors)."""
    best, best_params, errors = None, None, []
    for st in starts:
        params = _fit_parameters(local_guess, st, names)
        try:
            res = fit_model(
                lambda v: build_model(cause, v, quad, static=static), params, train,
                use_strain=False, max_nfev=settings.max_nfev, fixed=fixed, lattice=None,
            )
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if best is None or lower_cost(res, best):
            best, best_params = res, params
    return best, best_params, errors


def _stuck_base(setup: _Setup, base: _Base, accepted: Sequence[Candidate]):
    """Was the base fit stuck?  Refit the base from each accepted parametric extension's
    solution mapped back to the base coordinates; return a start with a lower base cost
    (by more than 0.1 %), or None."""
    s, quad = setup.settings, setup.quad
    better = None
    for c in accepted:
        if c.static_base != "parametric" or c.cause not in CAUSES:
            continue
        try:
            res = fit_model(
                lambda v: build_model(NONE, v, quad),
                _fit_parameters(setup.guess, base_coordinates(c.cause, c.values),
                                list(BASE_NAMES)),
                setup.train, use_strain=False, max_nfev=s.max_nfev, fixed=_M_FIXED,
                lattice=None)
            res = restarted_fit(lambda v: build_model(NONE, v, quad), res, setup.train,
                                s.restarts, s.max_nfev, _M_FIXED)
        except HystctlError:
            continue
        if res.cost < base.cost * (1.0 - 1e-3) and (better is None or lower_cost(res, better)):
            better = res
    return None if better is None else dict(better.values)


def _adequacy(fit: ModelFit, who: str, noise_M: float, noise_rho: float) -> str:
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


def explain(best: Candidate | None, accepted: Sequence[Candidate], also: Sequence[AlsoCause],
            candidates: Sequence[Candidate], base: _Base, extended: ModelFit,
            ev: EvidenceSummary | None, settings: DiagnosisSettings) -> str:
    """Stage 7: the one-paragraph evidence a person reads."""
    hints = (f"; the model-free evidence hints {', '.join(ev.hinted)}" if ev is not None
             and ev.hinted else "")
    if best is not None:
        others = [c.cause for c in accepted if c is not best and c.cause not in
                  {a.cause for a in also if a.accepted}]
        on_np = best.static_base == "nonparametric"
        return (
            f"{best.cause} explains the discrepancy: {best.reason}"
            + ((" (tested on the nonparametric static density, which itself improved on "
                "the parametric base)" if "density refitted" not in best.variant else
                " (tested on a nonparametric static density, its weights refitted with "
                f"{best.cause}'s parameters: the parametric base could not carry them)")
               if on_np else "")
            + (f"; its fit also removes the fingerprints of "
               f"{', '.join(x for x in best.explains if x != best.cause)}"
               if len(best.explains) > 1 else "")
            + "".join(f"; also {a.cause}: {a.detail}" for a in also if a.accepted)
            + (f"; also accepted alone but not adding on top or ranked lower: "
               f"{', '.join(dict.fromkeys(others))}" if others else "")
            + hints
            + _adequacy(extended, "the extended model's", base.noise_M, base.noise_rho)
            + (f"; accepted in the misfit-dominated regime (no measurable noise floor: a "
               f"held-out gain >= {settings.misfit_gain:.0%} on every held-out file, or the "
               "model-free evidence and a smaller gain, replaced the noise-floor z and BIC "
               "margin)" if base.misfit else "")
            + "."
        )
    untestable = [c.cause for c in candidates if c.status == "untestable"]
    failed = [c.cause for c in candidates if c.status == "failed"]
    return (
        f"No extension earns its keep: the base model's held-out RMSE is "
        f"{base.fit.holdout_rmse:.2%} of range"
        + ("" if not untestable else
           f"; untestable here: {', '.join(dict.fromkeys(untestable))} (see the table for "
           "what each needs)")
        + ("" if not failed else f"; failed fits: {', '.join(dict.fromkeys(failed))}")
        + hints
        + _adequacy(base.fit, "the base model's", base.noise_M, base.noise_rho)
        + (f"; misfit-dominated (no measurable noise floor): every testable cause was "
           f"refitted and none gained {settings.misfit_gain:.0%} on every held-out file"
           if base.misfit else "")
        + "."
    )


#: Causes tested again on the nonparametric static base once it is accepted (the
#: thermal kernel needs the parametric densities; the densities are the base itself).
ON_NONPARAMETRIC = ("rate_dependence", "quartic_magnetostriction", "sensor_delay",
                    "sensor_offset")


def _with_static_checks(setup: _Setup, settings: DiagnosisSettings, cache: dict):
    """``setup`` with the static validation, and (report check, its note).

    The static bases are compared on loops they were not fitted to: on the training
    files for the decision (held-out files steer nothing), on every file for the
    report.  Computed once and kept in ``cache`` for a redo (no parametric base in it);
    only the density_shape candidate uses it, so it is not computed when that is not
    asked for.
    """
    if "static" not in cache and DENSITY_SHAPE not in settings.causes:
        skipped = (None, f"not run ({DENSITY_SHAPE} is not among the causes tested)")
        cache["static"] = (skipped, skipped)
    if "static" not in cache:
        sym = settings.symmetric_density
        cache["static"] = (validate_static(setup.train, setup.quad, settings.max_nfev, sym),
                           validate_static(setup.experiments, setup.quad, settings.max_nfev,
                                           sym))
    (train_check, _), (report_check, report_note) = cache["static"]
    setup = replace(setup, static_check=train_check, static_hint=report_check is not None
                    and report_check.better_base == "nonparametric")
    return replace(setup, cache=cache), report_check, report_note


def _figure_data(base: _Base, extended, candidates: list, quad) -> dict:
    """What the figures show: per-file signals, the static structure, the untestable."""
    fp_data = fingerprint_data(base.st + base.sh, extended, quad)
    try:
        # the lognormal fingerprint's own view: binned residual per branch (training)
        centres, up, down, z = static_structure(base.st)
        fp_data["static"] = {"H": centres, "rising": up, "falling": down, "z": z}
    except (ValueError, ArithmeticError):
        pass
    fp_data["untestable"] = {c.cause: c.reason for c in candidates if c.status == "untestable"}
    return fp_data


def diagnose(
    experiments: Sequence[Experiment],
    settings: DiagnosisSettings | None = None,
    progress: Callable[[int], None] | None = None,
    _extra_starts: Sequence[dict[str, float]] = (),
    _cache: dict | None = None,
) -> DiagnosisResult:
    """Fit the base model, collect the evidence, test every candidate, choose one or ``none``.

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
    setup = _prepare(experiments, settings)
    base = fit_base(setup, _extra_starts, tick)
    ev, ev_note = collect_evidence(setup)
    cache = {} if _cache is None else _cache
    setup, report_check, report_note = _with_static_checks(setup, settings, cache)
    candidates = [_evaluate(c, setup, base, ev, tick) for c in CANDIDATES]
    candidates += _pair_candidates(candidates, setup, base, ev, tick)
    _mark_explains(candidates, settings)
    _static_leaves_drift(candidates, settings)
    accepted = [c for c in candidates if c.accepted]
    if accepted and not _extra_starts:
        start = _stuck_base(setup, base, accepted)
        if start is not None:
            # the comparison was unfair to the base: redo the diagnosis from that start
            again = diagnose(experiments, settings, progress, _extra_starts=[start],
                             _cache=cache)
            again.seconds = _time.perf_counter() - t_start
            return again
    dens = next((c for c in candidates if c.cause == DENSITY_SHAPE and c.accepted), None)
    np_base = _as_base(setup, dens) if dens is not None else None
    np_rows = _rows_on(np_base, setup, ev, tick) if np_base is not None else []
    if dens is None:
        dens, np_base, np_rows = _provisional_density(candidates, setup, ev, tick)
    joint = [] if any(c.accepted for c in np_rows) else _joint_density_rows(
        candidates, setup, ev, tick)
    np_rows = np_rows + [row for _, row in joint]
    best = rank(candidates, np_rows, ev)
    np_base = next((b for b, row in joint if row is best), np_base)
    also: list[AlsoCause] = []
    extended = base.fit
    cause = best.cause if best is not None else NONE
    on_np = best is not None and best.static_base == "nonparametric"
    if on_np and np_base is not None and np_base.dynamic is None:
        also.append(AlsoCause(DENSITY_SHAPE, True, f"the static base: {dens.reason}",
                              dens.gain, dens.holdout_z))
    if best is not None and len(parts(best.cause)) > 1:
        # an accepted pair: the primary part is the cause, the other is in also
        cause, entry = _split_pair(best, np_rows if on_np else candidates, setup)
        also.append(entry)
        extended = best.fit
    elif best is not None:
        pool = np_rows if on_np else candidates
        more, final = also_causes(setup, best, pool, np_base if on_np else base, ev)
        also += more
        extended = final.fit
    for c in candidates + np_rows:
        c.train_signals = None
    gain = (float(np.clip(1.0 - extended.holdout_rmse / base.fit.holdout_rmse, 0.0, 1.0))
            if best is not None and base.fit.holdout_rmse > 0 else 0.0)
    gain_channel = float(np.clip(best.gain, 0.0, 1.0)) if best is not None else 0.0
    text = explain(best, accepted + [c for c in np_rows if c.accepted], also,
                   candidates + np_rows, base, extended, ev, settings)
    fp_data = _figure_data(base, extended, candidates, setup.quad)
    return DiagnosisResult(
        cause=cause, evidence=text,
        holdout=[file_label(e) for e in setup.hold], holdout_reason=setup.hold_reason,
        training=[file_label(e) for e in setup.train], base=base.fit, extended=extended,
        candidates=candidates + np_rows, gain=gain, gain_channel=gain_channel,
        noise_M=base.noise_M, noise_rho_M=base.noise_rho,
        regime="misfit-dominated" if base.misfit else "noise floor",
        experiments=setup.experiments, fingerprints=fp_data, settings=settings,
        seconds=_time.perf_counter() - t_start, also=also,
        static_base="nonparametric" if on_np or cause == DENSITY_SHAPE else "parametric",
        model_free=ev, model_free_note=ev_note, static_validation=report_check,
        static_validation_note=report_note,
    )


def _rows_on(base: _Base, setup: _Setup, ev: EvidenceSummary | None,
             tick: Callable[[int], None]) -> list[Candidate]:
    """The causes of :data:`ON_NONPARAMETRIC` and their pairs, evaluated on ``base``."""
    rows = [_evaluate(c, setup, base, ev, tick) for c in ON_NONPARAMETRIC]
    return rows + _pair_candidates(rows, setup, base, ev, tick)


def _provisional_density(candidates: Sequence[Candidate], setup: _Setup,
                         ev: EvidenceSummary | None, tick: Callable[[int], None]):
    """The general density as a base when its fingerprint gate alone failed, if a cause
    accepted on it confirms it: (density, its base, the rows on it).

    A sensor or dynamic effect leaves loop-shape structure that no static density can
    remove, so on a base that misfits the static loop (a Jiles-Atherton loop, a
    measured one) the density passes every gate but its static fingerprint, and the
    effect cannot be seen on the parametric base for that misfit.  The density is
    then kept as a provisional base, and the causes of :data:`ON_NONPARAMETRIC` are
    tested on it.  One accepted there confirms it if the model-free evidence backs
    that cause (:func:`_backed`: hinted, its loop-area and lag gates passed), or if
    the density's static fingerprint, computed on the combined model's residuals, is
    gone by the rule of :func:`fingerprint_gone` against its value on the parametric
    base.  Unconfirmed, the density stays rejected and the rows on it are returned
    rejected (reported, never named): (None, None, rows).
    """
    d = next((c for c in candidates if c.cause == DENSITY_SHAPE and c.status == "rejected"
              and c.gates and {g.name for g in c.gates if not g.passed} in (
                  {"fingerprint"}, {"hold_drift"}, {"fingerprint", "hold_drift"})), None)
    if d is None or d.train_signals is None:
        return None, None, []
    prov = _as_base(setup, d)
    rows = _rows_on(prov, setup, ev, tick)
    confirming = []
    for r in rows:
        if not r.accepted:
            continue
        after = (_fingerprint(DENSITY_SHAPE, r.train_signals).statistic
                 if r.train_signals is not None else math.inf)
        if fingerprint_gone(d.fingerprint, after, setup.settings) or _backed(r, ev):
            confirming.append((r, after))
        else:
            r.status = "rejected"
            r.reason += (f"; on a provisional density base: it neither takes the "
                         f"density's static fingerprint ({d.fingerprint:.1f} -> "
                         f"{after:.1f}) nor has the model-free evidence's backing")
    if not confirming:
        return None, None, rows  # reported, all rejected: the density stays rejected
    r, after = min(confirming, key=lambda x: (not _backed(x[0], ev), x[1]))
    how = ("the model-free evidence backs it" if _backed(r, ev) else
           f"it takes the density's static fingerprint ({d.fingerprint:.1f} -> {after:.1f})")
    d.status = "accepted"
    d.gates = tuple(Gate(g.name, True, f"{g.detail}, left to {r.cause} on this base "
                         f"({how})") if g.name in ("fingerprint", "hold_drift") else g
                    for g in d.gates)
    d.reason = (f"held-out RMSE -{d.gain:.0%}; the static base of {r.cause} ({how}); "
                f"alone its fingerprint stays ({d.fingerprint:.1f} -> {d.fingerprint_after:.1f})")
    return d, prov, rows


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
    quad: QuadratureSettings, static: HysteresisModel | None = None,
) -> dict[str, float]:
    """Linear least squares of the strain on the model's M: zeta (and gamma_2 for quartic).

    lambda = zeta M^2 (+ gamma_2 M^4) is linear in its coefficients once M is
    given, so these need no iterative fit [1, m^4/A^4].
    """
    quartic = "quartic_magnetostriction" in parts(cause)
    model = build_model(cause, {**values, STRAIN_NAME: values.get(STRAIN_NAME, 1e-15),
                                **({"quartic_coefficient": 0.0} if quartic else {})}, quad,
                        static=static)
    ms, ss = [], []
    for e in train:
        if e.strain is None:
            continue
        m = model.magnetization(e.field, e.time)
        if "sensor_offset" in parts(cause):
            # the strain follows the true magnetization, not the offset reading
            m = m - values["offset"]
        ms.append(m)
        ss.append(e.strain)
    if not ms:
        return {}
    m = np.concatenate(ms)
    y = np.concatenate(ss)
    cols = [m**2] + ([m**4] if quartic else [])
    a = np.column_stack(cols)
    scale = np.sqrt(np.sum(a**2, axis=0))
    scale[scale == 0] = 1.0
    coef = np.linalg.lstsq(a / scale, y, rcond=None)[0] / scale
    out = {STRAIN_NAME: float(abs(coef[0])) or 1e-15}
    if quartic:
        if coef[0] <= 0:
            raise FitError("the strain fit gives zeta <= 0 with a quartic term; the strain "
                           "is not a magnetostriction lambda = gamma_1 M^2 + gamma_2 M^4")
        out["quartic_coefficient"] = float(coef[1])
    return out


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
        if evidence.closed_cycles(e.field):
            # energy per cycle on the complete cycles, as the model-free evidence measures it
            d["energy_model"] = evidence.cycle_energy(e.field, s.m_model)
            if ext_m is not None:
                d["energy_extended"] = evidence.cycle_energy(e.field, ext_m)
        out["files"][file_label(e)] = d
    return out


def loop_area(h: np.ndarray, m: np.ndarray) -> float:
    """Enclosed area |closed integral of M dH| over the last drive period, approximated
    by the whole signal's |sum M dH| [A^2/m^2] (energy loss per volume / mu0)."""
    return float(abs(np.sum(0.5 * (m[1:] + m[:-1]) * np.diff(h))))
