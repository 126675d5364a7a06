"""Synthetic data sets with one hidden effect, for testing ``diagnose`` (pure numerics).

:func:`generate` makes 7 experiments of one Terfenol-D-like material: major
loops at 1, 4 and 16 Hz, a moderate and a biased minor loop at 1 Hz, a small
loop at 4 Hz and a dwell sequence (field ramped, held, reversed, held).  The
base parameters are the paper's set (Section 2.1) with each varied by a
lognormal factor (``parameter_spread``), simulated on a fine 128 x 128 grid.
One effect of the catalogue (or none) is hidden at a seeded random moderate
strength: the strength is scaled so that the RMS change the effect makes to
its channel is ``U(effect_min, effect_max)`` times the noise level.  Noise is
white or AR(1), on M and strain.  Write the files with
:func:`hystctl.io.data.write_experiment`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hystctl.diagnosis.catalogue import CAUSES, NONE
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.extensions import (
    QuarticMagnetostriction,
    RateDependentHEM,
    SensorDelay,
    SensorOffset,
    quasi_static,
)
from hystctl.models.parameters import TERFENOL_D, HEMParameters, QuadratureSettings

EFFECTS = (NONE,) + CAUSES
GENERATOR_QUADRATURE = QuadratureSettings(128, 128, 8, 4.0)


@dataclass(frozen=True)
class SyntheticSpec:
    """What to generate.

    Attributes
    ----------
    effect : str
        Hidden effect: ``"none"`` or a catalogue cause [-].
    seed : int
        Random seed (parameters, strength, noise) [-].
    noise : str
        ``"white"`` or ``"ar1"`` [-].
    noise_level : float
        Noise standard deviation as a fraction of each channel's range [1].
    ar_coefficient : float
        Lag-1 coefficient of AR(1) noise [1].
    parameter_spread : float
        Standard deviation of ln(parameter / paper value) [1].
    effect_min, effect_max : float
        Range of the effect's RMS size in units of the noise level [1].
    amplitude : float
        Major-loop field amplitude [A/m].
    samples_per_cycle : int
        Samples per drive period of the periodic files [-].
    """

    effect: str = NONE
    seed: int = 0
    noise: str = "white"
    noise_level: float = 0.003
    ar_coefficient: float = 0.8
    parameter_spread: float = 0.1
    effect_min: float = 1.5
    effect_max: float = 3.0
    amplitude: float = 1.0e5
    samples_per_cycle: int = 600
    material: str = "Terfenol-D (synthetic)"

    def __post_init__(self) -> None:
        from hystctl.errors import ConfigError

        if self.effect not in EFFECTS:
            raise ConfigError(f"SyntheticSpec.effect = {self.effect!r}; use one of "
                              f"{', '.join(EFFECTS)}")
        if self.noise not in ("white", "ar1"):
            raise ConfigError(f"SyntheticSpec.noise = {self.noise!r}; use white or ar1")
        if not 0 <= self.noise_level < 0.2:
            raise ConfigError("SyntheticSpec.noise_level must be in [0, 0.2)")
        if not 0 <= self.ar_coefficient < 1:
            raise ConfigError("SyntheticSpec.ar_coefficient must be in [0, 1)")
        if not 0 < self.effect_min <= self.effect_max:
            raise ConfigError("SyntheticSpec: need 0 < effect_min <= effect_max")


@dataclass(frozen=True)
class SyntheticDataset:
    """Generated experiments and the truth behind them."""

    experiments: list[Experiment]
    effect: str
    strength: dict[str, float]
    params: HEMParameters
    spec: SyntheticSpec
    metadata: dict[str, str] = field(default_factory=dict)


def drives(amplitude: float, samples_per_cycle: int) -> list[tuple[str, np.ndarray, np.ndarray,
                                                                     float, str]]:
    """The 7 drive conditions: (name, t [s], H [A/m], frequency [Hz], waveform)."""
    a = amplitude
    out = []

    def periodic(name, f, amp, bias=0.0, cycles=2.0):
        n = int(samples_per_cycle * cycles)
        t = np.arange(n) / (samples_per_cycle * f)
        h = bias * np.minimum(t * f * 4.0, 1.0) + amp * np.sin(2 * np.pi * f * t)
        out.append((name, t, h, f, "sine"))

    periodic("major_1Hz", 1.0, a)
    periodic("major_4Hz", 4.0, a)
    periodic("major_16Hz", 16.0, a)
    periodic("minor_moderate_1Hz", 1.0, 0.45 * a)
    periodic("minor_biased_1Hz", 1.0, 0.2 * a, bias=0.35 * a, cycles=2.25)
    periodic("minor_small_4Hz", 4.0, 0.25 * a)
    # dwell: ramp to +0.6 a, hold, ramp to -0.4 a, hold
    dt = 4e-3
    seg = [(0.5, 0.6 * a), (2.5, 0.6 * a), (0.5, -0.4 * a), (2.5, -0.4 * a)]
    ts, hs = [0.0], [0.0]
    for dur, target in seg:
        n = int(round(dur / dt))
        h0 = hs[-1]
        for k in range(1, n + 1):
            ts.append(ts[-1] + dt)
            hs.append(h0 + (target - h0) * k / n)
    out.append(("dwell", np.array(ts), np.array(hs), 0.0, "dwell"))
    return out


def varied_parameters(rng: np.random.Generator, spread: float) -> HEMParameters:
    """The paper's Terfenol-D set with each fitted parameter scaled by exp(N(0, spread))."""
    names = ("coercive_field_mean", "remanence", "reciprocal_slope", "coercive_spread",
             "interaction_spread", "density_scale", "magnetoelastic_coupling")
    return replace(TERFENOL_D, **{
        n: getattr(TERFENOL_D, n) * float(np.exp(spread * rng.standard_normal())) for n in names
    })


