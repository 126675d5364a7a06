"""Diagnose model discrepancy: fit the base model, name the cause, measure the gain.

The pipeline of :func:`diagnose`, in order (the stage numbers of the functions' own
docstrings), each stage in a module of :mod:`hystctl.diagnosis.stages`:

* 0, :mod:`~.stages.prepare` -- the files in canonical order, the data checks, the
  held-out split, the scorer and the starting values (:func:`~.stages.prepare.prepare`);
* 1, :mod:`~.stages.base` -- the parametric HEM on the training files: M alone from up
  to three starts, with restarts, then the strain law; its noise level and regime
  (:func:`~.stages.base.fit_base`);
* 2, :mod:`~.stages.prepare` -- the model-free evidence on every file
  (:func:`~.stages.prepare.collect_evidence`), and the leave-one-loop-out static
  validation on the training files and on every file
  (:func:`~.stages.prepare.with_static_checks`);
* 3, :mod:`~.stages.candidates` -- every catalogued cause against the base
  (:func:`~.stages.candidates.evaluate`: testable, fingerprint, nomination, the refit of
  :mod:`~.stages.refits`, the refit-failure check, the gates of :mod:`~.stages.gates`),
  then the pairs (:func:`~.stages.candidates.pair_candidates`);
* 4, :mod:`~.stages.decide` -- which nominated fingerprints each refit removes, and the
  hold-drift veto of static causes; if any cause is accepted, the base is refitted from
  its solution (:func:`~.stages.base.stuck_base`), and a lower cost redoes the diagnosis
  from that start (once);
* :mod:`~.stages.density_bases` -- an accepted general density becomes the static base
  of further rows; else one rejected on its fingerprint alone is tried as a provisional
  base; where no row on a density is accepted, the causes hinted by the evidence are
  refitted jointly with a density;
* 5 and 6, :mod:`~.stages.decide` -- the ranking (:func:`~.stages.decide.rank`), then an
  accepted pair split into primary and ``also`` (:func:`~.stages.decide.split_pair`), or
  further causes fitted on top (:func:`~.stages.decide.also_causes`); the gain;
* 7, :mod:`~.stages.explain` -- the sentence a person reads and the figure data, returned
  in the :class:`~.stages.results.DiagnosisResult`.

The records are in :mod:`~.stages.results`, the settings in :mod:`~.stages.settings`.

Verdicts do not depend on the machine (tests/test_verdict_stability_diag.py):
the files are sorted by name first (:func:`canonical_order`), so the order they
are given in changes no sum and no tie-break; every fit runs on the evaluation
lattice of :func:`hystctl.fitting.fit_model`, so round-off (a 1e-12 change of the
data, another BLAS kernel or thread count) does not steer the relay-staircase fit
elsewhere; fits from several starts tie unless their costs differ by more than
:data:`COST_TIE` (:func:`lower_cost`; the earlier start keeps a tie); the largest
field excursion is chosen with a tolerance (:func:`~hystctl.diagnosis.catalogue.widest_file`);
and an extension that nests the base model is refitted from the base solution when
its own starts end no better than the base (:func:`~.stages.refits.fit_one`), so a
refit is never worse than the model it extends.

This module keeps the names other code imports from it (the settings, the records,
the stage functions and constants listed in ``__all__``).
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence

import numpy as np

from hystctl.diagnosis.catalogue import CANDIDATES, Fingerprint, is_general_density
from hystctl.diagnosis.catalogue import candidates as catalogue_candidates
from hystctl.diagnosis.stages.base import (
    COST_TIE,
    base_coordinates,
    base_starts,
    fit_base,
    lower_cost,
    restarted_fit,
    strain_fit,
    stuck_base,
)
from hystctl.diagnosis.stages.candidates import PAIRS, evaluate, pair_candidates
from hystctl.diagnosis.stages.decide import (
    HOLD_DRIFT,
    also_causes,
    chain_gain,
    forward_steps,
    mark_explains,
    rank,
    static_leaves_drift,
)
from hystctl.diagnosis.stages.density_bases import (
    JOINT_DENSITY,
    ON_NONPARAMETRIC,
    as_base,
    joint_density_rows,
    provisional_density,
    rows_on,
)
from hystctl.diagnosis.stages.explain import explain, figure_data, fingerprint_data, loop_area
from hystctl.diagnosis.stages.gates import fingerprint_gone, implausible, loop_area_gate
from hystctl.diagnosis.stages.judging import against_parametric
from hystctl.diagnosis.stages.prepare import (
    MIN_SAMPLES_PER_FILE,
    MIN_TRAINING_SAMPLES,
    STRAIN_LAW,
    canonical_order,
    check_dataset,
    choose_holdout,
    collect_evidence,
    file_label,
    prepare,
    validate_static,
    with_static_checks,
)
from hystctl.diagnosis.stages.results import AlsoCause, Candidate, DiagnosisResult, Gate, ModelFit
from hystctl.diagnosis.stages.settings import GENERIC_FINGERPRINTS, DiagnosisSettings
from hystctl.measurements import Experiment

__all__ = [
    "CANDIDATES",
    "COST_TIE",
    "GENERIC_FINGERPRINTS",
    "HOLD_DRIFT",
    "JOINT_DENSITY",
    "MIN_SAMPLES_PER_FILE",
    "MIN_TRAINING_SAMPLES",
    "ON_NONPARAMETRIC",
    "PAIRS",
    "STRAIN_LAW",
    "AlsoCause",
    "Candidate",
    "DiagnosisResult",
    "DiagnosisSettings",
    "Fingerprint",
    "Gate",
    "ModelFit",
    "also_causes",
    "base_coordinates",
    "base_starts",
    "canonical_order",
    "check_dataset",
    "choose_holdout",
    "collect_evidence",
    "diagnose",
    "explain",
    "file_label",
    "fingerprint_data",
    "fingerprint_gone",
    "fit_base",
    "implausible",
    "loop_area",
    "loop_area_gate",
    "lower_cost",
    "rank",
    "restarted_fit",
    "strain_fit",
    "validate_static",
]

_MAX_NESTED_DIAGNOSES = 1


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
    setup = prepare(experiments, settings)
    base = fit_base(setup, _extra_starts, tick)
    ev, ev_note = collect_evidence(setup)
    cache = {} if _cache is None else _cache
    setup, report_check, report_note = with_static_checks(setup, settings, cache)
    candidates = [evaluate(c, setup, base, ev, tick) for c in catalogue_candidates()]
    candidates += pair_candidates(candidates, setup, base, ev, tick)
    mark_explains(candidates, settings)
    static_leaves_drift(candidates, setup)
    accepted = [c for c in candidates if c.accepted]
    start = stuck_base(setup, base, accepted) if accepted and not _extra_starts else None
    if start is not None:
        # the comparison was unfair to the base: redo the diagnosis from that start
        again = diagnose(experiments, settings, progress, _extra_starts=[start],
                         _cache=cache)
        again.seconds = _time.perf_counter() - t_start
        return again
    dens, np_base, np_rows, joint = _density_rows(candidates, setup, ev, tick)
    against_parametric(np_rows, setup, base)
    best = rank(candidates, np_rows)
    np_base = next((b for b, row in joint if row is best), np_base)
    on_np = best is not None and best.static_base == "nonparametric"
    cause, also, extended = forward_steps(best, candidates, np_rows, setup, base, np_base,
                                          dens, ev)
    _drop_signals(candidates + np_rows)
    gain_split, gain, gain_channel = _gains(best, also, base, extended)
    text = explain(best, accepted + [c for c in np_rows if c.accepted], also,
                   candidates + np_rows, base, extended, ev, settings)
    fp_data = figure_data(base, extended, candidates, setup.quad)
    return DiagnosisResult(
        cause=cause, evidence=text, **_setup_fields(setup, base, cause, on_np),
        extended=extended, candidates=candidates + np_rows, gain=gain,
        gain_channel=gain_channel, gain_split=gain_split, fingerprints=fp_data,
        settings=settings, seconds=_time.perf_counter() - t_start, also=also,
        model_free=ev, model_free_note=ev_note, static_validation=report_check,
        static_validation_note=report_note,
    )


def _drop_signals(rows: Sequence[Candidate]) -> None:
    """Free each row's training signals (not part of the result)."""
    for c in rows:
        c.train_signals = None


