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
NaN or inf, a cell beyond its column's physical bound (:data:`MAX_MAGNITUDE`, e.g.
``|H| <= 1e9`` A/m), time not strictly increasing, fewer than :data:`MIN_ROWS` rows, a
constant ``H``, a header separated by tabs, semicolons or spaces (the format uses
commas; the separator is named).

Physics checks (:func:`check_physics`), after those: magnitudes no magnetic material
reaches are a unit error, refused with the likely unit and the conversion --
``|B|`` over :data:`MAX_FLUX_DENSITY` (3 T: B in mT or gauss), ``|M|`` over
:data:`MAX_MAGNETIZATION` (3e6 A/m: 1000 times too large), and a secant susceptibility
``(max M - min M) / (max H - min H)`` over :data:`MAX_SUSCEPTIBILITY` (1e6: the field
spans too little for the magnetization it drives, so H is not in A/m but likely kA/m,
Oe or mu0*H in mT).  A column in a wrong unit whose magnitudes stay physical (the H of
a hard material such as Terfenol-D in kA/m gives the susceptibility of a soft ferrite)
cannot be told from the magnitudes and is read.  Only regular UTF-8 text files are read
(:func:`hystctl.io.files.read_text_file`), and a data set names one material.

Bounds, checked before any parsing: a file of more than :data:`MAX_DATA_BYTES` bytes
or :data:`MAX_DATA_ROWS` lines, a data set of more than :data:`MAX_DATA_FILES` files
or :data:`MAX_DATASET_BYTES` bytes in all.

Folders: a folder's ``*.csv`` files are read only where they resolve inside the folder
(a link to another file of the folder is fine); a link that leaves it is refused, naming
the link, and its target is never read.  A file named directly is read wherever it is.
Symlink loops in a data folder (a link to the folder itself or one above it, or links
that point at each other) and broken ``*.csv`` links are refused.

Messages quote file names, and of a file's text at most :data:`QUOTE_LIMIT` characters
of one header cell, cell or metadata value (never a whole line); rows are named by line
number.  Unknown metadata keys are kept.  Blank lines are skipped.
"""

from __future__ import annotations

import csv
import errno
import fnmatch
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
from hystctl.io.files import TMP_MARK, atomic_path, read_text_file
from hystctl.io.limits import file_limit
from hystctl.measurements import MU0, Experiment

FORMAT_VERSION = "1"
"""The data-format version this module reads and writes."""

MIN_ROWS = 10
"""Fewest data rows a file may hold [-]."""

MAX_DATA_ROWS = 200_000
"""Most lines a data file may hold (metadata, header and rows together) [-].

