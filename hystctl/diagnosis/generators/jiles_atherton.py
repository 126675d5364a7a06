"""A second, independent data generator: Jiles-Atherton hysteresis with Bertotti dynamics.

The diagnosis fits the homogenized energy model (14); data made by that same
model cannot show how it fares on a different hysteresis family.  This module
makes the same 7-file data sets as :mod:`hystctl.diagnosis.synthetic` from a
Jiles-Atherton (JA) model instead (Jiles & Atherton, doi:10.1016/0304-8853(86)90066-1),
with a counterpart of every catalogued cause.

The model, :class:`~hystctl.models.jiles_atherton.JilesAthertonModel` (its
equations there), lives in :mod:`hystctl.models.jiles_atherton` with every other
hysteresis model; it is re-exported here.

Causes (``effect``) and their counterparts here: ``rate_dependence`` -- k_cl
and k_exc (a random mix of both); ``sensor_delay`` -- the sensor reports
M(t - tau_d); ``sensor_offset`` -- M + offset; ``thermal_relaxation`` -- the
creep exponent nu; ``quartic_magnetostriction`` -- lambda = gamma_1 M^2 +
gamma_2 M^4 (the strain channel); ``lognormal_coercivity`` (density shape) --
a second, softer JA phase (1/6 to 1/3 of the pinning k, 30-50 % of the volume),
i.e. a bimodal, non-normal coercive spread; softer, so that the drive that
saturates the first phase saturates both and the loops stay symmetric (a harder,
unsaturated phase leaves them off-centre after one cycle).  ``none``: one
phase, none of the above.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hystctl.diagnosis.catalogue import NONE, parts
from hystctl.diagnosis.generators.conditions import (
    channel_noise,
    conditions_rng,
    record,
    simulate,
)
from hystctl.diagnosis.generators.spec import ForeignSpec
from hystctl.diagnosis.lag import bertotti_integrals
from hystctl.diagnosis.synthetic import drives, dwell_creep, steepest_field
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.extensions import QuarticMagnetostriction, SensorDelay, SensorOffset
from hystctl.models.jiles_atherton import (  # noqa: F401  (re-exported: the model moved)
    JAParameters,
    JAState,
    JilesAthertonModel,
    susceptibility,
    trajectory,
)

# -----------------------------------------------------------------------------------
# Data sets
# -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class JASpec(ForeignSpec):
    """What to generate (:class:`~hystctl.diagnosis.generators.spec.ForeignSpec`); the
    coercive range is that of the pinning field k [A/m]."""

    coercive_range: tuple[float, float] = (10.0, 1.0e4)
    material: str = "Jiles-Atherton (synthetic)"


@dataclass(frozen=True)
class JADataset:
    """Generated experiments and the truth behind them (as SyntheticDataset).

    Attributes
    ----------
    experiments : list of Experiment
    effect : str
    strength : dict
        What was hidden and how strongly [SI; ``*_over_noise`` in noise sigmas].
    params : JAParameters
        The (first) phase's parameters, dynamics and creep included [SI].
    amplitude : float
        Major-loop field amplitude [A/m].
    spec : JASpec
    """

    experiments: list[Experiment]
    effect: str
    strength: dict[str, float]
    params: JAParameters
    amplitude: float
    spec: JASpec
    metadata: dict[str, str] = field(default_factory=dict)


def random_material(rng: np.random.Generator, spec: JASpec) -> tuple[JAParameters, float]:
    """A JA phase at a log-uniform material scale and its major-loop amplitude [A/m].

    k and M_s are drawn log-uniformly from the spec's ranges; a = k U(0.5, 2),
    c = U(0.05, 0.3), alpha = U(0.1, 0.5) k / (2 M_s) (keeps 1 - alpha X well
    above 0), and the amplitude 6 a + 2 k takes M to about 0.8 M_s.
    """
    def loguniform(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    k = loguniform(*spec.coercive_range)
    ms = loguniform(*spec.saturation_range)
    a = k * float(rng.uniform(0.5, 2.0))
    params = JAParameters(saturation=ms, shape=a, pinning=k,
                          coupling=float(rng.uniform(0.1, 0.5)) * k / (2.0 * ms),
                          reversibility=float(rng.uniform(0.05, 0.3)),
                          magnetostriction=float(rng.uniform(1e-5, 1e-3)) / ms**2)
    return params, 6.0 * a + 2.0 * k


def effect_model(effect: str, params: JAParameters, strength: dict[str, float]
                 ) -> HysteresisModel:
    """The generator's model with ``effect`` at ``strength`` (keys as in JADataset)."""
    params = effect_params(effect, params, strength)
    if effect == "lognormal_coercivity":
        second = replace(params, pinning=params.pinning * strength["pinning_ratio"])
        frac = strength["second_fraction"]
        return JilesAthertonModel((params, second), (1.0 - frac, frac))
    model: HysteresisModel = JilesAthertonModel((params,), (1.0,))
    if effect == "sensor_delay":
        return SensorDelay(model, strength["delay"])
    if effect == "sensor_offset":
        return SensorOffset(model, strength["offset"])
    if effect == "quartic_magnetostriction":
        return QuarticMagnetostriction(model, strength["quartic_coefficient"])
    return model


