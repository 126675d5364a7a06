"""HDF5 layout of a ``hystctl simulate`` result.

Groups: ``series`` (t, r, y, y_measured, e, u, H, M, d, one entry per control
sample, each with a ``unit`` attribute), ``metrics`` (attributes),
``controller`` (the group of :mod:`hystctl.io.controller`), ``model`` (the rod's
and the inverse's parameters), and root attributes ``case``, ``controller_kind``,
``unstable`` plus the provenance of :func:`hystctl.io.hdf5.write_result`.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path
from typing import Any

from hystctl.control.controller import Controller
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import ATTRS, read_result
from hystctl.simulation.closed_loop import ClosedLoopResult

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
        },
        "series": series,
        "metrics": {ATTRS: asdict(result.metrics)},
        "controller": ctrl,
        "model": {ATTRS: model},
    }


def read_simulation(path: str | Path) -> dict[str, Any]:
    """Read a simulation result: root attrs, ``metrics`` (dict), ``series`` (arrays)."""
    tree = read_result(path)
    return {
        "attrs": tree.get(ATTRS, {}),
        "metrics": tree.get("metrics", {}).get(ATTRS, {}),
        "series": {k: v for k, v in tree.get("series", {}).items() if k != ATTRS},
        "config": tree.get("config", {}),
    }
