"""Numerical check of the assumptions A1-A5 of Section 3.1.1, each with a margin.

Margins are relative: smallest singular values of the PBH / rank-test
matrices divided by their norm (0: the assumption fails).  A4 and A5 are
minimized over a frequency grid that contains 0 and the imaginary parts of
the eigenvalues of A.  A5 is reported twice: for the full plant (margin
~ eps_e, because the W_e state is invisible to e -- see
:mod:`hystctl.control.synthesis`) and for the reduced filter problem that the
structural treatment solves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hystctl.control.plant import GeneralizedPlant
from hystctl.errors import SynthesisError

#: A margin below this counts as a violation (rank decisions at roundoff level).
FAIL_TOL = 1e-13


@dataclass(frozen=True)
class AssumptionCheck:
    """One assumption: pass/fail and its margin.

    Attributes
    ----------
    name : str
        ``"A1"`` ... ``"A5"`` (or ``"A5-reduced"``) [-].
    passed : bool
        Whether it holds numerically [-].
    margin : float
        Relative distance from failure (see module doc) [1].
    detail : str
        What was measured and, on failure, why and what to change [-].
    """

    name: str
    passed: bool
    margin: float
    detail: str


def _pbh_ctrb(A: np.ndarray, B: np.ndarray, lam: np.ndarray, only_unstable: bool) -> float:
    """Modal PBH margin: min over modes of ||w^T B_hat|| (w unit left eigenvector).

    B_hat has unit-norm columns, so the test does not depend on the physical
    size of each input (r ~ 1e-5 m, d ~ 1e3 A/m, ...), only on directions.
    """
    norms = np.linalg.norm(B, axis=0)
    Bh = B[:, norms > 0] / norms[norms > 0]
    if Bh.shape[1] == 0:
        return 0.0
    ev, vl = np.linalg.eig(A.T)
    worst = np.inf
    for mu, w in zip(ev, vl.T, strict=True):
        if only_unstable and mu.real < 0:
            continue
        if lam.size and np.min(np.abs(lam - mu)) > 1e-6 * max(1.0, abs(mu)):
            continue
        worst = min(worst, float(np.linalg.norm(w.conj() @ Bh) / np.linalg.norm(w)))
    return float(worst)


def _axis_margin(Abar: np.ndarray, Bbar: np.ndarray, transpose: bool = False) -> float:
    """min over modes of max(relative distance from the axis, modal PBH margin)."""
    M = Abar.T if transpose else Abar
    lam = np.linalg.eigvals(M)
    worst = np.inf
    for mu in lam:
        dist = abs(mu.real) / max(1.0, abs(mu))
        if dist > 1e-3:
            worst = min(worst, dist)
            continue
        pbh = _pbh_ctrb(M, Bbar, np.array([mu]), False)
        worst = min(worst, max(dist, pbh))
    return float(worst)


def _rank_margin(M: np.ndarray, rank: int) -> float:
    s = np.linalg.svd(M, compute_uv=False)
    return float(s[rank - 1] / max(s[0], 1e-300)) if rank <= s.size else 0.0


def _omega_grid(A: np.ndarray) -> np.ndarray:
    lam = np.linalg.eigvals(A)
    w = np.concatenate([[0.0], np.abs(lam.imag), np.abs(lam),
                        np.logspace(-3, 6, 200) * 2 * np.pi])
    return np.unique(w)


def check_assumptions(plant: GeneralizedPlant) -> list[AssumptionCheck]:
    """A1-A5 of Section 3.1.1 for the scaled plant (A3 after normalization)."""
    A, B1, B2, C1, C2, D12, D21 = (plant.A, plant.B1, plant.B2, plant.C1, plant.C2,
                                   plant.D12, plant.D21)
    n = plant.n
    lam = np.linalg.eigvals(A)
    out: list[AssumptionCheck] = []
    c1 = _pbh_ctrb(A, B1, lam, False)
    o1 = _pbh_ctrb(A.T, C1.T, lam, False)
    m = min(c1, o1)
    out.append(AssumptionCheck("A1", m > FAIL_TOL, m,
                               f"(A, B1) controllable: PBH margin {c1:.2e}; "
                               f"(C1, A) observable: PBH margin {o1:.2e}"))
    unstable = lam[lam.real >= 0]
    if unstable.size:
        c2 = _pbh_ctrb(A, B2, unstable, True)
        o2 = _pbh_ctrb(A.T, C2.T, unstable, True)
        m2 = min(c2, o2)
        detail = (f"{unstable.size} eigenvalue(s) of A with Re >= 0 (max Re "
                  f"{unstable.real.max():.3g} 1/s): (A, B2) PBH {c2:.2e}, (C2, A) PBH {o2:.2e}")
        passed = m2 > FAIL_TOL
        if not passed:
            detail += ("; a weight has a pole on or right of the imaginary axis that the "
                       "measurement e cannot see (e.g. weights.error.pole = 0): move it into "
                       "the left half-plane")
    else:
        m2 = float(-lam.real.max())
        passed = True
        detail = f"A is stable (spectral abscissa {-m2:.3g} 1/s), so A2 holds trivially"
    out.append(AssumptionCheck("A2", passed, m2, detail))
    s12 = np.linalg.svd(D12, compute_uv=False)
    s21 = np.linalg.svd(D21, compute_uv=False)
    ok3 = (np.allclose(D12.T @ D12, np.eye(D12.shape[1]))
           and np.allclose(D21 @ D21.T, np.eye(D21.shape[0])))
    m3 = float(min(s12.min(), s21.min()))
    out.append(AssumptionCheck(
        "A3", ok3, m3,
        f"after scaling u = {plant.u_scale:.4g} u_s [A/m] and e = {plant.e_scale:.4g} e_s [m]: "
        f"D12^T D12 = I, D21 D21^T = I (D21 = {np.round(D21, 12).tolist()}; the remaining "
        "sign/permutation of w is unitary and leaves every norm unchanged)"))
    # A4 <=> no eigenvalue of A - B2 D12^T C1 on the axis unobservable from D12_perp^T C1;
    # A5 <=> no eigenvalue of A - B1 D21^T C2 on the axis uncontrollable from B1 D21_perp^T
    # (Zhou & Doyle 1998, Section 14.?; the paper's closing paragraph of Section 3.1.1).
    P12 = np.eye(D12.shape[0]) - D12 @ D12.T
    P21 = np.eye(D21.shape[1]) - D21.T @ D21
    m4 = _axis_margin(A - B2 @ D12.T @ C1, (P12 @ C1).T, transpose=True)
    out.append(AssumptionCheck(
        "A4", m4 > FAIL_TOL, m4,
        "modes of A - B2 D12^T C1: min over modes of max(|Re l|/max(1,|l|), PBH "
        "observability from (I - D12 D12^T) C1)"))
    Abar = A - B1 @ D21.T @ C2
    m5 = _axis_margin(Abar, B1 @ P21)
    out.append(AssumptionCheck(
        "A5", m5 > FAIL_TOL, m5,
        "modes of A - B1 D21^T C2: min over modes of max(|Re l|/max(1,|l|), PBH "
        "controllability from B1 (I - D21^T D21)); equals eps_e for the W_e mode, which "
        "e cannot see (see synthesis)"))
    idx2 = np.array(plant.filter_states, dtype=int)
    if idx2.size:
        idx1 = np.setdiff1d(np.arange(n), idx2)
        m5r = _axis_margin(Abar[np.ix_(idx1, idx1)], (B1 @ P21)[idx1])
        out.append(AssumptionCheck(
            "A5-reduced", m5r > FAIL_TOL, m5r,
            "A5 for the filter problem without the W_e state (what the structural "
            "treatment solves)"))
    return out


def require_assumptions(checks: list[AssumptionCheck], structural: bool = True) -> None:
    """Raise a one-line :class:`SynthesisError` naming the first violated assumption.

    With the structural treatment, A5 of the full plant is replaced by A5-reduced.
    A1 is reported but not enforced: the Riccati solutions need only A2-A5, and
    in case iii the transducer modes are reachable from w only through the
    10 Hz fourth-order W_d, whose gain at the 1.28 kHz resonance is ~4e-9, so
    A1's margin is ~1e-13 although the problem is perfectly regular.
    """
    names = {c.name for c in checks}
    for c in checks:
        if c.name == "A1":
            continue  # reported only: (29) and (32) need A2-A5 (Zhou & Doyle, Thms 14.7, 16.4)
        if structural and c.name == "A5" and "A5-reduced" in names:
            continue
        if not c.passed:
            raise SynthesisError(f"assumption {c.name} fails (margin {c.margin:.2e}): {c.detail}")
