"""``hystctl study NAME``: the studies beyond the paper (50 Hz stroke, mismatch, Delta-H, bias)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from hystctl.cli.app import (
    INVERSE_MODEL_HELP,
    MODEL_HELP,
    app,
    deferred,
    emit,
    obtain_controller,
    progress,
    scheduler_address,
    with_models,
    with_results_dir,
)
from hystctl.errors import ConfigError, HystctlError, SimulationError
from hystctl.experiments.names import STUDIES, run_tag
from hystctl.io.files import check_output, staged
from hystctl.names import DESIGNS, KINDS

if TYPE_CHECKING:
    from hystctl.control.controller import Controller
    from hystctl.experiments.simulate import SimulateConfig

st = deferred("hystctl.experiments.study")
study_result = deferred("hystctl.results.study")

#: Studies whose first argument is a result file, and the command that writes it.
RESULT_STUDIES = {"discrepancy": "diagnose", "round-trip": "fit"}


def _speed_controllers(cfg: st.StudyConfig, kinds: tuple[str, ...]
                       ) -> tuple[dict[tuple[str, str, str], tuple[Controller, str]],
                                  dict[str, tuple[float, float, float]]]:
    """Synthesize the 50 Hz designs in-process from ``speed.synth_config`` and its variants.

    Returns the controllers by (variant, kind, design) and each variant's
    (W_e gain, W_e pole, W_u) for the study's bound on |S|.
    """
    from hystctl.experiments.synth import SynthConfig, run_synth, vary
    from hystctl.io.config import load_config

    path = Path(cfg.speed.synth_config)
    synth_cfg = vary(load_config(SynthConfig, path), "analysis.points",
                     cfg.speed.analysis_points)
    center = synth_cfg.weights.reference.center
    if abs(center - cfg.speed.reference_center) > 1e-9 * max(1.0, center):
        raise ConfigError(
            f"{path}: weights.reference.center = {center:g} Hz but speed.reference_center = "
            f"{cfg.speed.reference_center:g} Hz; re-centre W_r at the stroke frequency"
        )
    configs = {}
    for variant, overrides in cfg.speed.variants.items():
        variant_cfg = synth_cfg
        for key, value in overrides.items():
            if isinstance(value, str):  # YAML 1.1 reads 9.0e7 (no exponent sign) as text
                try:
                    value = float(value)
                except ValueError:
                    pass
            try:
                variant_cfg = vary(variant_cfg, key, value)
            except (TypeError, AttributeError):
                raise ConfigError(f"speed.variants.{variant}: unknown synthesis key {key!r}; "
                                  "give a dotted key of the synth config") from None
            except HystctlError as exc:
                raise ConfigError(f"speed.variants.{variant}.{key}: {exc}") from None
        configs[variant] = (variant_cfg, overrides)
    out = {}
    weights = {v: (c.weights.error.gain, c.weights.error.pole, c.weights.control)
               for v, (c, _) in configs.items()}
    for variant, (variant_cfg, overrides) in configs.items():
        for kind in kinds:
            for design in DESIGNS:
                try:
                    res = run_synth(variant_cfg, kind, design)
                except HystctlError:
                    continue  # reported as a row with "synthesis failed"
                out[(variant, kind, design)] = (
                    res.synthesis.controller, f"synthesized from {path} + {overrides}")
    return out, weights


def study_runner(sim: SimulateConfig, engine: tuple[int, str | None], label: str
                 ) -> st.Runner:
    """The run engine as a study's :data:`~hystctl.experiments.study.Runner`: records
    content-addressed in ``<results_dir>/store``, ``engine`` = (local workers, Dask
    scheduler or None), a progress bar over the study's runs."""
    from hystctl.runs import Store, simulate_runner

    workers, scheduler = engine
    results_dir = Path(sim.controllers.results_dir)

    def run(runs: list[st.StudyRun]) -> list[dict]:
        with progress(f"{label}: {len(runs)} runs", len(runs)) as advance:
            return simulate_runner(Store(results_dir / "store"), workers=workers,
                                   scheduler=scheduler,
                                   numba_cache=str(results_dir / "numba-cache"),
                                   progress=advance)(runs)
    return run


