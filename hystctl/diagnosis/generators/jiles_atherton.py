"""A second, independent data generator: Jiles-Atherton hysteresis with Bertotti dynamics.

The diagnosis fits the homogenized energy model (14); data made by that same
model cannot show how it fares on a different hysteresis family.  This module
makes the same 7-file data sets as :mod:`hystctl.diagnosis.synthetic` from a
Jiles-Atherton (JA) model instead (Jiles & Atherton, doi:10.1016/0304-8853(86)90066-1),
with a counterpart of every catalogued cause.

The model
---------
Quasi-static JA in the field H_s that the material sees, effective field
H_e = H_s + alpha M, anhysteretic M_an = M_s L(H_e / a), L(x) = coth x - 1/x, and

    M = (1 - c) M_irr + c M_an,     dM_irr/dH_e = (M_an - M_irr) / (delta k),

delta = sign(dH_s/dt), with dM_irr/dH_e = 0 where (M_an - M_irr) delta < 0 (the
usual fix against negative susceptibility).  Hence
dM/dH_s = X / (1 - alpha X) with X = (1 - c) dM_irr/dH_e + c dM_an/dH_e.

Bertotti's dynamic field (doi:10.1109/20.43994): the applied field is
H = H_s + k_cl dM/dt + k_exc sgn(dM/dt) |dM/dt|^(1/2).  Each sample solves the
implicit step for Delta M: M + Delta M = M_static(H_s -> H - D(Delta M / dt)),
D the dynamic field, by bisection (the left side rises and the right side
falls with Delta M, so the root is unique), with M_static the JA equation
integrated in H_s by fourth-order Runge-Kutta in substeps of at most
min(a, k) / 20.  The dynamic part is thus backward Euler in time (first order;
the test against scipy's solve_ivp checks that order), the static part exact to
the RK4 tolerance.

Creep in holds: while the applied field is held (unchanged to 1e-12 relative:
:func:`~hystctl.diagnosis.synthetic.drives` can step by an ulp), M relaxes toward the
anhysteretic equilibrium M_eq (the fixed point M = M_an(H + alpha M)) as
M - M_eq proportional to (1 + tau / t_0)^(-nu), tau the time since the hold
began: for small nu a drift linear in ln(1 + tau / t_0), as thermal after-effect
is (Street & Woolley, doi:10.1088/0370-1298/62/9/308).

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

import numba
import numpy as np

from hystctl.diagnosis.catalogue import NONE, parts
from hystctl.diagnosis.generators.conditions import conditions_rng, record
from hystctl.diagnosis.generators.spec import ForeignSpec
from hystctl.diagnosis.lag import bertotti_integrals
from hystctl.diagnosis.loops import ar1_noise
from hystctl.diagnosis.synthetic import drives, dwell_creep, steepest_field
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel, time_steps
from hystctl.models.extensions import QuarticMagnetostriction, SensorDelay, SensorOffset


@dataclass(frozen=True)
class JAParameters:
    """One Jiles-Atherton phase with Bertotti dynamics and creep.

    Attributes
    ----------
    saturation : float
        M_s [A/m].
    shape : float
        a of the Langevin anhysteretic [A/m].
    coupling : float
        alpha, the mean-field (interdomain) coupling [1].
    pinning : float
        k, the pinning field [A/m].
    reversibility : float
        c, the reversible fraction [1] (0 <= c < 1).
    classical : float
        k_cl of the classical field k_cl dM/dt [s].
    excess : float
        k_exc of the excess field k_exc sgn(dM/dt)|dM/dt|^(1/2) [(A/m) (A/(m s))^(-1/2)].
    creep_exponent : float
        nu of the relaxation in holds [1].
    creep_time : float
        t_0 of the relaxation in holds [s].
    magnetostriction : float
        gamma_1 of lambda = gamma_1 M^2 [m^2/A^2].
    """

    saturation: float = 1.0e6
    shape: float = 1.0e3
    coupling: float = 1.0e-4
    pinning: float = 1.0e3
    reversibility: float = 0.1
    classical: float = 0.0
    excess: float = 0.0
    creep_exponent: float = 0.0
    creep_time: float = 1.0e-2
    magnetostriction: float = 1.0e-15

    def __post_init__(self) -> None:
        for name in ("saturation", "shape", "pinning", "creep_time", "magnetostriction"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"JAParameters.{name} = {getattr(self, name)!r} must be > 0")
        for name in ("coupling", "classical", "excess", "creep_exponent"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0):
                raise ValueError(f"JAParameters.{name} = {getattr(self, name)!r} must be >= 0")
        if not 0.0 <= self.reversibility < 1.0:
            raise ValueError("JAParameters.reversibility must be in [0, 1)")

    def vector(self) -> np.ndarray:
        return np.array([self.saturation, self.shape, self.coupling, self.pinning,
                         self.reversibility, self.classical, self.excess,
                         self.creep_exponent, self.creep_time])


# -----------------------------------------------------------------------------------
# Compiled kernels
# -----------------------------------------------------------------------------------

@numba.njit(cache=True)
def _langevin(x):
    """L(x) and L'(x), by series where |x| is small (cancellation)."""
    if abs(x) < 1e-4:
        return x / 3.0 - x**3 / 45.0, 1.0 / 3.0 - x * x / 15.0
    if abs(x) > 350.0:
        return math.copysign(1.0, x) - 1.0 / x, 1.0 / (x * x)
    s = math.sinh(x)
    return 1.0 / math.tanh(x) - 1.0 / x, 1.0 / (x * x) - 1.0 / (s * s)


