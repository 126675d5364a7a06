"""Generic bounded least squares of any hysteresis model to M-H and strain-H data.

:class:`FitParameter`, :func:`fit_model`, :class:`FitResult` and :func:`predict`
work for every :class:`~hystctl.models.base.HysteresisModel` built by a factory
``build(values) -> model``; diagnosis reuses them for the extended models, and
:mod:`hystctl.fitting.hem` gives the factories of (14).

Residuals and scaling
---------------------
For each experiment the model is run along the measured field history (with
the measured sample times, so rate-dependent models get their ``dt``).  The
magnetization residual is ``(M_model - M_data) / range(M)`` and, where strain
is measured and used, the strain residual is
``strain_weight * (lambda_model - lambda_data) / range(lambda)``, ranges taken
over all fit data; both channels are then dimensionless and of equal weight.

Coordinates
-----------
``least_squares`` works in coordinates z: ``z = ln p`` for a ``log=True``
parameter and ``z = p / s`` (``s = |initial|``, or the bound width if the
initial value is 0) otherwise.  Both make a unit step in z a relative change
of the parameter, so one finite-difference step suits all.

Finite differences for relay models
-----------------------------------
A discretized relay model (14) is piecewise constant in its switching
thresholds: moving a threshold changes M only when the threshold crosses a
sampled field value.  A tiny step (scipy's default ~1.5e-8) then sees only the
smooth part of the response (the weights) and misses the switching part, or
hits a jump and returns a spike.  The default step therefore moves thresholds
by a few field samples: ``diff_step = clip(3 * max|dH| / max|H|, 1e-3, 5e-2)``,
the relative threshold shift that spans about three sample spacings, in z
units, used as the absolute forward-difference step of every Jacobian of the
fit (:class:`_Shifted`).  The Jacobian for the
confidence intervals is recomputed at the solution by central differences with
step ``max(diff_step, COVARIANCE_STEP)`` (0.1), which averages over many relay
jumps; with a small step the jump noise inflates J^T J and the intervals come
out too narrow.

Evaluation lattice (machine-independent fits)
---------------------------------------------
On a relay staircase the trust-region path is chaotic: a round-off-level change
anywhere (data perturbed by 1e-12, the BLAS kernel or thread count inside the
step's SVD, the order of the residual rows) moves an iterate by ~1e-12, which
sooner or later moves a threshold across a field sample; from there the paths
part and the fit stops somewhere else along a flat valley, at a cost a few per
cent away, enough to flip a diagnosis.  So the model is evaluated only on a
lattice in z: multiples of ``q``, the power of two at or below ``diff_step / 64``
(:func:`lattice_spacing`; far below the step that resolves relay jumps, and the
same for data that differ by round-off), within the bounds; the difference
step is a multiple of ``q`` too, and the solution is a lattice point (a fit is
therefore precise to ``q``, a relative 1e-5 to 8e-4 of each parameter).
The lattice is opt-in (``lattice=None``): diagnosis, whose verdicts compare fits
of relay models, uses it; a smooth fit to precise data keeps full precision
(with 0.5 % noise on 600 samples a linear coefficient's 95 % interval is about
4e-4 wide, as wide as the lattice, which would spoil its coverage).  Two
paths that differ by round-off then evaluate bit-identical parameters, see
identical residuals (up to the perturbation of the data itself) and stay
together; they part only if an iterate falls within their difference of a
rounding boundary (a 1e-12 change of the data moves the iterates by 1e-10 to
1e-9, about 1e-6 of the spacing, per coordinate and evaluation).

Confidence and identifiability
------------------------------
With the Jacobian J of the scaled residuals in z and s^2 = 2 cost / (m - r)
(m residuals, r = numerical rank), cov_z = s^2 (J^T J)^+; the 95 % half-width
of a parameter is ``t_{0.975, m-r} * sqrt(cov_z) * |dp/dz|`` (delta method:
``dp/dz = p`` for log parameters).  The SVD of J gives the singular values;
a direction whose singular value relative to the largest is below
``rcond`` (default 1e-3: the data constrain it a thousand times less than the
best-determined one, so an O(1) relative change along it changes the cost by
less than 1e-6 of what the same change does along the best direction) is
reported as not identifiable, named as the parameter combination
``prod p_i^{v_i}`` along the right singular vector v, and every parameter that
loads on it (|v_i| > 0.1) gets ``confidence = None`` with the reason.  A
parameter whose delta-method interval would reach zero or beyond (half-width
>= value for a positive parameter) is weakly determined: the symmetric
interval means nothing, so it is reported as None with that reason too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from hystctl.errors import FitError, HystctlError
from hystctl.fitting.identifiability import (  # noqa: F401  (re-exported)
    DEFAULT_RCOND,
    LOADING_THRESHOLD,
    FitParameter,
    Identifiability,
    NullDirection,
    _combination,
    _parameter_confidence,
    identifiability,
)
from hystctl.fitting.intervals import (
    degrees_of_freedom,
    residual_variance,
    t_quantile,
)
from hystctl.fitting.jacobian import (  # noqa: F401  (re-exported)
    COVARIANCE_STEP,
    _central_jacobian,
    _Shifted,
    lattice_spacing,
)
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.runtime import evaluation_threads

Build = Callable[[dict[str, float]], HysteresisModel]


@dataclass(frozen=True)
class RMSE:
    """Root-mean-square error of a channel [unit of the channel] and in % of the data range."""

    absolute: float
    percent: float

    def as_dict(self) -> dict[str, float]:
        return {"abs": self.absolute, "percent": self.percent}


@dataclass(frozen=True)
class FitResult:
    """A converged least-squares fit.

    Attributes
    ----------
    values : dict
        Fitted parameter name -> value [unit of the parameter].
    fixed : dict
        Parameters held fixed and passed to ``build`` [unit of the parameter].
    confidence : dict
        Name -> half-width of the 95 % interval, or None (see ``reasons``).
    reasons : dict
        Name -> why its confidence is None [-].
    singular_values : ndarray
        Singular values of the scaled Jacobian [1].
    identifiability : Identifiability
    covariance : ndarray
        Covariance of the fitted coordinates z [1].
    cost : float
        Final 0.5 * sum of squared scaled residuals [1].
    converged : bool
        Always True for a returned result (an unconverged fit raises) [-].
    nfev : int
        Model evaluations, Jacobian ones included [-].
    status : int
        scipy ``least_squares`` status [-].
    message : str
        scipy's termination message [-].
    residuals : list of ndarray
        Per experiment, M_model - M_data [A/m].
    strain_residuals : list of ndarray or None
        Per experiment, strain_model - strain_data, None where not fitted [1].
    rmse : dict
        ``"M"`` (and ``"strain"`` where fitted) -> :class:`RMSE` over all fit data.
    diff_step : float
        Finite-difference step used, in z units [1].
    jacobian : ndarray
        Central-difference Jacobian of the scaled residuals in z at the solution [1].
    parameters : tuple of FitParameter
        The fitted parameters, in Jacobian column order.
    """

    values: dict[str, float]
    fixed: dict[str, float]
    confidence: dict[str, float | None]
    reasons: dict[str, str]
    singular_values: np.ndarray
    identifiability: Identifiability
    covariance: np.ndarray
    cost: float
    converged: bool
    nfev: int
    status: int
    message: str
    residuals: list[np.ndarray]
    strain_residuals: list[np.ndarray | None]
    rmse: dict[str, RMSE]
    diff_step: float
    jacobian: np.ndarray = field(repr=False, compare=False)
    parameters: tuple[FitParameter, ...] = field(repr=False, compare=False)
    build: Build = field(repr=False, compare=False)

    def weak_directions(self, threshold: float) -> list[NullDirection]:
        """Directions with relative singular value below ``threshold`` (a looser rcond)."""
        return identifiability(self.jacobian, self.parameters, threshold).null_directions

    @property
    def all_values(self) -> dict[str, float]:
        """Fitted and fixed values together, as passed to ``build``."""
        return {**self.fixed, **self.values}

    def model(self) -> HysteresisModel:
        """The fitted model (a fresh instance)."""
        return self.build(self.all_values)

    def predict(self, experiment: Experiment) -> tuple[np.ndarray, np.ndarray | None]:
        """The fitted model's M [A/m] and strain [1] along ``experiment``."""
        return predict(self.model(), experiment)


