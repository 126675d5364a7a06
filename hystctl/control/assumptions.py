"""Numerical check of the assumptions A1-A5 of Section 3.1.1, each with a margin.

Margins are relative (0: the assumption fails).  A1 and A2: modal PBH
margins; A3: singular values of D12, D21.  A4 and A5 hold iff the Hamiltonians
of the control / filter Riccati equations (27) / (28) have no eigenvalue on the
imaginary axis (Zhou & Doyle 1998, Thm 14.7 / Cor. 13.10), so their margin is
exactly the number the Riccati solver tests: min |Re lambda(H)| / max(1,
rho(H)), failing at or below :data:`hystctl.control.synthesis.AXIS_TOL` -- one
tolerance for the report and the solver.  A5 is reported twice: for the full
plant (margin ~ eps_e / rho, because the W_e state is invisible to e -- see
:mod:`hystctl.control.synthesis`) and for the reduced filter problem that the
structural treatment solves; only the one the synthesis needs is *enforced*.

Each check says whether it is ``enforced`` (a failure stops the run) or only
reported: A1 is never enforced (Theorems 1 and 2 as solved here need A2-A5
only), and with the structural treatment A5 of the full plant is replaced by
A5-reduced.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hystctl.control.plant import GeneralizedPlant
from hystctl.control.synthesis import AXIS_TOL, filter_split, hamiltonian_axis_margin
from hystctl.errors import SynthesisError

#: A PBH / rank margin (A1, A2, A3) below this counts as a violation (rank decisions at
#: roundoff level).  A4 / A5 use the Riccati solver's AXIS_TOL instead.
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
    enforced : bool
        Whether a failure stops the synthesis (False: reported only) [-].
    tolerance : float
        The margin at or below which ``passed`` is False [1].
    """

    name: str
    passed: bool
    margin: float
    detail: str
    enforced: bool = True
    tolerance: float = FAIL_TOL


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


def _scales(value) -> str:
    """The measurement scale(s): one number, or one per measurement (2-DOF)."""
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    return f"{arr[0]:.4g}" if arr.size == 1 else "(" + ", ".join(f"{v:.4g}" for v in arr) + ")"


def check_assumptions(plant: GeneralizedPlant, filter_treatment: str = "structural"
                      ) -> list[AssumptionCheck]:
    """A1-A5 of Section 3.1.1 for the scaled plant (A3 after normalization).

    ``filter_treatment`` (``"structural"`` / ``"full"``, as in SynthesisSettings) decides
    which A5 (full plant or reduced filter problem) is enforced.
    """
    A, B1, B2, C1, C2, D12, D21 = (plant.A, plant.B1, plant.B2, plant.C1, plant.C2,
                                   plant.D12, plant.D21)
    n = plant.n
    lam = np.linalg.eigvals(A)
    out: list[AssumptionCheck] = []
    c1 = _pbh_ctrb(A, B1, lam, False)
    o1 = _pbh_ctrb(A.T, C1.T, lam, False)
    m = min(c1, o1)
    detail1 = (f"(A, B1) controllable: PBH margin {c1:.2e}; (C1, A) observable: PBH margin "
               f"{o1:.2e}; reported, not enforced: (29) and (32) need A2-A5 only (Zhou & "
               "Doyle, Thms 14.7, 16.4)")
    if m <= FAIL_TOL:
        detail1 += ("; a small margin here means a mode barely reachable from w (case iii: "
                    "the transducer resonance, driven only through the 10 Hz W_d whose gain "
                    "there is ~4e-9), not an ill-posed problem")
    out.append(AssumptionCheck("A1", m > FAIL_TOL, m, detail1, enforced=False))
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
        f"after scaling u = {plant.u_scale:.4g} u_s [A/m] and e = "
        f"{_scales(plant.e_scale)} e_s [m]: "
        f"D12^T D12 = I, D21 D21^T = I (D21 = {np.round(D21, 12).tolist()}; the remaining "
        "sign/permutation of w is unitary and leaves every norm unchanged)"))
    # A4 <=> no eigenvalue of A - B2 D12^T C1 on the axis unobservable from D12_perp^T C1
    # <=> the H2 control Hamiltonian of (27) has no imaginary-axis eigenvalue; A5 dually
    # with the filter Hamiltonian of (28) (the paper's closing paragraph of Section 3.1.1).
    P12 = np.eye(D12.shape[0]) - D12 @ D12.T
    P21 = np.eye(D21.shape[1]) - D21.T @ D21
    pbh4 = _axis_margin(A - B2 @ D12.T @ C1, (P12 @ C1).T, transpose=True)
    m4 = hamiltonian_axis_margin(A, B2, C1.T @ C1, D12.T @ D12, C1.T @ D12)
    out.append(AssumptionCheck(
        "A4", m4 > AXIS_TOL, m4,
        "control Hamiltonian of (27): min |Re l| / max(1, rho) (the Riccati solver's test, "
        f"fails <= {AXIS_TOL:.0e}); modal PBH form on A - B2 D12^T C1: {pbh4:.2e}",
        tolerance=AXIS_TOL))
    Abar = A - B1 @ D21.T @ C2
    # the split synthesis really uses: it falls back to the full filter equation when
    # the plant lacks the structure, and then the full A5 is the one enforced
    _, split2 = filter_split(plant, filter_treatment)
    idx2 = np.array(plant.filter_states, dtype=int)
    has_reduced = split2.size > 0
    pbh5 = _axis_margin(Abar, B1 @ P21)
    m5 = hamiltonian_axis_margin(A.T, C2.T, B1 @ B1.T, D21 @ D21.T, B1 @ D21.T)
    detail5 = ("filter Hamiltonian of (28): min |Re l| / max(1, rho) (the Riccati solver's "
               f"test, fails <= {AXIS_TOL:.0e}); modal PBH form on A - B1 D21^T C2: "
               f"{pbh5:.2e}; ~eps_e / rho for the W_e mode, which e cannot see (see synthesis)")
    if has_reduced:
        detail5 += "; not enforced: the structural treatment solves A5-reduced instead"
    out.append(AssumptionCheck("A5", m5 > AXIS_TOL, m5, detail5, enforced=not has_reduced,
                               tolerance=AXIS_TOL))
    if idx2.size:
        idx1 = np.setdiff1d(np.arange(n), idx2)
        m5r = hamiltonian_axis_margin(A[np.ix_(idx1, idx1)].T, C2[:, idx1].T,
                                      (B1 @ B1.T)[np.ix_(idx1, idx1)], D21 @ D21.T,
                                      (B1 @ D21.T)[idx1])
        out.append(AssumptionCheck(
            "A5-reduced", m5r > AXIS_TOL, m5r,
            "A5 for the filter problem without the W_e state (what the structural "
            "treatment solves): its filter Hamiltonian's min |Re l| / max(1, rho)",
            enforced=has_reduced, tolerance=AXIS_TOL))
    return out


def require_assumptions(checks: list[AssumptionCheck]) -> None:
    """Raise a one-line :class:`SynthesisError` naming the first violated *enforced* check.

    A1 is reported but never enforced: the Riccati solutions need only A2-A5, and
    in case iii the transducer modes are reachable from w only through the
    10 Hz fourth-order W_d, whose gain at the 1.28 kHz resonance is ~4e-9, so
    A1's margin is ~1e-13 although the problem is perfectly regular.  Which A5
    is enforced was decided by :func:`check_assumptions` (from the filter treatment).
    """
    for c in checks:
        if c.enforced and not c.passed:
            raise SynthesisError(f"assumption {c.name} fails (margin {c.margin:.2e}): {c.detail}")
