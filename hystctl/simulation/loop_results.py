"""Results of :func:`hystctl.simulation.closed_loop.simulate`: the result and trace
dataclasses and the metrics computed from a simulated run (milling, error spectrum,
step convergence)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hystctl.simulation.ensemble import UNDETERMINED, UNSTABLE, Ensemble, single_verdict
from hystctl.simulation.learning import LearningMetrics
from hystctl.simulation.reference import ReferenceTrajectory
from hystctl.simulation.settled import SettledMetrics


# -- results --------------------------------------------------------------------------
@dataclass(frozen=True)
class MillingMetrics:
    """Tracking metrics of one run (Section 4).

    Attributes
    ----------
    max_error_um : float
        Peak |r - y| in the milling phase after its first period [um].
    rms_error_um : float
        RMS of r - y over the same window [um].
    hold_max_error_um : float
        Peak |r - y| during the hold [um].
    meets_tolerance : bool
        Stable and ``max_error_um`` <= the tolerance [-].
    tolerance_um : float
        The tolerance used [um].
    unstable : bool
        The error grew past the divergence limit; the run stopped early [-].
    stopped_at : float
        Time the run stopped; the end time for a complete run [s].
    max_abs_d : float
        Peak |d| over the metrics window [A/m].
    """

    max_error_um: float
    rms_error_um: float
    hold_max_error_um: float
    meets_tolerance: bool
    tolerance_um: float
    unstable: bool
    stopped_at: float
    max_abs_d: float


@dataclass(frozen=True)
class ErrorDiagnostics:
    """Where and at what frequency the tracking error sits (computed, never assumed).

    Attributes
    ----------
    upper_quarter_max_error_um : float
        Peak |r - y| in the metrics window where r is in the upper quarter of the
        stroke (r >= hold + stroke / 4): the apogee, the high-drive part [um].
    lower_quarter_max_error_um : float
        Same where r <= hold - stroke / 4: the bottom of the stroke, where the field
        cycles back towards zero for the default H_0 = 0 [um].
    dominant_frequency_hz : float
        Frequency of the largest spectral line of e (Hann window, mean removed) in
        the metrics window, i.e. after the first milling period, leaving out lines
        below 0.75 x the stroke frequency (unresolved) and within 2 Hz of the sensor
        tone (reported apart) [Hz].
    dominant_amplitude_um : float
        Amplitude of that line [um].
    stroke_amplitude_um : float
        Amplitude of e's component at the stroke frequency (the stroke-synchronous,
        phase-delay error) [um].
    tone_amplitude_um : float
        Amplitude of e's component at the sensor-tone frequency [um].
    hold_dominant_frequency_hz : float
        Largest spectral line of e during the hold, with the same exclusions [Hz].
    hold_dominant_amplitude_um : float
        Its amplitude [um].
    no_tone_max_error_um : float
        Milling peak of the same run without the sensor tone (noise.amplitude = 0);
        NaN unless the orchestration ran it [um].
    no_tone_settled_max_error_um : float
        Settled (periodic steady-state) peak of that no-tone run
        (:mod:`hystctl.simulation.settled`); NaN unless the orchestration ran it [um].
    """

    upper_quarter_max_error_um: float
    lower_quarter_max_error_um: float
    dominant_frequency_hz: float
    dominant_amplitude_um: float
    stroke_amplitude_um: float
    tone_amplitude_um: float
    hold_dominant_frequency_hz: float
    hold_dominant_amplitude_um: float
    no_tone_max_error_um: float = math.nan
    no_tone_settled_max_error_um: float = math.nan


def _spectrum(e: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum of ``e`` (Hann window, coherent-gain corrected)."""
    w = np.hanning(e.size)
    x = np.fft.rfft((e - np.mean(e)) * w)
    return np.fft.rfftfreq(e.size, dt), 2.0 * np.abs(x) / np.sum(w)


