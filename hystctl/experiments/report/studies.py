"""The studies of the reproduction report (``hystctl study``): mismatch, Delta-H, bias,
stroke reading, scale factor, closed-loop discrepancy, round trip, 3000 rpm, and the
mismatch-robust design."""

from __future__ import annotations

from typing import Any

from hystctl.experiments.report.cells import (
    _f,
    _figure,
    _flag,
    _groups,
    _if_ensemble,
    _metric_cells,
    _pass_cell,
    _pct,
    _row_cells,
    _row_convergence,
    _row_peak,
    _row_settled,
    _row_verdict,
    _unstable,
)
from hystctl.experiments.verdicts import convergence_label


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
                _figure(search, "robust"), ""]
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


def _parameters(summary: dict[str, Any]) -> str:
    """'N HEM parameters: a, b, ...' from the stored list; never a count it was not given."""
    names = summary.get("parameters")
    if not names:
        return "which HEM parameters is not stored in this result"
    names = [n.strip() for n in str(names).split(",") if n.strip()]
    return f"{len(names)} HEM parameter{'s' if len(names) != 1 else ''}: {', '.join(names)}"


def _studies(studies: dict[str, dict[str, Any]]) -> list[str]:
    """The sections of the studies, in the report's order."""
    return (_mismatch_study(studies.get("mismatch")) + _delta_h_study(studies.get("delta-h"))
            + _bias_study(studies.get("bias")) + _stroke_study(studies.get("stroke"))
            + _scale_factor_study(studies.get("scale-factor"))
            + _discrepancy_study(studies.get("discrepancy"))
            + _round_trip_study(studies.get("round-trip"))
            + _speed_study(studies.get("milling-50hz")))


def _mismatch_study(mm: dict[str, Any] | None) -> list[str]:
    """``study mismatch``: the case ii peak over draws of the rod's parameters."""
    if not mm:
        return []
    s = mm["summary"]
    return ["## Model mismatch (case ii, beyond the paper)", "",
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
            _figure(mm, "mismatch"), ""]


