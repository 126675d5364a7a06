"""The catalogue of physical causes: data needed, fingerprint, extension, bounds.

Every entry names one physical effect the quasi-static HEM (14) leaves out,
the data without which it cannot be tested, a *fingerprint* statistic computed
from a model's residuals (a z-like number: large when the effect is present and
unexplained), and how to build the extended model with its extra parameters.

Each built-in cause is one module of :mod:`hystctl.diagnosis.causes` (its record
:class:`~hystctl.diagnosis.causes.base.Cause`, parameters, bounds, refit policy,
evidence score, plausibility checks and model step).  Here: the registry
(:data:`CATALOGUE`, :func:`register`, :func:`unregister`, :func:`candidates`,
:func:`plugin_complaints`), the
capability queries that stand in for comparing names (:func:`with_capability`,
:func:`has_part`, ...), the composition of causes, :func:`build_model` and
:func:`refit_failure`.  Moved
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
from collections.abc import Sequence

from hystctl.diagnosis.causes import BUILT_IN_CAUSES
from hystctl.diagnosis.causes.base import STRAIN, Cause, ExtraParameter
from hystctl.diagnosis.causes.rate_dependence import max_rate, tau_unit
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
from hystctl.models.extensions import quasi_static
from hystctl.models.nonparametric import NonparametricRelayModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

__all__ = [
    # defined here
    "BUILT_IN", "CANDIDATES", "CATALOGUE", "CAUSES", "DENSITY_SHAPE", "DYNAMIC_CAUSES", "NONE",
    "RATE_FAMILY", "REFIT_TOLERANCE", "STATIC_CAUSES", "Cause", "ExtraParameter",
    "build_model", "by_lag", "candidates", "changes_strain_law", "combinable", "combine",
    "complaints", "controls_of", "entry", "extra_of", "has_part", "is_compound",
    "is_general_density", "max_rate",
    "paired", "parts", "plugin_complaints", "strain_only", "with_capability",
    "refit_failure", "register", "static_parameters", "tau_unit",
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

CATALOGUE: dict[str, Cause] = {c.name: c for c in BUILT_IN_CAUSES}
"""Every cause the engine tests, by name: the built-in ones (one module each in
:mod:`hystctl.diagnosis.causes`, in table order), then the registered plugins."""

BUILT_IN = tuple(CATALOGUE)
"""The built-in causes (their model steps are their own ``step``); any other is a
registered plugin [-]."""

NONE = "none"

#: The general static density (nonparametric relay weights): a candidate besides the
#: catalogued causes, of which ``lognormal_coercivity`` is the parametric special case.
DENSITY_SHAPE = next(c.name for c in BUILT_IN_CAUSES if c.general_density)
CAUSES = tuple(c.name for c in BUILT_IN_CAUSES if not c.general_density)
"""Catalogued causes, in table order; ``none`` is the answer when none is accepted."""
CANDIDATES = CAUSES + (DENSITY_SHAPE,)
"""Every candidate the engine tests: the catalogue plus the general density."""


def entry(cause: str) -> Cause | None:
    """The record of a single (not composed) cause, or None [-]."""
    return CATALOGUE.get(cause)


def with_capability(attribute: str, names: Sequence[str] | None = None) -> tuple[str, ...]:
    """The causes (of ``names``, default the catalogue, in its order) whose record has
    ``attribute`` set (true, non-empty) [-]."""
    pool = tuple(CATALOGUE) if names is None else tuple(names)
    return tuple(n for n in pool if n in CATALOGUE and getattr(CATALOGUE[n], attribute))


def has_part(cause: str, attribute: str) -> bool:
    """Does any part of the (composed) ``cause`` have ``attribute`` set [-]?"""
    return bool(with_capability(attribute, parts(cause)))


def is_general_density(cause: str) -> bool:
    """Is ``cause`` the general (nonparametric) density alone [-]?"""
    e = CATALOGUE.get(cause)
    return e is not None and e.general_density


def strain_only(cause: str) -> bool:
    """Does ``cause`` change the strain law alone (a single strain-channel cause) [-]?"""
    return len(parts(cause)) == 1 and changes_strain_law(cause)


def changes_strain_law(cause: str) -> bool:
    """Is any part of ``cause`` a strain law (the strain channel) [-]?"""
    return any(p in CATALOGUE and CATALOGUE[p].channel == STRAIN for p in parts(cause))


def paired(cause: str) -> str:
    """The cause refitted together with ``cause`` when both are nominated, or "" [-]."""
    e = CATALOGUE.get(cause)
    return e.pair if e is not None else ""


def by_lag(signature: str) -> str:
    """The cause whose model-free lag signature is ``signature`` [-]."""
    return next(n for n, c in CATALOGUE.items() if c.lag == signature)


def extra_of(cause: str, variant: str = "") -> tuple[ExtraParameter, ...]:
    """The extra parameters of a single cause's ``variant`` (a family member; the
    first member when none is given) [-]."""
    e = CATALOGUE[cause]
    if e.family:
        return e.family[variant or next(iter(e.family))]
    return e.extra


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


def complaints(cause: str, values: dict[str, float],
               experiments: Sequence[Experiment]) -> list[str]:
    """Every part's own plausibility complaints, part by part (built-in and registered
    alike) [-]."""
    out: list[str] = []
    for p in parts(cause):
        e = CATALOGUE.get(p)
        if e is not None and e.plausible is not None:
            out += e.plausible(values, experiments)
    return out


def plugin_complaints(cause: str, values: dict[str, float],
                      experiments: Sequence[Experiment]) -> list[str]:
    """The registered parts' own plausibility complaints [-]."""
    out: list[str] = []
    for p in parts(cause):
        e = CATALOGUE.get(p)
        if e is not None and p not in BUILT_IN and e.plausible is not None:
            out += e.plausible(values, experiments)
    return out


