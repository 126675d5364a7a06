"""The tracking studies: milling-50hz, mismatch, delta-h, bias, stroke and scale-factor."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from hystctl.control.controller import KINDS, Controller
from hystctl.errors import SimulationError
from hystctl.experiments.simulate import (
    DESIGN_FOR_CASE,
    SimulateConfig,
    nominal_scale_factor,
)
from hystctl.experiments.study.config import MismatchStudy, SpeedStudy, StudyConfig, StudyResult
from hystctl.experiments.study.runs import (
    FAILED_ROW,
    ROW_METRICS,
    StudyRun,
    _checked_rows,
    _num,
    _row,
    _rows_of,
    _run_in_order,
    _unchecked,
    _with,
    _without_no_tone,
    in_process_runner,
    sensitivity,
    sensitivity_bound,
)
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters
from hystctl.runtime import Runner
from hystctl.simulation.closed_loop import CASES, TrackingTrace
from hystctl.simulation.ensemble import PASS, UNDETERMINED


def run_speed(config: StudyConfig, sim: SimulateConfig,
              controllers: dict[tuple[str, str, str], Controller],
              weights: dict[str, tuple[float, float, float]] | None = None,
              runner: Runner | None = None) -> StudyResult:
    """Every case and controller kind at the 50 Hz stroke, with the 50 Hz designs.

    Each run carries the halved-step check of ``sim.checks`` and, where it is not
    converged, the ensemble; not the no-tone re-run nor the settled metric (whose
    cap counts stroke periods, too short a time at 50 Hz).

    ``controllers`` maps (variant, kind, design) to the controller synthesized
    from ``config.speed.synth_config`` with that variant's overrides; ``weights``
    maps a variant to its (W_e gain [1/(m s)], W_e pole [1/s], W_u [1 per A/m]), for
    the bound on |S| at the stroke frequency.  Each row also carries the design's
    linear |S| at the stroke and at the 60 Hz sensor tone, the quasi-static
    estimate |S(f)| x stroke / 2 of the tracking error, and the part of the sensor
    tone the loop passes into y, |T(60 Hz)| x tone amplitude [um].
    """
    s = config.speed
    cfg = _with(sim, reference={"stroke_frequency": s.stroke_frequency,
                                "milling_start": s.milling_start, "end_time": s.end_time})
    tone = sim.noise.frequency
    # the settling cap counts stroke periods, 0.8 s at 50 Hz: shorter than the slow
    # closed-loop modes, so no settled metric here
    checked = _with(cfg, checks={"no_tone": False, "settled": False})
    jobs: list[tuple[dict, StudyRun | None]] = []
    bounds = {v: sensitivity_bound(*w, sim, s.stroke_frequency)
              for v, w in (weights or {}).items()}
    for variant in s.variants:
        for kind in KINDS:
            for case in CASES:
                design = "iii" if case == "case-iii" else "ii"
                ctrl = controllers.get((variant, kind, design))
                head = {"variant": variant, "case": case, "controller": kind}
                if ctrl is None:
                    jobs.append(({**head, "error": "synthesis failed"}, None))
                    continue
                head.update(_speed_linear(ctrl, sim, cfg, s.stroke_frequency,
                                          bounds.get(variant, math.nan)))
                jobs.append((head, StudyRun(checked, case, ctrl, trace=True)))
    done = _run_in_order(runner or in_process_runner(), jobs)
    rows = _rows_of(done)
    runs = {f"{head['variant']}-{head['case']}-{head['controller']}":
            TrackingTrace.from_dict(out["trace"])
            for head, out in done if out is not None and "error" not in out}
    return StudyResult("milling-50hz", rows, _speed_summary(rows, s, tone, bounds), runs)


def _speed_linear(ctrl: Controller, sim: SimulateConfig, cfg: SimulateConfig,
                  stroke_frequency: float, bound: float) -> dict[str, float]:
    """The linear columns of one :func:`run_speed` row: |S| at the stroke and at the
    sensor tone, the bound on |S| at the stroke, the quasi-static tracking error estimate
    and the tone passed into y [1, um]."""
    s_f = abs(sensitivity(ctrl, sim, stroke_frequency))
    s_t = sensitivity(ctrl, sim, sim.noise.frequency)
    return {"stroke_frequency_hz": stroke_frequency,
            "S_at_stroke": s_f, "S_at_tone": abs(s_t),
            "S_bound_at_stroke": bound,
            "linear_error_estimate_um": s_f * cfg.reference.stroke / 2 * 1e6,
            "tone_in_y_um": abs(1.0 - s_t) * sim.noise.amplitude * 1e6}


def _speed_summary(rows: list[dict], s: SpeedStudy, tone: float,
                   bounds: dict[str, float]) -> dict:
    """The summary of :func:`run_speed`: the runs meeting the tolerance or undetermined
    and the bound on |S| at the stroke of each variant."""
    ok = [r for r in rows if "error" not in r]
    summary: dict = {
        "stroke_frequency_hz": s.stroke_frequency,
        "tone_frequency_hz": tone,
        "cases_meeting_tolerance": sum(r["verdict"] == PASS for r in ok),
        "cases_undetermined": sum(r["verdict"] == UNDETERMINED for r in ok),
        "runs": len(rows),
    }
    summary.update({f"S_bound_{v}": b for v, b in bounds.items()})
    return summary


def perturbed_parameters(nominal: HEMParameters, study: MismatchStudy) -> list[dict]:
    """The seeded draws: each listed parameter times U(1 - spread, 1 + spread)."""
    rng = np.random.default_rng(study.seed)
    draws = []
    for _ in range(study.draws):
        factors = rng.uniform(1.0 - study.spread, 1.0 + study.spread, len(study.parameters))
        draws.append({name: getattr(nominal, name) * float(f)
                      for name, f in zip(study.parameters, factors, strict=True)})
    return draws


def run_mismatch(config: StudyConfig, sim: SimulateConfig, controller: Controller,
                 advance: Callable[[int], None] | None = None,
                 runner: Runner | None = None) -> StudyResult:
    """Case ii with the rod perturbed and the inverse nominal; the peak-error distribution.

    The nominal run and the draws run here, one after another (:func:`in_process_runner`),
    or through ``runner`` (local worker processes or a Dask cluster, with
    content-addressed results); the rows are the same.
    """
    s = config.mismatch
    plain = _unchecked(_with(sim, reference={"end_time": s.end_time}))
    nominal = plain.inverse_material or plain.material
    draws = perturbed_parameters(nominal, s)
    runs = [StudyRun(plain, s.case, controller)] + [
        StudyRun(dataclasses.replace(plain, material=dataclasses.replace(nominal, **values),
                                     inverse_material=nominal), s.case, controller)
        for values in draws]
    base, *summaries = (runner or in_process_runner(advance))(runs)
    if "error" in base:
        raise SimulationError(f"mismatch: the nominal run failed: {base['error']}")
    rows = []
    for i, (values, summary) in enumerate(zip(draws, summaries, strict=True)):
        # a draw whose run failed counts as not meeting the tolerance, with its error
        row = {"draw": i, **{f"factor_{k}": v / getattr(nominal, k) for k, v in values.items()},
               **{k: summary.get(k, FAILED_ROW.get(k)) for k in ROW_METRICS}}
        if "error" in summary:
            row["error"] = summary["error"]
        rows.append(row)
    peaks = np.array([_num(r["max_error_um"]) for r in rows])
    stable = np.isfinite(peaks)
    worst = int(np.nanargmax(peaks)) if np.any(stable) else 0
    summary = {
        "draws": s.draws, "spread": s.spread, "seed": s.seed, "case": s.case,
        "parameters": ", ".join(s.parameters), "parameter_count": len(s.parameters),
        "horizon_s": s.end_time,
        "nominal_max_error_um": _num(base["max_error_um"]),
        "median_max_error_um": float(np.median(peaks[stable])) if np.any(stable) else math.nan,
        "p95_max_error_um": float(np.percentile(peaks[stable], 95)) if np.any(stable)
        else math.nan,
        "worst_max_error_um": float(peaks[worst]) if np.any(stable) else math.nan,
        "fraction_meeting_tolerance": float(np.mean([bool(r["meets_tolerance"])
                                                     for r in rows])),
        "unstable_draws": int(np.sum(~stable)),
    }
    return StudyResult("mismatch", rows, summary)


def run_delta_h(config: StudyConfig, sim: SimulateConfig, controller: Controller,
                runner: Runner | None = None) -> StudyResult:
    """Peak tracking error of case ii and the inverse's cost per sample, per Delta-H.

    The cost is measured by the run itself (on a run-engine worker, with its one BLAS
    thread), on the run's own command signal M_0 + u.
    """
    s = config.delta_h
    cfg = _unchecked(sim)
    model = HomogenizedEnergyModel(cfg.inverse_material or cfg.material, cfg.quadrature)
    variants = [("algorithm1", step) for step in s.field_steps]
    if s.include_exact:
        variants.append(("exact", float("nan")))
    jobs = []
    for inverse, step in variants:
        loop = {"inverse": inverse}
        if inverse == "algorithm1":
            loop["inverse_field_step"] = float(step)
        jobs.append(({"inverse": inverse, "field_step_A_per_m": step},
                     StudyRun(_with(cfg, loop=loop), "case-ii", controller,
                              inverse_cost=(inverse, float(step), s.timing_repeats))))
    rows = []
    for (head, _), out in zip(jobs, (runner or in_process_runner())([j for _, j in jobs]),
                              strict=True):
        if "error" in out:
            raise SimulationError(f"delta-h {head}: {out['error']}")
        rows.append(_row(out, **head, inverse_us_per_sample=out["inverse_us_per_sample"],
                         inverse_us_spread=out["inverse_us_spread"],
                         timing_repeats=out["timing_repeats"],
                         evaluations_per_sample=out["evaluations_per_sample"],
                         inverse_max_abs_error_A_per_m=out["inverse_max_abs_error_A_per_m"],
                         loop_realtime_factor=out["realtime_factor"]))
    return StudyResult("delta-h", rows, {"control_rate_hz": cfg.loop.control_rate,
                                         "jump_bound_A_per_m": model.max_jump})


def run_bias(config: StudyConfig, sim: SimulateConfig, controllers: dict[str, Controller],
             runner: Runner | None = None) -> StudyResult:
    """Cases at each bias field H_0; ``controllers`` maps the design ('ii', 'iii') to K.

    Each run carries the halved-step check and, where it is not converged, the
    ensemble (no no-tone re-run, no settled metric).
    """
    s = config.bias
    jobs: list[tuple[dict, StudyRun | None]] = []
    for h0 in s.bias_fields:
        cfg = _with(sim, loop={"bias_field": float(h0)}, checks={"no_tone": False,
                                                                  "settled": False})
        for case in s.cases:
            design = s.case_iii_design if case == "case-iii" else "ii"
            head = {"case": case, "bias_field_A_per_m": float(h0)}
            if design not in controllers:
                jobs.append(({**head, "error": f"no case {design} controller"}, None))
                continue
            jobs.append(({"case": case, "design": design, "bias_field_A_per_m": float(h0)},
                         StudyRun(cfg, case, controllers[design])))
    rows = _checked_rows(runner or in_process_runner(), jobs, lambda out: {
        "bias_magnetization_A_per_m": out["bias_magnetization_A_per_m"],
        "scale_factor": out["scale_factor"],
        "max_coil_field_A_per_m": out["max_coil_field_A_per_m"]})
    return StudyResult("bias", rows, {"bias_fields_A_per_m": list(s.bias_fields),
                                      "default_bias_field_A_per_m": sim.loop.bias_field})


#: The halved-step columns of the stroke and scale-factor study rows.


def run_stroke(config: StudyConfig, sim: SimulateConfig,
               controllers: dict[tuple[str, str], Controller],
               runner: Runner | None = None) -> StudyResult:
    """Every case and kind under each stroke reading; ``controllers``: (kind, design) -> K.

    Each run carries the halved-step check, and each row the reading's largest |r|
    and the 60 Hz tone's share of it (the paper: "a 5 % noise to data ratio").
    """
    jobs: list[tuple[dict, StudyRun | None]] = []
    for reading, values in config.stroke.readings.items():
        ref = {"stroke": float(values["stroke"]), "hold_position": float(values["hold_position"])}
        cfg = _with(_without_no_tone(sim), reference=ref)
        head = {"reading": reading, "stroke_m": ref["stroke"],
                "hold_position_m": ref["hold_position"],
                "max_abs_r_m": cfg.reference.magnitude,
                "noise_to_magnitude": sim.noise.amplitude / cfg.reference.magnitude}
        for kind in KINDS:
            for case in CASES:
                design = DESIGN_FOR_CASE[case]
                row = {**head, "case": case, "controller": kind, "design": design}
                ctrl = controllers.get((kind, design))
                if ctrl is None:
                    jobs.append(({**row, "error": f"no {kind} case {design} controller"},
                                 None))
                    continue
                jobs.append((row, StudyRun(cfg, case, ctrl)))
    rows = _checked_rows(runner or in_process_runner(), jobs)
    ok = [r for r in rows if "error" not in r]
    summary = {f"passing_{name}": sum(r["verdict"] == PASS for r in ok if r["reading"] == name)
               for name in config.stroke.readings}
    summary.update({f"undetermined_{name}": sum(r["verdict"] == UNDETERMINED for r in ok
                                                if r["reading"] == name)
                    for name in config.stroke.readings})
    summary["runs"] = len(rows)
    summary["default_stroke_m"] = sim.reference.stroke
    return StudyResult("stroke", rows, summary)


def run_scale_factor(config: StudyConfig, sim: SimulateConfig,
                     controllers: dict[str, Controller],
                     runner: Runner | None = None) -> StudyResult:
    """Case iii at kappa = factor x the nominal kappa; ``controllers``: kind -> K.

    The bias point, the reference and the design stay as in ``sim``; each run
    carries the halved-step check.
    """
    s = config.scale_factor
    # kappa depends on the model, the bias point and the reference only: one for all kinds
    base_kappa = nominal_scale_factor(sim) if controllers else math.nan
    nominal = {kind: base_kappa for kind in controllers}
    quiet = _without_no_tone(sim)
    jobs = []
    for kind, ctrl in controllers.items():
        for factor in s.factors:
            kappa = float(factor) * base_kappa
            jobs.append(({"case": s.case, "controller": kind, "factor": float(factor),
                          "scale_factor": kappa},
                         StudyRun(_with(quiet, loop={"scale_factor": kappa}), s.case, ctrl)))
    rows = _checked_rows(runner or in_process_runner(), jobs)
    summary = {f"nominal_scale_factor_{k}": v for k, v in nominal.items()}
    summary["nominal_scale_factor"] = next(iter(nominal.values()), math.nan)
    summary["bias_field_A_per_m"] = sim.loop.bias_field
    summary["factors"] = list(s.factors)
    return StudyResult("scale-factor", rows, summary)


#: The three ways of ``discrepancy``: (rod model, inverse model) and what each stands for.
