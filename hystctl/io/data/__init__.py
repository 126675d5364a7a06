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

Modules: :mod:`.datafile` (one file: parse, read, write), :mod:`.physics` (the unit
checks), :mod:`.dataset` (files and folders of a data set, ``hystctl fit``'s inputs) and
:mod:`.messages` (the one-line errors); every name of ``__all__`` is importable from
here.
"""


from __future__ import annotations

from hystctl.io.data.datafile import (
    COLUMNS,
    FORMAT_VERSION,
    MAX_DATA_BYTES,
    MAX_DATA_ROWS,
    MAX_MAGNITUDE,
    MIN_ROWS,
    format_experiment,
    line_count,
    parse_experiment,
    read_experiment,
    write_experiment,
)
from hystctl.io.data.dataset import (
    MAX_DATA_FILES,
    MAX_DATASET_BYTES,
    check_one_material,
    data_files,
    fit_inputs,
    read_dataset,
)
from hystctl.io.data.messages import QUOTE_LIMIT
from hystctl.io.data.physics import (
    MAX_FLUX_DENSITY,
    MAX_MAGNETIZATION,
    MAX_SUSCEPTIBILITY,
    check_physics,
)

__all__ = [
    "COLUMNS",
    "FORMAT_VERSION",
    "MAX_DATASET_BYTES",
    "MAX_DATA_BYTES",
    "MAX_DATA_FILES",
    "MAX_DATA_ROWS",
    "MAX_FLUX_DENSITY",
    "MAX_MAGNETIZATION",
    "MAX_MAGNITUDE",
    "MAX_SUSCEPTIBILITY",
    "MIN_ROWS",
    "QUOTE_LIMIT",
    "check_one_material",
    "check_physics",
    "data_files",
    "fit_inputs",
    "format_experiment",
    "line_count",
    "parse_experiment",
    "read_dataset",
    "read_experiment",
    "write_experiment",
]
