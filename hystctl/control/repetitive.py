"""Repetitive control for the periodic milling stroke: an internal model of the period.

The reference repeats every stroke period T_p = 1 / f_stroke, so the inversion error of
a rod that is not the model repeats too, and so does the uncompensated hysteresis of
case iii.  A repetitive controller (Inoue 1981; Tomizuka, Tsao & Chew 1989) puts high
loop gain at every harmonic of the stroke by learning, period after period, the
correction that cancels what repeats.

The choice made here is the classical **plug-in** repetitive controller, added to any
feedback structure (``1dof``, ``feedforward``, ``2dof``) without changing it.  In
discrete time at the control rate f_s, with N = f_s / f_stroke samples per period:

.. math:: w_k = \\sum_{j=-m}^{m} q_j \\, (w_{k-N+j} + g\\, e_{k-N+j+p}), \\qquad
          e^{fb}_k = e_k + w_k ,

so the correction w is added to the tracking error the feedback controller reads.
``q`` is the robustness filter Q, a zero-phase FIR low-pass (a Hann-windowed sinc of
cut-off ``q_cutoff``, normalized to unit DC gain, 2 m + 1 taps); the learning filter L
is the gain g and a phase lead of p samples, z^p, that compensates the phase lag of
the closed loop; both read the previous period, so the update is causal for m + p < N.
The correction starts at the milling phase: w = 0 until one full period of milling
error is stored.

Why plug-in rather than a discrete-time synthesis with the periodic internal model in
the weights: the internal model 1 / (1 - z^-N) has N = 400 poles on the unit circle at
20 kHz and 50 Hz (20000 at 1 Hz); in an H2 / H-infinity weight it would raise the
generalized plant to hundreds of states and violate A4 on the circle.  The plug-in
form keeps the synthesized feedback (and its guarantees) as it is, and its stability
has a simple, checkable condition.

**Stability and robustness** (:mod:`hystctl.control.repetitive_design`).  With T the
closed loop's complementary sensitivity
from the added correction to the output (discrete, with the plant's zero-order hold
and the sampled controller), the error obeys
e (1 - Q z^-N (1 - g z^p T)) = S r (1 - Q z^-N), and the learning converges
(small-gain) when

.. math:: \\max_\\omega |Q(e^{j\\omega}) (1 - L(e^{j\\omega}) T(e^{j\\omega}))| < 1

up to Nyquist.  :func:`~hystctl.control.repetitive_design.design` evaluates it for the
nominal loop and for perturbed
linearizations that span the mismatch range (plant stiffness, damping and gain, and
the actuator's gain from field to magnetization) and refuses a design whose worst case
is not below 1 - ``margin`` (for the ``lead`` filter it first picks the lead that
minimizes the worst case).

**The 60 Hz sensor tone** is not periodic in 20 ms: it sits between the first and
second harmonics.  The repetitive loop changes the error at a frequency by
|1 - Q z^-N| / |1 - Q z^-N (1 - g z^p T)|, which is below 1 at the harmonics and may
exceed 1 between them; :meth:`RepetitiveController.tone_factor` reports it at 60 Hz.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hystctl.errors import ConfigError


@dataclass(frozen=True)
class RepetitiveSettings:
    """The repetitive part of a controller (config section ``repetitive``).

    Attributes
    ----------
    enabled : bool
        Add the plug-in repetitive controller to the feedback structure [-].
    stroke_frequency : float
        Frequency of the periodic stroke the internal model repeats; N = rate / it
        samples per period (must be a whole number) [Hz].
    control_rate : float
        Sample rate the repetitive part runs at, the loop's control rate [Hz].
    q_cutoff : float
        Cut-off of the zero-phase robustness filter Q [Hz]: learning above it is
        switched off, where the loop is least known.
    q_gain : float
        DC gain of Q, just below 1 [1]: where the loop does not respond (L T ~ 0, e.g.
        at the notch a tone weight puts in T) the condition is |Q|, so Q < 1 is the
        margin there; it leaves 1 - q_gain of a repeating error unlearned.
    learning_gain : float
        Gain g of the learning filter, in (0, 2) [1]: L T is g at the harmonics below
        the Q cut-off for the ``inverse`` filter, so each period keeps 1 - g of what
        repeats.
    learning_filter : str
        ``adjoint``: L is a non-causal FIR fitted (least squares, below the Q cut-off)
        to g T* / max|T|^2 of the nominal loop, so L T = g |T|^2 / max|T|^2 is real and
        positive: robust to the loop's phase, learning fastest where the loop responds
        and not at all where it rejects (the sensor tone's notch); ``phase``: L is a
        non-causal FIR fitted (least squares, below the Q cut-off) to
        g e^{-j arg T} of the nominal loop, the phase of the inverse of its
        complementary sensitivity at gain g (the sensor tone is not amplified by 1/|T|
        where the loop rejects it); ``inverse``: fitted to g / T, the approximate
        inverse (fastest learning, but its |L| = g / |T| passes sensor noise where |T|
        is small); ``preview_inverse``: the regularized inverse
        g T* / (|T|^2 + inverse_floor^2) of the nominal loop, a Hann-windowed
        non-causal FIR taken from a dense frequency grid by an inverse FFT (the period's
        preview; Tomizuka's zero-phase inverse), so L T ~ g at every harmonic where
        |T| >> inverse_floor, up to the Q cut-off, and ~0 within ``learning_guard`` of
        the notch; ``lead``: L = g z^p, a gain and a phase lead [-].
    learning_taps : int
        Half-width of the fitted FIR [samples] (its taps span -it..+it around the
        period delay; with Q's half-width, under half a period, so the update reads
        only the past).
    inverse_floor : float
        ``preview_inverse``: the regularization of 1 / T: below this |T| the learning
        is slowed (L T = g |T|^2 / (|T|^2 + floor^2)) rather than |L| raised [1].
    learning_guard : float
        ``preview_inverse``: half-width of the band about ``notch_frequency`` that is
        not learned (its floor is 1), where the loop is shaped to reject the tone and
        its phase turns faster than the FIR resolves; 0: none [Hz].
    lead_samples : int or None
        ``lead``: the phase lead p [samples]; None chooses the lead with the largest
        margin of the stability condition.
    notch_frequency : float or None
        A notch on the error the learning reads, at the sensor tone [Hz]; None: none.
        The tone is not periodic in the stroke: without the notch the learning feeds
        it back (through the reference input it is not rejected at all).
    notch_width : float
        -3 dB width of that notch [Hz].
    inject : str
        Where the correction goes: ``error`` (added to the error the controller reads),
        ``reference`` (a 2-DOF controller's reference input, whose loop follows the
        stroke's harmonics closely) or ``auto`` (reference for 2-DOF, else error) [-].
    margin : float
        Required margin: the worst case of |Q (1 - L T)| over frequency and the
        perturbed loops must be at most 1 - margin [1].
    plant_spread : float
        Relative spread of the perturbed linearizations of the check: plant stiffness,
        damping and gain at 1 -/+ this (the mismatch study's +-10 %) [1].
    actuator_gain_range : list of float
        Range of the actuator's gain from command to the plant's input in the check
        (1: the inverse filter is exact) [1]; case iii's uncompensated hysteresis moves
        the local slope of M(H) against the scale factor over a much wider range.
    judge_after_periods : int
        The milling peak that decides pass or fail is the largest over the periods
        after this many learning periods [-].
    """

    enabled: bool = False
    stroke_frequency: float = 50.0
    control_rate: float = 20000.0
    q_cutoff: float = 1000.0
    q_gain: float = 0.99
    learning_gain: float = 0.5
    learning_filter: str = "adjoint"
    learning_taps: int = 100
    inverse_floor: float = 0.01
    learning_guard: float = 0.0
    lead_samples: int | None = None
    notch_frequency: float | None = 60.0
    notch_width: float = 5.0
    inject: str = "auto"
    margin: float = 0.002
    plant_spread: float = 0.1
    actuator_gain_range: list[float] = field(default_factory=lambda: [0.9, 1.1])
    judge_after_periods: int = 20

    def __post_init__(self) -> None:
        n = self._check_period()
        self._check_gains()
        self._check_learning(n)
        self._check_notch_and_inject()
        self._check_robustness()

    def _check_period(self) -> int:
        """The stroke frequency and control rate; the whole samples per period N."""
        if not (self.stroke_frequency > 0 and self.control_rate > 0):
            raise ConfigError("repetitive.stroke_frequency and control_rate must be > 0 [Hz]")
        n = self.control_rate / self.stroke_frequency
        if abs(n - round(n)) > 1e-9 * n or round(n) < 4:
            raise ConfigError(
                f"repetitive: control_rate / stroke_frequency = {n:g} samples per period "
                "must be a whole number >= 4; choose a control rate that is a multiple of "
                "the stroke frequency")
        return round(n)

    def _check_gains(self) -> None:
        """The Q filter's cut-off and gain and the learning gain."""
        if not 0 < self.q_cutoff < self.control_rate / 2:
            raise ConfigError(f"repetitive.q_cutoff = {self.q_cutoff!r} must be in (0, "
                              f"{self.control_rate / 2:g}) Hz (below Nyquist)")
        if not 0 < self.q_gain <= 1:
            raise ConfigError(f"repetitive.q_gain = {self.q_gain!r} must be in (0, 1], e.g. "
                              "0.99")
        if not 0 < self.learning_gain < 2:
            raise ConfigError(f"repetitive.learning_gain = {self.learning_gain!r} must be in "
                              "(0, 2), e.g. 0.5")

    def _check_notch_and_inject(self) -> None:
        """The notch on the learned error and where the correction goes."""
        if self.notch_frequency is not None and not (
                0 < self.notch_frequency < self.control_rate / 2
                and 0 < self.notch_width < self.notch_frequency):
            raise ConfigError(f"repetitive.notch_frequency = {self.notch_frequency!r} and "
                              f"notch_width = {self.notch_width!r}: need 0 < width < "
                              "frequency < Nyquist, or notch_frequency: null")
        if self.inject not in ("auto", "error", "reference"):
            raise ConfigError(f"repetitive.inject = {self.inject!r}: use auto, error or "
                              "reference")

    def _check_robustness(self) -> None:
        """The margin, the perturbed loops' spread and the judged periods."""
        if not 0 <= self.margin < 1:
            raise ConfigError(f"repetitive.margin = {self.margin!r} must be in [0, 1)")
        if not 0 <= self.plant_spread < 1:
            raise ConfigError(f"repetitive.plant_spread = {self.plant_spread!r} must be in "
                              "[0, 1)")
        lo, hi = (list(self.actuator_gain_range) + [0.0, 0.0])[:2]
        if len(self.actuator_gain_range) != 2 or not 0 < lo <= hi:
            raise ConfigError(f"repetitive.actuator_gain_range = {self.actuator_gain_range!r}"
                              ": give [low, high] with 0 < low <= high, e.g. [0.9, 1.1]")
        if self.judge_after_periods < 0:
            raise ConfigError("repetitive.judge_after_periods must be >= 0")

    def _check_learning(self, n: int) -> None:
        """The learning filter's keys, for ``n`` samples per period."""
        if self.learning_filter not in LEARNING_FILTERS:
            raise ConfigError(f"repetitive.learning_filter = {self.learning_filter!r}: use "
                              f"one of {', '.join(LEARNING_FILTERS)}")
        if not 1 <= self.learning_taps < n // 2:
            raise ConfigError(f"repetitive.learning_taps = {self.learning_taps!r} must be in "
                              f"[1, {n // 2}) (half a period)")
        if not self.inverse_floor > 0 or not self.learning_guard >= 0:
            raise ConfigError(f"repetitive.inverse_floor = {self.inverse_floor!r} must be > 0 "
                              f"and learning_guard = {self.learning_guard!r} >= 0 [Hz]")
        if self.lead_samples is not None and not 0 <= self.lead_samples < n // 2:
            raise ConfigError(f"repetitive.lead_samples = {self.lead_samples!r} must be in "
                              f"[0, {n // 2}) or null (chosen by the check)")

    @property
    def samples_per_period(self) -> int:
        """N, samples per stroke period [-]."""
        return int(round(self.control_rate / self.stroke_frequency))


def q_filter(cutoff: float, rate: float, period: int) -> np.ndarray:
    """Taps q_-m..q_m of the zero-phase low-pass Q: a Hann-windowed sinc of cut-off
    ``cutoff`` [Hz] at ``rate`` [Hz], normalized to unit DC gain [1].

    m = 2 rate / cutoff (two cut-off periods each side), at most a quarter period.
    """
    m = max(1, min(int(math.ceil(2.0 * rate / cutoff)), period // 4))
    j = np.arange(-m, m + 1, dtype=float)
    taps = np.sinc(2.0 * cutoff / rate * j) * (0.5 + 0.5 * np.cos(np.pi * j / (m + 1)))
    return taps / taps.sum()


def _settings(text: Any) -> RepetitiveSettings | None:
    """The settings stored beside a designed part (JSON), or None."""
    if not text:
        return None
    data = json.loads(text) if isinstance(text, str) else dict(text)
    return RepetitiveSettings(**data)


def notch(frequency: float, width: float, rate: float) -> np.ndarray:
    """(b0, b1, b2, a1, a2) of a second-order notch at ``frequency`` of -3 dB width
    ``width`` [Hz] at ``rate`` [Hz] (the RBJ audio-EQ biquad, a0 normalized to 1)."""
    w0 = 2.0 * math.pi * frequency / rate
    alpha = math.sin(w0) * width / (2.0 * frequency)
    c = -2.0 * math.cos(w0)
    return np.array([1.0, c, 1.0, c, 1.0 - alpha]) / (1.0 + alpha)


#: Most elements of one block of a direct FIR evaluation (bounds its memory) [-].
_BLOCK = 1 << 21


def fir_response(taps: np.ndarray, first_lag: int, frequency: np.ndarray, rate: float
                 ) -> np.ndarray:
    """sum_i taps_i e^{j w (first_lag + i)} at ``frequency`` [Hz], w = 2 pi f / rate [1].

    Exact on any grid.  On the grid 0, rate / n, ..., rate / 2 of an even n (that of
    ``numpy.fft.rfftfreq(n, 1 / rate)`` or ``linspace(0, rate / 2, n / 2 + 1)``) it is
    one FFT of the taps wrapped modulo n (e^{j w lag} has period n in lag there);
    elsewhere a direct sum in blocks.
    """
    taps = np.asarray(taps, dtype=float).ravel()
    f = np.asarray(frequency, dtype=float)
    lags = int(first_lag) + np.arange(taps.size)
    if f.ndim == 1 and f.size >= 2 and f[0] == 0.0:
        n = 2 * (f.size - 1)
        if np.allclose(f, np.arange(f.size) * rate / n, rtol=0.0, atol=1e-9 * rate):
            wrapped = np.zeros(n)
            np.add.at(wrapped, lags % n, taps)
            return np.conj(np.fft.rfft(wrapped))
    flat = f.ravel()
    out = np.empty(flat.size, dtype=complex)
    step = max(1, _BLOCK // max(1, taps.size))
    for a in range(0, flat.size, step):
        w = 2.0 * np.pi * flat[a:a + step, None] / rate
        out[a:a + step] = (taps[None, :] * np.exp(1j * w * lags[None, :])).sum(axis=1)
    return out.reshape(f.shape)


def biquad_response(coefficients: np.ndarray, frequency: np.ndarray, rate: float
                    ) -> np.ndarray:
    """The response of a biquad (b0, b1, b2, a1, a2) at ``frequency`` [Hz]; empty: 1."""
    f = np.asarray(frequency, dtype=float)
    if np.asarray(coefficients).size != 5:
        return np.ones(f.shape, dtype=complex)
    b0, b1, b2, a1, a2 = coefficients
    zi = np.exp(-2j * np.pi * f / rate)
    return (b0 + b1 * zi + b2 * zi * zi) / (1.0 + a1 * zi + a2 * zi * zi)


@dataclass(frozen=True)
class RepetitiveController:
    """A designed plug-in repetitive controller (module docstring).

    w_k = sum_j q_j w_{k-N+j} + sum_i (q * l)_i e_{k-N+s+i}: Q on the stored correction
    and Q L on the stored error, s the lag of the first tap of Q L.

    Attributes
    ----------
    period : int
        N, samples per stroke period [-].
    rate : float
        Control rate it runs at [Hz].
    q : ndarray
        Taps q_-m..q_m of the zero-phase robustness filter [1].
    l : ndarray
        Taps of the learning filter L [1].
    l_start : int
        Lag of the first tap of L after the period delay (negative: before it,
        positive: a lead) [samples].
    worst_case : float
        max over frequency and the checked loops of |Q (1 - L T)| [1].
    margin : float
        The margin the design was required to keep [1].
    judge_after_periods : int
        Learning periods before the milling peak is judged [-].
    notch : ndarray
        (b0, b1, b2, a1, a2) of the notch on the learning's error; empty: none [1].
    reference : bool
        The correction goes to a 2-DOF controller's reference input (else to the
        error it reads) [-].
    settings : RepetitiveSettings or None
        The settings it was designed from, so the same design can be made at another
        control rate (the halved-step check,
        :func:`~hystctl.control.repetitive_design.at_rate`) [-].
    """

    period: int
    rate: float
    q: np.ndarray
    l: np.ndarray
    l_start: int
    worst_case: float = math.nan
    margin: float = 0.0
    judge_after_periods: int = 20
    notch: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reference: bool = False
    settings: RepetitiveSettings | None = None

    def __post_init__(self) -> None:
        q, l = np.asarray(self.q), np.asarray(self.l)
        m = (q.size - 1) // 2
        if q.size % 2 != 1 or l.size < 1 or self.ql_start + q.size + l.size - 2 >= self.period:
            raise ConfigError(f"repetitive: {q.size} Q taps and {l.size} learning taps from "
                              f"lag {self.l_start} must fit in one period of {self.period} "
                              f"samples (m = {m})")

    @property
    def stroke_frequency(self) -> float:
        """The frequency the internal model repeats [Hz]."""
        return self.rate / self.period

    @property
    def ql(self) -> np.ndarray:
        """Taps of Q L, the filter on the stored error [1]."""
        return np.convolve(np.asarray(self.q, float), np.asarray(self.l, float))

    @property
    def ql_start(self) -> int:
        """Lag of the first tap of Q L after the period delay [samples]."""
        return int(self.l_start) - (np.asarray(self.q).size - 1) // 2

    def q_response(self, frequency: np.ndarray) -> np.ndarray:
        """Q(e^{j w}) at ``frequency`` [Hz] (real: zero phase) [1]."""
        m = (np.asarray(self.q).size - 1) // 2
        return fir_response(self.q, -m, frequency, self.rate).real

    def learning(self, frequency: np.ndarray) -> np.ndarray:
        """The learning path at ``frequency`` [Hz]: the notch times L(e^{j w}) =
        sum_i l_i e^{j w (s + i)} [1]."""
        fir = fir_response(self.l, self.l_start, frequency, self.rate)
        return fir * biquad_response(self.notch, frequency, self.rate)

    def condition(self, frequency: np.ndarray, t: np.ndarray) -> np.ndarray:
        """|Q (1 - L T)| at ``frequency`` for the loop's complementary sensitivity ``t``."""
        return np.abs(self.q_response(frequency) * (1.0 - self.learning(frequency) * t))

    def error_factor(self, frequency: np.ndarray, t: np.ndarray) -> np.ndarray:
        """|1 - Q z^-N| / |1 - Q z^-N (1 - L T)|: how the repetitive loop scales the
        error at ``frequency`` (near 0 at the harmonics it learns) [1]."""
        f = np.asarray(frequency, dtype=float)
        delay = np.exp(-2j * np.pi * f * self.period / self.rate)
        q = self.q_response(f)
        return np.abs(1.0 - q * delay) / np.abs(1.0 - q * delay * (1.0 - self.learning(f) * t))

    def as_dict(self) -> dict[str, Any]:
        """Plain data for a result file."""
        return {"period": int(self.period), "rate": float(self.rate),
                "q": np.asarray(self.q, dtype=float), "l": np.asarray(self.l, dtype=float),
                "l_start": int(self.l_start), "worst_case": float(self.worst_case),
                "margin": float(self.margin),
                "judge_after_periods": int(self.judge_after_periods),
                "notch": np.asarray(self.notch, dtype=float), "reference": bool(self.reference),
                "settings": "" if self.settings is None else json.dumps(
                    dataclasses.asdict(self.settings), sort_keys=True)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RepetitiveController:
        """The controller of :meth:`as_dict`."""
        return cls(int(data["period"]), float(data["rate"]),
                   np.asarray(data["q"], dtype=float).ravel(),
                   np.asarray(data["l"], dtype=float).ravel(), int(data["l_start"]),
                   float(data.get("worst_case", math.nan)), float(data.get("margin", 0.0)),
                   int(data.get("judge_after_periods", 20)),
                   np.asarray(data.get("notch", np.zeros(0)), dtype=float).ravel(),
                   bool(data.get("reference", False)), _settings(data.get("settings")))


#: The learning filters of :class:`RepetitiveSettings` [-].
LEARNING_FILTERS = ("adjoint", "phase", "inverse", "preview_inverse", "lead")

