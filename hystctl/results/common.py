"""What every result schema shares: reading a file back and checking whose it is."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hystctl.errors import DataFormatError
from hystctl.io.hdf5 import ATTRS, read_result


def read_tree(path: str | Path, command: str) -> dict[str, Any]:
    """The tree of a result written by ``hystctl <command>``; one line naming it otherwise.

    The provenance attribute ``command`` (:func:`hystctl.io.hdf5.provenance`) says
    which command wrote the file; its first word must be ``command``.
    """
    tree = read_result(path)
    written_by = tree.get(ATTRS, {}).get("command")
    if not isinstance(written_by, str) or written_by.split(" ")[0] != command:
        raise DataFormatError(f"{path}: not a {command} result (written by {written_by!r}); "
                              f"give a result of 'hystctl {command}'")
    return tree
