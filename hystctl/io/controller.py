"""HDF5 group ``controller``: datasets A, B, C, D and attributes kind, gamma, structure.

A ``2dof`` controller stores its synthesized two-input K (B and D with two columns, the
attribute ``inputs`` = r, y_measured); :meth:`Controller.from_joint` splits it on reading.

A, B, C, D are the feedback part: input the tracking error e [m], output the plant
input u [A/m] (the magnetization command of (21)).  ``structure`` (absent in files
written before it existed: ``1dof``) and ``inputs`` say what the controller reads; a
``feedforward`` controller has the subgroup ``feedforward`` with the coefficients of
(21) its plant inverse uses (:mod:`hystctl.control.feedforward`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from hystctl.control.controller import STRUCTURES, Controller
from hystctl.control.feedforward import PlantInverseFeedforward
from hystctl.control.repetitive import RepetitiveController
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
FEEDFORWARD = "feedforward"
REPETITIVE = "repetitive"


def controller_tree(controller: Controller) -> dict[str, Any]:
    """The ``controller`` group as a tree for :func:`hystctl.io.hdf5.write_result`."""
    A, B, C, D = controller.joint()  # 2dof: the synthesized K on (r, y_measured)
    tree: dict[str, Any] = {
        ATTRS: {
            "kind": controller.kind,
            "gamma": float(controller.gamma),
            "structure": controller.structure,
            "inputs": list(controller.inputs),
            "input": ("reference r [m] and measured position y_measured [m]"
                      if controller.structure == "2dof" else "tracking error e = r - y [m]"),
            "output": "plant input u = magnetization M [A/m]",
            "n_states": controller.n_states,
        },
        "A": np.asarray(A),
        "B": np.asarray(B),
        "C": np.asarray(C),
        "D": np.asarray(D),
    }
    ff = controller.feedforward
    if ff is not None:
        tree[FEEDFORWARD] = {ATTRS: {"kind": "plant-inverse", "gain": ff.gain,
                                     "damping": ff.damping, "stiffness": ff.stiffness,
                                     "preview_samples": ff.preview_samples}}
    rc = controller.repetitive
    if rc is not None:
        data = rc.as_dict()
        tree[REPETITIVE] = {ATTRS: {k: v for k, v in data.items() if np.ndim(v) == 0},
                            **{k: np.asarray(v, dtype=float) for k, v in data.items()
                               if np.ndim(v) == 1}}
    return tree


def write_controller(group: h5py.Group, controller: Controller) -> None:
    """Write ``controller`` into an open h5py group (datasets A, B, C, D; attrs)."""
    tree = controller_tree(controller)
    for key, value in tree[ATTRS].items():
        group.attrs[key] = value
    for name in ("A", "B", "C", "D"):
        group.create_dataset(name, data=tree[name])
    if FEEDFORWARD in tree:
        sub = group.create_group(FEEDFORWARD)
        for key, value in tree[FEEDFORWARD][ATTRS].items():
            sub.attrs[key] = value
    if REPETITIVE in tree:
        sub = group.create_group(REPETITIVE)
        for key, value in tree[REPETITIVE].items():
            if key == ATTRS:
                for name, item in value.items():
                    sub.attrs[name] = item
            else:
                sub.create_dataset(key, data=value)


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

    Returns
    -------
    Controller
        K with its kind, gamma, structure and any feedforward or repetitive part.

    Raises
    ------
    DataFormatError
        One line naming the file and what is missing or mis-sized.

    Examples
    --------
    The controller a synth result holds, as it was synthesized:

    >>> import pathlib, tempfile
    >>> import numpy as np
    >>> from hystctl import SynthConfig, read_controller, run_synth
    >>> from hystctl.results import synth as synth_result
    >>> result = run_synth(SynthConfig(), "h2", "ii")
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "synth-h2-ii.h5"
    >>> K = read_controller(synth_result.write(path, result, SynthConfig()))
    >>> K.kind, bool(np.array_equal(K.system.A, result.synthesis.controller.system.A))
    ('h2', True)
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
        structure = attrs.get("structure", "1dof")
        sub = names.get(FEEDFORWARD)
        ff_attrs = (checked_attrs(sub, [MAX_READ_ITEMS]) if isinstance(sub, h5py.Group)
                    else None)
        repetitive = _repetitive(path, names.get(REPETITIVE))
    _check_attributes(path, kind, gamma, structure)
    feedforward = _feedforward(path, structure, ff_attrs)
    A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
    _check_sizes(path, mats, structure, n_inputs, n_outputs)
    try:
        if structure == "2dof":
            ctrl = Controller.from_joint(A, B, C, D, kind, gamma)
        else:
            ctrl = Controller.from_matrices(A=A, B=B, C=C, D=D, kind=kind, gamma=gamma,
                                            structure=structure, feedforward=feedforward)
    except HystctlError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
    return ctrl if repetitive is None else dataclasses.replace(ctrl, repetitive=repetitive)


def _check_attributes(path: Path, kind: Any, gamma: Any, structure: Any) -> None:
    """A :class:`DataFormatError` unless the controller's ``kind`` is a string, its
    ``gamma`` a finite real number and its ``structure`` one of :data:`STRUCTURES`."""
    if not isinstance(kind, str):
        raise DataFormatError(f"{path}: controller attribute 'kind' is not a string "
                              f"({value_repr(kind)}); use h2 or hinf")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) \
            or not math.isfinite(gamma):
        raise DataFormatError(f"{path}: controller attribute 'gamma' must be a finite real "
                              f"number, got {value_repr(gamma)}")
    if structure not in STRUCTURES:
        raise DataFormatError(f"{path}: controller structure {value_repr(structure)} is "
                              f"unknown; use one of {', '.join(STRUCTURES)}")


def _check_sizes(path: Path, mats: dict[str, np.ndarray], structure: str, n_inputs: int,
                 n_outputs: int) -> None:
    """A :class:`DataFormatError` unless A, B, C, D agree in the state size and have
    ``n_inputs`` inputs (2 for structure 2dof: K reads (r, y_measured)) and ``n_outputs``
    outputs."""
    A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
    n = A.shape[0]
    if A.shape != (n, n) or B.shape[0] != n or C.shape[1] != n:
        raise DataFormatError(
            f"{path}: controller matrices are inconsistent (A {A.shape}, B {B.shape}, "
            f"C {C.shape}); rewrite the file with 'hystctl synth'"
        )
    if structure == "2dof":
        n_inputs = 2  # the synthesized K reads (r, y_measured)
    if B.shape[1] != n_inputs or C.shape[0] != n_outputs or D.shape != (n_outputs, n_inputs):
        what = ("2 inputs (r, y_measured [m])" if structure == "2dof"
                else f"{n_inputs} input (e [m]) for structure {structure}")
        raise DataFormatError(
            f"{path}: controller has {B.shape[1]} input(s) and {C.shape[0]} output(s) "
            f"(D {D.shape}); expected {what} and {n_outputs} output (u [A/m])"
            + ("; a two-input K needs structure 2dof" if B.shape[1] == 2 else ""))


def _repetitive(path: Path, group: Any) -> RepetitiveController | None:
    """The repetitive part of a controller file (its group ``repetitive``), or None."""
    if group is None:
        return None
    if not isinstance(group, h5py.Group):
        raise DataFormatError(f"{path}: '{GROUP}/{REPETITIVE}' is not a group")
    data: dict[str, Any] = dict(checked_attrs(group, [MAX_READ_ITEMS]))
    for name, item in hard_items(group):
        if isinstance(item, h5py.Dataset):
            data[name] = checked_value(item)
    try:
        return RepetitiveController.from_dict(data)
    except (KeyError, TypeError, ValueError) as exc:
        raise DataFormatError(f"{path}: group '{GROUP}/{REPETITIVE}' is not a repetitive "
                              f"part ({type(exc).__name__}: {value_repr(str(exc))}); rewrite "
                              "it with 'hystctl synth'") from None


def _feedforward(path: Path, structure: str, attrs: dict[str, Any] | None
                 ) -> PlantInverseFeedforward | None:
    """The feedforward of a ``feedforward`` controller file (None for ``1dof``)."""
    if structure != "feedforward":
        return None
    if attrs is None:
        raise DataFormatError(f"{path}: a feedforward controller without its group "
                              f"'{GROUP}/{FEEDFORWARD}'; rewrite it with 'hystctl synth "
                              "--structure feedforward'")
    try:
        return PlantInverseFeedforward(*(attrs[k] for k in ("gain", "damping", "stiffness")))
    except KeyError as exc:
        raise DataFormatError(f"{path}: group '{GROUP}/{FEEDFORWARD}' lacks attribute "
                              f"{exc}") from None
    except HystctlError as exc:
        raise DataFormatError(f"{path}: {exc}") from None