def _run(name: str, cfg: st.StudyConfig, sim: SimulateConfig, kind: str,
         engine: tuple[int, str | None] = (1, None)
         ) -> tuple[st.StudyResult, dict[str, tuple[Controller, str]]]:
    """Run study ``name`` with the controllers it needs; (result, controllers used).

    Every closed-loop run goes through the run engine (:mod:`hystctl.runs`):
    ``engine`` = (workers, scheduler); 1 worker runs them in this process.
    """
    runner = study_runner(sim, engine, f"study {name}")
    return _STUDY_RUNS.get(name, _bias_study)(cfg, sim, kind, runner, engine)


#: What :func:`_run` returns: the study's result and the controllers it used by name.
Ran = tuple["st.StudyResult", dict[str, tuple["Controller", str]]]


def _speed_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                 engine: tuple[int, str | None]) -> Ran:
    """``study milling-50hz``: the speed variants' controllers of both kinds at 50 Hz."""
    ctrls, weights = _speed_controllers(cfg, KINDS)
    result = st.run_speed(cfg, sim, {k: v[0] for k, v in ctrls.items()}, weights, runner)
    return result, {f"{n}-{k}-{d}": v for (n, k, d), v in ctrls.items()}


def _mismatch_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                    engine: tuple[int, str | None]) -> Ran:
    """``study mismatch``: the configured case's controller against rod parameter draws
    (case iii runs the case iii design, as ``simulate case-iii`` does)."""
    from hystctl.experiments.simulate import DESIGN_FOR_CASE

    design = DESIGN_FOR_CASE[cfg.mismatch.case]
    used = {design: obtain_controller(sim, kind, design, None)}
    return st.run_mismatch(cfg, sim, used[design][0], runner=runner), used


def _robust_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                  engine: tuple[int, str | None]) -> Ran:
    """``study robust``: the weight search, its designs through the run engine."""
    from hystctl.experiments.synth import SynthConfig, vary
    from hystctl.io.config import load_config
    from hystctl.runs import Store, design_runner

    workers, scheduler = engine
    with progress("robust weight search", 2 * cfg.robust.candidates) as advance:
        designs = design_runner(
            Store(Path(sim.controllers.results_dir) / "store"), workers=workers,
            scheduler=scheduler,
            numba_cache=str(Path(sim.controllers.results_dir) / "numba-cache"),
            progress=advance)
        result = st.run_robust(cfg, sim, load_config(SynthConfig,
                                                     Path(cfg.robust.synth_config)),
                               vary, designs)
    return result, {}


def _delta_h_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                   engine: tuple[int, str | None]) -> Ran:
    """``study delta-h``: Algorithm 1's Delta-H with the case ii controller."""
    used = {"ii": obtain_controller(sim, kind, "ii", None)}
    return st.run_delta_h(cfg, sim, used["ii"][0], runner), used


def _stroke_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                  engine: tuple[int, str | None]) -> Ran:
    """``study stroke``: every kind and design under both stroke readings."""
    pairs = {(k, design): obtain_controller(sim, k, design, None)
             for k in KINDS for design in DESIGNS}
    used = {f"{k}-{design}": v for (k, design), v in pairs.items()}
    return st.run_stroke(cfg, sim, {pair: v[0] for pair, v in pairs.items()}, runner), used


def _scale_factor_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                        engine: tuple[int, str | None]) -> Ran:
    """``study scale-factor``: both kinds of the configured case's design over kappa."""
    from hystctl.experiments.simulate import DESIGN_FOR_CASE

    design = DESIGN_FOR_CASE[cfg.scale_factor.case]
    by_kind = {k: obtain_controller(sim, k, design, None) for k in KINDS}
    used = {f"{k}-{design}": v for k, v in by_kind.items()}
    return st.run_scale_factor(cfg, sim, {k: v[0] for k, v in by_kind.items()}, runner), used