def compound_model(effects, params: JAParameters, strength: dict[str, float]
                   ) -> HysteresisModel:
    """The generator's model with every one of ``effects`` at ``strength`` at once (keys
    as in JADataset): the phases' dynamics and creep, the second phase, then the strain
    law, the sensor delay and the sensor offset (as the diagnosis stacks them)."""
    for effect in effects:
        params = effect_params(effect, params, strength)
    if "lognormal_coercivity" in effects:
        second = replace(params, pinning=params.pinning * strength["pinning_ratio"])
        frac = strength["second_fraction"]
        model: HysteresisModel = JilesAthertonModel((params, second), (1.0 - frac, frac))
    else:
        model = JilesAthertonModel((params,), (1.0,))
    if "quartic_magnetostriction" in effects:
        model = QuarticMagnetostriction(model, strength["quartic_coefficient"])
    if "sensor_delay" in effects:
        model = SensorDelay(model, strength["delay"])
    if "sensor_offset" in effects:
        model = SensorOffset(model, strength["offset"])
    return model


def _compound(effects, params, clean, conds, target, rng, sigma_m, sigma_s):
    """Every one of ``effects`` at its own seeded strength, as the single effect would be
    (its draws from a copy of the stream), then all of them at once."""
    strength: dict[str, float] = {}
    for effect in effects:
        twin = np.random.default_rng()
        twin.bit_generator.state = rng.bit_generator.state
        strength.update(_calibrate(effect, params, clean, conds, target, twin, sigma_m,
                                   sigma_s)[0])
    truth = simulate(compound_model(effects, params, strength), conds)
    return strength, truth, target


def _rms_change(effect, truth, clean, conds) -> float:
    if effect == "thermal_relaxation":
        return dwell_creep(truth, clean, conds)
    channel = 1 if effect == "quartic_magnetostriction" else 0
    d = np.concatenate([a[channel] - b[channel] for a, b in zip(truth, clean, strict=True)])
    if channel:
        x = np.concatenate([c[0] for c in clean]) ** 2  # the part gamma_1 cannot absorb
        d = d - x * (float(x @ d) / float(x @ x))
    return float(np.sqrt(np.mean(d**2)))


def _reference(effect, params, clean, conds, rng, sigma_m) -> dict[str, float]:
    """Starting strength of ``effect`` (scaled to the target afterwards)."""
    if effect == "rate_dependence":
        rate = max(float(np.max(np.abs(np.diff(m) / np.diff(t))))
                   for (m, _), (_, t, _, f, _) in zip(clean, conds, strict=True) if f > 0)
        mix = float(rng.uniform(0.0, 1.0))
        return {"classical": mix * 0.1 * params.pinning / rate,
                "excess": (1.0 - mix) * 0.1 * params.pinning / math.sqrt(rate)}
    if effect == "sensor_delay":
        return {"delay": 2.0e-3 / max(c[3] for c in conds)}
    if effect == "sensor_offset":
        return {"offset": sigma_m * (1.0 if rng.uniform() < 0.5 else -1.0)}
    mmax = float(np.max(np.abs(np.concatenate([c[0] for c in clean]))))
    return {"quartic_coefficient": -params.magnetostriction / mmax**2}


