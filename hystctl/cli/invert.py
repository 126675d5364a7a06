"""``hystctl invert``: Figure 7, inversion errors of Algorithm 1 and the exact inverse."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import typer

from hystctl.cli.app import MODEL_HELP, app, deferred, emit, fitted_model
from hystctl.io.files import check_output, with_figure

run_invert = deferred("hystctl.experiments.invert", "run_invert")
invert_result = deferred("hystctl.results.invert")


@app.command()
def invert(
    config: Path | None = typer.Argument(
        None, metavar="CONFIG",
        help="YAML config (configs/invert.yaml); built-in defaults if omitted."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="HDF5 result file [default results/invert.h5; with a model file "
        "results/invert-<its name>.h5]."),
    model: Path | None = typer.Option(None, "--model", "--plant-model",
                                      help=MODEL_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Target sine magnetization -> inverse -> forward model: error d of both inverses."""
    from hystctl.experiments.invert import TIMING_REPEATS, InvertConfig
    from hystctl.experiments.names import model_tag
    from hystctl.figures.inverse import plot_inverse_errors
    from hystctl.results.models import load_config_with_models

    if out is not None:
        check_output(out, out.with_suffix(".png"))
    cfg, references = load_config_with_models(InvertConfig, config, "invert")
    fitted = fitted_model(model, "invert") or references.get("material")
    out = out or Path("results") / (
        "invert.h5" if fitted is None else f"invert-{model_tag(fitted.source)}.h5")
    check_output(out, out.with_suffix(".png"))
    result = run_invert(cfg, None if fitted is None else fitted.params)
    summary = result.summary()
    attrs = {} if fitted is None else {
        **fitted.provenance(), "material_json": json.dumps(dataclasses.asdict(fitted.params))}
    summary.update(attrs)
    # a plotting or writing failure leaves neither new file
    written, figure = with_figure(
        out, lambda p: plot_inverse_errors(result, p),
        lambda p: invert_result.write(p, result, cfg, attrs))
    summary["out"] = str(written)
    summary["figure"] = str(figure)
    a, e = summary["algorithm1"], summary["exact"]
    text = "\n".join(
        [
            f"Figure 7: {result.target.size} samples, Delta-H = {result.field_step:g} A/m",
            f"  Algorithm 1: max |d| = {a['max_abs_error_A_per_m']:.4g} A/m "
            f"({100 * a['max_rel_error']:.3g} %), RMS {a['rms_abs_error_A_per_m']:.4g} A/m",
            f"  exact:       max |d| = {e['max_abs_error_A_per_m']:.4g} A/m "
            f"({100 * e['max_rel_error']:.3g} %), RMS {e['rms_abs_error_A_per_m']:.4g} A/m",
            f"  largest relay jump {result.jump_bound:.4g} A/m; exact inverse "
            f"{result.speedup:.3g}x faster than Algorithm 1 (both warm, best of "
            f"{TIMING_REPEATS})",
            f"  wrote {written} and {figure}",
        ]
    )
    emit(summary, as_json, text)
