"""The synthesized controller as plain state-space data.

A :class:`Controller` maps the tracking error e = r - y [m] to the plant input
u [A/m] (the magnetization command of the transducer (21)):

.. math:: \\dot x_K = A x_K + B e, \\qquad u = C x_K + D e.

This is what ``hystctl synth`` stores in the HDF5 group ``controller`` and what
the closed-loop simulation reads back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hystctl.errors import SynthesisError

KINDS = ("h2", "hinf")


@dataclass(frozen=True, eq=False)
class Controller:
    """A linear controller K: e [m] -> u [A/m], in physical units.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        State matrix [1/s].
    B : ndarray, shape (n, 1)
        Input matrix [state units per m per s].
    C : ndarray, shape (1, n)
        Output matrix [A/m per state unit].
    D : ndarray, shape (1, 1)
        Feed-through [A/m per m]; zero for the controllers (29) and (32).
    kind : str
        ``"h2"`` (Theorem 1, controller (29)) or ``"hinf"`` (Theorem 2, controller (32)) [-].
    gamma : float
        For ``"hinf"`` the bound gamma with ||T_zw||_inf < gamma; for ``"h2"`` the
        optimal closed-loop H2 norm ||T_zw||_2 [1, weighted signals].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    kind: str
    gamma: float

    def __post_init__(self) -> None:
        mats = {}
        for name in ("A", "B", "C", "D"):
            arr = np.atleast_2d(np.asarray(getattr(self, name), dtype=float))
            if arr.ndim != 2:
                raise SynthesisError(f"controller matrix {name} must be 2-D, got {arr.ndim}-D")
            if not np.all(np.isfinite(arr)):
                raise SynthesisError(f"controller matrix {name} has non-finite entries")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
            mats[name] = arr
        A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
        n = A.shape[0]
        if n == 0:  # a static gain is stored as 0x0, 0x1, 1x0 matrices
            object.__setattr__(self, "A", np.zeros((0, 0)))
            object.__setattr__(self, "B", np.zeros((0, D.shape[1])))
            object.__setattr__(self, "C", np.zeros((D.shape[0], 0)))
        else:
            if A.shape != (n, n):
                raise SynthesisError(f"controller A must be square, got shape {A.shape}")
            if B.shape[0] != n or C.shape[1] != n:
                raise SynthesisError(
                    f"controller B has {B.shape[0]} rows and C {C.shape[1]} columns; "
                    f"expected {n} (the size of A)"
                )
            if D.shape != (C.shape[0], B.shape[1]):
                raise SynthesisError(
                    f"controller D has shape {D.shape}; expected {(C.shape[0], B.shape[1])}"
                )
        if self.kind not in KINDS:
            raise SynthesisError(f"controller kind {self.kind!r}; use one of {', '.join(KINDS)}")
        object.__setattr__(self, "gamma", float(self.gamma))
        if math.isnan(self.gamma):
            raise SynthesisError("controller gamma is NaN")

    @property
    def n_states(self) -> int:
        """Number of controller states [-]."""
        return int(self.A.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of inputs (1: the error e) [-]."""
        return int(self.D.shape[1])

    @property
    def n_outputs(self) -> int:
        """Number of outputs (1: the plant input u) [-]."""
        return int(self.D.shape[0])

    def frequency_response(self, frequency: np.ndarray) -> np.ndarray:
        """Complex gain K(j 2 pi f) [A/m per m], shape (len(f), n_out, n_in).

        Parameters
        ----------
        frequency : ndarray
            Frequencies [Hz].
        """
        f = np.atleast_1d(np.asarray(frequency, dtype=float))
        out = np.empty((f.size, self.n_outputs, self.n_inputs), dtype=complex)
        if not self.n_states:
            out[:] = self.D
            return out
        eye = np.eye(self.n_states)
        for start in range(0, f.size, 256):
            s = 2j * np.pi * f[start:start + 256]
            M = s[:, None, None] * eye - self.A
            X = np.linalg.solve(M, np.broadcast_to(self.B, (s.size,) + self.B.shape))
            out[start:start + 256] = self.C @ X + self.D
        return out

    def is_stable(self) -> bool:
        """True when every eigenvalue of A has a negative real part."""
        return bool(self.n_states == 0 or np.max(np.linalg.eigvals(self.A).real) < 0)
