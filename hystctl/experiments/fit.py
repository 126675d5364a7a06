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
from dataclasses import dataclass, field

import numpy as np

from hystctl.errors import ConfigError, FitError
from hystctl.fitting import RMSE, FitResult, predict, rmse
from hystctl.fitting.procedure import FitSettings, HEMFit, fit_hem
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

    Examples
    --------
    >>> from hystctl import FitConfig
    >>> config = FitConfig()  # configs/fit.yaml: synthetic data, 64 x 64 relays
    >>> config.data, config.synthetic.amplitudes, config.quadrature.coercive_points
    ((), (80000.0, 30000.0), 64)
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
        Profiled parameter -> :class:`hystctl.fitting.intervals.Profile`.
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

    Parameters
    ----------
    config : FitConfig
        ``config.synthetic`` the drives and the noise, ``config.model`` and
        ``config.quadrature`` the model (14) that generates them.

    Returns
    -------
    list of Experiment
        One per amplitude, the first the high drive, with M and strain.

    Examples
    --------
    >>> from hystctl import FitConfig, synthetic_experiments
    >>> high, moderate = synthetic_experiments(FitConfig())  # what `hystctl fit` fits
    >>> high.name, len(high), moderate.metadata["amplitude_A_per_m"]
    ('synthetic_high_80000', 1500, '30000')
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


def run_fit(
    config: FitConfig,
    fit_experiments: list[Experiment],
    validate_experiments: list[Experiment] | None = None,
    truth: dict[str, float] | None = None,
    seed: int | None = None,
) -> FitRunResult:
    """Fit (14) to ``fit_experiments`` and predict ``validate_experiments``.

    The fit and its intervals are :func:`hystctl.fitting.procedure.fit_hem` (the
    procedure is stated there and, step by step, in the result's notes); this
    function adds the model curves and the RMSE of both data sets.  It is what
    ``hystctl fit`` computes between reading the data and writing the result.

    Parameters
    ----------
    config : FitConfig
        The reference parameters, the quadrature and the fit settings.
    fit_experiments : list of Experiment
        The data fitted (:func:`synthetic_experiments`, or measured files read by
        :func:`hystctl.io.data.read_dataset`).
    validate_experiments : list of Experiment, optional
        Data predicted with the fitted model, not fitted.
    truth : dict, optional
        The generating parameters by paper symbol, for synthetic data [SI].
    seed : int, optional
        The seed of the synthetic data, recorded in the result [-].

    Returns
    -------
    FitRunResult
        Parameters, intervals, identifiability, curves and RMSE.

    Raises
    ------
    FitError
        If a least-squares run does not converge (with its final cost).

    Examples
    --------
    Fit the default config's synthetic high drive and predict its moderate drive; a
    coarse quadrature and a short search keep it quick:

    >>> from dataclasses import replace
    >>> from hystctl import FitConfig, QuadratureSettings, run_fit, synthetic_experiments
    >>> config = FitConfig(quadrature=QuadratureSettings(16, 16))
    >>> config = replace(config, synthetic=replace(config.synthetic, samples_per_period=100),
    ...                  fit=replace(config.fit, profile=(), search_points=4,
    ...                              resolution_check=0))
    >>> high, moderate = synthetic_experiments(config)
    >>> result = run_fit(config, [high], [moderate])
    >>> print(f"M_R = {result.symbols['M_R']:.2g} A/m (generated with 3.7e4)")
    M_R = 3.7e+04 A/m (generated with 3.7e4)
    >>> print(f"validation RMSE {result.validate_rmse['M'].percent:.1f} % of the range")
    validation RMSE 0.5 % of the range
    """
    validate_experiments = list(validate_experiments or [])
    if not fit_experiments:
        raise FitError("no fit data; give --data FILE_OR_DIR or use the synthetic default")
    fit = fit_hem(config.model, config.quadrature, config.fit, list(fit_experiments))
    best, use_strain = fit.best, fit.use_strain
    identifiable, identifiable_conf, intervals = _identified(fit)
    fit_curves = [predict(fit.model, e) for e in fit_experiments]
    val_curves = [predict(fit.model, e) for e in validate_experiments]
    each = [_channel_rmse([e], [c], use_strain) for e, c in
            zip(validate_experiments, val_curves, strict=True)]
    return FitRunResult(
        parameters=fit.parameters, symbols=fit.symbols, confidence=fit.confidence,
        identifiable=identifiable, identifiable_confidence=identifiable_conf,
        reasons=fit.reasons, held=fit.held, notes=fit.notes,
        fit=best, first_fit=fit.first if best is not fit.first else None,
        fit_experiments=list(fit_experiments),
        validate_experiments=validate_experiments, fit_curves=fit_curves,
        validate_curves=val_curves,
        fit_rmse=_channel_rmse(fit_experiments, fit_curves, use_strain),
        validate_rmse=_channel_rmse(validate_experiments, val_curves, use_strain),
        validate_rmse_each=each, truth=truth, seed=seed,
        intervals=intervals, profiles=fit.profiles, kappa=fit.kappa, total_nfev=fit.nfev,
        one_sided=fit.one_sided, weak_directions=fit.weak_directions,
    )


def _identified(fit: HEMFit) -> tuple[dict[str, float], dict[str, float],
                                   dict[str, list | None]]:
    """The identifiable estimates of a :func:`fit_hem` result (neither held nor profiled,
    with a half-width), their half-widths and the intervals of every free parameter
    [SI]."""
    identifiable = {k: float(v) for k, v in fit.estimates.items()
                    if k not in fit.fixed and k not in fit.profiles
                    and fit.half_widths.get(k) is not None}
    identifiable_conf = {k: float(fit.half_widths[k]) for k in identifiable}
    intervals = {k: (None if iv is None else [None if x is None else float(x) for x in iv])
                 for k, iv in fit.intervals.items() if k not in fit.fixed}
    return identifiable, identifiable_conf, intervals


def _channel_rmse(experiments, curves, use_strain: bool) -> dict[str, RMSE]:
    if not experiments:
        return {}
    out = {"M": rmse([c[0] for c in curves], [e.magnetization for e in experiments])}
    pairs = [(c[1], e.strain) for e, c in zip(experiments, curves, strict=True)
             if e.strain is not None and c[1] is not None]
    if use_strain and pairs:
        out["strain"] = rmse([a for a, _ in pairs], [b for _, b in pairs])
    return out


__all__ = [
    "FIT_QUADRATURE", "FitConfig", "FitRunResult", "FitSettings", "SyntheticData",
    "run_fit", "synthetic_experiments",
]
