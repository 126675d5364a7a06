"""Design and check of the plug-in repetitive part (:mod:`hystctl.control.repetitive`).

:func:`design` fits the learning filter to the sampled loop and checks the convergence
condition max |Q (1 - L T)| < 1 up to Nyquist on the nominal loop and the perturbed
linearizations of the mismatch range; :func:`at_rate` makes the same design at another
control rate (the halved-step check); :func:`tone_gain` is the sensor tone's path to
the error with and without the repetitive part.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hystctl.control.repetitive import (
    RepetitiveController,
    RepetitiveSettings,
    biquad_response,
    notch,
    q_filter,
)
from hystctl.control.statespace import StateSpace, ss, zoh
from hystctl.errors import ConfigError, SimulationError, SynthesisError


def fir_fit(target: np.ndarray, frequency: np.ndarray, rate: float, half_width: int
            ) -> np.ndarray:
    """Taps l_-M..l_M of an FIR whose response approximates ``target`` at ``frequency``
    [Hz] (least squares, real taps, lightly regularized) [1]."""
    lags = np.arange(-half_width, half_width + 1)
    w = 2.0 * np.pi * np.asarray(frequency, dtype=float)[:, None] * lags[None, :] / rate
    basis = np.exp(1j * w)
    a = np.vstack([basis.real, basis.imag])
    b = np.concatenate([target.real, target.imag])
    scale = float(np.linalg.norm(a, 2))
    reg = 1e-3 * scale
    lhs = np.vstack([a, reg * np.eye(lags.size)])
    rhs = np.concatenate([b, np.zeros(lags.size)])
    taps, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return taps


def preview_inverse(target_loop: np.ndarray, frequency: np.ndarray, gain: float,
                    floor: float | np.ndarray, cutoff: float, half_width: int) -> np.ndarray:
    """Taps l_-M..l_M (lags -M..M after the period delay) of the windowed, non-causal
    FIR of the regularized inverse g T* / (|T|^2 + floor^2) of ``target_loop`` [1].

    ``target_loop`` is the loop as the learning sees it at ``frequency``, the uniform
    grid ``numpy.fft.rfftfreq(size, 1 / rate)`` of an even ``size``.  The target is
    tapered to zero from ``cutoff`` to twice it (a raised cosine), its impulse
    response is taken by an inverse FFT and kept on the lags -M..M under a Hann
    window.  Where |T| >> floor, L T ~ g; where the loop rejects (|T| << floor, the
    tone's notch), L T = g |T|^2 / floor^2 ~ 0 instead of a large |L| (Tomizuka's
    zero-phase inverse, regularized; doi:10.1115/1.3143737).  ``floor`` is a number or
    one per frequency [1].
    """
    f = np.asarray(frequency, dtype=float)
    size = 2 * (f.size - 1)
    t = np.asarray(target_loop, dtype=complex)
    target = gain * np.conj(t) / (np.abs(t) ** 2 + floor ** 2)
    x = np.clip((f - cutoff) / cutoff, 0.0, 1.0)
    target = target * 0.5 * (1.0 + np.cos(np.pi * x))
    # H(w) = sum_n h_n e^{-j w n}; L(w) = sum_lag l_lag e^{+j w lag}: l_lag = h_{-lag}
    h = np.fft.irfft(target, size)
    lags = np.arange(-half_width, half_width + 1)
    window = 0.5 + 0.5 * np.cos(np.pi * lags / (half_width + 1))
    return h[(-lags) % size] * window


def loop_complementary(plant: StateSpace, feedback: StateSpace, rate: float,
                       frequency: np.ndarray, actuator_gain: float = 1.0,
                       reference: StateSpace | None = None) -> np.ndarray:
    """T(e^{j w}) of the sampled loop, from a signal added to the error the controller
    reads (or, with a 2-DOF ``reference`` part, to its reference input) to the plant
    output, at ``frequency`` [Hz] [1].

    The plant with its zero-order hold and the controller's feedback part sampled as
    the closed-loop kernel runs them (:func:`hystctl.control.statespace.zoh`: y_k =
    C x_k, u_k = C_c x_c,k + D_c e_k, x_{k+1} = A x_k + B a u_k with the actuator gain
    a).
    """
    dt = 1.0 / rate
    ap, bp = zoh(plant, dt)
    z = np.exp(2j * np.pi * np.asarray(frequency, dtype=float) * dt)
    p = _response(ap, actuator_gain * bp, plant.C, np.zeros((1, 1)), z)
    if feedback.nstates:
        ac, bc = zoh(feedback, dt)
        k = _response(ac, bc, feedback.C, feedback.D, z)
    else:
        k = np.full(z.shape, complex(feedback.D[0, 0]))
    loop = p * k
    if reference is None:
        return loop / (1.0 + loop)
    ar, br = zoh(reference, dt)
    kr = _response(ar, br, reference.C, reference.D, z)
    return p * kr / (1.0 + loop)


def _response(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
              z: np.ndarray) -> np.ndarray:
    """C (zI - A)^-1 B + D of a SISO discrete system at the points ``z``."""
    if a.shape[0] == 0:
        return np.full(z.shape, complex(d[0, 0]))
    vals, vecs = np.linalg.eig(a)
    bm = np.linalg.solve(vecs, b[:, 0])
    cm = c[0, :] @ vecs
    return (cm[None, :] * bm[None, :] / (z[:, None] - vals[None, :])).sum(axis=1) + d[0, 0]


def perturbed_plants(plant: StateSpace, spread: float) -> list[StateSpace]:
    """The plant (21) and its corners with stiffness, damping and gain at 1 -/+ spread."""
    a, b, c = plant.A, plant.B, plant.C
    out = [plant]
    if spread <= 0:
        return out
    for fk in (1 - spread, 1 + spread):
        for fc in (1 - spread, 1 + spread):
            for fg in (1 - spread, 1 + spread):
                ap = np.array(a, dtype=float, copy=True)
                ap[1, 0] *= fk
                ap[1, 1] *= fc
                out.append(ss(ap, np.asarray(b, dtype=float) * fg, c, np.zeros((1, 1))))
    return out


#: Frequency points of the stability check between 0 and Nyquist [-].
CHECK_POINTS = 4000

#: Check points per cycle of an FIR's fastest ripple (:func:`check_grid`): the grid's
#: spacing is 1/16 of the filters' frequency resolution [-].
CHECK_DENSITY = 16

#: The refinement of the check's largest values (:func:`_refined_worst`): grid values
#: per loop refined, and the refinement factor [-].
REFINE_PEAKS = 8
REFINE = 16

#: Frequency of the sensor tone whose repetitive-loop factor is reported [Hz].
TONE_FREQUENCY = 60.0


@dataclass(frozen=True)
class RepetitiveCheck:
    """The stability and robustness check of a repetitive design (:func:`design`).

    Attributes
    ----------
    worst_case : float
        max |Q (1 - L T)| over [0, Nyquist] and every checked loop [1].
    nominal : float
        The same for the nominal loop alone [1].
    worst_frequency : float
        Where the worst case is [Hz].
    loops : int
        Loops checked: the nominal and the perturbed linearizations [-].
    tone_gain : float
        Tracking error per unit of the 60 Hz sensor tone with the repetitive part,
        nominal loop (:func:`tone_gain`) [1].
    tone_gain_feedback : float
        The same with the feedback alone [1].
    harmonic_factor : float
        The repetitive loop's largest steady-state factor on a repeating error at the
        stroke's harmonics below the Q cut-off (0: all learned; it is largest near the
        cut-off, where Q < 1) [1].
    """

    worst_case: float
    nominal: float
    worst_frequency: float
    loops: int
    tone_gain: float
    tone_gain_feedback: float
    harmonic_factor: float

    def as_dict(self) -> dict[str, Any]:
        return {"worst_case": self.worst_case, "nominal": self.nominal,
                "worst_frequency_hz": self.worst_frequency, "loops": self.loops,
                "tone_gain": self.tone_gain, "tone_gain_feedback": self.tone_gain_feedback,
                "harmonic_factor": self.harmonic_factor}


def _loops(plant: StateSpace, feedback: StateSpace, settings: RepetitiveSettings,
           frequency: np.ndarray, reference: StateSpace | None) -> list[np.ndarray]:
    lo, hi = settings.actuator_gain_range
    gains = sorted({1.0, float(lo), float(hi)})
    return [loop_complementary(p, feedback, settings.control_rate, frequency, a, reference)
            for p in perturbed_plants(plant, settings.plant_spread) for a in gains]


def _worst(rc: RepetitiveController, frequency: np.ndarray, loops: list[np.ndarray]
           ) -> tuple[float, float]:
    worst, where = -1.0, 0.0
    q, lrn = rc.q_response(frequency), rc.learning(frequency)  # once for every loop
    for t in loops:
        c = np.abs(q * (1.0 - lrn * t))
        k = int(np.argmax(c))
        if c[k] > worst:
            worst, where = float(c[k]), float(frequency[k])
    return worst, where


def check_grid(rate: float, span: int) -> np.ndarray:
    """The check's frequencies [Hz]: 0 to Nyquist, at least :data:`CHECK_POINTS`, and
    :data:`CHECK_DENSITY` points per cycle of the fastest ripple an FIR of ``span``
    lags can have (its response is a trigonometric polynomial of degree ``span``)."""
    return np.linspace(0.0, rate / 2.0, max(CHECK_POINTS, CHECK_DENSITY * int(span) // 2 + 1))


def _refined_worst(rc: RepetitiveController, frequency: np.ndarray, loops: list[np.ndarray],
                   plant: StateSpace, feedback: StateSpace, settings: RepetitiveSettings,
                   reference: StateSpace | None) -> tuple[float, float]:
    """The worst case of the condition over ``loops`` (evaluated at ``frequency``),
    re-evaluated on a grid :data:`REFINE` times finer across the two cells either side
    of each loop's largest grid values, so the reported maximum is the continuous one
    (to the grid's interpolation error over 1/REFINE of a cell) [1], and where [Hz]."""
    worst, where = _worst(rc, frequency, loops)
    step = float(frequency[1] - frequency[0])
    centres = set()
    q, lrn = rc.q_response(frequency), rc.learning(frequency)
    for t in loops:
        c = np.abs(q * (1.0 - lrn * t))
        centres.update(int(k) for k in np.argsort(c)[-REFINE_PEAKS:])
    fine = np.unique(np.concatenate([np.linspace(max(0.0, f0 - 2 * step),
                                                 min(frequency[-1], f0 + 2 * step),
                                                 4 * REFINE + 1)
                                     for f0 in frequency[sorted(centres)]]))
    w_fine, at_fine = _worst(rc, fine, _loops(plant, feedback, settings, fine, reference))
    return (w_fine, at_fine) if w_fine > worst else (worst, where)


def _learning_taps(settings: RepetitiveSettings, plant: StateSpace, feedback: StateSpace,
                   reference: StateSpace | None, notch_taps: np.ndarray, lead: int
                   ) -> tuple[np.ndarray, int]:
    """(taps, lag of the first) of the learning filter of ``settings``: fitted to the
    loop as the learning sees it, the notch times T."""
    if settings.learning_filter == "lead":
        return np.array([settings.learning_gain]), int(lead)
    rate, cut = settings.control_rate, settings.q_cutoff
    if settings.learning_filter == "preview_inverse":
        size = 2 ** int(math.ceil(math.log2(16 * (2 * settings.learning_taps + 1))))
        grid = np.fft.rfftfreq(size, 1.0 / rate)
        t = (loop_complementary(plant, feedback, rate, grid, 1.0, reference)
             * biquad_response(notch_taps, grid, rate))
        floor = np.full(grid.shape, settings.inverse_floor)
        if settings.notch_frequency is not None and settings.learning_guard > 0:
            # not learned where the loop is shaped to reject the tone (its phase turns)
            floor[np.abs(grid - settings.notch_frequency) < settings.learning_guard] = 1.0
        return preview_inverse(t, grid, settings.learning_gain, floor, cut,
                               settings.learning_taps), -settings.learning_taps
    fit = np.linspace(0.0, cut, max(8, int(cut // 2.5)))
    t = (loop_complementary(plant, feedback, rate, fit, 1.0, reference)
         * biquad_response(notch_taps, fit, rate))
    g = settings.learning_gain
    if settings.learning_filter == "phase":  # |L| = g: the phase of 1 / T alone
        target = g * np.abs(t) / np.where(t == 0, 1e-300, t)
    elif settings.learning_filter == "adjoint":  # L = g T* / max|T|^2: L T >= 0 always
        target = g * np.conj(t) / np.max(np.abs(t)) ** 2
    else:
        target = g / np.where(t == 0, 1e-300, t)
    # above the cut-off the FIR is held to zero (Q passes part of it there)
    above = np.linspace(cut, min(2.0 * cut, rate / 2.0), max(8, int(cut // 5.0)))[1:]
    taps = fir_fit(np.concatenate([target, np.zeros(above.size)]),
                   np.concatenate([fit, above]), rate, settings.learning_taps)
    return taps, -settings.learning_taps


def injects_reference(settings: RepetitiveSettings, reference: StateSpace | None) -> bool:
    """Whether the correction goes to the reference input (``inject``)."""
    if settings.inject == "reference" and reference is None:
        raise SynthesisError("repetitive.inject = reference needs a 2-DOF controller (its "
                             "reference input); use inject: error or auto")
    return settings.inject == "reference" or (settings.inject == "auto"
                                              and reference is not None)


def design(settings: RepetitiveSettings, plant: StateSpace, feedback: StateSpace,
           reference: StateSpace | None = None
           ) -> tuple[RepetitiveController, RepetitiveCheck]:
    """Design the repetitive part for the loop of ``plant``, the controller's
    ``feedback`` part and a 2-DOF controller's ``reference`` part, and check it
    (module docstring).

    Raises
    ------
    SynthesisError
        One line, when the worst case of the condition is not below 1 - margin.
    """
    n = settings.samples_per_period
    rate = settings.control_rate
    q = settings.q_gain * q_filter(settings.q_cutoff, rate, n)
    to_reference = injects_reference(settings, reference)
    path = reference if to_reference else None
    taps_n = (notch(settings.notch_frequency, settings.notch_width, rate)
              if settings.notch_frequency is not None else np.zeros(0))
    m = (q.size - 1) // 2
    frequency = check_grid(rate, 2 * m + 2 * settings.learning_taps + 2)
    loops = _loops(plant, feedback, settings, frequency, path)
    if settings.learning_filter == "lead" and settings.lead_samples is None:
        leads: Any = range(0, max(1, min(n - m - 1, n // 2)))
    else:
        leads = [settings.lead_samples or 0]
    best: tuple[float, RepetitiveController, float] | None = None
    for p in leads:
        taps, start = _learning_taps(settings, plant, feedback, path, taps_n, int(p))
        rc = RepetitiveController(n, rate, q, taps, start, notch=taps_n, reference=to_reference)
        worst, where = _worst(rc, frequency, loops)
        if best is None or worst < best[0] - 1e-12:
            best = (worst, rc, where)
    _, rc, _ = best
    rc = RepetitiveController(n, rate, q, rc.l, rc.l_start, math.nan, settings.margin,
                              settings.judge_after_periods, taps_n, to_reference, settings)
    worst, where = _refined_worst(rc, frequency, loops, plant, feedback, settings, path)
    rc = dataclasses.replace(rc, worst_case=worst)
    nominal = float(np.max(rc.condition(frequency, loops[0])))
    check = _check(rc, plant, feedback, reference, settings, worst, nominal, where, len(loops))
    if not worst <= 1.0 - settings.margin:
        raise SynthesisError(
            f"repetitive: max |Q (1 - L T)| = {worst:.3f} at {where:.0f} Hz over "
            f"{len(loops)} loops (nominal and perturbed), not below 1 - margin = "
            f"{1.0 - settings.margin:.3f}; lower repetitive.learning_gain or "
            "repetitive.q_cutoff")
    return rc, check


def at_rate(rc: RepetitiveController, rate: float, plant: StateSpace, feedback: StateSpace,
            reference: StateSpace | None = None) -> RepetitiveController:
    """The same repetitive design at control rate ``rate`` [Hz] (its settings with that
    rate; N, the learning filter's half-width and a lead scale with it, so the filters
    span the same times): the halved-step check runs the design the method gives at
    twice the rate, not the coarse one's taps.

    Raises
    ------
    SimulationError
        When ``rc`` keeps no settings, the stroke is not a whole number of samples at
        ``rate``, or the design fails its own check there.
    """
    if abs(rc.rate - rate) <= 1e-9 * rate:
        return rc
    if rc.settings is None:
        raise SimulationError(f"the repetitive part was designed for {rc.rate:g} Hz and keeps "
                              f"no settings to redesign it at {rate:g} Hz; synthesize it "
                              "for the loop's rate")
    st = rc.settings
    ratio = float(rate) / st.control_rate
    n = int(round(rate / st.stroke_frequency))
    # the filters' spans are times: their sample counts scale with the rate
    scaled = dataclasses.replace(
        st, control_rate=float(rate),
        learning_taps=max(1, min(int(round(st.learning_taps * ratio)), n // 2 - 1)),
        lead_samples=(None if st.lead_samples is None
                      else int(round(st.lead_samples * ratio))))
    try:
        return design(scaled, plant, feedback, reference)[0]
    except (ConfigError, SynthesisError) as exc:
        raise SimulationError(f"the repetitive part at {rate:g} Hz: {exc}") from None


def tone_gain(rc: RepetitiveController | None, plant: StateSpace, feedback: StateSpace,
              reference: StateSpace | None, rate: float,
              frequency: float = TONE_FREQUENCY) -> float:
    """|e / s|: the tracking error per unit of a sensor tone at ``frequency`` [1], with
    the repetitive part ``rc`` (None: the feedback alone).

    The tone s enters the measured output: e = T s - T_w w with w = R (-S s - T_w w),
    R = Q z^-N L / (1 - Q z^-N), T_w the map of the correction to the output.
    """
    f = np.array([float(frequency)])
    t = loop_complementary(plant, feedback, rate, f)
    if rc is None:
        return float(abs(t[0]))
    t_w = loop_complementary(plant, feedback, rc.rate, f, 1.0,
                             reference if rc.reference else None)
    delay = np.exp(-2j * np.pi * f * rc.period / rc.rate)
    qd = rc.q_response(f) * delay
    r_gain = qd * rc.learning(f) / (1.0 - qd)
    e = t + t_w * r_gain * (1.0 - t) / (1.0 + r_gain * t_w)
    return float(abs(e[0]))


def _check(rc: RepetitiveController, plant: StateSpace, feedback: StateSpace,
           reference: StateSpace | None, settings: RepetitiveSettings, worst: float,
           nominal: float, where: float, loops: int) -> RepetitiveCheck:
    path = reference if rc.reference else None
    harmonics = np.arange(1, int(settings.q_cutoff // settings.stroke_frequency) + 1) \
        * settings.stroke_frequency
    t_h = (loop_complementary(plant, feedback, rc.rate, harmonics, 1.0, path)
           if harmonics.size else None)
    factor = (float(np.max(rc.error_factor(harmonics, t_h))) if t_h is not None
              else math.nan)
    return RepetitiveCheck(float(worst), nominal, where, loops,
                           tone_gain(rc, plant, feedback, reference, rc.rate),
                           tone_gain(None, plant, feedback, reference, rc.rate), factor)