def predict(
    model: HysteresisModel, experiment: Experiment
) -> tuple[np.ndarray, np.ndarray | None]:
    """Run ``model`` along ``experiment``'s field and time.

    Returns
    -------
    M : ndarray
        Magnetization [A/m].
    strain : ndarray or None
        Magnetostriction [1], None where the model has no strain model.
    """
    m = model.magnetization(experiment.field, experiment.time)
    try:
        strain = model.strain(m)
    except NotImplementedError:
        strain = None
    return m, strain


def rmse(model_values: Sequence[np.ndarray], data: Sequence[np.ndarray]) -> RMSE:
    """RMSE of pooled samples [unit] and as % of the pooled data range (max - min)."""
    res = np.concatenate([np.asarray(a) - np.asarray(b) for a, b in zip(model_values, data,
                                                                          strict=True)])
    pooled = np.concatenate([np.asarray(b) for b in data])
    value = float(np.sqrt(np.mean(res**2)))
    span = float(np.ptp(pooled))
    return RMSE(value, 100.0 * value / span if span > 0 else math.inf)


def default_diff_step(experiments: Sequence[Experiment]) -> float:
    """Relative finite-difference step that shifts relay thresholds ~3 field samples [1]."""
    dh = max(float(np.max(np.abs(np.diff(e.field)))) for e in experiments)
    hmax = max(float(np.max(np.abs(e.field))) for e in experiments)
    if hmax <= 0:
        return 1e-3
    return float(np.clip(3.0 * dh / hmax, 1e-3, 5e-2))


