"""HDF5 layout of a ``hystctl study`` result: :func:`tree` / :func:`write`, :func:`read`.

Root attributes: ``study`` and the study's summary; ``rows``: the row table
(:mod:`hystctl.results.table`); ``controllers``: one ``controller`` group
(:mod:`hystctl.io.controller`) per controller the study used, with its source.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from hystctl.control.controller import Controller
from hystctl.errors import DataFormatError
from hystctl.io.controller import controller_tree
from hystctl.io.hdf5 import ATTRS, write_result
from hystctl.results.common import read_tree
from hystctl.results.table import read_rows, rows_tree


def tree(name: str, rows: list[dict[str, Any]], summary: dict[str, Any],
               controllers: dict[str, tuple[Controller, str]]) -> dict[str, Any]:
    """The result tree of one ``hystctl study`` run."""
    tree: dict[str, Any] = {ATTRS: {"study": name, **{k: v for k, v in summary.items()}},
                            "rows": rows_tree(rows), "controllers": {}}
    for label, (ctrl, source) in controllers.items():
        group = controller_tree(ctrl)
        group[ATTRS]["source"] = source
        tree["controllers"][label] = group
    return tree


def write(path: str | Path, name: str, rows: list[dict[str, Any]], summary: dict[str, Any],
          controllers: dict[str, tuple[Controller, str]], config: Any, seed: int | None,
          attrs: dict[str, Any] | None = None) -> Path:
    """Write the result file atomically (:func:`hystctl.io.hdf5.write_result`); ``attrs``
    are added to the root attributes (the ``--model`` provenance)."""
    out = tree(name, rows, summary, controllers)
    out[ATTRS].update(attrs or {})
    return write_result(path, out, config, seed=seed, command=f"study {name}")


def read(path: str | Path) -> dict[str, Any]:
    """``{"rows": [...], "summary": {...}}`` of a study result; one line if it is not one.

    Parameters
    ----------
    path : str or Path
        A file ``hystctl study NAME`` wrote.

    Returns
    -------
    dict
        ``rows``: one dict per run of the study (its varied values and peaks);
        ``summary``: the study's summary and provenance.

    Raises
    ------
    DataFormatError
        One line naming the file if it is not a study result or its table is malformed.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import SimulateConfig, read_study
    >>> from hystctl.results import study as study_result
    >>> rows = [{"bias_field": 0.0, "max_error_um": 1.7}, {"bias_field": 1e4, "max_error_um": 1.9}]
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "study-bias.h5"
    >>> _ = study_result.write(path, "bias", rows, {"runs": 2}, {}, SimulateConfig(), None)
    >>> study = read_study(path)
    >>> study["rows"][1], study["summary"]["study"]
    ({'bias_field': 10000.0, 'max_error_um': 1.9}, 'bias')
    """
    tree = read_tree(path, "study")
    if "rows" not in tree or not isinstance(tree["rows"], dict):
        raise DataFormatError(f"{path}: no group 'rows'; not a hystctl study result")
    try:
        rows = read_rows(tree["rows"])
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: its 'rows' table is malformed ({type(exc).__name__}: "
                              f"{exc}); rerun the study") from None
    return {"rows": rows, "summary": dict(tree.get(ATTRS, {}))}
