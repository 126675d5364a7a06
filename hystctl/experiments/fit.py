"""One fit of the homogenized energy model: the orchestration behind ``hystctl fit``.

:func:`run_fit` takes already-read experiments (the CLI reads files through
:mod:`hystctl.io.data`; the default config's synthetic "measured" data are
generated here by :func:`synthetic_experiments`, written to the data format and
read back by the CLI, so they take the same path as real data), fits the high
drive, predicts the validation drives and returns a :class:`FitRunResult`.

Identifiability (see :func:`hystctl.fitting.hem_parametrization`): C, M_R and
eta enter (14) only as C/eta and C*M_R, so eta is held at the config's
reference value and the observables (chi, M_irr, Hc_bar, b, b_bar, zeta) are
fitted; C/eta and C*M_R are reported.  Hc_bar, weak next to a wide coercive
density (Hc_bar << sqrt(b/2): it only tilts a density truncated at 0 and
trades off against b and the amplitudes), is not held but profiled
(``fit.profile``): its interval comes from the profile likelihood, and a
one-sided profile is reported as a bound (``confidence`` None), not as a +-.
The final fit's scaled-Jacobian SVD is reported in the notes and in
``weak_directions``: a direction with relative singular value below rcond
(1e-3) is not identifiable and is dropped from the covariance, one below
``fit.weak_threshold`` is poorly determined; each is named as a parameter
combination with the parameters that load on it.  No symmetric interval of a
positive quantity that reaches below zero is reported
(:func:`hystctl.fitting.positive_interval_reason`): such a quantity gets
``confidence`` None with the reason and is not listed as identifiable.
``fit.hold_if_weak`` (empty by default) holds parameters at their reference
value instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import stats

from hystctl.errors import ConfigError, FitError
from hystctl.fitting import (
    HEM_AMPLITUDE_NAMES,
    HEM_OBSERVABLE_NAMES,
    HEM_SHAPE_NAMES,
    HEM_SYMBOL_FIELDS,
    LOADING_THRESHOLD,
    RMSE,
    FitParameter,
    FitResult,
    HEMVariableProjection,
    autocorrelation_factor,
    fit_model,
    hem_observable_parameters,
    hem_observable_parametrization,
    hem_observables,
    hem_shape_grid,
    positive_interval_reason,
    predict,
    rmse,
)
from hystctl.measurements import Experiment
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings


@dataclass(frozen=True)
class SyntheticData:
    """Synthetic "measured" data from the reference parameters (the default config).

    Attributes
    ----------
    amplitudes : tuple of float
        Sine drive amplitudes; the first is fitted, the others validate [A/m].
    frequency : float
        Drive frequency (1 Hz as in Section 2.1's data) [Hz].
    samples_per_period : int
        Samples per drive period [-].
    periods : float
        Drive length from H = 0 (initial curve, then a full loop at 1.25) [-].
    noise : float
        Gaussian noise standard deviation as a fraction of each channel's range [1].
    seed : int
        Seed of the noise generator [-].
    """

    amplitudes: tuple[float, ...] = (8.0e4, 3.0e4)
    frequency: float = 1.0
    samples_per_period: int = 1200
    periods: float = 1.25
    noise: float = 0.005
    seed: int = 20240

    def __post_init__(self) -> None:
        if not self.amplitudes or any(not (a > 0 and math.isfinite(a)) for a in self.amplitudes):
            raise ConfigError(
                f"SyntheticData.amplitudes = {self.amplitudes!r} must be positive field "
                "amplitudes [A/m]; give at least one"
            )
        for name in ("frequency", "periods"):
            value = getattr(self, name)
            if not (value > 0 and math.isfinite(value)):
                raise ConfigError(f"SyntheticData.{name} = {value!r} must be positive")
        if self.samples_per_period < 20:
            raise ConfigError(
                f"SyntheticData.samples_per_period = {self.samples_per_period} must be >= 20"
            )
        if not (0 <= self.noise < 1):
            raise ConfigError(f"SyntheticData.noise = {self.noise!r} must be in [0, 1)")


@dataclass(frozen=True)
class FitSettings:
    """How the least-squares fit runs.

    Attributes
    ----------
    use_strain : bool
        Fit strain-H data where present (and zeta with it) [-].
    strain_weight : float
        Weight of the range-scaled strain residuals against the M ones [1].
    max_nfev : int
        Most residual evaluations per least-squares run [-].
    bounds_factor : float
        Each parameter is bounded to [initial / f, initial * f] [1].
    weak_threshold : float
        Relative singular value of the final fit's scaled Jacobian below which
        a direction is reported as poorly determined (below rcond = 1e-3 it is
        not identifiable, so the effective threshold is max(this, rcond)), in the
        notes and ``weak_directions`` [1].
    hold_if_weak : tuple of str
        Parameters held at their reference value (paper symbols); empty by
        default: holding a parameter at the truth is not a recovery [-].
    profile : tuple of str
        Weakly determined parameters given a profile-likelihood interval
        instead of a Jacobian one (default Hc_bar) [-].
    profile_points : int
        Sweep points of the profiled parameter over its data-driven range
        (:func:`hystctl.fitting.hem_shape_grid`; 4 refinements around the
        estimate follow), 3..16 [-].
    search_points : int
        Grid points per density width in the variable-projection search (the
        interaction width gets 2 more), 4..24 [-].
    resolution_check : float
        Second-quadrature refit at this fraction of the points (0: off) [1].
    """

    use_strain: bool = True
    strain_weight: float = 1.0
    max_nfev: int = 200
    bounds_factor: float = 1000.0
    weak_threshold: float = 1e-2
    hold_if_weak: tuple[str, ...] = ()
    profile: tuple[str, ...] = ("Hc_bar",)
    profile_points: int = 7
    search_points: int = 10
    resolution_check: float = 0.75

    def __post_init__(self) -> None:
        if self.max_nfev < 1:
            raise ConfigError(f"FitSettings.max_nfev = {self.max_nfev} must be >= 1")
        if not (self.strain_weight > 0 and math.isfinite(self.strain_weight)):
            raise ConfigError(f"FitSettings.strain_weight = {self.strain_weight!r} must be > 0")
        if not self.bounds_factor > 1:
            raise ConfigError(f"FitSettings.bounds_factor = {self.bounds_factor!r} must be > 1")
        if not (0 < self.weak_threshold < 1):
            raise ConfigError(
                f"FitSettings.weak_threshold = {self.weak_threshold!r} must be in (0, 1)"
            )
        for name in self.profile:
            if name not in HEM_SHAPE_NAMES:
                raise ConfigError(
                    f"FitSettings.profile: {name!r} cannot be profiled; profile a shape "
                    f"parameter ({', '.join(HEM_SHAPE_NAMES)})"
                )
        for key in ("hold_if_weak", "profile"):
            for name in getattr(self, key):
                if name not in HEM_OBSERVABLE_NAMES:
                    raise ConfigError(
                        f"FitSettings.{key}: unknown parameter {name!r}; use "
                        f"{', '.join(HEM_OBSERVABLE_NAMES)}"
                    )
        if not 3 <= self.profile_points <= 16:
            raise ConfigError(
                f"FitSettings.profile_points = {self.profile_points} must be in 3..16"
            )
        if not 4 <= self.search_points <= 24:
            raise ConfigError(
                f"FitSettings.search_points = {self.search_points} must be in 4..24"
            )
        if not 0 <= self.resolution_check < 1:
            raise ConfigError(
                f"FitSettings.resolution_check = {self.resolution_check!r} must be in [0, 1)"
            )


FIT_QUADRATURE = QuadratureSettings(coercive_points=64, interaction_points=64)
"""Default quadrature of ``hystctl fit`` (as configs/fit.yaml): 64 x 64 points.

The relay staircase sets how rough the fit cost is: on the Figure 7 drive the
largest relay jump is 3.2 % of 4e5 A/m at 32 x 32 and 0.99 % at 64 x 64
(README, ``hystctl invert``)."""


@dataclass(frozen=True)
class FitConfig:
    """The ``hystctl fit`` config.

    Attributes
    ----------
    model : HEMParameters
        Reference parameters [SI]: eta (held fixed), the density kind, the
        initial orientation, the values a weak parameter is held at, and the
        truth of the synthetic data.
    quadrature : QuadratureSettings
        Discretization of (14) used for fitting and for the synthetic data;
        :data:`FIT_QUADRATURE` (64 x 64) by default.  A section given in YAML
        starts from :class:`QuadratureSettings`' own defaults (32 x 32) for
        the keys it leaves out.
    synthetic : SyntheticData
        Generated data, used when ``data`` is empty.
    data : tuple of str
        Fit data files or folders (relative to the working directory) [-].
    validate : tuple of str
        Validation data files or folders [-].
    fit : FitSettings
    """

    model: HEMParameters = TERFENOL_D
    quadrature: QuadratureSettings = FIT_QUADRATURE
    synthetic: SyntheticData = field(default_factory=SyntheticData)
    data: tuple[str, ...] = ()
    validate: tuple[str, ...] = ()
    fit: FitSettings = field(default_factory=FitSettings)


@dataclass(frozen=True)
class FitRunResult:
    """Everything ``hystctl fit`` reports and stores.

    Attributes
    ----------
    parameters : HEMParameters
        The fitted model's parameters [SI].
    symbols : dict
        Paper symbol -> value (Hc_bar, M_R, eta, b, b_bar, C, zeta) [SI].
    confidence : dict
        Paper symbol -> 95 % half-width, or None (see ``reasons``) [SI].
    identifiable : dict
        Well-determined fitted combination -> value [SI].
    identifiable_confidence : dict
        Same names -> 95 % half-width [SI].
    reasons : dict
        Symbol -> why it has no interval [-].
    held : dict
        Parameters held fixed -> value [SI].
    notes : list of str
        Identifiability findings and choices [-].
    fit : FitResult
        The final least-squares fit.
    first_fit : FitResult or None
        The fit before a weak parameter was held, if one was.
    fit_experiments, validate_experiments : list of Experiment
    fit_curves, validate_curves : list of (M, strain or None)
        Model responses [A/m], [1].
    fit_rmse, validate_rmse : dict
        Channel ("M", "strain") -> RMSE, pooled over the experiments.
    validate_rmse_each : list of dict
        Per validation experiment, channel -> RMSE.
    truth : dict or None
        True fitted combinations for synthetic data, else None [SI].
    seed : int or None
        Noise seed for synthetic data [-].
    intervals : dict
        Quantity -> [lower, upper] of its 95 % interval, or None where there
        is none; profile intervals are asymmetric (``confidence`` then holds
        the larger side, or None where that would reach below zero), and an
        unbounded side is None [SI].
    profiles : dict
        Profiled parameter -> :class:`Profile`.
    kappa : float
        Residual autocorrelation inflation of the variances [1].
    total_nfev : int
        Model evaluations over all refits [-].
    one_sided : dict
        Quantity -> {"lower": ..., "upper": ...} for a one-sided (profile)
        interval, the missing side None; such a quantity has ``confidence``
        None [SI].
    weak_directions : list of dict
        Jacobian directions with relative singular value below
        max(``fit.weak_threshold``, rcond): relative_singular_value, combination,
        loadings, status ("not identifiable" below rcond, else "poorly
        determined"), parameters (those loading on it) [-].
    """

    parameters: HEMParameters
    symbols: dict[str, float]
    confidence: dict[str, float | None]
    identifiable: dict[str, float]
    identifiable_confidence: dict[str, float]
    reasons: dict[str, str]
    held: dict[str, float]
    notes: list[str]
    fit: FitResult
    first_fit: FitResult | None
    fit_experiments: list[Experiment]
    validate_experiments: list[Experiment]
    fit_curves: list[tuple[np.ndarray, np.ndarray | None]]
    validate_curves: list[tuple[np.ndarray, np.ndarray | None]]
    fit_rmse: dict[str, RMSE]
    validate_rmse: dict[str, RMSE]
    validate_rmse_each: list[dict[str, RMSE]]
    truth: dict[str, float] | None
    seed: int | None
    intervals: dict[str, list[float] | None] = field(default_factory=dict)
    profiles: dict = field(default_factory=dict)
    kappa: float = 1.0
    total_nfev: int = 0
    one_sided: dict[str, dict[str, float | None]] = field(default_factory=dict)
    weak_directions: list[dict] = field(default_factory=list)

    @property
    def nfev(self) -> int:
        """Model evaluations over all refits (the final fit's alone if not counted) [-]."""
        return self.total_nfev or self.fit.nfev

    def summary(self) -> dict:
        """The ``--json`` summary (plain data)."""
        return {
            "parameters": self.symbols,
            "confidence": self.confidence,
            "identifiable": self.identifiable,
            "identifiable_confidence": self.identifiable_confidence,
            "intervals": self.intervals,
            "one_sided_bounds": self.one_sided,
            "weak_directions": self.weak_directions,
            "held": self.held,
            "reasons": self.reasons,
            "fit_rmse": {k: v.as_dict() for k, v in self.fit_rmse.items()},
            "validate_rmse": {k: v.as_dict() for k, v in self.validate_rmse.items()},
            "validate_rmse_each": {
                e.name: {k: v.as_dict() for k, v in each.items()}
                for e, each in zip(self.validate_experiments, self.validate_rmse_each,
                                   strict=True)
            },
            "converged": self.fit.converged,
            "cost": self.fit.cost,
            "nfev": self.nfev,
            "kappa": self.kappa,
            "profiles": {k: {"values": p.values.tolist(), "costs": p.costs.tolist(),
                             "threshold": p.threshold, "interval": [p.lower, p.upper]}
                         for k, p in self.profiles.items()},
            "singular_values": self.fit.singular_values.tolist(),
            "relative_singular_values":
                self.fit.identifiability.relative_singular_values.tolist(),
            "notes": self.notes,
            "fit_data": [e.source or e.name for e in self.fit_experiments],
            "validate_data": [e.source or e.name for e in self.validate_experiments],
            "seed": self.seed,
        }


def synthetic_experiments(config: FitConfig) -> list[Experiment]:
    """Noisy M-H and strain-H "measurements" of the reference model at each amplitude.

    Sine drives H = A sin(2 pi f t) from H = 0 in the demagnetized state,
    ``periods`` long; noise of ``noise`` times each channel's range, seeded.
    The 8e4 A/m default drives Terfenol-D near saturation (the relay thresholds
    Hc - He have a standard deviation sqrt(b/2 + b_bar/2) ~ 2.1e4 A/m, so 8e4 is
    ~3.8 of them: high drive), 3e4 A/m (~1.4) is a moderate drive whose loop
    switches only part of the relays, as in Figure 6.
    """
    s = config.synthetic
    rng = np.random.default_rng(s.seed)
    n = int(round(s.periods * s.samples_per_period))
    time = np.arange(n) / (s.samples_per_period * s.frequency)
    model = HomogenizedEnergyModel(config.model, config.quadrature)
    out = []
    for k, amp in enumerate(s.amplitudes):
        h = amp * np.sin(2.0 * np.pi * s.frequency * time)
        m = model.magnetization(h, time)
        strain = model.strain(m)
        m_noisy = m + s.noise * np.ptp(m) * rng.standard_normal(n)
        strain_noisy = strain + s.noise * np.ptp(strain) * rng.standard_normal(n)
        role = "high" if k == 0 else "moderate"
        out.append(Experiment(
            name=f"synthetic_{role}_{amp:g}",
            field=h, magnetization=m_noisy, time=time, strain=strain_noisy,
            metadata={
                "material": "Terfenol-D (synthetic, Section 2.1 parameters)",
                "experiment": f"synthetic_{role}_{amp:g}",
                "frequency_Hz": f"{s.frequency:g}",
                "amplitude_A_per_m": f"{amp:g}",
                "waveform": "sine from H = 0, demagnetized",
                "note": f"noise {s.noise:g} of range, seed {s.seed}",
            },
        ))
    return out


def _spread_field(base: HEMParameters) -> str:
    return "coercive_log_spread" if base.coercive_density == "lognormal" else "coercive_spread"


def _derived(base: HEMParameters, quadrature, values: dict[str, float]) -> dict[str, float]:
    """Reported quantities of a set of observable values: the fitted ones, C/eta, C*M_R."""
    p = hem_observable_parameters(base, values, quadrature)
    return {**values, "C/eta": p.density_scale / p.reciprocal_slope,
            "C*M_R": p.density_scale * p.remanence}


@dataclass(frozen=True)
class Profile:
    """Profile likelihood of one weakly determined parameter.

    Attributes
    ----------
    name : str
        Profiled parameter (paper symbol) [-].
    values, costs : ndarray
        Fixed values [SI] and the refitted cost 0.5 sum r^2 at each [1].
    threshold : float
        Cost rise that bounds the 95 % interval, 0.5 chi2_1(0.95) s^2 kappa [1].
    lower, upper : float or None
        Interval end points [SI]; lower 0 where the profile stays below the
        threshold down to the physical limit, upper None where it does down to
        the largest value tried (then the parameter is not identifiable).
    """

    name: str
    values: np.ndarray
    costs: np.ndarray
    threshold: float
    lower: float | None
    upper: float | None


def _crossing(anchor: float, points: list[tuple[float, float]], scale: float) -> float | None:
    """Where the signed root sqrt(rise / scale) reaches chi2_1(0.95)^0.5, walking outwards."""
    crit = math.sqrt(stats.chi2.ppf(0.95, 1))
    prev_v, prev_r = anchor, 0.0
    for v, rise in points:
        r = math.sqrt(max(rise, 0.0) / scale)
        if r >= crit:
            return prev_v + (crit - prev_r) / (r - prev_r) * (v - prev_v)
        prev_v, prev_r = v, max(prev_r, r)
    return None


def run_fit(
    config: FitConfig,
    fit_experiments: list[Experiment],
    validate_experiments: list[Experiment] | None = None,
    truth: dict[str, float] | None = None,
    seed: int | None = None,
) -> FitRunResult:
    """Fit (14) to ``fit_experiments`` and predict ``validate_experiments``.

    The procedure (each step is stated in the result's notes):

    1. Variable projection (:class:`hystctl.fitting.HEMVariableProjection`):
       for a density shape (Hc_bar, b, b_bar) the amplitudes (chi, M_irr, zeta)
       are solved exactly, so the search runs over the shape only.  The
       profiled parameter (Hc_bar) is swept over ``fit.profile_points``
       log-spaced values of its data-driven range
       (:func:`hystctl.fitting.hem_shape_grid`); at each, a 2-D grid over
       (b, b_bar) plus Nelder-Mead from the best grid minima.  The lowest
       sweep point is refined in 3-D, then all observables are polished by
       least squares (:func:`hystctl.fitting.fit_model`), eta held at the
       reference.
    2. Profile likelihood: every sweep point, and four more at 0.5, 0.75,
       4/3, 2 times the estimate (each a fresh 2-D global search), is
       polished with the profiled parameter fixed.  The 95 % interval is where
       the cost rises by 0.5 chi2_1(0.95) s^2 kappa (s^2 = 2 cost / (m - r),
       kappa the residuals' integrated autocorrelation,
       :func:`hystctl.fitting.autocorrelation_factor`) plus the measured
       optimization noise (first fit vs re-polish, non-monotone profile drops,
       and the relay-staircase jitter of the cost at 0.3 % shape changes),
       interpolated in the signed root between profile points; no crossing
       below the estimate gives the one-sided lower end 0, none on either
       side: not identifiable (null).
    3. Optimization/discretization uncertainty: refit (profiled parameters
       held at their estimate; projected Nelder-Mead, then least squares) at a
       second quadrature, ``fit.resolution_check``
       times the points; the shift of every quantity is added in quadrature to
       its Jacobian (delta-method, kappa-inflated) half-width.  The conditional
       dependence on a profiled parameter across its interval (slopes from the
       nearest profile points) is added linearly.

    Raises
    ------
    FitError
        If a least-squares run does not converge (with its final cost).
    """
    validate_experiments = list(validate_experiments or [])
    if not fit_experiments:
        raise FitError("no fit data; give --data FILE_OR_DIR or use the synthetic default")
    base, quad, fs = config.model, config.quadrature, config.fit
    build = hem_observable_parametrization(base, quad)
    has_strain = any(e.strain is not None for e in fit_experiments)
    use_strain = fs.use_strain and has_strain
    notes = [
        "fitted in the observables chi = C sum(w)/eta (reversible susceptibility) and M_irr = "
        "C M_R sum(w) (irreversible saturation) with the density shape; C, M_R and eta enter "
        "(14) only through these, so eta is held at the reference "
        f"{base.reciprocal_slope:g} and C/eta = chi/sum(w), C*M_R = M_irr/sum(w) are reported "
        "as the identifiable combinations",
    ]
    fixed: dict[str, float] = {}
    if not use_strain:
        fixed["zeta"] = base.magnetoelastic_coupling
        notes.append(
            f"no strain data fitted: zeta is held at the reference {base.magnetoelastic_coupling:g}"
            " m^2/A^2 and has no interval"
        )
    held = {n: hem_observables(base, quad)[n] for n in fs.hold_if_weak}
    for n, v in held.items():
        notes.append(f"{n} held at the configured reference {v:.4g} (fit.hold_if_weak)")
    fixed.update(held)
    names = [n for n in HEM_OBSERVABLE_NAMES if n not in fixed]
    # Variable projection: for a density shape the amplitudes (chi, M_irr, zeta) are
    # solved exactly, so the search runs over the shape only, globally.
    amp_fixed = {k: v for k, v in fixed.items() if k in HEM_AMPLITUDE_NAMES}
    shape_fixed = {k: v for k, v in fixed.items() if k in HEM_SHAPE_NAMES}
    vp = HEMVariableProjection(base, quad, fit_experiments, use_strain=use_strain,
                               strain_weight=fs.strain_weight, fixed=amp_fixed)
    grid = hem_shape_grid(fit_experiments, base,
                          points=(fs.profile_points, fs.search_points, fs.search_points + 2))
    shape_free = [n for n in HEM_SHAPE_NAMES if n not in fixed]
    profiled = [n for n in fs.profile if n in shape_free]
    sweep: dict[str, list] = {}
    if profiled:
        # Profile sweep of the first profiled parameter over its whole data-driven
        # range (each point a global search over the other shape coordinates): it is
        # also the global search of the fit.
        pname = profiled[0]
        others = [n for n in shape_free if n != pname]
        sweep[pname] = []
        for v in grid[pname]:
            cands = vp.search({n: grid[n] for n in others}, {**shape_fixed, pname: float(v)},
                              refine=2)
            sweep[pname].append((float(v), cands[0]))
        start = min((c for _, c in sweep[pname]), key=lambda c: c.cost)
    else:
        start = vp.search({n: grid[n] for n in shape_free}, shape_fixed, refine=3)[0]
    start = vp.refine(start.values, shape_free, {n: 0.3 for n in shape_free})
    if not math.isfinite(start.cost):
        raise FitError("no density shape gives positive amplitudes (chi, M_irr, zeta) for "
                       "these data; check the sign convention and units of H and M")
    guess = start.values
    notes.append(
        f"variable projection: (chi, M_irr, zeta) solved exactly for each density shape; "
        f"global search over {', '.join(shape_free)} ({vp.nfev} projected evaluations: "
        "log-spaced data-driven grid, Nelder-Mead from the best grid minima) gave cost "
        f"{start.cost:.6g} before the least-squares polish of all parameters"
    )
    f = fs.bounds_factor
    bounds = {n: (guess[n] / f, guess[n] * f) for n in names}
    kwargs = dict(use_strain=use_strain, strain_weight=fs.strain_weight, max_nfev=fs.max_nfev)

    def fit_at(start: dict[str, float], free: list[str], extra: dict[str, float],
               quadrature=quad, aux: bool = False):
        # Auxiliary refits (profile points, the resolution check) stop at ftol = xtol
        # = 1e-6: the relay staircase makes tighter tolerances meaningless there,
        # and one that still does not converge is skipped (never reported).
        pars = [FitParameter(n, float(np.clip(start[n], *bounds[n])), *bounds[n]) for n in free]
        b = build if quadrature is quad else hem_observable_parametrization(base, quadrature)
        tol = dict(ftol=1e-6, xtol=1e-6) if aux else {}
        try:
            return fit_model(b, pars, fit_experiments, fixed={**fixed, **extra}, **kwargs, **tol)
        except FitError as exc:
            if not aux:
                raise
            notes.append(f"an auxiliary refit at {extra} was skipped: {exc}")
            return None

    first = fit_at(guess, names, {})
    best = first
    nfev = first.nfev + vp.nfev
    profiles: dict[str, Profile] = {}
    prof_points: dict[str, list[tuple[float, float, dict[str, float]]]] = {}

    def profile_point(pname: str, v: float, proj=None):
        """Global 2-D search (unless given) + least-squares polish at pname = v."""
        nonlocal nfev
        others = [n for n in shape_free if n != pname]
        if proj is None:
            n0 = vp.nfev
            proj = vp.search({n: grid[n] for n in others}, {**shape_fixed, pname: v},
                             refine=2)[0]
            nfev += vp.nfev - n0
        free = [n for n in names if n != pname]
        r = fit_at(proj.values, free, {pname: v}, aux=True) if math.isfinite(proj.cost) \
            else None
        if r is not None:
            nfev += r.nfev
        if r is not None and r.cost <= proj.cost:
            return (v, r.cost, r.values)
        return (v, proj.cost, {n: proj.values[n] for n in free}) if math.isfinite(
            proj.cost) else None

    for pname in profiled:
        pts = []
        if pname in sweep:
            pts = [profile_point(pname, v, c) for v, c in sweep[pname]]
        else:
            pts = [profile_point(pname, float(v)) for v in grid[pname]]
        pts = [p for p in pts if p is not None]
        low = min(pts, key=lambda t: t[1]) if pts else None
        if low is not None and low[1] < best.cost:
            polished = fit_at({**low[2], pname: low[0]}, names, {})
            nfev += polished.nfev
            notes.append(
                f"profile of {pname}: the refit at {pname} = {low[0]:.4g} (cost {low[1]:.6g}) "
                f"beat the first fit ({pname} = {best.values[pname]:.4g}, cost {best.cost:.6g}); "
                f"re-polished from there to cost {polished.cost:.6g}"
            )
            if polished.cost < best.cost:
                best = polished
        est = best.values[pname]
        for factor in (0.5, 0.75, 4.0 / 3.0, 2.0):
            v = float(np.clip(est * factor, *bounds[pname]))
            pt = profile_point(pname, v)
            if pt is not None:
                pts.append(pt)
        prof_points[pname] = pts
    # Residual statistics at the final fit.
    m = sum(r.size for r in best.residuals) + sum(
        r.size for r in best.strain_residuals if r is not None)
    rank = int(np.sum(best.identifiability.relative_singular_values >= best.identifiability.rcond))
    dof = max(m - rank, 1)
    s2 = 2.0 * best.cost / dof
    segments = list(best.residuals) + [r for r in best.strain_residuals if r is not None]
    kappa = autocorrelation_factor(segments)
    notes.append(
        f"residual variance s^2 = 2 cost/(m - r) = {s2:.3g} (m = {m}, r = {rank}); "
        f"integrated autocorrelation kappa = {kappa:.3g} inflates every interval by sqrt(kappa)"
    )
    scale = 0.5 * s2 * kappa
    threshold = scale * float(stats.chi2.ppf(0.95, 1))
    # Optimization noise: how far above a better point the first fit stalled on the
    # relay staircase (the profile's re-polish measures it).  Every profile point is
    # a fit of the same kind, so its cost is uncertain by as much: a point is
    # excluded only if its rise exceeds the statistical threshold plus this.
    stall = max(0.0, first.cost - best.cost)
    # ... and the staircase roughness itself: the projected cost at shape changes of
    # 0.3 % (ten times below the widths' resolution, so a smooth cost would move by
    # ~1 % of the threshold) jumps by as much as a lucky minimum lies below the
    # smooth envelope that the profile points sample.
    rng = np.random.default_rng(0)
    jitter = 0.0
    for _ in range(8):
        shape = {n: best.all_values[n] * (1.0 + 0.003 * rng.choice([-1.0, 1.0]))
                 if n in shape_free else best.all_values[n] for n in HEM_SHAPE_NAMES}
        jitter = max(jitter, abs(vp.project(shape).cost - best.cost))
    nfev += 8
    stall = max(stall, jitter)
    # ... and where a profile falls again walking outwards (a true profile cannot):
    # the drop is a refit that stalled higher nearer the estimate.
    for pname, pts in prof_points.items():
        est = best.values[pname]
        for side in (1.0, -1.0):
            rises = [c - best.cost for v, c, _ in sorted(pts, key=lambda t: side * t[0])
                     if side * (v - est) > 0]
            for j in range(1, len(rises)):
                stall = max(stall, max(rises[:j]) - rises[j])
    if stall > 0:
        notes.append(
            f"optimization noise: refits stall up to {stall:.3g} in cost above better points "
            f"(first fit vs re-polish, non-monotone profile, cost jitter {jitter:.3g} at 0.3 % "
            f"shape changes; {stall / threshold:.3g} times the "
            "95 % threshold); the profile admits a value whose refit rises by less than "
            "threshold + this stall"
        )
    scale = (threshold + stall) / float(stats.chi2.ppf(0.95, 1))
    threshold = threshold + stall
    for pname, pts in prof_points.items():
        est = best.values[pname]
        below = sorted([(v, c - best.cost) for v, c, _ in pts if v < est], key=lambda t: -t[0])
        above = sorted([(v, c - best.cost) for v, c, _ in pts if v > est], key=lambda t: t[0])
        lo = _crossing(est, below, scale)
        hi = _crossing(est, above, scale)
        lo = 0.0 if lo is None else max(lo, 0.0)
        profiles[pname] = Profile(pname, np.array([p[0] for p in pts]),
                                  np.array([p[1] for p in pts]), threshold, lo, hi)
        tried = ", ".join(f"{v:.4g}: {c - best.cost:+.3g}" for v, c, _ in sorted(pts))
        notes.append(
            f"profile likelihood of {pname} ({len(pts)} refits, {pname}: cost rise = {tried}); "
            f"95 % rule: rise <= 0.5 chi2_1(0.95) s^2 kappa = {threshold:.3g}; interval "
            + (f"[{lo:.4g}, {hi:.4g}]" if hi is not None
               else f"[{lo:.4g}, >{max(p[0] for p in pts):.4g}]")
            + (" (one-sided: the profile stays below the threshold down to 0)" if lo == 0.0 else "")
        )
    # Second quadrature: discretization + optimization (staircase-minimum) uncertainty.
    shifts: dict[str, float] = {}
    q2 = None
    if fs.resolution_check > 0:
        ppp = quad.points_per_panel

        def other(n: int) -> int:
            k = max(ppp, int(round(fs.resolution_check * n / ppp)) * ppp)
            return k if k != n else n + ppp

        q2 = replace(quad, coercive_points=other(quad.coercive_points),
                     interaction_points=other(quad.interaction_points))
        free = [n for n in names if n not in profiles]
        pinned = {n: best.values[n] for n in profiles}
        vp2 = HEMVariableProjection(base, q2, fit_experiments, use_strain=use_strain,
                                    strain_weight=fs.strain_weight, fixed=amp_fixed)
        start2 = vp2.refine(best.values, [n for n in shape_free if n not in pinned],
                            {n: 0.1 for n in shape_free})
        nfev += vp2.nfev
        r2 = fit_at(start2.values, free, pinned, quadrature=q2, aux=True)
        if r2 is None:
            raise FitError(f"the resolution-check refit at {q2.coercive_points}x"
                           f"{q2.interaction_points} quadrature did not converge; set "
                           "fit.resolution_check: 0 or raise fit.max_nfev")
        nfev += r2.nfev
        d1 = _derived(base, quad, best.all_values)
        d2 = _derived(base, q2, {**fixed, **r2.values, **pinned})
        shifts = {k: abs(d2[k] - d1[k]) for k in d1 if k not in profiles}
        notes.append(
            f"discretization/optimization check: refit at {q2.coercive_points}x"
            f"{q2.interaction_points} quadrature; relative shifts "
            + ", ".join(f"{k} {shifts[k] / abs(d1[k]):.2g}" for k in shifts)
            + " are added in quadrature to the Jacobian half-widths"
        )
    # Delta-method half-widths (kappa-inflated) of every reported quantity.
    z_names = [p.name for p in best.parameters]
    cov = kappa * best.covariance
    tq = float(stats.t.ppf(0.975, dof))
    z_hat = np.array([p.to_z(best.values[p.name]) for p in best.parameters])
    q_hat = _derived(base, quad, best.all_values)

    def q_at(z: np.ndarray) -> dict[str, float]:
        vals = {p.name: p.from_z(float(zi)) for p, zi in zip(best.parameters, z, strict=True)}
        return _derived(base, quad, {**best.fixed, **vals})

    grads = {k: np.zeros(len(z_names)) for k in q_hat}
    for j in range(len(z_names)):
        if z_names[j] in profiles:
            continue  # its uncertainty enters through the profile envelope below
        h = 1e-4
        zp, zm = z_hat.copy(), z_hat.copy()
        zp[j] += h
        zm[j] -= h
        qp, qm = q_at(zp), q_at(zm)
        for k in q_hat:
            grads[k][j] = (qp[k] - qm[k]) / (2 * h)
    interval: dict[str, tuple[float, float | None] | None] = {}
    one_sided: dict[str, dict[str, float | None]] = {}
    env: dict[str, float] = {}
    confidence_q: dict[str, float | None] = {}
    reasons: dict[str, str] = {}
    for k, value in q_hat.items():
        if k in profiles:
            # A symmetric half-width is given only for a two-sided profile interval
            # whose larger side, mirrored, stays above zero (every profiled quantity
            # is positive): a one-sided interval is a bound, not a +-.
            pr = profiles[k]
            confidence_q[k] = None
            if pr.lower == 0.0 and pr.upper is None:
                interval[k] = None
                reasons[k] = (f"not identifiable: its profile likelihood stays within "
                              f"{pr.threshold:.3g} of the best cost over all values tried "
                              f"({pr.values.min():.4g} to {pr.values.max():.4g})")
            elif pr.upper is None:
                interval[k] = (pr.lower, None)
                one_sided[k] = {"lower": pr.lower, "upper": None}
                reasons[k] = (f"lower bound only: {k} >= {pr.lower:.4g} (95 % profile "
                              f"interval [{pr.lower:.4g}, inf): the profile stays within the "
                              f"threshold up to the largest value tried, "
                              f"{pr.values.max():.4g})")
            elif pr.lower == 0.0:
                interval[k] = (0.0, pr.upper)
                one_sided[k] = {"lower": None, "upper": pr.upper}
                reasons[k] = (f"upper bound only: {k} <= {pr.upper:.4g} (95 % profile "
                              f"interval [0, {pr.upper:.4g}]: the profile stays within the "
                              "threshold down to 0, so no +- half-width is given)")
            else:
                interval[k] = (pr.lower, pr.upper)
                half = max(pr.upper - value, value - pr.lower)
                why = positive_interval_reason(value, half)
                if why is None:
                    confidence_q[k] = half
                else:
                    reasons[k] = (f"asymmetric profile interval [{pr.lower:.4g}, "
                                  f"{pr.upper:.4g}] (see intervals); its larger side as a "
                                  f"+- half-width, {half:.3g}, would reach below zero")
            continue
        if k in best.confidence and best.confidence[k] is None:
            confidence_q[k] = None
            interval[k] = None
            reasons[k] = best.reasons.get(k, "not identifiable")
            continue
        g = grads[k]
        half = tq * math.sqrt(max(float(g @ cov @ g), 0.0))
        half = math.hypot(half, shifts.get(k, 0.0))
        # Spread over the profile refits admitted by the profiled parameter's interval.
        for pname, pr in profiles.items():
            lo_p, hi_p = pr.lower, math.inf if pr.upper is None else pr.upper
            for v, _, vals in prof_points[pname]:
                if lo_p <= v <= hi_p:
                    qv = _derived(base, quad, {**fixed, **vals, pname: v})[k]
                    env[k] = max(env.get(k, 0.0), abs(qv - value))
        half += env.get(k, 0.0)
        why = positive_interval_reason(value, half)
        if why is not None:
            confidence_q[k] = None
            interval[k] = None
            reasons[k] = why
            notes.append(f"{k}: {why}; it is left out of the identifiable quantities")
            continue
        confidence_q[k] = half
        interval[k] = (value - half, value + half)
    model = best.model()
    p = model.params
    symbols = {sym: float(getattr(p, fld)) for sym, fld in HEM_SYMBOL_FIELDS.items()}
    if base.coercive_density == "lognormal":
        symbols["b"] = float(p.coercive_log_spread)
    conf: dict[str, float | None] = {}
    for sym in symbols:
        if sym in ("C", "M_R", "eta"):
            conf[sym] = None
            reasons[sym] = (f"not identifiable on its own: only chi, M_irr (and C/eta, C*M_R) "
                            f"are; eta held at the reference {base.reciprocal_slope:g}")
        elif sym in fixed:
            conf[sym] = None
            reasons[sym] = (f"held at the reference {fixed[sym]:.4g}" +
                            (" (no strain data fitted)" if sym == "zeta" and not use_strain
                             else " (fit.hold_if_weak)"))
        else:
            conf[sym] = confidence_q.get(sym)
    # Identifiability of the final fit, from its Jacobian's singular values.
    ident = best.identifiability
    rel_sv = ident.relative_singular_values
    notes.append(
        "Jacobian SVD at the final fit (coordinates ln p of "
        + ", ".join(p_.name for p_ in best.parameters) + "): relative singular values "
        + ", ".join(f"{v:.2g}" for v in rel_sv)
        + f"; below rcond {ident.rcond:g} a direction is not identifiable (dropped from the "
        f"covariance), below fit.weak_threshold {fs.weak_threshold:g} poorly determined"
    )
    weak: list[dict] = []
    for d in best.weak_directions(max(fs.weak_threshold, ident.rcond)):
        loaders = [n for n, v in d.loadings.items() if abs(v) > LOADING_THRESHOLD]
        status = ("not identifiable" if d.relative_singular_value < ident.rcond
                  else "poorly determined")
        covered = [n for n in loaders if n in profiles]
        weak.append({"relative_singular_value": d.relative_singular_value,
                     "combination": d.combination, "loadings": d.loadings,
                     "status": status, "parameters": loaders})
        if status == "not identifiable":
            what = (f"not identifiable (relative singular value {d.relative_singular_value:.2g}"
                    f" < rcond {ident.rcond:g}): the data do not determine {d.combination}; "
                    "the direction is dropped from the covariance")
        else:
            what = (f"poorly determined (relative singular value "
                    f"{d.relative_singular_value:.2g} < fit.weak_threshold "
                    f"{fs.weak_threshold:g}): {d.combination}")
        notes.append(
            f"direction {what}; it loads on {', '.join(loaders)}"
            + (f"; the uncertainty along it is carried by the profile interval of "
               f"{', '.join(covered)}" if covered else "")
        )
    identifiable = {k: float(v) for k, v in q_hat.items()
                    if k not in fixed and k not in profiles and confidence_q.get(k) is not None}
    identifiable_conf = {k: float(confidence_q[k]) for k in identifiable}
    intervals = {k: (None if iv is None else [None if x is None else float(x) for x in iv])
                 for k, iv in interval.items() if k not in fixed}
    fit_curves = [predict(model, e) for e in fit_experiments]
    val_curves = [predict(model, e) for e in validate_experiments]
    val_rmse = _channel_rmse(validate_experiments, val_curves, use_strain)
    each = [_channel_rmse([e], [c], use_strain) for e, c in
            zip(validate_experiments, val_curves, strict=True)]
    return FitRunResult(
        parameters=p, symbols=symbols, confidence=conf, identifiable=identifiable,
        identifiable_confidence=identifiable_conf, reasons=reasons, held=held, notes=notes,
        fit=best, first_fit=first if best is not first else None,
        fit_experiments=list(fit_experiments),
        validate_experiments=validate_experiments, fit_curves=fit_curves,
        validate_curves=val_curves,
        fit_rmse=_channel_rmse(fit_experiments, fit_curves, use_strain),
        validate_rmse=val_rmse, validate_rmse_each=each, truth=truth, seed=seed,
        intervals=intervals, profiles=profiles, kappa=kappa, total_nfev=nfev,
        one_sided=one_sided, weak_directions=weak,
    )


def _channel_rmse(experiments, curves, use_strain: bool) -> dict[str, RMSE]:
    if not experiments:
        return {}
    out = {"M": rmse([c[0] for c in curves], [e.magnetization for e in experiments])}
    pairs = [(c[1], e.strain) for e, c in zip(experiments, curves, strict=True)
             if e.strain is not None and c[1] is not None]
    if use_strain and pairs:
        out["strain"] = rmse([a for a, _ in pairs], [b for _, b in pairs])
    return out


def result_tree(result: FitRunResult) -> dict:
    """The HDF5 tree of a fit: data, model curves, parameters, intervals, statistics.

    Root attribute ``nfev`` is the model evaluations over all refits (as in the
    JSON summary), ``nfev_final_fit`` those of the final least-squares run.
    Names with ``/`` (``C/eta``) are stored as ``C_over_eta``
    (:func:`hystctl.io.hdf5.hdf5_name`) and read back under the original name.
    """

    def exp_group(exps, curves):
        group = {}
        for k, (e, (m, s)) in enumerate(zip(exps, curves, strict=True)):
            group[f"{k:02d}"] = {
                "@attrs": {"name": e.name, "source": e.source,
                           "metadata": dict(e.metadata)},
                "field": e.field, "magnetization": e.magnetization, "time": e.time,
                "strain": e.strain, "model_magnetization": m,
                "model_strain": s if e.strain is not None else None,
            }
        return group

    nulls = {sym: (-1.0 if c is None else float(c)) for sym, c in result.confidence.items()}
    inf = math.inf
    intervals = {k: [iv[0], inf if iv[1] is None else iv[1]]
                 for k, iv in result.intervals.items() if iv is not None}
    profiles = {k: {"values": p.values, "costs": p.costs, "threshold": p.threshold,
                    "interval": [p.lower, inf if p.upper is None else p.upper]}
                for k, p in result.profiles.items()}
    return {
        "@attrs": {"converged": result.fit.converged, "cost": result.fit.cost,
                   "nfev": result.nfev,
                   "nfev_final_fit": result.fit.nfev, "notes": result.notes,
                   "reasons": result.reasons, "held": result.held,
                   "one_sided_bounds": result.one_sided,
                   "weak_directions": result.weak_directions},
        "fit_data": exp_group(result.fit_experiments, result.fit_curves),
        "validate_data": exp_group(result.validate_experiments, result.validate_curves),
        "parameters": {**{sym: v for sym, v in result.symbols.items()},
                       "@attrs": {"units": "SI; see HEMParameters"}},
        "confidence": {**nulls, "@attrs": {"meaning": "95 % half-width; -1 = none"}},
        "identifiable": dict(result.identifiable),
        "identifiable_confidence": dict(result.identifiable_confidence),
        "intervals": {**intervals,
                      "@attrs": {"meaning": "95 % interval [lower, upper]; inf = no upper "
                                 "bound; quantities without an interval are absent"}},
        "profiles": profiles,
        "statistics": {
            "singular_values": result.fit.singular_values,
            "relative_singular_values": result.fit.identifiability.relative_singular_values,
            "covariance_z": result.fit.covariance,
            "fit_rmse": {k: [v.absolute, v.percent] for k, v in result.fit_rmse.items()},
            "validate_rmse": {k: [v.absolute, v.percent]
                              for k, v in result.validate_rmse.items()},
        },
        "truth": dict(result.truth) if result.truth else None,
    }


__all__ = [
    "FIT_QUADRATURE", "FitConfig", "FitRunResult", "FitSettings", "SyntheticData",
    "result_tree", "run_fit", "synthetic_experiments",
]
