"""What a run's stored numbers say: reproduced or not, converged or not, and why.

Plain functions of what the result files hold (the metrics, the ensemble, the settled
metric and the halved-step check as :mod:`hystctl.results.simulate` reads them), so
the report's first table and its details say the same thing about each run.
"""

from __future__ import annotations

import math
from typing import Any

from hystctl.names import KINDS  # noqa: F401  (re-exported: the report's KINDS)
from hystctl.simulation.ensemble import FAIL, PASS

#: A run's stored verdicts that are no pass / fail (:attr:`ClosedLoopResult.verdict`).
UNDETERMINED, UNSTABLE = "undetermined", "unstable"


def paper_verdict(case: str, metrics: dict[str, Any] | None, error: str | None,
                  paper_bound_um: float = 2.0, ensemble: dict[str, Any] | None = None,
                  settled: dict[str, Any] | None = None, verdict: str | None = None) -> str:
    """Does this run reproduce the paper's qualitative outcome? One short phrase.

    Pass / fail is the run's own verdict (the ensemble's where one ran; ``verdict``, as
    the result stores it: a run it calls undetermined is not judged here either); the
    size is compared with the paper's number on the settled peak where the run settled
    (the paper's figures show the settled loop, see the report text), else on the
    windowed peak (the ensemble median where one ran).
    """
    if error:
        return "no: not run (see below)"
    if metrics is None:
        return "no: missing"
    if metrics.get("unstable") or verdict == UNSTABLE:
        return "no: unstable"
    if ensemble:
        verdict = ensemble.get("ensemble_verdict")
        if verdict not in (PASS, FAIL):
            return "undetermined: the ensemble straddles the tolerance"
        passes, peak = verdict == PASS, ensemble["ensemble_max_error_um"]["median"]
    elif verdict == UNDETERMINED:
        return "undetermined: not converged, and no ensemble was run"
    else:
        passes, peak = bool(metrics["meets_tolerance"]), metrics["max_error_um"]
    if settled and settled.get("settled"):
        peak = settled["max_error_um"]
    if case in ("case-i", "case-ii"):
        if not passes:
            return "no: fails where the paper passes"
        return "yes (passes)" if peak <= paper_bound_um else (
            f"partly: passes 2 um, above the paper's {paper_bound_um:g} um")
    if passes:
        return "no: passes where the paper fails"
    return "yes (fails, in the paper's 6-7 um range)" if 5.0 <= peak <= 8.0 else (
        "partly: fails, but outside the paper's 6-7 um")


def roundoff(conv: dict[str, Any]) -> float | None:
    """The probes' round-off change of a check, None where no probes ran."""
    probes = conv.get("probes") or 0
    if not (isinstance(probes, (int, float)) and math.isfinite(probes) and probes > 0):
        return None
    ro = conv.get("roundoff_change", math.nan)
    return math.inf if ro is None or math.isnan(ro) else float(ro)


def is_converged(conv: dict[str, Any] | None) -> bool:
    """True only for measured changes (halved step, round-off probes) within the threshold."""
    if not conv or not conv.get("measured"):
        return False
    change = conv.get("relative_change", math.nan)
    threshold = conv.get("threshold", 0.05)
    ro = roundoff(conv)
    return (math.isfinite(change) and change <= threshold
            and (ro is None or ro <= threshold))


def convergence_cause(conv: dict[str, Any] | None) -> str:
    """Why a run is not shown converged, with the numbers that decide it ("" if it is).

    Each measured change over the threshold is named with its size: the halved step's
    (the peak moves with the step) and the round-off probes' spread (the peak moves
    under a 1e-12 perturbation of the initial state: one run is one sample of a chaotic
    or marginal oscillation), so a small halved-step change never stands for the cause.
    """
    if not conv:
        return "the halved-step check was not run"
    change = conv.get("relative_change", math.nan)
    if not conv.get("measured") or not math.isfinite(change):
        return f"not measured: {conv.get('note') or 'a run was unstable'}"
    if is_converged(conv):
        return ""
    threshold = 100 * conv.get("threshold", 0.05)
    ro = roundoff(conv)
    parts = []
    if ro is not None and ro > conv.get("threshold", 0.05):
        parts.append("a round-off probe went unstable" if math.isinf(ro) else
                     f"round-off spread {100 * ro:.1f} % > {threshold:g} %")
    if change > conv.get("threshold", 0.05):
        parts.append(f"halved-step change {100 * change:.1f} % > {threshold:g} %")
    else:
        parts.append(f"the halved-step change, {100 * change:.1f} %, is within it")
    return "; ".join(parts)


def convergence_label(conv: dict[str, Any] | None) -> str:
    """Report cell of the convergence check: the measured changes and the verdict.

    A run is labelled converged only when the check ran, both runs were stable, and
    the halved-step change and (where probes ran) the round-off probes' change are
    within the threshold; otherwise the cell names the change that is over it
    (:func:`convergence_cause`).
    """
    if not conv:
        return "not checked"
    change = conv.get("relative_change", math.nan)
    if not conv.get("measured") or not math.isfinite(change):
        return "not measured"
    ro = roundoff(conv)
    probes = f", round-off {100 * ro:.1f} %" if ro is not None else ""
    if is_converged(conv):
        return f"{100 * change:.1f} %{probes} (converged)"
    return f"{100 * change:.1f} %{probes} **NOT CONVERGED** ({convergence_cause(conv)})"


def converged_flag(conv: dict[str, Any] | None) -> str:
    """The first table's cell: ``yes``, or ``NO`` / ``not checked`` with the cause."""
    if is_converged(conv):
        return "yes"
    if not conv:
        return "not checked"
    cause = convergence_cause(conv)
    return cause if cause.startswith("not measured") else f"**NO**: {cause}"