def _bias_study(cfg: st.StudyConfig, sim: SimulateConfig, kind: str, runner: Any,
                engine: tuple[int, str | None]) -> Ran:
    """``study bias``: the case ii controller and, where configured and found, case iii's."""
    used = {"ii": obtain_controller(sim, kind, "ii", None)}
    if cfg.bias.case_iii_design == "iii":
        try:
            used["iii"] = obtain_controller(sim, kind, "iii", None)
        except HystctlError:
            pass  # the case iii rows say so
    return st.run_bias(cfg, sim, {k: v[0] for k, v in used.items()}, runner), used


#: Study name -> the function that runs it (:func:`_run`); any other name is the bias study.
_STUDY_RUNS = {
    "milling-50hz": _speed_study,
    "mismatch": _mismatch_study,
    "robust": _robust_study,
    "delta-h": _delta_h_study,
    "stroke": _stroke_study,
    "scale-factor": _scale_factor_study,
}


def _run_discrepancy(cfg: st.StudyConfig, sim: SimulateConfig, diagnosis: Path
                     ) -> tuple[st.StudyResult, dict[str, tuple[Controller, str]],
                                dict[str, str]]:
    """``study discrepancy``: the diagnose result's base and extended models in the loop.

    The 1 Hz runs use the controllers of ``hystctl synth`` (as ``simulate`` finds them);
    the 50 Hz runs the ``discrepancy.variant`` designs of the ``speed`` section.
    Returns the result, the controllers used and the provenance of both models.
    """
    from hystctl.experiments.simulate import DESIGN_FOR_CASE
    from hystctl.models.extensions import DynamicLoss
    from hystctl.results.models import read_model

    base = read_model(f"{diagnosis}#base", "study discrepancy")
    # a sensor delay or offset is not in the rod: the extended rod is the rest of the fit
    extended = read_model(f"{diagnosis}#extended", "study discrepancy", drop_sensor=True)
    if base.kind != "diagnose":
        raise ConfigError(f"{diagnosis}: study discrepancy needs a 'hystctl diagnose' result")
    models = {"base": (base.params, base.dynamic_loss),
              "extended": (extended.params, extended.dynamic_loss)}
    if extended.dynamic_loss.active:
        models["extended-static"] = (extended.params, DynamicLoss())
    freqs = st.discrepancy_frequencies(cfg, sim, extended.dynamic_loss)
    used: dict[str, tuple[Controller, str]] = {}
    controllers: dict[tuple[float, str, str], Controller] = {}
    designs = sorted({DESIGN_FOR_CASE[c] for c in cfg.discrepancy.cases})
    for kind in KINDS:
        for design in designs:
            pair = obtain_controller(sim, kind, design, None)
            used[f"{kind}-{design}"] = pair
            controllers[(freqs[0], kind, design)] = pair[0]
    if len(freqs) > 1:
        variant = cfg.discrepancy.variant
        if variant not in cfg.speed.variants:
            raise ConfigError(f"discrepancy.variant = {variant!r} is not a speed.variants name; "
                              f"use one of {', '.join(cfg.speed.variants)}")
        only = dataclasses.replace(cfg, speed=dataclasses.replace(
            cfg.speed, variants={variant: cfg.speed.variants[variant]}))
        fast, _ = _speed_controllers(only, KINDS)
        for (_, kind, design), pair in fast.items():
            used[f"{freqs[1]:g}hz-{kind}-{design}"] = pair
            controllers[(freqs[1], kind, design)] = pair[0]
    result = st.run_discrepancy(cfg, sim, models, controllers, extended.cause,
                                extended.dropped)
    return result, used, {**base.provenance("base_model"),
                          **extended.provenance("extended_model")}


