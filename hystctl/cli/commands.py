"""Which module defines each command; modules are imported on demand.

:func:`load` imports only the module of the command being run, and all of them
for ``--help`` or an unknown name.  A command module imports no numerics, HDF5 or
plotting at import (:func:`hystctl.cli.app.deferred`, imports inside the command),
so that every ``--help`` answers at once (``tests/test_cli_convention.py``).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence

#: command name -> module in hystctl.cli that registers it with ``@app.command``.
COMMAND_MODULES: dict[str, str] = {
    "info": "info",
    "invert": "invert",
    "fit": "fit",
    "synth": "synth",
    "simulate": "simulate",
    "study": "study",
    "report": "report",
    "diagnose": "diagnose",
    "diagnose-synth": "diagnose",
    "diagnose-sweep": "batch",
    "sweep": "batch",
}


def load(args: Sequence[str] = ()) -> None:
    """Register the command named in ``args`` (or every command if none is recognised)."""
    name = next((a for a in args if not a.startswith("-")), None)
    if name in COMMAND_MODULES:
        modules = [COMMAND_MODULES[name]]
    else:
        modules = list(dict.fromkeys(COMMAND_MODULES.values()))  # --help lists them so
    for module in modules:
        importlib.import_module(f"hystctl.cli.{module}")
