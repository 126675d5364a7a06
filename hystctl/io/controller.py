"""HDF5 group ``controller``: datasets A, B, C, D and attributes kind, gamma.

The controller's input is the tracking error e [m] and its output the plant
input u [A/m] (the magnetization command of (21)).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hystctl.control.controller import Controller
from hystctl.errors import DataFormatError, HystctlError
from hystctl.io.hdf5 import ATTRS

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
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise DataFormatError(f"{path}: file not found; run 'hystctl synth' first") from None
    except OSError as exc:
        raise DataFormatError(f"{path}: not a readable HDF5 file ({exc})") from None
    with f:
        if GROUP not in f or not isinstance(f[GROUP], h5py.Group):
            raise DataFormatError(
                f"{path}: no group '{GROUP}'; give a result written by 'hystctl synth'"
            )
        g = f[GROUP]
        mats = {}
        for name in ("A", "B", "C", "D"):
            if name not in g:
                raise DataFormatError(f"{path}: group '{GROUP}' lacks dataset '{name}'")
            arr = np.asarray(g[name][()], dtype=float)
            mats[name] = arr.reshape(arr.shape + (1,) * (2 - arr.ndim)) if arr.ndim < 2 else arr
        for attr in ("kind", "gamma"):
            if attr not in g.attrs:
                raise DataFormatError(f"{path}: group '{GROUP}' lacks attribute '{attr}'")
        kind = g.attrs["kind"]
        kind = kind.decode() if isinstance(kind, bytes) else str(kind)
        gamma = float(g.attrs["gamma"])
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
        return Controller(A=A, B=B, C=C, D=D, kind=kind, gamma=gamma)
    except HystctlError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
