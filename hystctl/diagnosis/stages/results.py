"""The records a diagnosis passes between its stages and returns.

* :class:`FoldScores` -- one model's leave-one-file-out residuals (:mod:`~.stages.folds`);
* :class:`Judgement` -- a candidate against its reference under the decision rule
  (:mod:`~.stages.rule`);
* :class:`ModelFit` -- a fitted model: values, training and held-out RMSEs, residuals;
* :class:`Gate` -- one named acceptance test and its outcome;
* :class:`Candidate` -- one row of the candidate table (status, reason, statistics,
  gates; the stages fill it in as the candidate is evaluated and decided on);
* :class:`AlsoCause` -- a further cause fitted on top of the primary one;
* :class:`DiagnosisResult` -- what :func:`hystctl.diagnosis.engine.diagnose` returns,
  with ``summary()`` (the ``--json`` object).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hystctl.diagnosis.catalogue import BASE_NAMES, STRAIN_NAME
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.diagnosis.static import StaticValidation
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel


@dataclass(frozen=True)
class FoldScores:
    """One model's held-out residuals, file by file.

    Attributes
    ----------
    labels : tuple of str
        The files, in canonical order [-].
    blocks : ndarray, shape (files, BLOCKS)
        Sum of squared scaled residuals of each block of each held-out file [1].
    method : str
        How each file's prediction was made, in words [-].
    noise : ndarray or None, shape (files,)
        The sum of squares measurement noise alone would leave in each file: its samples
        times the square of the noise sigma of its held-out residual, from the
        residual's differences (:func:`~hystctl.diagnosis.statistics.difference_noise`,
        which a smooth misfit and steep switching do not inflate) [1].
    controls : tuple of (str, str, ndarray, ndarray)
        The negative controls of the cause (``Cause.control``): for each variant of
        each, what the control does, the variant's label, the same held-out block sums
        with the variant's prediction of each file it changes (a file it leaves alone
        keeps its residual) and which files it changes [-, -, 1, -].
    """

    labels: tuple[str, ...]
    blocks: np.ndarray
    method: str
    noise: np.ndarray | None = None
    controls: tuple[tuple[str, str, np.ndarray, np.ndarray], ...] = ()

    @property
    def sse(self) -> np.ndarray:
        """Sum of squared held-out residuals of each file [1]."""
        return self.blocks.sum(axis=1)


@dataclass(frozen=True)
class Judgement:
    """A candidate against its reference under the rule.

    Attributes
    ----------
    reference : str
        What it was compared with, in words [-].
    gain : float
        Held-out gain G over every file, pooled [1].
    low, high : float
        The central 90 % bootstrap interval of G [1].
    bound : float
        The bootstrap quantile the rule tests against zero, at tail ``level`` [1].
    level : float
        Its tail probability, ``ALPHA / STRICTER**len(contrary)`` [1].
    min_gain : float
        What ``gain`` must reach [1].
    contrary : tuple of str
        The contrary evidence (failed gates of :data:`CONTRARY`) [-].
    per_file : dict
        File -> its own held-out gain [1].
    method : str
        How the held-out predictions were made [-].
    rests_on : str
        The file whose removal from the evaluation lowers the gain most ("" with one
        file) [-].
    without : float
        The gain over the other files [1].
    without_bound : float
        Its bootstrap quantile at ``level`` [1].
    support : tuple of str
        The supporting evidence (the model-free evidence hints the cause) [-].
    effect : float
        The size of the improvement in noise sigmas, reported beside the gain (not part
        of the rule): on the file where it is largest, the root of the held-out sum of
        squares the candidate removes per sample over the reference's noise variance
        (``nan`` without a noise estimate).  A gain on a base that misfits by far more
        than the noise can be a large effect in sigmas and a small share of the misfit;
        measured on the sweep's sets it does not separate the effects from the foreign
        nulls' slivers (docs/diagnosis.md) [1].
    confined : tuple of str
        The files the cause's physics confines its effect to (its ``shows_in``: the
        holds of creep, the minor loops of a density's shape); the gain may rest on one
        of them [-].
    control : Judgement or None
        The row's judgement against its cause's negative control (``Cause.control``:
        the same held-out predictions with what is distinctive of the cause taken out,
        over the files that changes,
        :func:`~hystctl.diagnosis.stages.rule.against_control`); the row clears only if
        it passes this (:attr:`control_passed`) [-].
    refutation : bool
        This judgement is a refutation test of a row's control (``Control.refutes``):
        the control judged as the candidate, the row as its reference [-].
    """

    reference: str
    gain: float
    low: float
    high: float
    bound: float
    level: float
    min_gain: float
    contrary: tuple[str, ...]
    per_file: dict[str, float]
    method: str
    rests_on: str = ""
    without: float = math.nan
    without_bound: float = math.nan
    support: tuple[str, ...] = ()
    effect: float = math.nan
    confined: tuple[str, ...] = ()
    control: Judgement | None = None
    refutation: bool = False

    @property
    def one_file(self) -> bool:
        """The gain rests on one file: without it, no gain is distinguishable [-]."""
        return bool(self.rests_on) and not self.without_bound > 0.0

    @property
    def clears_reference(self) -> bool:
        """The candidate clears the rule against its reference, its control aside [-]."""
        return bool(self.gain >= self.min_gain and self.bound > 0.0 and not self.one_file)

    @property
    def cleared(self) -> bool:
        """The candidate clears the rule: against its reference and its control [-]."""
        return self.clears_reference and (self.control is None or self.control.control_passed)

    @property
    def control_passed(self) -> bool:
        """As a row's control, the row passes it: a control to beat when the row cleared
        it; a refutation (:attr:`refutation`) when the control did not clear against the
        row [-]."""
        return self.clears_reference != self.refutation

    def line(self) -> str:
        """One line: the gain, its interval, and where it stands against the rule."""
        against = (f"; contrary evidence: {', '.join(self.contrary)}" if self.contrary
                   else "") + (f"; supporting evidence: {', '.join(self.support)}"
                               if self.support else "")
        ctrl = self.control
        if self.cleared:
            verdict = "clears the rule" + (
                f" (its gain may rest on {', '.join(self.confined)}: its physics confines "
                "it there)" if self.confined else "") + (
                "" if ctrl is None else
                f"; {ctrl.reference} no better {ctrl.gain:+.1%} (its quantile "
                f"{ctrl.bound:+.1%})" if ctrl.refutation else
                f"; against {ctrl.reference} {ctrl.gain:+.1%} (its quantile "
                f"{ctrl.bound:+.1%})")
        elif self.clears_reference and ctrl is not None and ctrl.refutation:
            verdict = ("does not clear the rule: the held-out data refute what is "
                       f"distinctive of it ({ctrl.reference} predicts the files that "
                       f"changes better, {ctrl.gain:+.1%}, 90 % interval {ctrl.low:+.1%} "
                       f"to {ctrl.high:+.1%}, its quantile {ctrl.bound:+.1%})")
        elif self.clears_reference and ctrl is not None:
            verdict = ("does not clear the rule: its gain does not come from its physics "
                       f"(against {ctrl.reference}, over the files that changes, "
                       f"{ctrl.gain:+.1%}, 90 % interval {ctrl.low:+.1%} to {ctrl.high:+.1%}, "
                       f"its quantile {ctrl.bound:+.1%})")
        elif self.gain < self.min_gain:
            verdict = f"does not clear the rule: gain under {self.min_gain:.0%}"
        elif not self.bound > 0.0:
            verdict = "does not clear the rule: not distinguishable from no gain"
        else:
            verdict = (f"does not clear the rule: the gain rests on {self.rests_on} "
                       f"(over the other files {self.without:+.1%}, its quantile "
                       f"{self.without_bound:+.1%})")
        return (f"held-out gain over every file {self.gain:+.1%} (90 % interval "
                f"{self.low:+.1%} to {self.high:+.1%}) against {self.reference}; "
                f"{verdict} (its {self.level:.2g} quantile {self.bound:+.1%}{against})")

    def row(self) -> dict:
        """The JSON row."""
        return {"reference": self.reference, "gain": self.gain, "interval": [self.low,
                self.high], "bound": self.bound, "level": self.level,
                "min_gain": self.min_gain, "contrary": list(self.contrary),
                "cleared": self.cleared, "per_file": dict(self.per_file),
                "method": self.method, "rests_on": self.rests_on,
                "support": list(self.support),
                "without": self.without, "without_bound": self.without_bound,
                "effect": self.effect, "confined": list(self.confined),
                "control": None if self.control is None else self.control.row(),
                "refutation": self.refutation}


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
    favours : str
        The cause the failed test's evidence prefers instead (the lag test's preferred
        cause), or "" [-].  Once that cause is in the model, the failure says nothing
        against adding this one on top (:func:`~.stages.rule.contrary_evidence`).
    """

    name: str
    passed: bool
    detail: str
    favours: str = ""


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
    #: the decision rule's verdict against its reference (:mod:`~.stages.rule`)
    judgement: Judgement | None = None
    #: its leave-one-file-out scores (:mod:`~.stages.folds`)
    folds: FoldScores | None = field(default=None, repr=False)
    #: the reference's scores it was judged against
    reference: FoldScores | None = field(default=None, repr=False)
    #: the density's smoothness penalty (``density_shape``) [1]
    penalty: float | None = None
    #: supporting evidence for the rule (the model-free evidence hints the cause)
    support: tuple[str, ...] = ()
    #: a row on a relay density: the rule's verdict of its own scores against the
    #: parametric base's (:func:`~.stages.judging.against_parametric`)
    vs_base: Judgement | None = None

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
            "rule": self.judgement.row() if self.judgement is not None else None,
        }


