"""HDF5 results: nested data plus the config and provenance, written atomically,
and read back under one reader policy.

Every command writes one file through :func:`write_result`.  The tree is a
nested mapping: mappings become groups, arrays and numbers become datasets,
and the special key ``"@attrs"`` of a mapping holds that group's attributes.
The file is written to a temporary name beside the target and renamed only on
success, so a failed run never leaves a half-written result; the finished
file gets mode 0644 less the umask (``mkstemp`` creates it 0600).

Units and dimensions, for netCDF readers (xarray with ``engine="h5netcdf"``): the key
``"@units"`` of a mapping ({name: unit}) gives each of its datasets a ``units``
attribute, and ``"@scale"`` names the dataset (e.g. ``"t"``) that becomes an HDF5
dimension scale attached to the first dimension of every dataset of the group of the
same length, so ``xarray.open_dataset(path, group="series", engine="h5netcdf")`` finds
``t`` as the dimension and coordinate of the time series.  The reader never follows
the scale's bookkeeping attributes (:data:`DIMENSION_SCALE_ATTRS`).

HDF5 reads ``/`` in a name as a path separator, so a key such as ``"C/eta"``
would become a group ``C`` holding ``eta``.  :func:`hdf5_name` writes it as
``C_over_eta`` and keeps the original key in the item's ``ORIGINAL_KEY``
attribute; :func:`read_result` restores it.

Reading (:func:`open_hdf5`, :func:`checked_value`, :func:`read_result`): a file is
read only from itself.  External and soft links, external storage, virtual datasets,
object references, plugin filters and oversized items are refused, nesting and item
counts are bounded, and any failure is one ``DataFormatError`` line naming the file.
"""

from __future__ import annotations

import datetime as _dt
import json
import platform
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hystctl import __version__
from hystctl.errors import DataFormatError, HystctlError, value_repr
from hystctl.io.config import config_hash, to_mapping
from hystctl.io.files import atomic_path, check_input_file
from hystctl.io.limits import file_limit
from hystctl.runtime import numerics_provenance

ATTRS = "@attrs"

UNITS = "@units"
"""Key of a tree mapping: {dataset name: unit}, each written as the dataset's ``units``
attribute."""

SCALE = "@scale"
"""Key of a tree mapping: the name of its dataset that is the group's dimension scale."""

DIMENSION_SCALE_ATTRS = frozenset({"DIMENSION_LIST", "REFERENCE_LIST"})
"""The attributes HDF5 dimension scales keep (object references between a scale and
the datasets it labels): written by h5py, skipped unread by :func:`checked_attrs`."""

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
    """Write ``tree`` with ``/config`` (JSON) and provenance attributes, atomically.

    The file is built in memory (HDF5's core driver) and its bytes written in one
    plain write: a full disk or a file-size limit is then an ``OSError`` of that write
    (one line naming ``path``), never a half-closed HDF5 file whose library state
    crashes the process at exit.
    """
    path = Path(path)
    name = f"hystctl-{id(tree)}.h5"
    with h5py.File(name, "w", driver="core", backing_store=False) as f:
        for key, value in provenance(config, seed, command).items():
            f.attrs[key] = value
        f.create_dataset("config", data=json.dumps(to_mapping(config), sort_keys=True))
        _write_group(f, tree)
        f.flush()
        image = f.id.get_file_image()
    with atomic_path(path) as tmp:
        tmp.write_bytes(image)
    return path


def _write_group(group: h5py.Group, tree: dict[str, Any]) -> None:
    names: dict[str, str] = {}
    for key, value in tree.items():
        if key == ATTRS:
            for ak, av in value.items():
                group.attrs[ak] = _attr_value(av)
            continue
        if key in (UNITS, SCALE):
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
    for key, unit in tree.get(UNITS, {}).items():
        if hdf5_name(key) in group:
            group[hdf5_name(key)].attrs["units"] = str(unit)
    if tree.get(SCALE) is not None:
        _attach_scale(group, hdf5_name(tree[SCALE]))


def _attach_scale(group: h5py.Group, name: str) -> None:
    """Make dataset ``name`` the dimension scale of ``group``: attached to dimension 0 of
    every other dataset whose first dimension has its length."""
    scale = group[name]
    scale.make_scale(name)
    for item in group.values():
        if (isinstance(item, h5py.Dataset) and item.name != scale.name and item.ndim >= 1
                and item.shape[0] == scale.shape[0]):
            item.dims[0].attach_scale(scale)


def _attr_value(value: Any) -> Any:
    if value is None:
        return "null"
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(to_mapping(value), default=str)
    return value


# --- read side: one policy for every HDF5 file hystctl reads ----------------------
#: Deepest group nesting read [levels] (results nest 4 deep; deeper means a link cycle).
MAX_READ_DEPTH = 32

#: Most groups, datasets and attributes read from one file [-].
MAX_READ_ITEMS = 200_000

