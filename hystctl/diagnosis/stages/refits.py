"""Refitting one candidate on the training files (stage 3, the fit).

:func:`fit_extension` dispatches by the cause's record (its ``fit``, ``joint_density``
and ``family``) and the base: the general density
(``fit == "density"``: relay weights by NNLS with cross-validated smoothness, cached in
the setup); a cause on a density fitted jointly with it (rate family, kT/V:
:mod:`hystctl.diagnosis.dynamic_density`; offset, delay:
:mod:`hystctl.diagnosis.sensor_density`); the rate family on the HEM member by member
(lowest training BIC wins; starts from :func:`evidence_starts`, the model-free loss
separation); every other cause by :func:`fit_one`: the base values plus the extra
parameters' starts (multi-start for the lognormal density and thermal scan starts),
the base solution with the extra parameters off where the extension nests the base,
global lognormal starts as a fallback, then restarts.

The retry, the same for every cause: a refit whose own starts end no better than the
base's training cost is retried from the base solution with its extra parameters off
(every cause that nests the base) and from the cause's ``retry_starts`` (where it has
them); the best of all is kept.  Only a refit still worse than the base after that is
an optimizer failure (:func:`~hystctl.diagnosis.catalogue.refit_failure`).  Output: what
a refit returns (values, evaluations, parameters, variant, extra parameter count, static
model, cost).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import (
    BASE_NAMES,
    CATALOGUE,
    RATE_FAMILY,
    STRAIN_NAME,
    Fingerprint,
    build_model,
    entry,
    parts,
    signals,
)
from hystctl.diagnosis.causes.sensor_delay import delay_search_range
from hystctl.diagnosis.density import DensitySettings, fit_density
from hystctl.diagnosis.dynamic_density import (
    VARIANTS,
    DynamicDensityFitter,
    ThermalDensityFitter,
)
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.sensor_density import DelayDensityFitter, OffsetDensityFitter
from hystctl.diagnosis.stages.base import (
    COST_TIE,
    M_FIXED,
    Base,
    fit_parameters,
    lower_cost,
    restarted_fit,
    strain_fit,
)
from hystctl.diagnosis.stages.gates import is_at_bound
from hystctl.diagnosis.stages.prepare import Setup, training_stats
from hystctl.diagnosis.statistics import bic
from hystctl.errors import FitError, HystctlError
from hystctl.fitting import FitParameter, fit_model
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.nonparametric import NonparametricRelayModel


@dataclass(frozen=True)
class _Fitted:
    """What a candidate's refit returns."""

    values: dict[str, float]
    nfev: int
    params: list
    variant: str = ""
    k_extra: int = 0
    static: HysteresisModel | None = None
    cost: float = math.nan
    penalty: float | None = None


def evidence_starts(ev: EvidenceSummary | None, train: Sequence[Experiment]
                     ) -> list[dict[str, float]]:
    """Dynamic-loss starts from the loss separation of the training loops [SI].

    W_cl / I_cl and W_exc / I_exc (:func:`~hystctl.diagnosis.evidence.bertotti_integrals`
    of the fastest training loop) map Bertotti's energies onto tau and g; the lag
    test's coefficient gives a second start.
    """
    if ev is None:
        return []
    names = {e.name: e for e in train}
    out = []
    for g in ev.rate_groups:
        loops = [lp for lp in g.loops if lp.name in names]
        if len(loops) < 2:
            continue
        fast = names[loops[-1].name]
        start = {}
        try:
            integrals = dict(zip(("classical", "excess"), evidence.bertotti_integrals(fast),
                                 strict=True))
            for term, name in (("classical", "time_constant"),
                               ("excess", "excess_coefficient")):
                sep = evidence.loss_separation(loops, terms=("hysteresis", term))
                w = getattr(sep, term)
                if w is not None and w.value > 0 and integrals[term] > 0:
                    start[name] = w.value / integrals[term]
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            pass
        if start:
            out.append(start)
        c = g.lag.dynamic_coefficient
        if c > 0:
            out.append({"time_constant" if g.lag.dynamic_exponent == 1.0
                        else "excess_coefficient": c})
    return out


