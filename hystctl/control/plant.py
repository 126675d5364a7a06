"""The generalized plant G of (22), partitioned as (23)-(24).

Inputs w = (r, d, n, s) and u; outputs z = (e_hat, u_hat) and the measured
tracking error e:

.. math::
    e = W_r r - P W_d d - W_n n - W_s s - P u,\\quad
    \\hat e = W_e e,\\quad \\hat u = W_u u.                              # (22)

:func:`build_generalized_plant` realizes G by *interconnection*: every block
(P, W_r, W_d, W_n, W_s, W_e) contributes its states once, so the realization
has n_P + n_r + n_d + n_n + n_s + n_e states and is already minimal (the
assumption report verifies it).  :func:`entrywise_realization` realizes (22)
literally, one realization per nonzero entry (P four times, W_e five times),
which is what a transfer-matrix tool such as MATLAB's ``ss(tf(G))`` builds;
its minimal realization recovers the interconnection count.  That is the
paper's "70 states to 31 states" step (Section 3.1.1).

Signal scaling (A3, Section 3.1.1 / Zhou & Doyle Section 14.?): the
synthesis uses u = u_scale * u_s and e = e_scale * e_s with
u_scale = 1 / W_u and e_scale = ||D21|| so that D12^T D12 = I and
D21 D21^T = I.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from hystctl.control.statespace import StateSpace, minimal_realization, series, ss
from hystctl.control.weights import WeightSet
from hystctl.errors import SynthesisError
from hystctl.transducer import TransducerParameters


@dataclass(frozen=True, eq=False)
class GeneralizedPlant:
    """Scaled generalized plant (23): x' = A x + B1 w + B2 u_s, z = C1 x + D12 u_s,
    e_s = C2 x + D21 w.

    Attributes
    ----------
    A, B1, B2, C1, C2, D11, D12, D21, D22 : ndarray
        Partitioned realization (23) in scaled signals [1].
    u_scale : float
        u [A/m] = u_scale * u_s [A/m per unit].
    e_scale : float or ndarray
        e [m] = e_scale * e_s [m per unit]; the 2-DOF plant has one per measurement
        (r, y_measured) [m per unit].
    state_labels : tuple of str
        Which block each state belongs to ("P", "W_r", ...) [-].
    filter_states : tuple of int
        States driven only by the measurement and invisible to it (the W_e
        state): their estimation error is zero, see synthesis [-].
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    u_scale: float
    e_scale: float | np.ndarray
    state_labels: tuple[str, ...]
    filter_states: tuple[int, ...]

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    @property
    def B(self) -> np.ndarray:
        return np.hstack([self.B1, self.B2])

    @property
    def C(self) -> np.ndarray:
        return np.vstack([self.C1, self.C2])

    @property
    def D(self) -> np.ndarray:
        return np.block([[self.D11, self.D12], [self.D21, self.D22]])

    def system(self) -> StateSpace:
        """G as one system: inputs (r, d, n, s, u_s), outputs (e_hat, u_hat, e_s)."""
        return ss(self.A, self.B, self.C, self.D)

    def physical_system(self) -> StateSpace:
        """G in physical signals: inputs (r, d, n, s, u [A/m]), outputs (e_hat, u_hat, e [m])."""
        B = np.hstack([self.B1, self.B2 / self.u_scale])
        rows = np.reshape(np.asarray(self.e_scale, dtype=float), (-1, 1))  # per measurement
        C = np.vstack([self.C1, self.C2 * rows])
        D = np.block([[self.D11, self.D12 / self.u_scale],
                      [self.D21 * rows, self.D22 * rows / self.u_scale]])
        return ss(self.A, B, C, D)


def plant_system(transducer: TransducerParameters) -> StateSpace:
    """P of (21) as a :class:`StateSpace` (M [A/m] -> y [m])."""
    return ss(*transducer.state_space())


