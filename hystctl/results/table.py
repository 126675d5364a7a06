"""The row table that study and sweep results share: one dataset per column.

A list of row dicts is stored as one dataset per column (NaN / "" where a row lacks
it), with the column order and the row count as attributes.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from hystctl.io.hdf5 import ATTRS


def rows_tree(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """A list of row dicts as one dataset per column (NaN / "" where a row lacks it)."""
    columns: list[str] = []
    for row in rows:
        columns.extend(k for k in row if k not in columns)
    out: dict[str, Any] = {ATTRS: {"columns": columns, "rows": len(rows)}}
    for col in columns:
        values = [row.get(col) for row in rows]
        if all(isinstance(v, (bool, int, float)) or v is None for v in values):
            out[col] = np.array([np.nan if v is None else float(v) for v in values])
        else:
            out[col] = np.array(["" if v is None else str(v) for v in values], dtype="S")
    return out


def read_rows(table: dict[str, Any]) -> list[dict[str, Any]]:
    """The row dicts :func:`rows_tree` stored (numbers as float, empty strings left out)."""
    attrs = table.get(ATTRS, {})
    columns = attrs.get("columns", [])
    columns = json.loads(columns) if isinstance(columns, str) else list(columns)
    n = int(attrs.get("rows", 0))
    rows = []
    for i in range(n):
        row: dict[str, Any] = {}
        for col in columns:
            value = np.asarray(table[col])[i]
            if isinstance(value, bytes):
                text = value.decode()
                if text:
                    row[col] = text
            else:
                row[col] = float(value)
        rows.append(row)
    return rows
