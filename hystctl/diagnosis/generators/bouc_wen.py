"""A third, independent data generator: Bouc-Wen hysteresis with Bertotti dynamics.

The 7-file data sets of :mod:`hystctl.diagnosis.synthetic` (the model the diagnosis
fits) and :mod:`.jiles_atherton`, made from the Bouc-Wen (BW) law (Bouc 1967; Wen
1976, J. Eng. Mech. Div. 102; review: Ismail, Ikhouane & Rodellar,
doi:10.1007/s11831-009-9031-8) of piezoceramic and magnetostrictive actuators, with a
counterpart of every catalogued cause.  No hysteresis code is shared (no relays, no
Langevin anhysteretic, no irreversible magnetization); only the drives, the creep
measure, the noise and the lab conditions are common.

The model.  BW is a restoring force F = alpha k x + (1 - alpha) k z of a kinematic
variable x, dz = [A - (beta sgn(dx z) + gamma)|z|^n] dx, dissipating for
beta >= |gamma| (Erlicher & Point, C. R. Mecanique 332, 2004).  In a magnet M is the
kinematic variable and H the force (the loss is the loop integral of H dM), so with
m = M / M_s, h = H / h_s and u = (2 / pi) tan(pi m / 2):

    h = alpha u + kappa (1 - alpha) z,   dz = [A - (beta sgn(dm z) + gamma)|z|^n] dm,

the reversible part an anhysteretic M_an = M_s (2 / pi) arctan(pi H / (2 alpha h_s))
that saturates as 1 - 1/H like a real magnet's, kappa = 1 for a main phase.  (Read
the other way round, M = M_s (alpha h + (1 - alpha) z) with z a BW output of h runs
saturating loops clockwise: a negative loss.)  A = beta + gamma keeps |z| <= 1; as u
follows from (h, z), z is the state: dz/dh = w / (alpha + kappa (1 - alpha) w),
w = [A - (beta sgn(dh z) + gamma)|z|^n] dm/du >= 0 (M rises on every branch),
integrated by RK4 in equal field substeps with |dz| <= :data:`SUBSTEP` and |du| <= 0.1.
After a reversal z swings from about +-1 to -+1 while M barely moves (the flat top of
a ferromagnetic loop); the coercive field is about h_s kappa (1 - alpha).

Bertotti's dynamic field (doi:10.1109/20.43994): the material sees
H_e = H - k_cl dM/dt - k_exc sgn(dM/dt)|dM/dt|^(1/2); each sample solves the implicit
(backward Euler) step for Delta M by the Illinois method (the residual falls strictly
in Delta M; H_e stays between the last H_e and H, where the root lies).  Creep in
holds of the true drive (a ``dwell`` file, the field unchanged to
:data:`HOLD_TOLERANCE`): the pinning force relaxes, z -> z_0 / (1 + S ln(1 + tau /
t_0)) after a time tau in the hold, so M creeps toward M_an(H) logarithmically in time
(thermal after-effect; Street & Woolley, doi:10.1088/0370-1298/62/9/308).

Causes, each a hook (:data:`HOOKS`): ``rate_dependence`` -- k_cl and k_exc (a random
mix); ``thermal_relaxation`` -- S; ``lognormal_coercivity`` -- a second, softer phase
(kappa 1/6-1/3, 30-50 % of the volume; softer, so the drive saturates both): a bimodal
coercive spread; ``quartic_magnetostriction`` -- lambda = l_1 M^2 + l_2 M^4;
``sensor_delay`` -- M read at t - tau_d (interpolated); ``sensor_offset`` -- M + offset.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from functools import partial

import numba
import numpy as np

from hystctl.diagnosis.catalogue import NONE, parts
from hystctl.diagnosis.generators.conditions import conditions_rng, record
from hystctl.diagnosis.generators.spec import ForeignSpec
from hystctl.diagnosis.loops import ar1_noise
from hystctl.diagnosis.synthetic import drives, dwell_creep
from hystctl.measurements import Experiment

#: Relative size of a field step that still counts as a hold of the true drive
#: (:func:`~hystctl.diagnosis.synthetic.drives` can step by an ulp within one) [1].
HOLD_TOLERANCE = 1e-12

#: Largest |dz| of one Runge-Kutta substep (entry 12 of the kernels' vector) [1].
SUBSTEP = 2.0e-3


@dataclass(frozen=True)
class BWParameters:
    """One Bouc-Wen phase with Bertotti dynamics and creep (module docstring).

    Attributes
    ----------
    saturation, field_scale : float
        M_s and h_s, the field unit of the normalized law [A/m].
    reversible, pinning : float
        alpha (0 < alpha < 1), the weight of the anhysteretic part, and kappa, that of
        the hysteretic part beside 1 - alpha [1].
    stiffness, beta, gamma, exponent : float
        A, beta, gamma and n of the BW law [1] (beta >= |gamma|, n >= 1).
    classical, excess : float
        k_cl [s] and k_exc [(A/m) (A/(m s))^(-1/2)] of the dynamic field
        k_cl dM/dt + k_exc sgn(dM/dt)|dM/dt|^(1/2).
    creep, creep_time : float
        S [1] and t_0 [s] of the creep z_0 / (1 + S ln(1 + tau / t_0)) in holds.
    magnetostriction : float
        l_1 of lambda = l_1 M^2 [m^2/A^2].
    """

    saturation: float = 1.0e6
    field_scale: float = 1.0e3
    reversible: float = 0.2
    pinning: float = 1.0
    stiffness: float = 4.0
    beta: float = 3.0
    gamma: float = 1.0
    exponent: float = 1.5
    classical: float = 0.0
    excess: float = 0.0
    creep: float = 0.0
    creep_time: float = 0.1
    magnetostriction: float = 1.0e-15

    def __post_init__(self) -> None:
        for f in fields(self):
            value, zero = getattr(self, f.name), f.name in ("classical", "excess", "creep")
            if f.name != "gamma" and not (math.isfinite(value)
                                          and (value > 0 or (zero and value == 0))):
                raise ValueError(f"BWParameters.{f.name} = {value!r} must be "
                                 f"{'>= 0' if zero else '> 0'}")
        if not (self.reversible < 1.0 <= self.exponent and self.beta >= abs(self.gamma)):
            raise ValueError("BWParameters: need reversible < 1 <= exponent, beta >= |gamma|")

    def vector(self, substep: float = SUBSTEP) -> np.ndarray:
        """The kernels' parameter vector: A, beta, gamma, n, alpha, kappa (1 - alpha),
        M_s, h_s, k_cl, k_exc, S, t_0, substep."""
        return np.array([self.stiffness, self.beta, self.gamma, self.exponent,
                         self.reversible, self.pinning * (1.0 - self.reversible),
                         self.saturation, self.field_scale, self.classical, self.excess,
                         self.creep, self.creep_time, substep])


@numba.njit(cache=True)
def slope(z, h, direction, p):
    """dz/dh of the static law at (z, h) with the field moving in ``direction`` [1]."""
    sgn = 1.0 if direction * z >= 0.0 else -1.0
    f = max(p[0] - (p[1] * sgn + p[2]) * abs(z) ** p[3], 0.0)
    x = 0.5 * math.pi * (h - p[5] * z) / p[4]
    w = f / (1.0 + x * x)  # f dm/du, m = (2 / pi) arctan(pi u / 2)
    return w / (p[4] + p[5] * w)


@numba.njit(cache=True)
def _static(z, h0, h1, p):
    """z after the static law is integrated from h0 to h1 (RK4 substeps)."""
    span = h1 - h0
    if span == 0.0:
        return z
    d = 1.0 if span > 0.0 else -1.0
    n = int(math.ceil(abs(span) / min(p[12] * p[5], 0.1 * p[4])))
    step = span / n
    for k in range(n):
        x = h0 + k * step
        k1 = slope(z, x, d, p)
        k2 = slope(z + 0.5 * step * k1, x + 0.5 * step, d, p)
        k3 = slope(z + 0.5 * step * k2, x + 0.5 * step, d, p)
        k4 = slope(z + step * k3, x + step, d, p)
        z += step * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
    return z


@numba.njit(cache=True)
def _moment(z, h, p):
    """M [A/m] at normalized field h and state z."""
    return p[6] * (2.0 / math.pi) * math.atan(0.5 * math.pi * (h - p[5] * z) / p[4])


@numba.njit(cache=True)
def _residual(x, z, h, target, dt, p):
    """(residual, z, h_e) of the implicit step at Delta M = x [A/m]."""
    rate = x / dt
    drag = (p[8] * rate + p[9] * math.copysign(math.sqrt(abs(rate)), rate)) / p[7]
    he = min(max(target - drag, min(h, target)), max(h, target))
    z1 = _static(z, h, he, p)
    return _moment(z1, he, p) - _moment(z, h, p) - x, z1, he


@numba.njit(cache=True)
def _dynamic(z, h, target, dt, p):
    """(z, h_e) after one sample of the Bertotti step, solved by the Illinois method."""
    fa, z1, he = _residual(0.0, z, h, target, dt, p)
    if fa == 0.0:
        return z1, he
    a, b = 0.0, fa
    fb, z1, he = _residual(b, z, h, target, dt, p)
    tol = 1e-13 * p[6]
    for _ in range(200):
        if abs(fb) <= tol or abs(b - a) <= tol or fb == fa:
            break
        c = b - fb * (b - a) / (fb - fa)
        fc, z1, he = _residual(c, z, h, target, dt, p)
        if fc * fb < 0.0:
            a, fa = b, fb
        else:
            fa *= 0.5
        b, fb = c, fc
    return z1, he


@numba.njit(cache=True)
def trajectory(fields, dts, held, state, p, out):
    """M [A/m] along ``fields`` [A/m] into ``out``; ``held`` marks the samples of a hold;
    ``state`` = [h_e / h_s, z, time in the current hold or -1, z at its start], in place."""
    dynamic = p[8] > 0.0 or p[9] > 0.0
    for k in range(fields.size):
        target = fields[k] / p[7]
        h, z, tau, z0 = state[0], state[1], state[2], state[3]
        if dynamic and dts[k] > 0.0:
            z, h = _dynamic(z, h, target, dts[k], p)
        else:
            z, h = _static(z, h, target, p), target
        if held[k] and p[10] > 0.0 and dts[k] > 0.0:
            if tau < 0.0:
                tau, z0 = 0.0, z
            tau += dts[k]
            z = z0 / (1.0 + p[10] * math.log1p(tau / p[11]))
        else:
            tau = -1.0
        state[0], state[1], state[2], state[3] = h, z, tau, z0
        out[k] = _moment(z, h, p)


def magnetization(phases, fractions, field: np.ndarray, time: np.ndarray,
                  held: np.ndarray | None = None, substep: float = SUBSTEP) -> np.ndarray:
    """M [A/m] of volume ``fractions`` of BW ``phases`` along ``field`` [A/m] sampled at
    ``time`` [s], each phase from the demagnetized state (h = z = 0); ``held``: the
    samples of holds, where creep acts (default none)."""
    field = np.ascontiguousarray(field, dtype=float)
    dts = np.concatenate(([0.0], np.diff(np.asarray(time, dtype=float))))
    held = np.zeros(field.size, dtype=bool) if held is None else np.asarray(held, dtype=bool)
    total, out = np.zeros(field.size), np.empty(field.size)
    for frac, ph in zip(fractions, phases, strict=True):
        trajectory(field, dts, held, np.array([0.0, 0.0, -1.0, 0.0]), ph.vector(substep), out)
        total += frac * out
    return total


def _branch(p: BWParameters, top: float) -> tuple[float, float]:
    """(coercive field, field of the steepest point) of the ascending major branch of a
    loop of amplitude ``top``, both in units of h_s [1]."""
    unit = replace(p, saturation=1.0, field_scale=1.0)
    h = np.concatenate([np.linspace(0.0, top, 400), np.linspace(top, -top, 800)[1:],
                        np.linspace(-top, top, 4000)[1:]])
    m = magnetization((unit,), (1.0,), h, np.zeros(h.size))[-3999:]
    h = h[-3999:]
    k = int(np.flatnonzero((m[:-1] < 0) & (m[1:] >= 0))[0])
    hc = h[k] - m[k] * (h[k + 1] - h[k]) / (m[k + 1] - m[k])
    return float(hc), float(abs(h[int(np.argmax(np.gradient(m, h)))]))


@dataclass(frozen=True)
class BWSpec(ForeignSpec):
    """What to generate (:class:`~hystctl.diagnosis.generators.spec.ForeignSpec`); the
    coercive range is the major loop's coercive field [A/m]."""

    coercive_range: tuple[float, float] = (10.0, 5.0e4)
    material: str = "Bouc-Wen (synthetic)"


