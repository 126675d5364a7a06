"""Synthetic data sets with one hidden effect, for testing ``diagnose`` (pure numerics).

:func:`generate` makes 7 experiments of one Terfenol-D-like material: major
loops at 1, 4 and 16 Hz, a moderate and a biased minor loop at 1 Hz and two
dwell sequences (from saturation to a field just past the steepest point of
the loop, held 2.5 s, then the same from the other side; see :func:`drives`).  The
base parameters are the paper's set (Section 2.1) with each varied by a
lognormal factor (``parameter_spread``), simulated on a fine 128 x 128 grid.
One effect of the catalogue (or none) is hidden at a seeded random moderate
strength: the strength is scaled so that the RMS change the effect makes to
its channel is ``U(effect_min, effect_max)`` times the noise level (for
``thermal_relaxation``: the creep within the holds; for ``quartic_magnetostriction``:
the strain change orthogonal to M^2; ``lognormal_coercivity`` draws b of (10)
from :data:`LOGNORMAL_SPREAD_RANGE` at the same mean coercive field).  Noise is
white or AR(1), on M and strain.  ``field_scale`` and ``magnetization_scale``
make the same material at another scale (:func:`scaled_parameters`: every field
and the drive times one factor, M times another, the strain unchanged).  Write the files with
:func:`hystctl.io.data.write_experiment`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hystctl.diagnosis.catalogue import (
    CATALOGUE,
    CAUSES,
    NONE,
    Cause,
    is_compound,
    parts,
)
from hystctl.diagnosis.generators.conditions import (
    LabConditions,
    channel_noise,
    conditions_rng,
    record,
    simulate,
)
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

#: Minor-loop amplitudes and bias, as fractions of the major-loop amplitude [1].
MINOR_AMPLITUDE = 0.45
BIASED_AMPLITUDE = 0.2
BIAS = 0.35
GENERATOR_QUADRATURE = QuadratureSettings(128, 128, 8, 4.0)

#: Range of b of (10) for a hidden ``lognormal_coercivity`` [1].  A normal density (9)
#: refitted to lognormal data absorbs nearly all of the change; for b below about 0.7
#: what it cannot absorb is below the 64 x 64 diagnosis grid's own staircase floor on
#: normal data, so no diagnosis could see it.  This range hides the effect where it is
#: subtle but above that floor (the measured margins: docs/diagnosis.md).
LOGNORMAL_SPREAD_RANGE = (0.7, 1.0)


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
    material : str
        Material label written into every generated file's header [-].
    field_scale : float
        Factor on every field of the material and the drive: mean coercive field,
        coercive and interaction widths, the major-loop amplitude (hence the dwell
        field) [1].  With ``magnetization_scale`` it makes a material at another
        scale from the same Terfenol-D-like shape (:func:`scaled_parameters`).
    magnetization_scale : float
        Factor on the magnetization (M_R, so M_s and the reversible part) [1]; the
        magnetostriction coupling is divided by its square, so the strain stays
        that of Terfenol-D.
    field_noise : float
        White noise on the recorded field channel, as a fraction of the field's range
        (:mod:`hystctl.diagnosis.generators.conditions`) [1].
    quantization : float
        ADC step of every recorded channel, as a fraction of its range; 0: none [1].
    drift : float
        Drift of the recorded magnetization over each file, as a fraction of the M
        range; 0: none [1].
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
    field_scale: float = 1.0
    magnetization_scale: float = 1.0
    field_noise: float = 0.0
    quantization: float = 0.0
    drift: float = 0.0

    @property
    def conditions(self) -> LabConditions:
        """The measurement conditions of the recorded channels."""
        return LabConditions(self.field_noise, self.quantization, self.drift)

    def __post_init__(self) -> None:
        from hystctl.errors import ConfigError

        try:
            self.conditions  # noqa: B018 - validates the three fractions
        except ValueError as exc:
            raise ConfigError(f"SyntheticSpec.{exc}") from None

        if self.effect not in EFFECTS and injectable(self.effect) is None and \
                not is_compound(self.effect):
            raise ConfigError(f"SyntheticSpec.effect = {self.effect!r}; use one of "
                              f"{', '.join(EFFECTS)} or a registered cause with an inject "
                              "hook")
        if self.noise not in ("white", "ar1"):
            raise ConfigError(f"SyntheticSpec.noise = {self.noise!r}; use white or ar1")
        if not 0 <= self.noise_level < 0.2:
            raise ConfigError("SyntheticSpec.noise_level must be in [0, 0.2)")
        if not 0 <= self.ar_coefficient < 1:
            raise ConfigError("SyntheticSpec.ar_coefficient must be in [0, 1)")
        if not 0 < self.effect_min <= self.effect_max:
            raise ConfigError("SyntheticSpec: need 0 < effect_min <= effect_max")
        for name in ("field_scale", "magnetization_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"SyntheticSpec.{name} = {value!r} must be a positive "
                                  "number, e.g. 0.03 or 30")


@dataclass(frozen=True)
class SyntheticDataset:
    """Generated experiments and the truth behind them."""

    experiments: list[Experiment]
    effect: str
    strength: dict[str, float]
    params: HEMParameters
    spec: SyntheticSpec
    metadata: dict[str, str] = field(default_factory=dict)


def drives(amplitude: float, samples_per_cycle: int, dwell_field: float | None = None
           ) -> list[tuple[str, np.ndarray, np.ndarray, float, str]]:
    """The 7 drive conditions: (name, t [s], H [A/m], frequency [Hz], waveform).

    Five periodic drives (major loops at 1, 4 and 16 Hz, a moderate and a biased
    minor loop at 1 Hz, amplitudes :data:`MINOR_AMPLITUDE` and
    :data:`BIASED_AMPLITUDE` around :data:`BIAS`:; smaller loops, 0.2 and 0.1, were
    tried to probe the low-coercivity end of the density where (9) and (10)
    differ most, but made the base fit land in poor minima) and two dwell
    sequences.  Each dwell file comes from
    negative (positive) saturation, ramps to +-h_d and holds it for 2.5 s, where
    h_d is ``dwell_field`` (default 0.1 ``amplitude``), in the second file 1.3 h_d:
    a hold just past the steep part of the loop is where relays sit near their
    thresholds, so thermally activated creep (5)-(6) shows there and not near
    saturation.
    """
    a = amplitude
    hd = 0.1 * a if dwell_field is None else float(dwell_field)
    out = []

    def periodic(name, f, amp, bias=0.0, cycles=2.0):
        n = int(samples_per_cycle * cycles)
        t = np.arange(n) / (samples_per_cycle * f)
        h = bias * np.minimum(t * f * 4.0, 1.0) + amp * np.sin(2 * np.pi * f * t)
        out.append((name, t, h, f, "sine"))

    periodic("major_1Hz", 1.0, a)
    periodic("major_4Hz", 4.0, a)
    periodic("major_16Hz", 16.0, a)
    periodic("minor_moderate_1Hz", 1.0, MINOR_AMPLITUDE * a)
    periodic("minor_biased_1Hz", 1.0, BIASED_AMPLITUDE * a, bias=BIAS * a, cycles=2.25)
    # ramps of 0.4 s and holds of 2.5 s, sampled every 4 ms (about as fine as 1 Hz loops)
    dt = 4e-3
    for name, level in (("dwell_a", hd), ("dwell_b", 1.3 * hd)):
        seg = [(0.4, -a), (0.4, level), (2.5, level), (0.4, a), (0.4, -level), (2.5, -level)]
        ts, hs = [0.0], [0.0]
        for dur, target in seg:
            n = int(round(dur / dt))
            h0 = hs[-1]
            for k in range(1, n + 1):
                ts.append(ts[-1] + dt)
                hs.append(h0 + (target - h0) * k / n)
        out.append((name, np.array(ts), np.array(hs), 0.0, "dwell"))
    return out


def steepest_field(model: HysteresisModel, amplitude: float) -> float:
    """Field of the steepest point of the ascending major branch [A/m]."""
    h = amplitude * np.concatenate([np.linspace(0, -1, 200), np.linspace(-1, 1, 801)])
    m = model.magnetization(h)[200:]
    chi = np.gradient(m, h[200:])
    return float(abs(h[200:][int(np.argmax(chi))]))


def dwell_creep(trial, clean, conds, skip: int = 3) -> float:
    """RMS over the holds of the within-hold change the effect adds [A/m].

    In each hold (after ``skip`` samples), the difference to the clean response
    with its hold mean removed: the part of a creep a quasi-static model (which
    is constant during a hold) cannot follow.
    """
    parts = []
    for (m1, _), (m0, _), (_, _, h, _, wave) in zip(trial, clean, conds, strict=True):
        if wave != "dwell":
            continue
        held = np.abs(np.diff(h)) == 0
        k = 0
        while k < held.size:
            if held[k]:
                j = k
                while j < held.size and held[j]:
                    j += 1
                d = (m1 - m0)[k + 1 + skip:j + 1]
                if d.size > 5:
                    parts.append(d - d.mean())
                k = j
            else:
                k += 1
    d = np.concatenate(parts) if parts else np.zeros(1)
    return float(np.sqrt(np.mean(d**2)))


def varied_parameters(rng: np.random.Generator, spread: float) -> HEMParameters:
    """The paper's Terfenol-D set with each fitted parameter scaled by exp(N(0, spread))."""
    names = ("coercive_field_mean", "remanence", "reciprocal_slope", "coercive_spread",
             "interaction_spread", "density_scale", "magnetoelastic_coupling")
    return replace(TERFENOL_D, **{
        n: getattr(TERFENOL_D, n) * float(np.exp(spread * rng.standard_normal())) for n in names
    })


