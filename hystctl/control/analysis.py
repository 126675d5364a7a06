"""Closed-loop analysis: sensitivities (34)-(35), margins, norms and stability.

With the plant P of (21) (M [A/m] -> y [m]) and the controller K (e [m] -> u [A/m]):

.. math:: S = (I + P K)^{-1}, \\qquad S_d = (I + P K)^{-1} P.      # (34), (35)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hystctl.control.controller import Controller
from hystctl.control.plant import GeneralizedPlant, plant_system
from hystctl.control.statespace import (
    StateSpace,
    feedback_loop,
    freqresp_of,
    grid_peak,
    h2_norm,
    hinf_norm,
    sampled_feedback_loop,
    transfer_at,
)
from hystctl.control.synthesis import closed_loop
from hystctl.transducer import TransducerParameters


def frequency_grid(f_min: float = 1e-2, f_max: float = 1e4, n: int = 4000) -> np.ndarray:
    """Log-spaced analysis grid [Hz] with 1 Hz and 60 Hz included exactly."""
    return np.unique(np.concatenate([np.logspace(np.log10(f_min), np.log10(f_max), n),
                                     [1.0, 60.0]]))


def sensitivities(transducer: TransducerParameters, controller: Controller,
                  frequency: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S, S_d, L = P K) at ``frequency`` [Hz]; S [1], S_d [m per A/m], L [1]."""
    P = transducer.frequency_response(frequency)
    K = controller.frequency_response(frequency)[:, 0, 0]
    L = P * K
    S = loop_sensitivity(L)
    return S, S * P, L  # (35)


def loop_sensitivity(L: np.ndarray | complex) -> np.ndarray | complex:
    """S = 1 / (1 + L) of the loop gain L = P K (34) [1]; T = 1 - S."""
    return 1.0 / (1.0 + L)


def response_at(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                frequency: float) -> complex:
    """SISO frequency response C (j w I - A)^-1 B + D at one ``frequency`` [Hz], by a
    direct solve (exact to the solve's round-off, also where the modal evaluation of
    the grid is not)."""
    s = 2j * np.pi * frequency
    A = np.atleast_2d(A)
    x = np.linalg.solve(s * np.eye(A.shape[0]) - A, np.atleast_2d(B))
    return complex((np.atleast_2d(C) @ x + np.atleast_2d(D))[0, 0])


def sensitivity(transducer: TransducerParameters, controller: Controller,
                frequency: float) -> complex:
    """S = 1 / (1 + P K) (:func:`loop_sensitivity`) of the linear loop at one
    ``frequency`` [Hz], P (21) and K by :func:`response_at`; T = 1 - S [1]."""
    p = response_at(*transducer.state_space(), frequency)
    k = response_at(controller.A, controller.B, controller.C, controller.D, frequency)
    return complex(loop_sensitivity(p * k))


def _zero_crossing(y0: float, y1: float) -> float:
    """Fraction t in [0, 1] of the step from y0 to y1 where the linear interpolant is 0."""
    return y0 / (y0 - y1)


def margins(L: np.ndarray, frequency: np.ndarray) -> dict[str, float]:
    """Gain and phase margins of the loop L = P K from its response on a dense grid.

    Returns gain_margin_db (smallest in magnitude over the -180 deg crossings; inf if
    none), phase_margin_deg (smallest over the |L| = 1 crossings) and their frequencies
    [Hz].  Because the controllers are open-loop unstable the loop is conditionally
    stable, with a margin on each side: gain_margin_lower_db (< 0: the gain reduction,
    in dB, that destabilizes the loop; the negative margin closest to 0, -inf if none)
    and gain_margin_upper_db (> 0: the gain increase that destabilizes it; inf if
    none), each with its frequency [Hz].  gain_margin_db is the one of the two nearer
    0 dB.  Crossings are located by linear interpolation between grid points.
    """
    mag = np.abs(L)
    ph = np.unwrap(np.angle(L))
    out = {"gain_margin_db": float("inf"), "gain_crossover_hz": float("nan"),
           "phase_margin_deg": float("inf"), "phase_crossover_hz": float("nan"),
           "gain_margin_lower_db": float("-inf"), "gain_margin_lower_hz": float("nan"),
           "gain_margin_upper_db": float("inf"), "gain_margin_upper_hz": float("nan")}
    lm = np.log(mag)
    for i in np.where(np.sign(lm[:-1]) != np.sign(lm[1:]))[0]:
        t = _zero_crossing(lm[i], lm[i + 1])
        phase = ph[i] + t * (ph[i + 1] - ph[i])
        pm = (np.degrees(phase) + 180.0) % 360.0
        pm = pm - 360.0 if pm > 180.0 else pm
        if abs(pm) < abs(out["phase_margin_deg"]):
            out["phase_margin_deg"] = float(pm)
            out["phase_crossover_hz"] = float(frequency[i] + t * (frequency[i + 1] - frequency[i]))
    # phase crossings of -180 deg (mod 360)
    shifted = (ph + np.pi) / (2 * np.pi)
    k = np.floor(shifted)
    for i in np.where(k[:-1] != k[1:])[0]:
        target = max(k[i], k[i + 1]) * 2 * np.pi - np.pi
        t = (target - ph[i]) / (ph[i + 1] - ph[i])
        g = mag[i] * (mag[i + 1] / mag[i]) ** t
        gm = -20 * np.log10(g)
        fc = float(frequency[i] + t * (frequency[i + 1] - frequency[i]))
        if abs(gm) < abs(out["gain_margin_db"]):
            out["gain_margin_db"] = float(gm)
            out["gain_crossover_hz"] = fc
        if gm < 0 and gm > out["gain_margin_lower_db"]:
            out["gain_margin_lower_db"] = float(gm)
            out["gain_margin_lower_hz"] = fc
        if gm >= 0 and gm < out["gain_margin_upper_db"]:
            out["gain_margin_upper_db"] = float(gm)
            out["gain_margin_upper_hz"] = fc
    return out


