"""The decision rule: one test, the same for every cause and every base.

A candidate model is compared with its reference (the model it extends: the parametric
base, the relay density it is fitted on, or the model chosen so far) on files neither
was fitted to: every file is held out in turn (:mod:`~.stages.folds`).

1. The held-out gain ``G = 1 - sqrt(SSE(candidate) / SSE(reference))``, the sums of
   squared held-out residuals over every file (the held-out RMSE over all held-out
   samples, as a person would compute it), and each file's own gain beside it.
2. Its uncertainty by a block bootstrap of the held-out residuals (:data:`DRAWS` draws,
   seed :data:`SEED`): the :data:`~.stages.folds.BLOCKS` contiguous blocks of each file
   resampled with replacement, within the file, the candidate's and the reference's
   blocks drawn together (a paired test; the blocks keep the noise's correlation).  Every
   file is in every draw: an effect that shows in some files only (creep in the dwells,
   a loss at the fastest drive) is seen wherever it is.  A prediction a file's own
   refit supports badly (one training frequency on its field path) is a worse and more
   scattered held-out residual, so a wider interval: support enters through the
   refits, not through a constant.
3. The candidate clears the rule when its gain is material, ``G >= min_gain`` (0.02 by
   default), and real: the ``ALPHA / STRICTER**n`` quantile of the bootstrap gains is
   above zero, ``n`` being the pieces of contrary evidence (:data:`CONTRARY`: a
   fingerprint the refit leaves standing, a fitted parameter at a bound or physically
   implausible, the model-free loop-area or lag test against it, a hold drift a static
   density cannot make).  Each makes the test three times stricter (one-sided 95 %, then
   98.3 %, 99.4 %, ...); none vetoes: a gain far outside the bootstrap's spread clears
   any of them.  Supporting evidence counts the same way, the other way: where the
   model-free evidence (no model involved: loop growth with frequency, hold drift, the
   loops' centre, the lag test) hints the cause, the tail is three times larger (85 %).
4. No single file decides: with any one file left out of the evaluation (the file
   whose removal lowers the gain most, ``rests_on``), the gain over the other files must
   still be distinguishable from none (its quantile at the same tail above zero; being
   material is judged on every file).  A constant M offset that fits one Bouc-Wen minor
   loop and worsens the other six files fails here (measured: +11.8 % with it, +0.3 %
   without); creep seen in two dwells, or a loss at two drive frequencies, does not.
   A cause whose physics confines it to some files (its ``shows_in``: creep to the
   holds, where a static model predicts no change; a coercivity distribution's shape to
   the minor loops, where a density fitted to the large loops is carried over) may rest
   on one of those, unless there is contrary evidence (a gain on one file is weak
   evidence, believed only where nothing speaks against it): the file left out is then
   the most influential of the others.  So may a delay or a dynamic loss on one of the
   fastest drives (their change of M proportional to the rate: at the sweep's 1/4/16 Hz
   the 16 Hz loop carries 16 times the 1 Hz one's).  A constant offset acts on every
   file, so it may rest on none.
   4b. A gain must come from the cause's physics.  A cause with a negative control
   (``Cause.control``) is also compared, by the same test over the files the control
   changes, with the same held-out predictions (each fold's model) with what is
   distinctive of the cause taken out (:func:`against_control`): for a dynamic loss or
   a sensor delay, each loop along a field path driven at two or more rates predicted
   at the set's other rates instead of its own (the mean of their errors).  An extra
   term that only reshapes the static loop predicts as well without its distinctive
   part and fails.  The pooled test only (the gain and its quantile): the row has
   passed the single-file check against its reference.  A control that takes out one
   consequence of the cause only (``Control.refutes``: creep's drift in the holds, its
   reshaping of the driven loops left in) is a refutation test: the row need not beat
   it, but fails where the control clears the same test against the row (the two
   swapped, the evidence the other way round).
5. Forward selection (:mod:`~.stages.decide`): the primary cause is the one of largest
   credible gain (the quantile of 3, the evidence-adjusted lower bound) among those that
   clear against the base; a further cause is added while its model clears against the
   model so far.  There a failed test whose evidence prefers a cause already in the model
   (the lag test preferring the dynamic loss to a delay) is not contrary evidence
   (:func:`contrary_evidence`'s ``present``).
6. ``none``: no candidate clears.

No constant here is per cause.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from hystctl.diagnosis.stages.results import FoldScores, Judgement

ALPHA = 0.05
"""Tail probability of the bootstrap lower bound without contrary evidence [1]."""

STRICTER = 3.0
"""Factor by which each piece of contrary evidence lowers that tail probability: a
likelihood ratio of 3 against the candidate, "substantial" on Jeffreys' scale of
evidence (a fingerprint halved instead of gone, one parameter near its bound are soft
signs, not proofs) [1]."""

DRAWS = 4000
"""Bootstrap draws [-]."""

SEED = 20260425
"""Seed of the bootstrap's generator (PCG64): the same draws on every machine [-]."""

