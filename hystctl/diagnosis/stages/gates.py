"""The tests a refitted candidate must pass (stage 3, after the refit).

:func:`candidate_gates` computes a candidate's held-out gain, paired z and BIC change
(written into the row) and returns its named gates: ``holdout_gain``, ``holdout_z`` and
``bic`` in the noise-floor regime, or ``holdout_gain`` (material, or smaller where
backed), ``every_holdout_improved`` and ``bic`` in the misfit-dominated one;
``static_validation`` instead of ``bic`` for the general density; ``fingerprint``
(:func:`fingerprint_gone`, part by part); ``plausible`` (no extra parameter at a bound,
:func:`implausible`); ``loop_area`` for a rate part (:func:`loop_area_gate`, against the
model-free loop-area growth); ``lag`` for rate dependence and a sensor delay (the
model-free lag test).  :func:`fingerprint` is a cause's fingerprint on some signals;
:func:`is_at_bound` tells a parameter at its bound.
"""

from __future__ import annotations

from collections.abc import Sequence

from hystctl.diagnosis import evidence
from hystctl.diagnosis.catalogue import (
    CATALOGUE,
    Fingerprint,
    Signals,
    complaints,
    has_part,
    is_general_density,
    paired,
    parts,
)
from hystctl.diagnosis.evidence import EvidenceSummary
from hystctl.diagnosis.stages.base import Base
from hystctl.diagnosis.stages.prepare import (
    Setup,
    channel,
    file_label,
    heldout_stats,
    training_stats,
)
from hystctl.diagnosis.stages.results import Candidate, Gate, ModelFit
from hystctl.diagnosis.stages.settings import DiagnosisSettings
from hystctl.diagnosis.statistics import bic
from hystctl.fitting import FitParameter
from hystctl.measurements import Experiment


def fingerprint(cause: str, sig: Sequence[Signals]) -> Fingerprint:
    return CATALOGUE[cause].fingerprint(sig)


def is_at_bound(p: FitParameter, value: float) -> bool:
    z, lo, hi = p.to_z(value), p.to_z(p.lower), p.to_z(p.upper)
    return min(z - lo, hi - z) < 0.01 * (hi - lo)


def fingerprint_gone(before: float, after: float, settings: DiagnosisSettings) -> bool:
    """Has a refit removed a fingerprint?  ``after`` below half of ``before`` [1] ...

    ... or below ``fingerprint_floor`` when ``before`` was at or above that floor
    (a large fingerprint need only fall under the floor).  A fingerprint that was
    already under the floor must still halve: below it, "under the floor" would
    hold without any change.
    """
    half = settings.fingerprint_fraction * before
    if before >= settings.fingerprint_floor:
        return after < max(settings.fingerprint_floor, half)
    return before > 0 and after < half


def implausible(cause: str, values: dict[str, float],
                experiments: Sequence[Experiment]) -> list[str]:
    """Physical-plausibility checks of an extension's fitted parameters (besides bounds):
    each part's own (its record's ``plausible``, in its module), part by part.  The
    built-in ones:

    * ``rate_dependence``: the loss time constant must be a small correction at the
      fastest drive, 2 pi f_max tau < 0.1 (else the "quasi-static" base is not), and
      the excess field g |dM/dt|^(1/2) at the data's largest rate under half the field
      amplitude;
    * ``sensor_delay``: the lag must be under a tenth of the fastest period and
      positive (a sensor cannot read ahead);
    * ``quartic_magnetostriction``: |gamma_2| M_max^2 < 0.5 gamma_1, a correction to
      the quadratic law, not a replacement;
    * ``sensor_offset``: |offset| under 10 % of the M range.

    The hidden effects of the test sets sit far inside these (2 pi f tau ~ 1e-3,
    delay ~ 0.3 % of a period, quartic 5-10 %, offset ~ 1 % of range).  Returns the
    reasons for failing; empty when plausible.
    """
    return complaints(cause, values, experiments)


def _rate_group_of(ev: EvidenceSummary | None, name: str):
    """The rate group holding loop ``name`` and its slowest loop, or (None, None)."""
    if ev is None:
        return None, None
    for g in ev.rate_groups:
        names = [lp.name for lp in g.loops]
        if name in names:
            return g, g.loops[0]
    return None, None


def _lag_preference(ev: EvidenceSummary | None) -> str | None:
    """What the lag test of the widest-contrast rate group prefers (or None)."""
    if ev is None or not ev.rate_groups:
        return None
    g = max(ev.rate_groups, key=lambda g: g.contrast.z_score)
    return g.lag.preferred


def _growth(fit: ModelFit, e: Experiment, slow: Experiment) -> float:
    """The model's relative growth of the energy per cycle from ``slow`` to ``e`` [1]."""
    return (evidence.cycle_energy(e.field, fit.model_M[file_label(e)])
            / evidence.cycle_energy(slow.field, fit.model_M[file_label(slow)]) - 1.0)


