"""Measured-data files (``docs/data-format.md``, version 1): read, validate, write.

One experiment per CSV file: optional ``# key: value`` metadata lines, a header
row, then one numeric row per sample, everything in SI units.  A data set is a
folder of such files or a list of them.  :func:`read_experiment` returns an
:class:`~hystctl.measurements.Experiment`; :func:`write_experiment` writes one,
so synthetic and measured data take the same path.

Columns
-------
=========  =====  ==========================================  ==========
name       unit   meaning                                     required
=========  =====  ==========================================  ==========
``t``      s      sample time, strictly increasing            no
``H``      A/m    applied field                               yes
``M``      A/m    magnetization                               M or B
``B``      T      flux density (M = B/mu0 - H if M absent)    M or B
``strain`` 1      longitudinal strain                         no
``y``      m      tip displacement                            no
``I``      A      solenoid current                            no
``T``      K      temperature                                 no
=========  =====  ==========================================  ==========

Unit suffixes.  The format is SI only, so a column is named by its bare symbol.
A header may also carry the column's own SI unit as a suffix, in one of the
forms ``H[A/m]``, ``H (A/m)`` or ``H_A/m`` (for ``strain`` the unit is written
``1`` or ``-``); such a name is read as the bare symbol.  A suffix naming any
other unit (``H[kA/m]``, ``H_kA/m``, ``y[um]``) is rejected: convert the
column to SI and rename it.  Any other column name is rejected too, with the
list of valid names.

Validation (each failure is a :class:`~hystctl.errors.DataFormatError` with
one line ``file:line: problem; fix``): empty file, unsupported format version
(``# hystctl-data`` other than ``1``; a file without that line is read as
version 1), no header, unknown or duplicated column, unknown unit suffix,
missing ``H`` or both ``M`` and ``B`` missing, wrong number of cells in a row,
non-numeric cell (plain decimal notation only: no ``1_000``, hex or non-ASCII digits),
NaN or inf, time not strictly increasing, fewer than :data:`MIN_ROWS` rows, a constant
``H``.  Only regular UTF-8 text files are read (:func:`hystctl.io.files.read_text_file`),
a data set names one material, and symlink loops are reported as such.  Unknown
metadata keys are kept.  Blank lines are skipped.
"""

from __future__ import annotations

import csv
import errno
import io
import math
import os
import re
import stat
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hystctl.errors import DataFormatError, value_repr
from hystctl.io.files import atomic_path, read_text_file
from hystctl.io.limits import file_limit
from hystctl.measurements import MU0, Experiment

FORMAT_VERSION = "1"
"""The data-format version this module reads and writes."""

MIN_ROWS = 10
"""Fewest data rows a file may hold [-]."""

#: Column symbol -> (SI unit, Experiment attribute or None).
COLUMNS: dict[str, tuple[str, str | None]] = {
    "t": ("s", "time"),
    "H": ("A/m", "field"),
    "M": ("A/m", "magnetization"),
    "B": ("T", None),
    "strain": ("1", "strain"),
    "y": ("m", "displacement"),
    "I": ("A", "current"),
    "T": ("K", "temperature"),
}
_UNIT_ALIASES = {"strain": {"1", "-", ""}}
_WRITE_ORDER = ("t", "H", "M", "strain", "y", "I", "T")
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NONFINITE = re.compile(r"[+-]?(?:nan|inf|infinity)", re.IGNORECASE)
_SUFFIX = re.compile(r"^(?P<sym>[A-Za-z]+)\s*(?:\[(?P<br>[^\]]*)\]|\((?P<pa>[^)]*)\)|_(?P<us>.+))$")


def _fail(path: str | Path, line: int | None, problem: str) -> DataFormatError:
    where = f"{path}:{line}" if line is not None else f"{path}"
    return DataFormatError(f"{where}: {problem}")


