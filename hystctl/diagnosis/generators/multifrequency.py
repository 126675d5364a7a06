"""Soft-magnetic loops at three drive frequencies: the blind case of issue 10.

Real soft-magnetic measurements (a steel or a ferrite ring on a hysteresisgraph)
are periodic triangle-field loops at a few drive frequencies, here three
between 100 and 200 Hz, with no dwell and no strain.  Their loop area grows by
about 20-40 % from the lowest to the highest frequency, and the coercive field
with it: dynamic loss (eddy currents and domain-wall motion), i.e.
``rate_dependence``.  This module makes such sets from the Jiles-Atherton model
with Bertotti's dynamic field (:mod:`.jiles_atherton`), a hysteresis family the
diagnosis does not fit, at soft-magnetic material scales.

Each file: the field ramps from 0 to +H_max, runs one settling cycle, then
``cycles`` recorded cycles from the top (+H_max) to the top, sampled
``samples_per_cycle`` times a period; time restarts at 0 at the recorded part.
Effects: ``rate_dependence`` (k_cl and k_exc, a random mix, scaled until the
area of the highest-frequency loop exceeds the lowest's by a fraction drawn from
``area_growth``; where excess loss alone peaks below it, the mix moves toward
the classical term, up to three times), ``sensor_delay`` (M read tau_d late,
its RMS change drawn from ``effect_min..effect_max`` noise sigmas as in the
other generators) and ``none`` (the static loop at every frequency: no growth).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hystctl.diagnosis.catalogue import NONE
from hystctl.diagnosis.generators.jiles_atherton import (
    JAParameters,
    JASpec,
    JilesAthertonModel,
    random_material,
)
from hystctl.diagnosis.loops import ar1_noise
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.extensions import SensorDelay

EFFECTS = (NONE, "rate_dependence", "sensor_delay")

#: Pinning field k (about the coercive field) of soft magnetic materials, from
#: permalloy and ferrites (some A/m) to non-oriented steels (some 100 A/m) [A/m].
SOFT_COERCIVE_RANGE = (5.0, 500.0)
#: Saturation magnetization of soft magnetic materials: ferrites 3e5, Fe-Si 1.6e6 [A/m].
SOFT_SATURATION_RANGE = (3.0e5, 1.6e6)


@dataclass(frozen=True)
class MultiFrequencySpec:
    """What to generate.

    Attributes
    ----------
    effect : str
        ``"none"``, ``"rate_dependence"`` or ``"sensor_delay"`` [-].
    seed : int
        Random seed (material, frequencies, strength, noise) [-].
    noise : str
        ``"white"`` or ``"ar1"`` [-].
    noise_level : float
        Noise standard deviation as a fraction of the M range [1].
    ar_coefficient : float
        Lag-1 coefficient of AR(1) noise [1].
    frequency_range : tuple of float
        Lowest and highest drive frequency; the middle one is their geometric
        mean [Hz].  Each end is drawn within 10 % inside the range.
    area_growth : tuple of float
        Range of the relative loop-area growth from the lowest to the highest
        frequency of a ``rate_dependence`` set [1].
    effect_min, effect_max : float
        Range of a ``sensor_delay``'s RMS change in noise standard deviations [1].
    coercive_range, saturation_range : tuple of float
        Ranges of the JA pinning field k and of M_s, drawn log-uniformly [A/m].
    samples_per_cycle : int
        Samples per drive period [-].
    cycles : int
        Recorded cycles per file (after one settling cycle) [-].
    material : str
        Material label of every file [-].
    """

    effect: str = "rate_dependence"
    seed: int = 0
    noise: str = "white"
    noise_level: float = 0.003
    ar_coefficient: float = 0.8
    frequency_range: tuple[float, float] = (100.0, 200.0)
    area_growth: tuple[float, float] = (0.21, 0.41)
    effect_min: float = 1.5
    effect_max: float = 3.0
    coercive_range: tuple[float, float] = SOFT_COERCIVE_RANGE
    saturation_range: tuple[float, float] = SOFT_SATURATION_RANGE
    samples_per_cycle: int = 500
    cycles: int = 2
    material: str = "soft magnetic (synthetic, Jiles-Atherton + Bertotti)"

    def __post_init__(self) -> None:
        if self.effect not in EFFECTS:
            raise ValueError(f"MultiFrequencySpec.effect = {self.effect!r}; use one of "
                             f"{', '.join(EFFECTS)}")
        if self.noise not in ("white", "ar1"):
            raise ValueError(f"MultiFrequencySpec.noise = {self.noise!r}; use white or ar1")
        if not 0 <= self.noise_level < 0.2 or not 0 <= self.ar_coefficient < 1:
            raise ValueError("MultiFrequencySpec: need 0 <= noise_level < 0.2 and "
                             "0 <= ar_coefficient < 1")
        for name in ("frequency_range", "area_growth", "coercive_range", "saturation_range"):
            lo, hi = getattr(self, name)
            if not 0 < lo < hi:
                raise ValueError(f"MultiFrequencySpec.{name} = {(lo, hi)!r}: need 0 < low < high")
        if not 0 < self.effect_min <= self.effect_max:
            raise ValueError("MultiFrequencySpec: need 0 < effect_min <= effect_max")
        if self.samples_per_cycle < 40 or self.cycles < 1:
            raise ValueError("MultiFrequencySpec: need samples_per_cycle >= 40 and cycles >= 1")


@dataclass(frozen=True)
class MultiFrequencyDataset:
    """Generated experiments and the truth behind them.

    Attributes
    ----------
    experiments : list of Experiment
        One file per frequency, lowest first.
    effect : str
    strength : dict
        What was hidden [SI]; ``area_growth`` is the clean loops' relative area
        growth from the lowest to the highest frequency [1].
    params : JAParameters
        The material with the hidden dynamics filled in [SI].
    amplitude : float
        Field amplitude H_max [A/m].
    frequencies : tuple of float
        Drive frequencies [Hz].
    spec : MultiFrequencySpec
    """

    experiments: list[Experiment]
    effect: str
    strength: dict[str, float]
    params: JAParameters
    amplitude: float
    frequencies: tuple[float, ...]
    spec: MultiFrequencySpec
    metadata: dict[str, str] = field(default_factory=dict)


def triangle_drive(amplitude: float, frequency: float, samples_per_cycle: int,
                   cycles: int) -> tuple[np.ndarray, np.ndarray, int]:
    """(t [s], H [A/m], first recorded index) of a triangle drive (module docstring)."""
    n_quarter = samples_per_cycle // 4
    ramp = amplitude * np.arange(n_quarter + 1) / n_quarter
    phase = np.arange((1 + cycles) * samples_per_cycle + 1) / samples_per_cycle
    tri = amplitude * (4.0 * np.abs(phase - np.floor(phase + 0.5)) * -1.0 + 1.0)
    h = np.concatenate([ramp[:-1], tri])
    t = np.arange(h.size) / (samples_per_cycle * frequency)
    return t, h, n_quarter + samples_per_cycle


def cycle_area(field_: np.ndarray, magnetization: np.ndarray) -> float:
    """|closed integral of M dH| over the whole (closed) record, per cycle [A^2/m^2]."""
    w = abs(float(np.sum(0.5 * (magnetization[1:] + magnetization[:-1]) * np.diff(field_))))
    return w


def _record(model: HysteresisModel, drive) -> np.ndarray:
    """M of the recorded cycles of one drive (f, t, H, first recorded index) [A/m]."""
    _, t, h, k0 = drive
    return model.magnetization(h, t)[k0:]


def _growth(model: HysteresisModel, drives) -> float:
    """Relative area growth from the lowest- to the highest-frequency loop [1]."""
    (_, _, h_lo, k_lo), (_, _, h_hi, k_hi) = drives[0], drives[-1]
    return (cycle_area(h_hi[k_hi:], _record(model, drives[-1]))
            / cycle_area(h_lo[k_lo:], _record(model, drives[0])) - 1.0)


def _calibrate_dynamics(params: JAParameters, drives, target: float,
                        mix: float) -> tuple[JAParameters, float]:
    """k_cl, k_exc (a fraction ``mix`` of the field from k_cl) with area growth ``target``.

    At dM/dt ~ 4 M_s f_max (M_s per quarter period) each term's field is s mix k
    and s (1 - mix) k; the growth rises with the common factor s up to a peak,
    so s is bracketed by doublings below the peak and bisected on a log scale to
    0.5 % of growth.
    """
    rate = 4.0 * params.saturation * drives[-1][0]

    def with_scale(scale: float) -> JAParameters:
        return replace(params, classical=scale * mix * params.pinning / rate,
                       excess=scale * (1.0 - mix) * params.pinning / math.sqrt(rate))

    def growth(scale: float) -> float:
        return _growth(JilesAthertonModel((with_scale(scale),), (1.0,)), drives)

    # bracket by doublings; the growth peaks where the fastest loop stops saturating
    # (a larger dynamic field then shrinks it), so stop at the first fall
    lo, g_lo = 1e-2, growth(1e-2)
    hi, g_hi = 2.0 * lo, growth(2.0 * lo)
    while g_hi < target and g_hi > g_lo and hi < 1e3:
        lo, g_lo = hi, g_hi
        hi, g_hi = 2.0 * hi, growth(2.0 * hi)
    if g_hi < target:  # the peak is below the target: the largest growth found
        best = hi if g_hi >= g_lo else lo
        return with_scale(best), max(g_hi, g_lo)
    scale = hi
    for _ in range(20):
        scale = math.sqrt(lo * hi)
        g = growth(scale)
        if abs(g - target) < 0.005:
            break
        lo, hi = (scale, hi) if g < target else (lo, scale)
    return with_scale(scale), growth(scale)


def _calibrate_delay(model: HysteresisModel, drives, clean, target: float):
    """Sensor delay whose RMS change of M is ``target`` [A/m]: (delay [s], truth)."""
    delay = 2.0e-3 / drives[-1][0]
    for _ in range(5):
        truth = [_record(SensorDelay(model, delay), d) for d in drives]
        rms = float(np.sqrt(np.mean(np.concatenate(
            [a - b for a, b in zip(truth, clean, strict=True)]) ** 2)))
        if rms <= 0 or abs(target / rms - 1.0) < 0.02:
            break
        delay *= target / rms
    return delay, [_record(SensorDelay(model, delay), d) for d in drives]


def generate(spec: MultiFrequencySpec) -> MultiFrequencyDataset:
    """Three triangle-field loops at 100-200 Hz with ``spec.effect`` (module docstring)."""
    rng = np.random.default_rng(spec.seed)
    params, amplitude = random_material(rng, JASpec(coercive_range=spec.coercive_range,
                                                    saturation_range=spec.saturation_range))
    f_lo, f_hi = spec.frequency_range
    span = f_hi - f_lo
    f1 = float(rng.uniform(f_lo, f_lo + 0.1 * span))
    f3 = float(rng.uniform(f_hi - 0.1 * span, f_hi))
    freqs = (f1, math.sqrt(f1 * f3), f3)
    drives = [(f, *triangle_drive(amplitude, f, spec.samples_per_cycle, spec.cycles))
              for f in freqs]
    static = JilesAthertonModel((params,), (1.0,))
    clean = [_record(static, d) for d in drives]
    sigma = spec.noise_level * float(np.ptp(np.concatenate(clean)))
    strength: dict[str, float] = {}
    truth, truth_params = clean, params
    if spec.effect == "rate_dependence":
        target = float(rng.uniform(*spec.area_growth))
        mix = float(rng.uniform(0.0, 1.0))
        truth_params, grown = _calibrate_dynamics(params, drives, target, mix)
        for _ in range(3):  # excess loss alone saturates early: shift toward classical
            if grown >= target - 0.01:
                break
            mix = 0.5 * (1.0 + mix)
            truth_params, grown = _calibrate_dynamics(params, drives, target, mix)
        dynamic = JilesAthertonModel((truth_params,), (1.0,))
        truth = [_record(dynamic, d) for d in drives]
        strength = {"classical": truth_params.classical, "excess": truth_params.excess,
                    "target_growth": target, "classical_fraction": mix}
    elif spec.effect == "sensor_delay":
        target = float(rng.uniform(spec.effect_min, spec.effect_max))
        delay, truth = _calibrate_delay(static, drives, clean, target * sigma)
        strength = {"delay": delay, "effect_rms_over_noise": target}
    areas = [cycle_area(d[2][d[3]:], m) for d, m in zip(drives, truth, strict=True)]
    strength["area_growth"] = areas[-1] / areas[0] - 1.0
    experiments = []
    for (f, t, h, k0), m in zip(drives, truth, strict=True):
        name = f"loop_{f:.0f}Hz"
        meta = {"hystctl-data": "1", "material": spec.material, "experiment": name,
                "frequency_Hz": f"{f!r}", "amplitude_A_per_m": f"{amplitude:.6g}",
                "waveform": "triangle", "generator": "jiles-atherton multi-frequency"}
        rho = 0.0 if spec.noise == "white" else spec.ar_coefficient
        experiments.append(Experiment(
            name=name, field=h[k0:], time=t[k0:] - t[k0], metadata=meta,
            source=f"{name}.csv", magnetization=m + ar1_noise(rng, m.size, sigma, rho)))
    return MultiFrequencyDataset(experiments, spec.effect, strength, truth_params, amplitude,
                                 freqs, spec)
