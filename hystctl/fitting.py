"""Least-squares fitting of any hysteresis model to measured M-H and strain-H data.

The generic part (:class:`FitParameter`, :func:`fit_model`, :class:`FitResult`,
:func:`predict`) works for every :class:`~hystctl.models.base.HysteresisModel`
built by a factory ``build(values) -> model``; diagnosis reuses it for the
extended models.  The homogenized-energy-model part (:func:`hem_parametrization`,
:func:`hem_initial_guess`) reparametrizes (14) into its identifiable
combinations.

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
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import optimize, stats

from hystctl.canonical import canonical_sign
from hystctl.errors import ConfigError, FitError, HystctlError
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.densities import relay_grid
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

Build = Callable[[dict[str, float]], HysteresisModel]

DEFAULT_RCOND = 1e-3
"""Relative singular value below which a direction is called not identifiable [1]."""

COVARIANCE_STEP = 0.1
"""Smallest central-difference step (z units) of the Jacobian behind the intervals [1].

A relay model's residuals carry a staircase of relay jumps; a step of 10 %
averages over many of them, where a small one makes J^T J too large (the jump
noise adds to it) and the intervals too narrow."""

LOADING_THRESHOLD = 0.1
"""|component| of a null direction above which a parameter is said to load on it [1]."""


@dataclass(frozen=True)
class FitParameter:
    """One fitted parameter.

    Attributes
    ----------
    name : str
        Name passed to the model factory [-].
    initial : float
        Starting value [unit of the parameter].
    lower, upper : float
        Bounds, ``lower < initial < upper`` [unit of the parameter].
    log : bool
        Fit ln(p) (requires ``lower > 0``): for positive scale parameters [-].
    """

    name: str
    initial: float
    lower: float
    upper: float
    log: bool = True

    def __post_init__(self) -> None:
        for attr in ("initial", "lower", "upper"):
            if not math.isfinite(getattr(self, attr)):
                raise ConfigError(f"FitParameter {self.name!r}: {attr} must be finite")
        if not self.lower < self.upper:
            raise ConfigError(
                f"FitParameter {self.name!r}: lower = {self.lower!r} must be below "
                f"upper = {self.upper!r}"
            )
        if not self.lower <= self.initial <= self.upper:
            raise ConfigError(
                f"FitParameter {self.name!r}: initial = {self.initial!r} is outside "
                f"[{self.lower!r}, {self.upper!r}]; widen the bounds or move the initial value"
            )
        if self.log and self.lower <= 0:
            raise ConfigError(
                f"FitParameter {self.name!r}: a log parameter needs lower > 0, got "
                f"{self.lower!r}; use log=False or a positive bound"
            )

    # -- coordinates ---------------------------------------------------------------
    @property
    def _scale(self) -> float:
        return abs(self.initial) if self.initial != 0 else (self.upper - self.lower)

    def to_z(self, value: float) -> float:
        """Fitted coordinate of a parameter value [1]."""
        return math.log(value) if self.log else value / self._scale

    def from_z(self, z: float) -> float:
        """Parameter value of a fitted coordinate [unit of the parameter]."""
        return math.exp(z) if self.log else z * self._scale

    def dvalue_dz(self, value: float) -> float:
        """dp/dz at ``value`` (delta method) [unit of the parameter]."""
        return value if self.log else self._scale


@dataclass(frozen=True)
class NullDirection:
    """A direction of parameter space the data do not determine.

    Attributes
    ----------
    relative_singular_value : float
        Its singular value over the largest one [1].
    loadings : dict
        Parameter name -> component of the unit right singular vector [1].
    combination : str
        ``prod p_i^{v_i}`` normalized to the largest exponent 1, e.g.
        ``"C^1 * eta^1 * M_R^-1"``: moving along it leaves the fit unchanged [-].
    """

    relative_singular_value: float
    loadings: dict[str, float]
    combination: str


@dataclass(frozen=True)
class Identifiability:
    """SVD of the scaled Jacobian and what it says.

    Attributes
    ----------
    singular_values : ndarray
        Singular values of J in the fitted coordinates, decreasing [1].
    relative_singular_values : ndarray
        Singular values over the largest [1].
    rcond : float
        Threshold on the relative singular value [1].
    null_directions : list of NullDirection
        Directions below ``rcond``.
    notes : list of str
        Human-readable findings (one sentence each) [-].
    """

    singular_values: np.ndarray
    relative_singular_values: np.ndarray
    rcond: float
    null_directions: list[NullDirection]
    notes: list[str]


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


class _Objective:
    """Scaled residual vector of a parameter vector z; counts evaluations."""

    def __init__(self, build, parameters, fixed, experiments, use_strain, strain_weight):
        self.build = build
        self.parameters = list(parameters)
        self.fixed = dict(fixed)
        self.experiments = list(experiments)
        self.m_range = float(np.ptp(np.concatenate([e.magnetization for e in experiments])))
        if self.m_range <= 0:
            raise FitError("the fit data's magnetization is constant; nothing to fit")
        strains = [e.strain for e in experiments if e.strain is not None]
        self.use_strain = bool(use_strain and strains)
        self.s_range = float(np.ptp(np.concatenate(strains))) if self.use_strain else 0.0
        if self.use_strain and self.s_range <= 0:
            self.use_strain = False
        self.strain_weight = 1.0 if strain_weight is None else float(strain_weight)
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
        parts = []
        for e, (m, strain) in zip(self.experiments, self.curves(z), strict=True):
            parts.append((m - e.magnetization) / self.m_range)
            if self.use_strain and strain is not None and e.strain is not None:
                parts.append(self.strain_weight * (strain - e.strain) / self.s_range)
        r = np.concatenate(parts)
        if not np.all(np.isfinite(r)):
            raise FitError(f"the model gives NaN or inf at {self.values(z)}; tighten the bounds")
        return r


def lattice_spacing(step: float) -> float:
    """Spacing of the evaluation lattice for a finite-difference step [1].

    The power of two at or below ``step / 64``: it is computed from the data (the
    step is), so a round-off change of the data must not change it, and a power
    of two changes only where ``step / 64`` crosses one.
    """
    return float(2.0 ** math.floor(math.log2(step / 64.0)))


class _Shifted:
    """The objective in shifted coordinates u = z - shift, evaluated on the lattice.

    A point is rounded to the lattice in absolute z (multiples of ``q``, within the
    bounds), so it does not depend on the start's last digits.  The Jacobian is a
    forward difference with a step ``h`` that is itself a multiple of ``q`` (within
    ``q / 2`` of the requested step; backward where the bound is nearer) in every
    coordinate: scipy's own "2-point" rule scales a given ``diff_step`` by ``|u|``,
    which is 0 at the start, where it falls back to a 1.5e-8 step that sees no relay
    switch.  The last evaluation is reused when scipy asks for the Jacobian there.
    ``q = 0`` evaluates the points as they are.
    """

    def __init__(self, objective, shift, lower, upper, step: float, q: float) -> None:
        self.objective, self.shift, self.lower, self.upper = objective, shift, lower, upper
        self.q = q
        self.step = float(np.round(step / q) * q) if q > 0 else step
        self._last: tuple[bytes, np.ndarray] | None = None

    def snap(self, u: np.ndarray) -> np.ndarray:
        """The lattice point (absolute z) nearest to u + shift, in the bounds."""
        z = np.asarray(u, dtype=float) + self.shift
        if self.q > 0:
            z = np.round(z / self.q) * self.q
        return np.clip(z, self.lower, self.upper)

    def _at(self, z: np.ndarray) -> np.ndarray:
        key = z.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.objective(z))
        return self._last[1]

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self._at(self.snap(u))

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        z = self.snap(u)
        f0 = self._at(z)
        cols = []
        for k in range(z.size):
            h = self.step if z[k] + self.step <= self.upper[k] else -self.step
            zp = z.copy()
            zp[k] = np.clip(z[k] + h, self.lower[k], self.upper[k])
            dz = zp[k] - z[k]
            cols.append(np.zeros_like(f0) if dz == 0 else (self.objective(zp) - f0) / dz)
        return np.column_stack(cols)


def _central_jacobian(fun, z: np.ndarray, lower, upper, step: float) -> np.ndarray:
    cols = []
    for k in range(z.size):
        h = step  # z is ln p or p/|p0|: the same relative step for every parameter
        zp, zm = z.copy(), z.copy()
        zp[k] = min(z[k] + h, upper[k])
        zm[k] = max(z[k] - h, lower[k])
        cols.append((fun(zp) - fun(zm)) / (zp[k] - zm[k]))
    return np.column_stack(cols)


def _combination(names: Sequence[str], v: np.ndarray, log: Sequence[bool]) -> str:
    big = float(np.max(np.abs(v)))
    terms = []
    for name, vi, lg in zip(names, v, log, strict=True):
        if abs(vi) <= LOADING_THRESHOLD * big:
            continue
        e = vi / big
        terms.append(f"{name}^{e:.2g}" if lg else f"{e:+.2g}*{name}")
    return " * ".join(terms)


def positive_interval_reason(value: float, half: float) -> str | None:
    """Why a symmetric 95 % half-width of a positive quantity means nothing, else None.

    A positive quantity (every log-fitted parameter, and every product or ratio
    of them) whose interval ``value +- half`` reaches zero or below is weakly
    determined: the linearization behind the half-width does not hold over
    such a range, and half of the interval is unphysical.  Every reporting
    path (:func:`fit_model` here, :func:`hystctl.experiments.fit.run_fit` for
    derived quantities) applies this one rule.
    """
    if value > 0 and not half < value:
        return (f"weakly determined: the 95 % interval would be +-{half:.3g} around "
                f"{value:.4g}, reaching below zero, so it is not reported")
    return None


def identifiability(
    jacobian: np.ndarray, parameters: Sequence[FitParameter], rcond: float = DEFAULT_RCOND
) -> Identifiability:
    """SVD of a Jacobian in fitted coordinates, and its non-identifiable directions."""
    names = [p.name for p in parameters]
    _, s, vt = np.linalg.svd(jacobian, full_matrices=False)
    rel = s / s[0] if s.size and s[0] > 0 else np.zeros_like(s)
    nulls = []
    notes = []
    for k in np.flatnonzero(rel < rcond):
        v = vt[k]
        v = canonical_sign(v)  # sign rule of hystctl.canonical: no round-off ties
        combo = _combination(names, v, [p.log for p in parameters])
        nulls.append(NullDirection(float(rel[k]), dict(zip(names, map(float, v), strict=True)),
                                   combo))
        notes.append(
            f"not identifiable: the data do not determine {combo} (relative singular value "
            f"{rel[k]:.1e} < {rcond:g}); fix one of its parameters or fit a combination"
        )
    return Identifiability(s, rel, rcond, nulls, notes)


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
    dof = max(m - rank, 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(jac.T @ jac, rcond=rcond**2, hermitian=True)
    tq = float(stats.t.ppf(0.975, dof))
    values = objective.values(z)
    confidence: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    for k, p in enumerate(parameters):
        null = [d for d in ident.null_directions if abs(d.loadings[p.name]) > LOADING_THRESHOLD]
        if null:
            confidence[p.name] = None
            reasons[p.name] = f"not identifiable: it enters the undetermined combination " \
                              f"{null[0].combination}"
            continue
        half = tq * math.sqrt(max(cov[k, k], 0.0)) * p.dvalue_dz(values[p.name])
        why = positive_interval_reason(values[p.name], half) if p.log else None
        if why is not None:
            confidence[p.name] = None
            reasons[p.name] = why
            ident.notes.append(f"{p.name}: {why}")
        else:
            confidence[p.name] = half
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
    return FitResult(
        values=values, fixed=fixed, confidence=confidence, reasons=reasons,
        singular_values=ident.singular_values, identifiability=ident, covariance=cov,
        cost=float(sol.cost), converged=True, nfev=objective.nfev, status=int(sol.status),
        message=str(sol.message), residuals=residuals, strain_residuals=strain_res,
        rmse=errors, diff_step=step, jacobian=jac, parameters=tuple(parameters), build=build,
    )


# -----------------------------------------------------------------------------------
# The homogenized energy model (14): identifiable parametrization and initial guess
# -----------------------------------------------------------------------------------

#: Fitted coordinates of the HEM, in the paper's symbols.
HEM_FIT_NAMES = ("C/eta", "C*M_R", "Hc_bar", "b", "b_bar", "zeta")

#: Paper symbol -> HEMParameters field.
HEM_SYMBOL_FIELDS = {
    "Hc_bar": "coercive_field_mean",
    "M_R": "remanence",
    "eta": "reciprocal_slope",
    "b": "coercive_spread",
    "b_bar": "interaction_spread",
    "C": "density_scale",
    "zeta": "magnetoelastic_coupling",
}


def hem_parametrization(
    base: HEMParameters, quadrature: QuadratureSettings | None = None
) -> Build:
    """Factory of HEM models from the identifiable combinations of (14).

    Derivation.  With the relay kernel (7)-(8) and eps = 0 (so eta' = eta), the
    discretized bulk magnetization (14) is

        M(H) = C sum_ij w_ij [(H + H_e_j)/eta + Delta_ij M_R]
             = (C/eta) sum_ij w_ij (H + H_e_j) + (C M_R) sum_ij w_ij Delta_ij,

    where w_ij = exp(-H_e_j^2/b_bar) exp(-(H_c_i - Hc_bar)^2/b) v_i w_j and the
    relay states Delta_ij depend only on the field history and the thresholds
    +-H_c_i - H_e_j, i.e. on (Hc_bar, b, b_bar), not on C, M_R or eta.  So M
    depends on C, M_R and eta only through the reversible slope factor C/eta
    and the jump amplitude C*M_R: scaling (C, eta, M_R) -> (k C, k eta, M_R/k)
    leaves every M unchanged, and the strain lambda = zeta M^2 does not break
    the tie.  One of the three is therefore not identifiable from M-H or
    strain-H data (the SVD of the full Jacobian finds exactly this null
    direction, C^1 * eta^1 * M_R^-1).  For eps != 0 the kernel (7) mixes in
    Y^M zeta eps and the argument does not apply, so this parametrization
    requires ``kernel_strain == 0``.

    The fit therefore uses (C/eta, C*M_R, Hc_bar, b, b_bar, zeta), see
    :data:`HEM_FIT_NAMES`, and holds eta at ``base.reciprocal_slope`` (the
    reference value, e.g. 14 from Section 2.1); C = (C/eta) eta and
    M_R = (C*M_R)/C follow from that choice.  For the lognormal density (10),
    ``b`` is its dimensionless spread ``coercive_log_spread``.

    Parameters
    ----------
    base : HEMParameters
        Supplies eta, the density kind, the initial orientation and every
        value not in ``values``.
    quadrature : QuadratureSettings or None
        Discretization of (14).

    Returns
    -------
    callable
        ``build(values) -> HomogenizedEnergyModel`` with ``values`` keyed by
        :data:`HEM_FIT_NAMES`.
    """
    if base.kernel_strain != 0.0:
        raise ConfigError(
            "HEMParameters.kernel_strain must be 0 to fit C/eta and C*M_R: with eps != 0 the "
            "kernel (7) does not factor; set kernel_strain: 0"
        )
    eta = base.reciprocal_slope
    spread_field = "coercive_log_spread" if base.coercive_density == "lognormal" else \
        "coercive_spread"

    def build(values: dict[str, float]) -> HomogenizedEnergyModel:
        c = values["C/eta"] * eta
        params = replace(
            base,
            density_scale=c,
            remanence=values["C*M_R"] / c,
            coercive_field_mean=values["Hc_bar"],
            interaction_spread=values["b_bar"],
            magnetoelastic_coupling=values["zeta"],
            **{spread_field: values["b"]},
        )
        return HomogenizedEnergyModel(params, quadrature)

    return build


def hem_combinations(params: HEMParameters) -> dict[str, float]:
    """The fitted coordinates of a parameter set (for starting values and checks)."""
    spread = params.coercive_log_spread if params.coercive_density == "lognormal" else \
        params.coercive_spread
    return {
        "C/eta": params.density_scale / params.reciprocal_slope,
        "C*M_R": params.density_scale * params.remanence,
        "Hc_bar": params.coercive_field_mean,
        "b": spread,
        "b_bar": params.interaction_spread,
        "zeta": params.magnetoelastic_coupling,
    }


def loop_coercivity(experiment: Experiment) -> float:
    """Mean |H| where M changes sign, by linear interpolation [A/m]."""
    h, m = experiment.field, experiment.magnetization
    k = np.flatnonzero(np.sign(m[:-1]) * np.sign(m[1:]) < 0)
    if k.size == 0:
        raise FitError(
            f"{experiment.source or experiment.name}: M never changes sign, so the loop has "
            "no coercive field to start the fit from; give a full loop or initial values"
        )
    frac = m[k] / (m[k] - m[k + 1])
    return float(np.mean(np.abs(h[k] + frac * (h[k + 1] - h[k]))))


_GRID_COERCIVE = tuple(0.1 * 2.0 ** (k / 2) for k in range(12))
_GRID_INTERACTION = tuple(0.1 * 2.0 ** (k / 2) for k in range(15))


def hem_initial_guess(
    experiments: Sequence[Experiment],
    base: HEMParameters,
    quadrature: QuadratureSettings | None = None,
    max_samples: int = 600,
    refine: int = 4,
    fixed_mean: float | None = None,
) -> dict[str, float]:
    """Data-driven starting values of :data:`HEM_FIT_NAMES`.

    The density parameters set the relay thresholds; given them, M is linear in
    the amplitudes C/eta and C*M_R (see :func:`hem_parametrization`).  So the
    starting point is a coarse search over (Hc_bar, sqrt(b/2), sqrt(b_bar/2)) on
    a grid scaled by the loop's coercive field H_coer (zero crossings of M):
    Hc_bar / H_coer in {0.05, 0.3, 1}, the spreads' standard deviations over
    H_coer from 0.1 to 6 and from 0.1 to 16 in steps of sqrt(2) (the cost
    valley in the spreads is narrow: a factor-3 grid misses it).  For the
    lognormal density the coercive axis is its dimensionless spread, 0.1 to 6.
    For each candidate the relay history is run once and the two amplitudes follow by linear least
    squares (variable projection).  The cost has several valleys, so the
    ``refine`` best grid points are refined by least squares in this projected
    three-parameter problem, and the lowest wins.  zeta comes from the strain by
    linear least squares on M^2, or from ``base`` without strain data.  Uses the
    experiment with the largest field amplitude, subsampled to at most
    ``max_samples`` samples.  With
    ``fixed_mean`` the mean coercive field Hc_bar is held at that value [A/m].
    """
    exp = max(experiments, key=lambda e: float(np.max(np.abs(e.field))))
    stride = max(1, int(math.ceil(len(exp) / max_samples)))
    h = exp.field[::stride]
    m = exp.magnetization[::stride]
    time = exp.time[::stride] if exp.time is not None else None
    hcoer = loop_coercivity(exp)
    lognormal = base.coercive_density == "lognormal"
    spread_field = "coercive_log_spread" if lognormal else "coercive_spread"

    def trial_params(theta: np.ndarray) -> HEMParameters:
        values = np.exp(theta)
        if mean_fixed is not None:
            values = np.concatenate(([mean_fixed], values))
        mean, spread, inter = values
        return replace(base, coercive_field_mean=float(mean), interaction_spread=float(inter),
                       kernel_strain=0.0, **{spread_field: float(spread)})

    def projection(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        trial = trial_params(theta)
        model = HomogenizedEnergyModel(trial, quadrature)
        mm = model.magnetization(h, time)
        reversible = model.slope * h + model.offset
        basis = np.column_stack([
            reversible / (trial.density_scale / trial.reciprocal_slope),
            (mm - reversible) / (trial.density_scale * trial.remanence),
        ])
        coef, *_ = np.linalg.lstsq(basis, m, rcond=None)
        return (basis @ coef - m) / span, coef

    span = float(np.ptp(m)) or 1.0
    candidates = []
    mean_fixed = None if fixed_mean is None else float(fixed_mean)
    means = (0.05, 0.3, 1.0) if mean_fixed is None else (None,)
    for r_mean in means:
        for r_c in _GRID_COERCIVE:
            for r_e in _GRID_INTERACTION:
                spread = r_c if lognormal else 2.0 * (r_c * hcoer) ** 2
                theta = np.log([spread, 2.0 * (r_e * hcoer) ** 2])
                if r_mean is not None:
                    theta = np.concatenate(([math.log(r_mean * hcoer)], theta))
                res, coef = projection(theta)
                if np.all(coef > 0):
                    candidates.append((float(res @ res), theta))
    if not candidates:
        raise FitError(
            f"{exp.source or exp.name}: no starting point with positive slope and jump "
            "amplitude fits this loop; check the data's sign convention"
        )
    # The cost has several valleys; refine the best few grid points in the
    # projected (3-parameter) problem and keep the lowest.
    candidates.sort(key=lambda c: c[0])
    best = None
    for _, theta in candidates[:refine]:
        sol = optimize.least_squares(lambda th: projection(th)[0], theta,
                                     diff_step=default_diff_step([exp]), max_nfev=100)
        res, coef = projection(sol.x)
        if np.all(coef > 0) and (best is None or res @ res < best[0]):
            best = (float(res @ res), sol.x, coef)
    if best is None:
        best = (candidates[0][0], candidates[0][1], projection(candidates[0][1])[1])
    _, theta, (a, c) = best
    trial = trial_params(theta)
    guess = hem_combinations(trial)
    guess["C/eta"], guess["C*M_R"] = float(a), float(c)
    strains = [(e.magnetization, e.strain) for e in experiments if e.strain is not None]
    if strains:
        m2 = np.concatenate([mm**2 for mm, _ in strains])
        lam = np.concatenate([s for _, s in strains])
        zeta = float(m2 @ lam / (m2 @ m2))
        if zeta > 0:
            guess["zeta"] = zeta
    return guess


# -----------------------------------------------------------------------------------
# The HEM in its physical observables: reversible susceptibility and irreversible
# saturation (decorrelates the amplitudes from the density widths)
# -----------------------------------------------------------------------------------

#: Fitted coordinates of the HEM in observables, in the paper's symbols.
HEM_OBSERVABLE_NAMES = ("chi", "M_irr", "Hc_bar", "b", "b_bar", "zeta")


def hem_density_sum(params: HEMParameters, quadrature: QuadratureSettings | None = None) -> float:
    """sum_ij w_ij of (14): the discretized density mass [A^2/m^2].

    Depends on the density shape (Hc_bar, b, b_bar, the density kind) and on the
    quadrature (truncation, points), not on C, M_R, eta or zeta.
    """
    return float(relay_grid(params, quadrature or QuadratureSettings()).weights.sum())


def hem_observables(
    params: HEMParameters, quadrature: QuadratureSettings | None = None
) -> dict[str, float]:
    """The observable coordinates :data:`HEM_OBSERVABLE_NAMES` of a parameter set [SI].

    ``chi = C sum(w) / eta'`` [1] and ``M_irr = C M_R sum(w) eta / eta'`` [A/m];
    with eps = 0 (eta' = eta) ``M_irr = C M_R sum(w)``.
    """
    s = hem_density_sum(params, quadrature)
    eta_eff = params.effective_reciprocal_slope
    spread = params.coercive_log_spread if params.coercive_density == "lognormal" else \
        params.coercive_spread
    return {
        "chi": params.density_scale * s / eta_eff,
        "M_irr": params.density_scale * params.remanence * s * params.reciprocal_slope / eta_eff,
        "Hc_bar": params.coercive_field_mean,
        "b": spread,
        "b_bar": params.interaction_spread,
        "zeta": params.magnetoelastic_coupling,
    }


def hem_observable_parameters(
    base: HEMParameters, values: Mapping[str, float],
    quadrature: QuadratureSettings | None = None,
) -> HEMParameters:
    """HEMParameters of observable values, eta from ``base`` (see the parametrization)."""
    spread_field = "coercive_log_spread" if base.coercive_density == "lognormal" else \
        "coercive_spread"
    shape = replace(
        base,
        coercive_field_mean=float(values["Hc_bar"]),
        interaction_spread=float(values["b_bar"]),
        magnetoelastic_coupling=float(values.get("zeta", base.magnetoelastic_coupling)),
        **{spread_field: float(values["b"])},
    )
    s = hem_density_sum(shape, quadrature)
    eta = base.reciprocal_slope
    c = float(values["chi"]) * eta / s
    return replace(shape, density_scale=c, remanence=float(values["M_irr"]) / (c * s))


def hem_observable_parametrization(
    base: HEMParameters, quadrature: QuadratureSettings | None = None
) -> Build:
    """Factory of HEM models from the observables (chi, M_irr, Hc_bar, b, b_bar, zeta).

    Derivation.  With the relay kernel (7)-(8) and eps = 0 (eta' = eta), (14) is

        M(H) = C sum_ij w_ij [(H + H_e_j)/eta + Delta_ij M_R]
             = chi [H + <H_e>_w] + M_irr <Delta>_w,

    with ``S = sum_ij w_ij`` (the discretized density mass), the normalized
    averages ``<x>_w = sum_ij w_ij x_ij / S``, the reversible susceptibility
    ``chi = C S / eta`` [1] (the slope dM/dH between switching events) and the
    irreversible saturation ``M_irr = C M_R S`` [A/m] (M at positive saturation
    minus the reversible part).  The normalized averages depend on the density
    *shape* (Hc_bar, b, b_bar) only; the amplitudes chi, M_irr are what the loop
    shows directly (its slope and its height).

    Why this decorrelates.  For the normal densities (9), (11) on domains
    truncated at t standard deviations, ``S ~ pi sqrt(b b_bar) erf(t)^2`` (less
    where Hc_bar - t sqrt(b/2) < 0 cuts the coercive domain).  In the
    (C/eta, C*M_R) coordinates a relative change d ln b therefore changes the
    reversible slope and the jump height by ~d ln b / 2 as well as moving the
    thresholds: the amplitude columns and the width columns of the Jacobian
    are nearly parallel (the SVD found C/eta^1 * b^0.1 * b_bar^-0.3 at
    relative singular value 0.01).  In (chi, M_irr) the width parameters only
    redistribute a fixed mass over the thresholds, so d M / d ln b is the pure
    shape change and the columns are nearly orthogonal.  The derived
    combinations C/eta = chi / S and C*M_R = M_irr / S follow with delta-method
    intervals (S is smooth in the shape parameters).  C, M_R and eta stay
    individually non-identifiable (the scaling (C, eta, M_R) -> (kC, k eta, M_R/k)
    leaves M unchanged), so eta is held at ``base.reciprocal_slope``:
    C = chi eta / S and M_R = M_irr / (chi eta).  Requires ``kernel_strain == 0``.
    ``values`` may omit ``zeta`` (then ``base``'s value is used).
    """
    if base.kernel_strain != 0.0:
        raise ConfigError(
            "HEMParameters.kernel_strain must be 0 to fit chi and M_irr: with eps != 0 the "
            "kernel (7) does not factor; set kernel_strain: 0"
        )

    def build(values: dict[str, float]) -> HomogenizedEnergyModel:
        return HomogenizedEnergyModel(hem_observable_parameters(base, values, quadrature),
                                      quadrature)

    return build


def autocorrelation_factor(segments: Sequence[np.ndarray], max_lag: int = 20) -> float:
    """Variance inflation of a mean-square from autocorrelated residuals [1].

    ``kappa = 1 + 2 sum_{l=1}^{L} rho_l`` (the integrated autocorrelation time),
    with rho_l the lag-l autocorrelation pooled over ``segments`` (one per
    channel and experiment) and L the first lag where rho turns negative (at
    most ``max_lag``).  Clipped below at 1: white residuals give 1; residuals
    dominated by a smooth model misfit give kappa >> 1, and the intervals
    widen by sqrt(kappa).
    """
    segs = [np.asarray(s, dtype=float) - np.mean(s) for s in segments if len(s) > max_lag + 1]
    if not segs:
        return 1.0
    var = sum(float(s @ s) for s in segs)
    if var <= 0:
        return 1.0
    total = 0.0
    for lag in range(1, max_lag + 1):
        rho = sum(float(s[:-lag] @ s[lag:]) for s in segs) / var
        if rho <= 0:
            break
        total += rho
    return max(1.0, 1.0 + 2.0 * total)


# -----------------------------------------------------------------------------------
# Variable projection: exact amplitudes for a density shape, global shape search
# -----------------------------------------------------------------------------------

#: Shape coordinates of :data:`HEM_OBSERVABLE_NAMES`: they set the relay thresholds.
HEM_SHAPE_NAMES = ("Hc_bar", "b", "b_bar")

#: Amplitude coordinates: (14) is linear in chi and M_irr, the strain in zeta.
HEM_AMPLITUDE_NAMES = ("chi", "M_irr", "zeta")


@dataclass(frozen=True)
class ProjectedFit:
    """The best amplitudes for one density shape.

    Attributes
    ----------
    cost : float
        0.5 sum r^2 of the scaled residuals of :func:`fit_model` [1]; ``inf``
        where the best amplitudes are not all positive (outside the model).
    values : dict
        All of :data:`HEM_OBSERVABLE_NAMES` (shape given, amplitudes solved) [SI].
    """

    cost: float
    values: dict[str, float]


class HEMVariableProjection:
    """Variable projection of the observable parametrization of (14).

    For a fixed shape (Hc_bar, b, b_bar) the relay states and the normalized
    averages of :func:`hem_observable_parametrization` are fixed, so

        M = chi (H + <H_e>_w) + M_irr <Delta>_w,     lambda = zeta M^2:

    M is linear in (chi, M_irr) and the strain linear in zeta.  :meth:`project`
    runs the compiled whole-trajectory magnetization once per experiment to get
    the two basis columns, solves (chi, M_irr) by linear least squares on the
    scaled M residuals and zeta by linear least squares on M^2, then finishes
    the joint problem (the strain residual also depends on chi, M_irr through
    M^2) with Gauss-Newton steps; without strain data the first solve is
    already the exact optimum.  Residuals are scaled exactly as in
    :func:`fit_model` (by the pooled ranges, strain times ``strain_weight``), so
    ``project(shape).cost`` is the cost ``fit_model`` reports for the same values.

    :meth:`search` minimizes the projected cost over the free shape coordinates
    globally: a log-spaced grid (:func:`hem_shape_grid`), then Nelder-Mead in the
    logarithms from the best few grid-local minima.  Nelder-Mead compares costs
    only, so the piecewise-constant relay staircase (cost jumps when a threshold
    crosses a sampled field) does not stall it the way finite differences do.

    Parameters
    ----------
    base : HEMParameters
        eta, the density kind, the initial orientation; ``kernel_strain`` must be 0.
    quadrature : QuadratureSettings or None
    experiments : sequence of Experiment
    use_strain : bool
        Fit the strain where measured (zeta free unless in ``fixed``).
    strain_weight : float or None
        As in :func:`fit_model` (1 if None).
    fixed : mapping or None
        Amplitudes held at a value (e.g. ``{"zeta": ...}``) [SI].
    """

    def __init__(self, base: HEMParameters, quadrature: QuadratureSettings | None,
                 experiments: Sequence[Experiment], *, use_strain: bool = True,
                 strain_weight: float | None = None,
                 fixed: Mapping[str, float] | None = None) -> None:
        if base.kernel_strain != 0.0:
            raise ConfigError("HEMParameters.kernel_strain must be 0 for variable projection; "
                              "set kernel_strain: 0")
        self.base = base
        self.quadrature = quadrature or QuadratureSettings()
        self.experiments = list(experiments)
        self.fixed = {k: float(v) for k, v in (fixed or {}).items() if k in HEM_AMPLITUDE_NAMES}
        self.m_data = [np.asarray(e.magnetization, float) for e in self.experiments]
        self.m_range = float(np.ptp(np.concatenate(self.m_data)))
        if self.m_range <= 0:
            raise FitError("the fit data's magnetization is constant; nothing to fit")
        strains = [e.strain for e in self.experiments if e.strain is not None]
        self.use_strain = bool(use_strain and strains)
        self.s_range = float(np.ptp(np.concatenate(strains))) if self.use_strain else 0.0
        if self.use_strain and self.s_range <= 0:
            self.use_strain = False
        self.strain_weight = 1.0 if strain_weight is None else float(strain_weight)
        self.nfev = 0
        self._spread_field = ("coercive_log_spread" if base.coercive_density == "lognormal"
                              else "coercive_spread")

    # -- one shape ---------------------------------------------------------------------
    def basis(self, shape: Mapping[str, float]) -> list[np.ndarray]:
        """Per experiment the columns (H + <H_e>_w, <Delta>_w), shape (n, 2) [A/m], [1]."""
        params = replace(self.base, coercive_field_mean=float(shape["Hc_bar"]),
                         interaction_spread=float(shape["b_bar"]),
                         **{self._spread_field: float(shape["b"])})
        model = HomogenizedEnergyModel(params, self.quadrature)
        total = float(model.relays.weights.sum())
        self.nfev += 1
        out = []
        for e in self.experiments:
            mm = model.magnetization(e.field, e.time)
            reversible = model.slope * e.field + model.offset
            out.append(np.column_stack([reversible / model.slope,
                                        (mm - reversible) / (model.jump_scale * total)]))
        return out

    def _residual(self, cols, amp: dict[str, float]):
        parts, ms = [], []
        for k, (a, md) in enumerate(zip(cols, self.m_data, strict=True)):
            m = amp["chi"] * a[:, 0] + amp["M_irr"] * a[:, 1]
            ms.append(m)
            parts.append((m - md) / self.m_range)
            e = self.experiments[k]
            if self.use_strain and e.strain is not None:
                parts.append(self.strain_weight * (amp["zeta"] * m**2 - e.strain) / self.s_range)
        return np.concatenate(parts), ms

    def _jacobian(self, cols, ms, amp, free):
        blocks = []
        for k, (a, m) in enumerate(zip(cols, ms, strict=True)):
            jm = np.zeros((m.size, len(free)))
            for j, name in enumerate(free):
                if name != "zeta":
                    jm[:, j] = a[:, 0 if name == "chi" else 1] / self.m_range
            blocks.append(jm)
            e = self.experiments[k]
            if self.use_strain and e.strain is not None:
                js = np.zeros((m.size, len(free)))
                g = self.strain_weight / self.s_range
                for j, name in enumerate(free):
                    js[:, j] = g * (m**2 if name == "zeta" else
                                    2.0 * amp["zeta"] * m * a[:, 0 if name == "chi" else 1])
                blocks.append(js)
        return np.vstack(blocks)

    def project(self, shape: Mapping[str, float], iterations: int = 4) -> ProjectedFit:
        """Exact amplitudes (chi, M_irr, zeta) for ``shape`` and the resulting cost."""
        cols = self.basis(shape)
        amp = {"chi": 0.0, "M_irr": 0.0,
               "zeta": self.fixed.get("zeta", self.base.magnetoelastic_coupling)}
        amp.update(self.fixed)
        lin = [n for n in ("chi", "M_irr") if n not in self.fixed]
        # (chi, M_irr) by linear least squares on the M residuals.
        a = np.vstack(cols)
        rhs = np.concatenate(self.m_data) - sum(
            (amp[n] * a[:, j] for j, n in enumerate(("chi", "M_irr")) if n in self.fixed),
            np.zeros(a.shape[0]))
        if lin:
            idx = [0 if n == "chi" else 1 for n in lin]
            coef, *_ = np.linalg.lstsq(a[:, idx], rhs, rcond=None)
            amp.update({n: float(c) for n, c in zip(lin, coef, strict=True)})
        free = list(lin)
        if self.use_strain:
            if "zeta" not in self.fixed:
                m2 = np.concatenate([(amp["chi"] * c[:, 0] + amp["M_irr"] * c[:, 1]) ** 2
                                     for c, e in zip(cols, self.experiments, strict=True)
                                     if e.strain is not None])
                lam = np.concatenate([e.strain for e in self.experiments if e.strain is not None])
                amp["zeta"] = float(m2 @ lam / (m2 @ m2)) if m2 @ m2 > 0 else 0.0
                free.append("zeta")
            # Joint optimum: Gauss-Newton with step halving (nearly linear problem).
            r, ms = self._residual(cols, amp)
            cost = 0.5 * float(r @ r)
            for _ in range(iterations if free else 0):
                jac = self._jacobian(cols, ms, amp, free)
                scale = np.linalg.norm(jac, axis=0)
                scale[scale == 0] = 1.0
                step, *_ = np.linalg.lstsq(jac / scale, -r, rcond=None)
                step = step / scale
                t = 1.0
                for _ in range(8):
                    trial = {**amp, **{n: amp[n] + t * s for n, s in zip(free, step,
                                                                         strict=True)}}
                    r_t, ms_t = self._residual(cols, trial)
                    c_t = 0.5 * float(r_t @ r_t)
                    if c_t <= cost:
                        break
                    t *= 0.5
                else:
                    break  # no decrease along the Gauss-Newton step: at the optimum
                done = cost - c_t <= 1e-10 * cost
                amp, r, ms, cost = trial, r_t, ms_t, c_t
                if done:
                    break
        else:
            r, _ = self._residual(cols, amp)
            cost = 0.5 * float(r @ r)
        values = {**{n: float(shape[n]) for n in HEM_SHAPE_NAMES}, **amp}
        if not all(values[n] > 0 for n in ("chi", "M_irr")) or (
                self.use_strain and values["zeta"] <= 0):
            cost = math.inf
        return ProjectedFit(float(cost), values)

    # -- global search -------------------------------------------------------------------
    def search(self, grid: Mapping[str, Sequence[float]], fixed_shape: Mapping[str, float]
               | None = None, refine: int = 3, max_nfev: int = 150,
               xatol: float = 2e-3) -> list[ProjectedFit]:
        """Global minimum of the projected cost over the shape coordinates in ``grid``.

        Parameters
        ----------
        grid : mapping
            Free shape coordinate -> increasing positive grid values (log-spaced).
        fixed_shape : mapping or None
            The other shape coordinates -> value.
        refine : int
            Grid-local minima (lowest first) refined by Nelder-Mead in ln(shape).
        max_nfev : int
            Projected evaluations per refinement.
        xatol : float
            Nelder-Mead tolerance in ln(shape) (0.2 %) [1].

        Returns
        -------
        list of ProjectedFit
            The refined candidates, lowest cost first (at least one).
        """
        fixed_shape = dict(fixed_shape or {})
        names = [n for n in HEM_SHAPE_NAMES if n in grid]
        missing = [n for n in HEM_SHAPE_NAMES if n not in grid and n not in fixed_shape]
        if missing:
            raise FitError(f"shape coordinates {missing} are neither searched nor fixed")
        axes = [np.log(np.asarray(grid[n], float)) for n in names]
        shape_of = lambda u: {**fixed_shape, **{n: math.exp(x) for n, x in  # noqa: E731
                                                zip(names, u, strict=True)}}
        if not names:
            return [self.project(fixed_shape)]
        mesh = np.meshgrid(*axes, indexing="ij")
        costs = np.full(mesh[0].shape, math.inf)
        for idx in np.ndindex(costs.shape):
            costs[idx] = self.project(shape_of([m[idx] for m in mesh])).cost
        if not np.isfinite(costs).any():
            raise FitError("no density shape on the search grid gives positive amplitudes "
                           "(chi, M_irr, zeta); check the data's sign convention and units")
        # Grid-local minima (no lower neighbour), lowest first.
        minima = []
        for idx in np.ndindex(costs.shape):
            c = costs[idx]
            if not math.isfinite(c):
                continue
            neigh = [costs[tuple(np.clip(np.add(idx, d), 0, np.array(costs.shape) - 1))]
                     for d in _offsets(len(names))]
            if all(c <= x for x in neigh):
                minima.append((c, idx))
        minima.sort(key=lambda t: t[0])
        steps = [float(np.mean(np.diff(a))) if a.size > 1 else 0.1 for a in axes]
        bounds = {n: (math.exp(a[0] - s), math.exp(a[-1] + s))
                  for n, a, s in zip(names, axes, steps, strict=True)}
        out = []
        for _, idx in minima[:max(refine, 1)]:
            start = shape_of([a[i] for a, i in zip(axes, idx, strict=True)])
            out.append(self.refine(start, names, dict(zip(names, steps, strict=True)), bounds,
                                   max_nfev=max_nfev, xatol=xatol))
        out.sort(key=lambda p: p.cost)
        return out

    def refine(self, start: Mapping[str, float], names: Sequence[str],
               steps: Mapping[str, float] | None = None,
               bounds: Mapping[str, tuple[float, float]] | None = None,
               max_nfev: int = 150, xatol: float = 2e-3) -> ProjectedFit:
        """Nelder-Mead on the projected cost in ln(shape) of ``names`` from ``start``.

        ``steps`` (default 0.3 in ln) sets the initial simplex; half of each is
        used.  ``bounds`` are [low, high] per name [SI].
        """
        names = list(names)
        base_shape = {n: float(start[n]) for n in HEM_SHAPE_NAMES}
        if not names:
            return self.project(base_shape)
        shape_of = lambda u: {**base_shape, **{n: math.exp(x) for n, x in  # noqa: E731
                                               zip(names, u, strict=True)}}
        u0 = np.log([base_shape[n] for n in names])
        st = [float((steps or {}).get(n, 0.3)) for n in names]
        simplex = np.vstack([u0] + [u0 + 0.5 * s * np.eye(len(names))[k]
                                    for k, s in enumerate(st)])
        bnd = None
        if bounds:
            bnd = [(math.log(bounds[n][0]), math.log(bounds[n][1])) if n in bounds
                   else (None, None) for n in names]
            simplex = np.clip(simplex, [b[0] if b[0] is not None else -np.inf for b in bnd],
                              [b[1] if b[1] is not None else np.inf for b in bnd])
        sol = optimize.minimize(
            lambda u: min(self.project(shape_of(u)).cost, 1e300), u0, method="Nelder-Mead",
            bounds=bnd, options=dict(initial_simplex=simplex, xatol=xatol, fatol=0.0,
                                     maxfev=max_nfev))
        best = self.project(shape_of(sol.x))
        first = self.project(base_shape)
        return best if best.cost <= first.cost else first


def _offsets(dim: int) -> list[tuple[int, ...]]:
    """Neighbour offsets of a grid point (all 3^dim - 1 of them)."""
    return [tuple(x - 1 for x in d) for d in np.ndindex(*(3,) * dim) if any(x != 1 for x in d)]


def hem_shape_grid(
    experiments: Sequence[Experiment], base: HEMParameters,
    points: tuple[int, int, int] = (8, 10, 12),
) -> dict[str, np.ndarray]:
    """Data-driven log-spaced search grid of (Hc_bar, b, b_bar) [A/m, A^2/m^2, A^2/m^2].

    Scaled by the loop's coercive field H_coer (:func:`loop_coercivity` of the
    largest-amplitude experiment): Hc_bar / H_coer from 0.002 to 2, the
    standard deviations sqrt(b/2) and sqrt(b_bar/2) of the densities (9), (11)
    over H_coer from 0.05 to 20 and from 0.05 to 30 (Terfenol-D, Section 2.1:
    0.10, 2.5 and 6.9).  For the lognormal density (10), b is its dimensionless
    spread, 0.05 to 3.  ``points`` are the grid sizes per axis.
    """
    exp = max(experiments, key=lambda e: float(np.max(np.abs(e.field))))
    hcoer = loop_coercivity(exp)
    n_m, n_c, n_e = points
    sc = hcoer * np.geomspace(0.05, 20.0, n_c)
    se = hcoer * np.geomspace(0.05, 30.0, n_e)
    b = np.geomspace(0.05, 3.0, n_c) if base.coercive_density == "lognormal" else 2.0 * sc**2
    return {"Hc_bar": hcoer * np.geomspace(0.002, 2.0, n_m), "b": b, "b_bar": 2.0 * se**2}