@dataclass
class DiagnosisResult:
    """Outcome of :func:`hystctl.diagnosis.engine.diagnose`.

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
        Relative reduction of the held-out RMSE by the chosen model (the primary cause
        and its accepted ``also`` causes) against the parametric base, every file held
        out in turn (the decision rule's gain, composed over its steps), in [0, 1] [1].
    gain_split : float
        The same on the default held-out files alone (``holdout``), all channels, as
        ``base`` and ``extended`` report it [1].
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
        The primary cause's rule gain on the channel its extension changes (the strain
        law at the measured M for a quartic term; M otherwise) [1].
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
    gain_split: float = 0.0

    def verdicts(self) -> list[dict]:
        """Every candidate against the rule: cause, base, gain, interval, contrary
        evidence, per-file gains and, in one line, why it won or lost [-]."""
        return [verdict(c, self) for c in self.candidates]

    def summary(self) -> dict:
        """The ``--json`` object."""
        return {
            "cause": self.cause,
            "verdicts": self.verdicts(),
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
            "gain_split": self.gain_split,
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


def _why(c: Candidate, result: DiagnosisResult) -> str:
    """One line: why ``c`` is, or is not, the verdict."""
    j = c.judgement
    named = {result.cause, *(a.cause for a in result.also if a.accepted)}
    if j is None:
        return f"{c.status}: {c.reason}"
    if c.cause == result.cause or (c.cause in named and c.accepted):
        return "the verdict: cleared the rule with the largest gain" if \
            c.cause == result.cause else "named in also: cleared the rule on top of the cause"
    if not j.cleared:
        return j.line().split("; ", 1)[1] if "; " in j.line() else j.line()
    chosen = next((x for x in result.candidates if x.cause == result.cause
                   and x.judgement is not None), None)
    if chosen is not None and chosen is not c:
        return (f"cleared the rule, but {result.cause} predicts the held-out files better "
                f"(gain {chosen.judgement.gain:+.1%} against {chosen.judgement.reference})")
    return "cleared the rule, but added nothing on top of the cause"


def verdict(c: Candidate, result: DiagnosisResult) -> dict:
    """The rule's row of one candidate (:meth:`DiagnosisResult.verdicts`)."""
    j = c.judgement
    return {"cause": c.cause, "static_base": c.static_base, "status": c.status,
            "against": j.reference if j else None, "gain": j.gain if j else None,
            "interval": [j.low, j.high] if j else None, "level": j.level if j else None,
            "bound": j.bound if j else None, "contrary": list(j.contrary) if j else [],
            "per_file": dict(j.per_file) if j else {},
            "effect_sigmas": j.effect if j else None,
            "control": j.control.row() if j and j.control else None, "why": _why(c, result)}