def fit_extension(cause: str, fp: Fingerprint, setup: Setup, base: Base,
                   ev: EvidenceSummary | None) -> _Fitted:
    """Refit one candidate on the training files (every member of the rate family).

    The rate family (classical, excess, both: :data:`~hystctl.diagnosis.catalogue.RATE_FAMILY`)
    is fitted member by member, from the catalogue's start, the loss-separation starts
    of the model-free evidence and the base solution with the dynamic field off; the
    member with the lowest training BIC wins (ties: the simpler, in family order).
    """
    record = CATALOGUE[cause]
    if record.fit == "density":
        if cause not in setup.cache:
            setup.cache[cause] = _fit_density_shape(setup)
        return setup.cache[cause]
    joint = JOINT_FITS.get(record.joint_density)
    if joint is not None and isinstance(base.dynamic, joint[0]):
        return joint[1](cause, fp, setup, base, ev)
    if not record.family:
        return fit_one(cause, fp, setup, base, record.extra)
    fits, errors = [], []
    starts = evidence_starts(ev, setup.train)
    for variant, extra in record.family.items():
        try:
            fits.append((variant, fit_one(cause, fp, setup, base, extra, starts)))
        except HystctlError as exc:
            errors.append(str(exc))
    if not fits:
        raise FitError(errors[0])
    scored = []
    for k, (variant, f) in enumerate(fits):
        st = signals(build_model(cause, f.values, setup.quad, static=base.static), setup.train)
        rss = training_stats(setup.scorer, st)[0]
        scored.append((bic(rss, base.n, base.n_eff, base.k + f.k_extra), k, variant, f))
    crit, _, variant, best = min(scored, key=lambda x: (x[0], x[1]))
    ties = [x for x in scored if x[0] <= crit + COST_TIE * abs(crit)]
    _, _, variant, best = min(ties, key=lambda x: x[1])
    return replace(best, variant=variant, nfev=sum(f.nfev for _, f in fits))


def _starts(cause: str, start: dict[str, float], more_starts: Sequence[dict[str, float]],
            extra_names: list[str], base_values: dict[str, float],
            log_spreads: Sequence[float]) -> list[dict[str, float]]:
    """The starts of a refit: ``start`` (the same object, so a later change to it counts)
    and each of ``more_starts`` that differs from it in a positive extra parameter; for
    a cause with its own ``starts`` (the lognormal density: the base solution mapped into
    (10), the fitted normal's mean and variance, and the same mean at fixed b values, a
    multi-start) those instead."""
    own = entry(cause)
    if own is not None and own.starts is not None:
        return [{**start, **st} for st in own.starts(base_values, log_spreads)]
    starts = [start]
    for more in more_starts:
        st = dict(start)
        st.update({k: v for k, v in more.items() if k in extra_names and v > 0})
        if st != start:
            starts.append(st)
    return starts


def _better_of(best, best_params, errors: list[str], other):
    """(best, its parameters) of the incumbent and ``other`` (a :func:`_best_of_starts`
    triple, whose errors are appended to ``errors``)."""
    more, more_params, more_errors = other
    errors += more_errors
    if more is not None and (best is None or lower_cost(more, best)):
        return more, more_params
    return best, best_params


def fit_one(cause: str, fp: Fingerprint, setup: Setup, base: Base, extra,
             more_starts: Sequence[dict[str, float]] = (),
             start_values: dict[str, float] | None = None) -> _Fitted:
    """Refit one extension with extra parameters ``extra``: (values, nfev, parameters).

    On the parametric base the M parameters are refitted with the extra ones; on the
    nonparametric base the relay weights stay and only the extra ones are fitted.  An
    extension that nests its base (every one but the lognormal density, which replaces
    the normal one) is also refitted from the base solution with its extra parameters
    off whenever its own starts end no better than the base (always on the
    nonparametric base): the refit is never worse than the base.
    """
    s, quad, train = setup.settings, setup.quad, setup.train
    own = entry(cause)  # None for a composed cause
    replaces = {r for p in parts(cause) for r in CATALOGUE[p].replaces}
    static = base.static
    start, local_guess = _extra_starts(extra, setup, base, fp, start_values)
    extra_names = [x.name for x in extra]
    m_names = _refitted_m_names(static, replaces)
    if own is not None and own.fit == "linear":
        # only the strain relation changes: the M parameters stay those of the base fit
        # and gamma_1, gamma_2 are a linear least-squares fit
        values = dict(base.values)
        values.update(strain_fit(cause, base.values, train, quad, static=static))
        return _Fitted(values, 1, fit_parameters(local_guess, start, extra_names),
                       k_extra=len(extra))
    starts = _starts(cause, start, more_starts, extra_names, base.values,
                     s.lognormal_log_spreads)
    if own is not None and own.scan is not None:
        extra_names = _scanned(own, static, setup, base, local_guess, start, extra_names)
    names = m_names + extra_names
    fixed = _fixed_values(static, base)
    best, best_params, errors = _best_of_starts(cause, starts, local_guess, names, train,
                                                quad, fixed, s, static)
    if not replaces and _nests_better(static, best, base):
        best, best_params = _better_of(best, best_params, errors, _nested_refit(
            cause, base, local_guess, extra_names, names, setup, fixed, static))
    if replaces and static is None and _retries(own, best, base):
        best, best_params = _better_of(best, best_params, errors, _retry_refit(
            cause, own, start, local_guess, names, setup, fixed))
    if best is None:
        raise FitError(errors[0])
    return _finished(cause, own, best, best_params, setup, base, fixed, static,
                     len(extra_names) - len(replaces))