Ten times the largest realistic lab record: a hysteresisgraph records a few hundred to a
few thousand points per loop (the shipped measured loops have 129 and 256 rows, the
default synthetic set 1500), so a long record of ten loops of 2000 points is 2e4 rows.
A fit costs about 0.5 ms per row (48 s for 1e5 rows with ``configs/fit.yaml`` on two
cores), so the bound keeps one file's fit to minutes.  Counted before the text is split
into rows, so a larger file costs no parsing: split the record into several files or
decimate it."""

MAX_DATA_BYTES = 32 * 2**20
"""Largest data file read [bytes] (32 MiB), tighter than the general input-file limit
(:func:`hystctl.io.limits.file_limit`, which also applies): :data:`MAX_DATA_ROWS` rows
of eight columns of 20 characters each.  The shipped files take about 29 bytes per row
(7 kB per file)."""

MAX_DATA_FILES = 1000
"""Most files a data set (all its folders and files together) may hold [-]: ten times a
large study of 100 drive conditions (the shipped sets hold 3 and 4 loops)."""

MAX_DATASET_BYTES = 2 * MAX_DATA_BYTES
"""Largest total size of the files of one data set [bytes] (64 MiB): two files at
:data:`MAX_DATA_BYTES`, or a thousand files of 64 kB (about 2000 rows each)."""

#: Largest magnitude a cell may have, per column, in the column's SI unit.  Each bound
#: is orders of magnitude beyond any real material or apparatus, so it refuses only a
#: garbage or sentinel value (1e308, 9.9e37) before it overflows the numerics:
#:
#: - ``t`` 1e9 s: 32 years of recording;
#: - ``H`` 1e9 A/m: mu0*H = 1257 T, beyond the strongest pulsed fields (about 100 T
#:   non-destructive, 1200 T destructive);
#: - ``M`` 1e8 A/m: 50 times the largest saturation magnetization (FeCo, 1.95e6 A/m);
#: - ``B`` 1e4 T: above mu0*(H + M) for the H and M bounds (1382 T), so any pair of
#:   admitted H and M has an admitted B;
#: - ``strain`` 100: ten times the strain at break of the most extensible elastomers
#:   (about 10, the matrix of magnetoactive elastomers; magnetostriction is at most about
#:   2e-3, magnetic shape-memory strain about 0.1);
#: - ``y`` 1e3 m: a kilometre of tip travel (actuators move micrometres to centimetres);
#: - ``I`` 1e6 A: ten times the current of a pulsed-magnet coil;
#: - ``T`` 1e5 K: above any laboratory plasma, let alone a magnetic material (the
#:   highest Curie temperature is 1400 K).
MAX_MAGNITUDE: dict[str, float] = {
    "t": 1e9,
    "H": 1e9,
    "M": 1e8,
    "B": 1e4,
    "strain": 100.0,
    "y": 1e3,
    "I": 1e6,
    "T": 1e5,
}

MAX_FLUX_DENSITY = 3.0
"""Largest ``|B|`` a data file may hold [T]: above the saturation flux density of every
magnetic material (FeCo, the largest, 2.4 T) with a margin for the applied field's own
mu0*H; 1.5 T in mT is 1500, in gauss 15000 (:func:`check_physics`)."""

MAX_MAGNETIZATION = 3.0e6
"""Largest ``|M|`` a data file may hold [A/m]: 1.5 times the largest saturation
magnetization (FeCo, 1.95e6 A/m); the generators of :mod:`hystctl.diagnosis` draw
materials up to 3e6 A/m (:func:`check_physics`)."""

MAX_SUSCEPTIBILITY = 1.0e6
"""Largest secant susceptibility ``(max M - min M) / (max H - min H)`` of a data file
[-]: the largest relative permeabilities, of supermalloy and annealed metallic glasses,
are about 1e6, and a secant slope across a loop is below the largest differential one.
The soft ferrite and steel of ``shared/data/measured`` reach 2e4, the generated sets of
:mod:`hystctl.diagnosis` 1.3e5; the same loops with H in kA/m 3e6 to 2e7
(:func:`check_physics`)."""

QUOTE_LIMIT = 24
"""Longest piece of a file's text (a header cell, a cell, a metadata value) an error
message quotes [characters]; longer text is shortened (see :func:`_quote`)."""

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


def _quote(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` quoted for an error message: at most ``limit`` characters of it (then
    ``...``), through :func:`~hystctl.errors.value_repr` (control characters escaped)."""
    return value_repr(text if len(text) <= limit else text[:limit] + "...")


#: The characters :meth:`str.splitlines` ends a line at (``\r\n`` counts once).
_LINE_BREAKS = ("\n", "\r", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028",
                "\u2029")


def line_count(text: str) -> int:
    """The number of lines :meth:`str.splitlines` would give for ``text``, counted without
    splitting (a few passes of :meth:`str.count`, no list of lines)."""
    if not text:
        return 0
    breaks = sum(text.count(c) for c in _LINE_BREAKS) - text.count("\r\n")
    return breaks + (0 if text.endswith(_LINE_BREAKS) else 1)


def _check_size(text: str, source: str) -> None:
    """Refuse a text over :data:`MAX_DATA_ROWS` lines, before it is split into rows."""
    lines = line_count(text)
    if lines > MAX_DATA_ROWS:
        raise _fail(source, None, f"{lines} lines, over the {MAX_DATA_ROWS}-line bound for a "
                    "data file; split the record into several files or decimate it")


