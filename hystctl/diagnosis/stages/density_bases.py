"""The nonparametric density as the static base of further tests.

* :func:`as_base` -- an accepted (or provisional) general density as a
  :class:`~hystctl.diagnosis.stages.base.Base`; :func:`rows_on` evaluates the causes of
  :data:`ON_NONPARAMETRIC` and their pairs on it;
* :func:`provisional_density` -- the density rejected on its fingerprint (or hold
  drift) alone becomes the base when a cause accepted on it confirms it;
* :func:`joint_density_rows` -- the causes of :data:`JOINT_DENSITY`, hinted by the
  evidence but not accepted on the HEM, each tested on a density fitted together with
  it.

Inputs: the parametric candidate rows, the setup, the evidence; outputs: the new
bases and the rows evaluated on them.
"""

from __future__ import annotations

import math
import time as _time
from collections.abc import Callable, Sequence

import numpy as np

from hystctl.diagnosis.catalogue import (
    CATALOGUE,
    DENSITY_SHAPE,
    NONE,
    is_general_density,
    with_capability,
)
from hystctl.diagnosis.density import DensitySettings
from hystctl.diagnosis.dynamic_density import (
    DynamicDensityFitter,
    ThermalDensityFitter,
)
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.sensor_density import DelayDensityFitter, OffsetDensityFitter
from hystctl.diagnosis.stages.base import Base, regime
from hystctl.diagnosis.stages.candidates import evaluate, pair_candidates
from hystctl.diagnosis.stages.decide import backed
from hystctl.diagnosis.stages.gates import fingerprint, fingerprint_gone
from hystctl.diagnosis.stages.prepare import Setup, model_fit, training_stats
from hystctl.diagnosis.stages.refits import evidence_starts
from hystctl.diagnosis.stages.results import Candidate, Gate
from hystctl.diagnosis.statistics import effective_size

#: Causes tested again on the nonparametric static base once it is accepted (each
#: record's ``on_nonparametric``: not the thermal kernel, which needs the parametric
#: densities, nor the densities, which are the base itself).
ON_NONPARAMETRIC = with_capability("on_nonparametric")


def as_base(setup: Setup, dens: Candidate) -> Base:
    """The accepted general density as the static base of the further tests."""
    rss, n, parts_ = training_stats(setup.scorer, dens.train_signals)
    noise_M, noise_rho, misfit = regime(setup, dens.fit, dens.train_signals)
    k = len(setup.base_names) + dens.k_extra
    return Base("nonparametric", dict(dens.values), dens.fit, dens.train_signals, dens.sh,
                 rss, n, effective_size(parts_), k, math.nan, noise_M, noise_rho, misfit,
                 dens.static_model)


def rows_on(base: Base, setup: Setup, ev: EvidenceSummary | None,
             tick: Callable[[int], None]) -> list[Candidate]:
    """The causes of :data:`ON_NONPARAMETRIC` and their pairs, evaluated on ``base``."""
    rows = [evaluate(c, setup, base, ev, tick) for c in ON_NONPARAMETRIC]
    return rows + pair_candidates(rows, setup, base, ev, tick)


def provisional_density(candidates: Sequence[Candidate], setup: Setup,
                         ev: EvidenceSummary | None, tick: Callable[[int], None]):
    """The general density as a base when its fingerprint gate alone failed, if a cause
    accepted on it confirms it: (density, its base, the rows on it).

    A sensor or dynamic effect leaves loop-shape structure that no static density can
    remove, so on a base that misfits the static loop (a Jiles-Atherton loop, a
    measured one) the density passes every gate but its static fingerprint, and the
    effect cannot be seen on the parametric base for that misfit.  The density is
    then kept as a provisional base, and the causes of :data:`ON_NONPARAMETRIC` are
    tested on it.  One accepted there confirms it if the model-free evidence backs
    that cause (:func:`backed`: hinted, its loop-area and lag gates passed), or if
    the density's static fingerprint, computed on the combined model's residuals, is
    gone by the rule of :func:`fingerprint_gone` against its value on the parametric
    base.  Unconfirmed, the density stays rejected and the rows on it are returned
    rejected (reported, never named): (None, None, rows).
    """
    d = _fingerprint_only_density(candidates)
    if d is None or d.train_signals is None:
        return None, None, []
    prov = as_base(setup, d)
    rows = rows_on(prov, setup, ev, tick)
    confirming = _confirming_rows(d, rows, setup, ev)
    if not confirming:
        return None, None, rows  # reported, all rejected: the density stays rejected
    _confirm_density(d, confirming, ev)
    return d, prov, rows


def _fingerprint_only_density(candidates: Sequence[Candidate]) -> Candidate | None:
    """The rejected general density whose only failed gates are its fingerprint and hold
    drift; None when there is none."""
    return next((c for c in candidates if is_general_density(c.cause)
                 and c.status == "rejected" and c.gates
                 and {g.name for g in c.gates if not g.passed} in (
                     {"fingerprint"}, {"hold_drift"}, {"fingerprint", "hold_drift"})), None)


def _confirming_rows(d: Candidate, rows: Sequence[Candidate], setup: Setup,
                     ev: EvidenceSummary | None) -> list[tuple[Candidate, float]]:
    """(row, its density fingerprint) of each accepted row on the provisional base that
    confirms ``d``; each other accepted row is rejected, with the reason."""
    confirming = []
    for r in rows:
        if not r.accepted:
            continue
        after = (fingerprint(DENSITY_SHAPE, r.train_signals).statistic
                 if r.train_signals is not None else math.inf)
        if fingerprint_gone(d.fingerprint, after, setup.settings) or backed(r, ev):
            confirming.append((r, after))
        else:
            r.status = "rejected"
            r.reason += (f"; on a provisional density base: it neither takes the "
                         f"density's static fingerprint ({d.fingerprint:.1f} -> "
                         f"{after:.1f}) nor has the model-free evidence's backing")
    return confirming


