"""A fourth hysteresis family, for tests only: a Stoner-Wohlfarth ensemble.

Data the diagnosis was never developed on (the sweep's families are the HEM, Jiles-
Atherton and Bouc-Wen; this module is not in the package and no diagnosis code was
tuned on it).  Hysteresis here comes from coherent rotation, not from relays, pinning
or a Bouc-Wen law: each single-domain particle with uniaxial anisotropy field H_K and
easy axis at angle psi to the field has the reduced energy

    e(theta) = sin(theta)^2 / 2 - h cos(theta - psi),    h = H_e / H_K,

(Stoner & Wohlfarth, Phil. Trans. R. Soc. A 240, 1948, doi:10.1098/rsta.1948.0007) and
its moment sits in the local minimum reached from its last one: Newton's step where
e'' > 0, a bounded descent step where not (past its switching field the minimum it was
in is gone and the moment rolls into the other).  M = M_s sum_p w_p cos(theta_p - psi_p)
over an isotropic ensemble (cos psi by 16-point Gauss-Legendre on [0, 1], the half
sphere the field's symmetry leaves) and a lognormal H_K (32 quantile points, log-sigma
U(0.2, 0.5)); its coercive field is about 0.48 H_K, drawn log-uniformly 10 A/m - 50
kA/m as in the Bouc-Wen family.

Effects (counterparts of the catalogue's, with no code shared with the diagnosis's
models): ``rate_dependence`` -- a classical dynamic field, the particles see
H_e = H - k_cl dM/dt, solved each sample by the Illinois method (the residual rises strictly
in H_e); ``sensor_delay`` -- M read at t - tau_d; ``sensor_offset`` -- M + offset.  Each
effect's strength is scaled until its RMS change of M is the drawn target (1.5-3 noise
sigmas, as the sweep's), on the drives, noise and lab conditions of the sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from scipy.special import ndtri

from hystctl.diagnosis.generators.conditions import LabConditions, conditions_rng, record
from hystctl.diagnosis.loops import ar1_noise
from hystctl.diagnosis.synthetic import drives
from hystctl.measurements import Experiment

#: Effects this family can hide [-].
EFFECTS = ("none", "rate_dependence", "sensor_delay", "sensor_offset")


@numba.njit(cache=False)  # a test helper: compiled per session, no cache files
def _settle(theta, psi, h):
    """Move ``theta`` to the local minimum of e reached from it at reduced field ``h``."""
    for _ in range(400):
        d = theta - psi
        g = math.sin(theta) * math.cos(theta) + h * math.sin(d)
        c = math.cos(2.0 * theta) + h * math.cos(d)
        if c > 1e-9:
            step = -g / c
        else:
            step = -0.05 if g > 0 else 0.05
        if step > 0.2:
            step = 0.2
        elif step < -0.2:
            step = -0.2
        theta += step
        if abs(step) < 1e-13 and c > 0:
            break
    return theta


@numba.njit(cache=False)  # a test helper: compiled per session, no cache files
def _moment(thetas, psis, hks, weights, field):
    """Advance every particle to ``field`` [A/m] (in place); return sum w cos(theta - psi)."""
    s = 0.0
    for p in range(thetas.size):
        thetas[p] = _settle(thetas[p], psis[p], field / hks[p])
        s += weights[p] * math.cos(thetas[p] - psis[p])
    return s


@numba.njit(cache=False)  # a test helper: compiled per session, no cache files
def _trajectory(thetas, psis, hks, weights, ms, fields, dts, classical, out):
    """M along ``fields``; with ``classical`` > 0 the particles see H - k dM/dt."""
    m_prev = ms * _moment(thetas, psis, hks, weights, fields[0])
    out[0] = m_prev
    he_prev = fields[0]
    trial = thetas.copy()
    for k in range(1, fields.size):
        h = fields[k]
        if classical <= 0.0 or dts[k] <= 0.0:
            m_prev = ms * _moment(thetas, psis, hks, weights, h)
            out[k] = m_prev
            continue
        # the residual he - h + k (M(he) - M_prev) / dt rises in he: Illinois regula falsi
        # between he_prev (residual he_prev - h) and h (residual k (M(h) - M_prev) / dt)
        a, fa = he_prev, he_prev - h
        trial[:] = thetas
        b = h
        fb = classical * (ms * _moment(trial, psis, hks, weights, h) - m_prev) / dts[k]
        side = 0
        x = b
        for _ in range(100):
            if fb == fa or abs(b - a) <= 1e-13 * (abs(h) + abs(he_prev) + 1e-300):
                break
            x = (a * fb - b * fa) / (fb - fa)
            trial[:] = thetas
            fx = x - h + classical * (ms * _moment(trial, psis, hks, weights, x)
                                      - m_prev) / dts[k]
            if fx == 0.0:
                break
            if (fx > 0.0) == (fb > 0.0):
                b, fb = x, fx
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa = x, fx
                if side == 1:
                    fb *= 0.5
                side = 1
        he_prev = x
        m_prev = ms * _moment(thetas, psis, hks, weights, he_prev)
        out[k] = m_prev


@dataclass(frozen=True)
class Ensemble:
    """A Stoner-Wohlfarth ensemble: M_s [A/m], the particles' psi [rad], H_K [A/m] and
    weights [1] (summing to 1), and k_cl [s] of the dynamic field."""

    saturation: float
    psi: np.ndarray
    anisotropy: np.ndarray
    weights: np.ndarray
    classical: float = 0.0

    def magnetization(self, field: np.ndarray, time: np.ndarray) -> np.ndarray:
        """M [A/m] along ``field`` [A/m], from negative saturation (theta = pi)."""
        field = np.ascontiguousarray(field, dtype=float)
        dts = np.concatenate([[0.0], np.diff(np.asarray(time, dtype=float))])
        thetas = np.full(self.psi.size, math.pi)
        out = np.empty_like(field)
        _trajectory(thetas, self.psi, self.anisotropy, self.weights, self.saturation,
                    field, dts, self.classical, out)
        return out


def random_ensemble(rng: np.random.Generator, coercive_range=(10.0, 5.0e4),
                    saturation_range=(3.0e4, 3.0e6)) -> tuple[Ensemble, float]:
    """An ensemble at a log-uniform scale and the major-loop amplitude [A/m]."""
    def loguniform(lo, hi):
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))

    hc, ms = loguniform(*coercive_range), loguniform(*saturation_range)
    spread = float(rng.uniform(0.2, 0.5))
    x, wx = np.polynomial.legendre.leggauss(16)
    cos_psi, w_psi = 0.5 * (x + 1.0), 0.5 * wx
    q = (np.arange(32) + 0.5) / 32.0
    hk = (hc / 0.48) * np.exp(spread * ndtri(q))
    psi = np.repeat(np.arccos(cos_psi), hk.size)
    weights = np.repeat(w_psi, hk.size) / hk.size
    amplitude = float(rng.uniform(1.8, 2.6)) * hc / 0.48
    return Ensemble(ms, psi, np.tile(hk, cos_psi.size), weights / weights.sum()), amplitude


def _steepest(ens: Ensemble, amplitude: float) -> float:
    h = amplitude * np.concatenate([np.linspace(0.0, -1.0, 200), np.linspace(-1.0, 1.0, 801)])
    m = ens.magnetization(h, np.arange(h.size, dtype=float))[200:]
    return float(abs(h[200:][int(np.argmax(np.gradient(m, h[200:])))]))


@dataclass(frozen=True)
class SWDataset:
    """The 7 files, the hidden effect and its strength [SI]."""

    experiments: list
    effect: str
    strength: dict


def _truth(ens: Ensemble, conds, clean: list[np.ndarray], effect: str, s: float
           ) -> list[np.ndarray]:
    """M of every drive with ``effect`` at strength ``s`` (``clean``: M without it)."""
    if effect == "rate_dependence":
        dyn = Ensemble(ens.saturation, ens.psi, ens.anisotropy, ens.weights, s)
        return [dyn.magnetization(h, t) for _, t, h, _, _ in conds]
    if effect == "sensor_delay":
        return [np.interp(t - s, t, m, left=m[0])
                for (_, t, _, _, _), m in zip(conds, clean, strict=True)]
    if effect == "sensor_offset":
        return [m + s for m in clean]
    return clean


def generate(effect: str = "none", seed: int = 0, noise_level: float = 0.003,
             conditions: LabConditions = LabConditions(), samples_per_cycle: int = 600,
             noise: str = "white") -> SWDataset:
    """A 7-file Stoner-Wohlfarth set with ``effect`` hidden (module docstring)."""
    if effect not in EFFECTS:
        raise ValueError(f"effect = {effect!r}; use one of {', '.join(EFFECTS)}")
    rng = np.random.default_rng([seed, 47])
    ens, amplitude = random_ensemble(rng)
    dwell = min(1.1 * _steepest(ens, amplitude), amplitude / 1.5)
    conds = drives(amplitude, samples_per_cycle, dwell)
    clean = [ens.magnetization(h, t) for _, t, h, _, _ in conds]
    m_range = float(np.ptp(np.concatenate(clean)))
    sigma = noise_level * m_range
    target = float(rng.uniform(1.5, 3.0))
    truth, strength = clean, {}
    if effect != "none":
        fastest = max(c[3] for c in conds)
        rate = max(float(np.max(np.abs(np.diff(m) / np.diff(c[1]))))
                   for m, c in zip(clean, conds, strict=True) if c[3] > 0)
        s = {"rate_dependence": 0.05 * amplitude / rate, "sensor_delay": 2e-3 / fastest,
             "sensor_offset": sigma * (1.0 if rng.uniform() < 0.5 else -1.0)}[effect]
        for _ in range(6):
            truth = _truth(ens, conds, clean, effect, s)
            size = float(np.sqrt(np.mean(np.concatenate(
                [a - b for a, b in zip(truth, clean, strict=True)]) ** 2))) / sigma
            if size <= 0 or abs(target / size - 1.0) < 0.01:
                break
            s *= target / size
        strength = {"strength": s, "effect_rms_over_noise": size}
    lab = conditions_rng(seed)
    zeta = float(rng.uniform(1e-5, 1e-3)) / ens.saturation**2
    s_range = zeta * max(float(np.max(m**2)) for m in clean)
    ranges = (float(np.ptp(np.concatenate([c[2] for c in conds]))), m_range, s_range)
    rho = 0.0 if noise == "white" else 0.8
    out = []
    for (name, t, h, f, wave), m, m0 in zip(conds, truth, clean, strict=True):
        meta = {"hystctl-data": "1", "material": "Stoner-Wohlfarth (synthetic)",
                "experiment": name, "frequency_Hz": f"{f:g}",
                "amplitude_A_per_m": f"{float(np.max(np.abs(h))):.6g}", "waveform": wave,
                "generator": "stoner-wohlfarth"}
        m_obs = m + ar1_noise(rng, m.size, sigma, rho)
        lam = zeta * (m0 if effect == "sensor_offset" else m) ** 2  # strain: the true M
        s_obs = lam + ar1_noise(rng, m.size, noise_level * s_range, rho)
        h_obs, m_obs, s_obs = record(h, m_obs, s_obs, conditions, lab, ranges)
        out.append(Experiment(name=name, field=h_obs, time=t, metadata=meta,
                              source=f"{name}.csv", magnetization=m_obs, strain=s_obs))
    return SWDataset(out, effect, strength)
