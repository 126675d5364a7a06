"""The 3000 rpm structures of the reproduction report: the rows and notes of the
feedforward and 2-DOF runs, and the table of the repetitive controller."""

from __future__ import annotations

from typing import Any

from hystctl.experiments.report.cells import _f, _pct
from hystctl.experiments.report.runs import _sim_row
from hystctl.experiments.simulate import DESIGN_FOR_CASE
from hystctl.experiments.verdicts import KINDS, is_converged
from hystctl.simulation.closed_loop import CASES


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
    out += _rows_50hz(rep, two_dof, two_dof_studies) + _rows_1hz(rep)
    ff = ff_studies.get("mismatch", {}).get("summary")
    if ff:
        out.append(f"| feedforward, 50 Hz | no | case-ii | h2 | - | - | - | - | "
                   f"{_pct(ff['fraction_meeting_tolerance'])} |")
    return out + [""]


def _rows_50hz(rep: dict[str, Any], two_dof: dict[tuple[str, str], dict[str, Any]],
               two_dof_studies: dict[str, dict[str, Any]]) -> list[str]:
    """The 50 Hz 2-DOF rows, each case and kind without and with the repetitive part."""
    out, mm = [], rep.get("mismatch", {})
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
    return out


def _rows_1hz(rep: dict[str, Any]) -> list[str]:
    """The 1 Hz robust feedforward rows, each kind without and with the repetitive part."""
    out = []
    for kind in KINDS:
        for with_rc, sims, studies in (("no", "sims_1hz_off", "mismatch_off"),
                                       ("yes", "sims_1hz", "mismatch")):
            sim = rep.get(sims, {}).get(("case-ii", kind))
            s = rep.get(studies, {}).get(("1 Hz", "ii", kind))
            if s or (sim and sim.get("metrics")):
                out.append(_rep_row_1hz(with_rc, kind, sim, s))
    return out


def _rep_row(structure: str, with_rc: str, case: str, kind: str, sim: dict[str, Any],
             study: dict[str, Any], rate: str = "50 Hz", frac: str | None = None) -> str:
    m, st, conv = sim["metrics"], sim.get("settled") or {}, sim.get("convergence") or {}
    learning = sim.get("learning") or {}
    settle = learning.get("periods_to_settle")
    settle_text = "-" if not learning else ("never" if settle in (None, -1) else str(settle))
    if frac is None:
        frac = (_pct(study["fraction_meeting_tolerance"])
                if study.get("fraction_meeting_tolerance") is not None else "-")
    return (f"| {structure}, {rate} | {with_rc} | {case} | {kind} | "
            f"{_f(m.get('max_error_um'))} | {_f(st.get('max_error_um'))} | {settle_text} | "
            f"{'yes' if is_converged(conv) else 'no'} | {frac} |")


def _rep_row_1hz(with_rc: str, kind: str, sim: dict[str, Any] | None,
                 study: dict[str, Any] | None) -> str:
    """The row of the 1 Hz robust feedforward design with or without the repetitive part:
    its case ii run (``sim``) where it ran, and its mismatch study with the 95th
    percentile."""
    frac = ("-" if not study else f"{_pct(study['fraction_meeting_tolerance'])} (95th "
            f"percentile {_f(study['p95_max_error_um'])} um, seed {study.get('seed', '-')})")
    if sim and sim.get("metrics"):
        return _rep_row("feedforward (robust)", with_rc, "case-ii", kind, sim, {}, "1 Hz", frac)
    return f"| feedforward (robust), 1 Hz | {with_rc} | case-ii | {kind} | - | - | - | - | {frac} |"


def _mismatch_50hz(s: dict[str, Any], structure: str) -> str:
    """The sentence on a 50 Hz mismatch study's summary ``s``."""
    return (f"Model mismatch at 50 Hz (case ii, {s.get('controller_kind', 'h2')} "
            f"{structure}, rod parameters +-{100 * float(s['spread']):g} %, {s['draws']} "
            f"draws): nominal {_f(s['nominal_max_error_um'])} um, median "
            f"{_f(s['median_max_error_um'])} um, 95th percentile "
            f"{_f(s['p95_max_error_um'])} um, worst {_f(s['worst_max_error_um'])} um; "
            f"**{100 * float(s['fraction_meeting_tolerance']):.0f} %** of the draws meet 2 um.")
