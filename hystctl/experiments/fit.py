"""One fit of the homogenized energy model: the orchestration behind ``hystctl fit``.

:func:`run_fit` takes already-read experiments (the CLI reads files through
:mod:`hystctl.io.data`; the default config's synthetic "measured" data are
generated here by :func:`synthetic_experiments`, written to the data format and
read back by the CLI, so they take the same path as real data), fits the high
drive, predicts the validation drives and returns a :class:`FitRunResult`.

Identifiability (see :func:`hystctl.fitting.hem_parametrization`): C, M_R and
eta enter (14) only as C/eta and C*M_R, so eta is held at the config's
reference value and (C/eta, C*M_R, Hc_bar, b, b_bar, zeta) are fitted.  The
first fit's scaled-Jacobian SVD is then checked: a direction with relative
singular value below ``fit.weak_threshold`` whose largest component is a
parameter listed in ``fit.hold_if_weak`` (default Hc_bar, which next to a wide
coercive density, Hc_bar << sqrt(b/2), only tilts a density truncated at 0 and
trades off against b and the amplitudes) is removed by holding that parameter
at its reference value and refitting; the note says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hystctl.errors import ConfigError, FitError
from hystctl.fitting import (
    HEM_FIT_NAMES,
    HEM_SYMBOL_FIELDS,
    RMSE,
    FitParameter,
    FitResult,
    fit_model,
    hem_combinations,
    hem_initial_guess,
    hem_parametrization,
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
        Relative singular value below which a direction is poorly determined [1].
    hold_if_weak : tuple of str
        Parameters held at their reference value when a poorly determined
        direction is dominated by them (paper symbols) [-].
    """

    use_strain: bool = True
    strain_weight: float = 1.0
    max_nfev: int = 200
    bounds_factor: float = 1000.0
    weak_threshold: float = 1e-2
    hold_if_weak: tuple[str, ...] = ("Hc_bar",)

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
        for name in self.hold_if_weak:
            if name not in HEM_FIT_NAMES:
                raise ConfigError(
                    f"FitSettings.hold_if_weak: unknown parameter {name!r}; use "
                    f"{', '.join(HEM_FIT_NAMES)}"
                )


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
        Discretization of (14) used for fitting and for the synthetic data.
    synthetic : SyntheticData
        Generated data, used when ``data`` is empty.
    data : tuple of str
        Fit data files or folders (relative to the working directory) [-].
    validate : tuple of str
        Validation data files or folders [-].
    fit : FitSettings
    """

    model: HEMParameters = TERFENOL_D
    quadrature: QuadratureSettings = field(default_factory=QuadratureSettings)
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

    def summary(self) -> dict:
        """The ``--json`` summary (plain data)."""
        return {
            "parameters": self.symbols,
            "confidence": self.confidence,
            "identifiable": self.identifiable,
            "identifiable_confidence": self.identifiable_confidence,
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
            "nfev": self.fit.nfev + (self.first_fit.nfev if self.first_fit else 0),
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


def _parameters_for(config: FitConfig, guess: dict[str, float], held: dict[str, float],
                    use_strain: bool) -> tuple[list[FitParameter], dict[str, float]]:
    f = config.fit.bounds_factor
    fixed = dict(held)
    if not use_strain:
        fixed["zeta"] = config.model.magnetoelastic_coupling
    params = [FitParameter(name, guess[name], guess[name] / f, guess[name] * f)
              for name in HEM_FIT_NAMES if name not in fixed]
    return params, fixed


def run_fit(
    config: FitConfig,
    fit_experiments: list[Experiment],
    validate_experiments: list[Experiment] | None = None,
    truth: dict[str, float] | None = None,
    seed: int | None = None,
) -> FitRunResult:
    """Fit (14) to ``fit_experiments`` and predict ``validate_experiments``.

    Raises
    ------
    FitError
        If a least-squares run does not converge (with its final cost).
    """
    validate_experiments = list(validate_experiments or [])
    if not fit_experiments:
        raise FitError("no fit data; give --data FILE_OR_DIR or use the synthetic default")
    base = config.model
    build = hem_parametrization(base, config.quadrature)
    has_strain = any(e.strain is not None for e in fit_experiments)
    use_strain = config.fit.use_strain and has_strain
    notes = [
        "C, M_R and eta enter (14) only through C/eta and C*M_R (eps = 0); eta is held at "
        f"the reference {base.reciprocal_slope:g} so C and M_R follow from it and have no "
        "interval of their own",
    ]
    if not use_strain:
        notes.append(
            f"no strain data fitted: zeta is held at the reference {base.magnetoelastic_coupling:g}"
            " m^2/A^2 and has no interval"
        )
    held: dict[str, float] = {}
    guess = hem_initial_guess(fit_experiments, base, config.quadrature)
    params, fixed = _parameters_for(config, guess, held, use_strain)
    kwargs = dict(use_strain=use_strain, strain_weight=config.fit.strain_weight,
                  max_nfev=config.fit.max_nfev)
    first = fit_model(build, params, fit_experiments, fixed=fixed, **kwargs)
    final, first_fit = first, None
    weak = first.weak_directions(config.fit.weak_threshold)
    to_hold = []
    for direction in weak:
        top = max(direction.loadings, key=lambda k: abs(direction.loadings[k]))
        if top in config.fit.hold_if_weak and top not in to_hold:
            to_hold.append(top)
            ref = hem_combinations(base)[top]
            notes.append(
                f"{top} is poorly determined: the direction {direction.combination} has "
                f"relative singular value {direction.relative_singular_value:.2g} < "
                f"{config.fit.weak_threshold:g} (first fit gave {top} = {first.values[top]:.4g}); "
                f"it is held at the reference {ref:.4g} and the rest refitted"
            )
        else:
            notes.append(
                f"poorly determined direction {direction.combination} (relative singular value "
                f"{direction.relative_singular_value:.2g}); its parameters get no interval"
            )
    if to_hold:
        held = {name: hem_combinations(base)[name] for name in to_hold}
        mean = held.get("Hc_bar")
        guess = hem_initial_guess(fit_experiments, base, config.quadrature, fixed_mean=mean)
        guess.update(held)
        params, fixed = _parameters_for(config, guess, held, use_strain)
        first_fit = first
        final = fit_model(build, params, fit_experiments, fixed=fixed, **kwargs)
    # Parameters on a remaining poorly determined direction get no interval.
    confidence_fit = dict(final.confidence)
    reasons = dict(final.reasons)
    for direction in final.weak_directions(config.fit.weak_threshold):
        for name, load in direction.loadings.items():
            if abs(load) > 0.1 and confidence_fit.get(name) is not None:
                confidence_fit[name] = None
                reasons[name] = (f"poorly determined: on the direction {direction.combination} "
                                 f"(relative singular value "
                                 f"{direction.relative_singular_value:.2g})")
    values = final.all_values
    model = final.model()
    p = model.params
    symbols = {sym: float(getattr(p, fld)) for sym, fld in HEM_SYMBOL_FIELDS.items()}
    if base.coercive_density == "lognormal":
        symbols["b"] = float(p.coercive_log_spread)
    conf: dict[str, float | None] = {}
    for sym in symbols:
        if sym in confidence_fit:
            conf[sym] = confidence_fit[sym]
        else:
            conf[sym] = None
            if sym in ("C", "M_R", "eta"):
                reasons[sym] = (f"not identifiable on its own: only C/eta and C*M_R are; eta "
                                f"held at the reference {base.reciprocal_slope:g}")
            elif sym in held:
                reasons[sym] = f"held at the reference {held[sym]:.4g} (poorly determined)"
            elif sym == "zeta":
                reasons[sym] = "held at the reference value (no strain data fitted)"
    identifiable = {k: values[k] for k, c in confidence_fit.items() if c is not None}
    identifiable_conf = {k: float(c) for k, c in confidence_fit.items() if c is not None}
    fit_curves = [predict(model, e) for e in fit_experiments]
    val_curves = [predict(model, e) for e in validate_experiments]
    val_rmse = _channel_rmse(validate_experiments, val_curves, use_strain)
    each = [_channel_rmse([e], [c], use_strain) for e, c in
            zip(validate_experiments, val_curves, strict=True)]
    return FitRunResult(
        parameters=p, symbols=symbols, confidence=conf, identifiable=identifiable,
        identifiable_confidence=identifiable_conf, reasons=reasons, held=held, notes=notes,
        fit=final, first_fit=first_fit, fit_experiments=list(fit_experiments),
        validate_experiments=validate_experiments, fit_curves=fit_curves,
        validate_curves=val_curves,
        fit_rmse=_channel_rmse(fit_experiments, fit_curves, use_strain),
        validate_rmse=val_rmse, validate_rmse_each=each, truth=truth, seed=seed,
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
    """The HDF5 tree of a fit: data, model curves, parameters, intervals, statistics."""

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
    return {
        "@attrs": {"converged": result.fit.converged, "cost": result.fit.cost,
                   "nfev": result.fit.nfev, "notes": result.notes,
                   "reasons": result.reasons, "held": result.held},
        "fit_data": exp_group(result.fit_experiments, result.fit_curves),
        "validate_data": exp_group(result.validate_experiments, result.validate_curves),
        "parameters": {**{sym: v for sym, v in result.symbols.items()},
                       "@attrs": {"units": "SI; see HEMParameters"}},
        "confidence": {**nulls, "@attrs": {"meaning": "95 % half-width; -1 = none"}},
        "identifiable": dict(result.identifiable),
        "identifiable_confidence": dict(result.identifiable_confidence),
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
    "FitConfig", "FitRunResult", "FitSettings", "SyntheticData", "result_tree", "run_fit",
    "synthetic_experiments",
]
