"""``hystctl report``: results/report.md from the result files of a results folder."""

from __future__ import annotations

from pathlib import Path

import typer

from hystctl.cli.app import app, deferred, emit
from hystctl.errors import DataFormatError
from hystctl.io.files import check_output, write_text_atomic

build_report = deferred("hystctl.experiments.report", "build_report")


@app.command()
def report(
    results_dir: Path = typer.Argument(Path("results"), metavar="RESULTS_DIR",
                                       help="Folder of result files (default results)."),
    out: Path | None = typer.Option(None, "--out", help="Markdown file; default "
                                    "<results_dir>/report.md."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Write the reproduction report: Section 4 table beside the paper, the studies."""
    from hystctl.experiments.report import config_notes
    from hystctl.results.report import collect

    if not results_dir.is_dir():
        raise DataFormatError(f"{results_dir}: no such results folder; run make all first")
    check_output(out or results_dir / "report.md")
    folder = collect(results_dir)
    sims, studies, sweep, elapsed = (folder.simulations, folder.studies, folder.sweep,
                                     folder.make_all_seconds)
    text = build_report(sims, studies, make_all_seconds=elapsed, bench=folder.bench,
                        config_notes=config_notes(sims), diagnoses=folder.diagnoses,
                        sweep=sweep, feedforward=folder.feedforward,
                        feedforward_studies=folder.feedforward_studies,
                        robust_mismatch=folder.robust_mismatch, two_dof=folder.two_dof,
                        two_dof_studies=folder.two_dof_studies,
                        repetitive=folder.repetitive, runs=folder.runs,
                        inverses=folder.inverses)
    out = write_text_atomic(out or results_dir / "report.md", text)
    rows = {f"{c}/{k}": _simulation_row(s) for (c, k), s in sims.items()}
    runs = [_run_row(r) for r in folder.runs]
    summary = {"out": str(out), "simulations": rows, "runs": runs, "studies": sorted(studies),
               "make_all_seconds": elapsed,
               "diagnose_sweep": None if sweep is None else {
                   g: {name: c["passed"] for name, c in r["criteria"].items()}
                   for g, r in sweep["generators"].items()}}
    emit(summary, as_json, f"wrote {out} ({len(runs)} simulations, {len(studies)} studies)")


def _simulation_row(s: dict) -> dict:
    """The JSON row of one paper simulation ``s`` of the report: its metrics, convergence,
    settling and ensemble peak, and its file (or its error)."""
    from hystctl.experiments.report import is_converged

    return ({key: s.get("metrics", {}).get(key) for key in
             ("max_error_um", "rms_error_um", "meets_tolerance", "unstable")}
            | {"halved_step_change": (s.get("convergence") or {}).get("relative_change"),
               "converged": is_converged(s.get("convergence")), "verdict": s.get("verdict"),
               "settled_max_error_um": (s.get("settled") or {}).get("max_error_um"),
               "settled_rms_error_um": (s.get("settled") or {}).get("rms_error_um"),
               "settled": (s.get("settled") or {}).get("settled"),
               "ensemble_max_error_um": (s.get("ensemble") or {}).get("ensemble_max_error_um")}
            | ({"error": s["error"]} if "error" in s else {"file": s["label"].path}))


def _run_row(r: dict) -> dict:
    """The JSON row of one simulation run ``r`` of the results folder: its label's parts,
    peak error, verdict, convergence and warnings."""
    from hystctl.experiments.report import is_converged

    return {"file": r["label"].path, "case": r["label"].case, "controller": r["label"].kind,
            "design": r["label"].design, "structure": r["label"].structure,
            "model": r["label"].model.strip("`"), "inverse_model": r["label"].inverse.strip("`"),
            "stroke_frequency_hz": r["label"].stroke_hz, "paper_run": r["label"].paper,
            "max_error_um": r["metrics"].get("max_error_um"), "verdict": r.get("verdict"),
            "converged": is_converged(r.get("convergence")), "warnings": r["warnings"]}