def physical_interconnection(transducer: TransducerParameters,
                             weights: WeightSet) -> tuple[StateSpace, tuple[str, ...]]:
    """G of (22) by interconnection, physical units: inputs (r, d, n, s, u), outputs
    (e_hat, u_hat, e).  States ordered P, W_r, W_d, W_n, W_s, W_e."""
    P = plant_system(transducer)
    Wr, Wd, Wn, Ws, We = weights.W_r, weights.W_d, weights.W_n, weights.W_s, weights.W_e
    blocks = [P, Wr, Wd, Wn, Ws, We]
    labels = tuple(lbl for lbl, b in zip(("P", "W_r", "W_d", "W_n", "W_s", "W_e"), blocks,
                                         strict=True)
                   for _ in range(b.nstates))
    A = sla.block_diag(*(b.A for b in blocks))
    n = A.shape[0]
    off = np.cumsum([0] + [b.nstates for b in blocks])
    sl = {name: slice(off[i], off[i + 1])
          for i, name in enumerate(("P", "W_r", "W_d", "W_n", "W_s", "W_e"))}
    B = np.zeros((n, 5))
    # weight inputs: r -> W_r, d -> W_d, n -> W_n, s -> W_s
    for col, name, W in ((0, "W_r", Wr), (1, "W_d", Wd), (2, "W_n", Wn), (3, "W_s", Ws)):
        B[sl[name], col] = W.B[:, 0]
    # P input: W_d[d] + u
    A[sl["P"], sl["W_d"]] = P.B @ Wd.C
    B[sl["P"], 1] = (P.B @ Wd.D)[:, 0]
    B[sl["P"], 4] = P.B[:, 0]
    # e = W_r r - P (.) - W_n n - W_s s  as a row: C_e x + D_e [r d n s u]
    Ce = np.zeros((1, n))
    Ce[:, sl["P"]] = -P.C
    Ce[:, sl["W_r"]] = Wr.C
    Ce[:, sl["W_n"]] = -Wn.C
    Ce[:, sl["W_s"]] = -Ws.C
    De = np.array([[Wr.D[0, 0], -(P.D @ Wd.D)[0, 0], -Wn.D[0, 0], -Ws.D[0, 0], -P.D[0, 0]]])
    # W_e driven by e
    A[sl["W_e"], :] += We.B @ Ce
    B[sl["W_e"], :] += We.B @ De
    C = np.zeros((3, n))
    D = np.zeros((3, 5))
    C[0] = (We.C @ np.eye(We.nstates, n, int(off[5])))[0] + (We.D @ Ce)[0]
    D[0] = (We.D @ De)[0]
    D[1, 4] = weights.W_u
    C[2] = Ce[0]
    D[2] = De[0]
    return ss(A, B, C, D), labels


def build_generalized_plant(transducer: TransducerParameters,
                            weights: WeightSet) -> GeneralizedPlant:
    """The scaled, partitioned generalized plant (23) of (22).

    Raises
    ------
    SynthesisError
        When D12 or D21 cannot be normalized (A3): W_u = 0, or W_n (and W_r,
        W_s) have zero feed-through.
    """
    G, labels = physical_interconnection(transducer, weights)
    D12 = G.D[:2, 4:]
    D21 = G.D[2:, :4]
    s12 = float(np.linalg.norm(D12))
    s21 = float(np.linalg.norm(D21))
    if s12 == 0.0:
        raise SynthesisError(
            "assumption A3 fails: D12 = 0 (u -> (e_hat, u_hat) has no feed-through); "
            "set weights.control (W_u) > 0"
        )
    if s21 == 0.0:
        raise SynthesisError(
            "assumption A3 fails: D21 = 0 (no measurement noise reaches e directly); "
            "give weights.sensor_noise (W_n, high-pass) a gain > 0"
        )
    u_scale = 1.0 / s12
    e_scale = s21
    A = G.A
    B1 = G.B[:, :4]
    B2 = G.B[:, 4:] * u_scale
    C1 = G.C[:2]
    C2 = G.C[2:] / e_scale
    gp = GeneralizedPlant(
        A=A, B1=B1, B2=B2, C1=C1, C2=C2,
        D11=G.D[:2, :4], D12=D12 * u_scale, D21=D21 / e_scale,
        D22=G.D[2:, 4:] * u_scale / e_scale,
        u_scale=u_scale, e_scale=e_scale, state_labels=labels,
        filter_states=tuple(i for i, lbl in enumerate(labels) if lbl == "W_e"),
    )
    return gp


