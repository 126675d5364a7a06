"""Small state-space toolkit for the synthesis: realizations, reductions, norms.

Everything works on plain numpy arrays (A, B, C, D) so that the numerics of
Section 3 are visible and testable.  The norm routines handle the
near-integrator mode of W_e = gamma_e / (s + eps_e): a slow mode that is
uncontrollable or unobservable (PBH test) is deflated before the norm is
computed, so a pole at -1e-8 that cannot be excited does not make the norm
infinite (python-control's ``norm`` treats it as lying on the imaginary axis).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from hystctl.canonical import SIGN_FRACTION, canonical_sign

StateSpace = control.StateSpace
"""The one linear-system type of hystctl: python-control's (continuous time here).

Controllers, plants, weights and the generalized plant are all of this type, so
a user can hand any of them to ``control.bode_plot``, ``control.feedback`` or
``control.sample_system``.  The numerics of Section 3 below work on its A, B, C,
D arrays.
"""


def ss(A, B, C, D) -> StateSpace:
    """A :data:`StateSpace` from array-likes; a system without states is allowed.

    ``A`` may be empty (a static gain D): B and C are then reshaped to (0, m)
    and (p, 0) (units by context).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    D = np.atleast_2d(np.asarray(D, dtype=float))
    n = A.shape[0] if A.size else 0
    A = A.reshape(n, n)
    B = np.asarray(B, dtype=float).reshape(n, D.shape[1])
    C = np.asarray(C, dtype=float).reshape(D.shape[0], n)
    return control.StateSpace(A, B, C, D)


def similarity(sys: StateSpace, T: np.ndarray, Ti: np.ndarray) -> StateSpace:
    """The similarity transform x = T z of ``sys`` (``Ti`` is the inverse of ``T``)."""
    return ss(Ti @ sys.A @ T, Ti @ sys.B, sys.C @ T, sys.D)


def freqresp_of(sys: StateSpace, frequency: np.ndarray) -> np.ndarray:
    """Complex gain of ``sys`` at ``frequency`` [Hz]; shape (len(f), outputs, inputs)."""
    return freqresp(sys.A, sys.B, sys.C, sys.D, frequency)


def freqresp(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
             frequency: np.ndarray) -> np.ndarray:
    """C (j w I - A)^-1 B + D at w = 2 pi f [Hz]; shape (len(f), outputs, inputs)."""
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    return transfer_at(A, B, C, D, 2j * np.pi * f)


def transfer_at(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                points: np.ndarray) -> np.ndarray:
    """C (p I - A)^-1 B + D at complex ``points`` p; shape (len(p), outputs, inputs).

    p = j 2 pi f for a continuous system, p = exp(j 2 pi f dt) for a sampled one.
    Modal evaluation (one eigendecomposition, then O(n) per point) when the
    eigenvector matrix is well conditioned; otherwise batched solves on the
    Hessenberg form.
    """
    w = np.atleast_1d(np.asarray(points, dtype=complex))
    n = A.shape[0]
    out = np.empty((w.size, D.shape[0], D.shape[1]), dtype=complex)
    if n == 0:
        out[:] = D
        return out
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        Cm = C @ V
        Bm = np.linalg.solve(V, B)
        for start in range(0, w.size, 512):
            g = 1.0 / (w[start:start + 512, None] - lam[None, :])
            out[start:start + 512] = np.einsum("on,fn,ni->foi", Cm, g, Bm) + D
        return out
    H, Q = sla.hessenberg(A, calc_q=True)
    Bh, Ch = Q.T @ B, C @ Q
    eye = np.eye(n)
    for start in range(0, w.size, 256):
        ws = w[start:start + 256]
        M = ws[:, None, None] * eye - H
        X = np.linalg.solve(M, np.broadcast_to(Bh, (ws.size,) + Bh.shape))
        out[start:start + 256] = Ch @ X + D
    return out


def series(first: StateSpace, second: StateSpace) -> StateSpace:
    """The cascade ``second * first`` (first's output drives second's input).

    python-control's ``series``: states of ``first``, then of ``second``.
    """
    return control.series(first, second)