def residual_scales(experiments: Sequence[Experiment], use_strain: bool,
                    strain_weight: float | None) -> tuple[float, bool, float, float]:
    """(range of M [A/m], whether strain is fitted, range of strain [1], its weight [1]).

    The residual scaling of every fit (module doc, "Residuals and scaling"): ranges over
    all fit data; strain is fitted only where asked for, present and not constant.
    """
    m_range = float(np.ptp(np.concatenate([np.asarray(e.magnetization, float)
                                           for e in experiments])))
    if m_range <= 0:
        raise FitError("the fit data's magnetization is constant; nothing to fit")
    strains = [e.strain for e in experiments if e.strain is not None]
    fitted = bool(use_strain and strains)
    s_range = float(np.ptp(np.concatenate(strains))) if fitted else 0.0
    if fitted and s_range <= 0:
        fitted = False
    return m_range, fitted, s_range, 1.0 if strain_weight is None else float(strain_weight)


class _Objective:
    """Scaled residual vector of a parameter vector z; counts evaluations."""

    def __init__(self, build, parameters, fixed, experiments, use_strain, strain_weight):
        self.build = build
        self.parameters = list(parameters)
        self.fixed = dict(fixed)
        self.experiments = list(experiments)
        self.m_range, self.use_strain, self.s_range, self.strain_weight = residual_scales(
            self.experiments, use_strain, strain_weight)
        self.nfev = 0

    def values(self, z: np.ndarray) -> dict[str, float]:
        return {p.name: p.from_z(float(zi)) for p, zi in zip(self.parameters, z, strict=True)}

    def curves(self, z: np.ndarray):
        values = self.values(z)
        try:
            model = self.build({**self.fixed, **values})
        except (HystctlError, ValueError) as exc:
            raise FitError(f"the model cannot be built at {values}: {exc}") from None
        out = []
        for e in self.experiments:
            m, strain = predict(model, e)
            if not self.use_strain or e.strain is None:
                strain = None
            elif strain is None:
                raise FitError(
                    f"{type(model).__name__} has no strain model but the data have strain; "
                    "fit with use_strain = false"
                )
            out.append((m, strain))
        return out

    def __call__(self, z: np.ndarray) -> np.ndarray:
        self.nfev += 1
        return self.residual(z)

    def at_all(self, points: Sequence[np.ndarray]) -> list[np.ndarray]:
        """The residual vectors at every point of ``points``, evaluated on
        :func:`~hystctl.runtime.evaluation_threads` threads (the points are independent
        and each is computed as :meth:`residual` computes it alone, so the result does
        not depend on the thread count)."""
        threads = min(evaluation_threads(), len(points))
        self.nfev += len(points)
        if threads <= 1:
            return [self.residual(z) for z in points]
        with ThreadPoolExecutor(threads) as pool:
            return list(pool.map(self.residual, points))

    def residual(self, z: np.ndarray) -> np.ndarray:
        """The scaled residual vector at ``z`` (not counted)."""
        parts = []
        for e, (m, strain) in zip(self.experiments, self.curves(z), strict=True):
            parts.append((m - e.magnetization) / self.m_range)
            if self.use_strain and strain is not None and e.strain is not None:
                parts.append(self.strain_weight * (strain - e.strain) / self.s_range)
        r = np.concatenate(parts)
        if not np.all(np.isfinite(r)):
            raise FitError(f"the model gives NaN or inf at {self.values(z)}; tighten the bounds")
        return r