def scaled_parameters(params: HEMParameters, field_scale: float,
                      magnetization_scale: float) -> HEMParameters:
    """The same material with every field times ``field_scale`` and M times
    ``magnetization_scale``: M'(H) = magnetization_scale M(H / field_scale).

    In (14) the unnormalized densities (9), (11) integrate to a weight sum that
    grows as field_scale^2, and a relay adds (H + H_I) / eta + M_R.  So the mean
    coercive field scales by f, b and b-bar by f^2, C by 1/f^2, M_R by m and
    eta by f / m (the reversible slope by m / f); zeta by 1/m^2 keeps the strain
    zeta M^2 the same.  A lognormal b of (10) is dimensionless and unchanged.
    """
    f, m = float(field_scale), float(magnetization_scale)
    return replace(
        params,
        coercive_field_mean=params.coercive_field_mean * f,
        coercive_spread=params.coercive_spread * f**2,
        interaction_spread=params.interaction_spread * f**2,
        density_scale=params.density_scale / f**2,
        remanence=params.remanence * m,
        reciprocal_slope=params.reciprocal_slope * f / m,
        magnetoelastic_coupling=params.magnetoelastic_coupling / m**2,
    )


def _effect_model(effect: str, params: HEMParameters, strength: float,
                  q: QuadratureSettings = GENERATOR_QUADRATURE) -> HysteresisModel:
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
    # the same mean coercive field as the (truncated) normal density (9)
    from hystctl.diagnosis.lognormal import coercive_moments, lognormal_for_mean

    mean, _ = coercive_moments(params)
    return replace(params, coercive_density="lognormal", coercive_log_spread=log_spread,
                   coercive_field_mean=lognormal_for_mean(mean, log_spread))