def _calibrate(effect, params, clean, conds, target, rng, sigma_m, sigma_s):
    """Strength whose RMS change (:func:`_rms_change`) is ``target`` noise sigmas."""
    if effect == "lognormal_coercivity":
        s = {"pinning_ratio": float(rng.uniform(1.0 / 6.0, 1.0 / 3.0)),
             "second_fraction": float(rng.uniform(0.3, 0.5))}
        truth = simulate(effect_model(effect, params, s), conds)
        return s, truth, _rms_change("none", truth, clean, conds) / sigma_m
    if effect == "thermal_relaxation":
        return _calibrate_creep(params, clean, conds, target * sigma_m, sigma_m)
    s = _reference(effect, params, clean, conds, rng, sigma_m)
    sigma = sigma_s if effect == "quartic_magnetostriction" else sigma_m
    for _ in range(5):
        truth = simulate(effect_model(effect, params, s), conds)
        rms = _rms_change(effect, truth, clean, conds)
        if rms <= 0:
            break
        ratio = target * sigma / rms
        if abs(ratio - 1.0) < 0.02:
            break
        s = {key: v * ratio for key, v in s.items()}
    truth = simulate(effect_model(effect, params, s), conds)
    return s, truth, _rms_change(effect, truth, clean, conds) / sigma


def _calibrate_creep(params, clean, conds, target: float, sigma_m: float):
    """Creep exponent whose in-hold creep (:func:`dwell_creep`) is ``target`` [A/m].

    The creep is not monotonic in nu: a large nu relaxes M to equilibrium within
    the first samples of a hold, after which the hold is flat again.  So nu is
    scanned on a log grid 1e-4 - 3 and the target found by bisection on the
    rising side of the peak (the peak itself where it falls short).
    """
    def creep(nu):
        s = {"creep_exponent": float(nu)}
        truth = simulate(effect_model("thermal_relaxation", params, s), conds)
        return dwell_creep(truth, clean, conds), s, truth

    grid = np.geomspace(1e-4, 3.0, 10)
    runs = [creep(nu) for nu in grid]
    peak = int(np.argmax([r[0] for r in runs]))
    below = [k for k in range(peak) if runs[k][0] < target]
    if runs[peak][0] <= target or not below:
        best = runs[peak] if runs[peak][0] <= target else runs[0]
    else:
        lo, hi = math.log(grid[below[-1]]), math.log(grid[below[-1] + 1])
        for _ in range(8):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if creep(math.exp(mid))[0] < target else (lo, mid)
        best = creep(math.exp(0.5 * (lo + hi)))
    value, s, truth = best
    return s, truth, value / sigma_m


