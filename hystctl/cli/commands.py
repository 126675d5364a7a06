"""Which module defines each command; modules are imported on demand.

Importing every command pulls in scipy.stats, matplotlib and the numba kernels
(about 2 s on this machine), so :func:`load` imports only the module of the
command being run, and all of them for ``--help`` or an unknown name.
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
    "diagnose-sweep": "sweep",
    "sweep": "batch",
}


def load(args: Sequence[str] = ()) -> None:
    """Register the command named in ``args`` (or every command if none is recognised)."""
    name = next((a for a in args if not a.startswith("-")), None)
    if name in COMMAND_MODULES:
        modules = [COMMAND_MODULES[name]]
    else:
        modules = sorted(set(COMMAND_MODULES.values()))
    for module in modules:
        importlib.import_module(f"hystctl.cli.{module}")