def _thermal_strength(params: HEMParameters, conds, clean, target: float,
                      field_scale: float = 1.0) -> float:
    """kT/V scale whose creep in the holds has RMS ``target`` [A/m] (see :func:`dwell_creep`).

    Creep is not monotonic in kT/V: too cold and no relay crosses its barrier
    within a hold, too hot and every relay is at equilibrium within one sample.
    So a log grid of creep widths 30 A/m - 30 kA/m (times ``field_scale``: the
    barriers (H_c + h)^2 / (2 eta) scale with the fields) is scanned (on the dwell files
    only) and the target is found by bisection on the cold side of the peak; if
    the peak is below the target, the peak is used.
    """
    idx = [k for k, c in enumerate(conds) if c[4] == "dwell"]
    dconds = [conds[k] for k in idx]
    dclean = [clean[k] for k in idx]

    # the search runs on a 64 x 64 grid (4x cheaper; creep within 10 % of 128 x 128)
    q = QuadratureSettings(64, 64, 8, 4.0)
    dclean = simulate(_effect_model(NONE, params, 0.0, q), dconds)

    def creep(x: float) -> float:
        return dwell_creep(simulate(_effect_model("thermal_relaxation", params, x, q),
                                     dconds), dclean, dconds)

    grid = (np.geomspace(30.0 * field_scale, 3.0e4 * field_scale, 13) / 300.0) ** 2
    values = [creep(x) for x in grid]
    peak = int(np.argmax(values))
    if values[peak] <= target:
        return float(grid[peak])
    below = [k for k in range(peak) if values[k] < target]
    if not below:
        return float(grid[0])
    lo, hi = math.log(grid[below[-1]]), math.log(grid[below[-1] + 1])
    for _ in range(7):
        mid = 0.5 * (lo + hi)
        if creep(math.exp(mid)) < target:
            lo = mid
        else:
            hi = mid
    return float(math.exp(0.5 * (lo + hi)))


