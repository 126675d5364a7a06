"""Stage 3: evaluating one cause against a base, and the pairs.

:func:`evaluate` takes one cause through: testable on these files? among the
settings' causes? its fingerprint on the base residuals; the nomination
(fingerprint over its bar, the model-free evidence, the static validation for the
general density, or the misfit regime); the refit (:func:`~.refits.fit_extension`);
the refit-failure check (training cost above the base's); the gates
(:func:`~.gates.candidate_gates`).  It returns the
:class:`~hystctl.diagnosis.stages.results.Candidate` row with its status: accepted,
rejected, failed, untestable, not tested or not nominated.  :func:`pair_candidates`
refits the causes of :data:`PAIRS` together where both were refitted and not both
accepted alone.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable, Sequence

from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CATALOGUE,
    STRAIN_NAME,
    Fingerprint,
    combinable,
    combine,
    extra_of,
    is_general_density,
    paired,
    refit_failure,
)
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.base import Base, lower_cost
from hystctl.diagnosis.stages.gates import candidate_gates, fingerprint
from hystctl.diagnosis.stages.judging import fit_and_judge, model_free_support
from hystctl.diagnosis.stages.prepare import Setup, model_fit, refit_costs
from hystctl.diagnosis.stages.refits import fit_extension, fit_one, off_value
from hystctl.diagnosis.stages.results import Candidate
from hystctl.diagnosis.stages.settings import DiagnosisSettings


def _nomination(cause: str, fp: Fingerprint, base: Base, ev: EvidenceSummary | None,
                settings: DiagnosisSettings, static_hint: bool = False) -> str:
    """Why ``cause`` is refitted: "fingerprint", "evidence", "static validation" (the
    general density, when the leave-one-loop-out validation on every file prefers it),
    "misfit" or "" (it is not)."""
    if fp.statistic > settings.nomination_bar(cause):
        return "fingerprint"
    if ev is not None and cause in ev.hinted:
        return "evidence"
    if is_general_density(cause) and static_hint:
        return "static validation"
    return "misfit" if base.misfit else ""


def _extra_names(values: dict[str, float], base: Base) -> list[str]:
    """The fitted values a candidate adds to its base [-]."""
    return [k for k in values if k not in base.values and k not in BASE_NAMES]


def _strength(cand: Candidate, base: Base) -> str:
    return ", ".join(f"{k} = {cand.values[k]:.3g}" for k in _extra_names(cand.values, base))


def evaluate(cause: str, setup: Setup, base: Base, ev: EvidenceSummary | None,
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
        fp = fingerprint(cause, base.st)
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
            fitted = fit_extension(cause, fp, setup, base, ev)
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
        cand.penalty = fitted.penalty
        cand.fit, cand.train_signals, cand.sh = model_fit(
            cause, cand.values, setup.quad, setup.scorer, setup.train, setup.hold, nfev,
            _time.perf_counter() - t0, static=fitted.static if fitted.static is not None
            else base.static)
        cand.holdout_rmse = cand.fit.holdout_rmse
        # (the general density is an alternative to the base, not started from it)
        failure = None if is_general_density(cause) else refit_failure(
            *refit_costs(cause, setup.scorer, cand.train_signals, base.st))
        if failure:
            # worse than the model it started from on its own training data: the
            # optimizer failed, which is no evidence against the cause
            cand.status, cand.reason, cand.train_signals = "failed", failure, None
            return cand
        cand.gates = tuple(candidate_gates(cause, cand, setup, base, ev, fp, by))
        cand.support = model_free_support(cause, ev)
        fit_and_judge(cand, setup, base)
        strength = _strength(cand, base)
        variant = f" [{cand.variant}]" if cand.variant else ""
        if strength:
            cand.reason += f" ({strength}{variant})"
    except Exception as exc:  # noqa: BLE001 - one candidate never crashes the run
        # anything after the fit (simulating the held-out files, the fingerprint,
        # the statistics) that fails marks this candidate failed, as a failed fit does
        cand = Candidate(cause, "failed", f"evaluation failed: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())}", fingerprint=fp.statistic,
                         static_base=base.label)
    return cand


def pairs() -> tuple[tuple[str, str], ...]:
    """Pairs of causes that fit the same lag and are refitted together when both are
    nominated (each record's ``pair``; in catalogue order): a sensor delay on top of a
    dynamic loss (and the model-free lag test cannot pick one when both are present)."""
    order = list(CATALOGUE)
    return tuple((a, b) for a in order if (b := paired(a)) in CATALOGUE
                 and order.index(a) < order.index(b))


#: The built-in pairs (:func:`pairs`).
PAIRS = pairs()


def _evaluate_pair(first: Candidate, second: Candidate, setup: Setup, base: Base,
                   ev: EvidenceSummary | None, tick: Callable[[int], None]) -> Candidate | None:
    """Both causes of a pair in one model, from the two single refits' solutions.

    Whenever both were refitted (nominated): the joint refit is the forward selection's
    second step (:func:`~.stages.decide.pair_step`), judged against the primary alone.
    Both lags are alike, so each single refit absorbs part of the other's, and adding
    one on top of the other with the first held at its own fit cannot undo that; where
    both cleared alone (a delay on a dynamic loss measured both at +76 % against the
    base) only the joint refit can show the second.  The combined candidate passes the
    same gates (the loop-area gate for its rate part, each part's own fingerprint); the
    lag gate does not apply (both lags are in).
    """
    if first.fit is None or second.fit is None:
        return None
    cause = combine(first.cause, second.cause)
    extra = extra_of(first.cause, first.variant) + extra_of(second.cause, second.variant)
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
        fitted = _best_pair_fit(cause, extra, starts, setup, base)
        fit = _pair_fit(cause, fitted, setup, base, t0)
        if fit[0].fit_rmse >= min(first.fit.fit_rmse, second.fit.fit_rmse):
            # the pair nests each part: refit from the better part with the other's
            # extra parameters off, so that it ends no worse than that part
            better, other = sorted((first, second), key=lambda c: c.fit.fit_rmse)
            off = {x.name: off_value(x.bounds(setup.train, base.values,
                                              Fingerprint(0.0, None, "")))
                   for x in extra_of(other.cause, other.variant)}
            nested = _best_pair_fit(cause, extra, [{**better.values, **off}], setup, base)
            again = _pair_fit(cause, nested, setup, base, t0)
            if again[0].fit_rmse < fit[0].fit_rmse:
                fitted, fit = nested, again
        cand.values, cand.params, cand.k_extra = fitted.values, fitted.params, fitted.k_extra
        cand.variant = first.variant
        cand.fit, cand.train_signals, cand.sh = fit
        cand.holdout_rmse = cand.fit.holdout_rmse
        cand.gates = tuple(g for g in candidate_gates(cause, cand, setup, base, ev,
                                             Fingerprint(0.0, None, ""), "pair")
                           if g.name != "lag")
    except Exception as exc:  # noqa: BLE001 - a failed pair is a failed candidate
        return Candidate(cause, "failed", f"combined fit failed: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())}", static_base=base.label)
    try:
        cand.support = model_free_support(cause, ev)
        fit_and_judge(cand, setup, base)
    except Exception as exc:  # noqa: BLE001 - a pair whose folds fail is a failed candidate
        return Candidate(cause, "failed", f"held-out refits failed: {type(exc).__name__}: "
                         f"{' '.join(str(exc).split())}", static_base=base.label)
    cand.reason += f" ({_strength(cand, base)})"
    return cand


def _best_pair_fit(cause: str, extra, starts, setup: Setup, base: Base):
    """The lowest-cost refit of the pair ``cause`` from each of ``starts`` (the earlier
    one keeps a tie)."""
    best = None
    for st in starts:
        fit = fit_one(cause, Fingerprint(0.0, None, ""), setup, base, extra, start_values=st)
        if best is None or lower_cost(fit.cost, best.cost):
            best = fit
    return best


def _pair_fit(cause: str, fitted, setup: Setup, base: Base, t0: float):
    """(fit, training signals, held-out statistics) of the pair's refit ``fitted``."""
    return model_fit(cause, fitted.values, setup.quad, setup.scorer, setup.train,
                     setup.hold, fitted.nfev, _time.perf_counter() - t0, static=base.static)


def pair_candidates(candidates: Sequence[Candidate], setup: Setup, base: Base,
                     ev: EvidenceSummary | None, tick) -> list[Candidate]:
    rows = {c.cause: c for c in candidates}
    out = []
    for a, b in pairs():
        if a in rows and b in rows and combinable(a, b):
            pair = _evaluate_pair(rows[a], rows[b], setup, base, ev, tick)
            if pair is not None:
                out.append(pair)
    return out