MAX_LEVEL = 0.25
"""The largest tail probability supporting evidence can bring the test to [1]."""

CONTRARY = ("fingerprint", "plausible", "loop_area", "lag", "hold_drift")
"""Gates whose failure is contrary evidence (the held-out statistics of the old gates,
``holdout_gain``, ``holdout_z``, ``bic``, ``every_holdout_improved`` and
``static_validation``, are replaced by the rule and only reported) [-]."""

_TINY = 1e-300


def _draws(files: int, blocks: int) -> np.ndarray:
    rng = np.random.Generator(np.random.PCG64(SEED))
    return rng.integers(0, blocks, size=(DRAWS, files, blocks))


def _gain(c, r):
    """1 - sqrt(c / r) from sums of squares [1]."""
    return 1.0 - np.sqrt(np.maximum(c, _TINY) / np.maximum(r, _TINY))


def judge(candidate: FoldScores, reference: FoldScores, contrary: Sequence[str],
          min_gain: float, against: str, support: Sequence[str] = (),
          confined: Sequence[str] = ()) -> Judgement:
    """The rule (module docstring) for ``candidate`` against ``reference``.

    ``confined``: the files the cause's physics confines its effect to (its
    ``shows_in``); the gain may rest on one of them, not on any other single file,
    when there is no contrary evidence.
    """
    if candidate.labels != reference.labels:
        raise ValueError(f"held-out files differ: {candidate.labels} vs {reference.labels}")
    c, r = candidate.blocks, reference.blocks
    files, blocks = c.shape
    gain = float(_gain(c.sum(), r.sum()))
    bi = _draws(files, blocks)
    rows = np.arange(files)[None, :, None]
    cb, rb = c[rows, bi].sum(axis=2), r[rows, bi].sum(axis=2)  # (draws, files)
    boot = _gain(cb.sum(axis=1), rb.sum(axis=1))
    level = min(ALPHA * STRICTER ** (len(support) - len(contrary)), MAX_LEVEL)
    rests_on, without, without_bound = "", math.nan, math.nan
    # a gain on one file is weak evidence: believed for a confined cause only where
    # nothing speaks against it
    confined = tuple(confined) if not contrary else ()
    free = [k for k, name in enumerate(candidate.labels) if name not in set(confined)]
    if files > 1 and free:
        # no single file decides: the gain over the other files, for the file whose
        # removal lowers it most (among the files the cause is not confined to)
        drop = _gain(c.sum() - c.sum(axis=1), r.sum() - r.sum(axis=1))
        k = min(free, key=lambda q: (float(drop[q]), q))
        rests_on, without = candidate.labels[k], float(drop[k])
        without_bound = float(np.quantile(_gain(cb.sum(axis=1) - cb[:, k],
                                                rb.sum(axis=1) - rb[:, k]), level))
    per = _gain(c.sum(axis=1), r.sum(axis=1))
    effect = math.nan  # the improvement in noise sigmas, on its best file (reported)
    if reference.noise is not None and np.all(reference.noise > 0):
        effect = float(np.sqrt(np.max(np.maximum(r.sum(axis=1) - c.sum(axis=1), 0.0)
                                      / reference.noise)))
    method = (candidate.method if candidate.method == reference.method
              else f"{candidate.method}; reference {reference.method}")
    return Judgement(against, gain, float(np.quantile(boot, 0.05)),
                     float(np.quantile(boot, 0.95)), float(np.quantile(boot, level)), level,
                     float(min_gain), tuple(contrary),
                     dict(zip(candidate.labels, per.tolist(), strict=True)), method,
                     rests_on, without, without_bound, tuple(support), effect,
                     tuple(confined))