#: Creep RMS in the holds per unit of ``effect_min..effect_max``, in noise sigmas [1]:
#: the generator's creep peaks near 0.15 sigma (at the kT/V where the holds creep most).
THERMAL_CREEP_SCALE = 0.05

#: Reference strength of each effect (its RMS is then scaled to the target).
REFERENCE_STRENGTH = {
    "rate_dependence": 2e-8,
    "sensor_delay": 2e-4,
    "quartic_magnetostriction": -1.0,  # in units of zeta / M_max^2
    "sensor_offset": 1.0,  # in units of the noise sigma
    "thermal_relaxation": 1.0,
}


def _rms(a, b, channel, project_on=None):
    d = np.concatenate([x[channel] - y[channel] for x, y in zip(a, b, strict=True)])
    if project_on is not None:
        # the part the base model cannot absorb by refitting zeta (orthogonal to M^2)
        x = project_on
        d = d - x * (float(x @ d) / float(x @ x))
    return float(np.sqrt(np.mean(d**2)))


def _scaled_effect(effect: str, params, conds, clean, target: float, sigma_m: float,
                   sigma_s: float, spec: SyntheticSpec, rng: np.random.Generator,
                   strength: dict[str, float]):
    """The truth with a rate, delay, quartic or offset effect whose RMS change is
    ``target`` times the noise; its strength goes into ``strength``."""
    ref = REFERENCE_STRENGTH[effect]
    if effect == "rate_dependence":
        # tau dM/dt is a field: the same loop widening needs tau times H / M scale
        ref = ref * spec.field_scale / spec.magnetization_scale
    channel = 1 if effect == "quartic_magnetostriction" else 0
    sigma = sigma_s if channel else sigma_m
    if effect == "quartic_magnetostriction":
        mmax = float(np.max(np.abs(np.concatenate([c[0] for c in clean]))))
        ref = ref * params.magnetoelastic_coupling / mmax**2
    if effect == "sensor_offset":
        ref = ref * sigma_m * (1 if rng.uniform() < 0.5 else -1)
    s = ref
    for _ in range(4):  # scale the strength until the RMS change hits the target
        trial = simulate(_effect_model(effect, params, s), conds)
        rms = _effect_rms(effect, trial, clean, conds, channel)
        if rms <= 0:
            break
        ratio = target * sigma / rms
        s = s * (ratio**2 if effect == "thermal_relaxation" else ratio)
    truth = simulate(_effect_model(effect, params, s), conds)
    if effect == "quartic_magnetostriction":
        mmax = float(np.max(np.abs(np.concatenate([c[0] for c in clean]))))
        # gamma_2 M^4 / (gamma_1 M^2) at the largest |M| of the data set [1]
        strength["quartic_over_quadratic_at_Mmax"] = (
            s * mmax**2 / params.magnetoelastic_coupling)
    strength[STRENGTH_KEY[effect]] = s
    return truth