def _noise(rng, n, sigma, kind, rho) -> np.ndarray:
    w = rng.standard_normal(n)
    if kind == "white" or rho == 0:
        return sigma * w
    e = np.empty(n)
    e[0] = w[0]
    c = math.sqrt(1.0 - rho * rho)
    for k in range(1, n):
        e[k] = rho * e[k - 1] + c * w[k]
    return sigma * e


def _effect_model(effect: str, params: HEMParameters, strength: float) -> HysteresisModel:
    q = GENERATOR_QUADRATURE
    if effect == "lognormal_coercivity":
        return quasi_static(_lognormal_params(params, strength), q)
    base = quasi_static(params, q)
    if effect == NONE:
        return base
    if effect == "rate_dependence":
        return RateDependentHEM(base, strength)
    if effect == "sensor_delay":
        return SensorDelay(base, strength)
    if effect == "quartic_magnetostriction":
        return QuarticMagnetostriction(base, strength)
    if effect == "sensor_offset":
        return SensorOffset(base, strength)
    if effect == "thermal_relaxation":
        from hystctl.diagnosis.thermal import synthetic_thermal

        return synthetic_thermal(params, q, strength)
    raise KeyError(effect)


def _lognormal_params(params: HEMParameters, log_spread: float) -> HEMParameters:
    # same mean coercive field as the (truncated) normal density
    mu, w = params.coercive_field_mean, math.sqrt(params.coercive_spread / 2.0)
    x = np.linspace(1e-9, mu + 6 * w, 4001)
    f = np.exp(-((x - mu) ** 2) / (2 * w * w))
    mean = float(np.sum(x * f) / np.sum(f))
    s = math.sqrt(2.0) * log_spread
    median = mean / math.exp(0.5 * s * s)
    return replace(params, coercive_density="lognormal", coercive_log_spread=log_spread,
                   coercive_field_mean=median)


#: Reference strength of each effect (its RMS is then scaled to the target).
REFERENCE_STRENGTH = {
    "rate_dependence": 2e-8,
    "sensor_delay": 2e-4,
    "quartic_magnetostriction": -1.0,  # in units of zeta / M_max^2
    "sensor_offset": 1.0,  # in units of the noise sigma
    "thermal_relaxation": 1.0,
}


