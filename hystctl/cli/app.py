"""The Typer application and what every command shares.

Commands are thin: parse options, load the config, call one orchestration
function, write the result, print a summary (or ``--json``), exit.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import typer

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help=(
        "Batch experiment runner for hysteretic smart-material actuators: fit the "
        "homogenized energy model, build inverse compensators, synthesize H2 / "
        "H-infinity controllers, simulate the milling loop, diagnose model discrepancy. "
        "Add --debug anywhere to see tracebacks, and --threads N to give BLAS N threads "
        "(default: HYSTCTL_THREADS or 1, so results do not depend on the machine's cores)."
    ),
)


@app.callback()
def _root() -> None:
    """hystctl: hysteretic actuator experiments from YAML configs."""


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else ("inf" if obj > 0 else "-inf")
    return obj


def emit(summary: dict[str, Any], as_json: bool, text: str) -> None:
    """Print one JSON object (``--json``) or the human-readable ``text`` to stdout."""
    if as_json:
        sys.stdout.write(json.dumps(_jsonable(summary), indent=2, sort_keys=False) + "\n")
    else:
        sys.stdout.write(text.rstrip() + "\n")


def show_progress() -> bool:
    """Progress bars only on an interactive terminal, never in CI."""
    return sys.stderr.isatty() and not os.environ.get("CI")


@contextlib.contextmanager
def progress(description: str, total: int) -> Iterator[Callable[[int], None]]:
    """Context manager yielding ``advance(n)``; a rich bar on a TTY, silent otherwise."""
    if not show_progress():
        yield lambda n=1: None
        return
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task(description, total=total)
        yield lambda n=1: bar.advance(task, n)