def _confirm_density(d: Candidate, confirming: Sequence[tuple[Candidate, float]],
                     ev: EvidenceSummary | None) -> None:
    """Accept ``d``, its fingerprint and hold-drift gates left to the best confirming row."""
    r, after = min(confirming, key=lambda x: (not backed(x[0], ev), x[1]))
    how = ("the model-free evidence backs it" if backed(r, ev) else
           f"it takes the density's static fingerprint ({d.fingerprint:.1f} -> {after:.1f})")
    d.status = "accepted"
    d.gates = tuple(Gate(g.name, True, f"{g.detail}, left to {r.cause} on this base "
                         f"({how})") if g.name in ("fingerprint", "hold_drift") else g
                    for g in d.gates)
    d.reason = (f"held-out RMSE -{d.gain:.0%}; the static base of {r.cause} ({how}); "
                f"alone its fingerprint stays ({d.fingerprint:.1f} -> {d.fingerprint_after:.1f})")


#: Causes refitted together with the density where the parametric HEM cannot carry them
#: (:func:`joint_density_rows`; each record's ``joint_density`` names its fitter).
JOINT_DENSITY = with_capability("joint_density")


def _dynamic_fitter(setup: Setup, ev: EvidenceSummary) -> DynamicDensityFitter:
    starts = evidence_starts(ev, setup.train)
    return DynamicDensityFitter(setup.train, starts[0] if starts else {})


def _offset_fitter(setup: Setup, ev: EvidenceSummary) -> OffsetDensityFitter:
    return OffsetDensityFitter(setup.train, DensitySettings(
        history="as_recorded", weighting="pooled",
        symmetric=setup.settings.symmetric_density))


#: The joint density fitter of each kind (a record's ``joint_density``).
FITTERS: dict[str, Callable] = {
    "dynamic": _dynamic_fitter,
    "offset": _offset_fitter,
    "thermal": lambda setup, ev: ThermalDensityFitter(setup.train),
    "delay": lambda setup, ev: DelayDensityFitter(setup.train),
}


def joint_density_rows(candidates: Sequence[Candidate], setup: Setup,
                        ev: EvidenceSummary | None, tick: Callable[[int], None]
                        ) -> list[tuple[Base, Candidate]]:
    """Rate dependence, thermal relaxation, a sensor offset or delay on a density fitted
    with it, where the HEM cannot carry the effect.

    Where the model-free evidence hints a dynamic loss or a delay (the loop grows with
    frequency along one field path; the lag test tells the two apart), a creep (M
    drifts in the holds) or an offset (the symmetric loops' centre is off zero) but the
    refit on the parametric HEM is not accepted, the HEM's static misfit may have hidden
    the effect or taken its parameters (issue 10's blind soft-magnetic sets: half the
    growth predicted; the Jiles-Atherton creep sets: the creep fingerprint barely down;
    its offset sets: the offset found, but the held-out loops no better for the misfit;
    the Bouc-Wen delay sets: the delay 3-4 times the hidden one, the held-out 16 Hz loop
    worse).  The static base is
    then the nonparametric density on the training files (the effect off), and the
    cause is tested against it with every gate, its refit fitting the weights together
    with its own parameters (:mod:`hystctl.diagnosis.dynamic_density`,
    :mod:`hystctl.diagnosis.sensor_density`).  Also where the
    HEM row cleared the rule and so did the density, but no row on the density's fixed
    weights (a creep on a Jiles-Atherton loop; an offset the free weights absorb).
    Returns (base, row) pairs, none where the case does not arise.
    """
    out = []
    if ev is None:
        return out
    density = next((c for c in candidates if is_general_density(c.cause) and c.accepted), None)
    for cause in JOINT_DENSITY:
        row = next((c for c in candidates if c.cause == cause), None)
        # also where the HEM row cleared, the density cleared too, and no row on the
        # density's fixed weights did (this runs only then): the cause cannot be put on
        # top of that density (the thermal kernel needs the parametric densities) or the
        # free weights absorbed it (an M offset in relays that switch only at the largest
        # fields); only the joint refit can hold both
        blocked = row is not None and row.accepted and density is not None
        if row is None or (row.status not in ("rejected", "failed") and not blocked) or \
                cause not in ev.hinted:
            continue
        t0 = _time.perf_counter()
        try:
            fitter = FITTERS[CATALOGUE[cause].joint_density](setup, ev)
            static = fitter.static()
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
            out.append((None, Candidate(cause, "failed", "the density for the joint refit "
                                        f"could not be fitted: {' '.join(str(exc).split())}",
                                        static_base="nonparametric")))
            continue
        fit, st, sh = model_fit(NONE, {}, setup.quad, setup.scorer, setup.train,
                                 setup.hold, fitter.evaluations, _time.perf_counter() - t0,
                                 static=static.static)
        rss, n, parts_ = training_stats(setup.scorer, st)
        noise_M, noise_rho, misfit = regime(setup, fit, st)
        k = int(math.ceil(static.effective_dof))
        dbase = Base("nonparametric", {}, fit, st, sh, rss, n, effective_size(parts_), k,
                      static.cost, noise_M, noise_rho, misfit, static.static, dynamic=fitter)
        tick(1)
        out.append((dbase, evaluate(cause, setup, dbase, ev, tick, nominated="evidence")))
    return out
