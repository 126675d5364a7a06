"""``hystctl report``: results/report.md from the simulation and study result files."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import typer

from hystctl.cli.app import app, emit
from hystctl.errors import DataFormatError
from hystctl.experiments.report import KINDS, build_report, is_converged
from hystctl.experiments.study import STUDIES
from hystctl.experiments.sweep import summary_from_tree
from hystctl.io.files import check_output, write_text_atomic
from hystctl.io.hdf5 import ATTRS, read_result
from hystctl.io.simulation import read_simulation
from hystctl.simulation.closed_loop import CASES


def _read(path: Path) -> dict[str, Any]:
    try:
        return read_result(path)
    except OSError as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 result ({exc}); rerun make all") \
            from None


def _rows(table: dict[str, Any]) -> list[dict[str, Any]]:
    attrs = table.get(ATTRS, {})
    columns = attrs.get("columns", [])
    columns = json.loads(columns) if isinstance(columns, str) else list(columns)
    n = int(attrs.get("rows", 0))
    rows = []
    for i in range(n):
        row: dict[str, Any] = {}
        for col in columns:
            value = np.asarray(table[col])[i]
            if isinstance(value, bytes):
                text = value.decode()
                if text:
                    row[col] = text
            else:
                row[col] = float(value)
        rows.append(row)
    return rows


def _simulations(results: Path) -> dict[tuple[str, str], dict[str, Any]]:
    sims: dict[tuple[str, str], dict[str, Any]] = {}
    pairs = [(c, k) for c in CASES for k in KINDS] + [("case-iii", f"{k}-ii-design")
                                                      for k in KINDS]
    for case, kind in pairs:
        stem = f"sim-{case}-{kind}"
        h5, err = results / f"{stem}.h5", results / f"{stem}.err"
        if err.exists() and err.read_text().strip():
            sims[(case, kind)] = {"error": err.read_text().strip().splitlines()[-1]
                                  .removeprefix("hystctl: error: ")}
        elif h5.exists():
            data = read_simulation(h5)
            figures = [p.name for p in (results / f"{stem}.png",
                                        results / f"{stem}-loops.png") if p.exists()]
            sims[(case, kind)] = {"metrics": data["metrics"], "attrs": data["attrs"],
                                  "config": data["config"], "figures": figures,
                                  "samples": data["series"]["t"].size,
                                  "convergence": data["convergence"],
                                  "diagnostics": data["diagnostics"],
                                  "settled": (data["settled"].scalars()
                                              if data["settled"] is not None else None),
                                  "ensemble": (data["ensemble"].summary()
                                               if data["ensemble"] is not None else None),
                                  "verdict": data["attrs"].get("verdict")}
    return sims


def _studies(results: Path) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for name in STUDIES:
        path = results / f"study-{name}.h5"
        if not path.exists():
            continue
        tree = _read(path)
        summary = {k: v for k, v in tree.get(ATTRS, {}).items()}
        out[name] = {"rows": _rows(tree["rows"]), "summary": summary,
                     "figures": [p.name for p in sorted(results.glob(f"study-{name}*.png"))]}
    return out


def _sweep(path: Path) -> dict[str, Any] | None:
    """The diagnosis sweep's result (None when ``make diagnose-sweep`` has not run)."""
    if not path.exists():
        return None
    try:
        return summary_from_tree(_read(path))
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: not a diagnose-sweep result ({type(exc).__name__}: "
                              f"{exc}); rerun make diagnose-sweep") from None


def _notes(sims: dict[tuple[str, str], dict[str, Any]]) -> dict[str, str]:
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
            "(the issue's wording) the stroke doubles and the pass / fail of cases i and ii "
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
    bad = [f"{name} ({100 * c['relative_change']:.1f} %)" if c.get("measured") else
           f"{name} (not measured)" for name, c in checked.items() if not is_converged(c)]
    changes = [c["relative_change"] for c in checked.values() if c.get("measured")]
    rate = next(iter(checked.values())).get("halved_step_rate", math.nan)
    text = (f"Halving the step ({rate:g} Hz) changes the milling peak by "
            f"{100 * min(changes):.1f}-{100 * max(changes):.1f} % over the {len(checked)} "
            "checked runs" if changes else "No halved-step change could be measured")
    if bad:
        return text + "; NOT converged (over the threshold or unmeasured): " + ", ".join(bad)
    return text + f"; all within {100 * next(iter(checked.values()))['threshold']:g} %"


@app.command()
def report(
    results_dir: Path = typer.Argument(Path("results"), help="Folder of result files."),
    out: Path | None = typer.Option(None, "--out", help="Markdown file; default "
                                    "<results_dir>/report.md."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Write the reproduction report: Section 4 table beside the paper, the studies."""
    if not results_dir.is_dir():
        raise DataFormatError(f"{results_dir}: no such results folder; run make all first")
    check_output(out or results_dir / "report.md")
    sims = _simulations(results_dir)
    studies = _studies(results_dir)
    stamp = results_dir / "make-all.start"
    elapsed = None
    if stamp.exists():
        try:
            elapsed = time.time() - float(stamp.read_text().strip())
        except ValueError:
            elapsed = None
    bench_path = results_dir / "bench.json"
    bench = json.loads(bench_path.read_text()) if bench_path.exists() else None
    diagnoses = {}
    for path in sorted(results_dir.glob("diagnose*.json")):
        d = json.loads(path.read_text())
        if isinstance(d, dict) and "cause" in d and "evidence" in d:  # not diagnose-synth's
            diagnoses[path.stem] = d
    sweep = _sweep(results_dir / "diagnose-sweep.h5")
    text = build_report(sims, studies, make_all_seconds=elapsed, bench=bench,
                        config_notes=_notes(sims), diagnoses=diagnoses, sweep=sweep)
    out = write_text_atomic(out or results_dir / "report.md", text)
    rows = {f"{c}/{k}": {key: s.get("metrics", {}).get(key) for key in
                         ("max_error_um", "rms_error_um", "meets_tolerance", "unstable")}
            | {"halved_step_change": (s.get("convergence") or {}).get("relative_change"),
               "converged": is_converged(s.get("convergence")), "verdict": s.get("verdict"),
               "settled_max_error_um": (s.get("settled") or {}).get("max_error_um"),
               "settled_rms_error_um": (s.get("settled") or {}).get("rms_error_um"),
               "settled": (s.get("settled") or {}).get("settled"),
               "ensemble_max_error_um": (s.get("ensemble") or {}).get("ensemble_max_error_um")}
            | ({"error": s["error"]} if "error" in s else {})
            for (c, k), s in sims.items()}
    summary = {"out": str(out), "simulations": rows, "studies": sorted(studies),
               "make_all_seconds": elapsed,
               "diagnose_sweep": None if sweep is None else {
                   g: {name: c["passed"] for name, c in r["criteria"].items()}
                   for g, r in sweep["generators"].items()}}
    emit(summary, as_json, f"wrote {out} ({len(sims)} simulations, {len(studies)} studies)")
