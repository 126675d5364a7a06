"""Model extensions that diagnosis nominates, each a :class:`HysteresisModel`.

Every extension wraps or configures a base model; none is a fork of the
homogenized energy model (14).  Each has one strength parameter and reduces to
its base when that strength is zero (or, for the lognormal density, in the
small-spread limit):

=============================  ===============================================  ==============
name                           physics                                          strength
=============================  ===============================================  ==============
``rate_dependence``            effective field H - tau dM/dt (eddy currents,    tau [s]
                               dynamic loss); the loop widens with frequency
``excess_loss``                H - g sgn(dM/dt)|dM/dt|^(1/2) (excess loss)       g (see class)
``dynamic_loss``               both dynamic terms together                      tau and g
``sensor_delay``               the observed output lags the true one by tau_d   tau_d [s]
``quartic_magnetostriction``   lambda = gamma_1 M^2 + gamma_2 M^4                gamma_2 [m^4/A^4]
``lognormal_coercivity``       coercive density (10) instead of (9)             b of (10) [1]
``thermal_relaxation``         thermally activated kernel (5)-(6)               see ThermalHEM
``sensor_offset``              constant offset of the magnetization sensor       offset [A/m]
=============================  ===============================================  ==============

The relay sweep
---------------
:func:`relay_sweep` advances the relay population of (14) along a whole field
history in one compiled loop.  With ``time_constant`` tau > 0 or
``excess_coefficient`` g > 0 it solves, at each sample, the implicit
effective-field equation (x_k = (M(h_k) - M_{k-1}) / dt_k)

    h_k = H_k - tau x_k - g sgn(x_k) |x_k|^(1/2),

exactly: M(h) is affine between relay switching thresholds (see
:mod:`hystctl.models.hem`), so the root is found by walking the thresholds the
step crosses in order and solving one linear (g = 0) or quadratic-in-|x|^(1/2)
equation per segment.  Where the
root falls on a jump the relay switches and h stays at its threshold (error at
most one relay's jump).  With tau = 0 it is the quasi-static step of (8).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace
from typing import Any

import numba
import numpy as np

from hystctl.errors import ConfigError
from hystctl.models.base import HysteresisModel, time_steps
from hystctl.models.hem import HomogenizedEnergyModel, RelayState
from hystctl.models.parameters import HEMParameters, QuadratureSettings
from hystctl.models.relay_kernels.dynamic import (
    dynamic_advance,
    dynamic_residual,
    dynamic_segment_root,
)

__all__ = [
    "EXTENSIONS",
    "DynamicLoss",
    "DynamicLossHEM",
    "ExcessLossHEM",
    "QuarticMagnetostriction",
    "RateDependentHEM",
    "SensorDelay",
    "SensorOffset",
    "lognormal_coercivity",
    "quasi_static",
    "relay_sweep",
    "thermal_relaxation",
]


# Exempt from the size rules (C901, PLR0915): one compiled loop over the samples, whose
# bracket and secant steps update the relay orientations in place; split into helpers,
# that state and the bracket would pass through every call of the hot loop.  Checked
# against the quasi-static model at zero coefficients and against the step-by-step
# path (tests/test_dynamic_loss.py).
@numba.njit(cache=True, nogil=True)
def _sweep_kernel(field, dts, up, down, weights, orient, slope, offset, jump,  # noqa: C901, PLR0915
                  tau, g, h0):
    """Compiled relay sweep; ``orient`` is advanced in place.  Returns (M, h_last).

    Invariant (from (8)): after a step to effective field h every relay with
    up threshold <= h is up and every relay with down threshold >= h is down, so
    a step from h_prev to h can only switch relays whose threshold lies between
    them.  Thresholds are sorted once; each step visits only that range.  The
    dynamic field D(x) = tau x + g sgn(x)|x|^(1/2) of x = dM/dt is increasing in
    x, so the root of each segment is unique (:func:`_segment_root`).
    """
    n = field.size
    nr = up.size
    out = np.empty(n)
    iu = np.argsort(up)
    idn = np.argsort(down)
    ups = up[iu]
    dns = down[idn]
    s = 0.0
    for r in range(nr):
        s += weights[r] * orient[r]
    h_prev = h0
    m_prev = slope * h_prev + offset + jump * s
    for k in range(n):
        target = field[k]
        dt = dts[k]
        dyn = dt > 0.0 and (tau > 0.0 or g > 0.0)
        a = tau / dt if (tau > 0.0 and dt > 0.0) else 0.0
        if target >= h_prev:
            lo = np.searchsorted(ups, h_prev, side="left")
            hi = np.searchsorted(ups, target, side="right")
            h = target
            found = False
            for c in range(lo, hi):
                r = iu[c]
                if orient[r] > 0.0:
                    continue
                thr = ups[c]
                if dyn:
                    hs = dynamic_segment_root(target, offset + jump * s, m_prev, slope, dt, a,
                                              tau, g)
                    if hs < thr:
                        h = hs
                        found = True
                        break
                orient[r] = 1.0
                s += 2.0 * weights[r]
                if dyn:
                    if dynamic_residual(thr, target, offset, jump * s, m_prev, slope,
                                         dt, a, tau, g) >= 0.0:
                        h = thr  # the root sits on this relay's jump
                        found = True
                        break
            if dyn and not found:
                h = dynamic_segment_root(target, offset + jump * s, m_prev, slope, dt, a, tau, g)
        else:
            lo = np.searchsorted(dns, target, side="left")
            hi = np.searchsorted(dns, h_prev, side="right")
            h = target
            found = False
            for c in range(hi - 1, lo - 1, -1):
                r = idn[c]
                if orient[r] < 0.0:
                    continue
                thr = dns[c]
                if dyn:
                    hs = dynamic_segment_root(target, offset + jump * s, m_prev, slope, dt, a,
                                              tau, g)
                    if hs > thr:
                        h = hs
                        found = True
                        break
                orient[r] = -1.0
                s -= 2.0 * weights[r]
                if dyn:
                    if dynamic_residual(thr, target, offset, jump * s, m_prev, slope,
                                         dt, a, tau, g) <= 0.0:
                        h = thr
                        found = True
                        break
            if dyn and not found:
                h = dynamic_segment_root(target, offset + jump * s, m_prev, slope, dt, a, tau, g)
        m = slope * h + offset + jump * s
        out[k] = m
        h_prev = h
        m_prev = m
    return out, h_prev


def relay_sweep(
    model: HomogenizedEnergyModel,
    field: np.ndarray,
    time: np.ndarray | None = None,
    state: RelayState | None = None,
    time_constant: float = 0.0,
    excess_coefficient: float = 0.0,
) -> tuple[np.ndarray, RelayState]:
    """M [A/m] of (14) along ``field`` [A/m], optionally with a dynamic effective field.

    H_eff = H - tau dM/dt - g sgn(dM/dt) |dM/dt|^(1/2) (classical and excess loss).

    Parameters
    ----------
    model : HomogenizedEnergyModel
        Base model; its thresholds, weights, slope, offset and jump scale are used.
    field : ndarray
        Applied field history [A/m].
    time : ndarray or None
        Sample times [s]; None means quasi-static (dt = 0, no rate effect).
    state : RelayState or None
        Starting state (copied); default ``model.initial_state(field[0])``.  Its
        ``field`` is taken as the previous effective field.
    time_constant : float
        tau of H - tau dM/dt [s]; 0 gives the quasi-static model (8).
    excess_coefficient : float
        g of the excess term [A^(1/2) s^(1/2) m^(-1/2)], i.e. [(A/m) / (A/(m s))^(1/2)].

    Returns
    -------
    magnetization : ndarray
        M at each sample [A/m].
    state : RelayState
        State after the last sample (``field`` holds the last effective field).
    """
    field = np.ascontiguousarray(field, dtype=float)
    st = model.initial_state(float(field[0])) if state is None else state.copy()
    dts = time_steps(field.size, time)
    orient = np.ascontiguousarray(st.orientation, dtype=float)
    m, h_last = _sweep_kernel(
        field, dts, model.relays.up, model.relays.down, model.relays.weights, orient,
        float(model.slope), float(model.offset), float(model.jump_scale),
        float(time_constant), float(excess_coefficient), float(st.field),
    )
    out = RelayState(orient, float(h_last))
    out.invalidate()
    return m, out


class _Wrapper(HysteresisModel):
    """Shared plumbing: delegate the state, the response, strain and parameters to the
    wrapped model; an extension overrides what it changes."""

    inner: HysteresisModel

    def initial_state(self, field: float = 0.0) -> Any:
        return self.inner.initial_state(field)

    def step(self, state: Any, field: float, dt: float = 0.0) -> float:
        return self.inner.step(state, field, dt)

    def magnetization(
        self, field: np.ndarray, time: np.ndarray | None = None, state: Any | None = None
    ) -> np.ndarray:
        return self.inner.magnetization(field, time, state)

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        return self.inner.strain(magnetization)

    def parameters_dict(self) -> dict[str, Any]:
        return {"inner": self.inner.parameters_dict(), **self.extension_parameters()}

    def extension_parameters(self) -> dict[str, float]:
        return {}

    @property
    def params(self) -> HEMParameters:
        """Material parameters of the innermost base model."""
        return self.inner.params  # type: ignore[attr-defined]


@dataclass
class RateState:
    """State of :class:`RateDependentHEM`: relays, last effective field and last M."""

    relay: RelayState
    magnetization: float

    def copy(self) -> RateState:
        return RateState(self.relay.copy(), float(self.magnetization))


def _nonnegative(name: str, value: float, unit: str) -> float:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} = {value!r} must be finite and >= 0 [{unit}]")
    return float(value)


class DynamicLossHEM(_Wrapper):
    """HEM with Bertotti's dynamic field: the relays see H - H_cl - H_exc.

    H_cl = tau dM/dt is the classical (eddy-current) field and
    H_exc = g sgn(dM/dt) |dM/dt|^(1/2) the excess (domain-wall) field
    (Bertotti, doi:10.1109/20.43994).  Along one field path at frequency f,
    dM/dt scales with f, so to first order the energy per cycle grows as
    W_hyst + W_cl f + W_exc f^(1/2), with W_cl = mu0 tau oint (dM/dphi)^2 dphi
    and W_exc = mu0 g oint |dM/dphi|^(3/2) dphi over the cycle phase phi in [0, 1].
    Both zero is the base model.  :class:`RateDependentHEM` (classical only)
    and :class:`ExcessLossHEM` (excess only) are the one-term members.

    Parameters
    ----------
    base : HomogenizedEnergyModel
        The quasi-static model whose relays are driven by H_eff.
    time_constant : float
        tau [s] (>= 0).
    excess_coefficient : float
        g [(A/m) (A/(m s))^(-1/2)] (>= 0).
    """

    name = "dynamic_loss"

    def __init__(self, base: HomogenizedEnergyModel, time_constant: float = 0.0,
                 excess_coefficient: float = 0.0) -> None:
        self.inner = base
        self.time_constant = _nonnegative("time_constant", time_constant, "s")
        self.excess_coefficient = _nonnegative("excess_coefficient", excess_coefficient,
                                               "(A/m) (A/(m s))^(-1/2)")

    def initial_state(self, field: float = 0.0) -> RateState:
        relay = self.inner.initial_state(field)
        return RateState(relay, float(self.inner.output(relay)))

    def step(self, state: RateState, field: float, dt: float = 0.0) -> float:
        return self._one(state, field, dt)[0]

    def _one(self, state: RateState, field: float, dt: float) -> tuple[float, RelayState]:
        # One compiled step (relay_kernels.dynamic_advance): the same root as the relay
        # sweep, visiting only the thresholds between the last effective field and H.
        inner, relay = self.inner, state.relay
        h, m = dynamic_advance(
            *inner.relays.kernel_args, relay.orientation, relay.cache, float(relay.field),
            float(state.magnetization), float(inner.slope), float(inner.offset),
            float(inner.jump_scale), float(field), float(dt), self.time_constant,
            self.excess_coefficient,
        )
        relay.field = float(h)
        state.magnetization = float(m)
        return float(m), relay

    def magnetization(
        self, field: np.ndarray, time: np.ndarray | None = None, state: Any | None = None
    ) -> np.ndarray:
        relay = None if state is None else state.relay
        m, _ = relay_sweep(self.inner, field, time, relay, self.time_constant,
                           self.excess_coefficient)
        return m

    def extension_parameters(self) -> dict[str, float]:
        return {"time_constant": self.time_constant,
                "excess_coefficient": self.excess_coefficient}


@dataclass(frozen=True)
class DynamicLoss:
    """Bertotti's dynamic field of a rod (config sections ``dynamic_loss`` and
    ``inverse_dynamic_loss``): the strengths of :class:`DynamicLossHEM`.

    Both zero (the default) is the quasi-static model of the paper.  A
    ``hystctl diagnose`` result whose cause is ``rate_dependence`` gives them
    (``material: {from: ...}`` or ``--model``).

    Attributes
    ----------
    time_constant : float
        tau of the classical field H_cl = tau dM/dt (eddy currents) [s].
    excess_coefficient : float
        g of the excess field H_exc = g sgn(dM/dt) |dM/dt|^(1/2) (domain walls)
        [(A/m) (A/(m s))^(-1/2)].
    """

    time_constant: float = 0.0
    excess_coefficient: float = 0.0

    def __post_init__(self) -> None:
        for name in ("time_constant", "excess_coefficient"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ConfigError(f"dynamic_loss.{name} = {value!r} must be a finite number "
                                  ">= 0 (0: no dynamic field), e.g. 3e-5")

    @property
    def active(self) -> bool:
        """Does the rod have a dynamic field at all? [-]"""
        return self.time_constant > 0.0 or self.excess_coefficient > 0.0

    def wrap(self, base: HomogenizedEnergyModel) -> HysteresisModel:
        """``base`` inside this dynamic field (``base`` itself when both are zero)."""
        return (DynamicLossHEM(base, self.time_constant, self.excess_coefficient)
                if self.active else base)


class RateDependentHEM(DynamicLossHEM):
    """Rate-dependent HEM: the relays see H_eff = H - tau dM/dt (classical dynamic loss).

    A lumped eddy-current / dynamic-loss model: the field that drives the
    relay population lags the applied one in proportion to the magnetization
    rate, so the loop widens with drive frequency (to first order the loop is
    shifted in field by tau chi^2 dH/dt, chi = dM/dH, and its area grows as
    W_cl f).  tau = 0 is the base model.

    Parameters
    ----------
    base : HomogenizedEnergyModel
        The quasi-static model whose relays are driven by H_eff.
    time_constant : float
        tau [s] (>= 0).
    """

    name = "rate_dependence"

    def __init__(self, base: HomogenizedEnergyModel, time_constant: float) -> None:
        super().__init__(base, time_constant, 0.0)

    def extension_parameters(self) -> dict[str, float]:
        return {"time_constant": self.time_constant}


class ExcessLossHEM(DynamicLossHEM):
    """HEM with the excess-loss field only: H_eff = H - g sgn(dM/dt) |dM/dt|^(1/2).

    The loop area grows as W_exc f^(1/2) (see :class:`DynamicLossHEM`).  g = 0
    is the base model.

    Parameters
    ----------
    base : HomogenizedEnergyModel
    excess_coefficient : float
        g [(A/m) (A/(m s))^(-1/2)] (>= 0).
    """

    name = "excess_loss"

    def __init__(self, base: HomogenizedEnergyModel, excess_coefficient: float) -> None:
        super().__init__(base, 0.0, excess_coefficient)

    def extension_parameters(self) -> dict[str, float]:
        return {"excess_coefficient": self.excess_coefficient}


@dataclass
class DelayState:
    """State of :class:`SensorDelay`: inner state, clock and recent (t, M) history."""

    inner: Any
    time: float
    history: deque

    def copy(self) -> DelayState:
        return DelayState(self.inner.copy(), float(self.time), deque(self.history))


class SensorDelay(_Wrapper):
    """Measurement lag: the sensor reports M(t - tau_d) (and strain lambda(M(t - tau_d))).

    The delay is a pure time shift, the same at every drive frequency and the
    same for magnetization and strain; before the first sample the output holds
    its initial value.  tau_d = 0 is the wrapped model.

    Parameters
    ----------
    inner : HysteresisModel
        The model of the true response.
    delay : float
        tau_d [s] (>= 0).
    """

    name = "sensor_delay"

    def __init__(self, inner: HysteresisModel, delay: float) -> None:
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"delay = {delay!r} must be finite and >= 0 [s]")
        self.inner = inner
        self.delay = float(delay)

    def initial_state(self, field: float = 0.0) -> DelayState:
        st = self.inner.initial_state(field)
        m0 = self.inner.magnetization(np.array([float(field)]), None, st)[0]
        return DelayState(st, 0.0, deque([(0.0, float(m0))]))

    def step(self, state: DelayState, field: float, dt: float = 0.0) -> float:
        m = self.inner.step(state.inner, field, dt)
        state.time += dt
        state.history.append((state.time, float(m)))
        t_obs = state.time - self.delay
        while len(state.history) > 2 and state.history[1][0] <= t_obs:
            state.history.popleft()
        ts = np.array([h[0] for h in state.history])
        ms = np.array([h[1] for h in state.history])
        return float(np.interp(t_obs, ts, ms))

    def magnetization(
        self, field: np.ndarray, time: np.ndarray | None = None, state: Any | None = None
    ) -> np.ndarray:
        inner_state = None if state is None else state.inner
        m = self.inner.magnetization(field, time, inner_state)
        if time is None or self.delay == 0.0:
            return m
        time = np.asarray(time, dtype=float)
        return np.interp(time - self.delay, time, m)

    def extension_parameters(self) -> dict[str, float]:
        return {"delay": self.delay}


class QuarticMagnetostriction(_Wrapper):
    """lambda = gamma_1 M^2 + gamma_2 M^4, with gamma_1 the base model's zeta.

    The magnetization is the wrapped model's; only the strain changes, which is
    why this cause shows in strain against M and nowhere in the M-H loop.

    Parameters
    ----------
    inner : HysteresisModel
        Model with a quadratic strain gamma_1 M^2 (e.g. the HEM).
    quartic_coefficient : float
        gamma_2 [m^4/A^4] (any sign; 0 gives the wrapped model).
    """

    name = "quartic_magnetostriction"

    def __init__(self, inner: HysteresisModel, quartic_coefficient: float) -> None:
        if not math.isfinite(quartic_coefficient):
            raise ValueError("quartic_coefficient must be finite [m^4/A^4]")
        self.inner = inner
        self.quartic_coefficient = float(quartic_coefficient)

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        m = np.asarray(magnetization, dtype=float)
        return self.inner.strain(m) + self.quartic_coefficient * m**4

    def extension_parameters(self) -> dict[str, float]:
        return {"quartic_coefficient": self.quartic_coefficient}


class SensorOffset(_Wrapper):
    """A constant offset of the magnetization sensor: M_obs = M + offset.

    Parameters
    ----------
    inner : HysteresisModel
        The model of the true response.
    offset : float
        Offset [A/m] (any sign; 0 gives the wrapped model).
    """

    name = "sensor_offset"

    def __init__(self, inner: HysteresisModel, offset: float) -> None:
        if not math.isfinite(offset):
            raise ValueError("offset must be finite [A/m]")
        self.inner = inner
        self.offset = float(offset)

    def step(self, state: Any, field: float, dt: float = 0.0) -> float:
        return self.inner.step(state, field, dt) + self.offset

    def magnetization(
        self, field: np.ndarray, time: np.ndarray | None = None, state: Any | None = None
    ) -> np.ndarray:
        return self.inner.magnetization(field, time, state) + self.offset

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        # strain follows the true magnetization, not the offset reading
        return self.inner.strain(np.asarray(magnetization, dtype=float) - self.offset)

    def extension_parameters(self) -> dict[str, float]:
        return {"offset": self.offset}


def quasi_static(
    params: HEMParameters, quadrature: QuadratureSettings | None = None
) -> HomogenizedEnergyModel:
    """The quasi-static base model (14) (the compiled :class:`HomogenizedEnergyModel`)."""
    return HomogenizedEnergyModel(params, quadrature)


def lognormal_coercivity(
    params: HEMParameters, quadrature: QuadratureSettings | None, log_spread: float
) -> HomogenizedEnergyModel:
    """The base model with the lognormal coercive density (10), b = ``log_spread`` [1].

    In the small-spread limit (10) tends to a normal density (9) with the same
    mean and coercive_spread = 4 mean^2 log_spread^2, i.e. to the base model.
    """
    return quasi_static(
        replace(params, coercive_density="lognormal", coercive_log_spread=float(log_spread)),
        quadrature,
    )


def thermal_relaxation(
    params: HEMParameters, quadrature: QuadratureSettings | None, **thermal: float
) -> HysteresisModel:
    """The thermally activated HEM (5)-(6) of :mod:`hystctl.models.thermal`.

    ``thermal`` are the fields of ``ThermalParameters``.
    """
    from hystctl.models.thermal import ThermalHEM, ThermalParameters

    return ThermalHEM(params, quadrature or QuadratureSettings(), ThermalParameters(**thermal))


#: Extension name -> what it wraps or configures (for results and docs).
EXTENSIONS: dict[str, str] = {
    "rate_dependence": "RateDependentHEM(base, time_constant)",
    "excess_loss": "ExcessLossHEM(base, excess_coefficient)",
    "dynamic_loss": "DynamicLossHEM(base, time_constant, excess_coefficient)",
    "sensor_delay": "SensorDelay(model, delay)",
    "quartic_magnetostriction": "QuarticMagnetostriction(model, quartic_coefficient)",
    "lognormal_coercivity": "lognormal_coercivity(params, quadrature, log_spread)",
    "thermal_relaxation": "thermal_relaxation(params, quadrature, **ThermalParameters)",
    "sensor_offset": "SensorOffset(model, offset)",
}
