"""``hystctl fit``: fit the homogenized energy model to M-H (and strain-H) data."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from hystctl.cli.app import app, deferred, emit
from hystctl.io.files import check_output, with_figure

run_fit = deferred("hystctl.experiments.fit", "run_fit")
synthetic_experiments = deferred("hystctl.experiments.fit", "synthetic_experiments")
plot_fit = deferred("hystctl.figures.fit", "plot_fit")
fit_result = deferred("hystctl.results.fit")


@app.command()
def fit(
    config_path: Path = typer.Argument(
        None, metavar="CONFIG",
        help="YAML config (configs/fit.yaml); built-in defaults if omitted."),
    data: list[str] = typer.Option(None, "--data", help="Fit data file or folder."),
    validate: list[str] = typer.Option(None, "--validate", help="Validation file or folder."),
    out: Path = typer.Option(Path("results/fit.h5"), "--out", help="HDF5 result path."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Fit (14) by least squares; report intervals, identifiability and RMSE."""
    from hystctl.experiments.fit import FitConfig
    from hystctl.io.config import load_config
    from hystctl.io.data import fit_inputs

    check_output(out, out.with_suffix(".png"))
    config = load_config(FitConfig, config_path)
    if data:
        config = replace(config, data=tuple(data))
    if validate:
        config = replace(config, validate=tuple(validate))
    fit_exps, val_exps, truth, seed = fit_inputs(config, synthetic_experiments)
    result = run_fit(config, fit_exps, val_exps, truth=truth, seed=seed)
    # a plotting or writing failure leaves neither new file
    _, png = with_figure(out, lambda p: plot_fit(result, p),
                         lambda p: fit_result.write(p, result, config, seed))
    summary = result.summary()
    summary["out"] = str(out)
    summary["figure"] = str(png)
    lines = ["hystctl fit: converged" + (f" (held {result.held})" if result.held else "")]
    for sym, value in result.symbols.items():
        c = result.confidence[sym]
        lines.append(f"  {sym:7s} = {value:.5g}" + (f" +- {c:.2g}" if c is not None else
                                                     f"   ({result.reasons.get(sym, '')})"))
    combos = {k: v for k, v in result.identifiable.items() if k not in result.symbols}
    if combos:
        lines.append("  identifiable combinations (95 % half-width):")
    for name, value in combos.items():
        c = result.identifiable_confidence[name]
        lines.append(f"  {name:7s} = {value:.5g} +- {c:.2g}")
    for d in result.weak_directions:
        lines.append(f"  {d['status']} direction: {d['combination']} (relative singular "
                     f"value {d['relative_singular_value']:.2g})")
    for k, v in summary["fit_rmse"].items():
        lines.append(f"  fit RMSE {k}: {v['abs']:.4g} ({v['percent']:.2f} % of range)")
    for k, v in summary["validate_rmse"].items():
        lines.append(f"  validation RMSE {k}: {v['abs']:.4g} ({v['percent']:.2f} % of range)")
    lines += [f"  note: {n}" for n in result.notes]
    lines.append(f"  wrote {out} and {png}")
    emit(summary, as_json, "\n".join(lines))