def against_control(candidate: FoldScores, contrary: Sequence[str], min_gain: float,
                    support: Sequence[str] = (), refutes: Sequence[str] = ()
                    ) -> Judgement | None:
    """A row's rule against its cause's negative control (module docstring, step 4b).

    ``candidate.controls`` holds, for each variant of each control (a rate effect's: each
    drive rate of the set), the same held-out predictions with the files the variant
    changes predicted by it.  A file's control is the mean of its sums of squares over
    the variants that change it (for a rate effect the same model with one rate for
    every loop, the rate not chosen).  The rule (:func:`judge`, the same tail) compares
    the candidate with it over the files it changes (the pooled test: gain and quantile,
    not the single-file check the row passed against its reference); with several
    controls (a composed cause's) the least favourable judgement is returned (a failed
    one first).  None without controls.

    ``refutes``: the controls (their ``what``) that take out one consequence of the cause
    only (``Control.refutes``): there the control is judged as the candidate and the row
    as its reference, by the same test with the evidence the other way round (the row's
    supporting evidence counts against the control, its contrary evidence for it), and
    the row fails only where the control clears (``Judgement.refutation``).

    The least favourable single variant was tried instead and rejected: the control
    then picks its rate on the held-out files, and a Bouc-Wen delay set (seed 1003),
    whose delay refitted without the 16 Hz loop is too long for it, lost to itself at
    4 Hz by 99 % on that loop although its gain against the base is +16 %.
    """
    worst = None
    for what in dict.fromkeys(w for w, *_ in candidate.controls):
        mine = [(v, b, c) for w, v, b, c in candidate.controls if w == what]
        stack = np.array([b for _, b, _ in mine])
        changed = np.array([c for _, _, c in mine])  # (variants, files)
        files = np.flatnonzero(changed.any(axis=0))
        if files.size == 0:
            continue
        mean = np.array([stack[changed[:, k], k].mean(axis=0) for k in files])
        labels = tuple(candidate.labels[k] for k in files)
        j = _control_test(FoldScores(labels, candidate.blocks[files], candidate.method),
                          FoldScores(labels, mean, candidate.method),
                          f"{what} ({', '.join(v for v, _, _ in mine)})",
                          what in set(refutes), contrary, min_gain, support)
        key = (j.control_passed, -j.bound if j.refutation else j.bound)
        if worst is None or key < worst[0]:
            worst = (key, j)
    return None if worst is None else worst[1]


def _control_test(row: FoldScores, ctrl: FoldScores, name: str, refutation: bool,
                  contrary: Sequence[str], min_gain: float, support: Sequence[str]
                  ) -> Judgement:
    """The row against one control, or the control against the row (a refutation, the
    evidence the other way round): the pooled test only, since the row has passed "no
    single file decides" against its reference and a control asks only where its gain
    comes from."""
    j = (judge(ctrl, row, support, min_gain, name, contrary) if refutation
         else judge(row, ctrl, contrary, min_gain, name, support))
    return replace(j, rests_on="", without=math.nan, without_bound=math.nan,
                   refutation=refutation)


def contrary_evidence(gates, present: Sequence[str] = ()) -> tuple[str, ...]:
    """The failed gates that are contrary evidence (:data:`CONTRARY`) [-].

    ``present``: the causes already in the model a forward step adds to.  A test that
    failed only because its evidence prefers one of them (the lag test preferring the
    dynamic loss over a delay, as the one explanation of a lag) says nothing against the
    addition, so it does not count.
    """
    present = set(present)
    return tuple(g.name for g in gates if g.name in CONTRARY and not g.passed
                 and not (g.favours and g.favours in present))
