"""Compile the numba kernels into numba's on-disk cache once, after installing.

Every kernel is ``@njit(cache=True)``: the first call in a fresh checkout compiles it
(about 20 s for all of them on one core of a 2-core machine) and writes the machine
code next to its module, so later processes load it in well under a second.  ``make
setup`` runs ``python -m hystctl.warmup`` so that the first command a user runs, and
each worker of ``make test``, loads instead of compiling.  A kernel called with other
argument types than here compiles on its first such call, as before; nothing here
changes a result.

Examples
--------
>>> from hystctl.warmup import warm
>>> warm(samples_per_cycle=20) > 0.0
True
"""

from __future__ import annotations

import time

import numpy as np

from hystctl.diagnosis import sweep
from hystctl.inverse import Algorithm1Inverse, ExactInverse
from hystctl.models.extensions import DynamicLossHEM, relay_sweep
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import TERFENOL_D, QuadratureSettings
from hystctl.models.thermal import ThermalHEM, ThermalParameters
from hystctl.names import GENERATORS


def warm(samples_per_cycle: int = 40) -> float:
    """Run every kernel family once on short drives; return the seconds it took [s].

    A data set of every catalogued effect and a null from each generator family (the
    HEM relay, dynamic and thermal kernels, the Jiles-Atherton and Bouc-Wen
    integrators), the relay model stepped and swept with and without dynamic losses,
    the creep kernel banded, plain and stepped, and both inverses (Algorithm 1 also
    with its full sum).  Not here, so compiled on first use: the closed loop's kernel
    and the dynamic relay density's designs.
    """
    t0 = time.perf_counter()
    for g in GENERATORS:
        for effect in (*sweep.CATALOGUED, "none"):
            spec = sweep.effect_spec(effect, 0, samples_per_cycle, generator=g)
            sweep.dataset(g, sweep.synthetic_spec(spec))
    quad = QuadratureSettings(16, 16)
    t = np.linspace(0.0, 0.2, 200)
    h = 5e4 * np.sin(2 * np.pi * 10.0 * t)
    hem = HomogenizedEnergyModel(TERFENOL_D, quad)
    m = hem.magnetization(h, t)
    relay_sweep(hem, h, t, time_constant=1e-5, excess_coefficient=1.0)
    lossy = DynamicLossHEM(hem, 1e-5, 1.0)
    lossy.step(lossy.initial_state(float(h[0])), float(h[1]), float(t[1] - t[0]))
    creep = ThermalHEM(TERFENOL_D, quad, ThermalParameters())
    creep.magnetization(h, t)
    creep.magnetization(np.where(np.arange(h.size) == 10, np.nan, h), t)  # the plain kernel
    creep.step(creep.initial_state(float(h[0])), float(h[1]), float(t[1] - t[0]))
    inverse = Algorithm1Inverse(hem, 50.0)
    inverse.invert(m[:50])
    inverse.invert_full_sum(m[:50])
    ExactInverse(hem).invert(m[:50])
    return time.perf_counter() - t0


def main() -> None:
    """``python -m hystctl.warmup``: warm the cache and say how long it took."""
    print(f"hystctl: compiled kernels cached in {warm():.1f} s")


if __name__ == "__main__":
    main()