def sos_realization(sos: np.ndarray) -> StateSpace:
    """Cascade realization of analog second-order sections (scipy ``output='sos'``).

    Each section (b0 s^2 + b1 s + b2) / (s^2 + a1 s + a2) is realized with the
    state [x1, x2] = [w0 q, s q] / ..., i.e. A = [[0, w0], [-w0, -a1]], whose
    entries are all of the size of the section's natural frequency w0 instead
    of spanning 1 ... w0^2 as the companion form of 'ba' does.  First-order
    rows (a0 = 0) become one state.  The cascade is balanced afterwards by
    :func:`balanced_realization`.
    """
    sos = np.atleast_2d(np.asarray(sos, dtype=float))
    system: StateSpace | None = None
    for b0, b1, b2, a0, a1, a2 in sos:
        if a0 == 0.0:
            if a1 == 0.0:
                raise ValueError("degenerate section with a constant denominator")
            # (b1 s + b2) / (a1 s + a2)
            p = a2 / a1
            d = b1 / a1
            c = b2 / a1 - d * p
            sec = ss([[-p]], [[1.0]], [[c]], [[d]])
        else:
            b0, b1, b2, a1, a2 = b0 / a0, b1 / a0, b2 / a0, a1 / a0, a2 / a0
            w0 = np.sqrt(a2)
            A = np.array([[0.0, w0], [-w0, -a1]])
            # x1 / u = w0 / den, x2 / u = s / den
            C = np.array([[(b2 - b0 * a2) / w0, b1 - b0 * a1]])
            sec = ss(A, [[0.0], [1.0]], C, [[b0]])
        system = sec if system is None else series(system, sec)
    assert system is not None
    return system


def _psd_sqrt_factor(W: np.ndarray) -> np.ndarray:
    """A factor L with L L^T = W for a symmetric positive semidefinite W."""
    vals, vecs = np.linalg.eigh(0.5 * (W + W.T))
    vals = np.clip(vals, 0.0, None)
    return vecs * np.sqrt(vals)


def gramians(sys: StateSpace) -> tuple[np.ndarray, np.ndarray]:
    """Controllability and observability Gramians of a stable system."""
    Wc = sla.solve_continuous_lyapunov(sys.A, -sys.B @ sys.B.T)
    Wo = sla.solve_continuous_lyapunov(sys.A.T, -sys.C.T @ sys.C)
    return Wc, Wo


def balanced_realization(sys: StateSpace) -> tuple[StateSpace, np.ndarray]:
    """Square-root balanced realization of a stable, minimal system.

    Returns the balanced system (equal, diagonal Gramians) and the Hankel
    singular values.  Raises ``ValueError`` for an unstable or non-minimal input.
    """
    if sys.nstates == 0:
        return sys, np.zeros(0)
    if np.max(np.linalg.eigvals(sys.A).real) >= 0:
        raise ValueError("balanced realization needs a stable system")
    Wc, Wo = gramians(sys)
    Lc, Lo = _psd_sqrt_factor(Wc), _psd_sqrt_factor(Wo)
    U, s, Vt = np.linalg.svd(Lo.T @ Lc)
    if s[-1] <= 1e-13 * s[0]:
        raise ValueError("balanced realization needs a minimal system")
    si = 1.0 / np.sqrt(s)
    T = Lc @ Vt.T * si
    Ti = (si[:, None] * U.T) @ Lo.T
    # Each balanced state's sign is arbitrary: fix it by the rule of hystctl.canonical on
    # that state's row of B and column of C together.
    Bb, Cb = Ti @ sys.B, sys.C @ T
    rows = [np.concatenate([Bb[k], Cb[:, k]]) for k in range(T.shape[1])]
    flip = np.array([not np.array_equal(canonical_sign(v), v) for v in rows], dtype=bool)
    sign = np.where(flip, -1.0, 1.0)
    return similarity(sys, T * sign, sign[:, None] * Ti), s


def _clusters(lam: np.ndarray, tol: float) -> list[np.ndarray]:
    order = np.argsort(lam.real + 1e-3 * lam.imag)
    groups: list[list[int]] = []
    for i in order:
        for g in groups:
            ref = lam[g[0]]
            if abs(lam[i] - ref) <= tol * max(1.0, abs(ref)):
                g.append(int(i))
                break
        else:
            groups.append([int(i)])
    return [np.array(g) for g in groups]


def _canonical_phase(U: np.ndarray, Vh: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray]:
    """SVD factors with each of the first ``r`` pairs given one canonical phase.

    A singular pair (u_k, v_k) is defined only up to a unit factor e^(i phi) on u_k and
    its conjugate on v_k.  The first component of v_k whose magnitude is at least
    :data:`hystctl.canonical.SIGN_FRACTION` of its largest is made real and positive
    (for real factors this is the sign rule of :mod:`hystctl.canonical`).
    """
    U, Vh = U.copy(), Vh.copy()
    for k in range(r):
        v = Vh[k]
        mag = np.abs(v)
        j = int(np.flatnonzero(mag >= SIGN_FRACTION * mag.max())[0])
        phase = v[j] / mag[j]
        Vh[k] = v * np.conj(phase)
        U[:, k] = U[:, k] * phase
    return U, Vh


