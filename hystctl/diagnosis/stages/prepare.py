"""Stage 0: the data set, the held-out split, the scorer and the fold-free checks.

* :func:`prepare` -- files sorted by name (:func:`canonical_order`), the data checks
  (:func:`check_dataset`: one material, two or more files, enough samples), the held-out
  files (:func:`choose_holdout`: the fastest drive, the smallest loop and a dwell, or
  the smallest loop without frequencies; ``holdout`` patterns override), the starting
  values; returns the :class:`Setup` every later stage reads.
* :class:`Scorer` and the scoring helpers: scaled residuals (M over the data set's M
  range, strain over its strain range, ranges over every file), RMSEs
  (:func:`model_fit`: a model's :class:`~hystctl.diagnosis.stages.results.ModelFit` and
  signals on the training and held-out files), the training statistics
  (:func:`training_stats`), the cost a refit minimized (:func:`refit_costs`), the
  channel an extension changes (:func:`channel`) and the pooled held-out gain, paired z
  and files not improved (:func:`heldout_stats`).
* :func:`with_static_checks` -- the leave-one-loop-out static validation
  (:func:`validate_static`) on the training files (the decision) and on every file (the
  report, a nomination hint), cached for a redo.
* :func:`collect_evidence` -- the model-free evidence on every file (stage 2).
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath

import numpy as np

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    DENSITY_SHAPE,
    STRAIN_NAME,
    Bounds,
    Signals,
    build_model,
    changes_strain_law,
    dwell_segments,
    initial_guess,
    signals,
    strain_only,
)
from hystctl.diagnosis.coordinates import clamped_holds
from hystctl.diagnosis.density import DensitySettings
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.results import ModelFit
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.diagnosis.static import StaticValidation, static_validation
from hystctl.diagnosis.statistics import improvement_z
from hystctl.errors import DiagnosisError, FitError
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.parameters import QuadratureSettings

MIN_SAMPLES_PER_FILE = 20


MIN_TRAINING_SAMPLES = 200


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
        return _holdout_by_patterns(experiments, patterns)
    timed = [i for i, e in enumerate(experiments)
             if e.time is not None and e.frequency is not None and e.frequency > 0]
    freqs = {experiments[i].frequency for i in timed}
    dwells = [i for i, e in enumerate(experiments)
              if e.time is not None and dwell_segments(e)]
    if len(freqs) >= 2:
        return _holdout_by_rate(experiments, timed, freqs, dwells)
    amps = [float(np.ptp(e.field)) for e in experiments]
    i = int(np.argmin(amps))
    return [i], (
        "the smallest-amplitude loop: fit the larger loops and predict the small one "
        "(no set of frequencies to extrapolate in)"
    )


def _holdout_by_patterns(experiments: Sequence[Experiment], patterns: Sequence[str]
                         ) -> tuple[list[int], str]:
    """The files ``--holdout`` names: some, not all."""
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


def _holdout_by_rate(experiments: Sequence[Experiment], timed: list[int], freqs: set,
                     dwells: list[int]) -> tuple[list[int], str]:
    """The widest loop at the highest drive frequency, with the smallest-amplitude loop
    (4+ other timed loops) and a dwell file (2+ others) too."""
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


class Scorer:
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


def model_fit(
    cause: str, values: dict[str, float], quad: QuadratureSettings, scorer: Scorer,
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


def refit_costs(cause: str, scorer: Scorer, sigs: Sequence[Signals],
                 base_sigs: Sequence[Signals]) -> tuple[float, float]:
    """The training cost a refit minimized, for it and for its base (issue 10, item 5).

    Every refit fits the M parameters on M alone (then the strain law by linear least
    squares on the fitted M), so its cost is the scaled M residual's sum of squares;
    the quartic strain law keeps M and refits only the strain, so it is judged on both
    channels.  The combined cost of an M refit can rise a little with the strain
    channel, which its optimizer never saw: no failure.
    """
    if changes_strain_law(cause):
        return training_stats(scorer, sigs)[0], training_stats(scorer, base_sigs)[0]

    def m_cost(ss):
        return float(sum(np.sum(scorer.scaled(s)[0] ** 2) for s in ss))  # the M part

    return m_cost(sigs), m_cost(base_sigs)


def training_stats(scorer: Scorer, sigs: Sequence[Signals]) -> tuple[float, int, list]:
    parts = [p for s in sigs for p in scorer.scaled(s)]
    allr = np.concatenate(parts)
    return float(allr @ allr), int(allr.size), parts


#: The held-out channel of a strain law alone: the law evaluated at the measured M.
STRAIN_LAW = "strain law at the measured M"


def channel(cause: str, setup: Setup) -> tuple[slice | str, str]:
    """The channel an extension changes and its label.

    A quartic term changes the strain law lambda(M) only.  Its held-out test
    evaluates the law at the measured M (the same M for the base and the
    extension, so a paired comparison): at the model's M the strain residual also
    carries the static loop's M misfit, which on a misfitting base (a
    Jiles-Atherton loop, a measured one) hides a better law.
    """
    if strain_only(cause):
        return STRAIN_LAW, STRAIN_LAW
    return slice(None), "M and strain" if setup.use_strain else "M"


def _held_parts(sc: Scorer, s: Signals, ch: slice | str) -> list[np.ndarray]:
    if ch != STRAIN_LAW:
        return sc.scaled(s)[ch]
    e = s.experiment
    if e.strain is None or s.strain_at_data is None or sc.s_range <= 0:
        return []
    return [(e.strain - s.strain_at_data) / sc.s_range]


def heldout_stats(setup: Setup, ref_sh, sh, ch) -> tuple[float, float, list[str]]:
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


@dataclass(frozen=True)
class Setup:
    """What every stage needs: the files, the split, the scorer and the starting values."""

    experiments: list[Experiment]
    train: list[Experiment]
    hold: list[Experiment]
    hold_reason: str
    scorer: Scorer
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
    #: the files as measured (``experiments`` has a noisy field denoised for the model);
    #: the model-free evidence reads these; None: the same as ``experiments``
    measured: list[Experiment] | None = None

    @property
    def static_backed(self) -> bool:
        """The training loops' leave-one-loop-out validation prefers the density."""
        return self.static_check is not None and self.static_check.better_base == \
            "nonparametric"


