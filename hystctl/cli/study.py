"""``hystctl study NAME``: the studies beyond the paper (50 Hz stroke, mismatch, Delta-H, bias)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from hystctl.cli.app import (
    INVERSE_MODEL_HELP,
    MODEL_HELP,
    app,
    emit,
    obtain_controller,
    progress,
    with_models,
    with_results_dir,
)
from hystctl.control.controller import Controller
from hystctl.errors import ConfigError, HystctlError, SimulationError
from hystctl.experiments import study as st
from hystctl.experiments.simulate import DESIGN_FOR_CASE, SimulateConfig, check_kind
from hystctl.io.config import load_config
from hystctl.io.files import check_output
from hystctl.io.results import study as study_result


def _speed_controllers(cfg: st.StudyConfig, kinds: tuple[str, ...]
                       ) -> tuple[dict[tuple[str, str, str], tuple[Controller, str]],
                                  dict[str, tuple[float, float, float]]]:
    """Synthesize the 50 Hz designs in-process from ``speed.synth_config`` and its variants.

    Returns the controllers by (variant, kind, design) and each variant's
    (W_e gain, W_e pole, W_u) for the study's bound on |S|.
    """
    from hystctl.experiments.synth import SynthConfig, run_synth, vary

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
            for design in ("ii", "iii"):
                try:
                    res = run_synth(variant_cfg, kind, design)
                except HystctlError:
                    continue  # reported as a row with "synthesis failed"
                out[(variant, kind, design)] = (
                    res.synthesis.controller, f"synthesized from {path} + {overrides}")
    return out, weights


def _run(name: str, cfg: st.StudyConfig, sim: SimulateConfig, kind: str
         ) -> tuple[st.StudyResult, dict[str, tuple[Controller, str]]]:
    """Run study ``name`` with the controllers it needs; (result, controllers used)."""
    used: dict[str, tuple[Controller, str]] = {}
    if name == "milling-50hz":
        ctrls, weights = _speed_controllers(cfg, ("h2", "hinf"))
        result = st.run_speed(cfg, sim, {k: v[0] for k, v in ctrls.items()}, weights)
        used = {f"{n}-{k}-{d}": v for (n, k, d), v in ctrls.items()}
    elif name == "mismatch":
        used["ii"] = obtain_controller(sim, kind, "ii", None)
        with progress("mismatch Monte Carlo", cfg.mismatch.draws) as advance:
            result = st.run_mismatch(cfg, sim, used["ii"][0], advance)
    elif name == "delta-h":
        used["ii"] = obtain_controller(sim, kind, "ii", None)
        result = st.run_delta_h(cfg, sim, used["ii"][0])
    elif name == "stroke":
        pairs = {(k, design): obtain_controller(sim, k, design, None)
                 for k in ("h2", "hinf") for design in ("ii", "iii")}
        used = {f"{k}-{design}": v for (k, design), v in pairs.items()}
        result = st.run_stroke(cfg, sim, {pair: v[0] for pair, v in pairs.items()})
    elif name == "scale-factor":
        design = DESIGN_FOR_CASE[cfg.scale_factor.case]
        by_kind = {k: obtain_controller(sim, k, design, None) for k in ("h2", "hinf")}
        used = {f"{k}-{design}": v for k, v in by_kind.items()}
        result = st.run_scale_factor(cfg, sim, {k: v[0] for k, v in by_kind.items()})
    else:
        used["ii"] = obtain_controller(sim, kind, "ii", None)
        if cfg.bias.case_iii_design == "iii":
            try:
                used["iii"] = obtain_controller(sim, kind, "iii", None)
            except HystctlError:
                pass  # the case iii rows say so
        result = st.run_bias(cfg, sim, {k: v[0] for k, v in used.items()})
    return result, used


def _figures(name: str, result: st.StudyResult, cfg: st.StudyConfig, sim: SimulateConfig,
             kind: str, written: Path) -> list[Path]:
    """The study's figures beside its result file."""
    from hystctl.figures import simulation as figs

    figures: list[Path] = []
    stem = written.with_suffix("")
    tol = sim.loop.tolerance * 1e6
    if name == "mismatch":
        figures.append(figs.mismatch_figure(
            result.rows, tol, result.summary["nominal_max_error_um"],
            stem.with_suffix(".png"), f"case ii, {kind}: rod parameters +-"
            f"{100 * cfg.mismatch.spread:g} %, {cfg.mismatch.draws} draws"))
    elif name == "delta-h":
        figures.append(figs.delta_h_figure(result.rows, stem.with_suffix(".png"),
                                           f"case ii, {kind}: Algorithm 1 Delta-H"))
    elif name == "bias":
        figures.append(figs.bias_figure(result.rows, tol, stem.with_suffix(".png"),
                                        f"{kind}: bias field H_0"))
    elif name == "stroke":
        figures.append(figs.stroke_figure(
            result.rows, tol, stem.with_suffix(".png"),
            "stroke reading: peak-to-peak 1e-4 m (default) vs amplitude 1e-4 m"))
    elif name == "scale-factor":
        figures.append(figs.scale_factor_figure(
            result.rows, tol, stem.with_suffix(".png"),
            f"{cfg.scale_factor.case}: scale factor kappa (H_0 = {sim.loop.bias_field:g} A/m)"))
    else:
        for label, run in result.runs.items():
            figures.append(figs.tracking_figure(
                run, written.with_name(f"{written.stem}-{label}.png"),
                f"{label} at {cfg.speed.stroke_frequency:g} Hz (W_r at "
                f"{cfg.speed.reference_center:g} Hz)"))
    return figures


