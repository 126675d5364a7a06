"""Stage 1: the parametric static base and its statistics.

:func:`fit_base` fits the quasi-static HEM (normal densities) on the training files:
the M parameters on M alone from :func:`base_starts` (best by :func:`lower_cost`,
then :func:`restarted_fit`), the strain law by linear least squares
(:func:`strain_fit`); it returns the :class:`Base` (fit, training and held-out signals,
RSS, n_eff, parameter count, cost, noise and the regime from :func:`regime`).
:func:`stuck_base` refits the base from each accepted extension's solution mapped back
to the base coordinates (:func:`base_coordinates`) and returns a start with a lower
cost, or None (the pipeline then redoes the diagnosis from it).  :func:`fit_parameters`
turns bounds and a start into the fit's parameters; :data:`M_FIXED` is what the M fits
hold fixed.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CATALOGUE,
    CAUSES,
    NONE,
    STRAIN_NAME,
    Bounds,
    Signals,
    build_model,
    changes_strain_law,
    entry,
    parts,
    with_capability,
)
from hystctl.diagnosis.stages.prepare import Setup, model_fit, training_stats
from hystctl.diagnosis.stages.results import Candidate, ModelFit
from hystctl.diagnosis.statistics import difference_noise, effective_size
from hystctl.errors import FitError, HystctlError
from hystctl.fitting import FitParameter, fit_model
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.parameters import QuadratureSettings

#: Relative cost difference below which two fits tie (:func:`lower_cost`) [1].
COST_TIE = 1e-9


#: Fixed while the M parameters are fitted; the strain coefficient comes after.
M_FIXED = {STRAIN_NAME: 1e-15}


def fit_parameters(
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


@dataclass(frozen=True)
class Base:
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
    #: the joint density fitter of a base built by :func:`~.density_bases.joint_density_rows` (its
    #: refit of the cause fits the weights with the cause's own parameters; one of
    #: :data:`~.refits.JOINT_FITS`' fitters)
    dynamic: object = None


def regime(setup: Setup, fit: ModelFit, st: Sequence[Signals]) -> tuple[float, float, bool]:
    """(noise_M, rho, misfit-dominated?) from the training residuals of a base fit."""
    s = setup.settings
    noise_M, noise_rho = difference_noise([sg.residual for sg in st])
    misfit = bool(noise_rho >= s.misfit_rho and noise_M > 0
                  and fit.holdout_rmse_M >= s.misfit_ratio * noise_M)
    return noise_M, noise_rho, misfit


def fit_base(setup: Setup, extra_starts: Sequence[dict[str, float]] = (),
             tick: Callable[[int], None] = lambda n=1: None) -> Base:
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
                fit_parameters(setup.guess, start, list(BASE_NAMES)), train,
                use_strain=False, max_nfev=s.max_nfev, fixed=M_FIXED, lattice=None,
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
                         s.max_nfev, M_FIXED)
    values = {**best.fixed, **best.values}
    if setup.use_strain:
        values.update(strain_fit(NONE, values, train, quad))
    fit, st, sh = model_fit(NONE, values, quad, setup.scorer, train, setup.hold, best.nfev,
                             _time.perf_counter() - t0)
    rss, n, parts = training_stats(setup.scorer, st)
    noise_M, noise_rho, misfit = regime(setup, fit, st)
    return Base("parametric", values, fit, st, sh, rss, n, effective_size(parts),
                 len(setup.base_names), best.cost, noise_M, noise_rho, misfit, None, best)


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
    quartic = changes_strain_law(cause)
    model = build_model(cause, {**values, STRAIN_NAME: values.get(STRAIN_NAME, 1e-15),
                                **({"quartic_coefficient": 0.0} if quartic else {})}, quad,
                        static=static)
    ms, ss = [], []
    for e in train:
        if e.strain is None:
            continue
        m = model.magnetization(e.field, e.time)
        for p in with_capability("strain_of_true_m", parts(cause)):
            # the strain follows the true magnetization, not the sensor's reading
            m = m - values[CATALOGUE[p].extra[0].name]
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


def base_coordinates(cause: str, values: dict[str, float]) -> dict[str, float]:
    """An extension's fitted values mapped to a start of the base model [SI].

    Extra parameters are dropped; a lognormal density (10) becomes the normal (9)
    with its mean and standard deviation.
    """
    own = entry(cause)
    if own is not None and own.to_base is not None:
        return own.to_base(values)
    return {k: x for k, x in values.items() if k in BASE_NAMES}


def stuck_base(setup: Setup, base: Base, accepted: Sequence[Candidate]):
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
                fit_parameters(setup.guess, base_coordinates(c.cause, c.values),
                                list(BASE_NAMES)),
                setup.train, use_strain=False, max_nfev=s.max_nfev, fixed=M_FIXED,
                lattice=None)
            res = restarted_fit(lambda v: build_model(NONE, v, quad), res, setup.train,
                                s.restarts, s.max_nfev, M_FIXED)
        except HystctlError:
            continue
        if res.cost < base.cost * (1.0 - 1e-3) and (better is None or lower_cost(res, better)):
            better = res
    return None if better is None else dict(better.values)
