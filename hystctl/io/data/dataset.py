"""A data set: files and folders of ``*.csv`` data files, checked (links, count, total
size) before any is read and of one material; and what ``hystctl fit`` fits."""

from __future__ import annotations

import errno
import fnmatch
import os
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from hystctl.errors import DataFormatError
from hystctl.io.data.datafile import (
    MAX_DATA_BYTES,
    _size,
    format_experiment,
    parse_experiment,
    read_experiment,
)
from hystctl.io.data.messages import _fail, _quote
from hystctl.io.files import TMP_MARK
from hystctl.measurements import Experiment

MAX_DATA_FILES = 1000
"""Most files a data set (all its folders and files together) may hold [-]: ten times a
large study of 100 drive conditions (the shipped sets hold 3 and 4 loops)."""


MAX_DATASET_BYTES = 2 * MAX_DATA_BYTES
"""Largest total size of the files of one data set [bytes] (64 MiB): two files at
:data:`MAX_DATA_BYTES`, or a thousand files of 64 kB (about 2000 rows each)."""


def _kind(p: Path) -> str:
    """'dir', 'file', 'loop', 'broken' (dangling symlink) or 'missing' for ``p``."""
    try:
        st = os.stat(p)
    except FileNotFoundError:
        return "broken" if os.path.islink(p) else "missing"
    except NotADirectoryError:
        return "missing"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return "loop"
        raise _fail(p, None, f"cannot read ({exc.strerror})") from None
    return "dir" if stat.S_ISDIR(st.st_mode) else "file"


def _inside(path: str, root: str) -> bool:
    """Whether the resolved ``path`` is ``root`` or lies below it (both resolved)."""
    return os.path.commonpath([root, path]) == root


def _check_link(link: Path, root: str, folder: Path, data: bool) -> None:
    """Refuse a symlink in data folder ``folder`` (resolved: ``root``) that loops, that
    points to the folder itself or one above it (a directory loop), or -- for a data
    file (``data``) -- that is broken or leaves the folder.  The target is never read."""
    where = _kind(link)
    if where == "loop":
        raise _fail(link, None, "is a symlink loop; fix or remove the link")
    if where == "broken":
        if data:
            raise _fail(link, None, "is a broken symlink (its target does not exist); fix or "
                        "remove the link")
        return
    target = os.path.realpath(link)
    if where == "dir" and _inside(root, target):
        raise _fail(link, None, f"is a symlink loop (a link to the data folder {folder} or "
                    "a folder above it); remove the link")
    if data and not _inside(target, root):
        raise _fail(link, None, f"is a symbolic link that leaves the data folder {folder}; "
                    "copy the file into the folder, or name it directly")


def _folder_files(folder: Path, budget: int) -> list[Path]:
    """The ``*.csv`` data files of ``folder``, sorted, after checking its links (see
    :func:`_check_link`); at most ``budget`` of them."""
    root = os.path.realpath(folder)
    names: list[str] = []
    try:
        with os.scandir(folder) as entries:
            for entry in entries:
                data = fnmatch.fnmatchcase(entry.name, "*.csv") and \
                    TMP_MARK not in entry.name  # a writer's temporary is no data file
                if entry.is_symlink():
                    _check_link(folder / entry.name, root, folder, data)
                if data:
                    names.append(entry.name)
                if len(names) > budget:
                    raise _fail(folder, None, f"over {MAX_DATA_FILES} data files in the data "
                                "set; split it into several sets")
    except OSError as exc:
        raise _fail(folder, None, f"cannot list the data folder ({exc.strerror}); check "
                    "its permissions") from None
    found = [q for q in sorted(folder / n for n in names) if _kind(q) == "file"]
    if not found:
        raise _fail(folder, None, "folder holds no *.csv data files; check the path")
    return found


def _check_total(files: list[Path]) -> None:
    """Refuse a data set whose files add up to more than :data:`MAX_DATASET_BYTES`."""
    total = sum(_size(f) for f in files)
    if total > MAX_DATASET_BYTES:
        raise DataFormatError(
            f"{files[0]} and the {len(files) - 1} other data files: {total} bytes in all, "
            f"over the {MAX_DATASET_BYTES}-byte bound for a data set; split it into several "
            "sets or decimate the records")


def _expand(paths: Iterable[str | Path]) -> list[Path]:
    """The data files of ``paths`` (files as given, folders' ``*.csv`` files sorted),
    after the checks on links, the count and the total size."""
    files: list[Path] = []
    for p in map(Path, paths):
        kind = _kind(p)
        if kind == "dir":
            files.extend(_folder_files(p, MAX_DATA_FILES - len(files)))
        elif kind == "file":
            files.append(p)
        elif kind == "loop":
            raise _fail(p, None, "is a symlink loop; fix the link or give the file")
        elif kind == "broken":
            raise _fail(p, None, "is a broken symlink (its target does not exist); fix it")
        else:
            raise _fail(p, None, "data file or folder not found; check the path")
        if len(files) > MAX_DATA_FILES:
            raise _fail(p, None, f"over {MAX_DATA_FILES} data files in the data set; split "
                        "it into several sets")
    if files:
        _check_total(files)
    return files


