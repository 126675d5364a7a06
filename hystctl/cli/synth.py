"""``hystctl synth --h2|--hinf``: weighted plant (22), H2 / H-infinity controller, analysis."""

from __future__ import annotations

from pathlib import Path

import typer

from hystctl.cli.app import app, deferred, design_of_case, emit
from hystctl.errors import ConfigError
from hystctl.io.files import check_output, with_figure

run_synth = deferred("hystctl.experiments.synth", "run_synth")
synth_result = deferred("hystctl.results.synth")


def repetitive_text(check: object, rc: object) -> str:
    """Two lines: the repetitive part and its stability check."""
    where = "reference input" if rc.reference else "error"
    return (f"repetitive: N = {rc.period} samples ({rc.stroke_frequency:g} Hz), "
            f"{rc.q.size} Q taps, {rc.l.size} learning taps, correction to the {where}\n"
            f"  max |Q (1 - L T)| = {check.worst_case:.4f} over {check.loops} loops (nominal "
            f"{check.nominal:.4f}; margin {rc.margin:g}); a repeating error is left at "
            f"<= {check.harmonic_factor:.3f} of itself at the stroke's harmonics below the Q "
            f"cut-off (steady state); 60 Hz tone -> error gain "
            f"{check.tone_gain:.4f} (feedback alone {check.tone_gain_feedback:.4f})")


@app.command()
def synth(
    config: Path | None = typer.Argument(
        None, metavar="CONFIG",
        help="YAML config (configs/synth.yaml); built-in defaults if omitted."
    ),
    h2: bool = typer.Option(False, "--h2", help="H2 design (Theorem 1, controller (29))."),
    hinf: bool = typer.Option(False, "--hinf", help="H-infinity design (Theorem 2, (32))."),
    case: str = typer.Option(
        "case-ii", "--case", help="The case whose disturbance weight W_d is designed for: "
        "case-ii or case-iii (case-i runs the case-ii design)."),
    structure: str | None = typer.Option(
        None, "--structure", help="Overrides the config's controller.structure (default "
        "1dof): 1dof (K sees e = r - y, the paper's) or feedforward "
        "(the same feedback plus the model-based feedforward of the known reference through "
        "the inverse of (21), with 1.5 samples of preview) or 2dof (a synthesized two-input "
        "K on r and y_measured, the config's two_dof weights)."),
    out: Path | None = typer.Option(
        None, "--out", help="HDF5 result [default results/synth-<kind>-<ii|iii>.h5; "
        "another structure in a folder of its name, e.g. results/feedforward/ or "
        "results/2dof-repetitive/, for simulate --controllers]."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Design the weights, build G, check A1-A5, synthesize and verify one controller."""
    from hystctl.control.controller import STRUCTURES
    from hystctl.experiments.names import structure_tag
    from hystctl.experiments.synth import SynthConfig
    from hystctl.figures.control import plot_synthesis
    from hystctl.io.config import load_config

    if h2 == hinf:
        raise ConfigError("give exactly one of --h2 or --hinf")
    case = design_of_case(case)  # the design: ii or iii
    if structure is not None and structure not in STRUCTURES:
        raise ConfigError(f"--structure {structure!r}; use one of {', '.join(STRUCTURES)}")
    kind = "h2" if h2 else "hinf"
    cfg = load_config(SynthConfig, config)
    structure = structure or cfg.controller.structure
    # another structure gets a folder of its own, where simulate --controllers finds it,
    # so it never replaces the paper's controller
    tag = structure_tag(structure, cfg.repetitive.enabled)
    out = out or Path("results", *([tag] if tag else []), f"synth-{kind}-{case}.h5")
    check_output(out, out.with_suffix(".png"))
    result = run_synth(cfg, kind, case, source=config, structure=structure)
    summary = result.summary()
    a, s = result.analysis, result.synthesis
    f = a.frequency
    weights = result.weight_responses()
    # a plotting or writing failure leaves neither new file
    path, png = with_figure(
        out, lambda p: plot_synthesis(p, f, weights, a.S, a.Sd,
                                      f"{kind.upper()} design, case {case}: "
                                      f"gamma = {s.gamma:.4g}"),
        lambda p: synth_result.write(p, result, cfg))
    summary["out"] = str(path)
    summary["figure"] = str(png)
    m = a.margins
    text = (
        f"{kind} case {case}: gamma = {s.gamma:.5g}, ||T||_2 = {a.h2_norm:.5g}, "
        f"||T||_inf = {a.hinf_norm:.5g}\n"
        f"states: entrywise {result.counts.entrywise} -> minimal "
        f"{result.counts.entrywise_minimal}; "
        f"interconnection {result.counts.interconnection}\n"
        f"|S(1 Hz)| = {a.S_1hz:.4g}, |S(60 Hz)| = {a.S_60hz:.4g}, stable = {a.stable}, "
        f"GM = {m['gain_margin_lower_db']:.3g} / +{m['gain_margin_upper_db']:.3g} dB "
        f"(lower / upper), PM = {m['phase_margin_deg']:.3g} deg\n"
        + (f"structure {structure}: the feedforward is outside the loop, so the checks above "
           "are the whole loop's\n" if structure == "feedforward" else "")
        + ("structure 2dof: margins and |S| are the feedback loop's (K_y); gamma and "
           "||T|| are the two-input design's\n" if structure == "2dof" else "")
        + (repetitive_text(result.repetitive, s.controller.repetitive) + "\n"
           if result.repetitive is not None else "")
        + f"wrote {path} and {png}"
    )
    emit(summary, as_json, text)
