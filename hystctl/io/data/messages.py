"""The one-line messages of the data format: ``file:line: problem; fix``, quoting at
most :data:`QUOTE_LIMIT` characters of the file's text (never a whole line)."""

from __future__ import annotations

from pathlib import Path

from hystctl.errors import DataFormatError, value_repr

QUOTE_LIMIT = 24
"""Longest piece of a file's text (a header cell, a cell, a metadata value) an error
message quotes [characters]; longer text is shortened (see :func:`_quote`)."""


def _fail(path: str | Path, line: int | None, problem: str) -> DataFormatError:
    where = f"{path}:{line}" if line is not None else f"{path}"
    return DataFormatError(f"{where}: {problem}")


def _quote(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` quoted for an error message: at most ``limit`` characters of it (then
    ``...``), through :func:`~hystctl.errors.value_repr` (control characters escaped)."""
    return value_repr(text if len(text) <= limit else text[:limit] + "...")
