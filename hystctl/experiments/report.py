"""The reproduction report (``hystctl report``): markdown from already-read results.

:func:`build_report` takes plain data (what the CLI read from ``results/``) and
returns the markdown text; it reads and writes nothing itself.
"""

from __future__ import annotations

import json
import math
from typing import Any

from hystctl.experiments.answer import answer_section
from hystctl.experiments.simulate import DESIGN_FOR_CASE, PAPER_RESULTS
from hystctl.experiments.verdicts import (  # noqa: F401  (re-exported for the CLI)
    KINDS,
    convergence_cause,
    convergence_label,
    is_converged,
    paper_verdict,
)
from hystctl.simulation.closed_loop import CASES
from hystctl.simulation.ensemble import FAIL, PASS


def _f(value: Any, digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def _fig(links: list[str]) -> str:
    return " ".join(f"[{'H-M, H-y' if name.endswith('-loops.png') else 'r, y, e'}]({name})"
                    for name in links) or "-"


def build_report(sims: dict[tuple[str, str], dict[str, Any]],
                 studies: dict[str, dict[str, Any]],
                 *, make_all_seconds: float | None, bench: dict[str, Any] | None,
                 config_notes: dict[str, Any],
                 diagnoses: dict[str, dict[str, Any]] | None = None,
                 sweep: dict[str, Any] | None = None,
                 feedforward: dict[tuple[str, str], dict[str, Any]] | None = None,
                 feedforward_studies: dict[str, dict[str, Any]] | None = None,
                 robust_mismatch: dict[str, dict[str, Any]] | None = None,
                 two_dof: dict[tuple[str, str], dict[str, Any]] | None = None,
                 two_dof_studies: dict[str, dict[str, Any]] | None = None,
                 repetitive: dict[str, Any] | None = None,
                 runs: tuple[dict[str, Any], ...] = (),
                 inverses: tuple[dict[str, Any], ...] = ()) -> str:
    """Markdown of the reproduction report: first the answer (the paper's claims beside
    ours, :func:`~hystctl.experiments.answer.answer_section`), then the details.

    Parameters
    ----------
    sims : dict
        (case, kind) -> {"metrics": {...}, "attrs": {...}, "figures": [names],
        "error": str or None}.
    studies : dict
        Study name -> {"rows": [dict], "summary": {...}, "figures": [names]}.
    make_all_seconds : float or None
        Elapsed time of ``make all`` up to the report [s].
    bench : dict or None
        ``results/bench.json`` if present.
    config_notes : dict
        The choices to state: control rate, bias, Delta-H, quadrature, scale factor.
    diagnoses : dict or None
        Data-set label -> the ``hystctl diagnose --json`` summary.
    sweep : dict or None
        The ``hystctl diagnose-sweep`` result
        (:func:`hystctl.io.results.sweep.read` of its file).
    feedforward, feedforward_studies : dict or None
        The 50 Hz runs (as ``sims``) and studies of the feedforward structure
        (``results/feedforward``, make milling-50hz).
    robust_mismatch : dict or None
        Controller kind -> the summary of the tuned design's mismatch study
        (``results/robust``, make robust).
    runs : tuple of dict
        Every simulation in the folder, each as in ``sims`` with its ``label``
        (:class:`~hystctl.experiments.runs.RunLabel`) and ``warnings``.
    inverses : tuple of dict
        Every ``hystctl invert`` result: ``path``, ``attrs``, ``algorithm1``,
        ``material``.
    """
    lines = ["# hystctl reproduction report: Smith & Nealis, Section 4", ""]
    lines += answer_section(sims, runs, inverses, diagnoses)
    if make_all_seconds is not None:
        lines += [f"`make all` had run for **{make_all_seconds:.0f} s** when this report was "
                  "written (everything but the slow tests that follow it; the final total is "
                  "printed by make).", ""]
    lines += [
        "Milling-phase metrics are over the stroke after its first period; the tracking "
        "error is the true r - y (the 60 Hz sensor noise enters through the controller, not "
        "the metric).  Tolerance 2 um.", "",
        "## Section 4: six runs (and the 3000 rpm stroke)", "",
        "The halved-step column is the convergence check, measured for each run: "
        "the same run at twice the control rate; the relative change of the milling peak "
        "must stay under the threshold (5 %), and so must the spread of the peak over the "
        "round-off probes (the run and its halved-step run from initial states perturbed "
        "at 1e-12), where they ran.  A run over either is marked NOT CONVERGED, with the "
        "change that is over it: one "
        "run is then one sample of a marginal oscillation, not a result, so it is run as an "
        "ensemble (tone phase x initial-state round-off x the control rate and twice it) "
        "and its cells quote the ensemble: **median**, min-max and the member count n.  "
        "Its pass / fail is stated only when every member agrees; otherwise it is "
        "UNDETERMINED.  The settled columns are the periodic steady state (see below the "
        "table); the pass 2 um column stays on the windowed peak.", "",
        "| case | controller | design | peak [um] | settled peak [um] | RMS [um] | "
        "settled RMS [um] | hold peak [um] | halved-step change | paper | pass 2 um | "
        "pass 2 um, settled | reproduces the paper? | figures |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    rows, notes = _section4_rows(sims, studies)
    lines += (rows + _feedforward_rows(feedforward or {})
              + _feedforward_rows(two_dof or {}, "2dof"))
    lines.append("")
    lines += _feedforward_notes(feedforward or {}, feedforward_studies or {})
    lines += _two_dof_notes(two_dof or {}, two_dof_studies or {})
    lines += repetitive_section(repetitive, two_dof or {}, two_dof_studies or {},
                                feedforward_studies or {})
    lines += _settled_section(sims)
    if notes:
        lines += ["### Where the paper is not reproduced, and why", ""] + notes + [""]
    lines += _studies(studies)
    lines += _robust(studies.get("robust"), studies.get("mismatch"), robust_mismatch or {})
    lines += _diagnoses(diagnoses or {})
    lines += _sweep(sweep)
    lines += _choices(config_notes, bench)
    return "\n".join(lines).rstrip() + "\n"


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
    for kind in KINDS:
        extra = sims.get(("case-iii", f"{kind}-ii-design"))
        if extra and extra.get("metrics"):
            verdict = paper_verdict("case-iii", extra["metrics"], None, 7.0,
                                    extra.get("ensemble"), extra.get("settled"),
                                    extra.get("verdict"))
            lines.append(_sim_row("case-iii, case ii design (supplementary)", kind, "ii", extra,
                                  PAPER_RESULTS[("case-iii", kind)][0], verdict))
    speed = studies.get("milling-50hz")
    for r in (speed or {}).get("rows", []):
        label = f"{r['case']} @ {speed['summary'].get('stroke_frequency_hz', 50):g} Hz"
        design = f"{'iii' if r['case'] == 'case-iii' else 'ii'}, {r['variant']}"
        if "error" in r:
            lines.append(f"| {label} | {r['controller']} | {design} | - | - | - | - | - | - | "
                         "(not in the paper) | - | - | - | - |")
            continue
        fig = f"study-milling-50hz-{r['variant']}-{r['case']}-{r['controller']}.png"
        conv = _row_convergence(r)
        settled_pass = ("-" if _row_settled(r) == "-" else "- (not settled)"
                        if not _flag(r.get("settled")) else
                        "PASS" if _flag(r.get("settled_meets_tolerance")) else "FAIL")
        lines.append(f"| {label} | {r['controller']} | {design} | {_row_cells(r)} | "
                     f"{convergence_label(conv)} | (not in the paper) | {_pass_cell(r, conv)} "
                     f"| {settled_pass} | - | [r, y, e]({fig}) |")
    return lines, notes


def _robust(search: dict[str, Any] | None, paper: dict[str, Any] | None,
            tuned: dict[str, dict[str, Any]]) -> list[str]:
    """``study robust`` and the tuned design's mismatch study beside the paper's weights."""
    if not search and not tuned:
        return []
    out = ["## A mismatch-robust design (make robust)", ""]
    if search:
        sm = search["summary"]
        best = sm.get("best")
        out += [f"`study robust`: {sm['candidates']} weight candidates (candidate 0: "
                f"`configs/synth.yaml` as it is; the others log-uniform draws of "
                f"{sm.get('varied')}), structure `{sm.get('structure')}`, each controller "
                f"judged over {sm['draws']} +-10 % mismatch draws in case ii.  "
                f"{sm.get('admissible_candidates')} candidates meet the nominal case i "
                "(<= 1 um) and case ii (<= 2 um) for both controllers"
                + ("" if best in (None, "null") else
                   f"; the best by the smaller of the two fractions is candidate {best} "
                   f"(H2 {_pct(sm.get('best_fraction_h2'))}, H-infinity "
                   f"{_pct(sm.get('best_fraction_hinf'))} of the draws within 2 um; the "
                   f"config's own weights {_pct(sm.get('baseline_fraction_h2'))} / "
                   f"{_pct(sm.get('baseline_fraction_hinf'))})") + ".  The figure shows the "
                "trade-off of every candidate: the fraction against the nominal case ii "
                "peak.", "",
                f"![robust]({search['figures'][0]})" if search.get("figures") else "", ""]
    if tuned or paper:
        out += ["| design | controller | draws | nominal case ii [um] | median [um] | "
                "95th percentile [um] | worst [um] | fraction within 2 um |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        if paper:
            s = paper["summary"]
            out.append(f"| paper's weights, 1dof | {s.get('controller_kind', 'h2')} | "
                       f"{s['draws']} | {_f(s['nominal_max_error_um'])} | "
                       f"{_f(s['median_max_error_um'])} | {_f(s['p95_max_error_um'])} | "
                       f"{_f(s['worst_max_error_um'])} | "
                       f"{_pct(s['fraction_meeting_tolerance'])} |")
        for kind, s in tuned.items():
            out.append(f"| configs/synth-robust.yaml, feedforward | {kind} | {s['draws']} | "
                       f"{_f(s['nominal_max_error_um'])} | {_f(s['median_max_error_um'])} | "
                       f"{_f(s['p95_max_error_um'])} | {_f(s['worst_max_error_um'])} | "
                       f"{_pct(s['fraction_meeting_tolerance'])} |")
        out.append("")
    return out


def _feedforward_rows(runs: dict[tuple[str, str], dict[str, Any]],
                      structure: str = "feedforward") -> list[str]:
    """Rows of the 50 Hz runs with the feedforward or 2dof structure (make milling-50hz,
    in ``results/<structure>``)."""
    lines = []
    for kind in KINDS:
        for case in CASES:
            sim = runs.get((case, kind))
            if not sim:
                continue
            label = f"{case} @ 50 Hz"
            design = f"{DESIGN_FOR_CASE[case]}, {structure}"
            if sim.get("error") or not sim.get("metrics"):
                lines.append(f"| {label} | {kind} | {design} | - | - | - | - | - | - | "
                             f"(not in the paper) | - | - | not run: {sim.get('error')} | - |")
                continue
            sim = {**sim, "figures": [f"{structure}/{f}" for f in sim.get("figures", [])]}
            lines.append(_sim_row(label, kind, design, sim, "(not in the paper)", "-"))
    return lines


def _feedforward_notes(runs: dict[tuple[str, str], dict[str, Any]],
                       studies: dict[str, dict[str, Any]]) -> list[str]:
    """What the feedforward rows show, and the 50 Hz mismatch study."""
    if not runs:
        return []
    out = ["### 3000 rpm with the feedforward structure", "",
           "The `feedforward` rows (make milling-50hz, `configs/simulate-50hz.yaml`) run the "
           "paper's feedback designs (`configs/synth.yaml`) with the model-based feedforward "
           "of the known reference through the inverse of (21) (u_ff = P^-1 r, read 1.5 "
           "control samples ahead), added to the command before the inverse filter.  The "
           "feedback then only corrects the remainder, so tracking the 50 Hz stroke no longer "
           "needs |S(50 Hz)| small and the 60 Hz tone stays out (the 1-DOF rows above).  The "
           "feedforward is outside the loop: the loop checks of `synth` (stability, "
           "||T||_inf <= gamma, margins, the 20 kHz sampled loop) are those of the 1 Hz "
           "designs.  Case iii sends the same feedforward through the linear scale factor, "
           "which leaves the hysteresis uncompensated.  The runs use 256 x 256 relays: at "
           "50 Hz the relay jumps of 64 x 64 make the case ii peak depend on the control "
           "rate (halved-step change 16 % for H2).", ""]
    mm = studies.get("mismatch")
    if mm:
        s = mm["summary"]
        out += [_mismatch_50hz(s, "with the feedforward") + "  The inverse is built from "
                "the nominal rod, so a mismatched rod leaves "
                "an inversion error d at the stroke's harmonics, which the feedback, designed "
                "for 1 Hz and kept off the 60 Hz tone, barely rejects at 50 Hz.", ""]
    return out


def _two_dof_notes(runs: dict[tuple[str, str], dict[str, Any]],
                   studies: dict[str, dict[str, Any]]) -> list[str]:
    """What the 2dof rows show, and their 50 Hz mismatch study."""
    if not runs:
        return []
    out = ["### 3000 rpm with the synthesized 2-DOF structure", "",
           "The `2dof` rows (make milling-50hz, `configs/synth-2dof-50hz.yaml`) run a "
           "two-input K (u = K_r r + K_y y_measured) synthesized by the same Theorems 1 and 2 "
           "on the 2-DOF generalized plant (`hystctl.control.twodof`): W_e weighs the true "
           "error r - y, the 60 Hz tone enters only the measurement (W_s scaled to the 5 um "
           "tone, so the feedback notches it), W_r plus a slow hold weight W_h shape r.  The "
           "loop runs K on one state: its feedback part on e, its part on r read one control "
           "sample ahead (the ZOH staircase and hold).  `synth` checks the feedback loop "
           "(stability, margins, 20 kHz sampled loop) and ||T||_inf <= gamma of the two-input "
           "design.  Case iii sends the command through the linear scale factor: the "
           "hysteresis, about 10x the inversion error, is then an input disturbance at the "
           "stroke frequency that the feedback, kept off the 60 Hz tone, does not reject.", ""]
    mm = studies.get("mismatch")
    if mm:
        s = mm["summary"]
        out += [_mismatch_50hz(s, "2dof"), ""]
    return out


def repetitive_section(rep: dict[str, Any] | None,
                       two_dof: dict[tuple[str, str], dict[str, Any]],
                       two_dof_studies: dict[str, dict[str, Any]],
                       ff_studies: dict[str, dict[str, Any]]) -> list[str]:
    """The repetitive controller's rows: each structure with and without it, the judged
    and settled peaks, the periods to settle and the mismatch fraction."""
    if not rep:
        return []
    out = ["### 3000 rpm with a repetitive controller", "",
           "Each row is one structure with or without the plug-in repetitive part "
           "(`hystctl.control.repetitive`, make repetitive-50hz / repetitive-1hz).  With it, "
           "the peak is judged after its learning periods; `periods to settle` is the first "
           "stroke period from which every later one is within 2 um.  The mismatch column is "
           "the fraction of 200 draws of the rod's six parameters (+-10 %) within 2 um.", "",
           "| structure | repetitive | case | controller | peak [um] | settled peak [um] | "
           "periods to settle | converged | mismatch within 2 um |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    mm = rep.get("mismatch", {})
    for kind in KINDS:
        for case in ("case-ii", "case-iii"):
            base = two_dof.get((case, kind))
            if base and base.get("metrics"):
                frac = (two_dof_studies.get("mismatch", {}).get("summary", {})
                        if case == "case-ii" and kind == "h2" else {})
                out.append(_rep_row("2dof", "no", case, kind, base, frac))
            sim = rep.get("sims", {}).get((case, kind))
            if sim and sim.get("metrics"):
                out.append(_rep_row("2dof", "yes", case, kind, sim,
                                    mm.get(("50 Hz", case[5:], kind), {})))
    for kind in KINDS:
        s = mm.get(("1 Hz", "ii", kind))
        if s:
            out.append(f"| feedforward (robust), 1 Hz | yes | case-ii | {kind} | - | - | - | - | "
                       f"{_pct(s['fraction_meeting_tolerance'])} (95th percentile "
                       f"{_f(s['p95_max_error_um'])} um) |")
    ff = ff_studies.get("mismatch", {}).get("summary")
    if ff:
        out.append(f"| feedforward, 50 Hz | no | case-ii | h2 | - | - | - | - | "
                   f"{_pct(ff['fraction_meeting_tolerance'])} |")
    return out + [""]


def _rep_row(structure: str, with_rc: str, case: str, kind: str, sim: dict[str, Any],
             study: dict[str, Any]) -> str:
    m, st, conv = sim["metrics"], sim.get("settled") or {}, sim.get("convergence") or {}
    learning = sim.get("learning") or {}
    settle = learning.get("periods_to_settle")
    settle_text = "-" if not learning else ("never" if settle in (None, -1) else str(settle))
    frac = (_pct(study["fraction_meeting_tolerance"]) if study.get("fraction_meeting_tolerance")
            is not None else "-")
    return (f"| {structure}, 50 Hz | {with_rc} | {case} | {kind} | {_f(m.get('max_error_um'))} | "
            f"{_f(st.get('max_error_um'))} | {settle_text} | "
            f"{'yes' if is_converged(conv) else 'no'} | {frac} |")


def _mismatch_50hz(s: dict[str, Any], structure: str) -> str:
    """The sentence on a 50 Hz mismatch study's summary ``s``."""
    return (f"Model mismatch at 50 Hz (case ii, {s.get('controller_kind', 'h2')} "
            f"{structure}, rod parameters +-{100 * float(s['spread']):g} %, {s['draws']} "
            f"draws): nominal {_f(s['nominal_max_error_um'])} um, median "
            f"{_f(s['median_max_error_um'])} um, 95th percentile "
            f"{_f(s['p95_max_error_um'])} um, worst {_f(s['worst_max_error_um'])} um; "
            f"**{100 * float(s['fraction_meeting_tolerance']):.0f} %** of the draws meet 2 um.")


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


def _ensemble_cell(ens: dict[str, Any], key: str) -> str:
    """'**median** min-max (n = N)' of one ensemble column, e.g. key ``max`` (the peak)."""
    st = ens.get(f"ensemble_{key}_error_um") or {}
    if not st:
        return "-"
    return (f"**{_f(st.get('median'))}** {_f(st.get('min'))}-{_f(st.get('max'))} "
            f"(n = {st.get('n', 0)})")


def _settled_cell(st: dict[str, Any] | None, key: str) -> str:
    if not st:
        return "-"
    value = _f(st.get(f"{key}_error_um"))
    return value if st.get("settled") else f"not settled ({value})"


def _settled_pass_cell(m: dict[str, Any], st: dict[str, Any] | None) -> str:
    if m.get("unstable"):
        return "UNSTABLE"
    if not st:
        return "-"
    if not st.get("settled"):
        return "- (not settled)"
    return "PASS" if st.get("meets_tolerance") else "FAIL"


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


def _diagnoses(diagnoses: dict[str, dict[str, Any]]) -> list[str]:
    """The model-discrepancy section: one row per ``hystctl diagnose`` run."""
    if not diagnoses:
        return []
    out = ["## Model discrepancy (`hystctl diagnose`)", "",
           "| data set | cause | regime | held-out RMSE, base -> extended | gain | held out |",
           "| --- | --- | --- | --- | --- | --- |"]
    for name, d in diagnoses.items():
        base, ext = ((d.get(k) or {}).get("holdout_rmse") for k in ("base", "extended"))
        out.append(f"| {name} | `{d.get('cause')}` | {d.get('regime') or '-'} | "
                   f"{_pct2(base)} -> {_pct2(ext)} | "
                   f"{_pct2(d.get('gain'), 0)} | {', '.join(d.get('holdout') or []) or '-'} |")
    out.append("")
    out += [f"* **{name}**: {d['evidence']}" for name, d in diagnoses.items()
            if d.get("evidence")]
    out.append("")
    return out


def _sweep(sweep: dict[str, Any] | None) -> list[str]:
    """The diagnosis sweep section: each generator's confusion matrix and criteria."""
    if not sweep or not sweep.get("generators"):
        return []
    from hystctl.diagnosis.sweep import markdown as sweep_markdown  # numba: only when needed

    s = sweep.get("settings", {})
    head = ["## Diagnosis sweep (`hystctl diagnose-sweep`)", "",
            f"{s.get('seeds')} seeds per hidden effect (1000..) and {s.get('null_seeds')} "
            "null sets (2000.., AR(1) and white noise alternating), diagnosed for each "
            "generator: `hem` is the model the diagnosis fits, `ja` a Jiles-Atherton model "
            "with Bertotti dynamics at material scales over two decades, `bw` (where run) a "
            "Bouc-Wen model with coercive fields from 10 A/m to 50 kA/m.  A hidden "
            "`lognormal_coercivity` also counts as named when `density_shape` is named.  "
            f"Overall: **{'all criteria met' if sweep.get('passed') else 'criteria NOT all met'}"
            "**.", ""]
    return head + sweep_markdown(sweep).splitlines() + [""]


def _unstable(r: dict[str, Any]) -> bool:
    """A row's unstable flag; a row read back from HDF5 holds NaN where it had no value
    (e.g. a run that failed), which is not "unstable" (NaN is truthy in Python)."""
    if "error" in r:
        return False
    v = r.get("unstable")
    return bool(v) and not (isinstance(v, float) and math.isnan(v))


def _row_convergence(r: dict[str, Any]) -> dict[str, Any] | None:
    """A study row's halved-step check in :func:`convergence_label`'s form (None if absent)."""
    if "halved_step_change" not in r:
        return None
    return {"relative_change": r.get("halved_step_change", math.nan),
            "measured": _flag(r.get("convergence_measured")),
            "threshold": r.get("convergence_threshold", 0.05),
            "roundoff_change": r.get("roundoff_change", math.nan),
            "probes": r.get("convergence_probes", 0)}


def _metric_cells(m: dict[str, Any]) -> str:
    """Peak, RMS and hold peak; an unstable run shows UNSTABLE, never a number; a row with
    an ensemble quotes the ensemble's median and range."""
    if m.get("unstable"):
        return "UNSTABLE | UNSTABLE | UNSTABLE"
    if _has_ensemble(m):
        return " | ".join(_ensemble_cell({f"ensemble_{k}_error_um": {
            "median": m.get(f"ensemble_{k}_median_um"), "min": m.get(f"ensemble_{k}_min_um"),
            "max": m.get(f"ensemble_{k}_max_um"), "n": int(m["ensemble_n"])}}, k)
            for k in ("max", "rms", "hold_max"))
    return (f"{_f(m.get('max_error_um'))} | {_f(m.get('rms_error_um'))} | "
            f"{_f(m.get('hold_max_error_um'))}")


def _pass_cell(m: dict[str, Any], conv: dict[str, Any] | None,
               ensemble: dict[str, Any] | None = None) -> str:
    """PASS / FAIL of one run; the ensemble's verdict where one ran; UNDETERMINED for a
    run that is not converged and has no (agreeing) ensemble."""
    if _unstable(m):
        return "UNSTABLE"
    if ensemble:
        st = ensemble["ensemble_max_error_um"]
        return (f"{str(ensemble.get('ensemble_verdict')).upper()} (ensemble: "
                f"{ensemble.get('ensemble_members_passing', 0)} of {st['n']} pass)")
    if _has_ensemble(m):  # a study row with its ensemble's columns
        n, ok = int(m["ensemble_n"]), int(m.get("ensemble_passing", 0))
        return f"{_row_verdict(m).upper()} (ensemble: {ok} of {n} pass)"
    if conv and conv.get("measured") and not is_converged(conv):
        return "UNDETERMINED (not converged, no ensemble)"
    return "PASS" if m.get("meets_tolerance") else "FAIL"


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
    parts = []
    u, lo = diag.get("upper_quarter_max_error_um"), diag.get("lower_quarter_max_error_um")
    if u is not None and lo is not None and math.isfinite(u) and math.isfinite(lo):
        order = ""
        if case == "case-iii":
            order = (": larger at the apogee, as in the paper" if u > lo else
                     ": larger in the lower quarter, the opposite of the paper's ordering")
        parts.append(f"peak {_f(u)} um in the upper quarter of the stroke (apogee) and "
                     f"{_f(lo)} um in the lower quarter (field back towards zero){order}")
    f, a = diag.get("dominant_frequency_hz"), diag.get("dominant_amplitude_um")
    st, tn = diag.get("stroke_amplitude_um"), diag.get("tone_amplitude_um")
    if f is not None and math.isfinite(f):
        text = (f"after the first period the largest error line (the tone's left out) is "
                f"{f:.1f} Hz at {_f(a)} um, against {_f(st)} um at the stroke frequency "
                f"and {_f(tn)} um at the sensor tone")
        if a is not None and st is not None and a > st and f > 3.0:
            text += (", so the error is mostly an oscillation, not the stroke-synchronous "
                     "phase delay the paper describes")
        parts.append(text)
    fh, ah = diag.get("hold_dominant_frequency_hz"), diag.get("hold_dominant_amplitude_um")
    if fh is not None and math.isfinite(fh):
        parts.append(f"in the hold the largest line is {fh:.1f} Hz at {_f(ah)} um")
    nt = diag.get("no_tone_max_error_um")
    if nt is not None and math.isfinite(nt):
        tol = metrics.get("tolerance_um", 2.0)
        parts.append(f"without the 60 Hz sensor tone the same run peaks at {_f(nt)} um ("
                     + ("within" if nt <= tol else "still over") + f" {tol:g} um)")
    return parts


def _case_iii_parts(studies: dict[str, dict[str, Any]] | None, kind: str) -> list[str]:
    """How the case iii peak moves over the bias and scale-factor studies."""
    parts = []
    bias = (studies or {}).get("bias")
    if bias:
        peaks = [_row_peak(r) for r in bias["rows"] if r.get("case") == "case-iii"
                 and "error" not in r and not _unstable(r)
                 and math.isfinite(r.get("max_error_um", math.nan))]
        if peaks:
            parts.append(f"over the bias study's H_0 the case iii peak (ensemble median "
                         "where not converged) spans "
                         f"{_f(min(peaks))}-{_f(max(peaks))} um")
    sf = (studies or {}).get("scale-factor")
    if sf:
        mine = [r for r in sf["rows"] if r.get("controller") == kind] or sf["rows"]
        ok = [r for r in mine if "error" not in r and not _unstable(r)]
        bad = sorted({f"x{r['factor']:g}" for r in mine if _unstable(r)})
        if ok:
            parts.append(f"with kappa x{min(r['factor'] for r in ok):g}-"
                         f"x{max(r['factor'] for r in ok):g} (bias held) it spans "
                         f"{_f(min(_row_peak(r) for r in ok))}-"
                         f"{_f(max(_row_peak(r) for r in ok))} um"
                         + (" (ensemble medians where not converged)"
                            if any(_has_ensemble(r) for r in ok) else "")
                         + (f", unstable at {', '.join(bad)}" if bad else ""))
    return parts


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


def _parameters(summary: dict[str, Any]) -> str:
    """'N HEM parameters: a, b, ...' from the stored list; never a count it was not given."""
    names = summary.get("parameters")
    if not names:
        return "which HEM parameters is not stored in this result"
    names = [n.strip() for n in str(names).split(",") if n.strip()]
    return f"{len(names)} HEM parameter{'s' if len(names) != 1 else ''}: {', '.join(names)}"


def _studies(studies: dict[str, dict[str, Any]]) -> list[str]:
    out: list[str] = []
    mm = studies.get("mismatch")
    if mm:
        s = mm["summary"]
        out += ["## Model mismatch (case ii, beyond the paper)", "",
                f"The rod's hysteresis parameters ({_parameters(s)}) "
                f"drawn uniformly within +-{100 * s['spread']:g} % of the inverse's, "
                f"{s['draws']} seeded draws (seed {s['seed']}), {s['horizon_s']:g} s horizon "
                "(metrics over the second milling period, to keep it cheap).", "",
                "| no mismatch [um] | median peak [um] | 95th percentile [um] | worst [um] | "
                "fraction meeting 2 um | unstable draws |",
                "| --- | --- | --- | --- | --- | --- |",
                f"| {_f(s['nominal_max_error_um'])} | {_f(s['median_max_error_um'])} | "
                f"{_f(s['p95_max_error_um'])} | {_f(s['worst_max_error_um'])} | "
                f"{s['fraction_meeting_tolerance']:.2f} | {s['unstable_draws']} |", "",
                f"![mismatch]({mm['figures'][0]})" if mm.get("figures") else "", ""]
    dh = studies.get("delta-h")
    if dh:
        out += ["## Delta-H of Algorithm 1: accuracy against cost (case ii)", "",
                f"Largest single-relay jump of the model: "
                f"{dh['summary'].get('jump_bound_A_per_m', float('nan')):.0f} A/m "
                "(the floor of any inverse's error).", "",
                "The cost is led by the forward-model evaluations per sample, which are "
                "deterministic; the time is the median of repeated isolated runs of the "
                "inverse on the run's own command signal and is indicative only (the machine "
                "is shared; spread = max - min over the repeats).", "",
                "| inverse | Delta-H [A/m] | forward evals / sample | peak [um] | RMS [um] | "
                "max abs d [A/m] | stable | inverse time [us / sample], indicative |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in dh["rows"]:
            step = "-" if r["inverse"] == "exact" else f"{r['field_step_A_per_m']:g}"
            unstable = _unstable(r)
            peak = "UNSTABLE" if unstable else _f(r.get("max_error_um"))
            rms = "UNSTABLE" if unstable else _f(r.get("rms_error_um"))
            timing = _f(r["inverse_us_per_sample"], 3)
            if r.get("timing_repeats"):
                timing += (f" (median of {r['timing_repeats']:.0f}, spread "
                           f"{_f(r.get('inverse_us_spread'), 3)})")
            out.append(f"| {r['inverse']} | {step} | {_f(r['evaluations_per_sample'])} | "
                       f"{peak} | {rms} | {_f(r.get('max_abs_d_A_per_m'), 0)} | "
                       f"{'UNSTABLE' if unstable else 'yes'} | {timing} |")
        out += ["", f"![delta-h]({dh['figures'][0]})" if dh.get("figures") else "", ""]
    bias = studies.get("bias")
    if bias:
        out += ["## Bias point H_0 (Section 2.3 leaves it open)", "",
                "| case | design | H_0 [A/m] | M_0 [A/m] | scale factor | peak [um] | RMS [um] | "
                "halved-step change | max coil field [A/m] | note |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in bias["rows"]:
            if "error" in r:
                out.append(f"| {r['case']} | - | {r['bias_field_A_per_m']:g} | - | - | - | - | - "
                           f"| - | not run: {r['error'][:90]} |")
                continue
            bad = _unstable(r)
            peak, rms, _ = _metric_cells(r).split(" | ")
            out.append(f"| {r['case']} | {r.get('design', '-')} | {r['bias_field_A_per_m']:g} | "
                       f"{r['bias_magnetization_A_per_m']:.3g} | {r['scale_factor']:.3g} | "
                       f"{peak} | {rms} | {convergence_label(_row_convergence(r))} | "
                       f"{r['max_coil_field_A_per_m']:.3g} | "
                       f"{'UNSTABLE' if bad else ''} |")
        out += ["", f"![bias]({bias['figures'][0]})" if bias.get("figures") else "", ""]
    out += _stroke_study(studies.get("stroke"))
    out += _scale_factor_study(studies.get("scale-factor"))
    out += _discrepancy_study(studies.get("discrepancy"))
    out += _round_trip_study(studies.get("round-trip"))
    speed = studies.get("milling-50hz")
    if speed:
        errs = [r for r in speed["rows"] if "error" in r]
        sm = speed["summary"]
        f0, ft = sm.get("stroke_frequency_hz", 50.0), sm.get("tone_frequency_hz", 60.0)
        out += ["## 3000 rpm (50 Hz stroke)", "",
                f"{sm.get('cases_meeting_tolerance', 0)} of {sm.get('runs', 0)} runs meet "
                "2 um (rows in the table above"
                + (f"; {sm['cases_undetermined']:.0f} undetermined: not converged, and their "
                   "ensembles disagree" if sm.get("cases_undetermined") else "")
                + ").  The linear loop explains why: the "
                f"tracking error is about |S({f0:g} Hz)| x the 50 um stroke amplitude, and "
                f"the weights bound |S({f0:g} Hz)| from below by 1 / (1 + |W_e P / W_u|^2) "
                "whatever the W_r gain (the reference channel's pointwise optimum).", "",
                f"| variant | case | controller | bound on \\|S({f0:g} Hz)\\| | "
                f"\\|S({f0:g} Hz)\\| | \\|S({ft:g} Hz)\\| | \\|S\\| x 50 um [um] | "
                f"{ft:g} Hz tone in y, \\|T\\| x 5 um [um] | simulated peak [um] |",
                "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
        for r in speed["rows"]:
            out.append(f"| {r['variant']} | {r['case']} | {r['controller']} | "
                       f"{_f(r.get('S_bound_at_stroke'), 3)} | {_f(r.get('S_at_stroke'), 3)} | "
                       f"{_f(r.get('S_at_tone'), 3)} | "
                       f"{_f(r.get('linear_error_estimate_um'))} | "
                       f"{_f(r.get('tone_in_y_um'))} | {_f(r.get('max_error_um'))} |")
        out.append("")
        out += [f"* {r['variant']} {r['case']} / {r['controller']} not run: `{r['error']}`"
                for r in errs]
        out.append("")
    return out


def _groups(summary: dict[str, Any]) -> list[dict[str, Any]]:
    """A study's ``groups`` (stored as JSON text among the HDF5 attributes)."""
    groups = summary.get("groups", [])
    return json.loads(groups) if isinstance(groups, str) else list(groups)


def _pct2(value: Any, digits: int = 2) -> str:
    """A fraction as a percentage (``53.41%``); '-' where it is not a number."""
    return f"{value:.{digits}%}" if isinstance(value, (int, float)) else "-"


def _pct(value: Any) -> str:
    """A fraction as a percentage; n/a where none was formed (None, stored as 'null')."""
    return "n/a" if value is None or value == "null" else f"{100 * float(value):.0f} %"


def _discrepancy_study(study: dict[str, Any] | None) -> list[str]:
    """``study discrepancy``: the three ways per (stroke frequency, case, controller)."""
    if not study:
        return []
    sm = study["summary"]
    rec, rec_all = sm.get("recovered"), sm.get("recovered_all_cases")
    out = ["## Closed-loop cost of a diagnosed discrepancy (make e2e)", "",
           f"The diagnosis `{sm.get('extended_model_source', '?')}` accepted "
           f"`{sm.get('cause')}` (tau = {float(sm.get('extended_time_constant_s', 0)):.3g} s).  "
           "Peak milling error with the extended model as the rod and the base model's "
           "inverse (trusting the base model), with the extended model as both, and with the "
           "base model as both (what it promises); plain runs, 3 round-off probes each.  "
           f"The extension recovers {_pct(rec)} of the extra peak error over the case ii "
           f"groups ({_pct(rec_all)} over every case).  {sm.get('note', '')}.", "",
           "after - promise splits into the static refit (the extended fit's static part "
           "as rod and inverse, against the base) and what the compensation leaves (after "
           "against that static part).", "",
           "| stroke [Hz] | case | controller | trusting base [um] | after extension [um] | "
           "base promise [um] | extra [um] | removed [um] | round-off spread [um] | "
           "recovered | static refit [um] | left by the compensation [um] |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for g in _groups(sm):
        out.append(f"| {g['stroke_frequency_hz']:g} | {g['case']} | {g['controller']} | "
                   f"{_f(g['trusting_max_error_um'], 3)} | {_f(g['after_max_error_um'], 3)} | "
                   f"{_f(g['promised_max_error_um'], 3)} | {_f(g['extra_um'], 3)} | "
                   f"{_f(g['removed_um'], 3)} | {_f(g['roundoff_spread_um'], 3)} | "
                   f"{_pct(g['recovered']) if g['measurable'] else 'not measurable'} | "
                   f"{_f(g.get('static_refit_um'), 3)} | "
                   f"{_f(g.get('dynamic_residual_um'), 3)} |")
    out += ["", f"![discrepancy]({study['figures'][0]})" if study.get("figures") else "", ""]
    return out


def _round_trip_study(study: dict[str, Any] | None) -> list[str]:
    """``study round-trip``: the fitted model against the generating set."""
    if not study:
        return []
    sm = study["summary"]
    out = ["## Round trip: fitted model against the generating set", "",
           f"The fit `{sm.get('model_source', '?')}` and the set that generated its data, "
           "each as rod and inverse.  The fit's 95 % intervals "
           "are propagated one quantity at a time (each moved to both interval ends; "
           "band = root sum of squares of the peak changes, worst case = their sum).  "
           f"{sm.get('consistent_groups')} of {sm.get('groups_total')} groups have the "
           "generating set's peak within the fitted model's band.", "",
           "| case | controller | fitted model [um] | generating set [um] | difference [um] | "
           "95 % band [um] | worst case [um] | consistent |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for g in _groups(sm):
        out.append(f"| {g['case']} | {g['controller']} | {_f(g['fit_max_error_um'], 3)} | "
                   f"{_f(g['truth_max_error_um'], 3)} | {_f(g['difference_um'], 3)} | "
                   f"+-{_f(g['uncertainty_um'], 3)} | {_f(g['worst_case_um'], 3)} | "
                   f"{'yes' if g['consistent'] else 'NO'} |")
    out += ["", f"![round trip]({study['figures'][0]})" if study.get("figures") else "", ""]
    return out


def _stroke_study(study: dict[str, Any] | None) -> list[str]:
    """The table of both stroke readings and what the choice does to pass / fail."""
    if not study:
        return []
    rows = study["rows"]
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    out = ["## Reading of the reference magnitude 1e-4 m (stroke study)", "",
           "Section 4 says \"the magnitude of the reference trajectory is 1x10^-4\" and calls "
           "the 5e-6 m tone \"a 5% noise to data ratio\"; the other reading is "
           "\"amplitude 1e-4 m\".  "
           f"The runs above use a {_stroke_text(study)} stroke, the reading "
           "under which the tone is 5 % of max |r|.  This table runs every case under each "
           "reading:", "",
           "| reading | stroke p-p [um] | max \\|r\\| [um] | tone / max \\|r\\| | case | "
           "controller | peak [um] | settled peak [um] | RMS [um] | halved-step change | "
           "pass 2 um |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        lead = (f"| {r['reading']} | {1e6 * r['stroke_m']:.0f} | {1e6 * r['max_abs_r_m']:.0f} | "
                f"{100 * r['noise_to_magnitude']:.1f} % | {r['case']} | {r['controller']} |")
        if "error" in r:
            out.append(f"{lead} - | - | - | - | not run: {r['error'][:80]} |")
            continue
        conv = _row_convergence(r)
        peak, _, rms, _, _ = _row_cells(r).split(" | ")
        out.append(f"{lead} {peak} | {_row_settled(r)} | {rms} | {convergence_label(conv)} | "
                   f"{_pass_cell(r, conv)} |")
    counts = []
    for name in readings:
        sel = [r for r in rows if r["reading"] == name and "error" not in r]
        undecided = sum(_row_verdict(r) == "undetermined" for r in sel)
        counts.append(f"{sum(_row_verdict(r) == 'pass' for r in sel)} of {len(sel)} runs pass "
                      f"2 um under the {name} reading"
                      + (f" ({undecided} undetermined)" if undecided else ""))
    settled, differs = [], False
    for name in readings:
        sel = [r for r in rows if r["reading"] == name and "error" not in r
               and _row_settled(r) != "-"]
        if sel:
            ok = sum(_flag(r.get("settled_meets_tolerance")) for r in sel)
            settled.append(f"{ok} of {len(sel)} under the {name} reading")
            differs |= ok != sum(_row_verdict(r) == "pass" for r in sel)
    out += ["", "Consequence: " + "; ".join(counts) + ".  The reading therefore decides "
            "whether cases i and ii reproduce the paper's pass (on the windowed peak, the "
            "verdict column); the default follows the paper's own 5 % noise-to-data "
            "statement."
            + (("  Once settled (periodic steady state), the settled peak passes 2 um in "
                + "; ".join(settled) + (": where the two differ, the start-up transient in "
                                        "the window is what fails the windowed verdict."
                                        if differs else ".")) if settled else ""), ""]
    if study.get("figures"):
        out += [f"![stroke]({study['figures'][0]})", ""]
    return out


def _row_cells(r: dict[str, Any]) -> str:
    """Peak | settled | RMS | settled RMS | hold of a study row (ensemble where it ran)."""
    if _unstable(r):
        return " | ".join(["UNSTABLE"] * 5)
    peak, rms, hold = _metric_cells(r).split(" | ")
    settled_rms = (_settled_cell({"rms_error_um": r.get("settled_rms_error_um"),
                                  "settled": _flag(r.get("settled"))}, "rms")
                   if _row_settled(r) != "-" else "-")
    return f"{peak} | {_row_settled(r)} | {rms} | {settled_rms} | {hold}"


def _flag(v: Any) -> bool:
    """A boolean column of a row: True, or 1.0 as read back from HDF5 (NaN is not)."""
    return v is True or (isinstance(v, (int, float)) and v == 1.0)


def _has_ensemble(r: dict[str, Any]) -> bool:
    """A study row with ensemble columns (rows read back from HDF5 hold NaN where a row
    had no value, and NaN is truthy)."""
    n = r.get("ensemble_n")
    return isinstance(n, (int, float)) and math.isfinite(n) and n > 0


def _row_settled(r: dict[str, Any]) -> str:
    """The settled-peak cell of a study row ('-' where the settled run was not made)."""
    flag = r.get("settled")
    if flag is None or (isinstance(flag, float) and math.isnan(flag)):
        return "-"
    return _settled_cell({"max_error_um": r.get("settled_max_error_um"),
                          "settled": _flag(r.get("settled"))}, "max")


def _row_verdict(r: dict[str, Any]) -> str:
    """A study row's verdict; rows written before verdicts were stored: from the flags."""
    if r.get("verdict"):
        return str(r["verdict"])
    return "unstable" if _unstable(r) else "pass" if r.get("meets_tolerance") else "fail"


def _row_peak(r: dict[str, Any]) -> float:
    """A study row's peak for a summary line: the ensemble median where one ran."""
    return r.get("ensemble_max_median_um") if _has_ensemble(r) else r.get("max_error_um")


def _stroke_text(study: dict[str, Any]) -> str:
    """The default stroke of the runs, from the study summary (e.g. "1e-04 m peak-to-peak")."""
    d = study.get("summary", {}).get("default_stroke_m")
    return f"{d:g} m peak-to-peak (r in [0, {d:g}] m)" if d else "peak-to-peak"


def _scale_factor_study(study: dict[str, Any] | None) -> list[str]:
    """Table of the case iii peak against kappa, with the bias point held."""
    if not study:
        return []
    sm = study["summary"]
    out = ["## Scale factor kappa (case iii, bias point held)", "",
           f"kappa = factor x the chord slope {_f(sm.get('nominal_scale_factor'), 3)} at "
           f"H_0 = {sm.get('bias_field_A_per_m', 0.0):g} A/m; the bias study instead moves "
           "H_0 and with it the chord.", "",
           "| controller | factor | kappa | peak [um] | settled peak [um] | RMS [um] | "
           "hold peak [um] | halved-step change | pass 2 um |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in study["rows"]:
        lead = f"| {r['controller']} | {r['factor']:g} | {r['scale_factor']:.3g} |"
        if "error" in r:
            out.append(f"{lead} - | - | - | - | - | not run: {r['error'][:80]} |")
            continue
        conv = _row_convergence(r)
        peak, settled, rms, _, hold = _row_cells(r).split(" | ")
        out.append(f"{lead} {peak} | {settled} | {rms} | {hold} | {convergence_label(conv)} | "
                   f"{_pass_cell(r, conv)} |")
    out.append("")
    for kind in dict.fromkeys(r["controller"] for r in study["rows"]):
        sel = [r for r in study["rows"] if r["controller"] == kind and "error" not in r]
        ok = [r for r in sel if not _unstable(r)]
        unstable = [f"{r['factor']:g}" for r in sel if _unstable(r)]
        if ok:
            lo, hi = min(ok, key=lambda r: r["factor"]), max(ok, key=lambda r: r["factor"])
            line = (f"* {kind}: peak {_f(_row_peak(lo))} um at x{lo['factor']:g} to "
                    f"{_f(_row_peak(hi))} um at x{hi['factor']:g}"
                    + (" (ensemble medians where a run is not converged)"
                       if any(_has_ensemble(r) for r in ok) else ""))
        else:
            line = f"* {kind}: no stable run"
        if unstable:
            line += (f"; UNSTABLE at x{', x'.join(unstable)} (a larger kappa lowers the loop "
                     "gain H = u / kappa)")
        out.append(line + ".")
    out.append("")
    if study.get("figures"):
        out += [f"![scale factor]({study['figures'][0]})", ""]
    return out


def _choices(notes: dict[str, Any], bench: dict[str, Any] | None) -> list[str]:
    out = ["## Choices the paper leaves open", ""]
    out += [f"* **{k}**: {v}" for k, v in notes.items()]
    if bench:
        rt = bench.get("case_ii_realtime_factor")
        us = bench.get("case_ii_us_per_sample")
        states = bench.get("controller_states")
        real = bench.get("controller_kind") in ("h2", "hinf") and states
        if rt is not None and us is not None and real:
            out.append(f"* **speed** (make bench): case ii loop {us:.2f} us per sample, "
                       f"{rt:.0f}x faster than real time at the control rate, with the "
                       f"{bench['controller_kind']} case ii design ({states:.0f} states, "
                       f"{bench.get('controller_source', 'source not recorded')}).")
        elif rt is not None:
            out.append("* **speed**: results/bench.json does not say it timed a synthesized "
                       "controller (an older bench with a stand-in?), so no real-time factor "
                       "is quoted; rerun make bench.")
    return out + [""]


def config_notes(sims: dict[tuple[str, str], dict[str, Any]]) -> dict[str, str]:
    """The choices the paper leaves open, as the simulation files' configs made them."""
    ref = next((s for s in sims.values() if "config" in s), None)
    if ref is None:
        return {}
    cfg, attrs = ref["config"], ref["attrs"]
    loop, reference, quad = cfg["loop"], cfg["reference"], cfg["quadrature"]
    return {
        "reference (Figure 1b)": (
            f"rest to {reference['ramp_start']} s, linear ramp to {reference['hold_position']} m "
            f"by {reference['ramp_end']} s, hold to {reference['milling_start']} s, then a "
            f"{reference['stroke_frequency']} Hz sine of {reference['stroke']} m peak-to-peak "
            f"about the hold position to {reference['end_time']} s (r spans 0 to "
            f"{reference['hold_position'] + reference['stroke'] / 2:g} m). The paper's "
            "\"magnitude of the reference trajectory is 1x10^-4\" is read as max |r|, so the "
            "5e-6 m tone is the paper's \"5% noise to data ratio\"; read as an amplitude "
            "(the amplitude reading) the stroke doubles and the pass / fail of cases i and ii "
            "changes: see the stroke study"),
        "control rate": (
            f"{loop['control_rate']:g} Hz: the controller is the ZOH-sampled synthesis "
            "result; the inverse and the forward model are stepped at that rate; the plant "
            "(21) is advanced exactly (matrix exponential) over each sample. "
            + _convergence_note(sims)),
        "bias point": (
            f"H_0 = {loop['bias_field']:g} A/m, M_0 = "
            f"{attrs.get('bias_magnetization_A_per_m', math.nan):.3g} A/m, reached from the "
            "demagnetized rod on its initial curve; the plant input is M - M_0. H_0 = 0 puts "
            "the head at y = 0 with no coil field and needs ~2e4 A/m for the hold, as the "
            "paper's Figure 16 discussion says; the bias study shows the sensitivity"),
        "inverse filter (case ii)": (
            f"{loop['inverse']} with Delta-H = {loop['inverse_field_step']:g} A/m ("
            + _evaluations(sims) + "; see the Delta-H study)"),
        "scale factor (case iii)": (
            f"kappa = {attrs.get('scale_factor', math.nan):.3g}, the chord slope dM/dH of the "
            "biased loop between the magnetizations the reference's extremes need"
            if loop.get("scale_factor") is None else f"kappa = {loop['scale_factor']:g} (config)"),
        "quadrature": (
            f"{quad['coercive_points']} x {quad['interaction_points']} relays: one relay jump "
            "is ~1 % of the stroke in M, the size of the paper's Figure 7 inversion error"),
    }


def _evaluations(sims: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Forward evaluations per sample of the case ii runs, from their own counts."""
    per = []
    for (case, _), s in sims.items():
        if case != "case-ii" or "attrs" not in s:
            continue
        if not s["metrics"].get("unstable"):
            per.append(float(s["attrs"]["forward_evaluations"]) / s["samples"])
    if not per:
        return "forward evaluations per sample: no case ii run to count them"
    return (f"{min(per):.2f}-{max(per):.2f}" if max(per) - min(per) > 0.005 else
            f"{per[0]:.2f}") + " forward evaluations per sample in the case ii runs"


def _convergence_note(sims: dict[tuple[str, str], dict[str, Any]]) -> str:
    """What the halved-step checks stored in the result files measured, run by run."""
    checked = {f"{c} / {k}": s["convergence"] for (c, k), s in sims.items()
               if s.get("convergence")}
    if not checked:
        return "No result file carries a halved-step check, so convergence is not claimed"
    bad = [f"{name} ({convergence_cause(c)})" for name, c in checked.items()
           if not is_converged(c)]
    changes = [c["relative_change"] for c in checked.values() if c.get("measured")]
    rate = next(iter(checked.values())).get("halved_step_rate", math.nan)
    text = (f"Halving the step ({rate:g} Hz) changes the milling peak by "
            f"{100 * min(changes):.1f}-{100 * max(changes):.1f} % over the {len(checked)} "
            "checked runs" if changes else "No halved-step change could be measured")
    if bad:
        return text + "; NOT converged (over the threshold or unmeasured): " + ", ".join(bad)
    return text + f"; all within {100 * next(iter(checked.values()))['threshold']:g} %"
