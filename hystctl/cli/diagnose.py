"""``hystctl diagnose``: name the physical cause of model discrepancy and measure the gain."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import typer

from hystctl.cli.app import OLD_CONFIG_HELP, app, config_argument, deferred, emit, progress
from hystctl.errors import ConfigError
from hystctl.io.files import check_output_folder, staged

synthetic_dataset = deferred("hystctl.experiments.diagnose", "synthetic_dataset")
run_diagnose = deferred("hystctl.experiments.diagnose", "run_diagnose")
markdown_summary = deferred("hystctl.experiments.diagnose", "markdown_summary")
plot_diagnosis = deferred("hystctl.figures.diagnosis", "plot_diagnosis")
diagnose_result = deferred("hystctl.results.diagnose")

#: A ``diagnose`` argument with one of these endings is its config, not a data file.
CONFIG_SUFFIXES = (".yaml", ".yml")


def data_and_config(args: list[str], option: Path | None) -> tuple[list[str], Path | None]:
    """``diagnose DATA... [CONFIG]``: the data arguments, and the config (the one argument
    ending in .yaml or .yml, else the deprecated ``--config``)."""
    configs = [a for a in args if a.lower().endswith(CONFIG_SUFFIXES)]
    if len(configs) > 1:
        raise ConfigError(f"diagnose takes one CONFIG, got {', '.join(configs)}; give the "
                          "data folders or files, then one YAML config")
    data = [a for a in args if a not in configs]
    if not data:
        raise ConfigError(f"diagnose {configs[0]}: no data; give the data folders or files, "
                          "then the config: hystctl diagnose DATA... [CONFIG]")
    config = config_argument(Path(configs[0]) if configs else None, option,
                             "hystctl diagnose DATA... CONFIG")
    return data, config


@app.command()
def diagnose(
    data: list[str] = typer.Argument(
        ..., metavar="DATA... [CONFIG]",
        help="Data folders or files, then the YAML config (configs/diagnose.yaml; the "
             "argument ending in .yaml or .yml; built-in defaults if omitted)."),
    holdout: list[str] = typer.Option(
        None, "--holdout",
        help="Held-out file glob (name, stem or path end); repeat the flag for several: "
             "--holdout 'major_16*' --holdout dwell_b.csv."),
    out: Path = typer.Option(Path("results/diagnose"), "--out", help="Output folder."),
    config_option: Path | None = typer.Option(None, "--config", hidden=True,
                                              help=OLD_CONFIG_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Fit the base model, test each catalogued cause on held-out files, report."""
    from hystctl.experiments.diagnose import DiagnoseConfig, progress_total
    from hystctl.figures.diagnosis import FIGURES
    from hystctl.io.config import load_config
    from hystctl.io.data import read_dataset

    data, config_path = data_and_config(list(data), config_option)
    check_output_folder(out, ("diagnose.h5", "summary.md", *FIGURES))
    config = load_config(DiagnoseConfig, config_path)
    settings = config.diagnose
    if holdout:
        settings = replace(settings, holdout=list(holdout))
    experiments = read_dataset(data)
    with progress("diagnose", total=progress_total(settings)) as advance:
        result = run_diagnose(experiments, settings, advance)
    # figures and summary to temporaries, then the HDF5 result, then the rest renamed
    # into place: a failure anywhere leaves no new file, a kill no partial one
    figures = [out / name for name in FIGURES]
    with staged(out / "diagnose.h5", *figures, out / "summary.md") as (
            h5, residuals, fingerprints, static, md):
        plot_diagnosis(result, residuals, fingerprints, static)
        md.write_text(markdown_summary(result), encoding="utf-8")
        diagnose_result.write(h5, result, config)
    summary = {**result.summary(), "out": str(out), "figures": [str(p) for p in figures]}
    text = "\n".join([
        f"cause: {result.cause}"
        + (f" (also: {', '.join(a.cause for a in result.also if a.accepted)})"
           if any(a.accepted for a in result.also) else "")
        + f"; static base: {result.static_base}",
        result.evidence,
        f"held out: {', '.join(result.holdout)} ({result.holdout_reason})",
        f"held-out RMSE base {result.base.holdout_rmse:.3%} -> extended "
        f"{result.extended.holdout_rmse:.3%} (gain {result.gain_split:.1%}; over every "
        f"file held out in turn {result.gain:.1%})",
        *[f"  {c.cause:26s} {c.static_base[:5]:6s} {c.status:14s} {c.reason}"
          for c in result.candidates],
        f"wrote {out}/diagnose.h5, summary.md, {', '.join(p.name for p in figures)}",
    ])
    emit(summary, as_json, text)


@app.command("diagnose-synth")
def diagnose_synth(
    out: Path = typer.Argument(..., metavar="OUT", help="Folder for the generated data files."),
    config: Path | None = typer.Argument(
        None, metavar="CONFIG", help="YAML config (its synthetic section; "
        "configs/diagnose.yaml); built-in defaults if omitted."),
    effect: str = typer.Option(None, "--effect", help="Hidden effect (or none)."),
    seed: int = typer.Option(None, "--seed", help="Random seed."),
    noise: str = typer.Option(None, "--noise", help="white or ar1."),
    config_option: Path | None = typer.Option(None, "--config", hidden=True,
                                              help=OLD_CONFIG_HELP),
    generator: str = typer.Option("hem", "--generator",
                                  help="hem (the model diagnose fits), ja (Jiles-Atherton) "
                                       "or bw (Bouc-Wen)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Generate a 7-file synthetic data set with one hidden effect (for diagnose)."""
    from hystctl.experiments.diagnose import DiagnoseConfig
    from hystctl.io.config import load_config
    from hystctl.io.data import write_experiment

    config_path = config_argument(config, config_option, "hystctl diagnose-synth OUT CONFIG")
    check_output_folder(out, option="OUT")
    spec = load_config(DiagnoseConfig, config_path).synthetic
    changes = {k: v for k, v in (("effect", effect), ("seed", seed), ("noise", noise))
               if v is not None}
    spec = replace(spec, **changes)
    ds = synthetic_dataset(spec, generator)  # a generator not in sweep.GENERATORS: one line
    paths = [str(write_experiment(out / f"{e.name}.csv", e)) for e in ds.experiments]
    summary = {"effect": ds.effect, "strength": ds.strength, "files": paths, "seed": spec.seed,
               "generator": generator}
    emit(summary, as_json, f"wrote {len(paths)} files to {out} (hidden: {ds.effect})")
