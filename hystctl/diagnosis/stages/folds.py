"""Leave-one-file-out scores: every file predicted by a model fitted without it.

The decision rule (:mod:`~.stages.rule`) compares candidates on files they were not
fitted to, every file in turn, so no single hold-out choice decides a verdict.  This
module produces, for one model, the held-out residual of every file, cut into
:data:`BLOCKS` contiguous blocks (their sums of squares, for the block bootstrap of
the rule):

* :func:`parametric` -- a model fitted by least squares (the parametric HEM and every
  extension of it, and the extra parameters of a cause on a fixed relay density),
  refitted on the other files from its fitted values (the same bounded least squares).
  A linearized refit (Gauss-Newton from the fit, the approximate leave-one-out of a
  smooth fit) was tried and rejected: a relay model's residual is a staircase in its
  parameters, and on the 7 files of a rate set the linearized held-out sums were up to
  6 times the refitted ones.
* :func:`density` -- the nonparametric relay density, refitted on the other files by
  its non-negative least squares at the penalty chosen on all training files.
* :func:`strain_law` -- a strain law (the quartic term), refitted by linear least
  squares on the other files and judged at the measured M (its channel,
  :data:`~.stages.prepare.STRAIN_LAW`).
* :func:`fixed` -- a model with nothing refitted (a relay density held at its weights,
  the reference of the causes fitted on it): its residual as it is.

Residuals are in the scorer's units (M over the data set's M range; the strain over its
range), the channel each model's parameters were fitted to.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np

from hystctl.diagnosis.catalogue import STRAIN_NAME
from hystctl.diagnosis.causes.base import Control
from hystctl.diagnosis.density import DensitySettings, leave_one_out, leave_one_out_chosen
from hystctl.diagnosis.stages.prepare import Scorer, file_label
from hystctl.diagnosis.stages.results import FoldScores
from hystctl.diagnosis.statistics import difference_noise
from hystctl.fitting import FitParameter, settle
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel

BLOCKS = 16
"""Contiguous blocks each file's held-out residual is cut into (the bootstrap's unit
within a file: a block of 1/16 of a record spans many noise correlation lengths) [-]."""
FOLD_STEPS = 3
"""Trust-region steps of a fold's refit (each one evaluation and one forward-difference
Jacobian): it starts at the fit on nearly the same files and need only settle, not
search [-]."""


def block_sums(residual: np.ndarray) -> np.ndarray:
    """Sums of squares of :data:`BLOCKS` contiguous blocks of ``residual`` [1]."""
    r = np.asarray(residual, dtype=float)
    return np.array([float(b @ b) for b in np.array_split(r, BLOCKS)])


def noise_floor(residual: np.ndarray) -> float:
    """The sum of squares measurement noise alone leaves in ``residual``: its samples
    times the square of its difference-based noise sigma [1]."""
    sigma, _ = difference_noise([np.asarray(residual, dtype=float)])
    return float(np.size(residual) * sigma**2) if math.isfinite(sigma) else math.nan


def _scores(experiments: Sequence[Experiment], residuals: Sequence[np.ndarray],
            method: str, controls: tuple = ()) -> FoldScores:
    return FoldScores(tuple(file_label(e) for e in experiments),
                      np.array([block_sums(r) for r in residuals]), method,
                      np.array([noise_floor(r) for r in residuals]), controls)


def _m_residual(model: HysteresisModel, e: Experiment, scorer: Scorer) -> np.ndarray:
    return (e.magnetization - model.magnetization(e.field, e.time)) / scorer.m_range


def fixed(model: HysteresisModel, experiments: Sequence[Experiment], scorer: Scorer
          ) -> FoldScores:
    """The M residual of a model with nothing refitted, file by file."""
    return _scores(experiments, [_m_residual(model, e, scorer) for e in experiments],
                   "nothing refitted")


def parametric(build: Callable[[dict[str, float]], HysteresisModel],
               params: Sequence[FitParameter], values: Mapping[str, float],
               experiments: Sequence[Experiment], scorer: Scorer,
               controls: Sequence[Control] = ()) -> FoldScores:
    """Leave-one-file-out M residuals of a least-squares fit (module docstring).

    ``build(values)`` makes the model; ``params`` are the fitted parameters (their
    bounds), ``values`` every value the model needs, at the fit.  Each fold is
    :data:`FOLD_STEPS` trust-region steps of the same least squares on the other files
    from those values (:func:`hystctl.fitting.settle`).  ``controls``: the cause's negative
    controls (:class:`~hystctl.diagnosis.causes.base.Control`): each fold's model also
    predicts its held-out file as each variant of each control that changes it
    (``FoldScores.controls``; a file a variant leaves alone keeps its residual).
    """
    names = {p.name for p in params}
    params = [replace(p, initial=float(np.clip(values[p.name], p.lower, p.upper)))
              for p in params if p.name in values]
    exps = list(experiments)
    if not params:
        return fixed(build(dict(values)), exps, scorer)
    fixed_values = {k: v for k, v in values.items() if k not in names}
    variants = [(c, label, files) for c in controls
                for label, files in c.variants(exps).items() if files]
    held, control = [], []
    for k, e in enumerate(exps):
        others = [x for q, x in enumerate(exps) if q != k]
        at = settle(build, params, others, max_nfev=FOLD_STEPS, fixed=fixed_values)
        model = build({**values, **at})
        held.append(r := _m_residual(model, e, scorer))
        control.append(_control_residuals(model, k, e, r, variants, scorer))
    return _scores(exps, held, f"refitted without the file ({FOLD_STEPS} steps from the fit)",
                   _control_blocks(control, variants))


def _control_blocks(control: Sequence[list[np.ndarray]], variants: Sequence[tuple]
                    ) -> tuple[tuple[str, str, np.ndarray, np.ndarray], ...]:
    """``FoldScores.controls`` from each file's residuals under each variant: what the
    control does, the variant's label, its block sums and the files it changes."""
    return tuple((c.what, label, np.array([block_sums(x[v]) for x in control]),
                  np.array([k in files for k in range(len(control))]))
                 for v, (c, label, files) in enumerate(variants))


