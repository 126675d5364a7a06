"""The Section 4 table of the reproduction report: one row per (case, controller) run,
the note on each run that differs from the paper, and the windowed against the settled
error."""

from __future__ import annotations

import math
from typing import Any

from hystctl.experiments.report.cells import (
    _ensemble_cell,
    _f,
    _fig,
    _finite,
    _if_ensemble,
    _pass_cell,
    _row_cells,
    _row_convergence,
    _row_peak,
    _row_settled_pass,
    _settled_cell,
    _settled_pass_cell,
    _unstable,
)
from hystctl.experiments.simulate import DESIGN_FOR_CASE, PAPER_RESULTS
from hystctl.experiments.verdicts import (
    KINDS,
    convergence_cause,
    convergence_label,
    is_converged,
    paper_verdict,
)
from hystctl.simulation.closed_loop import CASES
from hystctl.simulation.ensemble import FAIL, PASS


def _section4_rows(sims: dict[tuple[str, str], dict[str, Any]],
                   studies: dict[str, dict[str, Any]]) -> tuple[list[str], list[str]]:
    """The rows of the Section 4 table and the notes on the runs that need one."""
    lines, notes = [], []
    for kind in KINDS:
        for case in CASES:
            sim = sims.get((case, kind)) or {}
            paper, bound = PAPER_RESULTS[(case, kind)]
            metrics, error = sim.get("metrics"), sim.get("error")
            verdict = paper_verdict(case, metrics, error, bound, sim.get("ensemble"),
                                    sim.get("settled"), sim.get("verdict"))
            if metrics and not error:
                lines.append(_sim_row(case, kind, DESIGN_FOR_CASE[case], sim, paper, verdict))
            else:
                lines.append(f"| {case} | {kind} | {DESIGN_FOR_CASE[case]} | - | - | - | - | "
                             f"- | - | {paper} | - | - | {verdict} | - |")
            note = _sim_note(case, kind, sim, verdict, studies)
            if note:
                notes.append(note)
    return lines + _supplementary_rows(sims) + _speed_rows(studies.get("milling-50hz")), notes


def _supplementary_rows(sims: dict[tuple[str, str], dict[str, Any]]) -> list[str]:
    """The rows of case iii driven by the case ii design, where they ran."""
    lines = []
    for kind in KINDS:
        extra = sims.get(("case-iii", f"{kind}-ii-design"))
        if extra and extra.get("metrics"):
            verdict = paper_verdict("case-iii", extra["metrics"], None, 7.0,
                                    extra.get("ensemble"), extra.get("settled"),
                                    extra.get("verdict"))
            lines.append(_sim_row("case-iii, case ii design (supplementary)", kind, "ii", extra,
                                  PAPER_RESULTS[("case-iii", kind)][0], verdict))
    return lines


def _speed_rows(speed: dict[str, Any] | None) -> list[str]:
    """The rows of the 3000 rpm study (``study milling-50hz``), one per run."""
    lines = []
    for r in (speed or {}).get("rows", []):
        label = f"{r['case']} @ {speed['summary'].get('stroke_frequency_hz', 50):g} Hz"
        design = f"{'iii' if r['case'] == 'case-iii' else 'ii'}, {r['variant']}"
        if "error" in r:
            lines.append(f"| {label} | {r['controller']} | {design} | - | - | - | - | - | - | "
                         "(not in the paper) | - | - | - | - |")
            continue
        fig = f"study-milling-50hz-{r['variant']}-{r['case']}-{r['controller']}.png"
        conv = _row_convergence(r)
        lines.append(f"| {label} | {r['controller']} | {design} | {_row_cells(r)} | "
                     f"{convergence_label(conv)} | (not in the paper) | {_pass_cell(r, conv)} "
                     f"| {_row_settled_pass(r)} | - | [r, y, e]({fig}) |")
    return lines


def _sim_row(label: str, kind: str, design: str, sim: dict[str, Any], paper: str,
             verdict: str) -> str:
    """One row of the Section 4 table (windowed / ensemble and settled cells)."""
    m, conv, ens, st = (sim["metrics"], sim.get("convergence"), sim.get("ensemble"),
                        sim.get("settled"))
    if m.get("unstable"):
        cells = " | ".join(["UNSTABLE"] * 5)
    else:
        peak, rms, hold = (_ensemble_cell(ens, k) if ens else _f(m.get(f"{k}_error_um"))
                           for k in ("max", "rms", "hold_max"))
        cells = f"{peak} | {_settled_cell(st, 'max')} | {rms} | {_settled_cell(st, 'rms')} | {hold}"
    return (f"| {label} | {kind} | {design} | {cells} | {convergence_label(conv)} | {paper} | "
            f"{_pass_cell(m, conv, ens)} | {_settled_pass_cell(m, st)} | {verdict} | "
            f"{_fig(sim.get('figures', []))} |")