def _column_symbol(name: str, path: str | Path, line: int, index: int = 1,
                   count: int = 2) -> str:
    """The column symbol of header cell ``index`` (1-based, of ``count``), checking any
    unit suffix (see module doc).  A rejected cell is quoted shortened; the only cell of
    a one-cell header is not quoted at all (it is the whole line)."""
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
            f"column {_quote(name)} has unit suffix {_quote(unit, 12)}, but the format is SI "
            f"only: convert the column to {si} and name it '{sym}'",
        )
    what = (f"unknown column {_quote(name)}" if count > 1 else
            f"the header's only cell ({len(name)} characters, no comma) is not a column name")
    raise _fail(
        path, line,
        f"{what}; valid columns are {', '.join(COLUMNS)}, comma-separated (SI "
        "units, see docs/data-format.md)",
    )


def _number(cell: str, sym: str, source: str, line: int) -> float:
    """A cell as a finite float: plain decimal notation only (no ``1_000``, no hex, no
    non-ASCII digits, all of which Python's ``float`` accepts)."""
    if not _DECIMAL.fullmatch(cell):
        if _NONFINITE.fullmatch(cell):
            raise _fail(source, line, f"column '{sym}' is {_quote(cell)} (NaN or inf); "
                        "give a finite number or remove the row")
        raise _fail(source, line, f"column '{sym}' is not a number ({_quote(cell)}); "
                    "fix or remove the row (plain decimals such as -1.5e3)")
    value = float(cell)
    if not math.isfinite(value):
        raise _fail(source, line, f"column '{sym}' = {_quote(cell)} overflows a float "
                    "(inf); give a finite number in SI units")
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

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from hystctl import read_experiment
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "ramp.csv"
    >>> lines = ["# hystctl-data: 1", "# material: ferrite", "t,H,M"]
    >>> lines += [f"{k / 10},{20.0 * k},{5e3 * k}" for k in range(12)]  # t [s], H, M [A/m]
    >>> _ = path.write_text("\\n".join(lines) + "\\n")
    >>> ramp = read_experiment(path)
    >>> ramp.name, ramp.material, len(ramp), float(ramp.magnetization[-1])
    ('ramp', 'ferrite', 12, 55000.0)
    """
    path = Path(path)
    limit = min(MAX_DATA_BYTES, file_limit())
    size = _size(path)
    if size > MAX_DATA_BYTES:
        raise _fail(path, None, f"{size} bytes, over the {MAX_DATA_BYTES}-byte bound for a "
                    "data file; split the record into several files or decimate it")
    text = read_text_file(path, "data file", DataFormatError, limit)
    if len(text) > limit:  # grew past the bound between the size check and the read
        raise _fail(path, None, f"over the {limit}-byte bound for a data file; split the "
                    "record into several files or decimate it")
    return parse_experiment(text, source=str(path), name=path.stem)


def _size(path: Path) -> int:
    """The size of ``path`` in bytes, 0 where it cannot be read (the read then says why)."""
    try:
        return os.stat(path).st_size
    except OSError:
        return 0


def parse_experiment(text: str, source: str = "<data>", name: str = "data") -> Experiment:
    """Parse the text of a data file (see :func:`read_experiment`)."""
    if not text.strip():
        raise _fail(source, 1, "file is empty; expected '# key: value' metadata, a header "
                    "row and at least 10 data rows")
    _check_size(text, source)
    lines = text.splitlines()
    metadata, header_line = _metadata(lines, source)
    _check_separator(lines[header_line - 1], source, header_line)
    header = [c.strip() for c in next(csv.reader([lines[header_line - 1]]))]
    symbols = _header_symbols(header, source, header_line)
    rows, row_lines = _rows(lines, header_line, symbols, source)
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
        raise _fail(source, vline, f"unsupported format version {_quote(version, 12)} "
                    f"(hystctl-data); this hystctl reads version {FORMAT_VERSION}")
    if header_line is None:
        raise _fail(source, len(lines), "no header row; add a header such as 't,H,M,strain'")
    return metadata, header_line


_SEPARATORS = {"\t": "tab", ";": "semicolon", "|": "vertical-bar"}


def _separator(raw: str) -> str | None:
    """The name of the separator of a header row ``raw`` that is not comma-separated
    (tab, semicolon, vertical bar or spaces), or None."""
    if "," in raw:
        return None
    for sep, name in _SEPARATORS.items():
        if len([c for c in raw.split(sep) if c.strip()]) > 1:
            return name
    tokens = raw.split()
    return "space" if len(tokens) > 1 and all(t in COLUMNS for t in tokens) else None


def _check_separator(raw: str, source: str, line: int) -> None:
    """Refuse a header that is not comma-separated, naming its separator."""
    name = _separator(raw)
    if name is not None:
        raise _fail(source, line, f"the header is {name}-separated; this format uses commas: "
                    "save the file as comma-separated values (e.g. 't,H,M,strain')")


def _header_symbols(header: list[str], source: str, header_line: int) -> list[str]:
    """The column symbols of the header row; H and M (or B) are required, none twice."""
    symbols: list[str] = []
    for index, cell in enumerate(header, start=1):
        sym = _column_symbol(cell, source, header_line, index, len(header))
        if sym in symbols:
            raise _fail(source, header_line, f"column '{sym}' appears twice; keep one")
        symbols.append(sym)
    if "H" not in symbols:
        raise _fail(source, header_line, "missing required column 'H' (applied field [A/m]); "
                    f"the header has {', '.join(symbols)}")
    if "M" not in symbols and "B" not in symbols:
        raise _fail(source, header_line, "missing column 'M' (magnetization [A/m]) or 'B' "
                    "(flux density [T]); the format needs one of them")
    return symbols


def _rows(lines: list[str], header_line: int, symbols: list[str],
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
            hint = next((f" (the row is {name}-separated; this format uses commas)"
                         for sep, name in _SEPARATORS.items() if len(cells) == 1 and sep in raw),
                        "")
            raise _fail(source, number, f"row has {len(cells)} cells but the header (line "
                        f"{header_line}) has {ncol}{hint}; fix or remove the row")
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
    """Every cell within :data:`MAX_MAGNITUDE`; time strictly increasing; the applied
    field not constant."""
    _check_magnitudes(columns, row_lines, source)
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
    check_physics(columns, row_lines, source, header_line)


def check_physics(columns: dict[str, np.ndarray], row_lines: list[int], source: str,
                  header_line: int) -> None:
    """Refuse magnitudes no magnetic material reaches: a column in the wrong unit.

    Parameters
    ----------
    columns : dict of str to ndarray
        The file's columns by symbol (``H`` and ``M`` or ``B``), in the header's units.
    row_lines : list of int
        The line number of each row, for the message.
    source : str
        The file, for the message.
    header_line : int
        The header's line number (a rule on a whole column names it).

    Raises
    ------
    DataFormatError
        One line naming the file and line, the column, its likely unit and the
        conversion: ``|B|`` over :data:`MAX_FLUX_DENSITY`, ``|M|`` over
        :data:`MAX_MAGNETIZATION`, or a secant susceptibility over
        :data:`MAX_SUSCEPTIBILITY` (H likely in kA/m).

    Examples
    --------
    >>> import numpy as np
    >>> H = np.linspace(-80.0, 80.0, 12)  # ferrite loop, field in A/m
    >>> check_physics({"H": H, "B": 4e-3 * H}, list(range(2, 14)), "f.csv", 1)
    >>> check_physics({"H": H, "B": 4.0 * H}, list(range(2, 14)), "f.csv", 1)
    ... # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    hystctl.errors.DataFormatError: f.csv:2: column 'B' reaches |B| = 320 T, ...like mT...
    """
    if "B" in columns:
        _check_flux_density(columns["B"], row_lines, source)
    if "M" in columns:
        _check_magnetization(columns["M"], row_lines, source)
    field = columns["H"]
    magnetization = columns["M"] if "M" in columns else columns["B"] / MU0 - field
    span_h, span_m = float(np.ptp(field)), float(np.ptp(magnetization))
    chi = span_m / span_h
    if chi > MAX_SUSCEPTIBILITY:
        raise _fail(source, header_line,
                    f"column 'H' spans only {span_h:.4g} A/m while M changes by {span_m:.4g} "
                    f"A/m: a susceptibility of {chi:.3g}, above the {MAX_SUSCEPTIBILITY:g} "
                    "of the softest materials; H looks like kA/m (or Oe, or mu0*H in mT), "
                    "not A/m: convert H to A/m (kA/m: multiply by 1000)")


def _first_beyond(values: np.ndarray, bound: float) -> tuple[int, float]:
    """The index of the first value beyond ``bound`` in magnitude (-1 if none), and the
    largest magnitude."""
    beyond = np.flatnonzero(np.abs(values) > bound)
    return (int(beyond[0]) if beyond.size else -1), float(np.max(np.abs(values)))


def _check_flux_density(flux: np.ndarray, row_lines: list[int], source: str) -> None:
    k, largest = _first_beyond(flux, MAX_FLUX_DENSITY)
    if k < 0:
        return
    unit, factor = ("mT", 1e3) if largest <= 1e3 * MAX_FLUX_DENSITY else ("gauss (G)", 1e4)
    raise _fail(source, row_lines[k],
                f"column 'B' reaches |B| = {largest:.4g} T, beyond the {MAX_FLUX_DENSITY:g} T "
                f"of any magnetic material (FeCo saturates at 2.4 T); B looks like {unit}: "
                f"convert it to T (divide by {factor:g})")


def _check_magnetization(magnetization: np.ndarray, row_lines: list[int],
                         source: str) -> None:
    k, largest = _first_beyond(magnetization, MAX_MAGNETIZATION)
    if k < 0:
        return
    # below MAX_MAGNITUDE["M"] = 1e8 A/m, so the likely error is a factor of 1000
    raise _fail(source, row_lines[k],
                f"column 'M' reaches |M| = {largest:.4g} A/m, beyond the "
                f"{MAX_MAGNETIZATION:g} A/m of any material (FeCo saturates at 1.95e6 A/m); "
                "M looks 1000 times too large (a column in mA/m, or computed from B in mT): "
                "convert it to A/m (divide by 1000)")


def _check_magnitudes(columns: dict[str, np.ndarray], row_lines: list[int],
                      source: str) -> None:
    """Refuse the first cell (in file order) beyond its column's :data:`MAX_MAGNITUDE`."""
    first: tuple[int, str] | None = None
    for sym, values in columns.items():
        bad = np.flatnonzero(np.abs(values) > MAX_MAGNITUDE[sym])
        if bad.size and (first is None or int(bad[0]) < first[0]):
            first = (int(bad[0]), sym)
    if first is None:
        return
    k, sym = first
    unit = COLUMNS[sym][0]
    shown = "" if unit == "1" else f" {unit}"
    si = "a ratio, not percent" if unit == "1" else unit
    raise _fail(source, row_lines[k], f"column '{sym}' = {float(columns[sym][k]):.6g}{shown} "
                f"is beyond the physical bound |{sym}| <= {MAX_MAGNITUDE[sym]:g}{shown}; "
                f"give the value in SI units ({si}) or remove the row")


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
                f"experiment {_quote(experiment.name)}: {attr} has shape {arr.shape}, "
                f"expected ({n},)"
            )
        if not np.all(np.isfinite(arr)):
            raise DataFormatError(
                f"experiment {_quote(experiment.name)}: {attr} holds NaN or inf; cannot write it"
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
