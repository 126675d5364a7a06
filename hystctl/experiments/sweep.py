"""One ``hystctl diagnose-sweep`` run: the diagnosis sweep, and its result as data.

No file I/O: the CLI writes the HDF5 tree that :func:`result_tree` returns (its
``rows`` as a table), and the report reads it back through :func:`summary_from_tree`.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hystctl.diagnosis.engine import DiagnosisSettings
from hystctl.diagnosis.sweep import (
    EFFECT_SEED0,
    NULL_SEED0,
    SweepResult,
    SweepSettings,
    markdown,
    run_sweep,
)

__all__ = ["SweepConfig", "markdown", "result_tree", "row_table", "run", "summary_from_tree"]


@dataclass(frozen=True)
class SweepConfig:
    """Config of ``hystctl diagnose-sweep`` (stored in its result).

    Attributes
    ----------
    sweep : SweepSettings
        Generators, seeds, jobs (from the command's options).
    diagnose : DiagnosisSettings
        The diagnosis settings every set is diagnosed with (``--config``'s
        ``diagnose`` section, else the defaults).
    """

    sweep: SweepSettings = field(default_factory=SweepSettings)
    diagnose: DiagnosisSettings = field(default_factory=DiagnosisSettings)


def run(config: SweepConfig, progress: Callable[[int], None] | None = None) -> SweepResult:
    """Run the sweep of ``config`` (:func:`hystctl.diagnosis.sweep.run_sweep`)."""
    return run_sweep(config.sweep, config.diagnose, progress)


def row_table(result: SweepResult) -> list[dict[str, Any]]:
    """The rows as flat records: ``also`` joined by commas, candidates as JSON."""
    return [{**{k: v for k, v in r.items() if k not in ("also", "candidates")},
             "also": ",".join(r["also"]), "candidates": json.dumps(r["candidates"])}
            for r in result.rows]


def result_tree(result: SweepResult) -> dict[str, Any]:
    """The HDF5 tree: settings and verdict attributes, one group per generator, rows.

    ``rows`` holds :func:`row_table`'s records; the CLI stores them as a table.
    """
    s = result.summary()
    tree: dict[str, Any] = {
        "@attrs": {**s["settings"], "runs": s["runs"], "passed": s["passed"],
                   "seconds": s["seconds"], "effect_seed0": EFFECT_SEED0,
                   "null_seed0": NULL_SEED0},
        "generators": {}, "rows": row_table(result)}
    for g, r in s["generators"].items():
        effects, columns = r["effects"], r["columns"]
        tree["generators"][g] = {
            "@attrs": {"effects": effects, "columns": columns, "null_runs": r["null_runs"],
                       "false_positives": r["false_positives"],
                       "false_positive_rate": r["false_positive_rate"],
                       "seconds": r["seconds"], "confusions": r["confusions"]},
            "matrix": np.array([[r["matrix"][e][c] for c in columns] for e in effects],
                               dtype=np.int64),
            "hits": np.array([r["hits"][e] for e in effects], dtype=np.int64),
            "runs": np.array([r["runs"][e] for e in effects], dtype=np.int64),
            "criteria": {name: {"@attrs": dict(c)} for name, c in r["criteria"].items()},
        }
    return tree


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