def _sim_note(case: str, kind: str, sim: dict[str, Any], verdict: str,
              studies: dict[str, dict[str, Any]]) -> str:
    """The note on a run that did not run, is not converged, or does not reproduce."""
    metrics, error, conv = sim.get("metrics"), sim.get("error"), sim.get("convergence")
    if error:
        return f"* **{case} / {kind}** did not run: `{error}`. " + _explain_error(error)
    why = _explain(case, metrics, sim.get("diagnostics"), studies, kind, sim.get("settled"))
    if metrics and conv and not is_converged(conv):
        # one note, one explanation: the verdict (if not a yes) goes into it
        shown = f" ({verdict})" if verdict.startswith(("no", "partly", "undetermined")) else ""
        return (f"* **{case} / {kind}** is NOT converged ({convergence_cause(conv)}): one run "
                f"peaks at {_f(metrics['max_error_um'])} um, the same run at "
                f"{conv.get('halved_step_rate', math.nan):g} Hz at "
                f"{_f(conv.get('halved_step_max_error_um'))} um, so a single peak is not a "
                "result; " + _ensemble_text(sim.get("ensemble")) + f"{shown}; " + why)
    if verdict.startswith(("no", "partly", "undetermined")):
        return f"* **{case} / {kind}**: {verdict}; " + why
    return ""


def _ensemble_text(ens: dict[str, Any] | None) -> str:
    """What the ensemble of a non-converged run gave, or that there is none."""
    if not ens:
        return "no ensemble was run (checks.ensemble: never), so no verdict is given"
    st = ens["ensemble_max_error_um"]
    rates = " and ".join(f"{float(r):g}" for r in (ens.get("ensemble_by_rate") or {}))
    n_pass = ens.get("ensemble_members_passing", 0)
    verdict = ens.get("ensemble_verdict")
    said = {PASS: f"all {st['n']} pass, so the case passes",
            FAIL: f"none of the {st['n']} passes, so the case fails"}.get(
        verdict, f"{n_pass} of {st['n']} pass, so the verdict is UNDETERMINED")
    return (f"over an ensemble of {st['n']} members (the sensor-tone phase over a full turn, "
            f"initial-state round-off {ens.get('ensemble_relative_perturbation', math.nan):g}"
            f" relative, at {rates} Hz) the peak has median {_f(st['median'])} um and spans "
            f"{_f(st['min'])}-{_f(st['max'])} um: {said}"
            + (f" ({ens['ensemble_note']})" if ens.get("ensemble_note") else ""))


def _settled_section(sims: dict[tuple[str, str], dict[str, Any]]) -> list[str]:
    """Windowed against settled: what each is, which the paper's figures show, the verdicts."""
    runs = {(c, k): s for (c, k), s in sims.items() if s.get("settled") and s.get("metrics")
            and not s["metrics"].get("unstable")}
    if not runs:
        return []
    st0 = next(iter(runs.values()))["settled"]
    out = ["### Windowed and settled error", "",
           "The peak column is the windowed metric: the milling phase after its first period "
           "up to the end of the run (2-4 s).  The slowest closed-loop poles (the 1 Hz W_r "
           "mode) decay over seconds, so that window still holds part of the start-up "
           "transient.  The settled columns are the periodic steady state: the milling phase "
           f"is extended period by period (up to {st0.get('max_periods')} periods) until the "
           f"per-period peaks agree within {100 * st0.get('tolerance', math.nan):g} % from "
           f"there to the cap, over at least {st0.get('window')} periods; the settled peak is "
           "the largest over that tail (the relays and the inverse's field step leave a "
           "period-to-period jitter of a few per cent).", ""]
    for (c, k), s in sorted(runs.items()):
        st = s["settled"]
        nt = (s.get("diagnostics") or {}).get("no_tone_settled_max_error_um")
        out.append(f"* {c} / {k}: windowed {_f(s['metrics']['max_error_um'])} um, "
                   + (f"settled {_f(st['max_error_um'])} um after {st['periods']} periods"
                      if st["settled"] else f"NOT settled in {st['max_periods']} periods "
                      f"(last {st['window']} periods peak at {_f(st['max_error_um'])} um)")
                   + (f"; without the sensor tone settled {_f(nt)} um"
                      if nt is not None and math.isfinite(nt) else ""))
    out += ["", _which_metric(runs), "", _verdict_agreement(runs), ""]
    return out


