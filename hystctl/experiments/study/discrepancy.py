"""The ``discrepancy`` study: the closed-loop consequence of a diagnosed extension."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from hystctl.control.controller import KINDS, Controller
from hystctl.errors import SimulationError
from hystctl.experiments.simulate import (
    DESIGN_FOR_CASE,
    SimulateConfig,
    probe_peaks,
    run_simulation,
)
from hystctl.experiments.study.config import StudyConfig, StudyResult
from hystctl.experiments.study.runs import _result_row, _with
from hystctl.models.extensions import DynamicLoss
from hystctl.models.parameters import HEMParameters
from hystctl.simulation.closed_loop import ClosedLoopResult

DISCREPANCY_WAYS = (
    ("extended", "base", "trusting the base model"),
    ("extended", "extended", "after the extension"),
    ("base", "base", "what the base model promises"),
)


def discrepancy_frequencies(config: StudyConfig, sim: SimulateConfig,
                            extended: DynamicLoss) -> list[float]:
    """Stroke frequencies [Hz] the discrepancy study runs: the config's, and the 50 Hz
    stroke where asked or (``auto``) where the extension is rate dependent."""
    d = config.discrepancy
    high = d.high_frequency == "always" or (d.high_frequency == "auto" and extended.active)
    freqs = [sim.reference.stroke_frequency]
    if high and config.speed.stroke_frequency != freqs[0]:
        freqs.append(config.speed.stroke_frequency)
    return freqs


def run_discrepancy(config: StudyConfig, sim: SimulateConfig,
                    models: dict[str, tuple[HEMParameters, DynamicLoss]],
                    controllers: dict[tuple[float, str, str], Controller],
                    cause: str, dropped: tuple[str, ...] = ()) -> StudyResult:
    """The milling cases three ways (:data:`DISCREPANCY_WAYS`), for H2 and H-infinity.

    ``models`` maps ``base`` and ``extended`` (and, optionally, ``extended-static``:
    the extended fit without its dynamic field, run as rod and inverse to split
    peak(after) - peak(promised) into the static refit and what the compensation
    leaves, ``static_refit_um`` and ``dynamic_residual_um``) to (static parameters,
    dynamic field);
    ``controllers`` maps (stroke frequency, kind, design) to the controller run there.
    Each run is one plain simulation of ``sim`` (no halved-step or ensemble checks: the
    three ways differ only in the models, so they share every numerical error).  Per
    (frequency, case, controller) group: ``extra_um`` = peak(trusting) - peak(promised),
    the error the discrepancy causes; ``removed_um`` = peak(trusting) - peak(after), the
    part the extension removes; ``recovered`` = removed / extra where the extra is at
    least ``min_difference``.  The summary's ``recovered`` is total removed over total
    extra of those groups (None when no group has a measurable discrepancy).
    ``dropped`` names the parts of ``cause`` the extended rod leaves out (a sensor delay
    or offset: the loop has no B-H sensor).
    """
    d = config.discrepancy
    speed = config.speed
    rows: list[dict] = []
    runs: dict[str, ClosedLoopResult] = {}
    groups: list[dict] = []
    for freq in discrepancy_frequencies(config, sim, models["extended"][1]):
        cfg = sim if freq == sim.reference.stroke_frequency else _with(
            sim, reference={"stroke_frequency": freq, "milling_start": speed.milling_start,
                            "end_time": speed.end_time})
        for kind in KINDS:
            for case in d.cases:
                ctrl = controllers.get((freq, kind, DESIGN_FOR_CASE[case]))
                head = {"stroke_frequency_hz": freq, "case": case, "controller": kind}
                if ctrl is None:
                    rows.append({**head, "error": "no controller (synthesis failed)"})
                    continue
                peaks = _discrepancy_ways(cfg, case, ctrl, head, models, d.probes, rows, runs)
                if len(peaks) == len(DISCREPANCY_WAYS):
                    group = _discrepancy_group(head, peaks, d.min_difference * 1e6)
                    if "extended-static" in models:
                        group.update(_static_part(cfg, case, ctrl, models["extended-static"],
                                                  group, head, rows))
                    groups.append(group)
    summary = {
        "cause": cause,
        "dropped_from_rod": list(dropped),
        "extended_time_constant_s": models["extended"][1].time_constant,
        "extended_excess_coefficient": models["extended"][1].excess_coefficient,
        "recovered": _recovered([g for g in groups if g["inverse_in_loop"]]),
        "recovered_all_cases": _recovered(groups),
        "measurable_groups": sum(g["measurable"] for g in groups),
        "max_extra_um": max((g["extra_um"] for g in groups), default=math.nan),
        "groups": groups,
        "runs_total": len(rows),
        "note": ("recovered: over the case ii groups, where the inverse filter the "
                 "extension rebuilds is in the loop; case i (v = u) never sees the material, "
                 "and case iii's linear scale factor is the same quasi-static chord for "
                 "either model, so its extra error is the rod's own and "
                 "recovered_all_cases includes it"),
    }
    return StudyResult("discrepancy", rows, summary, runs)


def _discrepancy_ways(cfg: SimulateConfig, case: str, ctrl: Controller, head: dict,
                      models: dict[str, tuple[HEMParameters, DynamicLoss]], probes: int,
                      rows: list[dict], runs: dict[str, ClosedLoopResult]
                      ) -> dict[tuple[str, str], tuple[float, float]]:
    """One (frequency, case, controller) group of :func:`run_discrepancy` run the three
    ways of :data:`DISCREPANCY_WAYS`: each way's row appended to ``rows`` (its error where
    it fails) and its result to ``runs``; returns (plant, inverse) -> (peak, round-off
    spread of the ``probes``) of the ways that ran [um]."""
    freq, kind = head["stroke_frequency_hz"], head["controller"]
    peaks = {}
    for plant, inverse, meaning in DISCREPANCY_WAYS:
        way = dataclasses.replace(
            cfg, material=models[plant][0], dynamic_loss=models[plant][1],
            inverse_material=models[inverse][0],
            inverse_dynamic_loss=models[inverse][1])
        try:
            res = run_simulation(way, case, ctrl)
        except SimulationError as exc:
            rows.append({**head, "plant": plant, "inverse": inverse,
                         "error": str(exc)})
            continue
        probe = probe_peaks(way, case, ctrl, probes) if probes else []
        spread = (float(np.ptp([res.metrics.max_error_um, *probe]))
                  if probe else 0.0)
        rows.append(_result_row(res, kind, **head, plant=plant, inverse=inverse,
                                meaning=meaning, roundoff_spread_um=spread))
        peaks[(plant, inverse)] = (res.metrics.max_error_um, spread)
        runs[f"{freq:g}Hz-{case}-{kind}-{plant}-{inverse}"] = res
    return peaks


def _static_part(cfg: SimulateConfig, case: str, ctrl: Controller,
                 model: tuple[HEMParameters, DynamicLoss], group: dict, head: dict,
                 rows: list[dict]) -> dict:
    """The extended fit's static part as rod and inverse: what is left of
    peak(after) - peak(promised) once the dynamic field is out of the picture is the
    static refit (the extended fit moves the static parameters too), not the
    compensation [um]."""
    way = dataclasses.replace(cfg, material=model[0], dynamic_loss=model[1],
                              inverse_material=model[0], inverse_dynamic_loss=model[1])
    try:
        res = run_simulation(way, case, ctrl)
    except SimulationError as exc:
        rows.append({**head, "plant": "extended-static", "inverse": "extended-static",
                     "error": str(exc)})
        return {}
    rows.append(_result_row(res, ctrl.kind, **head, plant="extended-static",
                            inverse="extended-static",
                            meaning="the extended fit without its dynamic field"))
    peak = res.metrics.max_error_um
    return {"extended_static_max_error_um": peak,
            "dynamic_residual_um": group["after_max_error_um"] - peak,
            "static_refit_um": peak - group["promised_max_error_um"]}


def _recovered(groups: list[dict]) -> float | None:
    """Total removed over total extra peak error of the measurable ``groups`` [1]."""
    measurable = [g for g in groups if g["measurable"]]
    extra = sum(g["extra_um"] for g in measurable)
    return sum(g["removed_um"] for g in measurable) / extra if measurable else None


def _discrepancy_group(head: dict, peaks: dict, floor_um: float) -> dict:
    """One (frequency, case, controller) group of the discrepancy study [um]."""
    trust, after, promise = (peaks[(p, i)][0] for p, i, _ in DISCREPANCY_WAYS)
    spread = max(peaks[k][1] for k in peaks)
    extra, removed = trust - promise, trust - after
    threshold = max(floor_um, 2.0 * spread)
    return {**head, "trusting_max_error_um": trust, "after_max_error_um": after,
            "promised_max_error_um": promise, "extra_um": extra, "removed_um": removed,
            "roundoff_spread_um": spread, "measurable": bool(extra >= threshold),
            "recovered": removed / extra if extra >= threshold else None,
            "inverse_in_loop": head["case"] == "case-ii"}