def _effect_rms(effect: str, trial, clean, conds, channel: int) -> float:
    """The RMS change of ``trial`` from ``clean`` that :func:`_scaled_effect` scales to its
    target (the creep in a hold for thermal relaxation)."""
    proj = (np.concatenate([c[0] for c in clean]) ** 2
            if effect == "quartic_magnetostriction" else None)
    if effect == "thermal_relaxation":
        # thermal activation also softens every loop, which a refit of the
        # base model largely absorbs; its own signature is creep in a hold,
        # so that is what is scaled to the target
        return dwell_creep(trial, clean, conds)
    return _rms(trial, clean, channel, proj)


def compound_model(strengths: dict[str, float], params: HEMParameters,
                   q: QuadratureSettings = GENERATOR_QUADRATURE) -> HysteresisModel:
    """The generator's model with every effect of ``strengths`` ({cause: strength}, as
    :func:`_effect_model` takes each) at once: the static density, then the dynamics,
    then the strain law, the sensor delay and the sensor offset (as the diagnosis
    stacks them); one effect alone gives :func:`_effect_model`'s model."""
    static = (_lognormal_params(params, strengths["lognormal_coercivity"])
              if "lognormal_coercivity" in strengths else params)
    if "thermal_relaxation" in strengths:
        from hystctl.diagnosis.thermal import synthetic_thermal

        model = synthetic_thermal(static, q, strengths["thermal_relaxation"])
    else:
        model = quasi_static(static, q)
    for name, wrap in (("rate_dependence", RateDependentHEM),
                       ("quartic_magnetostriction", QuarticMagnetostriction),
                       ("sensor_delay", SensorDelay), ("sensor_offset", SensorOffset)):
        if name in strengths:
            model = wrap(model, strengths[name])
    return model


def injectable(effect: str) -> Cause | None:
    """The registered cause named ``effect`` that brings a generator hook, or None."""
    entry = CATALOGUE.get(effect)
    return entry if effect not in EFFECTS and entry is not None and \
        entry.inject is not None else None


def _registered(spec: SyntheticSpec, entry: Cause) -> SyntheticDataset:
    """A registered cause's set: the null set of the spec, recorded with its lab
    conditions, then the cause's ``inject`` hook on each file at its ``truth`` values
    (drawn from the spec's seed): the effect of a sensor or of the data path [SI]."""
    null = generate(replace(spec, effect=NONE))
    rng = np.random.default_rng([spec.seed, 1])
    values = entry.truth(rng, null.experiments) if entry.truth is not None else {}
    return SyntheticDataset([entry.inject(e, values) for e in null.experiments], spec.effect,
                            dict(values), null.params, spec)


def _copy(rng: np.random.Generator) -> np.random.Generator:
    """A generator at the same point of the same stream."""
    twin = np.random.default_rng()
    twin.bit_generator.state = rng.bit_generator.state
    return twin