@numba.njit(cache=True)
def susceptibility(m, hs, delta, p):
    """dM/dH_s of the quasi-static JA equation at (M, H_s), direction ``delta`` [1]."""
    ms, a, alpha, k, c = p[0], p[1], p[2], p[3], p[4]
    lang, dlang = _langevin((hs + alpha * m) / a)
    man = ms * lang
    mirr = (m - c * man) / (1.0 - c)
    diff = man - mirr
    dirr = diff / (delta * k) if diff * delta > 0.0 else 0.0
    x = (1.0 - c) * dirr + c * ms * dlang / a
    den = 1.0 - alpha * x
    return x / max(den, 0.05)


@numba.njit(cache=True)
def _static(m, hs0, hs1, p):
    """M after the quasi-static JA equation is integrated from H_s0 to H_s1 (RK4)."""
    span = hs1 - hs0
    if span == 0.0:
        return m
    delta = 1.0 if span > 0.0 else -1.0
    n = int(math.ceil(abs(span) / (min(p[1], p[3]) / 20.0)))
    h = span / n
    x = hs0
    for _ in range(n):
        k1 = susceptibility(m, x, delta, p)
        k2 = susceptibility(m + 0.5 * h * k1, x + 0.5 * h, delta, p)
        k3 = susceptibility(m + 0.5 * h * k2, x + 0.5 * h, delta, p)
        k4 = susceptibility(m + h * k3, x + h, delta, p)
        m += h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
        x += h
    return m


@numba.njit(cache=True)
def _dynamic_field(rate, p):
    """Bertotti's dynamic field k_cl x + k_exc sgn(x)|x|^(1/2) at x = dM/dt [A/m]."""
    return p[5] * rate + p[6] * math.copysign(math.sqrt(abs(rate)), rate)


@numba.njit(cache=True)
def _dynamic_step(m, hs, target, dt, p):
    """(M, H_s) after one sample: the implicit Bertotti step, solved by bisection."""
    f0 = _static(m, hs, target, p) - m
    if f0 == 0.0:
        return m, target
    lo, hi = (0.0, f0) if f0 > 0.0 else (f0, 0.0)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid == lo or mid == hi:
            break
        g = _static(m, hs, target - _dynamic_field(mid / dt, p), p) - m - mid
        if (g > 0.0) == (f0 > 0.0):
            lo, hi = (mid, hi) if f0 > 0.0 else (lo, mid)
        else:
            lo, hi = (lo, mid) if f0 > 0.0 else (mid, hi)
    dm = 0.5 * (lo + hi)
    return m + dm, target - _dynamic_field(dm / dt, p)


@numba.njit(cache=True)
def _equilibrium(h, m, p):
    """The anhysteretic fixed point M = M_an(H + alpha M) near ``m`` [A/m]."""
    for _ in range(200):
        lang, _ = _langevin((h + p[2] * m) / p[1])
        new = p[0] * lang
        if abs(new - m) <= 1e-13 * p[0]:
            return new
        m = new
    return m


@numba.njit(cache=True)
def trajectory(fields, dts, state, p, out):
    """M along ``fields`` [A/m]; ``state`` = [M, H_s, H, time in hold (-1: none)], in place."""
    dynamic = p[5] > 0.0 or p[6] > 0.0
    for k in range(fields.size):
        target = fields[k]
        dt = dts[k]
        m, hs, h_prev, held = state[0], state[1], state[2], state[3]
        if dynamic and dt > 0.0:
            m, hs = _dynamic_step(m, hs, target, dt, p)
        else:
            m, hs = _static(m, hs, target, p), target
        # a hold: the field unchanged to round-off (drives can step by an ulp)
        if p[7] > 0.0 and dt > 0.0 and abs(target - h_prev) <= 1e-12 * (abs(target) + p[1]):
            if held < 0.0:
                held = 0.0
            eq = _equilibrium(target, m, p)
            ratio = (1.0 + (held + dt) / p[8]) / (1.0 + held / p[8])
            m = eq + (m - eq) * ratio ** (-p[7])
            held += dt
        else:
            held = -1.0
        state[0], state[1], state[2], state[3] = m, hs, target, held
        out[k] = m


