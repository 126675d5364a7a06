"""Imports every command module so that each registers on the app."""

# ruff: noqa: I001  (one import line per command module, in any order)
# One line per command module; each defines its command with ``@app.command``.
from hystctl.cli import info  # noqa: F401
from hystctl.cli import simulate  # noqa: F401
from hystctl.cli import study  # noqa: F401
from hystctl.cli import report  # noqa: F401
from hystctl.cli import invert  # noqa: F401
from hystctl.cli import fit  # noqa: F401
from hystctl.cli import diagnose  # noqa: F401
from hystctl.cli import synth  # noqa: F401
