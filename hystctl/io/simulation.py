"""HDF5 layout of a ``hystctl simulate`` result.

Groups: ``series`` (t, r, y, y_measured, e, u, H, M, d, one entry per control
sample, each with a ``unit`` attribute), ``metrics`` (attributes),
``convergence`` (attributes of the halved-step check, when it ran), ``diagnostics``
(quarter-stroke peaks, dominant error frequencies, the no-tone peak), ``settled``
(the periodic steady-state metric, attributes, and the per-period peaks),
``ensemble`` (one dataset per member column, the verdict and statistics as
attributes; only where the ensemble ran),
``controller`` (the group of :mod:`hystctl.io.controller`), ``model`` (the rod's
and the inverse's parameters), and root attributes ``case``, ``controller_kind``,
``unstable`` plus the provenance of :func:`hystctl.io.hdf5.write_result`.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from hystctl.control.controller import Controller
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import ATTRS, read_result
from hystctl.simulation.closed_loop import ClosedLoopResult, StepConvergence
from hystctl.simulation.ensemble import Ensemble
from hystctl.simulation.settled import SettledMetrics

SERIES_UNITS = {
    "t": "s", "r": "m", "y": "m", "y_measured": "m", "e": "m", "u": "A/m", "H": "A/m",
    "M": "A/m", "d": "A/m",
}


def simulation_tree(result: ClosedLoopResult, controller: Controller, kind: str,
                    controller_source: str, model: dict[str, Any]) -> dict[str, Any]:
    """The result tree for :func:`hystctl.io.hdf5.write_result`."""
    series: dict[str, Any] = {ATTRS: {"note": "one entry per control sample; H is NaN in "
                                              "case i (no field: linear input relation)"}}
    series[ATTRS]["units"] = SERIES_UNITS
    for name in SERIES_UNITS:
        series[name] = getattr(result, name)
    ctrl = controller_tree(controller)
    ctrl[ATTRS]["source"] = controller_source
    return {
        ATTRS: {
            "case": result.case,
            "controller_kind": kind,
            "unstable": bool(result.metrics.unstable),
            "bias_field_A_per_m": result.bias_field,
            "bias_magnetization_A_per_m": result.bias_magnetization,
            "scale_factor": result.scale_factor,
            "control_rate_hz": result.control_rate,
            "forward_evaluations": result.forward_evaluations,
            "loop_wall_time_s": result.wall_time,
            "verdict": result.verdict,
        },
        "series": series,
        "metrics": {ATTRS: asdict(result.metrics)},
        **({"convergence": {ATTRS: asdict(result.convergence)}}
           if result.convergence is not None else {}),
        **({"diagnostics": {ATTRS: asdict(result.diagnostics)}}
           if result.diagnostics is not None else {}),
        **({"settled": {ATTRS: result.settled.scalars(),
                        "period_max_error_um": result.settled.period_max_error_um}}
           if result.settled is not None else {}),
        **({"ensemble": ensemble_tree(result.ensemble)} if result.ensemble is not None else {}),
        "controller": ctrl,
        "model": {ATTRS: model},
    }


#: The per-member arrays of an ensemble group, with their units.
ENSEMBLE_UNITS = {"control_rate": "Hz", "member": "-", "tone_phase": "rad", "initial_y": "m",
                  "initial_velocity": "m/s", "max_error_um": "um", "rms_error_um": "um",
                  "hold_max_error_um": "um", "meets_tolerance": "-", "unstable": "-"}


def ensemble_tree(ens: Ensemble) -> dict[str, Any]:
    """The ``ensemble`` group: one dataset per member column, settings and verdict as attrs."""
    st = ens.stats()
    attrs = {"units": ENSEMBLE_UNITS, "tolerance_um": ens.tolerance_um,
             "relative_perturbation": ens.relative_perturbation, "seed": ens.seed,
             "note": ens.note, "verdict": ens.verdict,
             **{f"{k}_max_error_um" if k in ("median", "min", "max") else k: v
                for k, v in st.items()}}
    return {ATTRS: attrs, **{k: getattr(ens, k) for k in ENSEMBLE_UNITS}}


def read_ensemble(group: dict[str, Any] | None) -> Ensemble | None:
    """The :class:`Ensemble` stored by :func:`ensemble_tree` (None if the file has none)."""
    if not group:
        return None
    attrs = group.get(ATTRS, {})
    cols = {k: np.asarray(group[k]) for k in ENSEMBLE_UNITS}
    for flag in ("meets_tolerance", "unstable"):
        cols[flag] = cols[flag].astype(bool)
    return Ensemble(**cols, tolerance_um=float(attrs["tolerance_um"]),
                    relative_perturbation=float(attrs["relative_perturbation"]),
                    seed=int(attrs["seed"]), note=str(attrs.get("note", "")))


def read_settled(group: dict[str, Any] | None) -> SettledMetrics | None:
    """The :class:`SettledMetrics` stored in the ``settled`` group (None if absent)."""
    if not group:
        return None
    a = group.get(ATTRS, {})
    return SettledMetrics(float(a["max_error_um"]), float(a["rms_error_um"]), bool(a["settled"]),
                          int(a["periods"]), int(a["max_periods"]), float(a["tolerance"]),
                          int(a["window"]), bool(a["meets_tolerance"]),
                          np.asarray(group["period_max_error_um"], dtype=float))


def read_simulation(path: str | Path) -> dict[str, Any]:
    """Read a simulation result: root attrs, ``metrics`` (dict), ``series`` (arrays)."""
    tree = read_result(path)
    return {
        "attrs": tree.get(ATTRS, {}),
        "metrics": tree.get("metrics", {}).get(ATTRS, {}),
        "series": {k: v for k, v in tree.get("series", {}).items() if k != ATTRS},
        "convergence": tree.get("convergence", {}).get(ATTRS) or None,
        "diagnostics": tree.get("diagnostics", {}).get(ATTRS) or None,
        "settled": read_settled(tree.get("settled")),
        "ensemble": read_ensemble(tree.get("ensemble")),
        "config": tree.get("config", {}),
    }


def rows_tree(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """A list of row dicts as one dataset per column (NaN / "" where a row lacks it)."""
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    out: dict[str, Any] = {ATTRS: {"columns": columns, "rows": len(rows)}}
    for col in columns:
        values = [row.get(col) for row in rows]
        if all(isinstance(v, (bool, int, float)) or v is None for v in values):
            out[col] = np.array([np.nan if v is None else float(v) for v in values])
        else:
            out[col] = np.array(["" if v is None else str(v) for v in values], dtype="S")
    return out


def study_tree(name: str, rows: list[dict[str, Any]], summary: dict[str, Any],
               controllers: dict[str, tuple[Controller, str]]) -> dict[str, Any]:
    """The result tree of one ``hystctl study`` run."""
    tree: dict[str, Any] = {ATTRS: {"study": name, **{k: v for k, v in summary.items()}},
                            "rows": rows_tree(rows), "controllers": {}}
    for label, (ctrl, source) in controllers.items():
        group = controller_tree(ctrl)
        group[ATTRS]["source"] = source
        tree["controllers"][label] = group
    return tree


def read_closed_loop_result(path: str | Path) -> ClosedLoopResult:
    """Read a ``hystctl simulate`` file back into the :class:`ClosedLoopResult` it stored."""
    from hystctl.simulation.closed_loop import ErrorDiagnostics, MillingMetrics

    data = read_simulation(path)
    attrs, series = data["attrs"], data["series"]
    m = data["metrics"]
    metrics = MillingMetrics(**{k: (bool(v) if k in ("meets_tolerance", "unstable") else
                                    float(v)) for k, v in m.items()})
    return ClosedLoopResult(
        case=str(attrs["case"]), t=series["t"], r=series["r"], y=series["y"],
        y_measured=series["y_measured"], e=series["e"], u=series["u"], H=series["H"],
        M=series["M"], d=series["d"], metrics=metrics,
        bias_field=float(attrs["bias_field_A_per_m"]),
        bias_magnetization=float(attrs["bias_magnetization_A_per_m"]),
        scale_factor=float(attrs["scale_factor"]), control_rate=float(attrs["control_rate_hz"]),
        forward_evaluations=int(attrs["forward_evaluations"]),
        wall_time=float(attrs["loop_wall_time_s"]),
        convergence=_convergence(data["convergence"]),
        diagnostics=(ErrorDiagnostics(**{k: float(v) for k, v in data["diagnostics"].items()})
                     if data["diagnostics"] else None),
        settled=data["settled"], ensemble=data["ensemble"],
    )


def _convergence(attrs: dict[str, Any] | None) -> StepConvergence | None:
    """The stored halved-step check (None if the file has none)."""
    if not attrs:
        return None
    flags = ("measured", "converged")
    return StepConvergence(**{k: (bool(v) if k in flags else str(v) if k == "note"
                                  else int(v) if k == "probes" else float(v))
                              for k, v in attrs.items()})