#: HDF5 filters that are built in (deflate, shuffle, fletcher32, szip, n-bit,
#: scale-offset) or registered by h5py (lzf): no plugin is ever loaded to read a file.
SAFE_FILTERS = frozenset({1, 2, 3, 4, 5, 6, 32000})

_HINT = "give a file written by hystctl"


@contextmanager
def open_hdf5(path: str | Path, hint: str = _HINT) -> Iterator[h5py.File]:
    """Open a user-named HDF5 file for reading under the reader policy.

    The file must be a regular file under :func:`hystctl.io.limits.file_limit`.  Any
    failure while the block reads it -- a damaged file, a refused item (see
    :func:`checked_value`), an undecodable string -- becomes one
    :class:`~hystctl.errors.DataFormatError` line naming the file and ``hint``.
    """
    path = Path(path)
    check_input_file(path, "HDF5 file", DataFormatError, file_limit(), hint)
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError, RuntimeError) as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 file "
                              f"({value_repr(str(exc))}); {hint}") from None
    try:
        with f:
            check_version(f.attrs.get("hystctl_version"), required=False)
            check_decoded_size(f, file_limit())
            yield f
    except HystctlError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
    except (OSError, KeyError, RuntimeError, ValueError, TypeError, AttributeError,
            IndexError, OverflowError, RecursionError) as exc:
        raise DataFormatError(f"{path}: damaged or unexpected HDF5 content "
                              f"({type(exc).__name__}: {value_repr(str(exc))}); {hint}") from None


def check_version(version: Any, required: bool = True) -> None:
    """Refuse a file written by a newer hystctl (its layout may be one this version does
    not know), or one whose ``hystctl_version`` does not read (absent: only if
    ``required``)."""
    if version is None and not required:
        return
    if isinstance(version, bytes):
        version = version.decode("utf-8", "replace")
    try:
        written = tuple(int(x) for x in str(version).split(".")[:3])
    except ValueError:
        raise DataFormatError("no readable 'hystctl_version' attribute; give a result "
                              "written by hystctl") from None
    running = tuple(int(x) for x in __version__.split(".")[:3])
    if written > running:
        raise DataFormatError(f"written by hystctl {value_repr(str(version))}, newer than "
                              f"this {__version__}; upgrade hystctl to read it")


def _object_bytes(obj: h5py.HLObject) -> float:
    """What reading ``obj`` and its attributes costs in memory once decoded [bytes]: a
    dataset's elements times their size (compressed or not; a variable-length string
    at least its stored bytes), plus each attribute's stored size."""
    total = 0.0
    if isinstance(obj, h5py.Dataset):
        total += float(obj.size) * obj.dtype.itemsize
        if obj.dtype.kind == "O":
            total += float(obj.id.get_storage_size())
    for name in obj.attrs:
        total += float(obj.attrs.get_id(name).get_storage_size())
    return total


def check_decoded_size(f: h5py.File, limit: int) -> float:
    """Refuse file ``f`` before any dataset is read if what a read would decode, summed
    over every group, dataset and attribute, is over ``limit`` [bytes]: a small file of
    unwritten, compressed datasets can decode to gigabytes.  Returns the sum [bytes]."""
    total = [_object_bytes(f), 0]

    def add(name: str, obj: h5py.HLObject) -> bool | None:
        total[1] += 1
        if total[1] > MAX_READ_ITEMS:
            raise DataFormatError(f"more than {MAX_READ_ITEMS} items; not a hystctl result")
        total[0] += _object_bytes(obj)
        return True if total[0] > limit else None  # stop: already over

    f.visititems(add)
    if total[0] > limit:
        raise DataFormatError(f"its datasets decode to more than the {limit / 2**20:.0f} MiB "
                              f"input limit (at least {total[0] / 2**20:.0f} MiB, compressed "
                              "or not); give a smaller file (or raise HYSTCTL_MAX_MEMORY)")
    return total[0]


def _check_dtype(dtype: np.dtype, where: str) -> None:
    if h5py.check_dtype(ref=dtype) is not None:
        raise DataFormatError(f"{where}: holds object references, which are not read")
    if dtype.names is not None or dtype.kind == "V":
        raise DataFormatError(f"{where}: compound or opaque data type {dtype}, which is not "
                              "read")
    if dtype.kind == "O" and h5py.check_string_dtype(dtype) is None:
        raise DataFormatError(f"{where}: variable-length non-string data, which is not read")