#: The rate-dependence family (:data:`hystctl.diagnosis.causes.rate_dependence.RATE_FAMILY`).
RATE_FAMILY = next(c.family for c in BUILT_IN_CAUSES if c.family)

#: Causes that change the static (rate-independent) loop: at most one per model.
STATIC_CAUSES = tuple(c.name for c in BUILT_IN_CAUSES if c.kind == "static")
#: Causes that change the relay dynamics: at most one per model.
DYNAMIC_CAUSES = tuple(c.name for c in BUILT_IN_CAUSES if c.kind == "dynamic")


def parts(cause: str) -> tuple[str, ...]:
    """The causes of a composed name, e.g. ``"rate_dependence+sensor_delay"`` [-]."""
    return () if cause == NONE else tuple(cause.split("+"))


def confined_to(cause: str, experiments: Sequence[Experiment]) -> tuple[bool, ...]:
    """For each experiment: is it one of the files the physics of ``cause`` (any of its
    parts) confines its effect to (:attr:`~hystctl.diagnosis.causes.base.Cause.shows_in`)?"""
    tests = [c.shows_in for p in parts(cause) if (c := entry(p)) is not None and c.shows_in]
    return tuple(any(t(e, experiments) for t in tests) for e in experiments)


def controls_of(cause: str) -> tuple:
    """The distinct negative controls of the parts of ``cause``
    (:attr:`~hystctl.diagnosis.causes.base.Cause.control`) [-]."""
    found = [c.control for p in parts(cause) if (c := entry(p)) is not None and c.control]
    return tuple(dict.fromkeys(found))


def combine(*causes: str) -> str:
    """The composed name of several causes, in catalogue order [-]."""
    order = {c: k for k, c in enumerate(CATALOGUE)}
    names = sorted({p for c in causes for p in parts(c)}, key=lambda c: order.get(c, 99))
    return "+".join(names) or NONE


def combinable(*causes: str) -> bool:
    """Can one model hold all these causes?  At most one static change (a density) and
    one dynamic change (rate or thermal); a cause that needs the parametric densities
    (the thermal kernel) does not combine with the nonparametric density."""
    ps = {p for c in causes for p in parts(c)}
    known = [CATALOGUE[p] for p in ps if p in CATALOGUE]
    return (sum(c.kind == "static" for c in known) <= 1
            and sum(c.kind == "dynamic" for c in known) <= 1
            and not (any(c.parametric_only for c in known)
                     and any(c.general_density for c in known)))


def is_compound(effect: str) -> bool:
    """Is ``effect`` two or more built-in causes one model holds, named as
    :func:`combine` names them (e.g. ``"rate_dependence+sensor_delay"``): an effect the
    generators can hide [-]?"""
    ps = parts(effect)
    return (len(ps) > 1 and all(p in CAUSES for p in ps) and combinable(effect)
            and combine(*ps) == effect)


def static_parameters(cause: str, values: dict[str, float],
                      quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE) -> HEMParameters:
    """The parametric static base of a (composed) cause at ``values``: the normal
    coercive density (9), or a part's own static density (the lognormal (10))."""
    for p in parts(cause):
        e = CATALOGUE.get(p)
        if e is not None and e.static_density is not None:
            return e.static_density(values, quadrature)
    return hem_parameters(values, "normal", 0.5, quadrature)


def build_model(
    cause: str, values: dict[str, float], quadrature: QuadratureSettings = DIAGNOSIS_QUADRATURE,
    static: HysteresisModel | None = None,
) -> HysteresisModel:
    """The base model (``cause == "none"``) or a (composed) cause's extension at ``values``.

    ``static`` is the relay model to extend instead of the HEM built from ``values``
    (the nonparametric density of :mod:`hystctl.models.nonparametric`, for causes
    tested on that static base); ``density_shape`` needs it.  Composed causes
    (:func:`combine`) stack by each built-in part's ``order``: the static density, then
    the dynamics (rate or thermal), then the strain law, the sensor delay and the sensor
    offset; then the registered parts' ``extend``, in name order.
    """
    ps = set(parts(cause))
    unknown = ps - set(CATALOGUE)
    if unknown:
        raise KeyError(f"unknown cause {sorted(unknown)[0]!r}; known: {', '.join(CATALOGUE)}")
    if not combinable(cause):
        raise ValueError(f"{cause}: these causes do not combine in one model")
    if static is None and any(CATALOGUE[p].general_density for p in ps):
        raise ValueError(f"{DENSITY_SHAPE} needs the fitted nonparametric relay model "
                         "(static=)")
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
    steps = sorted((CATALOGUE[p] for p in ps if CATALOGUE[p].step is not None),
                   key=lambda c: c.order)
    for c in steps:
        model = c.step(model, values, params, quadrature)
    for p in parts(cause):
        if CATALOGUE[p].step is None and CATALOGUE[p].extend is not None:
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

    Before that verdict every refit is retried, by one policy for every cause
    (:func:`hystctl.diagnosis.stages.refits.fit_one`): when its own starts end no
    better than the base, a cause that nests the base is refitted from the base
    solution with its extra parameters off, and a cause with ``retry_starts`` (the
    lognormal density, whose start from the normal is not exact) from those; the best
    of all starts is kept, and only if it is still worse is this the reason.
    """
    if not (math.isfinite(cost) and cost <= base_cost * (1.0 + REFIT_TOLERANCE)):
        return (f"optimizer failure: the refit's training cost {cost:.6g} exceeds the base "
                f"model's {base_cost:.6g} (by {cost / max(base_cost, 1e-300) - 1.0:+.2%}) "
                "although its "
                "starts include the base solution; no evidence either way")
    return None