def minimal_realization(sys: StateSpace, tol: float = 1e-8,
                        cluster_tol: float = 1e-7) -> StateSpace:
    """Minimal realization by residues (Gilbert's method), scale-free per mode.

    In modal coordinates the poles are grouped into clusters of equal
    eigenvalues (relative ``cluster_tol``); a semisimple cluster at lambda
    contributes R / (s - lambda) with residue R = C_c B_c, and its minimal
    order is rank(R).  The rank is decided per cluster, relative to
    ||C_c|| ||B_c||, so a slow or small mode is never confused with a missing
    one (the failure of a global relative tolerance).  The result is real,
    with 2x2 blocks for complex pairs.  Falls back to
    python-control's ``minreal`` (slycot's staircase, TB01PD) when A is defective
    (ill-conditioned eigenvectors), where residues are not defined.
    """
    if sys.nstates == 0:
        return sys
    lam, V = np.linalg.eig(sys.A)
    if np.linalg.cond(V) > 1e10:
        return control.minreal(sys, tol, verbose=False)
    Bm = np.linalg.solve(V, sys.B.astype(complex))
    Cm = sys.C @ V
    blocks_A, blocks_B, blocks_C = [], [], []
    clusters = _clusters(lam, cluster_tol)
    # Canonical order (hystctl.canonical): by real part, then imaginary part, stably.
    means = np.array([lam[g].mean() for g in clusters])
    for k in np.lexsort((means.imag, means.real)) if clusters else []:
        g = clusters[k]
        mu = lam[g].mean()
        if mu.imag < -1e-12 * max(1.0, abs(mu)):
            continue  # the conjugate cluster carries it
        Bc, Cc = Bm[g], Cm[:, g]
        R = Cc @ Bc
        scale = np.linalg.norm(Cc, 2) * np.linalg.norm(Bc, 2)
        if scale == 0:
            continue
        U, S, Vh = np.linalg.svd(R)
        r = int(np.sum(S > tol * scale))
        if r == 0:
            continue
        U, Vh = _canonical_phase(U, Vh, r)
        sq = np.sqrt(S[:r])
        Cr = U[:, :r] * sq
        Br = sq[:, None] * Vh[:r]
        if abs(mu.imag) <= 1e-12 * max(1.0, abs(mu)):
            blocks_A.append(mu.real * np.eye(r))
            blocks_B.append(Br.real)
            blocks_C.append(Cr.real)
        else:
            sg, om = mu.real, mu.imag
            eye = np.eye(r)
            blocks_A.append(np.block([[sg * eye, -om * eye], [om * eye, sg * eye]]))
            blocks_B.append(np.vstack([Br.real, Br.imag]))
            blocks_C.append(np.hstack([2 * Cr.real, -2 * Cr.imag]))
    if not blocks_A:
        return ss(np.zeros((0, 0)), np.zeros((0, sys.ninputs)),
                  np.zeros((sys.noutputs, 0)), sys.D)
    return ss(sla.block_diag(*blocks_A), np.vstack(blocks_B), np.hstack(blocks_C), sys.D)


def deflate_slow_modes(sys: StateSpace, rate: float = 1e-5,
                       pbh_tol: float = 1e-7) -> tuple[StateSpace, int]:
    """Remove near-imaginary-axis modes that do not reach the input-output map.

    A mode with |Re lambda| < ``rate`` * max(1, |lambda|) whose PBH test shows it
    uncontrollable (w^T B ~ 0 for its left eigenvector w) or unobservable
    (C v ~ 0 for its right eigenvector v) is projected out; the transfer
    function is unchanged.  Returns the reduced system and the number of modes
    removed.  This is how the closed loop's W_e error mode at -eps_e (exactly
    decoupled from w, see :mod:`hystctl.control.synthesis`) is handled.
    """
    removed = 0
    cur = sys
    for _ in range(sys.nstates):
        if cur.nstates == 0:
            break
        lam, vl, vr = sla.eig(cur.A, left=True, right=True)
        slow = np.where(np.abs(lam.real) < rate * np.maximum(1.0, np.abs(lam)))[0]
        done = True
        bn = max(np.linalg.norm(cur.B, 2), 1e-300)
        cn = max(np.linalg.norm(cur.C, 2), 1e-300)
        for i in slow:
            if abs(lam[i].imag) > 0:
                continue  # only real slow modes occur here (weight poles near 0)
            w = np.real(vl[:, i])
            v = np.real(vr[:, i])
            w /= np.linalg.norm(w)
            v /= np.linalg.norm(v)
            if np.linalg.norm(w @ cur.B) < pbh_tol * bn:
                # uncontrollable: w^T x stays 0; keep the complement of w
                Q = sla.null_space(w[None, :])
                cur = ss(Q.T @ cur.A @ Q, Q.T @ cur.B, cur.C @ Q, cur.D)
            elif np.linalg.norm(cur.C @ v) < pbh_tol * cn:
                # unobservable: span(v) is invariant and invisible; quotient it out
                Q = sla.null_space(v[None, :])
                P = np.linalg.solve(np.hstack([v[:, None], Q]), np.eye(cur.nstates))[1:]
                cur = ss(P @ cur.A @ Q, P @ cur.B, cur.C @ Q, cur.D)
            else:
                continue
            removed += 1
            done = False
            break
        if done:
            break
    return cur, removed