def _which_metric(runs: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Which metric the paper's case i figures (about 1 um, Fig. 15 / 20) correspond to."""
    close = []
    for kind in KINDS:
        s = runs.get(("case-i", kind))
        if not s or not s["settled"].get("settled"):
            continue
        w, st = s["metrics"]["max_error_um"], s["settled"]["max_error_um"]
        bound = PAPER_RESULTS[("case-i", kind)][1]
        close.append((kind, w, st, abs(st - bound) < abs(w - bound)))
    if not close:
        return "No settled case i run, so the report cannot say which metric the paper shows."
    cells = "; ".join(f"{k}: settled {_f(st)} um, windowed {_f(w)} um" for k, w, st, _ in close)
    if all(c[3] for c in close):
        return ("**The paper's figures correspond to the settled metric.**  Fig. 15 shows "
                "'a slight spike when the milling commences' and then 'a magnitude of 1 um "
                "after 2.5 seconds' (Fig. 20: within 1 um while milling): the number the "
                "paper quotes is the error once the start-up has died away, and the settled "
                f"case i peak is the one near it ({cells}).  The windowed peak is larger "
                "because the 2-4 s window still holds this loop's decaying start-up transient.  "
                "The reproduces-the-paper column therefore compares the paper's number with the "
                "settled peak.")
    return (f"The settled case i peak is not closer to the paper's ~1 um than the windowed one "
            f"({cells}), so this report does not say the paper's figures show the settled "
            "loop; the reproduces-the-paper column uses the settled peak all the same.")


def _verdict_agreement(runs: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Whether the windowed verdict and the settled one agree, and why the former stays."""
    differ = [f"{c} / {k}" for (c, k), s in sorted(runs.items())
              if s["settled"].get("settled")
              and bool(s["metrics"].get("meets_tolerance")) != bool(s["settled"].get(
                  "meets_tolerance")) and not s.get("ensemble")]
    settled = [1 for s in runs.values() if s["settled"].get("settled")]
    text = ("The pass 2 um column stays on the windowed peak (the ensemble's where one ran): "
            "a milling head must hold the tolerance from the first milling period on, not "
            "only after the loop has settled, so the windowed peak is the stricter and the "
            "one this report judges by; the settled pass column is beside it, not in its place.  ")
    if differ:
        return text + ("They differ for " + ", ".join(differ) + ": there the run passes only "
                       "once settled.")
    return text + (f"On the {len(settled)} settled runs the two verdicts agree, so the choice "
                   "changes no conclusion here.")


def _explain_error(error: str) -> str:
    if "stable sampled loop" in error:
        return ("The controller stabilizes the continuous loop but has too little delay "
                "margin: sampled at the control rate (zero-order hold, about half a sample "
                "of delay) the linear loop is unstable (python-control's sample_system "
                "agrees).  The paper gives no sample rate, so this design is not realizable "
                "at this real-time rate: raise loop.control_rate or give the design more "
                "margin (synth weights), then rerun make all.")
    return "See the message; fix the input and rerun make all."


def _diagnostics_parts(case: str, metrics: dict[str, Any], diag: dict[str, Any]) -> list[str]:
    """Where the error sits, from the run's stored diagnostics."""
    parts = [_quarters_part(case, diag), _spectrum_part(diag), _hold_part(diag),
             _no_tone_part(metrics, diag)]
    return [p for p in parts if p]


def _quarters_part(case: str, diag: dict[str, Any]) -> str:
    """The peak in the upper and the lower quarter of the stroke ('' where not stored)."""
    u, lo = diag.get("upper_quarter_max_error_um"), diag.get("lower_quarter_max_error_um")
    if not (_finite(u) and _finite(lo)):
        return ""
    order = ""
    if case == "case-iii":
        order = (": larger at the apogee, as in the paper" if u > lo else
                 ": larger in the lower quarter, the opposite of the paper's ordering")
    return (f"peak {_f(u)} um in the upper quarter of the stroke (apogee) and "
            f"{_f(lo)} um in the lower quarter (field back towards zero){order}")


def _spectrum_part(diag: dict[str, Any]) -> str:
    """The largest error line after the first period against the stroke and the tone."""
    f, a = diag.get("dominant_frequency_hz"), diag.get("dominant_amplitude_um")
    st, tn = diag.get("stroke_amplitude_um"), diag.get("tone_amplitude_um")
    if not _finite(f):
        return ""
    text = (f"after the first period the largest error line (the tone's left out) is "
            f"{f:.1f} Hz at {_f(a)} um, against {_f(st)} um at the stroke frequency "
            f"and {_f(tn)} um at the sensor tone")
    if a is not None and st is not None and a > st and f > 3.0:
        text += (", so the error is mostly an oscillation, not the stroke-synchronous "
                 "phase delay the paper describes")
    return text


def _hold_part(diag: dict[str, Any]) -> str:
    """The largest error line in the hold ('' where not stored)."""
    fh, ah = diag.get("hold_dominant_frequency_hz"), diag.get("hold_dominant_amplitude_um")
    return f"in the hold the largest line is {fh:.1f} Hz at {_f(ah)} um" if _finite(fh) else ""


def _no_tone_part(metrics: dict[str, Any], diag: dict[str, Any]) -> str:
    """The same run's peak without the 60 Hz sensor tone ('' where not stored)."""
    nt = diag.get("no_tone_max_error_um")
    if not _finite(nt):
        return ""
    tol = metrics.get("tolerance_um", 2.0)
    return (f"without the 60 Hz sensor tone the same run peaks at {_f(nt)} um ("
            + ("within" if nt <= tol else "still over") + f" {tol:g} um)")


def _case_iii_parts(studies: dict[str, dict[str, Any]] | None, kind: str) -> list[str]:
    """How the case iii peak moves over the bias and scale-factor studies."""
    studies = studies or {}
    parts = [_bias_span(studies.get("bias")), _kappa_span(studies.get("scale-factor"), kind)]
    return [p for p in parts if p]


def _bias_span(bias: dict[str, Any] | None) -> str:
    """The span of the case iii peak over the bias study's H_0 ('' where none ran)."""
    if not bias:
        return ""
    peaks = [_row_peak(r) for r in bias["rows"] if r.get("case") == "case-iii"
             and "error" not in r and not _unstable(r)
             and math.isfinite(r.get("max_error_um", math.nan))]
    if not peaks:
        return ""
    return (f"over the bias study's H_0 the case iii peak (ensemble median "
            "where not converged) spans "
            f"{_f(min(peaks))}-{_f(max(peaks))} um")


def _kappa_span(study: dict[str, Any] | None, kind: str) -> str:
    """The span of the case iii peak over the scale-factor study's kappa, from the rows
    of controller ``kind`` (all rows where it has none); '' where no stable run."""
    if not study:
        return ""
    mine = [r for r in study["rows"] if r.get("controller") == kind] or study["rows"]
    ok = [r for r in mine if "error" not in r and not _unstable(r)]
    bad = sorted({f"x{r['factor']:g}" for r in mine if _unstable(r)})
    if not ok:
        return ""
    factors, peaks = [r["factor"] for r in ok], [_row_peak(r) for r in ok]
    return (f"with kappa x{min(factors):g}-x{max(factors):g} (bias held) it spans "
            f"{_f(min(peaks))}-{_f(max(peaks))} um"
            + _if_ensemble(ok, " (ensemble medians where not converged)")
            + (f", unstable at {', '.join(bad)}" if bad else ""))


def _explain(case: str, metrics: dict[str, Any] | None, diag: dict[str, Any] | None = None,
             studies: dict[str, dict[str, Any]] | None = None, kind: str = "",
             settled: dict[str, Any] | None = None) -> str:
    """Why a run differs from the paper, written from its stored diagnostics and the studies."""
    if metrics is None:
        return "no result file."
    if metrics.get("unstable"):
        return ("the error grew without bound (stopped at "
                f"{_f(metrics.get('stopped_at'))} s); no metric is reported for it.")
    parts = []
    if case == "case-i" and math.isfinite(metrics.get("max_error_um", math.nan)):
        peak = metrics["max_error_um"]
        text = (f"the paper's case i error is about 1 um (Fig. 15: 1 um after 2.5 s; "
                f"Fig. 20: within 1 um); this run's milling peak is {_f(peak)} um, "
                f"{peak:.1f}x that: it meets the 2 um tolerance but not the paper's ~1 um")
        if settled and settled.get("settled"):
            text += (f" in the 2-4 s window, which still holds the start-up transient; "
                     f"settled it peaks at {_f(settled['max_error_um'])} um")
        parts.append(text)
    if diag:
        parts += _diagnostics_parts(case, metrics, diag)
    if case == "case-iii":
        parts += _case_iii_parts(studies, kind)
        parts.append("the paper gives neither H_0 nor kappa nor its weight gains")
    if not parts:
        return "no diagnostics stored for this run (rerun hystctl simulate)."
    return "; ".join(parts) + "."
