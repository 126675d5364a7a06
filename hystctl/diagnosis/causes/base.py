"""The record every cause fills in (:class:`Cause`), its extra parameters and the shared
testability checks and data units its bounds are drawn in.

A cause is one module of :mod:`hystctl.diagnosis.causes` (or a plugin registered with
:func:`hystctl.diagnosis.catalogue.register`).  Besides its parameters, bounds,
fingerprint and testability, a :class:`Cause` states the capabilities the pipeline asks
about instead of comparing names: the channel it changes, whether it changes the static
density or the relay dynamics, the bases it is tested on, the cause it pairs with, its
model-free evidence score, its plausibility checks, its refit policy and its step in the
model (see the attributes).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from hystctl.diagnosis.coordinates import Bounds, dwell_segments
from hystctl.diagnosis.fingerprints import Fingerprint, Signals, drive_frequencies
from hystctl.diagnosis.loops import closed_cycles, same_path_groups, symmetric_drive
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel

#: The strain channel: a cause acting on it changes only the strain law lambda(M).
STRAIN = "strain"
#: The magnetization channel (every cause but a strain law).
MAGNETIZATION = "magnetization"


@dataclass(frozen=True)
class ExtraParameter:
    """An extension parameter: name, unit and bounds relative to the data."""

    name: str
    unit: str
    bounds: Callable[[Sequence[Experiment], dict[str, float], Fingerprint], Bounds]


@dataclass(frozen=True)
class Control:
    """A cause's negative control: its fitted model with what is distinctive of the cause
    taken out, which the cause's gain must beat (the rule's step 4b,
    :func:`~hystctl.diagnosis.stages.rule.against_control`).

    Attributes
    ----------
    what : str
        What the control does, in words (the reference of its judgement) [-].
    variants : callable
        ``variants(experiments)``: {label: {file index: argument}}, for each variant
        the files it changes and the argument ``predict`` takes for each; a file no
        variant changes is left out of the comparison [-].
    predict : callable
        ``predict(model, experiment, argument)``: the control's M of one changed file
        [A/m].
    refutes : bool
        The control takes out one consequence of the cause, not all of its physics (a
        creep's drift in the holds; its reshaping of the driven loops stays): the row
        need not beat it, but fails where the control beats the row by the same test
        (the held-out data refute that consequence) [-].
    """

    what: str
    variants: Callable[[Sequence[Experiment]], Mapping[str, Mapping[int, object]]]
    predict: Callable[[HysteresisModel, Experiment, object], np.ndarray]
    refutes: bool = False


@dataclass(frozen=True)
class Cause:
    """One catalogue entry.

    Attributes
    ----------
    name : str
        Cause name, e.g. ``"rate_dependence"`` [-].
    needs : str
        The data it needs, in words [-].
    fingerprint_name : str
        What the fingerprint statistic is [-].
    extension : str
        The model extension [-].
    extra : tuple of ExtraParameter
        Parameters the extension adds [-].
    replaces : tuple of str
        Base parameters it replaces (e.g. the lognormal spread replaces the width) [-].
    extend : callable or None
        A registered cause's model: ``extend(model, values)`` wraps the model built so far
        with the effect at ``values`` (its extra parameters) [-].  The built-in causes
        bring ``step`` instead.
    plausible : callable or None
        ``plausible(values, experiments)``: its physical-plausibility complaints (empty
        when plausible), contrary evidence for the rule [-].
    inject : callable or None
        ``inject(experiment, values)``: the experiment with the effect put in (the
        generator hook of :func:`hystctl.diagnosis.synthetic.generate`) [-].
    truth : callable or None
        ``truth(rng, experiments)``: the effect's values for a generated set [SI].
    channel : str
        The channel it changes: :data:`MAGNETIZATION` or :data:`STRAIN` (a strain law:
        the M parameters stay, the law is a linear fit and is judged at the measured
        M) [-].
    kind : str
        ``"static"`` (a static density), ``"dynamic"`` (the relay dynamics) or ``""``;
        one model holds at most one of each [-].
    parametric_only : bool
        Needs the parametric densities (the thermal kernel): it combines with no
        nonparametric density and is not tested on one's fixed weights [-].
    general_density : bool
        The general (nonparametric) density itself: a static base, not an extension [-].
    on_nonparametric : bool
        Tested again on the accepted general density's fixed weights [-].
    joint_density : str
        The joint density refit it joins where the HEM cannot carry it (``"dynamic"``,
        ``"thermal"``: :mod:`hystctl.diagnosis.dynamic_density`; ``"offset"``,
        ``"delay"``: :mod:`hystctl.diagnosis.sensor_density`), or ``""``.
    pair : str
        The cause refitted together with it when both are nominated (one lag, two
        explanations), or ``""`` [-].
    lag : str
        Its signature in the model-free lag test (``"dynamic"``: the lag grows with the
        rate; ``"delay"``: a constant time lag), or ``""`` [-].
    hold_drift : bool
        Its fingerprint is the drift at a held field, which only a time-dependent
        model removes [-].
    generic_fingerprint : bool
        Its fingerprint is generic (static structure, a mean residual): it keeps the
        higher nomination bar [-].
    evidence : callable or None
        ``evidence(groups, holds, centre)``: its model-free evidence score (z-like) from
        the rate groups, hold drifts and loop centre of
        :func:`hystctl.diagnosis.evidence.collect` [1].
    family : mapping or None
        Members fitted one by one, each with its own extra parameters (the rate family:
        classical, excess, both); the lowest training BIC wins [-].
    fit : str
        Its refit: ``"iterative"`` (the M parameters with the extra ones), ``"linear"``
        (a strain law by linear least squares on the base's M) or ``"density"`` (relay
        weights by NNLS) [-].
    starts : callable or None
        ``starts(base_values, log_spreads)``: its own starts instead of the base's
        solution with the extra parameters at their bounds' starts [SI].
    retry_starts : callable or None
        ``retry_starts(train, log_spreads)``: more starts, tried when the refit ends no
        better than the base (see :func:`hystctl.diagnosis.catalogue.refit_failure`)
        [SI].
    scan : callable or None
        ``scan(train, base_values, density, quadrature)``: more extra parameters with
        their bounds and scanned starts ({name: (Bounds, start)}) [SI].
    max_restarts : int or None
        A cap on the restarts after the best start (an expensive model) [-].
    to_base : callable or None
        ``to_base(values)``: its fitted values mapped to the base's coordinates (a density
        that replaces the base's) [SI].
    static_density : callable or None
        ``static_density(values, quadrature)``: the parametric HEM parameters of its
        static density [SI].
    step : callable or None
        ``step(model, values, params, quadrature)``: the built-in model with the effect
        added to ``model`` (``params``: the parametric static base, or None) [-].
    order : int
        Where ``step`` acts when causes compose: density, dynamics, strain law, sensor
        delay, sensor offset [-].
    strain_of_true_m : bool
        The strain follows the true magnetization, not the reading (a sensor's effect
        on M only) [-].
    shows_in : callable or None
        ``shows_in(experiment, experiments)``: is ``experiment`` one of the files its
        physics confines the effect to (creep: the holds, where a static model predicts
        no change; a coercivity distribution's shape: the minor loops, where a density
        fitted to the large loops is carried over; a delay or a dynamic loss: the fastest
        drives, their change of M proportional to the rate)?  The rule lets such a
        cause's gain rest on one of those files (``None``: on no single file) [-].
    control : Control or None
        Its negative control (:class:`Control`): the fitted model with what is
        distinctive of the cause taken out (a rate effect's change with the drive rate:
        :data:`RATE_CONTROL`).  Its gain must come from there: the rule also compares
        the row with its control [-].
    """

    name: str
    needs: str
    fingerprint_name: str
    extension: str
    extra: tuple[ExtraParameter, ...]
    fingerprint: Callable[[Sequence[Signals]], Fingerprint]
    testable: Callable[[Sequence[Experiment], Sequence[Experiment]], str | None]
    replaces: tuple[str, ...] = ()
    extend: Callable[[HysteresisModel, dict[str, float]], HysteresisModel] | None = None
    plausible: Callable[[dict[str, float], Sequence[Experiment]], list[str]] | None = None
    inject: Callable[[Experiment, dict[str, float]], Experiment] | None = None
    truth: Callable[[np.random.Generator, Sequence[Experiment]], dict[str, float]] | None = None
    channel: str = MAGNETIZATION
    kind: str = ""
    parametric_only: bool = False
    general_density: bool = False
    on_nonparametric: bool = False
    joint_density: str = ""
    pair: str = ""
    lag: str = ""
    hold_drift: bool = False
    generic_fingerprint: bool = False
    evidence: Callable[..., float] | None = None
    family: Mapping[str, tuple[ExtraParameter, ...]] | None = None
    fit: str = "iterative"
    starts: Callable[..., list[dict[str, float]]] | None = None
    retry_starts: Callable[..., list[dict[str, float]]] | None = None
    scan: Callable[..., dict] | None = None
    max_restarts: int | None = None
    to_base: Callable[[dict[str, float]], dict[str, float]] | None = None
    static_density: Callable[..., object] | None = None
    step: Callable[..., HysteresisModel] | None = None
    order: int = 0
    strain_of_true_m: bool = False
    shows_in: Callable[[Experiment, Sequence[Experiment]], bool] | None = None
    control: Control | None = None


MINOR_LOOP = 0.9
"""A file whose field span is under this fraction of the widest file's is a minor loop
(the sweep's minor loops span 27-45 % of the major loop's; a noisy field channel widens a
span by a few per cent) [1]."""


def in_holds(e: Experiment, experiments: Sequence[Experiment]) -> bool:
    """``e`` holds its field somewhere (:func:`~hystctl.diagnosis.coordinates.dwell_segments`)."""
    return e.time is not None and bool(dwell_segments(e))


def in_minor_loops(e: Experiment, experiments: Sequence[Experiment]) -> bool:
    """``e`` is a minor loop: its field spans under :data:`MINOR_LOOP` of the widest
    file's."""
    widest = max(float(np.ptp(x.field)) for x in experiments)
    return float(np.ptp(e.field)) < MINOR_LOOP * widest


def centred_loops(experiments: Sequence[Experiment]) -> list[int]:
    """Indices of the periodic loops centred on H = 0 that are not minor loops among the
    periodic ones: where a material's zero shows free of history (a minor loop's centre
    depends on the branch it was entered from; a symmetric minor loop of a Bouc-Wen null
    sits 1.5-48 kA/m off M = 0, its major loops within noise of it) [-]."""
    periodic = [k for k, e in enumerate(experiments) if closed_cycles(e.field)]
    loops = [experiments[k] for k in periodic]
    return [k for k in periodic if symmetric_drive(experiments[k])
            and not in_minor_loops(experiments[k], loops)]


FASTEST_DRIVE = 0.5
"""A file whose drive rate is at least this fraction of the fastest file's is one of the
fastest drives, where a rate-proportional effect shows (a delay's and the classical
loss's change of M scale with dM/dt, the excess loss's with its root: at half the rate
they are half, 0.7, of the largest; at the sweep's 1/4/16 Hz only the 16 Hz loop is
one, at 100-200 Hz the loops from 100 Hz up) [1]."""


def drive_rate(e: Experiment) -> float:
    """The file's drive rate, robust to a noisy field channel: the 95th percentile of
    |H(t + s) - H(t)| / s over a stride of 1 % of the record (a field step of a few
    samples' noise is then a small part of the change) [A/(m s)]; 0 untimed."""
    if e.time is None or len(e) < 3:
        return 0.0
    h, t = np.asarray(e.field, dtype=float), np.asarray(e.time, dtype=float)
    s = max(1, h.size // 100)
    dt = t[s:] - t[:-s]
    ok = dt > 0
    if not np.any(ok):
        return 0.0
    return float(np.quantile(np.abs(h[s:] - h[:-s])[ok] / dt[ok], 0.95))


def at_fastest_drive(e: Experiment, experiments: Sequence[Experiment]) -> bool:
    """``e`` is one of the fastest drives: its :func:`drive_rate` is at least
    :data:`FASTEST_DRIVE` of the largest (a rate-proportional effect's files)."""
    top = max(drive_rate(x) for x in experiments)
    return top > 0 and drive_rate(e) >= FASTEST_DRIVE * top


def needs_time(all_e, train) -> str | None:
    if not all(e.time is not None for e in all_e):
        return "needs time stamps (a t column) in every file"
    return None


def needs_frequencies(all_e, train) -> str | None:
    msg = needs_time(all_e, train)
    if msg:
        return msg
    if len(drive_frequencies(all_e)) < 2:
        return "needs periodic drives at two or more frequencies (frequency_Hz metadata)"
    return None


def needs_dwell(all_e, train) -> str | None:
    msg = needs_time(all_e, train)
    if msg:
        return msg
    if not any(dwell_segments(e) for e in train):
        return "needs a dwell (field held for 20 or more samples) in the training files"
    return None


def needs_strain(all_e, train) -> str | None:
    if not all(e.strain is not None for e in all_e):
        return "needs strain in every file"
    return None


def always(all_e, train) -> str | None:
    return None


def needs_two_training(all_e, train) -> str | None:
    if len(train) < 2:
        return "needs two or more training files (the penalty is chosen by leaving one out)"
    return None


def min_dt(es) -> float:
    """The shortest sample step of the timed files [s]."""
    return min(float(np.min(np.diff(e.time))) for e in es if e.time is not None)


def fastest_frequency(experiments: Sequence[Experiment]) -> float | None:
    """The largest drive frequency of the files, or None (untimed) [Hz]."""
    freqs = [e.frequency for e in experiments if e.frequency]
    return max(freqs) if freqs else None


def all_magnetization(experiments: Sequence[Experiment]) -> np.ndarray:
    """Every file's M, concatenated [A/m]."""
    return np.concatenate([np.asarray(e.magnetization, dtype=float) for e in experiments])


def _rate_variants(experiments: Sequence[Experiment]) -> dict[str, dict[int, float]]:
    """Each drive rate of the loops along a field path driven at two or more rates
    (:func:`~hystctl.diagnosis.loops.same_path_groups`, where a change with the rate is
    observed; a loop with no partner at another rate is left out, its misfit being
    static), and the loops at another rate it drives at it."""
    files = sorted(k for g in same_path_groups(experiments) for k in g)
    rates = sorted({float(experiments[k].frequency) for k in files})
    return {f"{f:g} Hz": {k: f for k in files
                          if not math.isclose(experiments[k].frequency, f, rel_tol=1e-9)}
            for f in rates}


def _at_rate(model: HysteresisModel, e: Experiment, frequency: float) -> np.ndarray:
    """M of the periodic file ``e`` driven at ``frequency``: its time axis scaled by
    f_e / frequency [A/m]."""
    return model.magnetization(e.field, np.asarray(e.time, dtype=float)
                               * (e.frequency / frequency))


RATE_CONTROL = Control(
    "the same model with each loop of a field path driven at the set's other rates",
    _rate_variants, _at_rate)
"""The negative control of a change with the drive rate (a dynamic loss, a sensor
delay): an extra term that only reshapes the static loop predicts as well at any one
rate."""
