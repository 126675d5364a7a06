"""``hystctl simulate``: one closed-loop milling run of Section 4 (cases i-iii)."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

from hystctl.cli.app import (
    INVERSE_MODEL_HELP,
    MODEL_HELP,
    app,
    case_name,
    controller_design,
    deferred,
    emit,
    model_provenance,
    obtain_controller,
    resolve_models,
    warn,
    with_results_dir,
)
from hystctl.io.files import check_output, staged

run_checked_simulation = deferred("hystctl.experiments.simulate", "run_checked_simulation")
physics_warnings = deferred("hystctl.experiments.physics", "physics_warnings")
simulate_result = deferred("hystctl.results.simulate")

#: Exit code of a run that went unstable (its partial result is still written).
EXIT_UNSTABLE = 3


def settled_text(settled: Any) -> str:
    """One line: the periodic steady-state peak, or why there is none."""
    if settled is None:
        return "settled metric not run (checks.settled: false)"
    state = (f"settled after {settled.periods} milling periods" if settled.settled else
             f"NOT settled in {settled.max_periods} periods (last period shown)")
    return (f"settled (periodic steady state): peak {settled.max_error_um:.3f} um, RMS "
            f"{settled.rms_error_um:.3f} um; {state}, tolerance {100 * settled.tolerance:g} %")


def ensemble_text(ens: Any) -> str:
    """One line: the ensemble's median and range and its verdict."""
    st = ens.stats()
    rates = ", ".join(f"{r:g}" for r in sorted({float(x) for x in ens.control_rate}))
    return (f"ensemble ({st['n']} members: tone phase x initial-state round-off "
            f"{ens.relative_perturbation:g}, at {rates} Hz): peak median {st['median']:.3f} um, "
            f"range {st['min']:.3f}-{st['max']:.3f} um, {int(ens.meets_tolerance.sum())} of "
            f"{st['n']} within tolerance -> verdict {ens.verdict}"
            + (f" ({ens.note})" if ens.note else ""))


def ensemble_note(ens: Any) -> str:
    """A second title line where an ensemble ran: the figure shows member 0, the verdict
    is the ensemble's (its median and range)."""
    if ens is None:
        return ""
    st = ens.stats()
    return (f"\nshown: member 0 of {st['n']}; the ensemble's peak: median "
            f"{st['median']:.2f} um ({st['min']:.2f}-{st['max']:.2f} um) -> {ens.verdict}")


def diagnostics_text(dg: Any) -> str:
    """One line: quarter-stroke peaks, dominant error line, the no-tone peak."""
    return (f"  upper / lower quarter peak {dg.upper_quarter_max_error_um:.2f} / "
            f"{dg.lower_quarter_max_error_um:.2f} um; dominant error "
            f"{dg.dominant_frequency_hz:.1f} Hz ({dg.dominant_amplitude_um:.2f} um; stroke line "
            f"{dg.stroke_amplitude_um:.2f} um, tone line {dg.tone_amplitude_um:.2f} um), hold "
            f"{dg.hold_dominant_frequency_hz:.1f} Hz ({dg.hold_dominant_amplitude_um:.2f} um); "
            f"without the tone {dg.no_tone_max_error_um:.2f} um")


def learning_text(learning: Any, tolerance_um: float) -> str:
    """One line: the repetitive part's learning transient."""
    settle = (f"within {tolerance_um:g} um from period {learning.periods_to_settle}"
              if learning.periods_to_settle is not None
              else f"NOT within {tolerance_um:g} um at the last period")
    return (f"repetitive: {learning.period_max_error_um.size} periods, peak per period "
            f"{learning.period_max_error_um[0]:.2f} -> {learning.period_max_error_um[-1]:.2f} "
            f"um, {settle}; judged after {learning.judge_after_periods} learning periods")


def convergence_text(conv: Any) -> str:
    """One line: the measured change and the verdict, or why it was not measured."""
    if conv is None:
        return "halved-step check not run (checks.halved_step: false)"
    if not conv.measured:
        return f"NOT MEASURED whether it converged: {conv.note}"
    verdict = "converged" if conv.converged else "NOT CONVERGED"
    probes = (f", round-off probes ({conv.probes} per rate) move it by up to "
              f"{100 * conv.roundoff_change:.1f} %" if conv.probes else "")
    return (f"halved step ({conv.halved_step_rate:g} Hz): peak {conv.halved_step_max_error_um:.3f}"
            f" um, change {100 * conv.relative_change:.1f} %{probes} -> {verdict} "
            f"(threshold {100 * conv.threshold:g} %)")


def _outputs(out: Path) -> tuple[Path, Path, Path, Path]:
    """The result and its tracking, loops and learning figures."""
    return (out, out.with_suffix(".png"), out.with_name(out.stem + "-loops.png"),
            out.with_name(out.stem + "-learning.png"))