def _run_round_trip(cfg: st.StudyConfig, sim: SimulateConfig, fit: Path,
                    engine: tuple[int, str | None] = (1, None)
                    ) -> tuple[st.StudyResult, dict[str, tuple[Controller, str]],
                               dict[str, str]]:
    """``study round-trip``: a fit of generated data against the set that made them.

    The known set is the fit config's ``model`` section, which ``hystctl fit``
    generates its data from when no ``--data`` is given; a fit of other data is
    refused (there is no truth to compare with).
    """
    from hystctl.experiments.simulate import DESIGN_FOR_CASE
    from hystctl.io.config import from_mapping
    from hystctl.models.parameters import HEMParameters
    from hystctl.results import fit as fit_result

    tree = fit_result.read(fit)
    _check_generated(fit, tree)
    fitted = fit_result.read_model(fit)
    try:
        truth = from_mapping(HEMParameters, tree["config"]["model"], str(fit), "config.model.")
    except (KeyError, TypeError):
        raise ConfigError(f"{fit}: no config.model section (the generating set)") from None
    intervals = _finite_intervals(tree)
    used: dict[str, tuple[Controller, str]] = {}
    for kind in KINDS:
        for design in sorted({DESIGN_FOR_CASE[c] for c in cfg.round_trip.cases}):
            used[f"{kind}-{design}"] = obtain_controller(sim, kind, design, None)
    result = st.run_round_trip(cfg, sim, fitted.params, fitted.quadrature, intervals, truth,
                               {tuple(k.split("-")): v[0] for k, v in used.items()},
                               study_runner(sim, engine, "study round-trip"))
    return result, used, fitted.provenance()


def _check_generated(fit: Path, tree: dict[str, Any]) -> None:
    """A :class:`ConfigError` unless every data set of the fit result ``tree`` was
    generated (there is no truth to compare a fit of measured data with)."""
    sources = [g.get("@attrs", {}).get("source", "") for g in tree.get("fit_data", {}).values()
               if isinstance(g, dict)]
    if not sources or not all(str(src).startswith("synthetic") for src in sources):
        raise ConfigError(f"{fit}: its fit data are not generated ({sources[:1]}); study "
                          "round-trip needs a 'hystctl fit' of its own synthetic data")