def checked_value(item: h5py.Dataset) -> Any:
    """The value of dataset ``item`` after the reader policy's checks.

    Refused: virtual datasets, external storage (the data would come from another
    file), filters that need a plugin, object references, compound, opaque and
    non-string variable-length types, and a size over the input-file limit.
    """
    where = f"dataset {item.name!r}"
    if item.is_virtual:
        raise DataFormatError(f"{where}: is a virtual dataset (data in other files)")
    if item.external:
        raise DataFormatError(f"{where}: uses external storage (data in another file)")
    plist = item.id.get_create_plist()
    for k in range(plist.get_nfilters()):
        code = plist.get_filter(k)[0]
        if code not in SAFE_FILTERS:
            raise DataFormatError(f"{where}: compressed with HDF5 filter {code}, which needs "
                                  "a plugin")
    _check_dtype(item.dtype, where)
    if float(item.size) * item.dtype.itemsize > file_limit():
        raise DataFormatError(f"{where}: shape {item.shape} is over the input size limit")
    return _decode(item[()])


def checked_attrs(obj: h5py.HLObject, budget: list[int]) -> dict[str, Any]:
    """The attributes of ``obj``, decoded, refusing references and non-string objects
    (the dimension-scale attributes :data:`DIMENSION_SCALE_ATTRS` are skipped, never
    decoded); each counts against ``budget[0]`` (items left to read)."""
    out = {}
    for name in obj.attrs:
        if name in DIMENSION_SCALE_ATTRS:
            continue  # references between a scale and its datasets: never followed
        budget[0] -= 1
        aid = obj.attrs.get_id(name)
        where = f"attribute {name!r} of {obj.name!r}"
        _check_dtype(aid.dtype, where)
        if float(aid.get_storage_size()) > file_limit():
            raise DataFormatError(f"{where}: over the input size limit")
        out[_decode(name)] = _decode(obj.attrs[name])
    return out


def hard_items(group: h5py.Group) -> Iterator[tuple[str, h5py.HLObject]]:
    """(name, item) of each link of ``group``; external, soft and user links refused."""
    for name in group:
        link = group.get(name, getlink=True)
        if not isinstance(link, h5py.HardLink):
            kind = "an external link" if isinstance(link, h5py.ExternalLink) else "a soft link"
            raise DataFormatError(f"{group.name.rstrip('/')}/{name} is {kind}, which is not "
                                  "followed")
        yield name, group[name]


def read_result(path: str | Path) -> dict[str, Any]:
    """Read a result written by :func:`write_result` back into a nested mapping.

    Root attributes (provenance) are under ``"@attrs"``; ``"config"`` is decoded
    from JSON.  The file is read under the reader policy (:func:`open_hdf5`): no
    link, storage or reference reaches outside it.
    """
    with open_hdf5(path) as f:
        tree = _read_group(f, 0, [MAX_READ_ITEMS])
        if "config" in tree and isinstance(tree["config"], str):
            tree["config"] = json.loads(tree["config"])
    return tree


def stored_list(value: Any) -> list[str]:
    """An attribute written from a list (JSON text, :func:`_attr_value`) as a list of
    strings; a plain string is a list of one; anything else (absent) an empty list."""
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            return [value]
    return [str(v) for v in value] if isinstance(value, (list, tuple)) else []


def read_attrs(path: str | Path, groups: tuple[str, ...] = ()) -> dict[str, Any]:
    """The root attributes (provenance) of a result, under the reader policy of
    :func:`open_hdf5`, without reading any dataset; with ``groups``, also those groups'
    attributes, in the shape :func:`read_result` gives (``tree[ATTRS]``,
    ``tree[group][ATTRS]``; a group the file lacks is left out)."""
    budget = [MAX_READ_ITEMS]
    with open_hdf5(path) as f:
        tree: dict[str, Any] = {ATTRS: {k: v for k, v in checked_attrs(f, budget).items()
                                        if k != ORIGINAL_KEY}}
        for name in groups:
            link = f.get(name, getlink=True)
            if isinstance(link, h5py.HardLink) and isinstance(f[name], h5py.Group):
                tree[name] = {ATTRS: checked_attrs(f[name], budget)}
    return tree


def _read_group(group: h5py.Group, depth: int, budget: list[int]) -> dict[str, Any]:
    if depth > MAX_READ_DEPTH:
        raise DataFormatError(f"group {group.name!r}: nested deeper than {MAX_READ_DEPTH} "
                              "levels (a link cycle?)")
    out: dict[str, Any] = {}
    attrs = {k: v for k, v in checked_attrs(group, budget).items() if k != ORIGINAL_KEY}
    if attrs:
        out[ATTRS] = attrs
    for name, item in hard_items(group):
        budget[0] -= 1
        if budget[0] < 0:
            raise DataFormatError(f"more than {MAX_READ_ITEMS} items; not a hystctl result")
        original = checked_attrs(item, budget).get(ORIGINAL_KEY, name)
        key = original if isinstance(original, str) else str(name)
        if isinstance(item, h5py.Group):
            out[key] = _read_group(item, depth + 1, budget)
        elif isinstance(item, h5py.Dataset):
            out[key] = checked_value(item)
        else:
            raise DataFormatError(f"{item.name!r}: a named data type, not a dataset")
    return out


def _decode(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.generic):
        return value.item()
    return value