def _extra_starts(extra, setup: Setup, base: Base, fp: Fingerprint,
                  start_values: dict[str, float] | None
                  ) -> tuple[dict[str, float], dict]:
    """The start (the base solution, each extra parameter at its initial value, then
    ``start_values`` where they name a parameter) and the bounds with the extra ones."""
    start = dict(base.values)
    local_guess = dict(setup.guess)
    for x in extra:
        local_guess[x.name] = x.bounds(setup.train, base.values, fp)
        start[x.name] = local_guess[x.name].initial
    if start_values:
        start.update({k: v for k, v in start_values.items() if k in start})
    return start, local_guess


def _scanned(own, static, setup: Setup, base: Base, local_guess: dict,
             start: dict[str, float], extra_names: list[str]) -> list[str]:
    """``extra_names`` with the cause's scanned parameters; their bounds go into
    ``local_guess`` and their starts into ``start``."""
    # more extra parameters, with scanned starts (kT/V of the thermal kernel); set
    # in ``start`` itself, the first of ``starts``
    density = static if isinstance(static, NonparametricRelayModel) else None
    for name, (b, value) in own.scan(setup.train, base.values, density, setup.quad).items():
        local_guess[name] = b
        start[name] = value
        extra_names = extra_names + [name]
    return extra_names


def _refitted_m_names(static, replaces: set[str]) -> list[str]:
    """The base's M parameters refitted with the extra ones: none on a given static base,
    else those the cause does not replace."""
    return [] if static is not None else [n for n in BASE_NAMES if n not in replaces]


def off_value(bounds) -> float:
    """The value of an extra parameter at which its extension is off (nests the model it
    extends): 0 where its linear bounds hold it, else its lower bound [SI]."""
    return 0.0 if not bounds.log and bounds.lower < 0.0 < bounds.upper else bounds.lower


def _nests_better(static, best, base: Base) -> bool:
    """A nested refit from the base solution is due: on a given static base always, else
    when the cause's own starts ended no better than the base."""
    return static is not None or best is None or not lower_cost(best, base.cost)


def _fixed_values(static, base: Base) -> dict[str, float]:
    """The fixed values of a refit: :data:`M_FIXED`, and on a given static base (the
    nonparametric one) the base's M parameters too."""
    return {**M_FIXED, **({k: v for k, v in base.values.items() if k != STRAIN_NAME}
                          if static is not None else {})}


def _retries(own, best, base: Base) -> bool:
    """The cause has its own retry starts and its fit ended no better than the base."""
    return own is not None and own.retry_starts is not None and (
        best is None or not lower_cost(best, base.cost))


def _retry_refit(cause: str, own, start: dict[str, float], local_guess: dict,
                 names: list[str], setup: Setup, fixed: dict):
    """:func:`_best_of_starts` from the cause's own retry starts."""
    # the cause's own retry (the lognormal density: the mapping from the fitted
    # normal is not exact, a normal truncated at H_c = 0 has no lognormal twin): its
    # starts from the data alone
    s, train = setup.settings, setup.train
    return _best_of_starts(
        cause, [{**start, **st} for st in own.retry_starts(
            train, s.lognormal_log_spreads)], local_guess, names, train, setup.quad, fixed, s)


def _nested_refit(cause: str, base: Base, local_guess: dict,
                  extra_names: list[str], names: list[str], setup: Setup, fixed: dict,
                  static):
    """:func:`_best_of_starts` from the base solution with the extra parameters off."""
    # never worse than the base: the extension nests the base model at its extra
    # parameters' "off" value, so refit from there (base solution mapped in)
    nested = dict(base.values)
    for name in extra_names:
        nested[name] = off_value(local_guess[name])
    return _best_of_starts(cause, [nested], local_guess, names, setup.train, setup.quad,
                           fixed, setup.settings, static)


