"""``hystctl diagnose-sweep``: confusion matrix and null false-positive rate, per generator."""

from __future__ import annotations

from pathlib import Path

import typer

from hystctl.cli.app import (
    OLD_CONFIG_HELP,
    app,
    config_argument,
    emit,
    progress,
    scheduler_address,
)
from hystctl.errors import ConfigError
from hystctl.io.files import check_output


def _generators(value: str) -> tuple[str, ...]:
    """``both``: hem and ja (as before bw existed); ``all``: every generator."""
    from hystctl.diagnosis.sweep import BOTH, GENERATORS

    if value in ("both", "all"):
        return BOTH if value == "both" else GENERATORS
    if value not in GENERATORS:
        raise ConfigError(f"--generator {value!r}: use {', '.join(GENERATORS)}, both or all")
    return (value,)


@app.command("diagnose-sweep")
def diagnose_sweep(
    config: Path | None = typer.Argument(
        None, metavar="CONFIG", help="YAML config (configs/diagnose.yaml); its diagnose "
        "section is used; built-in defaults if omitted."),
    generator: str = typer.Option("both", "--generator",
                                  help="hem (the model diagnose fits), ja (Jiles-Atherton), "
                                       "bw (Bouc-Wen), both (hem and ja) or all."),
    effect: list[str] = typer.Option(None, "--effect",
                                     help="Hidden effect to run (repeat the flag for several; "
                                          "default: every catalogued effect and the "
                                          "compounds rate_dependence+sensor_delay and "
                                          "rate_dependence+sensor_offset)."),
    seeds: int = typer.Option(6, "--seeds", help="Seeds per catalogued effect (1000..)."),
    null_seeds: int = typer.Option(40, "--null-seeds",
                                   help="Null sets (2000..; AR(1) and white noise alternate)."),
    jobs: int = typer.Option(2, "--jobs", "--workers",
                             help="Local worker processes (one BLAS thread each; 1: in this "
                                  "process)."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Dask distributed scheduler address (default "
        "$HYSTCTL_SCHEDULER; unset: local workers)."),
    samples_per_cycle: int = typer.Option(600, "--samples-per-cycle",
                                          help="Samples per drive period."),
    effect_noise: str = typer.Option("white", "--effect-noise",
                                     help="Noise of the effect sets: white or ar1."),
    config_option: Path | None = typer.Option(None, "--config", hidden=True,
                                              help=OLD_CONFIG_HELP),
    out: Path = typer.Option(Path("results/diagnose-sweep.h5"), "--out",
                             help="HDF5 result path."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Diagnose generated sets with each effect hidden and null sets; score per generator."""
    from hystctl.diagnosis.sweep import HIDDEN, SweepSettings
    from hystctl.experiments.diagnose import DiagnoseConfig
    from hystctl.experiments.sweep import SweepConfig, markdown, run
    from hystctl.io.config import load_config
    from hystctl.io.limits import MAX_SAMPLES_PER_CYCLE, check_batch_runs, check_count
    from hystctl.results import sweep as sweep_result
    from hystctl.runs import Store, engine_runner

    config_path = config_argument(config, config_option, "hystctl diagnose-sweep CONFIG")
    check_output(out)
    check_count(samples_per_cycle, MAX_SAMPLES_PER_CYCLE, "--samples-per-cycle",
                "samples per drive period", "diagnose-sweep", "give fewer, e.g. 600")
    settings = SweepSettings(generators=_generators(generator),
                             effects=tuple(effect) if effect else HIDDEN, seeds=seeds,
                             null_seeds=null_seeds, jobs=jobs,
                             samples_per_cycle=samples_per_cycle, effect_noise=effect_noise)
    check_batch_runs(settings.runs(), "diagnose-sweep", "--seeds / --null-seeds")
    config = SweepConfig(settings, load_config(DiagnoseConfig, config_path).diagnose)
    scheduler = scheduler_address(scheduler)
    # every set is a content-addressed run of the run engine, beside the result
    runner = engine_runner(Store(out.parent / "store"), workers=jobs, scheduler=scheduler,
                              numba_cache=str(out.parent / "numba-cache"))
    with progress("diagnose-sweep", total=settings.runs()) as advance:
        result = run(config, advance, runner)
    sweep_result.write(out, result, config)
    summary = {**result.summary(), "out": str(out),
               "rows": [{k: v for k, v in r.items() if k != "candidates"}
                        for r in result.rows]}
    verdict = "all criteria met" if result.passed else "criteria NOT all met"
    text = (markdown(result.summary()) + f"\n{len(result.rows)} sets in "
            f"{result.seconds:.0f} s; {verdict}; wrote {out}")
    emit(summary, as_json, text)
