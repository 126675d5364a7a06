"""HDF5 results: nested data plus the config and provenance, written atomically.

Every command writes one file through :func:`write_result`.  The tree is a
nested mapping: mappings become groups, arrays and numbers become datasets,
and the special key ``"@attrs"`` of a mapping holds that group's attributes.
The file is written to a temporary name beside the target and renamed only on
success, so a failed run never leaves a half-written result; the finished
file gets mode 0644 less the umask (``mkstemp`` creates it 0600).

HDF5 reads ``/`` in a name as a path separator, so a key such as ``"C/eta"``
would become a group ``C`` holding ``eta``.  :func:`hdf5_name` writes it as
``C_over_eta`` and keeps the original key in the item's ``ORIGINAL_KEY``
attribute; :func:`read_result` restores it.
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hystctl import __version__
from hystctl.io.config import config_hash, to_mapping
from hystctl.io.files import atomic_path
from hystctl.runtime import numerics_provenance

ATTRS = "@attrs"

ORIGINAL_KEY = "hystctl_original_key"
"""Attribute holding a key that :func:`hdf5_name` had to change [-]."""


def hdf5_name(key: str) -> str:
    """``key`` as an HDF5 link name: ``/`` -> ``_over_`` (``"C/eta"`` -> ``"C_over_eta"``).

    A name of only dots (``"."``, ``".."``) is prefixed with ``_``.
    """
    key = str(key)
    name = key.replace("/", "_over_")
    if name and set(name) == {"."}:
        name = "_" + name
    return name or "_"


def provenance(config: Any, seed: int | None, command: str) -> dict[str, Any]:
    """Provenance attributes: package version, config hash, seed, command, time, and
    the arithmetic it ran on (threads, BLAS, numpy / scipy; :mod:`hystctl.runtime`)."""
    return {**numerics_provenance(),
        "hystctl_version": __version__,
        "config_hash": config_hash(config),
        "seed": -1 if seed is None else int(seed),
        "command": command,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "python": platform.python_version(),
    }


def write_result(
    path: str | Path,
    tree: dict[str, Any],
    config: Any,
    seed: int | None,
    command: str,
) -> Path:
    """Write ``tree`` with ``/config`` (JSON) and provenance attributes, atomically."""
    path = Path(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        for key, value in provenance(config, seed, command).items():
            f.attrs[key] = value
        f.create_dataset("config", data=json.dumps(to_mapping(config), sort_keys=True))
        _write_group(f, tree)
    return path


def _write_group(group: h5py.Group, tree: dict[str, Any]) -> None:
    names: dict[str, str] = {}
    for key, value in tree.items():
        if key == ATTRS:
            for ak, av in value.items():
                group.attrs[ak] = _attr_value(av)
            continue
        name = hdf5_name(key)
        if name in names:
            raise ValueError(
                f"HDF5 group {group.name!r}: keys {names[name]!r} and {key!r} both map to "
                f"the name {name!r}; rename one"
            )
        names[name] = str(key)
        if isinstance(value, dict):
            item = group.require_group(name)
            _write_group(item, value)
        elif value is None:
            continue
        elif isinstance(value, str):
            item = group.create_dataset(name, data=value)
        else:
            arr = np.asarray(value)
            if arr.dtype.kind in "OU":
                item = group.create_dataset(name, data=json.dumps(to_mapping(value), default=str))
            else:
                item = group.create_dataset(name, data=arr)
        if name != key:
            item.attrs[ORIGINAL_KEY] = str(key)


def _attr_value(value: Any) -> Any:
    if value is None:
        return "null"
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(to_mapping(value), default=str)
    return value


def read_result(path: str | Path) -> dict[str, Any]:
    """Read a result written by :func:`write_result` back into a nested mapping.

    Root attributes (provenance) are under ``"@attrs"``; ``"config"`` is decoded
    from JSON.
    """
    with h5py.File(path, "r") as f:
        tree = _read_group(f)
    if "config" in tree and isinstance(tree["config"], str):
        tree["config"] = json.loads(tree["config"])
    return tree


def _read_group(group: h5py.Group) -> dict[str, Any]:
    out: dict[str, Any] = {}
    attrs = {k: _decode(v) for k, v in group.attrs.items() if k != ORIGINAL_KEY}
    if attrs:
        out[ATTRS] = attrs
    for name, item in group.items():
        key = _decode(item.attrs.get(ORIGINAL_KEY, name))
        if isinstance(item, h5py.Group):
            out[key] = _read_group(item)
        else:
            out[key] = _decode(item[()])
    return out


def _decode(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