def h2_norm(sys: StateSpace) -> float:
    """H2 norm (25) of a stable, strictly proper system (slow invisible modes deflated)."""
    red, _ = deflate_slow_modes(sys)
    if red.nstates == 0:
        return 0.0 if not np.any(red.D) else float("inf")
    if np.any(np.abs(red.D) > 0):
        return float("inf")
    if np.max(np.linalg.eigvals(red.A).real) >= 0:
        return float("inf")
    lam, V = np.linalg.eig(red.A)
    if np.linalg.cond(V) < 1e8:
        # modal Gramian: Wc_ij = -(b_i b_j^H) / (l_i + conj(l_j)); exact, and free of
        # scipy's "eigenvalue pair sums to zero" perturbation for the lightly damped
        # 1 Hz band-pass poles.
        Bm = np.linalg.solve(V, red.B)
        Cm = red.C @ V
        Wc = -(Bm @ Bm.conj().T) / (lam[:, None] + lam.conj()[None, :])
        return float(np.sqrt(max(np.trace(Cm @ Wc @ Cm.conj().T).real, 0.0)))
    Wc = sla.solve_continuous_lyapunov(red.A, -red.B @ red.B.T)
    return float(np.sqrt(max(np.trace(red.C @ Wc @ red.C.T), 0.0)))


def hinf_norm(sys: StateSpace, rel_tol: float = 1e-6,
              max_iter: int = 60) -> tuple[float, float]:
    """H-infinity norm (26) by the Hamiltonian level-set method (Bruinsma-Steinbuch).

    Slow modes invisible at the input-output map are deflated first.  Returns
    (norm, peak frequency [Hz]); inf for an unstable system.  The iteration is
    bounded by ``max_iter``.
    """
    red, _ = deflate_slow_modes(sys)
    A, B, C, D = red.A, red.B, red.C, red.D
    if red.nstates == 0:
        return float(np.linalg.norm(D, 2)), 0.0
    lam = np.linalg.eigvals(A)
    if np.max(lam.real) >= 0:
        return float("inf"), 0.0
    # Start from the largest of: D, gain at 0, at the pole frequencies.
    cand = np.concatenate([[0.0], np.abs(lam.imag) / (2 * np.pi),
                           np.abs(lam) / (2 * np.pi)])
    gains = [np.linalg.norm(g, 2) for g in freqresp(A, B, C, D, cand)]
    k = int(np.argmax(gains))
    lo, f_peak = float(gains[k]), float(cand[k])
    lo = max(lo, float(np.linalg.norm(D, 2)))
    for _ in range(max_iter):
        g = (1.0 + 2.0 * rel_tol) * lo
        R = g * g * np.eye(D.shape[1]) - D.T @ D
        Ri = np.linalg.inv(R)
        Ah = A + B @ Ri @ D.T @ C
        Qh = C.T @ (np.eye(D.shape[0]) + D @ Ri @ D.T) @ C
        Hm = np.block([[Ah, B @ Ri @ B.T], [-Qh, -Ah.T]])
        ev = np.linalg.eigvals(Hm)
        scale = max(np.abs(ev).max(), 1.0)
        on_axis = np.sort(np.abs(ev[np.abs(ev.real) < 1e-9 * scale].imag))
        on_axis = np.unique(np.round(on_axis, 12))
        if on_axis.size < 2:
            return g, f_peak
        mids = 0.5 * (on_axis[:-1] + on_axis[1:])
        resp = freqresp(A, B, C, D, mids / (2 * np.pi))
        gains = [np.linalg.norm(r, 2) for r in resp]
        k = int(np.argmax(gains))
        if gains[k] <= lo * (1 + rel_tol):
            return g, f_peak
        lo, f_peak = float(gains[k]), float(mids[k] / (2 * np.pi))
    return (1.0 + 2.0 * rel_tol) * lo, f_peak