def _relative_half_width(slow, loop) -> float:
    """Half-width of the 95 % interval of a training loop's energy growth from ``slow``,
    relative to that growth [1] (0 where the growth is 0)."""
    d = evidence.difference_estimate(slow.energy_per_cycle, loop.energy_per_cycle)
    return 0.5 * (d.upper - d.lower) / abs(d.value) if d.value else 0.0


def loop_area_gate(setup: Setup, ev: EvidenceSummary | None, fit: ModelFit) -> Gate | None:
    """Does the model reproduce the held-out frequency's loop-area growth?

    For each held-out loop in a group of loops along one field path at several
    frequencies, the model's relative growth of the energy per cycle from the
    group's slowest loop, W_model(f) / W_model(f_slow) - 1, must lie inside the
    data's 95 % interval of the same growth (model-free, :mod:`~hystctl.diagnosis.evidence`),
    widened by the model's own relative error of that growth on the training loops
    of the group (its model-form error where it was fitted, carried to the held-out
    rate in proportion) and by the relative half-width of the training growths' own
    intervals (the fit could not know the growth it extrapolates from better than
    that).  The relative growth, not the absolute area, so that a static
    misfit of the loop's area (the same factor at every rate) is not held against a
    rate model.  None when no held-out loop has a slower partner.
    """
    if ev is None:
        return None
    details, ok = [], True
    by_name = {e.name: e for e in setup.experiments}
    held = {e.name for e in setup.hold}
    for e in setup.hold:
        checked = _loop_area_check(e, ev, fit, by_name, held)
        if checked is None:
            continue
        inside, detail = checked
        ok = ok and inside
        details.append(detail)
    if not details:
        return None
    return Gate("loop_area", ok, "; ".join(details))


def _loop_area_check(e, ev: EvidenceSummary, fit: ModelFit, by_name: dict,
                     held: set[str]) -> tuple[bool, str] | None:
    """Whether the held-out file ``e``'s loop-area growth from its group's slowest loop is
    inside the data's widened interval, and the detail; None when it has no slower
    partner or the growth cannot be computed."""
    g, slow = _rate_group_of(ev, e.name)
    if g is None or slow.name == e.name or not slow.energy_per_cycle.value > 0:
        return None
    w_s = slow.energy_per_cycle.value
    se = by_name[slow.name]
    train = [lp for lp in g.loops[1:] if lp.name not in held]
    try:
        train_err = [abs(_growth(fit, by_name[lp.name], se) / rel - 1.0)
                     for lp in train
                     if abs(rel := lp.energy_per_cycle.value / w_s - 1.0) > 0]
        growth = _growth(fit, e, se)
    except (KeyError, ValueError, ZeroDivisionError):
        return None
    loop = next(lp for lp in g.loops if lp.name == e.name)
    d = evidence.difference_estimate(slow.energy_per_cycle, loop.energy_per_cycle)
    value, half = d.value / w_s, 0.5 * (d.upper - d.lower) / w_s
    r = max(train_err, default=0.0)
    u = max((_relative_half_width(slow, lp) for lp in train), default=0.0)
    tol = half + (r + u) * abs(value)
    inside = abs(growth - value) <= tol
    return inside, (f"loop-area growth of {file_label(e)} from {slow.frequency:g} Hz: "
                    f"model {growth:+.1%}, data {value:+.1%} +- {tol:.1%} (95 % interval "
                    f"+- {half:.1%}, widened by the model's {r:.0%} error on the training "
                    f"rates and the {u:.1%} relative interval of the training growth it "
                    "was fitted to)" + ("" if inside else " -- outside"))


def candidate_gates(cause: str, cand: Candidate, setup: Setup, base: Base,
           ev: EvidenceSummary | None, fp: Fingerprint, by: str) -> list[Gate]:
    """The named acceptance gates of one refitted candidate (see the module docstring)."""
    s = setup.settings
    gain, z, worse = _score_candidate(cause, cand, setup, base)
    area = loop_area_gate(setup, ev, cand.fit) if has_part(cause, "family") else None
    backed = _is_backed(cause, setup, ev, by, area)
    if base.misfit:
        gates = _misfit_gates(cause, cand, gain, worse, backed, s)
    else:
        gates = _noise_gates(cand, gain, z, s)
    if is_general_density(cause) and setup.static_check is not None:
        gates = _with_static_validation(gates, setup)
    gates.append(_fingerprint_gate(cause, cand, base, fp, by, s))
    gates.append(_plausible_gate(cause, cand, setup))
    if area is not None:
        gates.append(area)
    lag = _lag_preference(ev)
    other = paired(cause)  # the other cause of its lag
    if other and lag is not None:
        gates.append(Gate("lag", lag != other,
                          f"the model-free lag test prefers {lag}", favours=lag))
    return gates


def _score_candidate(cause: str, cand: Candidate, setup: Setup, base: Base
                     ) -> tuple[float, float, list[str]]:
    """The held-out gain, its z and the held-out files not improved; the candidate's
    gain, z, channel and BIC change set on it."""
    ch, cand.gain_on = channel(cause, setup)
    gain, z, worse = heldout_stats(setup, base.sh, cand.sh, ch)
    cand.gain, cand.holdout_z = gain, z
    rss1, _, _ = training_stats(setup.scorer, cand.train_signals)
    k1 = base.k + cand.k_extra
    cand.criterion = (bic(rss1, base.n, base.n_eff, k1)
                      - bic(base.rss, base.n, base.n_eff, base.k))
    return gain, z, worse


