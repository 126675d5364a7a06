"""HDF5 layout of a ``hystctl simulate`` result: :func:`tree` / :func:`write`, :func:`read`.

Groups: ``series`` (t, r, y, y_measured, e, u, H, M, d, one entry per control
sample, each with a ``units`` attribute, ``t`` their dimension scale; the group's
``units`` attribute holds them all as JSON), ``metrics`` (attributes),
``convergence`` (attributes of the halved-step check, when it ran), ``diagnostics``
(quarter-stroke peaks, dominant error frequencies, the no-tone peak), ``settled``
(the periodic steady-state metric, attributes, and the per-period peaks),
``ensemble`` (one dataset per member column, the verdict and statistics as
attributes; only where the ensemble ran),
``controller`` (the group of :mod:`hystctl.io.controller`), ``model`` (the rod's
and the inverse's parameters), and root attributes ``case``, ``controller_kind``,
``unstable`` plus the provenance of :func:`hystctl.io.hdf5.write_result` (and, for a
run with ``--model``, ``model_source`` and ``model_sha256``); written by ``hystctl
simulate`` also ``design`` (the W_d design of the controller, ``ii`` or ``iii``),
``structure`` (``1dof``, ``feedforward``, ``2dof``, with ``-repetitive`` where the
controller has a repetitive part) and ``warnings`` (a JSON list of the physics checks'
lines, :mod:`hystctl.experiments.physics`).
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from hystctl.control.controller import Controller
from hystctl.errors import DataFormatError, value_repr
from hystctl.experiments.simulate import SimulateConfig
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import ATTRS, SCALE, UNITS, read_result, stored_list, write_result
from hystctl.simulation.closed_loop import ClosedLoopResult, StepConvergence
from hystctl.simulation.ensemble import Ensemble
from hystctl.simulation.settled import SettledMetrics

SERIES_UNITS = {
    "t": "s", "r": "m", "y": "m", "y_measured": "m", "e": "m", "u": "A/m", "H": "A/m",
    "M": "A/m", "d": "A/m",
}


def tree(result: ClosedLoopResult, controller: Controller, kind: str,
         controller_source: str, model: dict[str, Any]) -> dict[str, Any]:
    """The result tree for :func:`hystctl.io.hdf5.write_result`."""
    series: dict[str, Any] = {ATTRS: {"note": "one entry per control sample; H is NaN in "
                                              "case i (no field: linear input relation)"}}
    series[ATTRS]["units"] = SERIES_UNITS  # JSON, as before the per-dataset units
    series[UNITS], series[SCALE] = SERIES_UNITS, "t"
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
        **({"learning": {ATTRS: {k: (-1 if v is None else v)
                                 for k, v in result.learning.scalars().items()},
                         "period_max_error_um": result.learning.period_max_error_um}}
           if result.learning is not None else {}),
        **({"ensemble": ensemble_tree(result.ensemble)} if result.ensemble is not None else {}),
        "controller": ctrl,
        "model": {ATTRS: model},
    }


#: Root attributes of a simulation result and the Python types they must have.
_ROOT_ATTRS = {"case": str, "controller_kind": str, "bias_field_A_per_m": float,
               "bias_magnetization_A_per_m": float, "scale_factor": float,
               "control_rate_hz": float, "forward_evaluations": float,
               "loop_wall_time_s": float}


def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.number)) and not isinstance(value, str)


def _check_simulation(tree: dict[str, Any]) -> None:
    """Refuse (DataFormatError) a tree that lacks what a simulation result holds."""
    attrs = tree.get(ATTRS, {})
    for name, kind in _ROOT_ATTRS.items():
        value = attrs.get(name)
        if not (isinstance(value, str) if kind is str else _number(value)):
            raise DataFormatError(f"root attribute {name!r} is missing or not a "
                                  f"{kind.__name__} ({value_repr(value)})")
    series = tree.get("series")
    if not isinstance(series, dict):
        raise DataFormatError("no group 'series'")
    lengths = set()
    for name in SERIES_UNITS:
        arr = series.get(name)
        if not isinstance(arr, np.ndarray) or arr.ndim != 1 or arr.dtype.kind not in "fiu":
            raise DataFormatError(f"series {name!r} is missing or not a 1-D real array")
        lengths.add(arr.size)
    if len(lengths) != 1:
        raise DataFormatError(f"the series have different lengths {sorted(lengths)}")
    for group in ("metrics", "convergence", "diagnostics"):
        if group in tree and not isinstance(tree[group], dict):
            raise DataFormatError(f"{group!r} is not a group")
    if not isinstance(tree.get("config", {}), dict):
        raise DataFormatError("'config' is not a JSON mapping")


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
    return {ATTRS: attrs, UNITS: ENSEMBLE_UNITS, **{k: getattr(ens, k) for k in ENSEMBLE_UNITS}}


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


def read(path: str | Path) -> dict[str, Any]:
    """Read a simulation result: root attrs, ``metrics`` (dict), ``series`` (arrays).

    The file is read under the reader policy of :func:`hystctl.io.hdf5.read_result`,
    and its layout checked: a file that is not a ``hystctl simulate`` result raises
    one :class:`~hystctl.errors.DataFormatError` line naming it.

    Parameters
    ----------
    path : str or Path
        A file ``hystctl simulate`` wrote.

    Returns
    -------
    dict
        ``attrs`` (case, controller, provenance), ``metrics``, ``series`` (``t``, ``r``,
        ``y``, ``e``, ``u``, ``H``, ``M``, ``d`` ...), the checks (``convergence``,
        ``diagnostics``, ``settled``, ``ensemble``), ``config`` and ``warnings``.  The
        same as a :class:`~hystctl.simulation.closed_loop.ClosedLoopResult`:
        :func:`read_closed_loop_result`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import SimulateConfig, SynthConfig, read_simulation, run_simulation
    >>> from hystctl import run_synth
    >>> from hystctl.results import simulate as simulate_result
    >>> K = run_synth(SynthConfig(), "h2", "ii").synthesis.controller
    >>> config = SimulateConfig()
    >>> result = run_simulation(config, "case-ii", K)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "sim-case-ii-h2.h5"
    >>> _ = simulate_result.write(path, result, K, "h2", "synthesized here", config)
    >>> data = read_simulation(path)
    >>> data["attrs"]["case"], data["metrics"]["max_error_um"] == result.metrics.max_error_um
    ('case-ii', True)
    >>> data["series"]["e"].shape  # 4 s at 20 kHz
    (80001,)
    """
    tree = read_result(path)
    try:
        _check_simulation(tree)
        settled = read_settled(tree.get("settled"))
        ensemble = read_ensemble(tree.get("ensemble"))
    except DataFormatError as exc:
        raise DataFormatError(f"{path}: not a hystctl simulate result: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: not a hystctl simulate result: its 'settled' or "
                              f"'ensemble' group is malformed ({type(exc).__name__}: "
                              f"{value_repr(str(exc))})") from None
    return {
        "attrs": tree.get(ATTRS, {}),
        "metrics": tree.get("metrics", {}).get(ATTRS, {}),
        "series": {k: v for k, v in tree.get("series", {}).items() if k != ATTRS},
        "convergence": tree.get("convergence", {}).get(ATTRS) or None,
        "diagnostics": tree.get("diagnostics", {}).get(ATTRS) or None,
        "settled": settled,
        "ensemble": ensemble,
        "learning": tree.get("learning", {}).get(ATTRS) or None,
        "config": tree.get("config", {}),
        # a JSON list of lines; absent in files written before the physics checks
        "warnings": stored_list(tree.get(ATTRS, {}).get("warnings")),
        "structure": stored_structure(tree),
    }


def stored_structure(tree: dict[str, Any]) -> str:
    """The run's controller structure: the root attribute ``structure``, or in files
    written before it, the ``controller`` group's (``1dof`` where it has none), with
    ``-repetitive`` where the group holds a repetitive part."""
    written = tree.get(ATTRS, {}).get("structure")
    if isinstance(written, str) and written:
        return written
    ctrl = tree.get("controller") if isinstance(tree.get("controller"), dict) else {}
    structure = str(ctrl.get(ATTRS, {}).get("structure") or "1dof")
    return structure + ("-repetitive" if "repetitive" in ctrl else "")


def _fields(cls: type, attrs: dict[str, Any] | None, path: Any, group: str,
            convert: Any) -> dict[str, Any]:
    """The attributes of ``group`` that ``cls`` takes, converted; DataFormatError naming
    ``path`` if one it needs is missing or of the wrong type."""
    attrs = attrs or {}
    out = {}
    for f in fields(cls):
        if f.name not in attrs:
            if f.default is MISSING and f.default_factory is MISSING:
                raise DataFormatError(f"{path}: '{group}' lacks attribute {f.name!r}; not a "
                                      "hystctl simulate result")
            continue
        try:
            out[f.name] = convert(f.name, attrs[f.name])
        except (TypeError, ValueError):
            raise DataFormatError(f"{path}: '{group}' attribute {f.name!r} = "
                                  f"{value_repr(attrs[f.name])} has the wrong type") from None
    return out


def read_closed_loop_result(path: str | Path) -> ClosedLoopResult:
    """Read a ``hystctl simulate`` file back into the :class:`ClosedLoopResult` it stored.

    ``path`` is the file; one that is not a simulate result is refused in one line.

    Returns
    -------
    ClosedLoopResult
        The series, metrics and checks the run stored (a learning transient is in
        :func:`read`'s ``learning``).

    Examples
    --------
    A PI controller's case i run, written and read back as the same data:

    >>> import math, pathlib, tempfile
    >>> import numpy as np
    >>> from hystctl import Controller, SimulateConfig, read_closed_loop_result
    >>> from hystctl import run_simulation
    >>> from hystctl.results import simulate as simulate_result
    >>> ki = 3e12
    >>> pi = Controller.from_matrices(A=[[0.0]], B=[[1.0]], C=[[ki]],
    ...                               D=[[ki / (2.0 * math.pi * 100.0)]], kind="h2", gamma=1.0)
    >>> config = SimulateConfig()
    >>> run = run_simulation(config, "case-i", pi)
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "sim-case-i-pi.h5"
    >>> back = read_closed_loop_result(simulate_result.write(path, run, pi, "h2", "PI", config))
    >>> back.case, back.metrics == run.metrics, bool(np.array_equal(back.M, run.M))
    ('case-i', True, True)
    """
    from hystctl.simulation.closed_loop import ErrorDiagnostics, MillingMetrics

    data = read(path)
    attrs, series = data["attrs"], data["series"]
    metrics = MillingMetrics(**_fields(
        MillingMetrics, data["metrics"], path, "metrics",
        lambda k, v: bool(v) if k in ("meets_tolerance", "unstable") else float(v)))
    return ClosedLoopResult(
        case=str(attrs["case"]), t=series["t"], r=series["r"], y=series["y"],
        y_measured=series["y_measured"], e=series["e"], u=series["u"], H=series["H"],
        M=series["M"], d=series["d"], metrics=metrics,
        bias_field=float(attrs["bias_field_A_per_m"]),
        bias_magnetization=float(attrs["bias_magnetization_A_per_m"]),
        scale_factor=float(attrs["scale_factor"]), control_rate=float(attrs["control_rate_hz"]),
        forward_evaluations=int(attrs["forward_evaluations"]),
        wall_time=float(attrs["loop_wall_time_s"]),
        convergence=_convergence(data["convergence"], path),
        diagnostics=(ErrorDiagnostics(**_fields(ErrorDiagnostics, data["diagnostics"], path,
                                                "diagnostics", lambda k, v: float(v)))
                     if data["diagnostics"] else None),
        settled=data["settled"], ensemble=data["ensemble"],
    )


def _convergence(attrs: dict[str, Any] | None, path: Any) -> StepConvergence | None:
    """The stored halved-step check (None if the file has none)."""
    if not attrs:
        return None
    flags = ("measured", "converged")
    return StepConvergence(**_fields(
        StepConvergence, attrs, path, "convergence",
        lambda k, v: (bool(v) if k in flags else str(v) if k == "note"
                      else int(v) if k == "probes" else float(v))))


def model_attrs(config: SimulateConfig) -> dict[str, Any]:
    """The ``model`` group's attributes: the rod's and the inverse's materials, quadrature,
    transducer (SI)."""
    return {"material": asdict(config.material),
            "inverse_material": asdict(config.inverse_material or config.material),
            "quadrature": asdict(config.quadrature), "transducer": asdict(config.transducer)}


def write(path: str | Path, result: ClosedLoopResult, controller: Controller, kind: str,
          controller_source: str, config: SimulateConfig,
          attrs: dict[str, Any] | None = None) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`); ``attrs``
    are added to the root attributes (the ``--model`` provenance)."""
    out = tree(result, controller, kind, controller_source, model_attrs(config))
    out[ATTRS].update(attrs or {})
    return write_result(path, out, config, seed=config.noise.seed,
                        command=f"simulate {result.case}")