def _finished(cause: str, own, best, best_params, setup: Setup, base: Base, fixed: dict,
              static, k_extra: int) -> _Fitted:
    """The best fit restarted, with the strain relation fitted (or the base's kept)."""
    s, quad, train = setup.settings, setup.quad, setup.train
    best = restarted_fit(lambda v: build_model(cause, v, quad, static=static), best, train,
                         s.restarts if own is None or own.max_restarts is None
                         else min(s.restarts, own.max_restarts),
                         s.max_nfev, fixed)
    values = {**best.fixed, **best.values}
    if setup.use_strain:
        values.update(strain_fit(cause, values, train, quad, static=static))
    elif STRAIN_NAME in base.values:
        values[STRAIN_NAME] = base.values[STRAIN_NAME]
    return _Fitted(values, best.nfev, best_params, k_extra=k_extra, cost=best.cost)


def _best_of_starts(cause, starts, local_guess, names, train, quad, fixed, settings,
                    static=None):
    """Fit ``cause`` from each start: (best FitResult or None, its parameters, errors)."""
    best, best_params, errors = None, None, []
    for st in starts:
        params = fit_parameters(local_guess, st, names)
        try:
            res = fit_model(
                lambda v: build_model(cause, v, quad, static=static), params, train,
                use_strain=False, max_nfev=settings.max_nfev, fixed=fixed, lattice=None,
            )
        except HystctlError as exc:
            errors.append(str(exc))
            continue
        if best is None or lower_cost(res, best):
            best, best_params = res, params
    return best, best_params, errors


def _fit_density_shape(setup: Setup) -> _Fitted:
    """The general static density: relay weights by NNLS, smoothness by cross-validation.

    Histories as recorded (the engine runs every model from its initial state along each
    file) and residuals in units of the pooled M range, as every other fit here.
    """
    dfit = fit_density(setup.train, DensitySettings(
        history="as_recorded", weighting="pooled",
        symmetric=setup.settings.symmetric_density))
    weights = dfit.weights
    values: dict[str, float] = {}
    if setup.use_strain:
        model = NonparametricRelayModel(weights)
        m = np.concatenate([model.magnetization(e.field, e.time) for e in setup.train])
        y = np.concatenate([e.strain for e in setup.train])
        zeta = float(abs(np.sum(y * m**2) / max(float(np.sum(m**4)), 1e-300))) or 1e-15
        weights = replace(weights, magnetoelastic_coupling=zeta)
        values[STRAIN_NAME] = zeta
    active = int(np.count_nonzero(weights.weights > 0))
    # charged at its effective degrees of freedom (the smoothness penalty binds: far
    # fewer than the active relays), which replace the base's five M parameters
    edf = int(math.ceil(dfit.effective_dof))
    return _Fitted(values, len(dfit.penalties) * len(dfit.folds), [],
                   f"{active} active relays, {dfit.effective_dof:.1f} effective degrees of "
                   f"freedom, penalty {dfit.penalty:.3g}",
                   edf - len(BASE_NAMES), NonparametricRelayModel(weights),
                   penalty=dfit.penalty)


def _profile_bounds(fp: Fingerprint, setup: Setup, base: Base,
                    starts: Sequence[dict[str, float]]) -> dict[str, tuple[float, float]]:
    """Bounds of tau and g for the joint density fit: the catalogue's, narrowed to two
    decades either side of the model-free starts where there are any [SI]."""
    out = {}
    for x in RATE_FAMILY["both"]:
        b = x.bounds(setup.train, base.values, fp)
        lo, hi = b.lower, b.upper
        vals = [st[x.name] for st in starts if st.get(x.name, 0.0) > 0]
        if vals:
            lo, hi = max(lo, min(vals) / 100.0), min(hi, max(vals) * 100.0)
        out[x.name] = (lo, hi) if lo < hi else (b.lower, b.upper)
    return out