def _simulate(model: HysteresisModel, conds) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _, t, h, _, _ in conds:
        m = model.magnetization(h, t)
        out.append((m, np.asarray(model.strain(m))))
    return out


def _rms(a, b, channel, project_on=None):
    d = np.concatenate([x[channel] - y[channel] for x, y in zip(a, b, strict=True)])
    if project_on is not None:
        # the part the base model cannot absorb by refitting zeta (orthogonal to M^2)
        x = project_on
        d = d - x * (float(x @ d) / float(x @ x))
    return float(np.sqrt(np.mean(d**2)))


def generate(spec: SyntheticSpec) -> SyntheticDataset:
    """Generate a data set with ``spec.effect`` hidden (see the module docstring)."""
    rng = np.random.default_rng(spec.seed)
    params = varied_parameters(rng, spec.parameter_spread)
    amplitude = spec.amplitude * float(np.exp(0.05 * rng.standard_normal()))
    conds = drives(amplitude, spec.samples_per_cycle)
    clean = _simulate(_effect_model(NONE, params, 0.0), conds)
    m_range = float(np.ptp(np.concatenate([c[0] for c in clean])))
    s_range = float(np.ptp(np.concatenate([c[1] for c in clean])))
    sigma_m, sigma_s = spec.noise_level * m_range, spec.noise_level * s_range
    target = float(rng.uniform(spec.effect_min, spec.effect_max))
    strength: dict[str, float] = {}
    effect = spec.effect
    if effect == NONE:
        truth = clean
    elif effect == "lognormal_coercivity":
        b = float(rng.uniform(0.35, 0.6))
        strength["log_spread"] = b
        truth = _simulate(_effect_model(effect, params, b), conds)
    else:
        ref = REFERENCE_STRENGTH[effect]
        channel = 1 if effect == "quartic_magnetostriction" else 0
        sigma = sigma_s if channel else sigma_m
        if effect == "quartic_magnetostriction":
            mmax = float(np.max(np.abs(np.concatenate([c[0] for c in clean]))))
            ref = ref * params.magnetoelastic_coupling / mmax**2
        if effect == "sensor_offset":
            ref = ref * sigma_m * (1 if rng.uniform() < 0.5 else -1)
        s = ref
        for _ in range(3):  # scale the strength until the RMS change hits the target
            trial = _simulate(_effect_model(effect, params, s), conds)
            proj = (np.concatenate([c[0] for c in clean]) ** 2
                    if effect == "quartic_magnetostriction" else None)
            rms = _rms(trial, clean, channel, proj)
            if rms <= 0:
                break
            ratio = target * sigma / rms
            s = s * (ratio**2 if effect == "thermal_relaxation" else ratio)
        truth = _simulate(_effect_model(effect, params, s), conds)
        strength[{"rate_dependence": "time_constant", "sensor_delay": "delay",
                  "quartic_magnetostriction": "quartic_coefficient",
                  "sensor_offset": "offset", "thermal_relaxation": "strength"}[effect]] = s
    strength["effect_rms_over_noise"] = target
    experiments = []
    for (name, t, h, f, wave), (m, lam) in zip(conds, truth, strict=True):
        m_obs = m + _noise(rng, m.size, sigma_m, spec.noise, spec.ar_coefficient)
        s_obs = lam + _noise(rng, m.size, sigma_s, spec.noise, spec.ar_coefficient)
        meta = {
            "hystctl-data": "1", "material": spec.material, "experiment": name,
            "frequency_Hz": f"{f:g}", "amplitude_A_per_m": f"{float(np.max(np.abs(h))):.6g}",
            "waveform": wave,
        }
        experiments.append(Experiment(name=name, field=h, magnetization=m_obs, time=t,
                                      strain=s_obs, metadata=meta, source=f"{name}.csv"))
    return SyntheticDataset(experiments, effect, strength, params, spec)
