"""The choices the paper leaves open, as the reproduction report states them: from the
simulation files' configs (:func:`config_notes`) and from ``results/bench.json``."""

from __future__ import annotations

import math
from typing import Any

from hystctl.experiments.verdicts import convergence_cause, is_converged
from hystctl.names import KINDS


def _choices(notes: dict[str, Any], bench: dict[str, Any] | None) -> list[str]:
    out = ["## Choices the paper leaves open", ""]
    out += [f"* **{k}**: {v}" for k, v in notes.items()]
    if bench:
        rt = bench.get("case_ii_realtime_factor")
        us = bench.get("case_ii_us_per_sample")
        states = bench.get("controller_states")
        real = bench.get("controller_kind") in KINDS and states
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
            "changes: see the stroke study (make studies)"),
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