@dataclass(frozen=True)
class BWDataset:
    """Generated experiments and the truth behind them (as SyntheticDataset).

    Attributes
    ----------
    experiments : list of Experiment
        The 7 files [SI].
    effect : str
        The hidden effect [-].
    strength : dict
        What was hidden and how strongly [SI; ``*_over_noise`` in noise sigmas].
    params : BWParameters
        The (main) phase's parameters, dynamics and creep included [SI].
    amplitude : float
        Major-loop field amplitude [A/m].
    spec : BWSpec
        What was asked for [-].
    coercive_field : float
        The drawn coercive field of the major loop (main phase alone) [A/m].
    metadata : dict
        Free-form notes [-].
    """

    experiments: list[Experiment]
    effect: str
    strength: dict[str, float]
    params: BWParameters
    amplitude: float
    spec: BWSpec
    coercive_field: float = math.nan
    metadata: dict[str, str] = field(default_factory=dict)


def random_material(rng: np.random.Generator, spec: BWSpec
                    ) -> tuple[BWParameters, float, float, float]:
    """A BW phase at a log-uniform material scale: (parameters, amplitude [A/m],
    coercive field [A/m], dwell field [A/m]).

    H_c and M_s are log-uniform in the spec's ranges; alpha = U(0.1, 0.28); n = U(1, 3);
    (beta - gamma) / (beta + gamma) = U(0, 0.9); A = beta + gamma (so |z| <= 1), such
    that z swings from 1 to -0.95 over a change U(0.3, 1) of M / M_s; the amplitude
    takes M to about U(0.85, 0.93) M_s.  h_s then gives the major loop the drawn H_c; the
    dwell field is 1.1 times its steepest point, at most amplitude / 1.5 (so that the
    second hold, 1.3 times it, stays inside the loop).
    """
    def loguniform(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    coercive, ms = loguniform(*spec.coercive_range), loguniform(*spec.saturation_range)
    alpha, n = float(rng.uniform(0.1, 0.28)), float(rng.uniform(1.0, 3.0))
    r, width = float(rng.uniform(0.0, 0.9)), float(rng.uniform(0.3, 1.0))
    top = float(rng.uniform(0.85, 0.93))
    x = np.linspace(0.0, 1.0, 4001)
    swing = float(np.trapezoid(1.0 / (1.0 + r * x**n), x)  # z from 1 to 0, then to -0.95
                  + np.trapezoid(1.0 / (1.0 - (0.95 * x)**n), 0.95 * x))
    a = swing / width
    unit = BWParameters(saturation=1.0, field_scale=1.0, reversible=alpha, stiffness=a,
                        beta=0.5 * a * (1.0 + r), gamma=0.5 * a * (1.0 - r), exponent=n)
    h_top = alpha * (2.0 / math.pi) * math.tan(0.5 * math.pi * top) + (1.0 - alpha)
    hc, steep = _branch(unit, h_top)
    hs = coercive / hc
    params = replace(unit, saturation=ms, field_scale=hs,
                     magnetostriction=float(rng.uniform(1e-5, 1e-3)) / ms**2)
    return params, h_top * hs, coercive, min(1.1 * steep, h_top / 1.5) * hs


@dataclass(frozen=True)
class Context:
    """What the effect hooks work on.

    Attributes
    ----------
    params : BWParameters
        The material's (main) phase [SI].
    conds : list
        The drives, as :func:`~hystctl.diagnosis.synthetic.drives` makes them [SI].
    clean : list of tuple
        Per drive, the clean (M [A/m], strain [1]).
    sigma_m, sigma_s : float
        The noise sigmas of M [A/m] and strain [1].
    target, rng : float, numpy.random.Generator
        The drawn effect size [noise sigmas]; the random stream of the draws [-].
    """

    params: BWParameters
    conds: list
    clean: list
    sigma_m: float = 1.0
    sigma_s: float = 1.0
    target: float = 0.0
    rng: np.random.Generator | None = None


def _channels(ctx: Context, phases, fractions) -> list[tuple[np.ndarray, np.ndarray]]:
    """The hooks' simulation: (M, l_1 M^2) of ``phases`` along every drive; the holds
    are those of the true drive (a dwell file, the field unchanged to HOLD_TOLERANCE)."""
    out = []
    for _, t, h, _, wave in ctx.conds:
        held = np.zeros(h.size, dtype=bool)
        if wave == "dwell":
            held[1:] = np.abs(np.diff(h)) <= HOLD_TOLERANCE * (np.abs(h[1:]) + np.max(np.abs(h)))
        m = magnetization(phases, fractions, h, t, held)
        out.append((m, ctx.params.magnetostriction * m**2))
    return out


def _none(ctx: Context, s: dict) -> list:
    return _channels(ctx, (ctx.params,), (1.0,))


def _rate_dependence(ctx: Context, s: dict) -> list:
    return _channels(ctx, (replace(ctx.params, classical=s["classical"],
                                   excess=s["excess"]),), (1.0,))


def _thermal_relaxation(ctx: Context, s: dict) -> list:
    return _channels(ctx, (replace(ctx.params, creep=s["creep"]),), (1.0,))


def _lognormal_coercivity(ctx: Context, s: dict) -> list:
    soft = replace(ctx.params, pinning=ctx.params.pinning * s["pinning_ratio"])
    f = s["second_fraction"]
    return _channels(ctx, (ctx.params, soft), (1.0 - f, f))


def _quartic_magnetostriction(ctx: Context, s: dict) -> list:
    return [(m, lam + s["quartic_coefficient"] * m**4) for m, lam in ctx.clean]


def _sensor_delay(ctx: Context, s: dict) -> list:
    out = []
    for (_, t, _, _, _), (m, _) in zip(ctx.conds, ctx.clean, strict=True):
        late = np.interp(t - s["delay"], t, m, left=m[0])  # the sensor reads M(t - tau_d)
        out.append((late, ctx.params.magnetostriction * late**2))
    return out


def _sensor_offset(ctx: Context, s: dict) -> list:
    return [(m + s["offset"], lam) for m, lam in ctx.clean]  # strain follows the true M


def _rate_start(ctx: Context) -> dict:
    rate = max(float(np.max(np.abs(np.diff(m) / np.diff(t))))
               for (m, _), (_, t, _, f, _) in zip(ctx.clean, ctx.conds, strict=True) if f > 0)
    mix = float(ctx.rng.uniform(0.0, 1.0))
    hc = ctx.params.field_scale * ctx.params.pinning * (1.0 - ctx.params.reversible)  # ~H_c
    return {"classical": mix * 0.1 * hc / rate, "excess": (1.0 - mix) * 0.1 * hc / math.sqrt(rate)}


def _change(ctx: Context, truth: list, channel: int = 0) -> float:
    d = np.concatenate([a[channel] - b[channel] for a, b in zip(truth, ctx.clean, strict=True)])
    if channel:  # the strain change l_1 cannot absorb: orthogonal to M^2
        x = np.concatenate([c[0] for c in ctx.clean]) ** 2
        d = d - x * (float(x @ d) / float(x @ x))
    return float(np.sqrt(np.mean(d**2))) / (ctx.sigma_s if channel else ctx.sigma_m)


def _creep_size(ctx: Context, truth: list) -> float:
    return dwell_creep(truth, ctx.clean, ctx.conds) / ctx.sigma_m


def _scaled(hook: Hook, ctx: Context, rounds: int = 6) -> tuple[dict, list, float]:
    """The starting strength scaled until the size is the target (within 1 %); with
    ``rounds=0`` the strength as drawn."""
    s = hook.start(ctx)
    for _ in range(rounds):
        truth = hook.truth(ctx, s)
        size = hook.size(ctx, truth)
        if size <= 0 or abs(ctx.target / size - 1.0) < 0.01:
            return s, truth, size
        s = {key: v * ctx.target / size for key, v in s.items()}
    truth = hook.truth(ctx, s)
    return s, truth, hook.size(ctx, truth)


def _searched(hook: Hook, ctx: Context) -> tuple[dict, list, float]:
    """The creep S whose in-hold creep is the target, found as the JA generator finds nu:
    the creep is not monotonic in S (a large S relaxes z in a hold's first samples), so S
    is scanned on a log grid 1e-5 - 1e2 (on the dwell files, the only ones with holds)
    and bisected on the rising side of the peak (the peak itself where it falls short)."""
    keep = [k for k, c in enumerate(ctx.conds) if c[4] == "dwell"]
    dwell = replace(ctx, conds=[ctx.conds[k] for k in keep], clean=[ctx.clean[k] for k in keep])

    def creep(log_s: float) -> float:
        return hook.size(dwell, hook.truth(dwell, {"creep": math.exp(log_s)}))

    grid = np.linspace(math.log(1e-5), math.log(1e2), 12)
    values = [creep(x) for x in grid]
    peak = int(np.argmax(values))
    below = [k for k in range(peak) if values[k] < ctx.target]
    if values[peak] <= ctx.target or not below:
        best = float(grid[peak] if values[peak] <= ctx.target else grid[0])
    else:
        lo, hi = float(grid[below[-1]]), float(grid[below[-1] + 1])
        for _ in range(10):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if creep(mid) < ctx.target else (lo, mid)
        best = 0.5 * (lo + hi)
    s = {"creep": math.exp(best)}
    truth = hook.truth(ctx, s)
    return s, truth, hook.size(ctx, truth)


@dataclass(frozen=True)
class Hook:
    """One effect of this generator.

    Attributes
    ----------
    truth, start, size, calibrate : callable
        (context, strength) -> the true (M [A/m], strain [1]) of every file; context ->
        the drawn or starting strength [SI]; (context, truth) -> the RMS change on the
        effect's channel [noise sigmas]; (hook, context) -> (strength, truth, size).
    """

    truth: Callable[[Context, dict], list]
    start: Callable[[Context], dict]
    size: Callable[[Context, list], float]
    calibrate: Callable[[Hook, Context], tuple[dict, list, float]]


_drawn = partial(_scaled, rounds=0)

#: Every effect's hook, by name.
HOOKS: dict[str, Hook] = {
    NONE: Hook(_none, lambda ctx: {}, _change, _drawn),
    "rate_dependence": Hook(_rate_dependence, _rate_start, _change, _scaled),
    "thermal_relaxation": Hook(_thermal_relaxation, lambda ctx: {}, _creep_size, _searched),
    "lognormal_coercivity": Hook(_lognormal_coercivity, lambda ctx: {
        "pinning_ratio": float(ctx.rng.uniform(1.0 / 6.0, 1.0 / 3.0)),
        "second_fraction": float(ctx.rng.uniform(0.3, 0.5))}, _change, _drawn),
    "quartic_magnetostriction": Hook(_quartic_magnetostriction, lambda ctx: {
        "quartic_coefficient": -ctx.params.magnetostriction
        / max(float(np.max(np.abs(m))) for m, _ in ctx.clean) ** 2},
        partial(_change, channel=1), _scaled),
    "sensor_delay": Hook(_sensor_delay, lambda ctx: {
        "delay": 2.0e-3 / max(c[3] for c in ctx.conds)}, _change, _scaled),
    "sensor_offset": Hook(_sensor_offset, lambda ctx: {
        "offset": ctx.sigma_m * (1.0 if ctx.rng.uniform() < 0.5 else -1.0)}, _change, _scaled),
}


#: The effects that change the record after the phases (in this order).
RECORD_EFFECTS = ("sensor_delay", "quartic_magnetostriction", "sensor_offset")


def compound_truth(ctx: Context, effects, s: dict) -> list:
    """The truth with every one of ``effects`` at ``s`` at once: the phases with their
    dynamics, creep and second phase, then the sensor delay, the strain law and the
    sensor offset on that record."""
    names = {f.name for f in fields(BWParameters)}
    main = replace(ctx.params, **{k: v for k, v in s.items() if k in names})
    phases, fractions = (main,), (1.0,)
    if "lognormal_coercivity" in effects:
        f = s["second_fraction"]
        phases = (main, replace(main, pinning=main.pinning * s["pinning_ratio"]))
        fractions = (1.0 - f, f)
    truth = _channels(replace(ctx, params=main), phases, fractions)
    for effect in RECORD_EFFECTS:
        if effect in effects:
            truth = HOOKS[effect].truth(replace(ctx, clean=truth), s)
    return truth


def compound(ctx: Context, effects) -> tuple[dict, list, float]:
    """Every one of ``effects`` at its own seeded strength, as the single effect would be
    (its draws from a copy of the stream), then all of them at once; the size is the
    drawn target."""
    strength: dict[str, float] = {}
    for effect in effects:
        twin = np.random.default_rng()
        twin.bit_generator.state = ctx.rng.bit_generator.state
        hook = HOOKS[effect]
        strength.update(hook.calibrate(hook, replace(ctx, rng=twin))[0])
    return strength, compound_truth(ctx, effects, strength), ctx.target


def context(params: BWParameters, conds) -> Context:
    """The hooks' context of ``params`` driven by ``conds`` (as :func:`drives` makes),
    with the clean response; the noise sigmas and the target are left at 1 and 0."""
    base = Context(params, list(conds), [])
    return replace(base, clean=_none(base, {}))


def generate(spec: BWSpec) -> BWDataset:
    """A 7-file BW data set with ``spec.effect`` hidden (module docstring)."""
    rng = np.random.default_rng(spec.seed)
    params, amplitude, coercive, dwell = random_material(rng, spec)
    conds = drives(amplitude, spec.samples_per_cycle, dwell)
    ctx = context(params, conds)
    m_range = float(np.ptp(np.concatenate([c[0] for c in ctx.clean])))
    s_range = float(np.ptp(np.concatenate([c[1] for c in ctx.clean])))
    sigma_m, sigma_s = spec.noise_level * m_range, spec.noise_level * s_range
    target = float(rng.uniform(spec.effect_min, spec.effect_max))
    ctx = replace(ctx, sigma_m=max(sigma_m, 1e-300), sigma_s=max(sigma_s, 1e-300),
                  target=target, rng=rng)
    strength: dict[str, float] = {}
    truth = ctx.clean
    if "+" in spec.effect:
        strength, truth, size = compound(ctx, parts(spec.effect))
        strength = {**strength, "effect_rms_over_noise": size, "target_over_noise": target}
    elif spec.effect != NONE:
        hook = HOOKS[spec.effect]
        strength, truth, size = hook.calibrate(hook, ctx)
        strength = {**strength, "effect_rms_over_noise": size, "target_over_noise": target}
    experiments = []
    lab = conditions_rng(spec.seed)
    ranges = (float(np.ptp(np.concatenate([c[2] for c in conds]))), m_range, s_range)
    rho = 0.0 if spec.noise == "white" else spec.ar_coefficient
    for (name, t, h, f, wave), (m, lam) in zip(conds, truth, strict=True):
        meta = {"hystctl-data": "1", "material": spec.material, "experiment": name,
                "frequency_Hz": f"{f:g}", "amplitude_A_per_m": f"{float(np.max(np.abs(h))):.6g}",
                "waveform": wave, "generator": "bouc-wen"}
        m_obs = m + ar1_noise(rng, m.size, sigma_m, rho)
        s_obs = lam + ar1_noise(rng, m.size, sigma_s, rho)
        h, m_obs, s_obs = record(h, m_obs, s_obs, spec.conditions, lab, ranges)
        experiments.append(Experiment(name=name, field=h, time=t, metadata=meta,
                                      source=f"{name}.csv", magnetization=m_obs,
                                      strain=s_obs))
    truth_params = replace(params, **{k: v for k, v in strength.items()
                                      if k in {f.name for f in fields(BWParameters)}})
    return BWDataset(experiments, spec.effect, strength, truth_params, amplitude, spec,
                     coercive)


def spec_from_synthetic(spec) -> BWSpec:
    """The BW spec with a SyntheticSpec's effect, seed, noise, effect range, samples per
    cycle and lab conditions (its material fields have no BW meaning: the material
    scale is drawn from BWSpec's ranges)."""
    return BWSpec(effect=spec.effect, seed=spec.seed, noise=spec.noise,
                  noise_level=spec.noise_level, ar_coefficient=spec.ar_coefficient,
                  effect_min=spec.effect_min, effect_max=spec.effect_max,
                  samples_per_cycle=spec.samples_per_cycle, conditions=spec.conditions)
