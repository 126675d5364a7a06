"""The decision rule applied to candidate rows: their leave-one-file-out scores and verdict.

* :func:`reference_folds` -- a base's held-out scores on a channel (the parametric HEM
  refitted without each file; a relay density held at its weights; the strain law
  refitted), cached in the setup for the redo;
* :func:`candidate_folds` -- a candidate's, by the kind of its fit (the general density
  refitted at its penalty, a strain law, every other least-squares fit refitted);
* :func:`judge_row` -- the rule (:func:`~.stages.rule.judge`) against a reference, the
  contrary evidence from the row's gates; sets the row's judgement, status and reason.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

from hystctl.diagnosis.catalogue import (
    DENSITY_SHAPE,
    NONE,
    build_model,
    confined_to,
    controls_of,
    parts,
)
from hystctl.diagnosis.stages import folds
from hystctl.diagnosis.stages.base import Base
from hystctl.diagnosis.stages.folds import FoldScores
from hystctl.diagnosis.stages.prepare import STRAIN_LAW, Setup, channel, file_label
from hystctl.diagnosis.stages.results import Candidate
from hystctl.diagnosis.stages.rule import Judgement, against_control, contrary_evidence, judge


def _key(base: Base, ch) -> tuple:
    return ("folds", base.label, ch == STRAIN_LAW,
            tuple(sorted((k, round(v, 15)) for k, v in base.values.items())),
            id(base.static) if base.static is not None else 0)


def reference_folds(setup: Setup, base: Base, ch) -> FoldScores:
    """The held-out scores of ``base`` on channel ``ch`` (cached in ``setup.cache``)."""
    key = _key(base, ch)
    if key in setup.cache:
        return setup.cache[key]
    exps, sc, quad = setup.experiments, setup.scorer, setup.quad

    def build(v):
        return build_model(NONE, v, quad, static=base.static)

    if ch == STRAIN_LAW:
        out = folds.strain_law(folds.strain_names(base.values), exps, sc)
    elif base.static is None and base.res is not None:
        out = folds.parametric(build, base.res.parameters, base.values, exps, sc)
    else:
        out = folds.fixed(base.static if base.static is not None else build(base.values),
                          exps, sc)
    setup.cache[key] = out
    return out


def candidate_folds(cand: Candidate, setup: Setup, base: Base) -> FoldScores:
    """The held-out scores of a fitted candidate row, on the channel it changes."""
    exps, sc, quad = setup.experiments, setup.scorer, setup.quad
    static = cand.static_model if cand.static_model is not None else base.static
    if cand.cause == DENSITY_SHAPE:
        penalty = cand.penalty if cand.penalty is not None and math.isfinite(
            cand.penalty) else 1.0
        return folds.density(exps, penalty, setup.settings.symmetric_density, sc)

    def build(v):
        return build_model(cand.cause, v, quad, static=static)

    ch, _ = channel(cand.cause, setup)
    if ch == STRAIN_LAW:
        return folds.strain_law(folds.strain_names(cand.values), exps, sc)
    return folds.parametric(build, cand.params, cand.values, exps, sc,
                            controls_of(cand.cause))


def label(base: Base) -> str:
    """The reference's name in a judgement [-]."""
    return "the parametric base" if base.label == "parametric" else "the relay density"


def _confined(cause: str, setup: Setup) -> tuple[str, ...]:
    """The files ``cause``'s physics confines its effect to (its ``shows_in``) [-]."""
    return tuple(file_label(e) for e, c in zip(
        setup.experiments, confined_to(cause, setup.experiments), strict=True) if c)


def judge_row(cand: Candidate, setup: Setup, reference: FoldScores, against: str,
              extra_contrary: tuple[str, ...] = ()) -> Judgement:
    """The rule for a fitted row against ``reference``; sets its judgement, status and
    reason (the rule's line, then the contrary evidence's details)."""
    contrary = contrary_evidence(cand.gates) + extra_contrary
    confined = _confined(cand.cause, setup)
    j = judge(cand.folds, reference, contrary, setup.settings.min_gain, against,
              cand.support, confined)
    if cand.folds.controls:
        refutes = [c.what for c in controls_of(cand.cause) if c.refutes]
        j = replace(j, control=against_control(cand.folds, contrary,
                                               setup.settings.min_gain, cand.support,
                                               refutes))
    cand.judgement, cand.reference = j, reference
    cand.status = "accepted" if j.cleared else "rejected"
    details = [g.detail for g in cand.gates if g.name in contrary and not g.passed]
    cand.reason = j.line() + "".join(f"; {d}" for d in details)
    return j


def against_parametric(rows: Sequence[Candidate], setup: Setup, base: Base) -> None:
    """Judge each row on a relay density against the parametric ``base`` too, by its own
    held-out scores (``vs_base``: what ranking and naming compare).

    A row's held-out scores keep the weights its density was fitted with on the training
    files, as its reference's do, so against that reference the density cancels; against
    the parametric base the same scores say whether density and cause together predict
    better than the model they would replace, on the files held out from both.
    """
    for c in rows:
        if c.folds is None or c.judgement is None:
            continue
        ch, _ = channel(c.cause, setup)
        ref = reference_folds(setup, base, ch)
        if ref.labels != c.folds.labels:
            continue
        c.vs_base = v = replace(
            judge(c.folds, ref, c.judgement.contrary, setup.settings.min_gain, label(base),
                  c.support, _confined(c.cause, setup)), control=c.judgement.control)
        c.reason += (f"; by the same scores against the parametric base {v.gain:+.1%} "
                     f"(90 % interval {v.low:+.1%} to {v.high:+.1%}), what ranks it")


def fit_and_judge(cand: Candidate, setup: Setup, base: Base) -> None:
    """Held-out scores of ``cand`` and of ``base`` on its channel, then the rule."""
    ch, _ = channel(cand.cause, setup)
    cand.folds = candidate_folds(cand, setup, base)
    judge_row(cand, setup, reference_folds(setup, base, ch), label(base))


def model_free_support(cause: str, ev) -> tuple[str, ...]:
    """Supporting evidence for the rule: the model-free evidence hints a part of the
    cause (:attr:`~hystctl.diagnosis.evidence.EvidenceSummary.hinted`) [-]."""
    return ("model-free evidence",) if ev is not None and any(
        p in ev.hinted for p in parts(cause)) else ()