@app.command()
def study(
    name: str = typer.Argument(..., help=f"One of: {', '.join(st.STUDIES)}."),
    config: Path | None = typer.Argument(
        None, help="YAML config (configs/study.yaml); built-in defaults if omitted."
    ),
    controller: str = typer.Option(
        "h2", "--controller", help="h2 or hinf (milling-50hz, stroke and scale-factor run "
        "both)."),
    out: Path | None = typer.Option(
        None, "--out", help="HDF5 result; default <results_dir>/study-<name>.h5."),
    controllers: Path | None = typer.Option(
        None, "--controllers", help="Folder of synth-<kind>-<design>.h5 (overrides the "
        "simulate config's controllers.results_dir)."),
    model: Path | None = typer.Option(None, "--model", help=MODEL_HELP),
    inverse_model: Path | None = typer.Option(None, "--inverse-model",
                                              help=INVERSE_MODEL_HELP),
    as_json: bool = typer.Option(False, "--json", help="Print one JSON summary."),
) -> None:
    """Run one study beyond the paper; writes an HDF5 table, a figure and a summary."""
    if name not in st.STUDIES:
        raise SimulationError(f"unknown study {name!r}; use one of {', '.join(st.STUDIES)}")
    kind = check_kind(controller)
    cfg = load_config(st.StudyConfig, config)
    sim = with_results_dir(load_config(SimulateConfig, Path(cfg.simulate_config)), controllers)
    sim, attrs = with_models(sim, model, inverse_model)
    results_dir = Path(sim.controllers.results_dir)
    out = out or results_dir / f"study-{name}.h5"
    check_output(out, out.with_suffix(".png"))
    result, used = _run(name, cfg, sim, kind)
    # the stroke and scale-factor studies run both controllers whatever --controller says
    kinds = "h2+hinf" if name in ("stroke", "scale-factor") else kind
    written = study_result.write(out, name, result.rows,
                                 {**result.summary, "controller_kind": kinds}, used,
                                 {"study": cfg, "simulate": sim},
                                 seed=cfg.mismatch.seed if name == "mismatch" else None,
                                 attrs=attrs)
    figures = _figures(name, result, cfg, sim, kind, written)
    summary: dict[str, Any] = {"study": name, "controller": kind, **result.summary,
                               "rows": result.rows, "out": str(written),
                               "figures": [str(f) for f in figures], **attrs}
    emit(summary, as_json, _text(name, result, written))


def _text(name: str, result: st.StudyResult, written: Path) -> str:
    lines = [f"study {name}: {len(result.rows)} runs -> {written}"]
    for key, value in result.summary.items():
        lines.append(f"  {key}: {value:.4g}" if isinstance(value, float) else f"  {key}: {value}")
    return "\n".join(lines)