def _delta_h_study(dh: dict[str, Any] | None) -> list[str]:
    """``study delta-h``: Algorithm 1's accuracy against its cost."""
    if not dh:
        return []
    out = ["## Delta-H of Algorithm 1: accuracy against cost (case ii)", "",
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
    out += [_delta_h_row(r) for r in dh["rows"]]
    return out + ["", _figure(dh, "delta-h"), ""]


def _delta_h_row(r: dict[str, Any]) -> str:
    """One inverse of the Delta-H study; an unstable run shows UNSTABLE, never a number."""
    step = "-" if r["inverse"] == "exact" else f"{r['field_step_A_per_m']:g}"
    unstable = _unstable(r)
    peak = "UNSTABLE" if unstable else _f(r.get("max_error_um"))
    rms = "UNSTABLE" if unstable else _f(r.get("rms_error_um"))
    timing = _f(r["inverse_us_per_sample"], 3)
    if r.get("timing_repeats"):
        timing += (f" (median of {r['timing_repeats']:.0f}, spread "
                   f"{_f(r.get('inverse_us_spread'), 3)})")
    return (f"| {r['inverse']} | {step} | {_f(r['evaluations_per_sample'])} | "
            f"{peak} | {rms} | {_f(r.get('max_abs_d_A_per_m'), 0)} | "
            f"{'UNSTABLE' if unstable else 'yes'} | {timing} |")


def _bias_study(bias: dict[str, Any] | None) -> list[str]:
    """``study bias``: the runs over the bias point H_0."""
    if not bias:
        return []
    out = ["## Bias point H_0 (Section 2.3 leaves it open)", "",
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
    return out + ["", _figure(bias, "bias"), ""]


def _speed_study(speed: dict[str, Any] | None) -> list[str]:
    """``study milling-50hz``: why the 50 Hz stroke fails, from the linear loop."""
    if not speed:
        return []
    errs = [r for r in speed["rows"] if "error" in r]
    sm = speed["summary"]
    f0, ft = sm.get("stroke_frequency_hz", 50.0), sm.get("tone_frequency_hz", 60.0)
    out = ["## 3000 rpm (50 Hz stroke)", "",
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
    out += ["", _figure(study, "discrepancy"), ""]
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
    out += ["", _figure(study, "round trip"), ""]
    return out


def _stroke_study(study: dict[str, Any] | None) -> list[str]:
    """The table of both stroke readings and what the choice does to pass / fail."""
    if not study:
        return []
    rows = study["rows"]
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
    out += [_stroke_row(r) for r in rows]
    out += ["", _stroke_consequence(rows), ""]
    if study.get("figures"):
        out += [f"![stroke]({study['figures'][0]})", ""]
    return out


def _stroke_row(r: dict[str, Any]) -> str:
    """One run of the stroke study under one reading."""
    lead = (f"| {r['reading']} | {1e6 * r['stroke_m']:.0f} | {1e6 * r['max_abs_r_m']:.0f} | "
            f"{100 * r['noise_to_magnitude']:.1f} % | {r['case']} | {r['controller']} |")
    if "error" in r:
        return f"{lead} - | - | - | - | not run: {r['error'][:80]} |"
    conv = _row_convergence(r)
    peak, _, rms, _, _ = _row_cells(r).split(" | ")
    return (f"{lead} {peak} | {_row_settled(r)} | {rms} | {convergence_label(conv)} | "
            f"{_pass_cell(r, conv)} |")


def _stroke_consequence(rows: list[dict[str, Any]]) -> str:
    """What the reading does to the verdicts: the passes under each, windowed and settled."""
    readings = list(dict.fromkeys(r["reading"] for r in rows))
    counts = []
    for name in readings:
        sel = [r for r in rows if r["reading"] == name and "error" not in r]
        undecided = sum(_row_verdict(r) == "undetermined" for r in sel)
        counts.append(f"{sum(_row_verdict(r) == 'pass' for r in sel)} of {len(sel)} runs pass "
                      f"2 um under the {name} reading"
                      + (f" ({undecided} undetermined)" if undecided else ""))
    return ("Consequence: " + "; ".join(counts) + ".  The reading therefore decides "
            "whether cases i and ii reproduce the paper's pass (on the windowed peak, the "
            "verdict column); the default follows the paper's own 5 % noise-to-data "
            "statement." + _stroke_settled(rows, readings))


def _stroke_settled(rows: list[dict[str, Any]], readings: list[str]) -> str:
    """The settled passes under each reading, and whether they differ from the windowed
    ones ('' where no settled run was made)."""
    settled, differs = [], False
    for name in readings:
        sel = [r for r in rows if r["reading"] == name and "error" not in r
               and _row_settled(r) != "-"]
        if sel:
            ok = sum(_flag(r.get("settled_meets_tolerance")) for r in sel)
            settled.append(f"{ok} of {len(sel)} under the {name} reading")
            differs |= ok != sum(_row_verdict(r) == "pass" for r in sel)
    if not settled:
        return ""
    return ("  Once settled (periodic steady state), the settled peak passes 2 um in "
            + "; ".join(settled) + (": where the two differ, the start-up transient in "
                                    "the window is what fails the windowed verdict."
                                    if differs else "."))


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
    out += [_kappa_line(kind, study["rows"])
            for kind in dict.fromkeys(r["controller"] for r in study["rows"])]
    out.append("")
    if study.get("figures"):
        out += [f"![scale factor]({study['figures'][0]})", ""]
    return out


def _kappa_line(kind: str, rows: list[dict[str, Any]]) -> str:
    """The peak of controller ``kind`` from the smallest kappa to the largest, and where
    it is unstable."""
    sel = [r for r in rows if r["controller"] == kind and "error" not in r]
    ok = [r for r in sel if not _unstable(r)]
    unstable = [f"{r['factor']:g}" for r in sel if _unstable(r)]
    if ok:
        lo, hi = min(ok, key=lambda r: r["factor"]), max(ok, key=lambda r: r["factor"])
        line = (f"* {kind}: peak {_f(_row_peak(lo))} um at x{lo['factor']:g} to "
                f"{_f(_row_peak(hi))} um at x{hi['factor']:g}"
                + _if_ensemble(ok, " (ensemble medians where a run is not converged)"))
    else:
        line = f"* {kind}: no stable run"
    if unstable:
        line += (f"; UNSTABLE at x{', x'.join(unstable)} (a larger kappa lowers the loop "
                 "gain H = u / kappa)")
    return line + "."
