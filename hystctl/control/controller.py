"""The synthesized controller: a python-control state-space system and its design data.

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

from hystctl.control.feedforward import PlantInverseFeedforward
from hystctl.control.repetitive import RepetitiveController
from hystctl.control.statespace import StateSpace, freqresp_of, ss
from hystctl.errors import SynthesisError
from hystctl.names import KINDS, STRUCTURES, check_kind

__all__ = ["KINDS", "STRUCTURES", "STRUCTURE_INPUTS", "Controller", "check_kind"]

# KINDS, STRUCTURES (defined in hystctl.names) and the one kind check, re-exported here.

#: What each structure reads, in the order its inputs are stored.
STRUCTURE_INPUTS = {
    "1dof": ("e = r - y_measured [m]",),
    "feedforward": ("e = r - y_measured [m]", "r, read 1.5 control samples ahead [m]"),
    "2dof": ("r [m]", "y_measured [m]"),
}



def _check_system(sys) -> None:
    """A :class:`SynthesisError` unless ``sys`` is a continuous-time
    :class:`StateSpace` with finite matrices."""
    if not isinstance(sys, StateSpace):
        raise SynthesisError(f"controller system must be a control.StateSpace, got "
                             f"{type(sys).__name__}")
    if not sys.isctime():
        raise SynthesisError("controller system must be continuous-time (dt = 0)")
    for name in ("A", "B", "C", "D"):
        if not np.all(np.isfinite(getattr(sys, name))):
            raise SynthesisError(f"controller matrix {name} has non-finite entries")


@dataclass(frozen=True, eq=False)
class Controller:
    """A linear controller K: e [m] -> u [A/m], in physical units, with its design data.

    ``system`` is a python-control ``StateSpace`` (pass it to ``control.bode_plot``,
    ``control.feedback`` or ``control.sample_system``); ``kind`` and ``gamma`` are
    the metadata of the design beside it.  Build one from matrices with
    :meth:`from_matrices`.

    Attributes
    ----------
    system : control.StateSpace
        K with A [1/s], B [state units per m per s], C [A/m per state unit] and
        D [A/m per m] (zero for the controllers (29) and (32)); a static gain has
        no states.
    kind : str
        ``"h2"`` (Theorem 1, controller (29)) or ``"hinf"`` (Theorem 2, controller (32)) [-].
    gamma : float
        For ``"hinf"`` the bound gamma with ||T_zw||_inf < gamma; for ``"h2"`` the
        optimal closed-loop H2 norm ||T_zw||_2 [1, weighted signals].
    structure : str
        One of :data:`STRUCTURES`; ``system`` is always the feedback part e -> u [-].
    feedforward : PlantInverseFeedforward or None
        The feedforward of a ``feedforward`` controller (None otherwise) [-].
    reference : control.StateSpace or None
        ``2dof``: the part of K that reads the reference alone, K_f = K_r + K_y: r [m]
        -> u [A/m], with the same A and C as ``system``, so u = K_fb e + K_f r on one
        state (x' = A x + B e + B_f r) is the synthesized u = K_r r + K_y y_measured
        exactly (e = r - y_measured, K_fb = -K_y); the loop reads its r one control
        sample ahead (:func:`hystctl.simulation.closed_loop.simulate`); None
        otherwise [-].
    repetitive : RepetitiveController or None
        A plug-in repetitive part added to the feedback structure
        (:mod:`hystctl.control.repetitive`); None: none [-].

    Examples
    --------
    A PI controller (integral gain 3e12, its zero at 100 Hz) around the transducer
    (21), closed with python-control:

    >>> import math
    >>> import control
    >>> from hystctl import Controller, TransducerParameters
    >>> ki = 3e12
    >>> K = Controller.from_matrices(A=[[0.0]], B=[[1.0]], C=[[ki]],
    ...                              D=[[ki / (2.0 * math.pi * 100.0)]], kind="h2", gamma=1.0)
    >>> plant = control.ss(*TransducerParameters().state_space())  # M [A/m] -> y [m]
    >>> loop = control.feedback(plant * K.system, 1)
    >>> bool(all(loop.poles().real < 0)), round(float(control.dcgain(loop)), 9)
    (True, 1.0)
    """

    system: StateSpace
    kind: str
    gamma: float
    structure: str = "1dof"
    feedforward: PlantInverseFeedforward | None = None
    reference: StateSpace | None = None
    repetitive: RepetitiveController | None = None

    def __post_init__(self) -> None:
        sys = self.system
        _check_system(sys)
        check_kind(self.kind)
        object.__setattr__(self, "gamma", float(self.gamma))
        if math.isnan(self.gamma):
            raise SynthesisError("controller gamma is NaN")
        if self.structure not in STRUCTURES:
            raise SynthesisError(f"controller structure {self.structure!r}; use one of "
                                 f"{', '.join(STRUCTURES)}")
        if (self.feedforward is not None) != (self.structure == "feedforward"):
            raise SynthesisError("a feedforward controller needs its feedforward, and only "
                                 "it has one")
        if sys.ninputs != 1 or sys.noutputs != 1:
            raise SynthesisError(
                f"controller has {sys.ninputs} inputs and {sys.noutputs} outputs, but its "
                f"structure {self.structure!r} reads one input (e) and drives u: a "
                "two-input file needs structure 2dof (hystctl synth --structure 2dof)")
        self._check_reference()

    def _check_reference(self) -> None:
        """A :class:`SynthesisError` unless exactly a 2dof controller has a reference part,
        one-input and sharing A and C with the feedback part."""
        ref, sys = self.reference, self.system
        if (ref is not None) != (self.structure == "2dof"):
            raise SynthesisError("a 2dof controller needs its reference part, and only it "
                                 "has one")
        if ref is not None and (ref.ninputs != 1 or ref.A.shape != sys.A.shape
                                or not np.array_equal(ref.A, sys.A)
                                or not np.array_equal(ref.C, sys.C)):
            raise SynthesisError("a 2dof controller's reference part must be one-input and "
                                 "share A and C with its feedback part")

    @classmethod
    def from_joint(cls, A, B, C, D, kind: str, gamma: float) -> Controller:
        """A ``2dof`` controller from its synthesized two-input realization:
        u = C x + D (r, y_measured), x' = A x + B (r, y_measured)."""
        B = np.atleast_2d(np.asarray(B, dtype=float))
        D = np.atleast_2d(np.asarray(D, dtype=float))
        if B.shape[1] != 2 or D.shape != (1, 2):
            raise SynthesisError(f"a 2dof controller has 2 inputs (r, y_measured); got B "
                                 f"{B.shape} and D {D.shape}")
        feedback = cls.from_matrices(A, -B[:, 1:], C, -D[:, 1:], kind, gamma)
        ref = ss(feedback.A, B[:, :1] + B[:, 1:], feedback.C, D[:, :1] + D[:, 1:])
        return cls(feedback.system, kind, gamma, "2dof", None, ref)

    def joint(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(A, B, C, D) of K on its stored inputs: (e) for ``1dof`` and ``feedforward``,
        (r, y_measured) for ``2dof`` (inverse of :meth:`from_joint`)."""
        if self.reference is None:
            return self.A, self.B, self.C, self.D
        ref = self.reference
        return (self.A, np.hstack([ref.B + self.B, -self.B]), self.C,
                np.hstack([ref.D + self.D, -self.D]))

    @property
    def inputs(self) -> tuple[str, ...]:
        """The signals the controller reads (:data:`STRUCTURE_INPUTS`) [-]."""
        return STRUCTURE_INPUTS[self.structure]

    @classmethod
    def from_matrices(cls, A, B, C, D, kind: str, gamma: float, structure: str = "1dof",
                      feedforward: PlantInverseFeedforward | None = None) -> Controller:
        """Controller from its matrices (units as in :attr:`system`); checks their shapes."""
        mats = {}
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D)):
            arr = np.atleast_2d(np.asarray(value, dtype=float))
            if arr.ndim != 2:
                raise SynthesisError(f"controller matrix {name} must be 2-D, got {arr.ndim}-D")
            mats[name] = arr  # finiteness: __post_init__
        A, B, C, D = mats["A"], mats["B"], mats["C"], mats["D"]
        n = A.shape[0] if A.size else 0
        if n == 0:  # a static gain is stored as 0x0, 0x1, 1x0 matrices
            A, B, C = np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0))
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
        return cls(ss(A, B, C, D), kind, gamma, structure, feedforward)

    @property
    def A(self) -> np.ndarray:
        """State matrix [1/s]."""
        return self.system.A

    @property
    def B(self) -> np.ndarray:
        """Input matrix [state units per m per s]."""
        return self.system.B

    @property
    def C(self) -> np.ndarray:
        """Output matrix [A/m per state unit]."""
        return self.system.C

    @property
    def D(self) -> np.ndarray:
        """Feed-through [A/m per m]."""
        return self.system.D

    @property
    def n_states(self) -> int:
        """Number of controller states [-]."""
        return int(self.system.nstates)

    @property
    def n_inputs(self) -> int:
        """Number of inputs (1: the error e) [-]."""
        return int(self.system.ninputs)

    @property
    def n_outputs(self) -> int:
        """Number of outputs (1: the plant input u) [-]."""
        return int(self.system.noutputs)

    def frequency_response(self, frequency: np.ndarray) -> np.ndarray:
        """Complex gain K(j 2 pi f) [A/m per m], shape (len(f), n_out, n_in).

        Parameters
        ----------
        frequency : ndarray
            Frequencies [Hz].
        """
        return freqresp_of(self.system, frequency)

    def is_stable(self) -> bool:
        """True when every eigenvalue of A has a negative real part."""
        return bool(self.n_states == 0 or np.max(np.linalg.eigvals(self.A).real) < 0)
