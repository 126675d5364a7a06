"""H2 (Theorem 1, controller (29)) and H-infinity (Theorem 2, controller (32)) synthesis.

Both controllers are computed from their two Riccati equations (ordered
Hamiltonian Schur form, ``scipy.linalg.schur``; ``solve_continuous_are`` as a
fallback) on the scaled generalized plant of
:mod:`hystctl.control.plant` (D12^T D12 = I, D21 D21^T = I, D11 = 0,
D22 = 0).  Our plant has D12^T C1 = 0 but B1 D21^T != 0 (the noise n drives
both W_n and e), so the filter Riccati equations carry the cross term
B1 D21^T, i.e. (28) with A - B1 D21^T R2^-1 C2 in place of the printed
A - B2 R1^-1 D12^T C1 (Zhou & Doyle 1998, Theorem 14.7), and the H-infinity
central controller of Glover & Doyle (1988) for D11 = 0 without orthogonality:

    F = -(B2^T X + D12^T C1),  L = -(Y C2^T + B1 D21^T),  Z = (I - g^-2 Y X)^-1,
    A_K = A + g^-2 B1 B1^T X + B2 F + Z L (C2 + g^-2 D21 B1^T X),  B_K = -Z L,  C_K = F,

which reduces to (32) when B1 D21^T = 0.

The W_e near-integrator (eps_e = 1e-8)
---------------------------------------
Why the published problem is singular, in one line: the W_e state x_e is
driven only by the measured e and never seen by it, so at s = -eps_e the row
[e_xe^T, -b_e] annihilates [A - sI, B1; C2, D21] and the filter Hamiltonians
J2 / J_inf have the eigenvalue pair +-eps_e -- A5 holds only with margin eps_e.

Structural treatment: because x_e = W_e[e] is a known filter of the
measurement, its estimation error is exactly zero.  In the partition
x = (x1, x_e) one has C2[:, e] = 0, A[1, e] = 0 and
A[e, 1] - B1[e] D21^T C2[:, 1] = 0, B1[e] (I - D21^T D21) = 0, so both filter
Riccati equations decouple and Y = blkdiag(Y11, 0) exactly, with Y11 from the
reduced filter problem on x1 (whose A5 margin is O(1)).  The controller then
contains W_e itself (x_e-hat' = -eps_e x_e-hat + b_e e), the closed loop keeps
one mode at -eps_e that w cannot excite, and the norm routines deflate it
(:func:`hystctl.control.statespace.deflate_slow_modes`).  Nothing is
regularized: eps_e = 1e-8 is used as published.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from hystctl.control.controller import Controller
from hystctl.control.plant import GeneralizedPlant
from hystctl.control.statespace import StateSpace, h2_norm, hinf_norm, ss
from hystctl.errors import ConfigError, SynthesisError


@dataclass(frozen=True)
class SynthesisSettings:
    """Numerical settings of the synthesis (config section ``synthesis``).

    Attributes
    ----------
    gamma_min : float or None
        Lower end of the gamma search [1]; None: found by stepping down from
        gamma_max (0.8, 0.8^3, 0.8^7, 0.8^15, ... of it: each step squares the factor
        below the last feasible value; floor gamma_max * 1e-4).
    gamma_max : float or None
        Upper end of the gamma search [1]; None: 1.01 * the closed-loop
        H-infinity norm reached by the H2 controller (always feasible).
    rel_tol : float
        Stop the bisection when gamma_hi / gamma_lo - 1 < rel_tol [1].
    backoff : float
        The controller is built at gamma = (1 + backoff) * gamma_hi, away from
        the optimum where X_inf and Z_inf blow up [1].
    max_iter : int
        Hard bound on bisection steps (never hang) [-].
    filter_treatment : str
        ``"structural"`` (Y = blkdiag(Y11, 0) for the W_e state, see module doc)
        or ``"full"`` (solve the full filter Riccati equation) [-].
    """

    gamma_min: float | None = None
    gamma_max: float | None = None
    rel_tol: float = 1e-3
    backoff: float = 0.01
    max_iter: int = 60
    filter_treatment: str = "structural"

    def __post_init__(self) -> None:
        for name in ("gamma_min", "gamma_max"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ConfigError(f"synthesis.{name} = {v!r} must be a positive number or null")
        if (self.gamma_min is not None and self.gamma_max is not None
                and self.gamma_min >= self.gamma_max):
            raise ConfigError(
                f"synthesis.gamma_min = {self.gamma_min} must be below gamma_max = "
                f"{self.gamma_max}; widen the range"
            )
        if not (0 < self.rel_tol < 1):
            raise ConfigError(f"synthesis.rel_tol = {self.rel_tol} must lie in (0, 1)")
        if not (0 <= self.backoff < 1):
            raise ConfigError(f"synthesis.backoff = {self.backoff} must lie in [0, 1)")
        if not (1 <= self.max_iter <= 200):
            raise ConfigError(f"synthesis.max_iter = {self.max_iter} must be 1..200")
        if self.filter_treatment not in ("structural", "full"):
            raise ConfigError(
                f"synthesis.filter_treatment = {self.filter_treatment!r}; "
                "use 'structural' or 'full'"
            )


@dataclass(frozen=True)
class RiccatiInfo:
    """Diagnostics of one Riccati solution.

    Attributes
    ----------
    name : str
        Which equation (``"X2"``, ``"Y2"``, ``"Xinf"``, ``"Yinf"``) [-].
    condition : float
        Condition number of U11 in the stable invariant subspace [U11; U21] of the
        Hamiltonian (X = U21 U11^-1): how well X is determined [-].
    norm : float
        ||X||_2 [1].
    min_eig : float
        Smallest eigenvalue of X (>= 0 required) [1].
    residual : float
        Relative residual of the Riccati equation [1].
    stability_margin : float
        -max Re lambda of the closed-loop matrix (stabilizing when > 0) [1/s].
    hamiltonian_axis_distance : float
        min |Re lambda| of the Hamiltonian (0: not in dom(Ric)) [1/s].
    """

    name: str
    condition: float
    norm: float
    min_eig: float
    residual: float
    stability_margin: float
    hamiltonian_axis_distance: float


#: A Hamiltonian eigenvalue with |Re| below AXIS_TOL * (spectral radius) counts as lying on
#: the imaginary axis.  Below the optimal gamma, solve_continuous_are still returns a
#: residual-small "solution" whose Hamiltonian eigenvalues sit at |Re| ~ 1e-10 (roundoff);
#: a genuinely feasible gamma 0.01 % above the optimum already gives |Re| ~ 3e-3.
AXIS_TOL = 1e-9


class _RiccatiFailure(Exception):
    pass


def riccati_hamiltonian(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                        S: np.ndarray) -> np.ndarray:
    """H = [[Ab, -B R^-1 B^T], [-(Q - S R^-1 S^T), -Ab^T]], Ab = A - B R^-1 S^T, of
    A^T X + X A - (X B + S) R^-1 (B^T X + S^T) + Q = 0."""
    Ri = np.linalg.inv(R)
    Ab = A - B @ Ri @ S.T
    return np.block([[Ab, -B @ Ri @ B.T], [-(Q - S @ Ri @ S.T), -Ab.T]])


def axis_margin(eigenvalues: np.ndarray) -> float:
    """min |Re lambda| / max(1, spectral radius) of a Hamiltonian's eigenvalues [1].

    The one dom(Ric) test used everywhere: :func:`_care` refuses a Hamiltonian whose
    margin is <= :data:`AXIS_TOL`, and the assumption report
    (:mod:`hystctl.control.assumptions`) judges A4 / A5 by the same number and threshold.
    """
    ev = np.asarray(eigenvalues)
    radius = max(float(np.abs(ev).max()), 1.0)
    return float(np.abs(ev.real).min()) / radius


def hamiltonian_axis_margin(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                            S: np.ndarray) -> float:
    """:func:`axis_margin` of the Riccati Hamiltonian of (A, B, Q, R, S) [1]."""
    return axis_margin(np.linalg.eigvals(riccati_hamiltonian(A, B, Q, R, S)))


def _quasi_triangular_eigvals(T: np.ndarray) -> np.ndarray:
    """Eigenvalues of a real quasi-triangular Schur factor, from its 1x1 / 2x2 blocks."""
    n = T.shape[0]
    out = np.diag(T).astype(complex)
    if n < 2:
        return out
    sub = np.diag(T, -1)
    starts = np.flatnonzero(sub != 0.0)  # a 2x2 block starts at i where T[i+1, i] != 0
    if starts.size:
        a, d = T[starts, starts], T[starts + 1, starts + 1]
        b, c = T[starts, starts + 1], T[starts + 1, starts]
        m = 0.5 * (a + d)
        r = np.sqrt((0.25 * (a - d) ** 2 + b * c).astype(complex))
        out[starts], out[starts + 1] = m + r, m - r
    return out


def _sign_function_solution(H: np.ndarray, n: int, max_iter: int = 100
                            ) -> tuple[np.ndarray, float]:
    """X = U21 U11^-1 from range(I - sign(H)) (scaled Newton iteration, bounded)."""
    Z = H.copy()
    for _ in range(max_iter):
        _, logdet = np.linalg.slogdet(Z)
        c = float(np.exp(-logdet / Z.shape[0]))
        Zn = 0.5 * (c * Z + np.linalg.inv(c * Z))
        done = np.linalg.norm(Zn - Z, 1) <= 1e-13 * np.linalg.norm(Zn, 1)
        Z = Zn
        if done:
            break
    Qm, _, _ = sla.qr(np.eye(2 * n) - Z, pivoting=True)
    U11, U21 = Qm[:n, :n], Qm[n:, :n]
    cond = float(np.linalg.cond(U11))
    if not np.isfinite(cond) or cond > 1e14:
        return np.full((n, n), np.nan), cond
    X = np.linalg.solve(U11.T, U21.T).T
    return 0.5 * (X + X.T), cond


def _ordered_schur(H: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """Stage 1 of :func:`_care`: (U, number of stable eigenvalues, eigenvalues) of the
    ordered real Schur form of the Hamiltonian ``H``, stable ones first; sdim -1 (U zero)
    where LAPACK could not reorder."""
    try:
        T, U, sdim = sla.schur(H, sort="lhp")
        hev = _quasi_triangular_eigvals(T)
    except np.linalg.LinAlgError:
        # LAPACK could not reorder (round-off moved an eigenvalue across the axis while
        # sorting, "leading eigenvalues do not satisfy sort condition"): the matrix sign
        # function below gives the stable subspace without a reordering
        U, sdim = np.zeros_like(H), -1
        hev = np.linalg.eigvals(H)
    return U, sdim, hev


def _stable_subspace_solution(H: np.ndarray, U: np.ndarray, sdim: int,
                              n: int) -> tuple[np.ndarray, float]:
    """Stage 2 of :func:`_care`: X = U21 U11^-1 of the stable invariant subspace and
    cond(U11), from the Schur vectors ``U`` when the reordering gave n stable ones and
    U11 is well conditioned, else from the matrix sign function."""
    U11, U21 = U[:n, :n], U[n:, :n]
    cond = float(np.linalg.cond(U11)) if sdim == n else float("inf")
    if sdim == n and np.isfinite(cond) and cond < 1e14:
        X = np.linalg.solve(U11.T, U21.T).T
        return 0.5 * (X + X.T), cond
    # Reordering clustered eigenvalues (the W_r poles come in near-equal groups) can
    # misplace one: take the stable subspace from the matrix sign function instead.
    return _sign_function_solution(H, n)


def _care_residual(A: np.ndarray, B: np.ndarray, Q: np.ndarray, Ri: np.ndarray,
                   S: np.ndarray, X: np.ndarray) -> tuple[float, np.ndarray]:
    """Relative 1-norm residual of the Riccati equation of :func:`_care` at ``X`` and the
    gain K = R^-1 (B^T X + S^T)."""
    K = Ri @ (B.T @ X + S.T)
    res = A.T @ X + X @ A - (X @ B + S) @ K + Q
    scale = (2 * np.linalg.norm(A, 1) * np.linalg.norm(X, 1) + np.linalg.norm(Q, 1)
             + np.linalg.norm(X @ B + S, 1) * np.linalg.norm(K, 1) + 1e-300)
    return float(np.linalg.norm(res, 1) / scale), K


def _scipy_fallback(residual: Callable, problem: tuple, X: np.ndarray, rel: float, K):
    """Stage 3 of :func:`_care`: ``scipy.linalg.solve_continuous_are`` (balanced pencil)
    on ``problem`` = (A, B, Q, R, S), kept as (X, residual, K) where its residual is
    lower than ``rel``."""
    A, B, Q, R, S = problem
    try:
        with np.errstate(all="ignore"):
            X2 = sla.solve_continuous_are(A, B, Q, R, s=S)
        X2 = 0.5 * (X2 + X2.T)
        rel2, K2 = residual(X2)
        if rel2 < rel:
            return X2, rel2, K2
    except (np.linalg.LinAlgError, ValueError):
        pass
    return X, rel, K


def _care(name: str, A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
          S: np.ndarray) -> tuple[np.ndarray, RiccatiInfo]:
    """Stabilizing X of A^T X + X A - (X B + S) R^-1 (B^T X + S^T) + Q = 0 (R may be indefinite).

    Ordered real Schur form of the Hamiltonian H = [[Ab, -B R^-1 B^T], [-(Q - S R^-1 S^T),
    -Ab^T]], Ab = A - B R^-1 S^T: X = U21 U11^-1 from its stable invariant subspace.
    X in dom(Ric) needs exactly n eigenvalues with Re < 0 and none on the axis
    (|Re| <= AXIS_TOL * spectral radius); cond(U11) is reported.  Falls back to
    ``scipy.linalg.solve_continuous_are`` (balanced pencil) when the residual is poor.
    """
    n = A.shape[0]
    Ri = np.linalg.inv(R)
    H = riccati_hamiltonian(A, B, Q, R, S)
    U, sdim, hev = _ordered_schur(H)
    radius = max(float(np.abs(hev).max()), 1.0)
    axis = float(np.abs(hev.real).min())
    if axis_margin(hev) <= AXIS_TOL:
        raise _RiccatiFailure(
            f"{name}: Hamiltonian has eigenvalues on the imaginary axis "
            f"(|Re| = {axis:.1e} <= {AXIS_TOL * radius:.1e}), not in dom(Ric)"
        )
    X, cond = _stable_subspace_solution(H, U, sdim, n)
    residual = functools.partial(_care_residual, A, B, Q, Ri, S)
    rel, K = residual(X) if np.all(np.isfinite(X)) else (float("inf"), None)
    from_schur = rel <= 1e-9
    if not from_schur:
        X, rel, K = _scipy_fallback(residual, (A, B, Q, R, S), X, rel, K)
    if K is None or not np.all(np.isfinite(X)):
        raise _RiccatiFailure(f"{name}: Riccati equation has no stabilizing solution")
    # from the Schur solution the closed-loop eigenvalues are the stable Hamiltonian ones
    cl = hev[hev.real < 0] if (sdim == n and from_schur) else np.linalg.eigvals(A - B @ K)
    xev = np.linalg.eigvalsh(X)
    info = RiccatiInfo(
        name=name, condition=cond, norm=float(np.abs(xev).max()),
        min_eig=float(xev.min()), residual=rel,
        stability_margin=float(-cl.real.max()), hamiltonian_axis_distance=axis,
    )
    if info.stability_margin <= 0:
        raise _RiccatiFailure(f"{name}: solution is not stabilizing")
    if info.residual > 1e-6:
        raise _RiccatiFailure(f"{name}: inaccurate solution (residual {info.residual:.1e})")
    return X, info


def filter_split(plant: GeneralizedPlant, treatment: str) -> tuple[np.ndarray, np.ndarray]:
    """Indices (kept, filter) for the structural Y; filter empty when not applicable."""
    n = plant.n
    idx2 = np.array(plant.filter_states if treatment == "structural" else (), dtype=int)
    idx1 = np.setdiff1d(np.arange(n), idx2)
    if idx2.size == 0:
        return idx1, idx2
    A, B1, C2, D21, B2 = plant.A, plant.B1, plant.C2, plant.D21, plant.B2
    tol = 1e-12 * max(np.abs(A).max(), 1.0)
    checks = [
        np.abs(C2[:, idx2]).max(),
        np.abs(A[np.ix_(idx1, idx2)]).max(),
        np.abs(B2[idx2]).max(),
        np.abs(A[np.ix_(idx2, idx1)] - B1[idx2] @ D21.T @ C2[:, idx1]).max(),
        np.abs(B1[idx2] @ (np.eye(D21.shape[1]) - D21.T @ D21)).max(),
    ]
    if max(checks) > tol:
        return np.arange(n), np.zeros(0, dtype=int)  # structure absent: full filter equation
    return idx1, idx2


def _embed(Y11: np.ndarray, idx1: np.ndarray, n: int) -> np.ndarray:
    Y = np.zeros((n, n))
    Y[np.ix_(idx1, idx1)] = Y11
    return Y


def _filter_riccati(name: str, plant: GeneralizedPlant, treatment: str,
                    gamma: float | None) -> tuple[np.ndarray, RiccatiInfo]:
    idx1, _ = filter_split(plant, treatment)
    A = plant.A[np.ix_(idx1, idx1)]
    B1 = plant.B1[idx1]
    C2 = plant.C2[:, idx1]
    C1 = plant.C1[:, idx1]
    D21 = plant.D21
    if gamma is None:  # (28): dual of the control equation
        Y11, info = _care(name, A.T, C2.T, B1 @ B1.T, D21 @ D21.T, B1 @ D21.T)
    else:
        Bd = np.hstack([C1.T, C2.T])
        Rd = sla.block_diag(-gamma ** 2 * np.eye(C1.shape[0]), D21 @ D21.T)
        Sd = np.hstack([B1 @ plant.D11.T, B1 @ D21.T])
        Y11, info = _care(name, A.T, Bd, B1 @ B1.T, Rd, Sd)
    return _embed(Y11, idx1, plant.n), info


@dataclass(frozen=True, eq=False)
class SynthesisResult:
    """A controller with its certificates.

    Attributes
    ----------
    controller : Controller
        K in physical units: e [m] -> u [A/m].
    scaled : StateSpace
        K in the scaled signals of the plant (e_s -> u_s) [1].
    gamma : float
        H-infinity: the bound used to build K; H2: the optimal H2 cost [1].
    gamma_opt : float
        H-infinity: upper end of the final bisection bracket (nan for H2) [1].
    gamma_lo : float
        H-infinity: lower end of the final bracket (infeasible or gamma_min) [1].
    bisection_steps : int
        Number of feasibility tests [-].
    spectral_radius : float
        rho(X Y); Theorem 2 needs < gamma^2 [1].
    riccati : tuple of RiccatiInfo
        Diagnostics of the two Riccati equations.
    h2_cost : float
        sqrt(tr(B1^T X2 B1) + tr(F2 Y2 F2^T)) for H2 (nan for H-infinity) [1].
    filter_treatment : str
        How the W_e state was treated (``"structural"`` or ``"full"``) [-].
    """

    controller: Controller
    scaled: StateSpace
    gamma: float
    gamma_opt: float
    gamma_lo: float
    bisection_steps: int
    spectral_radius: float
    riccati: tuple[RiccatiInfo, ...]
    h2_cost: float
    filter_treatment: str
    history: tuple[tuple[float, bool], ...] = field(default=())


def _physical(plant: GeneralizedPlant, Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray,
              kind: str, gamma: float) -> tuple[Controller, StateSpace]:
    scaled = ss(Ak, Bk, Ck, np.zeros((Ck.shape[0], Bk.shape[1])))
    # e_scale: one scale per measurement (an array for the two of the 2-DOF plant)
    B, D = Bk / plant.e_scale, np.zeros((Ck.shape[0], Bk.shape[1]))
    if Bk.shape[1] == 2:  # the 2-DOF plant measures (r, y_measured)
        return Controller.from_joint(Ak, B, Ck * plant.u_scale, D, kind, gamma), scaled
    ctrl = Controller.from_matrices(A=Ak, B=B, C=Ck * plant.u_scale, D=D, kind=kind,
                                    gamma=gamma)
    return ctrl, scaled


def _check_plant(plant: GeneralizedPlant) -> None:
    if np.any(plant.D11) or np.any(plant.D22):
        raise SynthesisError("the plant needs D11 = 0 and D22 = 0 (strictly proper P and W_e)")
    if not np.allclose(plant.D12.T @ plant.D12, np.eye(plant.D12.shape[1])):
        raise SynthesisError("assumption A3: D12 is not normalized (D12^T D12 != I)")
    if not np.allclose(plant.D21 @ plant.D21.T, np.eye(plant.D21.shape[0])):
        raise SynthesisError("assumption A3: D21 is not normalized (D21 D21^T != I)")


def h2_synthesis(plant: GeneralizedPlant, settings: SynthesisSettings | None = None
                 ) -> SynthesisResult:
    """The optimal H2 controller (29) of Theorem 1.

    Raises
    ------
    SynthesisError
        When a Riccati equation has no stabilizing solution (A2, A4 or A5 fails).
    """
    settings = settings or SynthesisSettings()
    _check_plant(plant)
    A, B1, B2, C1, C2, D12, D21 = (plant.A, plant.B1, plant.B2, plant.C1, plant.C2,
                                   plant.D12, plant.D21)
    try:
        X2, ix = _care("X2", A, B2, C1.T @ C1, D12.T @ D12, C1.T @ D12)  # (27)
        Y2, iy = _filter_riccati("Y2", plant, settings.filter_treatment, None)  # (28)
    except _RiccatiFailure as exc:
        raise SynthesisError(
            f"H2 synthesis (Theorem 1) failed: {exc}; check the assumption report "
            "(A2, A4, A5) and the weights"
        ) from None
    F2 = -(B2.T @ X2 + D12.T @ C1)  # (29)
    L2 = -(Y2 @ C2.T + B1 @ D21.T)
    Ak = A + B2 @ F2 + L2 @ C2
    cost = math.sqrt(max(np.trace(B1.T @ X2 @ B1) + np.trace(F2 @ Y2 @ F2.T), 0.0))
    ctrl, scaled = _physical(plant, Ak, -L2, F2, "h2", cost)
    rho = float(np.max(np.abs(np.linalg.eigvals(X2 @ Y2))))
    return SynthesisResult(ctrl, scaled, cost, float("nan"), float("nan"), 0, rho,
                           (ix, iy), cost, settings.filter_treatment)


def _hinf_at(plant: GeneralizedPlant, gamma: float, treatment: str):
    """Theorem 2 at one gamma: (X, Y, infos, rho) or raise _RiccatiFailure with the reason."""
    A, B1, B2, C1, D12 = plant.A, plant.B1, plant.B2, plant.C1, plant.D12
    g2 = gamma * gamma
    B = np.hstack([B1, B2])
    R = sla.block_diag(-g2 * np.eye(B1.shape[1]), D12.T @ D12)
    S = np.hstack([C1.T @ plant.D11, C1.T @ D12])
    X, ix = _care("Xinf", A, B, C1.T @ C1, R, S)  # (30)
    if ix.min_eig < -1e-9 * max(ix.norm, 1e-300):
        raise _RiccatiFailure("Xinf is not positive semidefinite")
    Y, iy = _filter_riccati("Yinf", plant, treatment, gamma)  # (31)
    if iy.min_eig < -1e-9 * max(iy.norm, 1e-300):
        raise _RiccatiFailure("Yinf is not positive semidefinite")
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y))))
    if rho >= g2:
        raise _RiccatiFailure(f"rho(Xinf Yinf) = {rho:.4g} >= gamma^2 = {g2:.4g}")
    return X, Y, (ix, iy), rho


def hinf_controller(plant: GeneralizedPlant, gamma: float,
                    treatment: str = "structural") -> tuple[Controller, StateSpace, tuple, float]:
    """The central H-infinity controller (32) at a given feasible ``gamma``."""
    _check_plant(plant)
    try:
        X, Y, infos, rho = _hinf_at(plant, gamma, treatment)
    except _RiccatiFailure as exc:
        raise SynthesisError(f"Theorem 2 fails at gamma = {gamma:.6g}: {exc}") from None
    A, B1, B2, C1, C2, D12, D21 = (plant.A, plant.B1, plant.B2, plant.C1, plant.C2,
                                   plant.D12, plant.D21)
    g2 = gamma * gamma
    F = -(B2.T @ X + D12.T @ C1)  # (32)
    L = -(Y @ C2.T + B1 @ D21.T)
    Z = np.linalg.inv(np.eye(plant.n) - Y @ X / g2)
    ZL = Z @ L
    Ak = A + B1 @ B1.T @ X / g2 + B2 @ F + ZL @ (C2 + D21 @ B1.T @ X / g2)
    ctrl, scaled = _physical(plant, Ak, -ZL, F, "hinf", gamma)
    return ctrl, scaled, infos, rho


def hinf_synthesis(plant: GeneralizedPlant, settings: SynthesisSettings | None = None,
                   gamma_start: float | None = None) -> SynthesisResult:
    """Bounded gamma bisection for Theorem 2, then the controller (32) at a backed-off gamma.

    ``gamma_start`` is a known feasible gamma (e.g. the closed-loop H-infinity
    norm of the H2 design) used when ``settings.gamma_max`` is None.

    Raises
    ------
    SynthesisError
        When gamma_max is infeasible (the message names the failing condition)
        or no upper bound is available.
    """
    settings = settings or SynthesisSettings()
    _check_plant(plant)
    treat = settings.filter_treatment
    hi = settings.gamma_max if settings.gamma_max is not None else (
        None if gamma_start is None else 1.01 * gamma_start)
    if hi is None:
        raise SynthesisError("no upper gamma: set synthesis.gamma_max")
    history: list[tuple[float, bool]] = []

    def feasible(g: float) -> tuple[bool, str]:
        try:
            _hinf_at(plant, g, treat)
        except _RiccatiFailure as exc:
            history.append((g, False))
            return False, str(exc)
        history.append((g, True))
        return True, ""

    ok, why = feasible(hi)
    if not ok:
        raise SynthesisError(
            f"infeasible gamma range: Theorem 2 fails at synthesis.gamma_max = {hi:.6g} "
            f"({why}); raise synthesis.gamma_max or set it to null for an automatic bound"
        )
    if settings.gamma_min is not None:
        lo = settings.gamma_min
        lo_ok, _ = feasible(lo)
    else:
        # Bracket from above with an expanding step: try gamma_max * 0.8, then 0.8^2,
        # 0.8^4, ... below the last feasible value, i.e. 0.8, 0.8^3, 0.8^7, 0.8^15 of
        # gamma_max (floor gamma_max * 1e-4, so at most 6 steps).  The automatic
        # gamma_max is 1.01 x the H2 design's norm, usually within 25 % of the optimum,
        # so one test gives a bracket of ratio 1.25 (8 bisection
        # steps to rel_tol 1e-3) instead of the ~4 + 13 that geometric bisection spends
        # from gamma_max * 1e-4.
        floor = hi * 1e-4
        factor = 0.8
        while True:
            lo = max(factor * hi, floor)
            lo_ok, _ = feasible(lo)
            if not lo_ok or lo <= floor:
                break
            hi = lo
            factor *= factor
    if lo_ok:
        hi = lo  # the whole range is feasible: the optimum lies below gamma_min
    else:
        for _ in range(settings.max_iter):
            if hi / lo - 1.0 < settings.rel_tol:
                break
            mid = math.sqrt(lo * hi)
            ok, _ = feasible(mid)
            if ok:
                hi = mid
            else:
                lo = mid
    gamma = hi * (1.0 + settings.backoff)
    ctrl, scaled, infos, rho = hinf_controller(plant, gamma, treat)
    return SynthesisResult(ctrl, scaled, gamma, hi, lo, len(history), rho, infos,
                           float("nan"), treat, tuple(history))


def closed_loop(plant: GeneralizedPlant, K: StateSpace) -> StateSpace:
    """Lower LFT F_l(G, K): w = (r, d, n, s) -> z = (e_hat, u_hat), scaled K (D22 = 0).

    python-control's ``StateSpace.lft``; states (G, K).
    """
    return plant.system().lft(K, plant.B2.shape[1], plant.C2.shape[0])


def closed_loop_norms(plant: GeneralizedPlant, K: StateSpace) -> tuple[float, float, float]:
    """(H2 norm, H-infinity norm, peak frequency [Hz]) of the weighted closed loop."""
    cl = closed_loop(plant, K)
    h2 = h2_norm(cl)
    hinf, fpk = hinf_norm(cl)
    return h2, hinf, fpk