def data_files(paths: Iterable[str | Path]) -> list[Path]:
    """The data files a data set of ``paths`` reads, in order, checked as
    :func:`read_dataset` checks them before reading any: a folder's ``*.csv`` files
    (sorted) must resolve inside it (a link that leaves it, a broken link or a symlink
    loop is refused), at most :data:`MAX_DATA_FILES` files of at most
    :data:`MAX_DATASET_BYTES` in all.  Files named directly are taken as given.  For a
    caller that must touch the files before reading them (e.g. to hash them)."""
    return _expand(paths)


def check_one_material(experiments: Sequence[Experiment]) -> None:
    """A data set holds one material (``docs/data-format.md``): the ``# material:`` lines
    must agree, and be on every file or on none; else DataFormatError."""
    materials = {e.material.strip().lower() for e in experiments if e.material.strip()}
    if len(materials) > 1:
        listing = ", ".join(f"{Path(e.source).name or _quote(e.name)}: {_quote(e.material)}"
                            for e in experiments)
        raise DataFormatError(f"the data set mixes materials ({listing}); a data set is one "
                              "material: give one material at a time")
    unlabelled = [Path(e.source).name or _quote(e.name) for e in experiments
                  if not e.material.strip()]
    if materials and unlabelled:
        raise DataFormatError(
            f"{', '.join(unlabelled)}: no '# material:' line, but other files name "
            f"{_quote(sorted(materials)[0])}; add the material line to every file (or "
            "to none)")


def read_dataset(paths: str | Path | Sequence[str | Path]) -> list[Experiment]:
    """Read a data set: files, and folders of ``*.csv`` files (sorted by name).

    Parameters
    ----------
    paths : path or sequence of paths
        Files and/or folders, in the order given; each folder contributes its
        ``*.csv`` files in sorted order.

    Returns
    -------
    list of Experiment
        One per file, in that order.

    Raises
    ------
    DataFormatError
        If a path does not exist or is a symlink loop, a folder is empty or holds a
        broken link, a file is invalid, or the files name different materials.

    Examples
    --------
    A folder of two loops, written in the data format and read back in name order:

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from hystctl import Experiment, read_dataset
    >>> from hystctl.io.data import write_experiment
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> for name, amplitude in (("minor", 3e4), ("major", 1e5)):
    ...     H = amplitude * np.sin(np.linspace(0.0, 2.0 * np.pi, 41))  # [A/m]
    ...     _ = write_experiment(folder / f"{name}.csv",
    ...                          Experiment(name, H, 4e5 * np.tanh(H / 3e4)))
    >>> [(e.name, len(e)) for e in read_dataset(folder)]
    [('major', 41), ('minor', 41)]
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files = _expand(paths)
    if not files:
        raise DataFormatError("no data files given; pass a file or a folder of *.csv files")
    experiments = [read_experiment(f) for f in files]
    check_one_material(experiments)
    return experiments


def fit_inputs(config: Any, synthetic: Any = None
               ) -> tuple[list[Experiment], list[Experiment], dict | None, int | None]:
    """What ``hystctl fit`` fits: (fit experiments, validation experiments, truth, seed).

    The config's ``data`` / ``validate`` files or folders; without ``data``, the synthetic
    set of its ``model`` (formatted as a data file, then parsed, so it takes the same path
    as measured data; the source is a stable name), with the generating set's
    observables as the truth and its seed.  The experiments must be of one material.
    ``synthetic(config)`` makes the synthetic set
    (:func:`hystctl.experiments.fit.synthetic_experiments`, which the caller hands in:
    the file edges import no orchestration).
    """
    from hystctl.fitting import hem_combinations, hem_observables

    if synthetic is None and not config.data:
        raise TypeError("fit_inputs: a config without data needs its synthetic generator "
                        "(hystctl.experiments.fit.synthetic_experiments)")

    seed = truth = None
    if config.data:
        fit_exps = read_dataset(list(config.data))
        val_exps = read_dataset(list(config.validate)) if config.validate else []
    else:
        read = [parse_experiment(format_experiment(e), source=f"synthetic/{k:02d}_{e.name}.csv",
                                 name=e.name) for k, e in enumerate(synthetic(config))]
        fit_exps, val_exps = read[:1], read[1:]
        if config.validate:
            val_exps += read_dataset(list(config.validate))
        seed = config.synthetic.seed
        truth = {**hem_observables(config.model, config.quadrature),
                 **hem_combinations(config.model)}
    check_one_material([*fit_exps, *val_exps])
    return fit_exps, val_exps, truth, seed
