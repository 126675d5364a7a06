"""The diagnosis sections of the reproduction report: one row per ``hystctl diagnose``
run, and the diagnosis sweep's confusion matrices and criteria."""

from __future__ import annotations

from typing import Any

from hystctl.experiments.report.cells import _pct2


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