def _residual_curves(objective: _Objective, z: np.ndarray, experiments: Sequence[Experiment]
                     ) -> tuple[list[np.ndarray], list[np.ndarray | None], dict[str, RMSE]]:
    """(M residuals, strain residuals or None, RMSE per channel) at the solution ``z``."""
    curves = objective.curves(z)
    residuals = [mm - e.magnetization for e, (mm, _) in zip(experiments, curves, strict=True)]
    strain_res: list[np.ndarray | None] = [
        (s - e.strain) if (objective.use_strain and s is not None and e.strain is not None)
        else None
        for e, (_, s) in zip(experiments, curves, strict=True)
    ]
    errors = {"M": rmse([c[0] for c in curves], [e.magnetization for e in experiments])}
    pairs = [(s, e.strain) for e, (_, s) in zip(experiments, curves, strict=True)
             if objective.use_strain and s is not None and e.strain is not None]
    if pairs:
        errors["strain"] = rmse([a for a, _ in pairs], [b for _, b in pairs])
    return residuals, strain_res, errors


def fit_model(
    build: Build,
    parameters: Sequence[FitParameter],
    experiments: Sequence[Experiment],
    *,
    use_strain: bool = True,
    strain_weight: float | None = None,
    max_nfev: int = 100,
    fixed: Mapping[str, float] | None = None,
    diff_step: float | None = None,
    rcond: float = DEFAULT_RCOND,
    ftol: float = 1e-8,
    xtol: float = 1e-8,
    gtol: float = 1e-8,
    lattice: float | None = 0.0,
) -> FitResult:
    """Fit ``build(values)`` to ``experiments`` by bounded least squares.

    Parameters
    ----------
    build : callable
        ``build({name: value}) -> HysteresisModel``; receives fitted and fixed values.
    parameters : sequence of FitParameter
        Parameters to fit, with initial values and bounds.
    experiments : sequence of Experiment
        Fit data: field, magnetization, optional time and strain.
    use_strain : bool
        Fit strain-H data too where the experiments have it.
    strain_weight : float or None
        Weight of the scaled strain residuals relative to the scaled M ones (1 if None).
    max_nfev : int
        Most residual evaluations scipy may spend (excluding its Jacobian
        evaluations); reaching it is a failure.
    fixed : mapping or None
        Values held fixed, passed to ``build`` with the fitted ones.
    diff_step : float or None
        Finite-difference step in z units; None for :func:`default_diff_step`.
    rcond : float
        Relative singular value below which a direction is not identifiable.
    ftol, xtol, gtol : float
        scipy ``least_squares`` tolerances.
    lattice : float or None
        Spacing in z units of the evaluation lattice (see the module doc,
        "Evaluation lattice"); None for :func:`lattice_spacing` (the power of two
        at or below ``diff_step / 64``), 0 (the default) to evaluate the model at
        scipy's iterates as they are [1].

    Returns
    -------
    FitResult

    Raises
    ------
    FitError
        If the fit does not converge (scipy status <= 0, e.g. ``max_nfev``
        reached), with the final cost; or if the model cannot be evaluated.
    """
    parameters = list(parameters)
    experiments = list(experiments)
    if not parameters:
        raise FitError("no parameters to fit; list at least one")
    if not experiments:
        raise FitError("no fit data; give at least one experiment")
    names = [p.name for p in parameters]
    if len(set(names)) != len(names):
        raise FitError(f"parameter names repeat: {names}")
    fixed = dict(fixed or {})
    clash = set(fixed) & set(names)
    if clash:
        raise FitError(f"parameters {sorted(clash)} are both fitted and fixed; choose one")
    objective = _Objective(build, parameters, fixed, experiments, use_strain, strain_weight)
    step = default_diff_step(experiments) if diff_step is None else float(diff_step)
    z0 = np.array([p.to_z(p.initial) for p in parameters])
    lo = np.array([p.to_z(p.lower) for p in parameters])
    hi = np.array([p.to_z(p.upper) for p in parameters])
    # Centre z on the start so scipy's step diff_step * max(1, |z|) is diff_step there.
    shift = z0.copy()
    q = lattice_spacing(step) if lattice is None else float(lattice)
    shifted = _Shifted(objective, shift, lo, hi, step, q)
    sol = optimize.least_squares(
        shifted, z0 - shift, bounds=(lo - shift, hi - shift), method="trf",
        jac=shifted.jacobian, x_scale=1.0, max_nfev=max_nfev, ftol=ftol, xtol=xtol, gtol=gtol,
    )
    if sol.status <= 0:
        raise FitError(
            f"least squares did not converge after {sol.nfev} evaluations (final cost "
            f"{sol.cost:.6g}, scipy: {sol.message}); raise max_nfev, improve the initial "
            "values or fix poorly determined parameters"
        )
    z = shifted.snap(sol.x)
    jac = _central_jacobian(objective, z, lo, hi, max(step, COVARIANCE_STEP))
    r = objective(z)
    ident = identifiability(jac, parameters, rcond)
    m = r.size
    rank = int(np.sum(ident.relative_singular_values >= rcond))
    dof = degrees_of_freedom(m, rank)
    s2 = residual_variance(float(r @ r), dof)
    cov = s2 * np.linalg.pinv(jac.T @ jac, rcond=rcond**2, hermitian=True)
    tq = t_quantile(dof)
    values = objective.values(z)
    confidence, reasons = _parameter_confidence(parameters, values, ident, cov, tq)
    residuals, strain_res, errors = _residual_curves(objective, z, experiments)
    return FitResult(
        values=values, fixed=fixed, confidence=confidence, reasons=reasons,
        singular_values=ident.singular_values, identifiability=ident, covariance=cov,
        cost=float(sol.cost), converged=True, nfev=objective.nfev, status=int(sol.status),
        message=str(sol.message), residuals=residuals, strain_residuals=strain_res,
        rmse=errors, diff_step=step, jacobian=jac, parameters=tuple(parameters), build=build,
    )