def _finite_intervals(tree: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """The fit result's finite 95 % intervals by parameter [SI]."""
    return {k: (float(v[0]), float(v[1])) for k, v in tree.get("intervals", {}).items()
            if k != "@attrs" and len(v) == 2 and all(math.isfinite(x) for x in v)}


def _figures(name: str, result: st.StudyResult, cfg: st.StudyConfig, sim: SimulateConfig,
             kind: str, paths: list[Path]) -> list[Path]:
    """The study's figures, drawn to ``paths`` (:func:`_figure_paths`: one, or one per
    run of the speed study)."""
    from hystctl.figures import simulation as figs

    figures: list[Path] = []
    png = paths[0] if paths else Path()
    tol = sim.loop.tolerance * 1e6
    ref = sim.reference
    # what every figure's peak is: |r - y| over the milling phase after its first period
    over = f"\npeak |r - y| over {figs.window_text((ref.metrics_start, ref.end_time))}"
    if name == "mismatch":
        window = (ref.metrics_start, min(cfg.mismatch.end_time, ref.end_time))
        figures.append(figs.mismatch_figure(
            result.rows, tol, result.summary["nominal_max_error_um"],
            png, f"case ii, {kind}: rod parameters +-"
            f"{100 * cfg.mismatch.spread:g} %, {cfg.mismatch.draws} draws"
            f"\npeak |r - y| over {figs.window_text(window)}"))
    elif name == "delta-h":
        figures.append(figs.delta_h_figure(result.rows, png,
                                           f"case ii, {kind}: Algorithm 1 Delta-H{over}"))
    elif name == "bias":
        figures.append(figs.bias_figure(result.rows, tol, png,
                                        f"{kind}: bias field H_0{over}"))
    elif name == "stroke":
        figures.append(figs.stroke_figure(
            result.rows, tol, png,
            f"stroke reading: peak-to-peak 1e-4 m (default) vs amplitude 1e-4 m{over}"))
    elif name == "scale-factor":
        figures.append(figs.scale_factor_figure(
            result.rows, tol, png,
            f"{cfg.scale_factor.case}: scale factor kappa (H_0 = {sim.loop.bias_field:g} A/m)"
            f"{over}"))
    elif name == "robust":
        figures.append(figs.robust_figure(
            result.rows, png,
            f"{cfg.robust.candidates} weight candidates ({cfg.robust.structure}): mismatch "
            f"draws within {tol:g} um against the nominal case ii peak{over}"))
    elif name == "round-trip":
        figures.append(figs.round_trip_figure(
            result.summary["groups"], png,
            f"fitted model vs the generating set: peak error with the fit's 95 % band{over}"))
    elif name == "discrepancy":
        figures.append(figs.discrepancy_figure(
            result.summary["groups"], tol, png,
            f"closed-loop cost of {result.summary['cause']} (rod: extended model)\npeak "
            "|r - y| over each stroke's milling phase after its first period"))
    else:
        sp = cfg.speed
        window = (sp.milling_start + 1.0 / sp.stroke_frequency, sp.end_time)
        for (label, run), path in zip(result.runs.items(), paths, strict=True):
            figures.append(figs.tracking_figure(
                run, path,
                f"{label}, {sp.stroke_frequency:g} Hz stroke (W_r at "
                f"{sp.reference_center:g} Hz)", window))
    return figures


def _figure_paths(name: str, result: st.StudyResult, out: Path) -> list[Path]:
    """Where :func:`_figures` puts the study's figures, beside its result ``out``."""
    if name in ("mismatch", "delta-h", "bias", "stroke", "scale-factor", "robust",
                "round-trip", "discrepancy"):
        return [out.with_suffix(".png")]
    return [out.with_name(f"{out.stem}-{label}.png") for label in result.runs]


@app.command()
def study(
    name: str = typer.Argument(..., metavar="NAME", help=f"One of: {', '.join(STUDIES)}."),
    config: Path | None = typer.Argument(
        None, metavar="RESULT", help="discrepancy: the 'hystctl diagnose' result; "
        "round-trip: the 'hystctl fit' result.  The other studies take no RESULT: their "
        "CONFIG comes right after NAME."
    ),
    discrepancy_config: Path | None = typer.Argument(
        None, metavar="CONFIG", help="YAML config (configs/study.yaml); built-in defaults "
        "if omitted."),
    controller: str = typer.Option(
        "h2", "--controller", help="h2 or hinf (milling-50hz, stroke and scale-factor run "
        "both)."),
    out: Path | None = typer.Option(
        None, "--out", help="HDF5 result; default <results_dir>/study-<name>.h5 (with "
        "-<model> appended for --model or --inverse-model)."),
    controllers: Path | None = typer.Option(
        None, "--controllers", help="Folder of synth-<kind>-<design>.h5 (overrides the "
        "simulate config's controllers.results_dir)."),
    model: Path | None = typer.Option(None, "--model", "--plant-model",
                                      help=MODEL_HELP),
    inverse_model: Path | None = typer.Option(None, "--inverse-model",
                                              help=INVERSE_MODEL_HELP),
    workers: int = typer.Option(
        1, "--workers", help="Run the study's closed-loop runs on N local worker processes "
        "(1: in this process); every run is content-addressed in <results_dir>/store "
        "(discrepancy runs here)."),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Run them on this Dask distributed scheduler (default "
        "$HYSTCTL_SCHEDULER)."),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Run one study beyond the paper; writes an HDF5 table, a figure and a summary."""
    from hystctl.experiments.simulate import SimulateConfig, check_kind
    from hystctl.io.config import load_config
    from hystctl.results.models import load_config_with_models

    if name not in STUDIES:
        raise SimulationError(f"unknown study {name!r}; use one of {', '.join(STUDIES)}")
    kind = check_kind(controller)
    source, config = _result_and_config(name, config, discrepancy_config)
    cfg = load_config(st.StudyConfig, config)
    sim, references = load_config_with_models(SimulateConfig, Path(cfg.simulate_config),
                                              "study")
    sim, attrs = with_models(with_results_dir(sim, controllers), model, inverse_model,
                             references, "study")
    results_dir = Path(sim.controllers.results_dir)
    out = out or results_dir / f"study-{name}{run_tag(attrs)}.h5"  # never the paper's
    check_output(out, out.with_suffix(".png"))
    scheduler = scheduler_address(scheduler)
    if workers < 1:
        raise ConfigError(f"--workers {workers}: must be >= 1")
    result, used = _run_study(name, cfg, sim, kind, source, (workers, scheduler), attrs)
    # these studies run both controllers whatever --controller says
    kinds = ("h2+hinf" if name in ("stroke", "scale-factor", "robust", *RESULT_STUDIES)
             else kind)
    written, figures = out, _figure_paths(name, result, out)
    with staged(out, *figures) as (tmp_out, *tmp_figures):  # the result and figures as a set
        study_result.write(tmp_out, name, result.rows,
                           {**result.summary, "controller_kind": kinds}, used,
                           {"study": cfg, "simulate": sim},
                           seed=cfg.mismatch.seed if name == "mismatch" else None,
                           attrs=attrs)
        _figures(name, result, cfg, sim, kind, tmp_figures)
        for tmp in tmp_figures:
            if tmp.stat().st_size == 0:
                tmp.unlink()  # a figure that was not drawn is not committed
        figures = [f for f, tmp in zip(figures, tmp_figures, strict=True) if tmp.exists()]
    summary = _summary(name, kinds, result, written, figures, attrs)
    emit(summary, as_json, _text(name, result, written))


def _result_and_config(name: str, config: Path | None, discrepancy_config: Path | None
                       ) -> tuple[Path | None, Path | None]:
    """(the result a study of :data:`RESULT_STUDIES` reads, the study config) from the
    positional arguments; one line where a result is missing or a CONFIG too many."""
    if name in RESULT_STUDIES:
        if config is None:
            what = RESULT_STUDIES[name]
            raise ConfigError(f"study {name} needs a 'hystctl {what}' result: hystctl study "
                              f"{name} {what.upper()}_RESULT [CONFIG]")
        return config, discrepancy_config
    if discrepancy_config is not None:
        raise ConfigError(f"study {name} takes one CONFIG, got {config} and "
                          f"{discrepancy_config}")
    return None, config


def _run_study(name: str, cfg: st.StudyConfig, sim: SimulateConfig, kind: str,
               source: Path | None, engine: tuple[int, str | None],
               attrs: dict[str, Any]) -> Ran:
    """Run study ``name``: the result studies on their ``source``, whose models'
    provenance goes into ``attrs``, the others by :func:`_run`."""
    if name == "discrepancy":
        result, used, model_attrs = _run_discrepancy(cfg, sim, source)
    elif name == "round-trip":
        result, used, model_attrs = _run_round_trip(cfg, sim, source, engine)
    else:
        return _run(name, cfg, sim, kind, engine)
    attrs.update(model_attrs)
    return result, used


def _summary(name: str, kinds: str, result: st.StudyResult, written: Path,
             figures: list[Path], attrs: dict[str, Any]) -> dict[str, Any]:
    """The JSON summary of a study: its result's summary and rows, the files written and
    ``attrs``; for a result study also the runs of its ways (not the static-part check)."""
    summary: dict[str, Any] = {"study": name, "controller": kinds, **result.summary,
                               "rows": result.rows, "out": str(written),
                               "figures": [str(f) for f in figures], **attrs}
    if name in RESULT_STUDIES:  # the runs of the study's ways (not the static-part check)
        summary["runs"] = [r for r in result.rows
                           if "error" not in r and r.get("plant") != "extended-static"]
    return summary


def _text(name: str, result: st.StudyResult, written: Path) -> str:
    lines = [f"study {name}: {len(result.rows)} runs -> {written}"]
    if name == "round-trip":
        for g in result.summary["groups"]:
            lines.append(
                f"  {g['case']} {g['controller']}: fit {g['fit_max_error_um']:.3f} um, truth "
                f"{g['truth_max_error_um']:.3f} um, +-{g['uncertainty_um']:.3f} um (95 %): "
                f"{'consistent' if g['consistent'] else 'OUTSIDE the band'}")
        return "\n".join(lines)
    if name == "discrepancy":
        rec = result.summary["recovered"]
        lines.append(f"  cause {result.summary['cause']}; recovered "
                     f"{'n/a' if rec is None else f'{100 * rec:.0f} %'} of the extra peak error")
        for g in result.summary["groups"]:
            lines.append(
                f"  {g['stroke_frequency_hz']:g} Hz {g['case']} {g['controller']}: trusting "
                f"{g['trusting_max_error_um']:.3f} um, after {g['after_max_error_um']:.3f} um, "
                f"promised {g['promised_max_error_um']:.3f} um")
        return "\n".join(lines)
    for key, value in result.summary.items():
        lines.append(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
    return "\n".join(lines)