def _is_backed(cause: str, setup: Setup, ev: EvidenceSummary | None, by: str,
               area: Gate | None) -> bool:
    """Whether evidence outside the refit backs the cause: the model-free evidence (and
    its loop-area gate) or, for the general density, the static validation."""
    backed = by == "evidence" or (ev is not None and any(p in ev.hinted for p in parts(cause)))
    backed = backed and (area is None or area.passed)
    if is_general_density(cause):
        backed = setup.static_backed
    return backed


def _misfit_gates(cause: str, cand: Candidate, gain: float, worse: list[str], backed: bool,
                  s: DiagnosisSettings) -> list[Gate]:
    """The held-out gain, every-file and BIC gates of the misfit-dominated regime."""
    need = s.min_gain if backed else s.misfit_gain
    return [
        Gate("holdout_gain", gain >= need,
             f"held-out gain {gain:.1%} "
             + (">=" if gain >= need else "<") + f" {need:.0%}"
             + ("" if backed else " (misfit-dominated: a material gain is needed)")
             + (" (misfit-dominated; the model-free evidence backs it)"
                if backed and not is_general_density(cause) else "")
             + (" (misfit-dominated; the leave-one-loop-out static validation "
                "of the training loops backs it)"
                if backed and is_general_density(cause) else "")),
        Gate("every_holdout_improved", not worse,
             f"held-out {', '.join(worse)} not improved" if worse
             else "every held-out file improved"),
        Gate("bic", cand.criterion < 0, f"BIC change {cand.criterion:+.1f}"
             + (" >= 0" if not cand.criterion < 0 else "")),
    ]


def _noise_gates(cand: Candidate, gain: float, z: float, s: DiagnosisSettings) -> list[Gate]:
    """The held-out gain, held-out z and BIC margin gates against the noise floor."""
    return [
        Gate("holdout_gain", gain >= s.min_gain,
             f"held-out gain {gain:.1%}"
             + (f" < {s.min_gain:.0%}" if not gain >= s.min_gain else "")),
        Gate("holdout_z", z > s.holdout_z,
             f"held-out improvement z = {z:.1f}" +
             (f" <= {s.holdout_z:g} (within the noise)" if not z > s.holdout_z
              else "")),
        Gate("bic", cand.criterion < -s.bic_margin,
             f"BIC change {cand.criterion:+.1f}"
             + (f" > -{s.bic_margin:g}" if not cand.criterion < -s.bic_margin
                else "")),
    ]


def _with_static_validation(gates: list[Gate], setup: Setup) -> list[Gate]:
    """``gates`` with the BIC gate replaced by the static validation (the general
    density)."""
    # a penalized nonparametric fit has no clean parameter count: its information
    # criterion is the cross-validation itself (the training loops, leave one out)
    v = setup.static_check
    gates = [g for g in gates if g.name != "bic"]
    gates.append(Gate("static_validation", setup.static_backed,
                      "training loops left out in turn, median inside-range error "
                      f"parametric {v.median_inside('parametric'):.2f} %, nonparametric "
                      f"{v.median_inside('nonparametric'):.2f} % of each loop's range"
                      + ("" if setup.static_backed else " (not better by 10 %)")))
    return gates


def _plausible_gate(cause: str, cand: Candidate, setup: Setup) -> Gate:
    """No extra parameter at a bound, none implausible for the data."""
    at_bound = [p.name for p in cand.params if p.name not in setup.base_names
                and p.name in cand.values and is_at_bound(p, cand.values[p.name])]
    bad = [f"{', '.join(at_bound)} at a bound (implausible)"] if at_bound else []
    bad += implausible(cause, cand.values, setup.experiments)
    return Gate("plausible", not bad, "; ".join(bad) or "plausible")


def _fingerprint_gate(cause: str, cand: Candidate, base: Base, fp: Fingerprint, by: str,
                      s: DiagnosisSettings) -> Gate:
    """A fingerprint that nominated the cause must be gone after the refit; one that did
    not (refitted on evidence or in the misfit regime) must not rise past its bar.  A
    composed cause is judged part by part on its parts' own fingerprints."""
    details, ok = [], True
    for p in parts(cause):
        before = fp if p == cause else fingerprint(p, base.st)
        after = fingerprint(p, cand.train_signals)
        if p == cause:
            cand.fingerprint_after = after.statistic
        bar = s.nomination_bar(p)
        raised = by == "fingerprint" if p == cause else before.statistic > bar
        if raised:
            good = fingerprint_gone(before.statistic, after.statistic, s)
        else:
            good = after.statistic < max(before.statistic, bar)
        ok = ok and good
        details.append(("" if p == cause else f"{p} ") + f"fingerprint {before.statistic:.1f} "
                       f"-> {after.statistic:.1f}"
                       + ("" if good else " (stays)" if raised else " (rises)"))
    return Gate("fingerprint", ok, "; ".join(details))
