"""HDF5 layout of a ``hystctl fit`` result: :func:`tree` / :func:`write`, :func:`read`."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from hystctl.experiments.fit import FitRunResult
from hystctl.io.hdf5 import write_result
from hystctl.io.results.common import read_tree


def tree(result: FitRunResult) -> dict:
    """The HDF5 tree of a fit: data, model curves, parameters, intervals, statistics.

    Root attribute ``nfev`` is the model evaluations over all refits (as in the
    JSON summary), ``nfev_final_fit`` those of the final least-squares run.
    Names with ``/`` (``C/eta``) are stored as ``C_over_eta``
    (:func:`hystctl.io.hdf5.hdf5_name`) and read back under the original name.
    """

    def exp_group(exps, curves):
        group = {}
        for k, (e, (m, s)) in enumerate(zip(exps, curves, strict=True)):
            group[f"{k:02d}"] = {
                "@attrs": {"name": e.name, "source": e.source,
                           "metadata": dict(e.metadata)},
                "field": e.field, "magnetization": e.magnetization, "time": e.time,
                "strain": e.strain, "model_magnetization": m,
                "model_strain": s if e.strain is not None else None,
            }
        return group

    nulls = {sym: (-1.0 if c is None else float(c)) for sym, c in result.confidence.items()}
    inf = math.inf
    intervals = {k: [iv[0], inf if iv[1] is None else iv[1]]
                 for k, iv in result.intervals.items() if iv is not None}
    profiles = {k: {"values": p.values, "costs": p.costs, "threshold": p.threshold,
                    "interval": [p.lower, inf if p.upper is None else p.upper]}
                for k, p in result.profiles.items()}
    return {
        "@attrs": {"converged": result.fit.converged, "cost": result.fit.cost,
                   "nfev": result.nfev,
                   "nfev_final_fit": result.fit.nfev, "notes": result.notes,
                   "reasons": result.reasons, "held": result.held,
                   "one_sided_bounds": result.one_sided,
                   "weak_directions": result.weak_directions},
        "fit_data": exp_group(result.fit_experiments, result.fit_curves),
        "validate_data": exp_group(result.validate_experiments, result.validate_curves),
        "parameters": {**{sym: v for sym, v in result.symbols.items()},
                       "@attrs": {"units": "SI; see HEMParameters"}},
        "confidence": {**nulls, "@attrs": {"meaning": "95 % half-width; -1 = none"}},
        "identifiable": dict(result.identifiable),
        "identifiable_confidence": dict(result.identifiable_confidence),
        "intervals": {**intervals,
                      "@attrs": {"meaning": "95 % interval [lower, upper]; inf = no upper "
                                 "bound; quantities without an interval are absent"}},
        "profiles": profiles,
        "statistics": {
            "singular_values": result.fit.singular_values,
            "relative_singular_values": result.fit.identifiability.relative_singular_values,
            "covariance_z": result.fit.covariance,
            "fit_rmse": {k: [v.absolute, v.percent] for k, v in result.fit_rmse.items()},
            "validate_rmse": {k: [v.absolute, v.percent]
                              for k, v in result.validate_rmse.items()},
        },
        "truth": dict(result.truth) if result.truth else None,
    }


def write(path: str | Path, result: FitRunResult, config: Any, seed: int | None) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`)."""
    return write_result(path, tree(result), config, seed, "fit")


def read(path: str | Path) -> dict[str, Any]:
    """The tree of a fit result (``parameters``, ``intervals``, ``profiles``, ...)."""
    return read_tree(path, "fit")
