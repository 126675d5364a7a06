"""HDF5 layout of a ``hystctl invert`` result: :func:`tree` / :func:`write`, :func:`read`.

Root attributes: the scalar summary; ``time`` and ``target_magnetization``; one
group per inverse (``algorithm1``, ``exact``) with its field, magnetization and
error d, and its summary as attributes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hystctl.experiments.invert import InvertResult
from hystctl.io.hdf5 import write_result
from hystctl.results.common import read_tree


def tree(result: InvertResult) -> dict[str, Any]:
    """The result tree for :func:`hystctl.io.hdf5.write_result`."""
    summary = result.summary()
    out: dict[str, Any] = {
        "@attrs": {k: v for k, v in summary.items() if not isinstance(v, dict)},
        "time": result.time,
        "target_magnetization": result.target,
    }
    for name in ("algorithm1", "exact"):
        inv = getattr(result, name)
        out[name] = {
            "@attrs": summary[name],
            "field": inv.field,
            "magnetization": inv.magnetization,
            "error": inv.error,
        }
    return out


def write(path: str | Path, result: InvertResult, config: Any,
          attrs: dict[str, Any] | None = None) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`); ``attrs``
    are added to the root attributes (the ``--model`` provenance)."""
    out = tree(result)
    out["@attrs"].update(attrs or {})
    return write_result(path, out, config, seed=None, command="invert")


def read(path: str | Path) -> dict[str, Any]:
    """The tree of the ``hystctl invert`` result at ``path``.

    A file another command wrote is refused in one line (DataFormatError).

    Returns
    -------
    dict
        ``time``, ``target_magnetization`` and one group per inverse (``algorithm1``,
        ``exact``: ``field``, ``magnetization``, ``error``), the summary under
        ``"@attrs"``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import InvertConfig, read_invert, run_invert
    >>> from hystctl.results import invert as invert_result
    >>> result = run_invert(InvertConfig())  # written as `hystctl invert` writes it:
    >>> path = invert_result.write(pathlib.Path(tempfile.mkdtemp()) / "invert.h5", result,
    ...                            InvertConfig())
    >>> tree = read_invert(path)
    >>> tree["@attrs"]["samples"], tree["exact"]["error"].shape
    (2001, (2001,))
    """
    return read_tree(path, "invert")
