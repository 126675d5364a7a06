"""The catalogue of physical causes: data needed, fingerprint, extension, bounds.

Every entry names one physical effect the quasi-static HEM (14) leaves out,
the data without which it cannot be tested, a *fingerprint* statistic computed
from a model's residuals (a z-like number: large when the effect is present and
unexplained), and how to build the extended model with its extra parameters.

Here: the records (:class:`Cause`, :class:`ExtraParameter`), the testability
checks and bounds, the registry (:data:`CATALOGUE`, :func:`register`,
:func:`unregister`, :func:`candidates`, :func:`plugin_complaints`), the
composition of causes, :func:`build_model` and :func:`refit_failure`.  Moved
out, and re-exported here (``__all__``): the signals of a model prediction, the
:class:`~hystctl.diagnosis.fingerprints.Fingerprint` record and every cause's
fingerprint (:mod:`hystctl.diagnosis.fingerprints`, where each is described);
the coercive moments and the lognormal starts (:mod:`hystctl.diagnosis.lognormal`);
the base model's first guess (:mod:`hystctl.diagnosis.guess`).  The base
coordinates and :class:`~hystctl.diagnosis.coordinates.Bounds` are those of
:mod:`hystctl.diagnosis.coordinates`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hystctl.diagnosis.coordinates import (
    BASE_NAMES,
    DIAGNOSIS_QUADRATURE,
    STRAIN_NAME,
    Bounds,
    dwell_segments,
    hem_parameters,
)
from hystctl.diagnosis.fingerprints import (
    Fingerprint,
    Signals,
    drive_frequencies,
    dwell_drift,
    fingerprint_delay,
    fingerprint_lognormal,
    fingerprint_offset,
    fingerprint_quartic,
    fingerprint_rate,
    fingerprint_thermal,
    signals,
    static_structure,
)
from hystctl.diagnosis.guess import EXCURSION_TIE, initial_guess, widest_file
from hystctl.diagnosis.lognormal import (
    _base_moments,
    coercive_moments,
    global_lognormal_starts,
    lognormal_for_mean,
    lognormal_match,
    lognormal_start,
    lognormal_starts,
    params_truncation,
)
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.extensions import (
    DynamicLossHEM,
    QuarticMagnetostriction,
    SensorDelay,
    SensorOffset,
    quasi_static,
)
from hystctl.models.nonparametric import NonparametricRelayModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

__all__ = [
    # defined here
    "BUILT_IN", "CANDIDATES", "CATALOGUE", "CAUSES", "DENSITY_SHAPE", "DYNAMIC_CAUSES", "NONE",
    "RATE_FAMILY", "REFIT_TOLERANCE", "STATIC_CAUSES", "Cause", "ExtraParameter",
    "build_model", "candidates", "combinable", "combine", "max_rate", "parts",
    "plugin_complaints", "refit_failure", "register", "static_parameters", "tau_unit",
    "unregister",
    # hystctl.diagnosis.coordinates
    "BASE_NAMES", "DIAGNOSIS_QUADRATURE", "STRAIN_NAME", "Bounds", "dwell_segments",
    "hem_parameters",
    # hystctl.diagnosis.fingerprints
    "Fingerprint", "Signals", "drive_frequencies", "dwell_drift", "fingerprint_delay",
    "fingerprint_lognormal", "fingerprint_offset", "fingerprint_quartic", "fingerprint_rate",
    "fingerprint_thermal", "signals", "static_structure",
    # hystctl.diagnosis.guess
    "EXCURSION_TIE", "initial_guess", "widest_file",
    # hystctl.diagnosis.lognormal
    "coercive_moments", "global_lognormal_starts", "lognormal_for_mean", "lognormal_match",
    "lognormal_start", "lognormal_starts", "params_truncation",
]

CAUSES = (
    "rate_dependence",
    "thermal_relaxation",
    "lognormal_coercivity",
    "quartic_magnetostriction",
    "sensor_delay",
    "sensor_offset",
)
"""Catalogued causes, in table order; ``none`` is the answer when none is accepted."""

NONE = "none"

#: The general static density (nonparametric relay weights): a candidate besides the
#: catalogued causes, of which ``lognormal_coercivity`` is the parametric special case.
DENSITY_SHAPE = "density_shape"
CANDIDATES = CAUSES + (DENSITY_SHAPE,)
"""Every candidate the engine tests: the catalogue plus the general density."""


# --------------------------------------------------------------------------------------
# The catalogue
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExtraParameter:
    """An extension parameter: name, unit and bounds relative to the data."""

    name: str
    unit: str
    bounds: Callable[[Sequence[Experiment], dict[str, float], Fingerprint], Bounds]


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
        with the effect at ``values`` (its extra parameters) [-].  The built-in causes are
        built by :func:`build_model` itself.
    plausible : callable or None
        ``plausible(values, experiments)``: its physical-plausibility complaints (empty
        when plausible), contrary evidence for the rule [-].
    inject : callable or None
        ``inject(experiment, values)``: the experiment with the effect put in (the
        generator hook of :func:`hystctl.diagnosis.synthetic.generate`) [-].
    truth : callable or None
        ``truth(rng, experiments)``: the effect's values for a generated set [SI].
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


def _needs_time(all_e, train) -> str | None:
    if not all(e.time is not None for e in all_e):
        return "needs time stamps (a t column) in every file"
    return None


def _needs_frequencies(all_e, train) -> str | None:
    msg = _needs_time(all_e, train)
    if msg:
        return msg
    if len(drive_frequencies(all_e)) < 2:
        return "needs periodic drives at two or more frequencies (frequency_Hz metadata)"
    return None


def _needs_dwell(all_e, train) -> str | None:
    msg = _needs_time(all_e, train)
    if msg:
        return msg
    if not any(dwell_segments(e) for e in train):
        return "needs a dwell (field held for 20 or more samples) in the training files"
    return None


def _needs_strain(all_e, train) -> str | None:
    if not all(e.strain is not None for e in all_e):
        return "needs strain in every file"
    return None


def _always(all_e, train) -> str | None:
    return None


def _needs_two_training(all_e, train) -> str | None:
    if len(train) < 2:
        return "needs two or more training files (the penalty is chosen by leaving one out)"
    return None


def _min_dt(es) -> float:
    return min(float(np.min(np.diff(e.time))) for e in es if e.time is not None)


def tau_unit(es: Sequence[Experiment]) -> float:
    """The data's own unit of the loss time constant tau of H - tau dM/dt [s].

    tau dM/dt is a field, so tau scales as time x field / magnetization: one
    sample step times range(H) / range(M).  Bounds in this unit are the same
    for every material scale (a Terfenol-D set's unit is about dt / 8).
    """
    h_range = max(float(np.ptp(e.field)) for e in es)
    m_range = max(float(np.ptp(e.magnetization)) for e in es)
    return _min_dt(es) * h_range / max(m_range, 1e-300)


def _tau_bounds(es, base, fp) -> Bounds:
    # loop-widening time constant: from ~1e-6 of the data's unit to many of them
    unit = tau_unit(es)
    lo, hi = 1e-6 * unit, 1e4 * unit
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 1e-3 * unit
    return Bounds(init, lo, hi)


def max_rate(es) -> float:
    """Largest |dM/dt| of the timed data [A/(m s)] (moving samples only)."""
    out = 0.0
    for e in es:
        if e.time is None:
            continue
        dt = np.diff(e.time)
        ok = dt > 0
        if np.any(ok):
            out = max(out, float(np.percentile(np.abs(np.diff(e.magnetization)[ok] / dt[ok]),
                                               99)))
    return out or 1.0


def _excess_bounds(es, base, fp) -> Bounds:
    # excess-loss coefficient g: the dynamic field g |dM/dt|^(1/2) at the data's own
    # largest rate from 1e-7 to 0.5 of the field amplitude (a correction, not the loop)
    hmax = max(float(np.max(np.abs(e.field))) for e in es)
    hi = 0.5 * hmax / math.sqrt(max_rate(es))
    return Bounds(1e-3 * hi, 1e-7 * hi, hi)


def _delay_bounds(es, base, fp) -> Bounds:
    dt = _min_dt(es)
    lo, hi = 1e-3 * dt, 200.0 * dt
    init = fp.estimate if fp.estimate and lo < fp.estimate < hi else 0.5 * dt
    return Bounds(init, lo, hi)


def _quartic_bounds(es, base, fp) -> Bounds:
    mmax = max(float(np.max(np.abs(e.magnetization))) for e in es)
    zeta = base.get(STRAIN_NAME, 1e-15)
    span = 5.0 * zeta / mmax**2
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


def _lognormal_bounds(es, base, fp) -> Bounds:
    # start at the b that matches the mean and variance of the fitted normal (9)
    _, b = lognormal_match(*_base_moments(base))
    return Bounds(float(np.clip(b, 0.03, 1.5)), 0.01, 2.0)


def _offset_bounds(es, base, fp) -> Bounds:
    span = 0.2 * max(float(np.ptp(e.magnetization)) for e in es)
    init = fp.estimate if fp.estimate is not None and abs(fp.estimate) < span else 0.0
    return Bounds(init, -span, span, log=False)


CATALOGUE: dict[str, Cause] = {
    "rate_dependence": Cause(
        "rate_dependence", "time stamps and drives at two or more frequencies",
        "residual against chi dM/dt (loop widening ~ tau chi^2 dH/dt)",
        "DynamicLossHEM: relays driven by H - tau dM/dt - g sgn(dM/dt)|dM/dt|^(1/2) "
        "(classical, excess or both: RATE_FAMILY)",
        (ExtraParameter("time_constant", "s", _tau_bounds),),
        fingerprint_rate, _needs_frequencies,
    ),
    "thermal_relaxation": Cause(
        "thermal_relaxation", "time stamps and a dwell (field held)",
        "dwell drift against log time",
        "ThermalHEM: thermally activated kernel (5)-(6)",
        (),
        fingerprint_thermal, _needs_dwell,
    ),
    "lognormal_coercivity": Cause(
        "lognormal_coercivity", "M-H loops",
        "static residual structure against H on the slowest loops",
        "coercive density (10) instead of (9)",
        (ExtraParameter("log_spread", "1", _lognormal_bounds),),
        fingerprint_lognormal, _always, replaces=("coercive_width",),
    ),
    "quartic_magnetostriction": Cause(
        "quartic_magnetostriction", "strain",
        "strain residual at the measured M against M^4",
        "lambda = gamma_1 M^2 + gamma_2 M^4",
        (ExtraParameter("quartic_coefficient", "m^4/A^4", _quartic_bounds),),
        fingerprint_quartic, _needs_strain,
    ),
    "sensor_delay": Cause(
        "sensor_delay", "time stamps",
        "residual against dM/dt (constant time lag; cross-correlation lag)",
        "SensorDelay: output observed at t - tau_d",
        (ExtraParameter("delay", "s", _delay_bounds),),
        fingerprint_delay, _needs_time,
    ),
    "sensor_offset": Cause(
        "sensor_offset", "M-H loops",
        "mean residual",
        "SensorOffset: M_obs = M + offset",
        (ExtraParameter("offset", "A/m", _offset_bounds),),
        fingerprint_offset, _always,
    ),
    DENSITY_SHAPE: Cause(
        DENSITY_SHAPE, "two or more training files",
        "static residual structure against H on the slowest loops",
        "nonparametric relay weights on a coercive/interaction grid (NNLS, smoothness by "
        "cross-validation)",
        (),
        fingerprint_lognormal, _needs_two_training, replaces=BASE_NAMES,
    ),
}


BUILT_IN = tuple(CATALOGUE)
"""The causes :func:`build_model` builds itself; any other is a registered plugin [-]."""


def register(cause: Cause) -> None:
    """Add a cause to the catalogue: the engine tests it beside the built-in ones.

    The cause brings its own extra parameters and bounds, fingerprint, testability,
    model (``extend``), plausibility checks and generator hook (``inject``, ``truth``);
    the pipeline needs no change.  Raises ValueError for a name already taken, a name
    with ``+`` (the composition mark) or a cause without ``extend``.
    """
    if cause.name in CATALOGUE or "+" in cause.name or cause.name == NONE:
        raise ValueError(f"cause {cause.name!r}: the name is taken or not allowed")
    if cause.extend is None:
        raise ValueError(f"cause {cause.name!r}: a registered cause needs extend(model, "
                         "values)")
    CATALOGUE[cause.name] = cause


def unregister(name: str) -> None:
    """Remove a registered cause (a built-in one stays) [-]."""
    if name in BUILT_IN:
        raise ValueError(f"{name!r} is built in")
    CATALOGUE.pop(name, None)


def candidates() -> tuple[str, ...]:
    """Every candidate the engine tests: the built-in ones, then the registered [-]."""
    return tuple(CATALOGUE)


def plugin_complaints(cause: str, values: dict[str, float],
                      experiments: Sequence[Experiment]) -> list[str]:
    """The registered parts' own plausibility complaints [-]."""
    out: list[str] = []
    for p in parts(cause):
        entry = CATALOGUE.get(p)
        if entry is not None and p not in BUILT_IN and entry.plausible is not None:
            out += entry.plausible(values, experiments)
    return out


#: The rate-dependence family (Bertotti's dynamic field, doi:10.1109/20.43994): the
#: extra parameters each member fits.  ``classical``: H - tau dM/dt (eddy currents);
#: ``excess``: H - g sgn(dM/dt) |dM/dt|^(1/2) (domain-wall dynamics); ``both``.
RATE_FAMILY: dict[str, tuple[ExtraParameter, ...]] = {
    "classical": (ExtraParameter("time_constant", "s", _tau_bounds),),
    "excess": (ExtraParameter("excess_coefficient", "(A/m) (A/(m s))^(-1/2)",
                              _excess_bounds),),
}
RATE_FAMILY["both"] = RATE_FAMILY["classical"] + RATE_FAMILY["excess"]

#: Causes that change the static (rate-independent) loop: at most one per model.
STATIC_CAUSES = ("lognormal_coercivity", DENSITY_SHAPE)
#: Causes that change the relay dynamics: at most one per model.
DYNAMIC_CAUSES = ("rate_dependence", "thermal_relaxation")


def parts(cause: str) -> tuple[str, ...]:
    """The causes of a composed name, e.g. ``"rate_dependence+sensor_delay"`` [-]."""
    return () if cause == NONE else tuple(cause.split("+"))


def combine(*causes: str) -> str:
    """The composed name of several causes, in catalogue order [-]."""
    order = {c: k for k, c in enumerate(CATALOGUE)}
    names = sorted({p for c in causes for p in parts(c)}, key=lambda c: order.get(c, 99))
    return "+".join(names) or NONE


def combinable(*causes: str) -> bool:
    """Can one model hold all these causes?  At most one static change (a density) and
    one dynamic change (rate or thermal); the thermal kernel needs the parametric
    densities, so it does not combine with the nonparametric density."""
    ps = {p for c in causes for p in parts(c)}
    return (len(ps & set(STATIC_CAUSES)) <= 1 and len(ps & set(DYNAMIC_CAUSES)) <= 1
            and not {"thermal_relaxation", DENSITY_SHAPE} <= ps)


def static_parameters(cause: str, values: dict[str, float],
                      quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE) -> HEMParameters:
    """The parametric static base of a (composed) cause at ``values``: the normal
    coercive density (9), or the lognormal (10) where ``lognormal_coercivity`` is a part."""
    if "lognormal_coercivity" in parts(cause):
        v = dict(values)
        v.setdefault("coercive_width", 1.0)
        return hem_parameters(v, "lognormal", values["log_spread"], quadrature)
    return hem_parameters(values, "normal", 0.5, quadrature)


def build_model(
    cause: str, values: dict[str, float], quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE,
    static: HysteresisModel | None = None,
) -> HysteresisModel:
    """The base model (``cause == "none"``) or a (composed) cause's extension at ``values``.

    ``static`` is the relay model to extend instead of the HEM built from ``values``
    (the nonparametric density of :mod:`hystctl.models.nonparametric`, for causes
    tested on that static base); ``density_shape`` needs it.  Composed causes
    (:func:`combine`) stack: the static density, then the dynamics (rate or
    thermal), then the strain law, the sensor delay and the sensor offset.
    """
    ps = set(parts(cause))
    unknown = ps - set(CATALOGUE)
    if unknown:
        raise KeyError(f"unknown cause {sorted(unknown)[0]!r}; known: {', '.join(CATALOGUE)}")
    if not combinable(cause):
        raise ValueError(f"{cause}: these causes do not combine in one model")
    if static is None and DENSITY_SHAPE in ps:
        raise ValueError("density_shape needs the fitted nonparametric relay model (static=)")
    params = None
    if static is not None:
        # the strain law's zeta is the values' (a refit's strain fit sets it), not the
        # one the relay model was built with
        model = (static.with_coupling(values[STRAIN_NAME])
                 if STRAIN_NAME in values and isinstance(static, NonparametricRelayModel)
                 else static)
    else:
        params = static_parameters(cause, values, quadrature)
        model = quasi_static(params, quadrature)
    if "thermal_relaxation" in ps:
        from hystctl.diagnosis.thermal import build_thermal

        model = build_thermal(params, quadrature, values,
                              model if isinstance(model, NonparametricRelayModel) else None)
    elif "rate_dependence" in ps:
        model = DynamicLossHEM(model, values.get("time_constant", 0.0),
                               values.get("excess_coefficient", 0.0))
    if "quartic_magnetostriction" in ps:
        model = QuarticMagnetostriction(model, values["quartic_coefficient"])
    if "sensor_delay" in ps:
        model = SensorDelay(model, values["delay"])
    if "sensor_offset" in ps:
        model = SensorOffset(model, values["offset"])
    for p in parts(cause):
        if p not in BUILT_IN:
            model = CATALOGUE[p].extend(model, values)
    return model


#: A refit whose training cost exceeds the base's by more than this (relative)
#: failed: it could not reach what its own start (the base solution mapped in)
#: nearly achieves [1].  Far above round-off of the cost (1e-9, COST_TIE) and far
#: below the changes a cause makes (a fingerprint of 2 noise sigmas is percents).
REFIT_TOLERANCE = 1e-3


def refit_failure(cost: float, base_cost: float) -> str | None:
    """The reason a refit is an optimizer failure, or None (issue 10, item 5).

    Every extension's starts include the base solution mapped into it, so its
    training cost ``cost`` can come out above the base's ``base_cost`` only when
    the optimizer stopped in a worse minimum (or the mapping is not exact, as
    for the lognormal density, and no start got closer).  That says nothing
    about the cause: it is reported as a failed fit, never as evidence [-].
    """
    if not (math.isfinite(cost) and cost <= base_cost * (1.0 + REFIT_TOLERANCE)):
        return (f"optimizer failure: the refit's training cost {cost:.6g} exceeds the base "
                f"model's {base_cost:.6g} (by {cost / max(base_cost, 1e-300) - 1.0:+.2%}) "
                "although its "
                "starts include the base solution; no evidence either way")
    return None
