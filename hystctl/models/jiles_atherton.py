"""The Jiles-Atherton hysteresis model with Bertotti dynamics and creep in holds.

A hysteresis family other than the homogenized energy model (14): the diagnosis's
second, independent data generator (:mod:`hystctl.diagnosis.generators.jiles_atherton`)
makes its data sets with it (Jiles & Atherton, doi:10.1016/0304-8853(86)90066-1).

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from hystctl.models.base import HysteresisModel, time_steps

__all__ = ["JAParameters", "JAState", "JilesAthertonModel", "susceptibility", "trajectory"]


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