def _fit_dynamic_density(cause: str, fp: Fingerprint, setup: Setup, base: Base,
                         ev: EvidenceSummary | None) -> _Fitted:
    """The rate family on the density of ``base``, the weights refitted with the dynamics
    (:mod:`hystctl.diagnosis.dynamic_density`): classical, excess, then both from the
    better of the two; the member with the lowest training BIC wins, as on the HEM."""
    fitter = base.dynamic
    starts = evidence_starts(ev, setup.train)
    bounds = _profile_bounds(fp, setup, base, starts)
    fits = {}
    for variant in ("classical", "excess"):
        fits[variant] = fitter.fit(variant, starts, bounds)
    one = min(fits.values(), key=lambda f: f.cost)
    fits["both"] = fitter.fit("both", [*starts, {
        "time_constant": max(one.time_constant, bounds["time_constant"][0]),
        "excess_coefficient": max(one.excess_coefficient, bounds["excess_coefficient"][0])}],
        bounds)
    both = [FitParameter(n, float(np.clip(getattr(fits["both"], n), *bounds[n])), *bounds[n],
                         log=True) for n in VARIANTS["both"]]
    if any(is_at_bound(p, p.initial) for p in both):
        del fits["both"]  # one term off at its bound: a single member, less well optimized
    scored = []
    for k, (variant, f) in enumerate(fits.items()):
        st = signals(f.model(), setup.train)
        rss = training_stats(setup.scorer, st)[0]
        scored.append((bic(rss, base.n, base.n_eff, base.k + len(VARIANTS[variant])), k,
                       variant, f))
    crit = min(x[0] for x in scored)
    _, _, variant, best = min((x for x in scored if x[0] <= crit + COST_TIE * abs(crit)),
                              key=lambda x: x[1])
    names = VARIANTS[variant]
    values = {n: getattr(best, n) for n in names}
    params = [FitParameter(n, float(np.clip(values[n], *bounds[n])), *bounds[n], log=True)
              for n in names]
    return _Fitted(values, fitter.evaluations, params, f"{variant}, density refitted",
                   len(names), best.static, best.cost)


def _fit_thermal_density(cause: str, fp: Fingerprint, setup: Setup, base: Base,
                         ev: EvidenceSummary | None) -> _Fitted:
    """kT/V on the density of ``base``, the weights refitted with it
    (:class:`~hystctl.diagnosis.dynamic_density.ThermalDensityFitter`)."""
    from hystctl.diagnosis.thermal import NAME, thermal_parameters

    fitter = base.dynamic
    b = thermal_parameters(setup.train, {}, base.static)[NAME]
    best = fitter.fit((b.lower, b.upper))
    kt = float(np.clip(best.thermal_energy_density, b.lower, b.upper))
    return _Fitted({NAME: kt}, fitter.evaluations,
                   [FitParameter(NAME, kt, b.lower, b.upper, log=True)], "density refitted",
                   1, best.static, best.cost)


def _fit_offset_density(cause: str, fp: Fingerprint, setup: Setup, base: Base,
                        ev: EvidenceSummary | None) -> _Fitted:
    """The offset on the density of ``base``, the weights refitted with it
    (:class:`~hystctl.diagnosis.sensor_density.OffsetDensityFitter`), in the
    catalogue's bounds."""
    fitter = base.dynamic
    b = CATALOGUE[cause].extra[0].bounds(setup.train, base.values, fp)
    best = fitter.fit()
    offset = float(np.clip(best.offset, b.lower, b.upper))
    return _Fitted({"offset": offset}, fitter.evaluations,
                   [FitParameter("offset", offset, b.lower, b.upper, log=False)],
                   "density refitted", 1, best.static, best.cost)


def _fit_delay_density(cause: str, fp: Fingerprint, setup: Setup, base: Base,
                       ev: EvidenceSummary | None) -> _Fitted:
    """The delay on the density of ``base``, the weights refitted with it
    (:class:`~hystctl.diagnosis.sensor_density.DelayDensityFitter`), in the catalogue's
    bounds."""
    fitter = base.dynamic
    b = CATALOGUE[cause].extra[0].bounds(setup.train, base.values, fp)
    best = fitter.fit(delay_search_range(setup.train, (b.lower, b.upper)))
    delay = float(np.clip(best.delay, b.lower, b.upper))
    return _Fitted({"delay": delay}, fitter.evaluations,
                   [FitParameter("delay", delay, b.lower, b.upper, log=True)],
                   "density refitted", 1, best.static, best.cost)


#: The joint density refits (:attr:`~hystctl.diagnosis.causes.base.Cause.joint_density`):
#: the fitter of the base it runs on, and the refit.
JOINT_FITS = {"dynamic": (DynamicDensityFitter, _fit_dynamic_density),
              "thermal": (ThermalDensityFitter, _fit_thermal_density),
              "offset": (OffsetDensityFitter, _fit_offset_density),
              "delay": (DelayDensityFitter, _fit_delay_density)}
