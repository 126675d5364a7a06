"""``hystctl info``: version and the named parameter sets with their citations."""

from __future__ import annotations

from dataclasses import asdict

import typer

from hystctl import __version__
from hystctl.cli.app import app, emit


@app.command()
def info(as_json: bool = typer.Option(False, "--json", help="Print one JSON summary.")) -> None:
    """Show the package version and the named material parameter sets."""
    from hystctl.models.parameters import PARAMETER_SETS

    sets = {
        name: {"parameters": asdict(p), "citation": cite}
        for name, (p, cite) in PARAMETER_SETS.items()
    }
    lines = [f"hystctl {__version__}", "named parameter sets:"]
    for name, entry in sets.items():
        lines.append(f"  {name}: {entry['citation']}")
    emit({"version": __version__, "parameter_sets": sets}, as_json, "\n".join(lines))