def _lines(e: np.ndarray, dt: float, f_min: float, tone: float
           ) -> tuple[float, float, float, float]:
    """(dominant frequency, its amplitude [um], amplitude at f_min / 0.75, at the tone)."""
    if e.size < 16 or not np.all(np.isfinite(e)):
        return math.nan, math.nan, math.nan, math.nan
    f, a = _spectrum(e, dt)
    keep = (f >= f_min) & (np.abs(f - tone) > 2.0)
    if not np.any(keep):
        return math.nan, math.nan, math.nan, math.nan
    i = int(np.flatnonzero(keep)[np.argmax(a[keep])])
    at = lambda x: float(a[int(np.argmin(np.abs(f - x)))]) * 1e6  # noqa: E731
    return float(f[i]), float(a[i]) * 1e6, at(f_min / 0.75), at(tone)


def error_diagnostics(t: np.ndarray, r: np.ndarray, e: np.ndarray,
                      reference: ReferenceTrajectory,
                      tone_frequency: float = 60.0) -> ErrorDiagnostics:
    """Quarter-stroke peaks and dominant error frequencies of one run (see ErrorDiagnostics)."""
    masks = reference.phase_masks(t)
    win, hold = masks["metrics"], masks["hold"]
    dt = float(t[1] - t[0]) if t.size > 1 else math.nan
    quarter = reference.stroke / 4.0

    def peak(sel: np.ndarray) -> float:
        return float(np.max(np.abs(e[sel]))) * 1e6 if np.any(sel) else math.nan

    upper = peak(win & (r >= reference.hold_position + quarter))
    lower = peak(win & (r <= reference.hold_position - quarter))
    f_min = 0.75 * reference.stroke_frequency
    f_dom, a_dom, stroke, tone = _lines(e[win], dt, f_min, tone_frequency)
    f_hold, a_hold, _, _ = _lines(e[hold], dt, f_min, tone_frequency)
    return ErrorDiagnostics(upper, lower, f_dom, a_dom, stroke, tone, f_hold, a_hold)


@dataclass(frozen=True)
class StepConvergence:
    """The convergence check: the same run with half the control step, and the
    same run from round-off-perturbed initial states at both steps.

    A peak that moves with the step is not converged; neither is one that moves under
    round-off (a chaotic, tone-locked oscillation), whose two step sizes can agree by
    chance: on another BLAS kernel the pair can land within the threshold.  The probes
    catch that, so the judgement does not depend on the machine.

    Attributes
    ----------
    control_rate : float
        Rate of the run itself [Hz].
    halved_step_rate : float
        Twice that rate, the halved step [Hz].
    max_error_um : float
        Milling peak error at ``control_rate`` [um].
    halved_step_max_error_um : float
        Milling peak error at ``halved_step_rate``; NaN if it could not be run [um].
    relative_change : float
        |peak - peak_halved| / peak_halved; NaN when not measured [1].
    threshold : float
        Largest relative change counted as converged (e.g. 5 %) [1].
    measured : bool
        Both runs completed stably, so ``relative_change`` is a measurement [-].
    converged : bool
        ``measured``, ``relative_change`` <= ``threshold`` and, where probes ran,
        ``roundoff_change`` <= ``threshold``; never True unmeasured [-].
    note : str
        Why it was not measured (empty when it was) [-].
    roundoff_change : float
        Largest |p - p_0| / p_0 over the round-off probes, p_0 the unperturbed peak at
        the probe's rate; inf if a probe went unstable, NaN when none ran [1].
    probes : int
        Round-off probes per rate (initial state perturbed at round-off level, as the
        ensemble's members 1..probes, with the run's own tone phase) [-].
    """

    control_rate: float
    halved_step_rate: float
    max_error_um: float
    halved_step_max_error_um: float
    relative_change: float
    threshold: float
    measured: bool
    converged: bool
    note: str = ""
    roundoff_change: float = math.nan
    probes: int = 0


def roundoff_spread(peak: float, probe_peaks: list[float]) -> float:
    """Largest |p - peak| / peak over ``probe_peaks`` [1]; inf if a probe is not finite
    (unstable) or ``peak`` is not positive; NaN for no probes."""
    if not probe_peaks:
        return math.nan
    if not (math.isfinite(peak) and peak > 0.0) or not all(map(math.isfinite, probe_peaks)):
        return math.inf
    return max(abs(p - peak) / peak for p in probe_peaks)