def _single(effect, params, conds, clean, target, sigma_m, sigma_s, spec, rng, strength):
    """One effect's truth, its strength (as :func:`_effect_model` takes it) and its
    size in noise sigmas; its recorded values go into ``strength``."""
    if effect == "thermal_relaxation":
        # creep in a hold is physically small (kT ln(t / tau) grows slowly): its RMS is
        # drawn as U(effect_min, effect_max) * THERMAL_CREEP_SCALE times the noise
        s = _thermal_strength(params, conds, clean, target * THERMAL_CREEP_SCALE * sigma_m,
                              spec.field_scale)
        strength["strength"] = s
        truth = simulate(_effect_model(effect, params, s), conds)
        strength["creep_rms_over_noise"] = dwell_creep(truth, clean, conds) / sigma_m
        return truth, s, target
    if effect == "lognormal_coercivity":
        b = float(rng.uniform(*LOGNORMAL_SPREAD_RANGE))
        strength["log_spread"] = b
        truth = simulate(_effect_model(effect, params, b), conds)
        # the raw change at the same mean H_c (a refitted normal absorbs nearly all of it)
        return truth, b, _rms(truth, clean, 0) / sigma_m if sigma_m > 0 else 0.0
    truth = _scaled_effect(effect, params, conds, clean, target, sigma_m, sigma_s,
                           spec, rng, strength)
    return truth, strength[STRENGTH_KEY[effect]], target


#: The key of each scaled effect's strength in :attr:`SyntheticDataset.strength`.
STRENGTH_KEY = {"rate_dependence": "time_constant", "sensor_delay": "delay",
                "quartic_magnetostriction": "quartic_coefficient",
                "sensor_offset": "offset", "thermal_relaxation": "strength"}


def generate(spec: SyntheticSpec) -> SyntheticDataset:
    """Generate a data set with ``spec.effect`` hidden (see the module docstring)."""
    entry = injectable(spec.effect)
    if entry is not None:
        return _registered(spec, entry)
    rng = np.random.default_rng(spec.seed)
    params = scaled_parameters(varied_parameters(rng, spec.parameter_spread),
                               spec.field_scale, spec.magnetization_scale)
    amplitude = spec.amplitude * spec.field_scale * float(np.exp(0.05 * rng.standard_normal()))
    base_model = _effect_model(NONE, params, 0.0)
    dwell_field = 1.1 * steepest_field(base_model, amplitude)
    conds = drives(amplitude, spec.samples_per_cycle, dwell_field)
    clean = simulate(base_model, conds)
    m_range = float(np.ptp(np.concatenate([c[0] for c in clean])))
    s_range = float(np.ptp(np.concatenate([c[1] for c in clean])))
    sigma_m, sigma_s = spec.noise_level * m_range, spec.noise_level * s_range
    target = float(rng.uniform(spec.effect_min, spec.effect_max))
    strength: dict[str, float] = {}
    effect = spec.effect
    if effect == NONE:
        truth = clean
    elif is_compound(effect):
        # each effect at its own seeded strength, as the single effect would be (its
        # draws from a copy of the stream at this point), then all of them at once
        values = {}
        for p in parts(effect):
            own: dict[str, float] = {}
            _, values[p], _ = _single(p, params, conds, clean, target, sigma_m, sigma_s,
                                      spec, _copy(rng), own)
            strength.update(own)
        truth = simulate(compound_model(values, params), conds)
    else:
        truth, _, target = _single(effect, params, conds, clean, target, sigma_m, sigma_s,
                                   spec, rng, strength)
    strength["effect_rms_over_noise"] = target
    experiments = []
    lab = conditions_rng(spec.seed)
    ranges = (float(np.ptp(np.concatenate([c[2] for c in conds]))), m_range, s_range)
    for (name, t, h, f, wave), (m, lam) in zip(conds, truth, strict=True):
        m_obs = m + channel_noise(rng, m.size, sigma_m, spec.noise, spec.ar_coefficient)
        s_obs = lam + channel_noise(rng, m.size, sigma_s, spec.noise, spec.ar_coefficient)
        h, m_obs, s_obs = record(h, m_obs, s_obs, spec.conditions, lab, ranges)
        meta = {
            "hystctl-data": "1", "material": spec.material, "experiment": name,
            "frequency_Hz": f"{f:g}", "amplitude_A_per_m": f"{float(np.max(np.abs(h))):.6g}",
            "waveform": wave,
        }
        experiments.append(Experiment(name=name, field=h, magnetization=m_obs, time=t,
                                      strain=s_obs, metadata=meta, source=f"{name}.csv"))
    return SyntheticDataset(experiments, effect, strength, params, spec)