def _setup_fields(setup, base, cause: str, on_np: bool) -> dict:
    """The fields of a :class:`DiagnosisResult` that the set-up and the base give: the
    held-out and training files, the base fit, its noise and regime, the static base."""
    return dict(
        holdout=[file_label(e) for e in setup.hold], holdout_reason=setup.hold_reason,
        training=[file_label(e) for e in setup.train], base=base.fit,
        noise_M=base.noise_M, noise_rho_M=base.noise_rho,
        regime="misfit-dominated" if base.misfit else "noise floor",
        experiments=setup.experiments,
        static_base="nonparametric" if on_np or is_general_density(cause) else "parametric",
    )


def _density_rows(candidates: list[Candidate], setup, ev, tick):
    """The general density as a base (accepted, else provisional) and the rows on it,
    the joint density rows among them: (density, its base, rows, [(base, joint row)])."""
    dens = next((c for c in candidates if is_general_density(c.cause) and c.accepted), None)
    np_base = as_base(setup, dens) if dens is not None else None
    np_rows = rows_on(np_base, setup, ev, tick) if np_base is not None else []
    if dens is None:
        dens, np_base, np_rows = provisional_density(candidates, setup, ev, tick)
    joint = [] if any(c.accepted for c in np_rows) else joint_density_rows(
        candidates, setup, ev, tick)
    np_rows = np_rows + [row for _, row in joint]
    return dens, np_base, np_rows, joint


def _gains(best, also, base, extended) -> tuple[float, float, float]:
    """(split gain of the extended model over the base on the held-out files, the chained
    gain, the named cause's own channel gain), each 0 when nothing is named [1]."""
    gain_split = (float(np.clip(1.0 - extended.holdout_rmse / base.fit.holdout_rmse, 0.0,
                                1.0)) if best is not None and base.fit.holdout_rmse > 0
                  else 0.0)
    gain = chain_gain(best, also)
    gain_channel = (float(np.clip(best.judgement.gain, 0.0, 1.0))
                    if best is not None and best.judgement is not None else 0.0)
    return gain_split, gain, gain_channel