def step_convergence(control_rate: float, max_error_um: float,
                     halved_step_max_error_um: float, threshold: float = 0.05,
                     note: str = "", roundoff_change: float = math.nan,
                     probes: int = 0) -> StepConvergence:
    """Judge convergence from the two peaks and the probes' spread (``roundoff_change``,
    from :func:`roundoff_spread`); unmeasurable (NaN) peaks are never converged."""
    measured = (math.isfinite(max_error_um) and math.isfinite(halved_step_max_error_um)
                and halved_step_max_error_um > 0.0)
    change = (abs(max_error_um - halved_step_max_error_um) / halved_step_max_error_um
              if measured else math.nan)
    if not measured and not note:
        note = "a run was unstable or had no milling window"
    robust = probes == 0 or (not math.isnan(roundoff_change) and roundoff_change <= threshold)
    return StepConvergence(float(control_rate), 2.0 * float(control_rate), float(max_error_um),
                           float(halved_step_max_error_um), float(change), float(threshold),
                           bool(measured), bool(measured and change <= threshold and robust),
                           "" if measured else note, float(roundoff_change), int(probes))


@dataclass(frozen=True)
class ClosedLoopResult:
    """Time series and metrics of one closed-loop run; one entry per control sample.

    Attributes
    ----------
    case : str
        ``case-i``, ``case-ii`` or ``case-iii`` [-].
    t : ndarray
        Sample times [s].
    r : ndarray
        Reference [m].
    y : ndarray
        Tip displacement about the bias position [m].
    y_measured : ndarray
        y + s + n, what the controller sees [m].
    e : ndarray
        Tracking error r - y [m].
    u : ndarray
        Controller output [A/m].
    H : ndarray
        Coil field H (total field H_0 + H); NaN in case i, which has no field [A/m].
    M : ndarray
        Magnetization of the rod (M_0 + u in case i) [A/m].
    d : ndarray
        Input disturbance d = (M - M_0) - u [A/m].
    metrics : MillingMetrics
        Tracking metrics.
    bias_field : float
        H_0 [A/m].
    bias_magnetization : float
        M_0 [A/m].
    scale_factor : float
        kappa used in case iii (computed for every case) [1].
    control_rate : float
        Sample rate [Hz].
    forward_evaluations : int
        Forward-model evaluations made by the inverse filter [-].
    wall_time : float
        Wall-clock time of the sample loop [s].
    extra : dict
        Free-form additions [-].
    convergence : StepConvergence or None
        The halved-step check, where the orchestration ran it [-].
    diagnostics : ErrorDiagnostics or None
        Quarter-stroke peaks and dominant error frequencies [-].
    settled : SettledMetrics or None
        Peak and RMS at the periodic steady state, where the orchestration ran the
        long run (:mod:`hystctl.simulation.settled`) [-].
    ensemble : Ensemble or None
        The ensemble over tone phase, initial-state round-off and control rate, where
        the orchestration ran it (:mod:`hystctl.simulation.ensemble`) [-].
    learning : LearningMetrics or None
        With a repetitive part: the peak per stroke period and the periods it took to
        stay within the tolerance (:mod:`hystctl.simulation.learning`); ``metrics``
        then judges the milling phase after its learning periods [-].
    """

    case: str
    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    y_measured: np.ndarray
    e: np.ndarray
    u: np.ndarray
    H: np.ndarray
    M: np.ndarray
    d: np.ndarray
    metrics: MillingMetrics
    bias_field: float
    bias_magnetization: float
    scale_factor: float
    control_rate: float
    forward_evaluations: int
    wall_time: float
    extra: dict = field(default_factory=dict)
    convergence: StepConvergence | None = None
    diagnostics: ErrorDiagnostics | None = None
    settled: SettledMetrics | None = None
    ensemble: Ensemble | None = None
    learning: LearningMetrics | None = None

    @property
    def unstable(self) -> bool:
        return self.metrics.unstable

    @property
    def verdict(self) -> str:
        """Pass / fail against the tolerance, stated only where it is a result.

        The ensemble's verdict where one was run; else ``unstable`` for a diverged
        run, ``undetermined`` for a run whose halved-step check did not show it
        converged (one member of a non-converged run is not a result), and
        ``pass`` / ``fail`` from the windowed peak otherwise.
        """
        if self.ensemble is not None:
            return self.ensemble.verdict
        if self.unstable:
            return UNSTABLE
        if self.convergence is not None and not self.convergence.converged:
            return UNDETERMINED
        return single_verdict(self.metrics.meets_tolerance, False)

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second of the sample loop [1]."""
        simulated = self.t.size / self.control_rate
        return simulated / self.wall_time if self.wall_time > 0 else math.inf


@dataclass(frozen=True)
class TrackingTrace:
    """What a tracking figure draws of a run: r, y and e over time, and the peak.

    A run of the run engine returns this (as plain data, :meth:`as_dict`) instead of
    its whole :class:`ClosedLoopResult`, thinned to at most ``points`` samples by a
    fixed stride; the metrics are the run's own, from every sample.

    Attributes
    ----------
    t, r, y, e : ndarray
        Sample times [s], reference [m], position [m], error r - y [m].
    tolerance_um, max_error_um, rms_error_um : float
        The tolerance and the run's milling peak and RMS error [um].
    unstable : bool
        Whether the run diverged (stopped early) [-].
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    e: np.ndarray
    tolerance_um: float
    max_error_um: float
    rms_error_um: float
    unstable: bool

    @classmethod
    def of(cls, result: ClosedLoopResult, points: int | None = None) -> TrackingTrace:
        """The trace of ``result``, every ``ceil(n / points)``-th sample (None: all)."""
        step = 1 if not points else max(1, math.ceil(result.t.size / points))
        m = result.metrics
        return cls(result.t[::step], result.r[::step], result.y[::step], result.e[::step],
                   m.tolerance_um, m.max_error_um, m.rms_error_um, bool(m.unstable))

    def as_dict(self) -> dict[str, Any]:
        return {"t": self.t, "r": self.r, "y": self.y, "e": self.e,
                "tolerance_um": self.tolerance_um, "max_error_um": self.max_error_um,
                "rms_error_um": self.rms_error_um, "unstable": self.unstable}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrackingTrace:
        """Inverse of :meth:`as_dict` (null samples, JSON's NaN, read back as NaN)."""
        def arr(v: Any) -> np.ndarray:
            return np.array([math.nan if x is None else x for x in v], dtype=float)

        def num(v: Any) -> float:
            return math.nan if v is None else float(v)

        return cls(arr(data["t"]), arr(data["r"]), arr(data["y"]), arr(data["e"]),
                   num(data["tolerance_um"]), num(data["max_error_um"]),
                   num(data["rms_error_um"]), bool(data["unstable"]))


def milling_metrics(t: np.ndarray, e: np.ndarray, d: np.ndarray,
                    reference: ReferenceTrajectory, tolerance: float, unstable: bool,
                    stopped_at: float, start: float | None = None) -> MillingMetrics:
    """Metrics over the milling phase after its first period (or from ``start`` [s], a
    repetitive part's judged window) and over the hold."""
    masks = reference.phase_masks(t)
    win = masks["metrics"] if start is None else masks["metrics"] & (t >= start)
    if unstable or not np.any(win):
        peak = rms = dmax = math.nan
    else:
        peak = float(np.max(np.abs(e[win]))) * 1e6
        rms = float(np.sqrt(np.mean(e[win] ** 2))) * 1e6
        dmax = float(np.nanmax(np.abs(d[win])))
    hold = masks["hold"]
    hold_peak = float(np.max(np.abs(e[hold]))) * 1e6 if np.any(hold) else math.nan
    meets = (not unstable) and math.isfinite(peak) and peak <= tolerance * 1e6
    return MillingMetrics(peak, rms, hold_peak, bool(meets), tolerance * 1e6, bool(unstable),
                          float(stopped_at), dmax)