# -----------------------------------------------------------------------------------
# The model
# -----------------------------------------------------------------------------------

@dataclass
class JAState:
    """Per phase: [M, H_s, last applied H, time in the current hold or -1] [SI]."""

    phases: np.ndarray

    def copy(self) -> JAState:
        return JAState(self.phases.copy())


class JilesAthertonModel(HysteresisModel):
    """Volume fractions of JA phases driven by one applied field; M is their sum.

    Each phase runs its own JA equation, Bertotti field and creep (phases are
    independent, as grains of two kinds in parallel).  Starts demagnetized
    (M = 0 at H = 0) and follows the initial curve to the first field.

    Parameters
    ----------
    phases : sequence of JAParameters
    fractions : sequence of float or None
        Volume fractions [1] (default equal; they need not sum to 1).
    """

    name = "jiles_atherton"

    def __init__(self, phases, fractions=None) -> None:
        self.phases = tuple(phases)
        self.fractions = np.asarray(fractions if fractions is not None else
                                    [1.0 / len(self.phases)] * len(self.phases), dtype=float)
        if self.fractions.shape != (len(self.phases),) or np.any(self.fractions < 0):
            raise ValueError("one non-negative fraction per phase")
        self._p = [np.ascontiguousarray(ph.vector()) for ph in self.phases]
        self._gamma = float(np.sum(self.fractions * [ph.magnetostriction
                                                     for ph in self.phases]))

    def initial_state(self, field: float = 0.0) -> JAState:
        st = JAState(np.array([[0.0, 0.0, 0.0, -1.0] for _ in self.phases]))
        if field != 0.0:
            self.run(np.array([float(field)]), np.zeros(1), st)
        return st

    def run(self, field: np.ndarray, dts: np.ndarray, state: JAState) -> np.ndarray:
        """M [A/m] along ``field`` [A/m] with time steps ``dts`` [s]; advances ``state``."""
        total = np.zeros(field.size)
        out = np.empty(field.size)
        for k, p in enumerate(self._p):
            row = np.ascontiguousarray(state.phases[k])
            trajectory(field, dts, row, p, out)
            state.phases[k] = row
            total += self.fractions[k] * out
        return total

    def step(self, state: JAState, field: float, dt: float = 0.0) -> float:
        return float(self.run(np.array([float(field)]), np.array([float(dt)]), state)[0])

    def magnetization(self, field: np.ndarray, time: np.ndarray | None = None,
                      state: JAState | None = None) -> np.ndarray:
        field = np.ascontiguousarray(field, dtype=float)
        st = self.initial_state(float(field[0])) if state is None else state.copy()
        return self.run(field, time_steps(field.size, time), st)

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """lambda = gamma_1 M^2 [1], gamma_1 the fraction-weighted magnetostriction."""
        return self._gamma * np.asarray(magnetization, dtype=float) ** 2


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


def _noise(rng: np.random.Generator, n: int, sigma: float, kind: str, rho: float) -> np.ndarray:
    """White or stationary AR(1) noise of standard deviation ``sigma``."""
    return ar1_noise(rng, n, sigma, 0.0 if kind == "white" else rho)


def _simulate(model: HysteresisModel, conds) -> list[tuple[np.ndarray, np.ndarray]]:
    out = []
    for _, t, h, _, _ in conds:
        m = model.magnetization(h, t)
        out.append((m, np.asarray(model.strain(m))))
    return out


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
    truth = _simulate(compound_model(effects, params, strength), conds)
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
        truth = _simulate(effect_model(effect, params, s), conds)
        return s, truth, _rms_change("none", truth, clean, conds) / sigma_m
    if effect == "thermal_relaxation":
        return _calibrate_creep(params, clean, conds, target * sigma_m, sigma_m)
    s = _reference(effect, params, clean, conds, rng, sigma_m)
    sigma = sigma_s if effect == "quartic_magnetostriction" else sigma_m
    for _ in range(5):
        truth = _simulate(effect_model(effect, params, s), conds)
        rms = _rms_change(effect, truth, clean, conds)
        if rms <= 0:
            break
        ratio = target * sigma / rms
        if abs(ratio - 1.0) < 0.02:
            break
        s = {key: v * ratio for key, v in s.items()}
    truth = _simulate(effect_model(effect, params, s), conds)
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
        truth = _simulate(effect_model("thermal_relaxation", params, s), conds)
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
    clean = _simulate(base, conds)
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
        m_obs = m + _noise(rng, m.size, sigma_m, spec.noise, spec.ar_coefficient)
        s_obs = lam + _noise(rng, m.size, sigma_s, spec.noise, spec.ar_coefficient)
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