def settle(
    build: Build,
    parameters: Sequence[FitParameter],
    experiments: Sequence[Experiment],
    *,
    max_nfev: int,
    fixed: Mapping[str, float] | None = None,
    use_strain: bool = False,
) -> dict[str, float]:
    """A few trust-region steps of :func:`fit_model`'s least squares from ``parameters``'
    initial values: the values reached within ``max_nfev`` evaluations [unit of each].

    For a refit that starts at the solution on nearly the same data (a leave-one-file-out
    fold) and need only settle: no failure on the budget, no covariance, the same
    objective, scaling, finite-difference step and evaluation lattice as
    ``fit_model(..., lattice=None)``.  Raises FitError where the model cannot be
    evaluated.

    Examples
    --------
    >>> from hystctl.fitting import FitParameter
    >>> from hystctl.measurements import Experiment
    >>> import numpy as np
    >>> class Line:
    ...     def __init__(self, v): self.v = v
    ...     def magnetization(self, h, t=None): return self.v["a"] * np.asarray(h)
    ...     def strain(self, m): raise NotImplementedError
    >>> h = np.linspace(-1.0, 1.0, 50)
    >>> e = Experiment("line", h, 3.0 * h)
    >>> v = settle(Line, [FitParameter("a", 1.0, 0.1, 10.0)], [e], max_nfev=20)
    >>> round(v["a"], 3)
    3.0
    """
    parameters = list(parameters)
    objective = _Objective(build, parameters, dict(fixed or {}), list(experiments),
                           use_strain, None)
    step = default_diff_step(experiments)
    z0 = np.array([p.to_z(p.initial) for p in parameters])
    lo = np.array([p.to_z(p.lower) for p in parameters])
    hi = np.array([p.to_z(p.upper) for p in parameters])
    shifted = _Shifted(objective, z0.copy(), lo, hi, step, lattice_spacing(step))
    sol = optimize.least_squares(shifted, np.zeros_like(z0), bounds=(lo - z0, hi - z0),
                                 method="trf", jac=shifted.jacobian, x_scale=1.0,
                                 max_nfev=max_nfev)
    return objective.values(shifted.snap(sol.x))