def _column_symbol(name: str, path: str | Path, line: int) -> str:
    """The column symbol of a header cell, checking any unit suffix (see module doc)."""
    if name in COLUMNS:
        return name
    m = _SUFFIX.match(name)
    if m and m.group("sym") in COLUMNS:
        sym = m.group("sym")
        unit = next(g for g in (m.group("br"), m.group("pa"), m.group("us")) if g is not None)
        unit = unit.strip()
        si = COLUMNS[sym][0]
        if unit == si or unit in _UNIT_ALIASES.get(sym, set()):
            return sym
        raise _fail(
            path, line,
            f"column '{name}' has unit suffix '{unit}', but the format is SI only: "
            f"convert the column to {si} and name it '{sym}'",
        )
    raise _fail(
        path, line,
        f"unknown column '{name}'; valid columns are {', '.join(COLUMNS)} (SI units, "
        "see docs/data-format.md)",
    )


def _number(cell: str, sym: str, source: str, line: int) -> float:
    """A cell as a finite float: plain decimal notation only (no ``1_000``, no hex, no
    non-ASCII digits, all of which Python's ``float`` accepts)."""
    if not _DECIMAL.fullmatch(cell):
        if _NONFINITE.fullmatch(cell):
            raise _fail(source, line, f"column '{sym}' is {value_repr(cell)} (NaN or inf); "
                        "give a finite number or remove the row")
        raise _fail(source, line, f"column '{sym}' is not a number ({value_repr(cell)}); "
                    "fix or remove the row (plain decimals such as -1.5e3)")
    value = float(cell)
    if not math.isfinite(value):
        raise _fail(source, line, f"column '{sym}' = {value_repr(cell)} overflows a float; "
                    "give a finite number in SI units")
    return value


def read_experiment(path: str | Path) -> Experiment:
    """Read and validate one data file.

    Parameters
    ----------
    path : str or Path
        A CSV file in the format of ``docs/data-format.md``.

    Returns
    -------
    Experiment
        Arrays in SI units; ``magnetization`` is ``M``, or ``B/mu0 - H`` where
        the file has ``B`` but no ``M``.  ``name`` is the ``experiment`` metadata
        value, else the file stem; ``source`` is ``str(path)``.

    Raises
    ------
    DataFormatError
        On any rule of the format, naming the file and the line.
    """
    path = Path(path)
    text = read_text_file(path, "data file", DataFormatError, file_limit())
    return parse_experiment(text, source=str(path), name=path.stem)


def parse_experiment(text: str, source: str = "<data>", name: str = "data") -> Experiment:
    """Parse the text of a data file (see :func:`read_experiment`)."""
    if not text.strip():
        raise _fail(source, 1, "file is empty; expected '# key: value' metadata, a header "
                    "row and at least 10 data rows")
    lines = text.splitlines()
    metadata, header_line = _metadata(lines, source)
    header = [c.strip() for c in next(csv.reader([lines[header_line - 1]]))]
    symbols = _header_symbols(header, source, header_line)
    rows, row_lines = _rows(lines, header_line, header, symbols, source)
    data = np.asarray(rows, dtype=float)
    columns = {sym: data[:, k].copy() for k, sym in enumerate(symbols)}
    _check_columns(columns, row_lines, source, header_line)
    field = columns["H"]
    magnetization = columns["M"] if "M" in columns else columns["B"] / MU0 - field
    return Experiment(
        name=metadata.get("experiment") or name,
        field=field,
        magnetization=magnetization,
        time=columns.get("t"),
        strain=columns.get("strain"),
        displacement=columns.get("y"),
        current=columns.get("I"),
        temperature=columns.get("T"),
        metadata=metadata,
        source=source,
    )