def physical_loop(transducer: TransducerParameters, controller: Controller) -> StateSpace:
    """The physical loop (P, K) with u = K e, e = r - y: r -> e (S) as a state-space model."""
    return feedback_loop(plant_system(transducer), controller.system)


def sampled_loop(transducer: TransducerParameters, controller: Controller, rate: float,
                 frequency: np.ndarray) -> tuple[float, np.ndarray]:
    """The loop with P and K both sampled by a zero-order hold at ``rate`` [Hz].

    This is how the closed-loop simulation runs the controller (ZOH-sampled K,
    plant (21) advanced exactly over each sample): x+ = Ap x + Bp u,
    xk+ = Ak xk + Bk (r - Cp x), u = Ck xk + Dk (r - Cp x).

    Returns
    -------
    radius : float
        Spectral radius of the sampled loop (stable when < 1) [1].  Slow
        continuous modes map close to 1 (the 1 Hz W_r mode at ~-0.4 1/s gives
        1 - 2e-5 at 20 kHz), so the robustness measure is the second output.
    S : ndarray
        |S(e^{j 2 pi f / rate})| of the sampled loop at the grid points below
        the Nyquist frequency (the others are NaN) [1].
    """
    dt = 1.0 / rate
    plant = plant_system(transducer)
    loop, (ap, bp), (ak, bk, ck, dk) = sampled_feedback_loop(plant, controller.system, dt)
    Cp = plant.C
    radius = float(np.max(np.abs(np.linalg.eigvals(loop))))
    f = np.asarray(frequency, dtype=float)
    S = np.full(f.shape, np.nan)
    below = f < 0.5 * rate
    z = np.exp(2j * np.pi * f[below] * dt)

    Lz = (transfer_at(ap, bp, Cp, np.zeros((1, 1)), z)[:, 0, 0]
          * transfer_at(ak, bk, ck, dk, z)[:, 0, 0])
    S[below] = np.abs(1.0 / (1.0 + Lz))
    return radius, S


@dataclass(frozen=True, eq=False)
class LoopAnalysis:
    """Closed-loop figures of merit.

    Attributes
    ----------
    stable : bool
        All closed-loop eigenvalues have Re < 0 [-].
    spectral_abscissa : float
        max Re of the closed-loop eigenvalues [1/s] (-eps_e: the W_e error mode).
    h2_norm, hinf_norm : float
        Weighted closed-loop norms ||T_zw||_2, ||T_zw||_inf [1] (norm routines).
    hinf_peak_hz : float
        Where the H-infinity norm peaks [Hz].
    hinf_grid : float
        max sigma(T_zw) on the dense grid [1] (independent of the Hamiltonian method).
    S_1hz, S_60hz : float
        |S| at 1 Hz and 60 Hz [1].
    Sd_max_0_350 : float
        max |S_d| over 0-350 Hz [m per A/m].
    Sd_attenuation_0_350_db : float
        Deprecated alias of ``max_Sd_over_P_0_350_db`` (same value), kept for
        readers of earlier results; read the new name.  The old name is
        misleading: positive means amplification, not attenuation [dB].
    max_Sd_over_P_0_350_db : float
        max over 0-350 Hz of |S_d| / |P| (= |S| there), in dB: > 0 means d reaches e
        amplified relative to the open loop somewhere in the band [dB].
    Sd_over_P_peak_hz : float
        Where that maximum occurs [Hz].
    Sd_attenuated_below_hz : float
        |S_d| / |P| < 1 from the lowest grid frequency up to this frequency (its first
        crossing of 0 dB; inf if it stays below 1 over the whole grid) [Hz].
    max_Sd_0_350_db : float
        max |S_d| over 0-350 Hz in dB re 1 m per A/m (the absolute scale of Figures
        18b / 22b) [dB].
    margins : dict
        gain margins [dB] (``gain_margin_db``: the smaller in magnitude; and both sides,
        ``gain_margin_lower_db`` < 0 and ``gain_margin_upper_db`` > 0), phase margin
        [deg] and the crossover frequencies [Hz] (see :func:`margins`).
    max_S_db : float
        max |S| over the analysis grid [dB].
    delay_margin_s : float
        Phase margin / (2 pi x its crossover frequency): the loop delay that
        destabilizes it [s].
    sample_rate : float
        Rate of the sampled-loop check [Hz] (the simulation's control rate).
    sampled_radius : float
        Spectral radius of the ZOH-sampled loop at ``sample_rate`` (< 1: stable) [1].
    sampled_max_S_db : float
        max |S| of the sampled loop below the Nyquist frequency [dB].
    frequency, S, Sd, L, sigma_T : ndarray
        Responses on the grid [Hz], [1], [m per A/m], [1], [1].
    """

    stable: bool
    spectral_abscissa: float
    h2_norm: float
    hinf_norm: float
    hinf_peak_hz: float
    hinf_grid: float
    S_1hz: float
    S_60hz: float
    Sd_max_0_350: float
    Sd_attenuation_0_350_db: float
    max_Sd_over_P_0_350_db: float
    Sd_over_P_peak_hz: float
    Sd_attenuated_below_hz: float
    max_Sd_0_350_db: float
    margins: dict
    max_S_db: float
    delay_margin_s: float
    sample_rate: float
    sampled_radius: float
    sampled_max_S_db: float
    frequency: np.ndarray
    S: np.ndarray
    Sd: np.ndarray
    L: np.ndarray
    sigma_T: np.ndarray


