"""Imports every command module so that each registers on the app."""

# One line per command module; each defines its command with ``@app.command``.
from hystctl.cli import info  # noqa: F401
