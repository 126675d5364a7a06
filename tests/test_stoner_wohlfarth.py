"""A fourth family the diagnosis was never developed on (tests/stoner_wohlfarth.py):
its physics, and the diagnosis's verdicts on four of its sets (slow).

The sets' verdicts were measured once, on 16 sets (seeds 0-3 of a null, a dynamic loss,
a sensor delay and a sensor offset; CHANGELOG.md, 2026-12-25, tenth session), after the
generator was written and before anything in the diagnosis was looked at again; the
slow tests pin four of them (the quickest of each kind that was named).  Only the two
checks of the solver and the scales run in ``make test`` (a few seconds, the kernels
compiled on import); the rest are marked slow.
"""

from __future__ import annotations

import numpy as np
import pytest

from hystctl.diagnosis.engine import diagnose
from hystctl.diagnosis.synthetic import drives
from hystctl.runtime import evaluations_limited

from . import stoner_wohlfarth as sw


def _ensemble(seed: int = 3, classical: float = 0.0):
    ens, amplitude = sw.random_ensemble(np.random.default_rng([seed, 47]))
    return sw.Ensemble(ens.saturation, ens.psi, ens.anisotropy, ens.weights,
                       classical), amplitude


def _periodic(amplitude: float, f: float = 1.0, n: int = 600, cycles: int = 3):
    t = np.arange(n * cycles) / (n * f)
    return t, amplitude * np.sin(2.0 * np.pi * f * t)


@pytest.mark.slow
def test_a_saturating_loop_is_point_symmetric_and_closes():
    """With no dynamics and every particle switched (amplitude 3 H_K max: no switching
    field exceeds H_K) the loop is odd, M_desc(-H) = -M_asc(H) (each energy is even
    under (theta, h) -> (theta + pi, -h)), and a periodic drive repeats from its second
    cycle: both to the moments' Newton tolerance (1e-13 rad), checked at 1e-9 of M_s.
    (At the sets' amplitude, about 2.2 median H_K, the hardest particles of a wide H_K
    spread never switch and the loop is not odd.)"""
    ens, _ = _ensemble()
    t, h = _periodic(3.0 * float(np.max(ens.anisotropy)))
    m = ens.magnetization(h, t)
    second, third = m[600:1200], m[1200:1800]
    assert np.max(np.abs(second - third)) < 1e-9 * ens.saturation
    # half a period later the field is -H: the other branch, point-symmetric
    assert np.max(np.abs(second[:300] + second[300:600])) < 1e-9 * ens.saturation


def test_each_moment_stays_in_the_well_it_is_in_until_the_well_is_gone():
    """After every field step each moment is at a minimum of its energy (e' = 0 to
    1e-10, e'' > 0), and the energy falls all along the way from its last angle to its
    new one (400 points on the path: no barrier was crossed, so the solver's bounded
    Newton steps never jump a well; a switch is a roll downhill once the well is gone).
    M itself need not rise with H: a particle near the hard axis switches into a well of
    lower field projection (psi = 83 deg at h = 0.728: 0.80 -> 0.74)."""
    ens, a = _ensemble(seed=1)
    h = np.concatenate([np.linspace(0.0, -a, 60), np.linspace(-a, a, 241)])
    theta = np.full(ens.psi.size, np.pi)
    path = np.linspace(0.0, 1.0, 400)[None, :]
    for field in h:
        last = theta.copy()
        sw._moment(theta, ens.psi, ens.anisotropy, ens.weights, float(field))
        hr = field / ens.anisotropy
        g = np.sin(theta) * np.cos(theta) + hr * np.sin(theta - ens.psi)
        c = np.cos(2.0 * theta) + hr * np.cos(theta - ens.psi)
        assert np.max(np.abs(g)) < 1e-10 and np.min(c) > 0
        way = last[:, None] + (theta - last)[:, None] * path
        e = 0.5 * np.sin(way) ** 2 - hr[:, None] * np.cos(way - ens.psi[:, None])
        assert np.max(np.diff(e, axis=1)) < 1e-12


def test_the_coercive_field_is_the_drawn_scale():
    """The coercive field of an isotropic ensemble is 0.479 H_K for one H_K (Stoner &
    Wohlfarth 1948); the lognormal spread (0.2-0.5) moves it by under 20 % [checked at
    30 %], and the scales span soft ferrite to hard magnet (10 A/m - 50 kA/m)."""
    scales = []
    for seed in range(8):
        rng = np.random.default_rng([seed, 47])
        ens, a = sw.random_ensemble(rng)
        median_hk = float(np.median(ens.anisotropy))
        t, h = _periodic(a)
        m = ens.magnetization(h, t)[600:1200]
        hh = h[600:1200]
        up = np.where(np.diff(np.sign(m)) > 0)[0]
        hc = float(np.interp(0.0, m[up[0]:up[0] + 2], hh[up[0]:up[0] + 2]))
        assert abs(hc / (0.479 * median_hk) - 1.0) < 0.3
        scales.append(hc)
    assert min(scales) < 1e3 < max(scales)


@pytest.mark.slow
def test_the_dynamic_field_grows_with_the_drive_rate():
    """H_e = H - k dM/dt: the change of M at 16 Hz is larger than at 4 Hz, larger than at
    1 Hz (it is proportional to dM/dt for a small k)."""
    base, a = _ensemble(seed=2)
    dyn, _ = _ensemble(seed=2, classical=2e-6)
    changes = []
    for f in (1.0, 4.0, 16.0):
        t, h = _periodic(a, f=f, cycles=2)
        changes.append(float(np.sqrt(np.mean((dyn.magnetization(h, t)
                                               - base.magnetization(h, t)) ** 2))))
    assert 0 < changes[0] < changes[1] < changes[2]


@pytest.mark.slow
@pytest.mark.parametrize("effect", ["sensor_delay", "sensor_offset"])
def test_each_effect_is_scaled_to_the_drawn_size(effect):
    """The strength is scaled until the RMS change of M is the drawn 1.5-3 noise sigmas
    (within the 1 % the scaling stops at)."""
    ds = sw.generate(effect, seed=0)
    assert 1.5 * 0.99 <= ds.strength["effect_rms_over_noise"] <= 3.0 * 1.01
    assert len(ds.experiments) == len(drives(1.0, 600)) == 7
    assert all(e.metadata["material"] == "Stoner-Wohlfarth (synthetic)"
               for e in ds.experiments)


def _verdict(effect: str, seed: int):
    ds = sw.generate(effect, seed=seed)
    with evaluations_limited(1):
        r = diagnose(ds.experiments)
    return r.cause, {a.cause for a in r.also if a.accepted}


@pytest.mark.slow
@pytest.mark.parametrize(("effect", "seed"), [("sensor_delay", 0), ("rate_dependence", 3),
                                              ("sensor_offset", 2)])
def test_a_foreign_family_cause_is_named(effect, seed):
    """Measured once on seeds 0-3 (module docstring): the delay and the dynamic loss were
    named in 4 of 4, the offset in 2 of 4 (seeds 0 and 1, the two smallest, 1.6 noise
    sigmas, were named ``density_shape`` only)."""
    cause, _ = _verdict(effect, seed)
    assert cause == effect


@pytest.mark.slow
def test_a_foreign_family_null_names_no_physical_cause():
    """A null of this family names no catalogued physical cause: the general relay
    density at most (all four nulls measured named ``density_shape``: the ensemble's
    rotation is not the HEM's normal density, which is what that cause says)."""
    cause, also = _verdict("none", 1)
    assert cause in ("none", "density_shape") and also <= {"density_shape"}