def entrywise_realization(transducer: TransducerParameters, weights: WeightSet,
                          u_scale: float = 1.0, e_scale: float = 1.0) -> StateSpace:
    """(22) realized literally: one realization per nonzero entry, block-diagonal.

    Inputs (r, d, n, s, u_s), outputs (e_hat, u_hat, e_s), with the same
    signal scaling as :func:`build_generalized_plant`.
    """
    P = plant_system(transducer)
    Wr, Wd, Wn, Ws, We = weights.W_r, weights.W_d, weights.W_n, weights.W_s, weights.W_e
    PWd = series(Wd, P)
    entries: list[tuple[int, int, StateSpace, float]] = []
    col_sys = [Wr, PWd, Wn, Ws, P]
    sign = [1.0, -1.0, -1.0, -1.0, -1.0]
    for j, (Gj, sg) in enumerate(zip(col_sys, sign, strict=True)):
        entries.append((0, j, series(Gj, We), sg))  # row e_hat: W_e * (.)
        entries.append((2, j, Gj, sg))  # row e
    blocks = [e[2] for e in entries]
    A = sla.block_diag(*(b.A for b in blocks))
    n = A.shape[0]
    B = np.zeros((n, 5))
    C = np.zeros((3, n))
    D = np.zeros((3, 5))
    i = 0
    for row, col, sysij, sg in entries:
        B[i:i + sysij.nstates, col] = sysij.B[:, 0]
        C[row, i:i + sysij.nstates] = sg * sysij.C[0]
        D[row, col] += sg * sysij.D[0, 0]
        i += sysij.nstates
    D[1, 4] = weights.W_u
    # scaling: u = u_scale * u_s, e = e_scale * e_s
    B[:, 4] *= u_scale
    D[:, 4] *= u_scale
    C[2] /= e_scale
    D[2] /= e_scale
    return ss(A, B, C, D)


@dataclass(frozen=True)
class StateCounts:
    """State counts of G (22) [-].

    Attributes
    ----------
    entrywise : int
        One realization per nonzero entry of (22) (the paper's "70").
    entrywise_minimal : int
        After :func:`~hystctl.control.statespace.minimal_realization` of that.
    interconnection : int
        The interconnection realization used for synthesis.
    interconnection_minimal : int
        After minimal realization of the interconnection (equal when it is minimal).
    """

    entrywise: int
    entrywise_minimal: int
    interconnection: int
    interconnection_minimal: int


def state_counts(transducer: TransducerParameters, weights: WeightSet,
                 plant: GeneralizedPlant, tol: float = 1e-9) -> StateCounts:
    """Realize (22) both ways and count states before and after minimal realization.

    A plant with two measurements (the 2-DOF plant) is not (22): its entrywise counts
    are those of its own interconnection.
    """
    if np.size(plant.e_scale) != 1:
        ic = minimal_realization(plant.system(), tol).nstates
        return StateCounts(plant.n, ic, plant.n, ic)
    ew = entrywise_realization(transducer, weights, plant.u_scale, plant.e_scale)
    ew_min = minimal_realization(ew, tol)
    ic_min = minimal_realization(plant.system(), tol)
    return StateCounts(ew.nstates, ew_min.nstates, plant.n, ic_min.nstates)
