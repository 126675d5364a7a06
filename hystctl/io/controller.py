"""HDF5 group ``controller``: datasets A, B, C, D and attributes kind, gamma.

The controller's input is the tracking error e [m] and its output the plant
input u [A/m] (the magnetization command of (21)).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hystctl.control.controller import Controller
from hystctl.errors import DataFormatError, HystctlError, value_repr
from hystctl.io.hdf5 import (
    ATTRS,
    MAX_READ_ITEMS,
    checked_attrs,
    checked_value,
    hard_items,
    open_hdf5,
)

GROUP = "controller"


def controller_tree(controller: Controller) -> dict[str, Any]:
    """The ``controller`` group as a tree for :func:`hystctl.io.hdf5.write_result`."""
    return {
        ATTRS: {
            "kind": controller.kind,
            "gamma": float(controller.gamma),
            "input": "tracking error e = r - y [m]",
            "output": "plant input u = magnetization M [A/m]",
            "n_states": controller.n_states,
        },
        "A": np.asarray(controller.A),
        "B": np.asarray(controller.B),
        "C": np.asarray(controller.C),
        "D": np.asarray(controller.D),
    }


def write_controller(group: h5py.Group, controller: Controller) -> None:
    """Write ``controller`` into an open h5py group (datasets A, B, C, D; attrs)."""
    tree = controller_tree(controller)
    for key, value in tree[ATTRS].items():
        group.attrs[key] = value
    for name in ("A", "B", "C", "D"):
        group.create_dataset(name, data=tree[name])


def _matrix(items: dict[str, Any], name: str) -> np.ndarray:
    """Dataset ``name`` of the controller group as a real float matrix (<= 2-D)."""
    if name not in items or not isinstance(items[name], h5py.Dataset):
        raise DataFormatError(f"group '{GROUP}' lacks dataset '{name}'")
    ds = items[name]
    if ds.dtype.kind not in "fiu" or ds.ndim > 2:
        raise DataFormatError(f"controller matrix {name} must be a real number array of at "
                              f"most 2 dimensions, got {ds.dtype} of shape {ds.shape}")
    arr = np.asarray(checked_value(ds), dtype=float)
    return arr.reshape(arr.shape + (1,) * (2 - arr.ndim)) if arr.ndim < 2 else arr


def read_controller(path: str | Path, n_inputs: int = 1, n_outputs: int = 1) -> Controller:
    """Read the ``controller`` group of an HDF5 result into a :class:`Controller`.

    Parameters
    ----------
    path : path
        HDF5 file written by ``hystctl synth``.
    n_inputs, n_outputs : int
        Expected sizes (1 and 1: e [m] in, u [A/m] out); a mismatch raises.

    Raises
    ------
    DataFormatError
        One line naming the file and what is missing or mis-sized.
    """
    path = Path(path)
    with open_hdf5(path, "give a result written by 'hystctl synth'") as f:
        g = dict(hard_items(f)).get(GROUP)
        if not isinstance(g, h5py.Group):
            raise DataFormatError(f"no group '{GROUP}'; give a result written by 'hystctl synth'")
        names = dict(hard_items(g))
        mats = {name: _matrix(names, name) for name in ("A", "B", "C", "D")}
        attrs = checked_attrs(g, [MAX_READ_ITEMS])
        for attr in ("kind", "gamma"):
            if attr not in attrs:
                raise DataFormatError(f"group '{GROUP}' lacks attribute '{attr}'")
        kind, gamma = attrs["kind"], attrs["gamma"]
    if not isinstance(kind, str):
        raise DataFormatError(f"{path}: controller attribute 'kind' is not a string "
                              f"({value_repr(kind)}); use h2 or hinf")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) \
            or not math.isfinite(gamma):
        raise DataFormatError(f"{path}: controller attribute 'gamma' must be a finite real "
                              f"number, got {value_repr(gamma)}")
    A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
        raise DataFormatError(
            f"{path}: controller matrices are inconsistent (A {A.shape}, B {B.shape}, "
            f"C {C.shape}); rewrite the file with 'hystctl synth'"
        )
    if B.shape[1] != n_inputs or C.shape[0] != n_outputs or D.shape != (n_outputs, n_inputs):
        raise DataFormatError(
            f"{path}: controller has {B.shape[1]} input(s) and {C.shape[0]} output(s) "
            f"(D {D.shape}); expected {n_inputs} input (e [m]) and {n_outputs} output (u [A/m])"
        )
    try:
        return Controller.from_matrices(A=A, B=B, C=C, D=D, kind=kind, gamma=gamma)
    except HystctlError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
