"""HDF5 layout of a ``hystctl diagnose-sweep`` result: :func:`tree` / :func:`write`, :func:`read`.

Root attributes: the settings and the verdict; ``generators``: per generator the
confusion matrix, hits, runs and criteria; ``rows``: one row per diagnosed set
(:mod:`hystctl.results.table`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hystctl.diagnosis.sweep import EFFECT_SEED0, NULL_SEED0, SweepResult
from hystctl.errors import DataFormatError
from hystctl.experiments.sweep import row_table
from hystctl.io.hdf5 import write_result
from hystctl.results.common import read_tree
from hystctl.results.table import rows_tree


def tree(result: SweepResult) -> dict[str, Any]:
    """The HDF5 tree: settings and verdict attributes, one group per generator, rows.

    ``rows`` holds :func:`~hystctl.experiments.sweep.row_table`'s records as a table.
    """
    s = result.summary()
    out: dict[str, Any] = {
        "@attrs": {**s["settings"], "runs": s["runs"], "passed": s["passed"],
                   "seconds": s["seconds"], "effect_seed0": EFFECT_SEED0,
                   "null_seed0": NULL_SEED0},
        "generators": {}, "rows": rows_tree(row_table(result))}
    for g, r in s["generators"].items():
        effects, columns = r["effects"], r["columns"]
        out["generators"][g] = {
            "@attrs": {"effects": effects, "columns": columns, "null_runs": r["null_runs"],
                       "false_positives": r["false_positives"],
                       "false_positive_rate": r["false_positive_rate"],
                       "static_form_nulls": r["static_form_nulls"],
                       "seconds": r["seconds"], "confusions": r["confusions"]},
            "matrix": np.array([[r["matrix"][e][c] for c in columns] for e in effects],
                               dtype=np.int64),
            "hits": np.array([r["hits"][e] for e in effects], dtype=np.int64),
            "runs": np.array([r["runs"][e] for e in effects], dtype=np.int64),
            "criteria": {name: {"@attrs": dict(c)} for name, c in r["criteria"].items()},
        }
    return out


def _listed(value: Any) -> list:
    return json.loads(value) if isinstance(value, str) else list(value)


def summary_from_tree(tree: dict[str, Any]) -> dict[str, Any]:
    """The part of :meth:`SweepResult.summary` that :func:`markdown` needs, from a read file."""
    attrs = tree.get("@attrs", {})
    generators = {}
    for g, group in tree.get("generators", {}).items():
        a = group["@attrs"]
        effects, columns = _listed(a["effects"]), _listed(a["columns"])
        matrix = np.asarray(group["matrix"]).reshape(len(effects), len(columns))
        generators[g] = {
            "effects": effects, "columns": columns,
            "matrix": {e: {c: int(matrix[i, j]) for j, c in enumerate(columns)}
                       for i, e in enumerate(effects)},
            "hits": dict(zip(effects, map(int, np.asarray(group["hits"])), strict=True)),
            "runs": dict(zip(effects, map(int, np.asarray(group["runs"])), strict=True)),
            "null_runs": int(a["null_runs"]), "false_positives": int(a["false_positives"]),
            "false_positive_rate": float(a["false_positive_rate"]),
            "static_form_nulls": int(a.get("static_form_nulls", 0)),
            "seconds": float(a["seconds"]), "confusions": _listed(a["confusions"]),
            "criteria": {name: {"passed": bool(c["@attrs"]["passed"]),
                                "full_size": bool(c["@attrs"]["full_size"]),
                                "detail": str(c["@attrs"]["detail"])}
                         for name, c in group.get("criteria", {}).items()},
        }
    return {"settings": {"generators": _listed(attrs.get("generators", [])),
                         "seeds": attrs.get("seeds"), "null_seeds": attrs.get("null_seeds")},
            "passed": bool(attrs.get("passed", False)), "seconds": attrs.get("seconds"),
            "generators": generators}


def write(path: str | Path, result: SweepResult, config: Any) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`)."""
    return write_result(path, tree(result), config, EFFECT_SEED0, "diagnose-sweep")


def read(path: str | Path) -> dict[str, Any]:
    """The summary the report needs (:func:`summary_from_tree`); one line if malformed."""
    tree = read_tree(path, "diagnose-sweep")
    try:
        return summary_from_tree(tree)
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: not a diagnose-sweep result ({type(exc).__name__}: "
                              f"{exc}); rerun make diagnose-sweep") from None
