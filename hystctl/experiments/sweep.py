"""One ``hystctl diagnose-sweep`` run: the diagnosis sweep, and its result as data.

No file I/O: :mod:`hystctl.results.sweep` writes the HDF5 result and reads it
back for the report.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from hystctl.diagnosis.engine import DiagnosisSettings
from hystctl.diagnosis.sweep import (
    Runner,
    SweepResult,
    SweepSettings,
    markdown,
    run_sweep,
)

__all__ = ["SweepConfig", "markdown", "row_table", "run"]


@dataclass(frozen=True)
class SweepConfig:
    """Config of ``hystctl diagnose-sweep`` (stored in its result).

    Attributes
    ----------
    sweep : SweepSettings
        Generators, seeds, jobs (from the command's options).
    diagnose : DiagnosisSettings
        The diagnosis settings every set is diagnosed with (the CONFIG's
        ``diagnose`` section, else the defaults).
    """

    sweep: SweepSettings = field(default_factory=SweepSettings)
    diagnose: DiagnosisSettings = field(default_factory=DiagnosisSettings)


def run(config: SweepConfig, progress: Callable[[int], None] | None = None,
        runner: Runner | None = None) -> SweepResult:
    """Run the sweep of ``config`` (:func:`hystctl.diagnosis.sweep.run_sweep`); the sets
    are diagnosed by ``runner`` (default: in this process)."""
    return run_sweep(config.sweep, config.diagnose, progress, runner)


def row_table(result: SweepResult) -> list[dict[str, Any]]:
    """The rows as flat records: ``also`` joined by commas, candidates as JSON."""
    return [{**{k: v for k, v in r.items() if k not in ("also", "candidates")},
             "also": ",".join(r["also"]), "candidates": json.dumps(r["candidates"])}
            for r in result.rows]