def _control_residuals(model: HysteresisModel, k: int, e: Experiment, residual: np.ndarray,
                       variants: Sequence[tuple], scorer: Scorer) -> list[np.ndarray]:
    """File ``k``'s held-out residual under each control variant (its own residual where
    the variant leaves it alone)."""
    return [residual if k not in files else
            (e.magnetization - c.predict(model, e, files[k])) / scorer.m_range
            for c, _, files in variants]


def density(experiments: Sequence[Experiment], penalty: float, symmetric: bool,
            scorer: Scorer) -> FoldScores:
    """Leave-one-file-out M residuals of the relay density refitted without each file.

    With three or more files each fold's penalty is chosen by the other folds' held-out
    errors over the whole penalty grid
    (:func:`~hystctl.diagnosis.density.leave_one_out_chosen`): the score then depends on
    no choice of training files.  With two, at ``penalty``
    (:func:`~hystctl.diagnosis.density.leave_one_out`).
    """
    exps = list(experiments)
    settings = DensitySettings(history="as_recorded", weighting="pooled",
                               symmetric=symmetric, refine=False)
    if len(exps) >= 3:
        m, chosen = leave_one_out_chosen(exps, settings)
        how = ("relay density refitted without the file (its penalty chosen by the other "
               f"files' held-out errors: {', '.join(f'{p:g}' for p in chosen)})")
    else:
        m = leave_one_out(exps, replace(settings, penalties=(penalty,)), penalty)
        how = "relay density refitted without the file"
    held = [(e.magnetization - mk) / scorer.m_range for e, mk in zip(exps, m, strict=True)]
    return _scores(exps, held, how)


STRAIN_POWERS = {STRAIN_NAME: 2, "quartic_coefficient": 4}
"""The power of M each strain coefficient multiplies: lambda = zeta M^2 + gamma_2 M^4 [-]."""


def strain_law(names: Sequence[str], experiments: Sequence[Experiment], scorer: Scorer
               ) -> FoldScores:
    """Leave-one-file-out residuals of the strain law in ``names`` at the measured M.

    The law is linear in its coefficients (:data:`STRAIN_POWERS`), so each fold is a
    linear least-squares fit on the other files' strain.
    """
    exps = list(experiments)
    a = [np.column_stack([np.asarray(e.magnetization, float) ** STRAIN_POWERS[n]
                          for n in names]) for e in exps]
    y = [np.zeros(len(e)) if e.strain is None else np.asarray(e.strain, float) for e in exps]
    a = [ak if e.strain is not None else 0.0 * ak for ak, e in zip(a, exps, strict=True)]
    scale = scorer.s_range if scorer.s_range > 0 else 1.0
    held = []
    for k in range(len(exps)):
        ak = np.vstack([a[q] for q in range(len(exps)) if q != k])
        yk = np.concatenate([y[q] for q in range(len(exps)) if q != k])
        norm = np.maximum(np.sqrt(np.sum(ak**2, axis=0)), 1e-300)
        coef = np.linalg.lstsq(ak / norm, yk, rcond=None)[0] / norm
        held.append((y[k] - a[k] @ coef) / scale)
    return _scores(exps, held, "strain law refitted without the file")


def strain_names(values: Mapping[str, float]) -> list[str]:
    """The strain coefficients among ``values`` (zeta and the quartic gamma_2) [-]."""
    return [n for n in (STRAIN_NAME, "quartic_coefficient") if n in values]