def analyze(transducer: TransducerParameters, plant: GeneralizedPlant, controller: Controller,
            K_scaled: StateSpace, frequency: np.ndarray | None = None,
            sample_rate: float = 20000.0) -> LoopAnalysis:
    """Everything Section 4 reports about a design, from one controller, plus its
    robustness: delay margin and the loop ZOH-sampled at ``sample_rate`` [Hz]."""
    f = frequency_grid() if frequency is None else np.asarray(frequency, dtype=float)
    S, Sd, L = sensitivities(transducer, controller, f)
    cl = closed_loop(plant, K_scaled)
    ev = np.linalg.eigvals(cl.A)
    loop = physical_loop(transducer, controller)
    ev_loop = np.linalg.eigvals(loop.A)
    absc = float(max(ev.real.max(), ev_loop.real.max()))
    sig = np.linalg.svd(freqresp_of(cl, f), compute_uv=False)[:, 0]
    hinf, fpk = hinf_norm(cl)
    fine = np.linspace(max(fpk * 0.98, 0.0), fpk * 1.02 + 1e-9, 201)
    g_peak = max(float(sig.max()), grid_peak(cl, fine)[0])
    band = f <= 350.0
    ratio_all = np.abs(S)  # |S_d| / |P| = |S|, since S_d = S P (35)
    ratio = ratio_all[band]
    k_peak = int(np.argmax(ratio))
    above = np.where(ratio_all >= 1.0)[0]
    if above.size == 0:
        f_att = float("inf")
    elif above[0] == 0:
        f_att = float(f[0])
    else:  # log-linear interpolation of the first 0 dB crossing
        i = int(above[0]) - 1
        t = _zero_crossing(np.log(ratio_all[i]), np.log(ratio_all[i + 1]))
        f_att = float(f[i] + t * (f[i + 1] - f[i]))
    m = margins(L, f)
    delay = (np.radians(m["phase_margin_deg"]) / (2 * np.pi * m["phase_crossover_hz"])
             if np.isfinite(m["phase_crossover_hz"]) else float("inf"))
    radius, S_sampled = sampled_loop(transducer, controller, sample_rate, f)
    return LoopAnalysis(
        stable=bool(absc < 0), spectral_abscissa=absc,
        h2_norm=h2_norm(cl), hinf_norm=hinf, hinf_peak_hz=fpk, hinf_grid=g_peak,
        S_1hz=float(np.abs(sensitivities(transducer, controller, np.array([1.0]))[0][0])),
        S_60hz=float(np.abs(sensitivities(transducer, controller, np.array([60.0]))[0][0])),
        Sd_max_0_350=float(np.abs(Sd[band]).max()),
        Sd_attenuation_0_350_db=float(20 * np.log10(ratio[k_peak])),
        max_Sd_over_P_0_350_db=float(20 * np.log10(ratio[k_peak])),
        Sd_over_P_peak_hz=float(f[band][k_peak]),
        Sd_attenuated_below_hz=f_att,
        max_Sd_0_350_db=float(20 * np.log10(np.abs(Sd[band]).max())),
        margins=m, max_S_db=float(20 * np.log10(np.abs(S).max())),
        delay_margin_s=float(delay), sample_rate=float(sample_rate),
        sampled_radius=radius,
        sampled_max_S_db=float(20 * np.log10(np.nanmax(S_sampled))),
        frequency=f, S=S, Sd=Sd, L=L, sigma_T=sig,
    )