def grid_peak(sys: StateSpace, frequency: np.ndarray) -> tuple[float, float]:
    """Largest singular value over a frequency grid [Hz] and where it occurs."""
    resp = freqresp_of(sys, frequency)
    s = np.linalg.svd(resp, compute_uv=False)[:, 0]
    k = int(np.argmax(s))
    return float(s[k]), float(np.asarray(frequency)[k])


# --------------------------------------------------------------------------------------
# The feedback loop (P, K) with u = K e, e = r - y: the one interconnection and the one
# discretization that the analysis and the closed-loop simulation share
# --------------------------------------------------------------------------------------
def as_statespace(system, what: str, error: type[Exception]) -> StateSpace:
    """``system`` (a python-control or scipy system, or an (A, B, C, D) tuple) checked.

    Raises ``error`` with one line naming ``what`` when the shapes disagree or an
    entry is not finite.
    """
    try:
        if hasattr(system, "A"):
            mats = (system.A, system.B, system.C, system.D)
        else:
            mats = tuple(system)
        a, b, c, d = (np.atleast_2d(np.asarray(m, dtype=float)) for m in mats)
    except (TypeError, ValueError) as exc:
        raise error(f"{what}: not a state-space system ({exc})") from None
    if getattr(system, "dt", 0) not in (0, None):
        raise error(f"{what}: a discrete-time system (dt = {system.dt}); give the "
                    "continuous-time one")
    n = a.shape[0] if a.size else 0
    if n == 0:
        a, b, c = np.zeros((0, 0)), np.zeros((0, d.shape[1])), np.zeros((d.shape[0], 0))
    if a.shape != (n, n) or b.shape[0] != n or c.shape[1] != n:
        raise error(f"{what}: inconsistent state-space shapes A {a.shape}, B {b.shape}, "
                    f"C {c.shape}")
    if d.shape != (c.shape[0], b.shape[1]):
        raise error(f"{what}: D has shape {d.shape}; expected ({c.shape[0]}, {b.shape[1]})")
    if not all(np.all(np.isfinite(m)) for m in (a, b, c, d)):
        raise error(f"{what}: state-space matrices contain NaN or inf")
    return ss(a, b, c, d)


def zoh(sys: StateSpace, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretization (exp(A dt), int_0^dt exp(A s) ds B) at step dt [s].

    python-control's ``sample_system`` (scipy's ``cont2discrete``: one matrix
    exponential of [[A, B], [0, 0]] dt).
    """
    if sys.nstates == 0:
        return np.zeros((0, 0)), np.zeros((0, sys.ninputs))
    d = control.sample_system(sys, dt, "zoh")
    return d.A, d.B


def feedback_loop(plant: StateSpace, controller: StateSpace) -> StateSpace:
    """The loop u = K e, e = r - y, y = P u: the sensitivity S, r -> e, continuous time.

    States (plant, controller); P strictly proper (D_P = 0) as (21) is.
    """
    Ap, Bp, Cp = plant.A, plant.B, plant.C
    Ak, Bk, Ck, Dk = controller.A, controller.B, controller.C, controller.D
    A = np.block([[Ap - Bp @ Dk @ Cp, Bp @ Ck], [-Bk @ Cp, Ak]])
    B = np.vstack([Bp @ Dk, Bk])
    C = np.hstack([-Cp, np.zeros((Cp.shape[0], Ak.shape[0]))])
    return ss(A, B, C, np.eye(Cp.shape[0]))


def sampled_feedback_loop(
    plant: StateSpace, controller: StateSpace, dt: float
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray], tuple[np.ndarray, ...]]:
    """The loop with P and K both ZOH-sampled at step ``dt`` [s], as the simulation runs it.

    x+ = Ap x + Bp u, xk+ = Ak xk + Bk (r - Cp x), u = Ck xk + Dk (r - Cp x).

    Returns
    -------
    A_loop : ndarray
        State matrix of the sampled loop, states (plant, controller) [1].
    plant_d : tuple
        (Ap, Bp) of the sampled plant.
    controller_d : tuple
        (Ak, Bk, Ck, Dk) of the sampled controller.
    """
    ap, bp = zoh(plant, dt)
    ak, bk = zoh(controller, dt)
    cp, ck, dk = plant.C, controller.C, controller.D
    top = np.hstack([ap - bp @ dk @ cp, bp @ ck])
    bottom = np.hstack([-bk @ cp, ak])
    return np.vstack([top, bottom]), (ap, bp), (ak, bk, ck, dk)
