"""HDF5 layout of a ``hystctl diagnose`` result: :func:`tree` / :func:`write`, :func:`read`.

Root attributes: the verdict (cause, evidence, gain, regime, noise, hold-out, also,
static base, the model-free evidence and the static validation as JSON); groups
``base`` and ``extended`` (the two fits), ``candidates`` and ``also`` (the tables of
every candidate), ``candidate_fits`` and ``data`` (the files diagnosed).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hystctl.experiments.diagnose import DiagnosisResult, finite
from hystctl.io.hdf5 import write_result
from hystctl.results.common import read_tree


def _fit_group(fit) -> dict:
    out = {
        "@attrs": {"cause": fit.cause, "fit_rmse": fit.fit_rmse,
                   "holdout_rmse": fit.holdout_rmse, "fit_rmse_M_A_per_m": fit.fit_rmse_M,
                   "holdout_rmse_M_A_per_m": fit.holdout_rmse_M, "nfev": fit.nfev,
                   "seconds": fit.seconds},
        "values": {"@attrs": dict(fit.values)},
        "residuals": {},
    }
    for name, (rm, rs) in fit.residuals.items():
        g = {"M": rm}
        if rs is not None:
            g["strain"] = rs
        out["residuals"][_key(name)] = g
    return out


def _key(name: str) -> str:
    return name.replace("/", "_")


def tree(result: DiagnosisResult) -> dict:
    """The HDF5 tree: summary attributes, base and extended fits, residuals, table."""
    table = [c.row() for c in result.candidates]
    tree: dict = {
        "@attrs": {"cause": result.cause, "evidence": result.evidence, "gain": result.gain,
                   "gain_channel": result.gain_channel, "gain_split": result.gain_split,
                   "regime": result.regime,
                   "noise_M_A_per_m": result.noise_M, "noise_rho_M": result.noise_rho_M,
                   "holdout": result.holdout, "holdout_reason": result.holdout_reason,
                   "training": result.training, "seconds": result.seconds,
                   "also": [a.cause for a in result.also if a.accepted],
                   "static_base": result.static_base,
                   "model_free_evidence_json": json.dumps(
                       result.summary()["model_free_evidence"], default=finite),
                   "static_validation_json": json.dumps(
                       result.summary()["static_validation"], default=finite)},
        "base": _fit_group(result.base),
        "extended": _fit_group(result.extended),
        "candidates": {"table": table},
        "verdicts": {"table": result.verdicts()},
        "also": {"table": [a.row() for a in result.also]},
        "candidate_fits": {},
        "data": {},
    }
    for c in result.candidates:
        if c.fit is not None:
            key = c.cause if c.static_base == "parametric" else f"{c.cause}@{c.static_base}"
            tree["candidate_fits"][key] = _fit_group(c.fit)
    for e in result.experiments:
        g = {"H": e.field, "M": e.magnetization}
        if e.time is not None:
            g["t"] = e.time
        if e.strain is not None:
            g["strain"] = e.strain
        g["@attrs"] = {"source": e.source, "material": e.material}
        tree["data"][_key(e.name)] = g
    return tree


def write(path: str | Path, result: DiagnosisResult, config: Any) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`)."""
    return write_result(path, tree(result), config, None, "diagnose")


def read(path: str | Path) -> dict[str, Any]:
    """The tree of ``diagnose.h5`` in a ``hystctl diagnose`` output folder.

    A file another command wrote is refused in one line (DataFormatError).

    Returns
    -------
    dict
        The cause, evidence, candidates, base and extended fits; the model it
        accepted: :func:`hystctl.results.models.read_model`.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from dataclasses import replace
    >>> from hystctl import DiagnoseConfig, read_diagnosis, run_diagnose, synthetic_dataset
    >>> from hystctl.results import diagnose as diagnose_result
    >>> config = DiagnoseConfig()
    >>> config = replace(config, diagnose=replace(config.diagnose, quadrature_points=16,
    ...                                           causes=["sensor_offset"]))
    >>> files = synthetic_dataset(replace(config.synthetic, effect="none", seed=2)).experiments
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "diagnose.h5"
    >>> _ = diagnose_result.write(path, run_diagnose(files, config.diagnose), config)
    >>> read_diagnosis(path)["@attrs"]["cause"]
    'none'
    """
    return read_tree(path, "diagnose")