def _summary_text(result: Any, run: str, design: str, summary: dict, attrs: dict,
                  outputs: tuple[Path, Path, Path]) -> str:
    """The text summary of one simulation ``run`` ("case / kind"): its errors against the
    tolerance, convergence, settling, learning, ensemble and diagnostics, the paper's
    numbers and the files written (``outputs``: the result and its two figures)."""
    written, fig1, fig2 = outputs
    m = result.metrics
    if m.unstable:
        return (f"{run}: UNSTABLE, stopped at t = {m.stopped_at:.4g} s; partial "
                f"series in {written}")
    verdict = {"pass": "meets", "fail": "FAILS"}.get(
        result.verdict, f"verdict {result.verdict.upper()} against")
    return "\n".join([
        f"{run} ({design} design, {result.control_rate:g} Hz): milling peak "
        f"{m.max_error_um:.3f} um, RMS {m.rms_error_um:.3f} um, hold peak "
        f"{m.hold_max_error_um:.3f} um"
        + (" (member 0 of the ensemble below)" if result.ensemble is not None else "")
        + f" -> {verdict} the {m.tolerance_um:g} um tolerance",
        f"  {convergence_text(result.convergence)}",
        f"  {settled_text(result.settled)}",
        *([f"  {learning_text(result.learning, m.tolerance_um)}"]
          if result.learning is not None else []),
        *([f"  {ensemble_text(result.ensemble)}"] if result.ensemble is not None else []),
        *([diagnostics_text(result.diagnostics)] if result.diagnostics else []),
        f"  paper: {summary['paper']}"
        + (" (the paper's Terfenol-D rod, not this model)" if "model_source" in attrs
           else ""),
        f"  wrote {written}, {fig1.name}, {fig2.name}",
    ])


@app.command()
def simulate(
    case: str = typer.Argument(..., metavar="CASE",
                               help="case-i, case-ii or case-iii (Section 4)."),
    config: Path | None = typer.Argument(
        None, metavar="CONFIG",
        help="YAML config (configs/simulate.yaml); built-in defaults if omitted."
    ),
    controller: str = typer.Option("h2", "--controller", help="h2 or hinf."),
    controller_file: Path | None = typer.Option(
        None, "--controller-file",
        help="Use this 'hystctl synth' result instead of <results_dir>/synth-<kind>-<design>.h5.",
    ),
    controllers: Path | None = typer.Option(
        None, "--controllers", help="Folder of synth-<kind>-<design>.h5 and default outputs "
        "(overrides controllers.results_dir of the config)."),
    out: Path | None = typer.Option(
        None, "--out", help="HDF5 result; default <results_dir>/sim-<case>-<kind>.h5, "
        "with what makes the run differ from the paper's appended: the structure and the "
        "model files, e.g. sim-case-ii-h2-rod-fit.h5 for --model results/rod-fit.h5."
    ),
    model: Path | None = typer.Option(None, "--model", "--plant-model",
                                      help=MODEL_HELP),
    inverse_model: Path | None = typer.Option(None, "--inverse-model",
                                              help=INVERSE_MODEL_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Simulate the milling loop: plant (21) + homogenized energy model + controller."""
    from hystctl.experiments.names import run_tag
    from hystctl.experiments.simulate import (
        DESIGN_FOR_CASE,
        SimulateConfig,
        check_case,
        check_kind,
        simulation_summary,
    )
    from hystctl.figures.simulation import (
        learning_figure,
        loops_figure,
        metric_window,
        tracking_figure,
    )
    from hystctl.results.models import load_config_with_models

    case = check_case(case_name(case, "simulate"))
    kind = check_kind(controller)
    cfg, references = load_config_with_models(SimulateConfig, config, "simulate")
    cfg, used = resolve_models(with_results_dir(cfg, controllers), model, inverse_model,
                               references)
    attrs = model_provenance(used)
    if out is not None:  # a bad --out is refused before any work
        check_output(*_outputs(out))
    ctrl, source = obtain_controller(cfg, kind, DESIGN_FOR_CASE[case], controller_file)
    design = controller_design(controller_file, DESIGN_FOR_CASE[case])
    structure = ctrl.structure + ("-repetitive" if ctrl.repetitive is not None else "")
    # a run of another model or structure never takes the paper's run's name
    out = out or Path(cfg.controllers.results_dir) / (
        f"sim-{case}-{kind}{run_tag(attrs, ctrl.structure, ctrl.repetitive is not None)}.h5")
    check_output(*_outputs(out))
    result = run_checked_simulation(cfg, case, ctrl)
    warnings = physics_warnings(case, {"rod" if section == "material" else "inverse": m.data
                                       for section, m in used.items() if m.data is not None},
                                result.H, result.M)
    attrs |= {"design": design, "structure": structure, "warnings": warnings}
    stroke = f", {cfg.reference.stroke_frequency:g} Hz stroke"
    title = (f"{case}, {kind.upper()} controller ({design} design){stroke}"
             if controller_file is None
             else f"{case}, {kind.upper()} controller from {controller_file.name}{stroke}")
    written, fig1, fig2, *figures = _outputs(out)
    figures = [fig1, fig2] + (figures if result.learning is not None else [])
    # the result and its figures become visible as one set (the result last)
    with staged(written, *figures) as (tmp_result, tmp_tracking, tmp_loops, *tmp_learning):
        simulate_result.write(tmp_result, result, ctrl, kind, source, cfg, attrs)
        tracking_figure(result, tmp_tracking, title + ensemble_note(result.ensemble),
                        metric_window(result, cfg.reference))
        loops_figure(result, tmp_loops, title)
        for tmp in tmp_learning:
            learning_figure(result, tmp, title)
    summary = simulation_summary(result, case, kind, source)
    summary.update({"out": str(written), "figures": [str(f) for f in figures], **attrs})
    m = result.metrics
    text = _summary_text(result, f"{case} / {kind}", design, summary, attrs,
                         (written, fig1, fig2))
    emit(summary, as_json, text)
    for line in warnings:
        warn(line)
    if m.unstable:
        sys.stderr.write(
            f"hystctl: error: {case} / {kind} went unstable at t = {m.stopped_at:.4g} s "
            f"(|r - y| > {cfg.loop.divergence_limit:g} m); partial result flagged unstable in "
            f"{written}\n"
        )
        raise typer.Exit(EXIT_UNSTABLE)
