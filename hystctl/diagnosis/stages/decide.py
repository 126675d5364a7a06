"""Stages 4-6: deciding among the evaluated candidates.

* :func:`mark_explains` -- which nominated fingerprints each refit removes;
* :func:`static_leaves_drift` -- a static cause that leaves the hold drift
  (:data:`HOLD_DRIFT`) gets a failed ``hold_drift`` gate, contrary evidence for the rule;
* :func:`backed` -- accepted and backed by the model-free evidence (reported);
* :func:`rank` -- the forward selection's first step (:mod:`~.stages.rule`): the row
  that clears the rule with the largest held-out gain against the parametric base;
* :func:`forward_steps` -- the next steps: a pair containing the primary
  (:func:`pair_step`), or further single causes each fitted on top of the model so far
  (:func:`also_causes`), kept while each clears the rule against the model so far;
  :func:`split_pair` where only a pair cleared.

Inputs: the candidate rows (changed in place by the first two), the setup, the base,
the evidence; outputs: the chosen row, the ``also`` entries, the final model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CATALOGUE,
    CAUSES,
    DENSITY_SHAPE,
    NONE,
    STATIC_CAUSES,
    STRAIN_NAME,
    build_model,
    combinable,
    combine,
    is_general_density,
    parts,
    strain_only,
    with_capability,
)
from hystctl.diagnosis.dynamic_density import VARIANTS, DynamicDensityFitter
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.base import Base, strain_fit
from hystctl.diagnosis.stages.gates import fingerprint, fingerprint_gone
from hystctl.diagnosis.stages.judging import candidate_folds, judge_row
from hystctl.diagnosis.stages.prepare import Setup, channel, heldout_stats, model_fit
from hystctl.diagnosis.stages.results import AlsoCause, Candidate, Gate, Judgement, ModelFit
from hystctl.diagnosis.stages.rule import contrary_evidence
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.fitting import fit_model
from hystctl.models.base import HysteresisModel


def mark_explains(candidates: Sequence[Candidate], settings: DiagnosisSettings) -> None:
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
                now = fingerprint(other, c.train_signals).statistic
            except Exception:  # noqa: BLE001 - a fingerprint that fails explains nothing
                continue
            if fingerprint_gone(before, now, settings):
                c.explains.append(other)


#: Fingerprints that only a time-dependent model can remove: the drift at a held field.
HOLD_DRIFT = with_capability("hold_drift")[0]


def rejudge(c: Candidate, setup: Setup) -> None:
    """The rule again for a row whose gates changed (same folds, same reference)."""
    judge_row(c, setup, c.reference, c.judgement.reference)


def static_leaves_drift(candidates: Sequence[Candidate], setup: Setup) -> None:
    """Stage 4b: a hold drift a static cause leaves is evidence against it.

    A rate-independent density (``lognormal_coercivity``, ``density_shape``) cannot
    move M while the field is held, so where the hold-drift fingerprint is at or above
    ``fingerprint_floor`` on the base and is not gone after the static refit
    (:func:`mark_explains`), the static row gets a failed ``hold_drift`` gate: one more
    piece of contrary evidence for the rule (:func:`rejudge`), no veto.
    """
    drift = next((c for c in candidates if c.cause == HOLD_DRIFT
                  and c.status not in ("not nominated", "failed", "untestable", "not tested")
                  and c.static_base == "parametric" and c.fingerprint is not None), None)
    if drift is None or not drift.fingerprint >= setup.settings.fingerprint_floor:
        return
    for c in candidates:
        if (c.judgement is not None and c.cause in STATIC_CAUSES
                and HOLD_DRIFT not in c.explains):
            gate = Gate("hold_drift", False,
                        f"the hold drift ({HOLD_DRIFT} fingerprint {drift.fingerprint:.1f}) "
                        "stays: a static density cannot drift at a held field")
            c.gates = (*c.gates, gate)
            rejudge(c, setup)


def backed(c: Candidate, ev: EvidenceSummary | None) -> bool:
    """Is an accepted candidate backed by the model-free evidence (hinted, gates passed)?"""
    return bool(ev is not None and any(p in ev.hinted for p in parts(c.cause))
                and all(g.passed for g in c.gates if g.name in ("loop_area", "lag")))


def gain_vs_base(c: Candidate) -> float:
    """A row's held-out gain against the parametric base [1]: its own judgement's for a
    row on the parametric base; for a row on a relay density (judged against that
    density), that of the same held-out scores judged against the parametric base
    (``vs_base``, :func:`~.stages.judging.against_parametric`); -inf for an unjudged row.
    """
    j = _against_base(c)
    return j.gain if j is not None else -math.inf


def _against_base(c: Candidate) -> Judgement | None:
    """The judgement of ``c`` against the parametric base: its own on that base, else its
    ``vs_base`` (None where there is none)."""
    return c.judgement if c.static_base == "parametric" else c.vs_base


def rank(candidates: Sequence[Candidate], np_rows: Sequence[Candidate]) -> Candidate | None:
    """Stage 5, the first step of the forward selection: the primary cause, or None.

    Among the rows that clear the rule (accepted), the one with the largest credible
    held-out gain against the parametric base (:func:`credible_gain`, the rule's
    evidence-adjusted lower quantile): single causes first (a pair is
    the second step, :func:`pair_step`); a row on a relay density counts by its own
    scores judged against the parametric base (``vs_base``), and only where that gain is
    positive.  Ties
    go to fewer extra parameters, then to the catalogue's order.
    """
    on_density = _beating_base(np_rows)
    rows = [c for c in candidates if c.accepted] + on_density
    pool = [c for c in rows if len(parts(c.cause)) == 1] or rows
    if not pool:
        return None
    order = {id(c): k for k, c in enumerate(pool)}
    return max(pool, key=lambda c: (round(credible_gain(c), 12), -c.k_extra,
                                    -order[id(c)]))


def _beating_base(np_rows: Sequence[Candidate]) -> list[Candidate]:
    """The accepted rows on a relay density that predict the held-out files better than
    the parametric base (:func:`gain_vs_base`): only they may be named (a creep that
    clears against its density does not make a better model where density and creep
    together predict worse than the base)."""
    return [c for c in np_rows if c.accepted and gain_vs_base(c) > 0.0]


def credible_gain(c: Candidate) -> float:
    """The gain a row can claim against the parametric base at the rule's confidence: the
    bootstrap quantile at the evidence-adjusted tail (:attr:`Judgement.bound`) of the
    judgement :func:`gain_vs_base` reads [1].  Contrary evidence (the lag test
    preferring the other of a delay and a dynamic loss, a fingerprint left standing)
    lowers it, supporting evidence raises it: the evidence decides between candidates as
    it decides each one."""
    j = _against_base(c)
    return j.bound if j is not None else -math.inf


def pair_step(best: Candidate, candidates: Sequence[Candidate], setup: Setup
              ) -> tuple[AlsoCause, Candidate] | None:
    """The forward selection's second step through a pair row: the pair that contains
    ``best`` judged against ``best`` itself (the other part's contrary evidence
    counts); None where there is no such pair."""
    candidates = _same_base(best, candidates)
    for pair in candidates:
        ps = parts(pair.cause)
        if len(ps) != 2 or best.cause not in ps or pair.folds is None or best.folds is None:
            continue
        other = ps[1] if ps[0] == best.cause else ps[0]
        rows = {c.cause: c for c in candidates}
        extra = contrary_evidence(rows[other].gates, ps) if other in rows else ()
        probe = Candidate(pair.cause, "rejected", "", gates=(), folds=pair.folds,
                          support=rows[other].support if other in rows else ())
        j = judge_row(probe, setup, best.folds, best.cause, extra)
        extras = {k: pair.values[k] for k in pair.values
                  if k not in BASE_NAMES and k != STRAIN_NAME and k not in best.values}
        entry = AlsoCause(other, j.cleared, f"fitted together with {best.cause}: {j.line()}",
                          j.gain, None, extras)
        return entry, pair
    return None


def _same_base(best: Candidate, rows: Sequence[Candidate]) -> list[Candidate]:
    """The rows on the same static base as ``best`` (the parametric one, or the same relay
    density): the pairs among them nest ``best``."""
    return [c for c in rows if c.static_model is best.static_model]


def _joint_on_top(setup: Setup, current: Candidate, base: Base,
                  extras: Sequence) -> tuple[dict[str, float], list, HysteresisModel, int]:
    """An offset added on top of a dynamic loss found on a density refitted with it: the
    weights, the dynamics and the offset refitted together (values, parameters, the new
    weights' static model, evaluations).

    The density the dynamics were fitted with bends to carry part of an offset (the
    reason :class:`~hystctl.diagnosis.sensor_density.OffsetDensityFitter` fits the two
    together); an offset fitted on top of those weights would find only what they left.
    Both are linear in the NNLS design, so the joint fit is the dynamics' own profile
    with the offset's two columns, at the dynamics' penalty (held: the two fits differ
    by the offset alone), from the dynamics' solution.
    """
    names = [p.name for p in current.params]
    variant = _variant(current)
    joint = DynamicDensityFitter(setup.train, current.values, fit_offset=True,
                                 penalty=base.dynamic.profile.penalty)
    f = joint.fit(variant, [current.values], {p.name: (p.lower, p.upper)
                                              for p in current.params})
    values = {**current.values, **{n: getattr(f, n) for n in names}}
    params = [replace(p, initial=float(np.clip(values[p.name], p.lower, p.upper)))
              for p in current.params]
    for p in extras:
        values[p.name] = float(np.clip(f.offset, p.lower, p.upper))
        params.append(replace(p, initial=values[p.name]))
    return values, params, f.static, joint.evaluations


def _joins_the_density(current: Candidate, other: Candidate, base: Base) -> bool:
    """``current`` is a dynamic loss on a density refitted with it (one of the profile's
    variants), and ``other`` is an offset, which is linear in the same design
    (:func:`_joint_on_top`)."""
    return bool(isinstance(base.dynamic, DynamicDensityFitter)
                and current.static_model is not None
                and _joint_kind(current.cause) == "dynamic"
                and _joint_kind(other.cause) == "offset"
                and _variant(current) is not None)


def _variant(current: Candidate) -> str | None:
    """The dynamic profile's variant whose parameters ``current`` fitted (None: none)."""
    names = [p.name for p in current.params]
    return next((v for v, ns in VARIANTS.items() if list(ns) == names), None)


def _joint_kind(cause: str) -> str | None:
    """The joint density fit a single cause's record names (None for a pair) [-]."""
    ps = parts(cause)
    return CATALOGUE[ps[0]].joint_density if len(ps) == 1 else None


def _add_on_top(setup: Setup, current: Candidate, other: Candidate, base: Base,
                static: HysteresisModel | None) -> tuple[AlsoCause, Candidate | None]:
    """Fit ``other``'s extra parameters on top of ``current`` and test the held-out gain."""
    s = setup.settings
    combined = combine(current.cause, other.cause)
    extras = [p for p in other.params if p.name not in setup.base_names
              and p.name in other.values and p.name not in current.values]
    if not extras:
        return AlsoCause(other.cause, False, "nothing to add on top"), None
    if _joins_the_density(current, other, base):
        values, params, static, nfev = _joint_on_top(setup, current, base, extras)
        return _judged_on_top(setup, current, other, base, static, combined, values,
                              params, nfev, "the density refitted with both")
    fixed = {**current.values, STRAIN_NAME: 1e-15}
    params = [replace(p, initial=float(np.clip(other.values[p.name], p.lower, p.upper)))
              for p in extras]
    res = fit_model(lambda v: build_model(combined, v, setup.quad, static=static), params,
                    setup.train, use_strain=False, max_nfev=s.max_nfev, fixed=fixed,
                    lattice=None)
    values = {**current.values, **res.values}
    return _judged_on_top(setup, current, other, base, static, combined, values,
                          list(current.params) + params, res.nfev, "")


def _judged_on_top(setup: Setup, current: Candidate, other: Candidate, base: Base,
                   static: HysteresisModel | None, combined: str, values: dict[str, float],
                   params: list, nfev: int, how: str) -> tuple[AlsoCause, Candidate | None]:
    """The combined row at ``values`` judged against ``current`` (``how``: how it was
    fitted, for the entry's line)."""
    if setup.use_strain:
        values.update(strain_fit(combined, values, setup.train, setup.quad, static=static))
    fit, st, sh = model_fit(combined, values, setup.quad, setup.scorer, setup.train,
                             setup.hold, nfev, 0.0, static=static)
    nxt = Candidate(combined, "rejected", "", holdout_rmse=fit.holdout_rmse, values=values,
                    fit=fit, params=params, gain=current.gain,
                    holdout_z=current.holdout_z, static_model=static)
    nxt.support = other.support
    if _strain_law_on_top(other, current):
        # the strain law is judged at the measured M, so on top of any M model its
        # held-out gain is its own against the base's law (the M channel cannot show
        # it); the M model is the one so far (its values held), and so are its scores
        nxt.folds, nxt.judgement = current.folds, other.judgement
        j = other.judgement
    else:
        nxt.folds = candidate_folds(nxt, setup, base)
        j = judge_row(nxt, setup, current.folds, current.cause,
                      contrary_evidence(other.gates, parts(current.cause)))
    ok = j.cleared
    detail = f"on top of {current.cause}{f' ({how})' if how else ''}: {j.line()}"
    also = AlsoCause(other.cause, ok, detail, j.gain, None,
                     {p.name: values[p.name] for p in params if p.name not in current.values})
    if not ok:
        return also, None
    nxt.status, nxt.reason = "accepted", detail
    nxt.sh = sh
    return also, nxt


def _strain_law_on_top(other: Candidate, current: Candidate) -> bool:
    """``other`` changes the strain law only, and was judged on it; ``current`` does not."""
    return bool(strain_only(other.cause) and not strain_only(current.cause)
                and other.judgement is not None and other.folds is not None)


def also_causes(setup: Setup, best: Candidate, pool: Sequence[Candidate], base: Base,
                ev: EvidenceSummary | None) -> tuple[list[AlsoCause], Candidate]:
    """Stage 6: further accepted causes, each added on top of the primary in rank order.

    Where both a sensor delay and a dynamic loss (or an offset) are present, each is
    accepted alone; here each further one is fitted on top of the model so far and
    kept only when it still improves the held-out files (as the primary's gates,
    against the model so far).  Returns the entries and the final combined candidate.
    """
    out, current = [], best
    static = best.static_model if best.static_model is not None else base.static
    for c in _further_in_rank(best, pool):
        if _alternative_density(c, current):
            continue  # an alternative density, not an addition
        if current.folds is None:
            break
        if not combinable(current.cause, c.cause) or c.cause in STATIC_CAUSES:
            out.append(AlsoCause(c.cause, False, f"does not combine with {current.cause} "
                                 "in one model"))
            continue
        entry, nxt = _try_on_top(setup, current, c, base, static)
        out.append(entry)
        if nxt is not None:
            current = nxt
    return out, current


def _further_in_rank(best: Candidate, pool: Sequence[Candidate]) -> list[Candidate]:
    """The accepted single causes of ``pool`` other than ``best``'s, by held-out gain
    (largest first)."""
    return sorted((c for c in pool if c.accepted and c is not best and c.cause != best.cause
                   and len(parts(c.cause)) == 1),  # a pair's parts are tested alone
                  key=lambda c: -(c.judgement.gain if c.judgement is not None else 0.0))


def _alternative_density(c: Candidate, current: Candidate) -> bool:
    """``c`` is a static density and the model so far already has one."""
    return bool(c.cause in STATIC_CAUSES and parts(current.cause) and any(
        p in STATIC_CAUSES for p in parts(current.cause)))


def _try_on_top(setup: Setup, current: Candidate, c: Candidate, base: Base,
                static: HysteresisModel | None) -> tuple[AlsoCause, Candidate | None]:
    """:func:`_add_on_top`, a failed combined fit as an entry that adds nothing."""
    try:
        return _add_on_top(setup, current, c, base, static)
    except Exception as exc:  # noqa: BLE001 - a failed combination adds nothing
        return AlsoCause(c.cause, False, f"combined fit failed: "
                         f"{' '.join(str(exc).split())}"), None


def split_pair(pair: Candidate, candidates: Sequence[Candidate], setup: Setup
                ) -> tuple[str, AlsoCause]:
    """The primary cause of an accepted pair and the other as an ``also`` entry.

    The primary is the part whose addition on top of the other gains more on the
    held-out files; the other's entry carries its own held-out gain on top of the
    primary alone.
    """
    rows = {c.cause: c for c in candidates}
    a, b = parts(pair.cause)
    ch, _ = channel(pair.cause, setup)
    gain_b_on_a, z_b_on_a, _ = heldout_stats(setup, rows[a].sh, pair.sh, ch)
    gain_a_on_b, z_a_on_b, _ = heldout_stats(setup, rows[b].sh, pair.sh, ch)
    if gain_a_on_b >= gain_b_on_a:
        primary, other, gain, z = a, b, gain_b_on_a, z_b_on_a
    else:
        primary, other, gain, z = b, a, gain_a_on_b, z_a_on_b
    extras = {k: pair.values[k] for k in rows[other].values
              if k not in BASE_NAMES and k != STRAIN_NAME and k in pair.values}
    return primary, AlsoCause(other, True, f"fitted together with {primary}: held-out gain "
                              f"on top of {primary} alone {gain:.1%} (z = {z:.1f})", gain, z,
                              extras)


def density_entry(best: Candidate, np_base: Base | None, dens: Candidate | None
                  ) -> list[AlsoCause]:
    """The relay density a primary on a relay density stands on, as the first entry of
    ``also``: the accepted density, or one whose weights were refitted with the cause
    (the model holds a general relay density either way, and the verdict says so) [-]."""
    if np_base is None:
        return []
    if np_base.dynamic is not None:
        return [AlsoCause(DENSITY_SHAPE, True, "the static base: a relay density whose "
                          f"weights were refitted together with {best.cause}")]
    if dens is None:
        return []
    return [AlsoCause(DENSITY_SHAPE, True, f"the static base: {dens.reason}",
                      dens.judgement.gain if dens.judgement else dens.gain, None)]


def forward_steps(best: Candidate | None, candidates: Sequence[Candidate],
                  np_rows: Sequence[Candidate], setup: Setup, base: Base, np_base: Base | None,
                  dens: Candidate | None, ev: EvidenceSummary | None
                  ) -> tuple[str, list[AlsoCause], ModelFit]:
    """Stage 6, the forward selection after the primary: (cause, also, final fit).

    A row on a relay density (the accepted one, or one refitted with the cause) names
    the density in ``also`` first.  Where only a pair
    cleared, its primary part is the cause and the other is in ``also``
    (:func:`split_pair`); else the pair containing the primary is the second step
    (:func:`pair_step`), and where it does not clear, further single causes are added
    on top one at a time (:func:`also_causes`).
    """
    if best is None:
        return NONE, [], base.fit
    on_np = best.static_base == "nonparametric"
    also = density_entry(best, np_base, dens) if on_np else []
    if len(parts(best.cause)) > 1:
        cause, entry = split_pair(best, np_rows if on_np else candidates, setup)
        return cause, [*also, entry], best.fit
    step = pair_step(best, np_rows if on_np else candidates, setup)
    if step is not None and step[0].accepted:
        return best.cause, [*also, step[0]], step[1].fit
    more, final = also_causes(setup, best, np_rows if on_np else candidates,
                              np_base if on_np else base, ev)
    return best.cause, also + ([step[0]] if step is not None else []) + more, final.fit


def chain_gain(best: Candidate | None, also: Sequence[AlsoCause]) -> float:
    """The held-out gain over every file of the final model against the parametric base,
    in [0, 1]: the primary's (:func:`gain_vs_base`) and each accepted addition's gain on
    top of the model before it, composed (the ratios multiply) [1]."""
    if best is None or best.judgement is None:
        return 0.0
    ratio = 1.0 - gain_vs_base(best)
    for a in also:
        if a.accepted and not is_general_density(a.cause) and a.gain is not None:
            ratio *= 1.0 - a.gain
    return float(np.clip(1.0 - ratio, 0.0, 1.0))
