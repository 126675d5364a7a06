"""One data file of the format (:mod:`hystctl.io.data`): read, parse and validate it into
an :class:`~hystctl.measurements.Experiment`, and write one, so synthetic and measured
data take the same path."""

from __future__ import annotations

import csv
import io
import math
import os
import re
from pathlib import Path

import numpy as np

from hystctl.errors import DataFormatError
from hystctl.io.data.messages import _fail, _quote
from hystctl.io.data.physics import check_physics
from hystctl.io.files import atomic_path, read_text_file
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
