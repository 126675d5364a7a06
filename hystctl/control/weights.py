"""Weighting filters of Section 3.2, designed with scipy.signal and balanced.

Each weight is specified by a frozen dataclass (one config section each) and
designed with ``scipy.signal.cheby1`` / ``butter`` (``analog=True``) in
second-order sections; the cascade of sections is then converted to a
square-root balanced realization.  The companion form of the 'ba'
polynomials is never used: for the 1 Hz band-pass its coefficients span
twenty orders of magnitude, and a relative minimal-realization tolerance then
deletes real channels.

Conventions
-----------
* ``order`` is the order N passed to ``cheby1`` / ``butter`` (MATLAB's n).  A
  band-pass of order N has 2N states (the paper's "sixth-order band-pass"
  W_s and W_r have 12 states), a low- or high-pass of order N has N states.
* A band-pass of width ``bandwidth`` centred at ``center`` has its pass-band
  edges f1 < f2 with f2 - f1 = bandwidth and sqrt(f1 f2) = center (analog
  band-pass filters are symmetric on a log-frequency axis).
* ``gain`` multiplies the filter whose pass-band peak is 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
import scipy.signal

from hystctl.control.statespace import (
    StateSpace,
    balanced_realization,
    freqresp_of,
    sos_realization,
    ss,
)
from hystctl.errors import ConfigError
from hystctl.names import DESIGNS

#: Weight corner / centre frequencies must lie in this range [Hz].  Outside it the
#: generalized plant's modes span more decades than the double-precision Riccati
#: solvers resolve (a 1e8 Hz high-pass makes the 1 Hz W_r poles at |Re| ~ 0.1 1/s
#: indistinguishable from the imaginary axis relative to a 6e8 1/s spectral radius).
FREQ_RANGE = (1.0e-6, 1.0e6)


def _prefix(obj: object) -> str:
    """The config key of a weight section (``weights.reference``), else its class name."""
    return getattr(type(obj), "_key", "") or type(obj).__name__


def _check(obj: object, name: str, *, positive: bool = True, allow_zero: bool = False) -> None:
    value = getattr(obj, name)
    label = f"{_prefix(obj)}.{name}"
    if not (isinstance(value, (int, float)) and math.isfinite(value)):
        raise ConfigError(f"{label} = {value!r} must be a finite number")
    if positive and (value < 0 or (value == 0 and not allow_zero)):
        need = "non-negative" if allow_zero else "positive"
        raise ConfigError(f"{label} = {value!r} must be {need}; give a value > 0")


def _check_order(obj: object) -> None:
    order = obj.order  # type: ignore[attr-defined]
    label = f"{_prefix(obj)}.order"
    if not isinstance(order, int) or isinstance(order, bool) or not 1 <= order <= 12:
        raise ConfigError(f"{label} = {order!r} must be an integer from 1 to 12")


def _check_frequency(obj: object, name: str) -> None:
    value = getattr(obj, name)
    lo, hi = FREQ_RANGE
    if not lo <= value <= hi:
        raise ConfigError(
            f"{_prefix(obj)}.{name} = {value:g} Hz is outside {lo:g} ... {hi:g} Hz, where the "
            "synthesis is numerically meaningful; give a frequency inside that range")


@dataclass(frozen=True)
class BandPassWeight:
    """A Chebyshev type I band-pass weight (W_s, W_r).

    Attributes
    ----------
    center : float
        Geometric centre frequency sqrt(f1 f2) of the pass band [Hz].
    bandwidth : float
        Pass-band width f2 - f1 [Hz].
    order : int
        Prototype order N of ``cheby1``; the filter has 2N states [-].
    ripple : float
        Pass-band ripple of ``cheby1`` [dB].
    gain : float
        Pass-band peak gain [output unit per input unit].
    """

    center: float = 60.0
    bandwidth: float = 10.0
    order: int = 6
    ripple: float = 0.5
    gain: float = 1.0

    def __post_init__(self) -> None:
        for name in ("center", "bandwidth", "ripple"):
            _check(self, name)
        _check(self, "gain", allow_zero=True)
        _check_order(self)
        _check_frequency(self, "center")

    @property
    def edges(self) -> tuple[float, float]:
        """Pass-band edges (f1, f2) [Hz] with f2 - f1 = bandwidth, sqrt(f1 f2) = center."""
        half = 0.5 * self.bandwidth
        f1 = -half + math.sqrt(half * half + self.center * self.center)
        return f1, f1 + self.bandwidth

    def sos(self) -> np.ndarray:
        f1, f2 = self.edges
        return scipy.signal.cheby1(self.order, self.ripple, [2 * np.pi * f1, 2 * np.pi * f2],
                                   btype="bandpass", analog=True, output="sos")


@dataclass(frozen=True)
class ButterworthWeight:
    """A Butterworth low- or high-pass weight (W_n, W_d).

    Attributes
    ----------
    cutoff : float
        -3 dB frequency [Hz].
    order : int
        Order N of ``butter`` (N states) [-].
    gain : float
        Pass-band gain [output unit per input unit].
    btype : str
        ``"lowpass"`` or ``"highpass"`` [-].
    """

    cutoff: float = 400.0
    order: int = 1
    gain: float = 1.0
    btype: str = "lowpass"

    def __post_init__(self) -> None:
        _check(self, "cutoff")
        _check(self, "gain", allow_zero=True)
        _check_order(self)
        _check_frequency(self, "cutoff")
        if self.btype not in ("lowpass", "highpass"):
            raise ConfigError(f"{_prefix(self)}.btype = {self.btype!r}; use 'lowpass' or "
                              "'highpass'")

    def sos(self) -> np.ndarray:
        return scipy.signal.butter(self.order, 2 * np.pi * self.cutoff, btype=self.btype,
                                   analog=True, output="sos")


@dataclass(frozen=True)
class ErrorWeight:
    """W_e = gamma_e / (s + eps_e) of Section 3.2.

    Attributes
    ----------
    gain : float
        gamma_e [1/(m s)] (1.8e6 in the paper).
    pole : float
        eps_e, the pole shift off the integrator [1/s] (1e-8 in the paper).
    """

    gain: float = 1.8e6
    pole: float = 1.0e-8

    _key: ClassVar[str] = "weights.error"

    def __post_init__(self) -> None:
        _check(self, "gain")
        _check(self, "pole", allow_zero=True)


@dataclass(frozen=True)
class SensorToneWeight(BandPassWeight):
    """W_s on the 60 Hz sensor tone s, with its own defaults (so a partial config section
    keeps them).

    Attributes
    ----------
    center : float
        Geometric centre frequency sqrt(f1 f2) of the pass band [Hz].
    bandwidth : float
        Pass-band width f2 - f1 [Hz].
    order : int
        Prototype order N of ``cheby1``; the filter has 2N states [-].
    ripple : float
        Pass-band ripple of ``cheby1`` [dB].
    gain : float
        Pass-band peak gain: metres of sensor tone per unit s [m].
    """

    _key: ClassVar[str] = "weights.sensor_tone"

    center: float = 60.0
    bandwidth: float = 10.0
    order: int = 6
    ripple: float = 0.5
    gain: float = 5.0e-7


@dataclass(frozen=True)
class ReferenceWeight(BandPassWeight):
    """W_r on the reference r, with its own defaults.

    Attributes
    ----------
    center : float
        Geometric centre frequency sqrt(f1 f2) of the pass band (50 Hz for 3000 rpm) [Hz].
    bandwidth : float
        Pass-band width f2 - f1 [Hz].
    order : int
        Prototype order N of ``cheby1``; the filter has 2N states [-].
    ripple : float
        Pass-band ripple of ``cheby1`` [dB].
    gain : float
        Pass-band peak gain: metres of reference per unit r [m].
    """

    _key: ClassVar[str] = "weights.reference"

    center: float = 1.0
    bandwidth: float = 1.0
    order: int = 6
    ripple: float = 0.5
    gain: float = 1.0e-5


@dataclass(frozen=True)
class SensorNoiseWeight(ButterworthWeight):
    """W_n on the broadband sensor noise n, with its own defaults.

    Attributes
    ----------
    cutoff : float
        -3 dB frequency [Hz].
    order : int
        Order N of ``butter`` (N states) [-].
    gain : float
        Pass-band gain: metres of noise per unit n; nonzero, since it is D21 (A3) [m].
    btype : str
        ``"highpass"`` (the only value W_n accepts) [-].
    """

    _key: ClassVar[str] = "weights.sensor_noise"

    cutoff: float = 20.0
    order: int = 4
    gain: float = 3.0e-7
    btype: str = "highpass"


@dataclass(frozen=True)
class DisturbanceIIWeight(ButterworthWeight):
    """W_d of case ii (inversion error), with its own defaults.

    Attributes
    ----------
    cutoff : float
        -3 dB frequency [Hz].
    order : int
        Order N of ``butter`` (N states) [-].
    gain : float
        Pass-band gain: field of disturbance per unit d [A/m].
    btype : str
        ``"lowpass"`` (the only value W_d accepts) [-].
    """

    _key: ClassVar[str] = "weights.disturbance_ii"

    cutoff: float = 400.0
    order: int = 1
    gain: float = 1.0e3
    btype: str = "lowpass"


@dataclass(frozen=True)
class DisturbanceIIIWeight(ButterworthWeight):
    """W_d of case iii (uncompensated hysteresis), with its own defaults.

    Attributes
    ----------
    cutoff : float
        -3 dB frequency [Hz].
    order : int
        Order N of ``butter`` (N states) [-].
    gain : float
        Pass-band gain: field of disturbance per unit d [A/m].
    btype : str
        ``"lowpass"`` (the only value W_d accepts) [-].
    """

    _key: ClassVar[str] = "weights.disturbance_iii"

    cutoff: float = 10.0
    order: int = 4
    gain: float = 1.0e4
    btype: str = "lowpass"


@dataclass(frozen=True)
class WeightsConfig:
    """All weights of Section 3.2 (one config section ``weights``).

    Attributes
    ----------
    sensor_tone : BandPassWeight
        W_s on the 60 Hz sensor noise s [m per unit s].
    sensor_noise : ButterworthWeight
        W_n on the broadband sensor noise n (high-pass) [m per unit n].
    reference : BandPassWeight
        W_r on the reference r [m per unit r].
    disturbance_ii : ButterworthWeight
        W_d for case ii (inversion error; low-pass) [A/m per unit d].
    disturbance_iii : ButterworthWeight
        W_d for case iii (uncompensated hysteresis; low-pass) [A/m per unit d].
    error : ErrorWeight
        W_e on the tracking error [1 per m].
    control : float
        W_u, the static weight on the plant input [1 per A/m].
    """

    sensor_tone: SensorToneWeight = field(default_factory=SensorToneWeight)
    sensor_noise: SensorNoiseWeight = field(default_factory=SensorNoiseWeight)
    reference: ReferenceWeight = field(default_factory=ReferenceWeight)
    disturbance_ii: DisturbanceIIWeight = field(default_factory=DisturbanceIIWeight)
    disturbance_iii: DisturbanceIIIWeight = field(default_factory=DisturbanceIIIWeight)
    error: ErrorWeight = field(default_factory=ErrorWeight)
    control: float = 5.0e-6

    _key: ClassVar[str] = "weights"

    def __post_init__(self) -> None:
        _check(self, "control", allow_zero=True)
        if self.sensor_noise.btype != "highpass":
            raise ConfigError("weights.sensor_noise.btype must be 'highpass' (W_n, Section 3.2)")
        for name in ("disturbance_ii", "disturbance_iii"):
            if getattr(self, name).btype != "lowpass":
                raise ConfigError(f"weights.{name}.btype must be 'lowpass' (W_d, Section 3.2)")

    def disturbance(self, case: str) -> ButterworthWeight:
        """W_d of case ``"ii"`` or ``"iii"``."""
        if case not in DESIGNS:
            raise ConfigError(f"case {case!r}; use 'ii' or 'iii'")
        return self.disturbance_ii if case == "ii" else self.disturbance_iii


def realize(spec: BandPassWeight | ButterworthWeight) -> StateSpace:
    """Balanced state-space realization of a band-pass / Butterworth weight.

    Sections from scipy are first rescaled so each has unit peak gain (scipy
    lumps the whole gain into the first section), then cascaded
    (:func:`~hystctl.control.statespace.sos_realization`) and balanced.  A
    zero ``gain`` gives the zero system with the same states (kept so the
    assumption check can name the weight).

    Raises
    ------
    ConfigError
        When the spec passes the field checks but the filter cannot be realized
        in double precision (a band far narrower than its centre puts the poles
        on the imaginary axis to rounding; a high order with a large ripple, or
        an extreme cutoff, makes the Hankel singular values span more than 13
        decades, i.e. not minimal numerically).  The message names the field.
    """
    try:
        with np.errstate(all="ignore"):
            sys = _realize_unchecked(spec)
    except (ValueError, np.linalg.LinAlgError, ZeroDivisionError) as exc:
        raise ConfigError(_unrealizable(spec, str(exc))) from None
    if not (np.all(np.isfinite(sys.A)) and np.all(np.isfinite(sys.B))
            and np.all(np.isfinite(sys.C)) and np.all(np.isfinite(sys.D))):
        raise ConfigError(_unrealizable(spec, "non-finite realization"))
    return sys


def _unrealizable(spec: BandPassWeight | ButterworthWeight, reason: str) -> str:
    """One-line message naming the field of an unrealizable weight and the fix."""
    key = _prefix(spec)
    if isinstance(spec, BandPassWeight):
        rel = spec.bandwidth / spec.center
        # measured (docs/weights.md): widths >= 1.7e-4 x centre realize, <= 1.7e-5 do not
        if rel < 1.7e-4:
            return (f"{key}.bandwidth = {spec.bandwidth:g} Hz is too narrow for center = "
                    f"{spec.center:g} Hz (relative width {rel:.1e}): the Chebyshev poles lie on "
                    "the imaginary axis to rounding; widen it to at least 2e-4 x center")
        return (f"{key}.order = {spec.order} with {key}.ripple = {spec.ripple:g} dB gives a "
                f"Chebyshev band-pass that is not minimal in double precision ({reason}); "
                "lower the order or the ripple (e.g. order <= 8, ripple <= 3 dB)")
    return (f"{key}.cutoff = {spec.cutoff:g} Hz with {key}.order = {spec.order} gives a "
            f"Butterworth {spec.btype} that cannot be realized in double precision ({reason}); "
            "move the cutoff towards 1e-3 ... 1e5 Hz or lower the order")


def _realize_unchecked(spec: BandPassWeight | ButterworthWeight) -> StateSpace:
    sos = np.array(spec.sos(), dtype=float)
    total = 1.0
    w = np.logspace(-3, 6, 2000) * 2 * np.pi
    for row in sos:
        _, h = scipy.signal.freqs(row[:3], row[3:], worN=w)
        peak = float(np.max(np.abs(h)))
        if not (math.isfinite(peak) and peak > 0):
            raise ValueError("a second-order section has no finite peak gain")
        row[:3] /= peak
        total *= peak
    sys = sos_realization(sos)
    bal, _ = balanced_realization(sys)
    # normalize the pass-band peak of the whole filter to 1, then apply the gain
    peak = float(np.max(np.abs(freqresp_of(bal, _peak_grid(spec))[:, 0, 0])))
    if not (math.isfinite(peak) and peak > 0):
        raise ValueError("the realized filter has no finite pass-band peak")
    k = np.sqrt(abs(spec.gain) / peak)
    return ss(bal.A, bal.B * k, bal.C * k, bal.D * (spec.gain / peak))


def _peak_grid(spec: BandPassWeight | ButterworthWeight) -> np.ndarray:
    if isinstance(spec, BandPassWeight):
        f1, f2 = spec.edges
        return np.linspace(f1, f2, 2001)
    return np.array([0.0]) if spec.btype == "lowpass" else np.array([1e3 * spec.cutoff])


def realize_error_weight(spec: ErrorWeight) -> StateSpace:
    """W_e = gamma_e / (s + eps_e): one state, balanced (b = c = sqrt(gamma_e)), D = 0."""
    b = math.sqrt(spec.gain)
    return ss([[-spec.pole]], [[b]], [[b]], [[0.0]])


@dataclass(frozen=True, eq=False)
class WeightSet:
    """Realized weights for one case (each a :class:`StateSpace`, units as in WeightsConfig)."""

    W_s: StateSpace
    W_n: StateSpace
    W_r: StateSpace
    W_d: StateSpace
    W_e: StateSpace
    W_u: float
    case: str

    def items(self) -> list[tuple[str, StateSpace]]:
        return [("W_r", self.W_r), ("W_d", self.W_d), ("W_n", self.W_n), ("W_s", self.W_s),
                ("W_e", self.W_e)]


def design_weights(config: WeightsConfig, case: str) -> WeightSet:
    """Design and balance every weight of Section 3.2 for case ``"ii"`` or ``"iii"``."""
    return WeightSet(
        W_s=realize(config.sensor_tone),
        W_n=realize(config.sensor_noise),
        W_r=realize(config.reference),
        W_d=realize(config.disturbance(case)),
        W_e=realize_error_weight(config.error),
        W_u=float(config.control),
        case=case,
    )