def _metadata(lines: list[str], source: str) -> tuple[dict[str, str], int]:
    """The '# key: value' metadata and the header row's line number (format version checked)."""
    metadata: dict[str, str] = {}
    header_line = None
    for number, raw in enumerate(lines, start=1):
        stripped = raw.strip()
        if not stripped:
            continue
        if stripped.startswith("#"):
            body = stripped[1:].strip()
            if ":" in body:
                key, value = body.split(":", 1)
                metadata[key.strip()] = value.strip()
            continue  # a '#' line without ':' is a comment
        header_line = number
        break
    version = metadata.get("hystctl-data", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        vline = next(
            (i for i, raw in enumerate(lines, start=1)
             if raw.strip().startswith("#") and "hystctl-data" in raw),
            1,
        )
        raise _fail(source, vline, f"unsupported format version 'hystctl-data: {version}'; "
                    f"this hystctl reads version {FORMAT_VERSION}")
    if header_line is None:
        raise _fail(source, len(lines), "no header row; add a header such as 't,H,M,strain'")
    return metadata, header_line


def _header_symbols(header: list[str], source: str, header_line: int) -> list[str]:
    """The column symbols of the header row; H and M (or B) are required, none twice."""
    symbols: list[str] = []
    for cell in header:
        sym = _column_symbol(cell, source, header_line)
        if sym in symbols:
            raise _fail(source, header_line, f"column '{sym}' appears twice; keep one")
        symbols.append(sym)
    if "H" not in symbols:
        raise _fail(source, header_line, "missing required column 'H' (applied field [A/m]); "
                    f"header is '{','.join(header)}'")
    if "M" not in symbols and "B" not in symbols:
        raise _fail(source, header_line, "missing column 'M' (magnetization [A/m]) or 'B' "
                    "(flux density [T]); the format needs one of them")
    return symbols


def _rows(lines: list[str], header_line: int, header: list[str], symbols: list[str],
          source: str) -> tuple[list[list[float]], list[int]]:
    """The data rows as numbers, and each row's line number (at least MIN_ROWS rows)."""
    rows: list[list[float]] = []
    row_lines: list[int] = []
    ncol = len(symbols)
    for number in range(header_line + 1, len(lines) + 1):
        raw = lines[number - 1]
        if not raw.strip():
            continue
        cells = next(csv.reader([raw]))
        if len(cells) != ncol:
            raise _fail(source, number, f"row has {len(cells)} cells but the header "
                        f"'{','.join(header)}' has {ncol}; fix or remove the row")
        values = []
        for sym, cell in zip(symbols, cells, strict=True):
            values.append(_number(cell.strip(), sym, source, number))
        rows.append(values)
        row_lines.append(number)
    if len(rows) < MIN_ROWS:
        raise _fail(source, header_line, f"only {len(rows)} data rows; a file needs at least "
                    f"{MIN_ROWS}")
    return rows, row_lines


def _check_columns(columns: dict[str, np.ndarray], row_lines: list[int], source: str,
                   header_line: int) -> None:
    """Time strictly increasing; the applied field not constant."""
    if "t" in columns:
        dt = np.diff(columns["t"])
        bad = np.flatnonzero(dt <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            now, before = float(columns["t"][k]), float(columns["t"][k - 1])
            raise _fail(source, row_lines[k], f"time t = {now!r} s does not increase "
                        f"(previous row t = {before!r} s); time must be strictly increasing: "
                        "fix or remove the row")
    field = columns["H"]
    if float(np.ptp(field)) == 0.0:
        raise _fail(source, header_line, f"column 'H' is constant ({float(field[0])!r} A/m "
                    "on every row); a hysteresis measurement needs a varying applied field")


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


def _expand(paths: Iterable[str | Path]) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, paths):
        kind = _kind(p)
        if kind == "dir":
            found = sorted(p.glob("*.csv"))
            for q in found:
                where = _kind(q)
                if where in ("loop", "broken"):
                    what = "a symlink loop" if where == "loop" else "a broken symlink"
                    raise _fail(q, None, f"is {what}; fix or remove the link")
            found = [q for q in found if _kind(q) == "file"]
            if not found:
                raise _fail(p, None, "folder holds no *.csv data files; check the path")
            files.extend(found)
        elif kind == "file":
            files.append(p)
        elif kind == "loop":
            raise _fail(p, None, "is a symlink loop; fix the link or give the file")
        elif kind == "broken":
            raise _fail(p, None, "is a broken symlink (its target does not exist); fix it")
        else:
            raise _fail(p, None, "data file or folder not found; check the path")
    return files


def check_one_material(experiments: Sequence[Experiment]) -> None:
    """A data set holds one material (``docs/data-format.md``): the ``# material:`` lines
    must agree, and be on every file or on none; else DataFormatError."""
    materials = {e.material.strip().lower() for e in experiments if e.material.strip()}
    if len(materials) > 1:
        listing = ", ".join(f"{Path(e.source).name or e.name}: {value_repr(e.material)}"
                            for e in experiments)
        raise DataFormatError(f"the data set mixes materials ({listing}); a data set is one "
                              "material: give one material at a time")
    unlabelled = [Path(e.source).name or e.name for e in experiments if not e.material.strip()]
    if materials and unlabelled:
        raise DataFormatError(
            f"{', '.join(unlabelled)}: no '# material:' line, but other files name "
            f"{value_repr(sorted(materials)[0])}; add the material line to every file (or "
            "to none)")


def read_dataset(paths: str | Path | Sequence[str | Path]) -> list[Experiment]:
    """Read a data set: files, and folders of ``*.csv`` files (sorted by name).

    Parameters
    ----------
    paths : path or sequence of paths
        Files and/or folders, in the order given; each folder contributes its
        ``*.csv`` files in sorted order.

    Raises
    ------
    DataFormatError
        If a path does not exist or is a symlink loop, a folder is empty or holds a
        broken link, a file is invalid, or the files name different materials.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    files = _expand(paths)
    if not files:
        raise DataFormatError("no data files given; pass a file or a folder of *.csv files")
    experiments = [read_experiment(f) for f in files]
    check_one_material(experiments)
    return experiments


def _format(value: float) -> str:
    return repr(float(value))


def format_experiment(experiment: Experiment) -> str:
    """The text of ``experiment`` in the data format (see :func:`write_experiment`)."""
    n = len(experiment)
    columns: dict[str, np.ndarray] = {}
    for sym in _WRITE_ORDER:
        attr = COLUMNS[sym][1]
        value = getattr(experiment, attr)
        if value is None:
            continue
        arr = np.asarray(value, dtype=float)
        if arr.shape != (n,):
            raise DataFormatError(
                f"experiment '{experiment.name}': {attr} has shape {arr.shape}, expected ({n},)"
            )
        if not np.all(np.isfinite(arr)):
            raise DataFormatError(
                f"experiment '{experiment.name}': {attr} holds NaN or inf; cannot write it"
            )
        columns[sym] = arr
    meta = {"hystctl-data": FORMAT_VERSION}
    meta.update({k: v for k, v in experiment.metadata.items() if k != "hystctl-data"})
    meta.setdefault("experiment", experiment.name)
    buf = io.StringIO()
    for key, value in meta.items():
        key = " ".join(str(key).replace(":", " ").split())
        value = " ".join(str(value).split())
        buf.write(f"# {key}: {value}\n")
    buf.write(",".join(columns) + "\n")
    stacked = np.column_stack(list(columns.values()))
    for row in stacked:
        buf.write(",".join(_format(v) for v in row) + "\n")
    return buf.getvalue()


def write_experiment(path: str | Path, experiment: Experiment) -> Path:
    """Write ``experiment`` as a version-1 data file, atomically.

    The file starts with ``# hystctl-data: 1``, then the metadata (the
    ``experiment`` key defaults to ``experiment.name``), then the header and one
    row per sample with the columns present (``t, H, M, strain, y, I, T``).
    Values are written with full precision, so reading the file back gives the
    same arrays.  The text goes to a temporary file beside ``path`` that is
    renamed only on success.
    """
    path = Path(path)
    text = format_experiment(experiment)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def fit_inputs(config: Any, synthetic: Any = None
               ) -> tuple[list[Experiment], list[Experiment], dict | None, int | None]:
    """What ``hystctl fit`` fits: (fit experiments, validation experiments, truth, seed).

    The config's ``data`` / ``validate`` files or folders; without ``data``, the synthetic
    set of its ``model`` (formatted as a data file, then parsed, so it takes the same path
    as measured data; the source is a stable name), with the generating set's
    observables as the truth and its seed.  The experiments must be of one material.
    ``synthetic`` is the generator (default
    :func:`hystctl.experiments.fit.synthetic_experiments`; the CLI passes its own
    reference, which the hostile-input tests replace).
    """
    from hystctl.experiments.fit import synthetic_experiments
    from hystctl.fitting import hem_combinations, hem_observables

    synthetic = synthetic or synthetic_experiments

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
