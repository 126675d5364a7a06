"""HDF5 layout of a ``hystctl fit`` result: :func:`tree` / :func:`write`, :func:`read`.

Besides the data, curves, parameters (paper symbols), intervals and statistics, the
group ``model`` holds the fitted :class:`~hystctl.models.parameters.HEMParameters`
field by field [SI], and the config its quadrature, so that :func:`read_model` gives
back the fitted model itself: ``hystctl invert``, ``simulate`` and ``study`` take it
with ``--model PATH``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

from hystctl.errors import ConfigError, DataFormatError
from hystctl.experiments.fit import FitRunResult
from hystctl.io.config import from_mapping
from hystctl.io.hdf5 import ATTRS, write_result
from hystctl.models.parameters import HEMParameters, QuadratureSettings
from hystctl.results.common import read_tree

MODEL_GROUP = "model"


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
        MODEL_GROUP: {"@attrs": dataclasses.asdict(result.parameters)},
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
    """The tree of a fit result (``parameters``, ``intervals``, ``profiles``, ...).

    ``path`` is a file ``hystctl fit`` wrote; another is refused in one line
    (DataFormatError).

    Returns
    -------
    dict
        Groups as dicts, datasets as arrays, attributes under ``"@attrs"``; the fitted
        model itself: :func:`hystctl.results.models.read_model`.

    Examples
    --------
    A quick fit written as ``hystctl fit`` writes it, and read back:

    >>> import pathlib, tempfile
    >>> from dataclasses import replace
    >>> from hystctl import FitConfig, QuadratureSettings, read_fit, run_fit
    >>> from hystctl import synthetic_experiments
    >>> from hystctl.results import fit as fit_result
    >>> config = FitConfig(quadrature=QuadratureSettings(16, 16))
    >>> quick = replace(config.fit, profile=(), search_points=4, resolution_check=0)
    >>> config = replace(config, fit=quick,
    ...                  synthetic=replace(config.synthetic, samples_per_period=100))
    >>> data = synthetic_experiments(config)
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> path = fit_result.write(folder / "fit.h5", run_fit(config, data[:1]), config, None)
    >>> tree = read_fit(path)
    >>> tree["@attrs"]["command"], round(float(tree["model"]["@attrs"]["remanence"]), -3)
    ('fit', 37000.0)
    """
    return read_tree(path, "fit")


@dataclasses.dataclass(frozen=True)
class FittedModel:
    """A fitted material as a command takes it, and where it came from.

    Attributes
    ----------
    params : HEMParameters
        The fitted parameters [SI].
    quadrature : QuadratureSettings
        The quadrature the fit used.
    source : str
        The fit result file [-].
    sha256 : str
        SHA-256 of that file's bytes, recorded by every result that used it [-].
    """

    params: HEMParameters
    quadrature: QuadratureSettings
    source: str
    sha256: str

    def provenance(self) -> dict[str, str]:
        """Root attributes of a result that used this model."""
        return {"model_source": self.source, "model_sha256": self.sha256}


def read_model(path: str | Path) -> FittedModel:
    """The fitted model of a ``hystctl fit`` result; one line naming the file otherwise.

    Raises
    ------
    DataFormatError
        Not a fit result, no ``model`` group (a file written before the fitted
        parameters were stored: rerun ``hystctl fit``), or parameters that do not
        make a valid model.
    """
    path = Path(path)
    return model_from_tree(read_tree(path, "fit"), path, file_digest(path))


def file_digest(path: str | Path) -> str:
    """SHA-256 of the bytes of ``path``, read in chunks [-]."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(2**20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def model_from_tree(tree: dict, path: str | Path, digest: str) -> FittedModel:
    """The fitted model of a fit result already read (:func:`read_tree`), so a file
    is read once; one line naming the file if its ``model`` group is not a model."""
    group = tree.get(MODEL_GROUP)
    if not isinstance(group, dict) or not isinstance(group.get(ATTRS), dict):
        raise DataFormatError(f"{path}: no group '{MODEL_GROUP}' with the fitted parameters; "
                              "rerun 'hystctl fit' to write it")
    config = tree.get("config")
    quad = config.get("quadrature") if isinstance(config, dict) else None
    if not isinstance(quad, dict):
        raise DataFormatError(f"{path}: its config has no 'quadrature' section; rerun "
                              "'hystctl fit'")
    try:
        params = from_mapping(HEMParameters, dict(group[ATTRS]), str(path), f"{MODEL_GROUP}.")
        quadrature = from_mapping(QuadratureSettings, quad, str(path), "config.quadrature.")
    except ConfigError as exc:
        raise DataFormatError(f"{exc}; rerun 'hystctl fit'") from None
    except (TypeError, ValueError, OverflowError) as exc:
        raise DataFormatError(f"{path}: the '{MODEL_GROUP}' group's parameters are not "
                              f"numbers ({type(exc).__name__}); rerun 'hystctl fit'") from None
    return FittedModel(params, quadrature, str(path), digest)