def generate(spec: JASpec) -> JADataset:
    """A 7-file JA data set with ``spec.effect`` hidden (module docstring)."""
    rng = np.random.default_rng(spec.seed)
    params, amplitude = random_material(rng, spec)
    base = effect_model(NONE, params, {})
    conds = drives(amplitude, spec.samples_per_cycle, 1.1 * steepest_field(base, amplitude))
    clean = simulate(base, conds)
    sigma_m = spec.noise_level * float(np.ptp(np.concatenate([c[0] for c in clean])))
    sigma_s = spec.noise_level * float(np.ptp(np.concatenate([c[1] for c in clean])))
    target = float(rng.uniform(spec.effect_min, spec.effect_max))
    strength: dict[str, float] = {}
    truth = clean
    if "+" in spec.effect:
        strength, truth, size = _compound(parts(spec.effect), params, clean, conds, target,
                                          rng, max(sigma_m, 1e-300), max(sigma_s, 1e-300))
        strength = {**strength, "effect_rms_over_noise": size}
    elif spec.effect != NONE:
        strength, truth, size = _calibrate(spec.effect, params, clean, conds, target, rng,
                                           max(sigma_m, 1e-300), max(sigma_s, 1e-300))
        strength = {**strength, "effect_rms_over_noise": size}
    experiments = []
    lab = conditions_rng(spec.seed)
    ranges = (float(np.ptp(np.concatenate([c[2] for c in conds]))),
              float(np.ptp(np.concatenate([c[0] for c in clean]))),
              float(np.ptp(np.concatenate([c[1] for c in clean]))))
    for (name, t, h, f, wave), (m, lam) in zip(conds, truth, strict=True):
        meta = {"hystctl-data": "1", "material": spec.material, "experiment": name,
                "frequency_Hz": f"{f:g}", "amplitude_A_per_m": f"{float(np.max(np.abs(h))):.6g}",
                "waveform": wave, "generator": "jiles-atherton"}
        m_obs = m + channel_noise(rng, m.size, sigma_m, spec.noise, spec.ar_coefficient)
        s_obs = lam + channel_noise(rng, m.size, sigma_s, spec.noise, spec.ar_coefficient)
        h, m_obs, s_obs = record(h, m_obs, s_obs, spec.conditions, lab, ranges)
        experiments.append(Experiment(name=name, field=h, time=t, metadata=meta,
                                      source=f"{name}.csv", magnetization=m_obs,
                                      strain=s_obs))
    truth_params = params
    for effect in parts(spec.effect):
        truth_params = effect_params(effect, truth_params, strength)
    return JADataset(experiments, spec.effect, strength, truth_params, amplitude, spec)


def effect_params(effect: str, params: JAParameters, strength: dict[str, float]
                  ) -> JAParameters:
    """The first phase's parameters with the hidden dynamics or creep filled in."""
    if effect == "rate_dependence":
        return replace(params, classical=strength["classical"], excess=strength["excess"])
    if effect == "thermal_relaxation":
        return replace(params, creep_exponent=strength["creep_exponent"])
    return params


def bertotti_coefficients(params: JAParameters, field: np.ndarray, time: np.ndarray,
                          frequency: float) -> tuple[float, float]:
    """First-order W_cl [J/(m^3 Hz)] and W_exc [J/(m^3 Hz^(1/2))] of one quasi-static cycle.

    Along a cycle of phase phi = f t, dM/dt = f dM/dphi, so the dynamic field
    adds k_cl f I_cl + k_exc f^(1/2) I_exc to the energy per cycle, with the
    integrals of :func:`hystctl.diagnosis.lag.bertotti_integrals` taken on
    the quasi-static loop (``field`` over exactly one period from a top,
    sampled at ``time``; the loop's second pass, after one to settle).
    """
    static = JilesAthertonModel((replace(params, classical=0.0, excess=0.0,
                                         creep_exponent=0.0),), (1.0,))
    settled = static_state_after(static, field, static.initial_state(float(field[0])))
    m = static.magnetization(field, None, settled)
    loop = Experiment("quasi-static", np.asarray(field, float), m, time=np.asarray(time, float),
                      metadata={"frequency_Hz": f"{frequency!r}"})
    i_cl, i_exc = bertotti_integrals(loop)
    return params.classical * i_cl, params.excess * i_exc


def static_state_after(model: JilesAthertonModel, field: np.ndarray, state: JAState) -> JAState:
    """The state after running ``field`` [A/m] quasi-statically from ``state`` (a copy)."""
    st = state.copy()
    model.run(np.ascontiguousarray(field, dtype=float), np.zeros(len(field)), st)
    return st


def spec_from_synthetic(spec) -> JASpec:
    """The JA spec with a SyntheticSpec's effect, seed, noise and effect range.

    The HEM spec's material fields (parameter spread, amplitude) have no JA
    meaning: the material scale is drawn from JASpec's ranges instead.
    """
    return JASpec(effect=spec.effect, seed=spec.seed, noise=spec.noise,
                  noise_level=spec.noise_level, ar_coefficient=spec.ar_coefficient,
                  effect_min=spec.effect_min, effect_max=spec.effect_max,
                  samples_per_cycle=spec.samples_per_cycle, conditions=spec.conditions)