def prepare(experiments: Sequence[Experiment], settings: DiagnosisSettings) -> Setup:
    """Stage 0: canonical order, data checks, the held-out split and starting values;
    on a record with field noise, each hold's field is its median
    (:func:`~hystctl.diagnosis.coordinates.clamped_holds`)."""
    measured = canonical_order(experiments)
    experiments = [clamped_holds(e) for e in measured]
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
    return Setup(experiments, train, hold, hold_reason, Scorer(experiments),
                  initial_guess(train), use_strain,
                  list(BASE_NAMES) + ([STRAIN_NAME] if use_strain else []),
                  settings.quadrature, settings, measured=measured)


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


def with_static_checks(setup: Setup, settings: DiagnosisSettings, cache: dict):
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


def collect_evidence(setup: Setup) -> tuple[EvidenceSummary | None, str]:
    """Stage 2: model-free evidence on every file (:func:`hystctl.diagnosis.evidence.collect`).

    Returns the summary (None where it cannot be computed) and a note.  Evidence
    uses the data alone, as measured (a noisy field is denoised only inside the lag test,
    as :func:`~hystctl.diagnosis.coordinates.clamped_holds` does), so the held-out files
    take part: it nominates causes, and the gates still judge every refit on held-out
    data.
    """
    try:
        ev = evidence.collect(setup.measured or setup.experiments)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return None, f"model-free evidence could not be computed: {' '.join(str(exc).split())}"
    return ev, ""
