"""The evaluation lattice and the threaded finite-difference Jacobians of a fit.

:func:`lattice_spacing` and :class:`_Shifted` (the objective on the lattice, its
forward-difference Jacobian evaluated on :func:`~hystctl.runtime.evaluation_threads`
threads) drive the optimizer of :func:`~hystctl.fitting.least_squares.fit_model`;
:func:`_central_jacobian` (step at least :data:`COVARIANCE_STEP`) gives the Jacobian
behind the intervals.  Split out of :mod:`hystctl.fitting.least_squares`, which
re-exports every name.
"""

from __future__ import annotations

import math

import numpy as np

COVARIANCE_STEP = 0.1
"""Smallest central-difference step (z units) of the Jacobian behind the intervals [1].

A relay model's residuals carry a staircase of relay jumps; a step of 10 %
averages over many of them, where a small one makes J^T J too large (the jump
noise adds to it) and the intervals too narrow."""


def lattice_spacing(step: float) -> float:
    """Spacing of the evaluation lattice for a finite-difference step [1].

    The power of two at or below ``step / 64``: it is computed from the data (the
    step is), so a round-off change of the data must not change it, and a power
    of two changes only where ``step / 64`` crosses one.
    """
    return float(2.0 ** math.floor(math.log2(step / 64.0)))


class _Shifted:
    """The objective in shifted coordinates u = z - shift, evaluated on the lattice.

    A point is rounded to the lattice in absolute z (multiples of ``q``, within the
    bounds), so it does not depend on the start's last digits.  The Jacobian is a
    forward difference with a step ``h`` that is itself a multiple of ``q`` (within
    ``q / 2`` of the requested step; backward where the bound is nearer) in every
    coordinate: scipy's own "2-point" rule scales a given ``diff_step`` by ``|u|``,
    which is 0 at the start, where it falls back to a 1.5e-8 step that sees no relay
    switch.  The last evaluation is reused when scipy asks for the Jacobian there.
    ``q = 0`` evaluates the points as they are.
    """

    def __init__(self, objective, shift, lower, upper, step: float, q: float) -> None:
        self.objective, self.shift, self.lower, self.upper = objective, shift, lower, upper
        self.q = q
        self.step = float(np.round(step / q) * q) if q > 0 else step
        self._last: tuple[bytes, np.ndarray] | None = None

    def snap(self, u: np.ndarray) -> np.ndarray:
        """The lattice point (absolute z) nearest to u + shift, in the bounds."""
        z = np.asarray(u, dtype=float) + self.shift
        if self.q > 0:
            z = np.round(z / self.q) * self.q
        return np.clip(z, self.lower, self.upper)

    def _at(self, z: np.ndarray) -> np.ndarray:
        key = z.tobytes()
        if self._last is None or self._last[0] != key:
            self._last = (key, self.objective(z))
        return self._last[1]

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self._at(self.snap(u))

    def jacobian(self, u: np.ndarray) -> np.ndarray:
        z = self.snap(u)
        f0 = self._at(z)
        shifted, steps = [], []
        for k in range(z.size):
            h = self.step if z[k] + self.step <= self.upper[k] else -self.step
            zp = z.copy()
            zp[k] = np.clip(z[k] + h, self.lower[k], self.upper[k])
            steps.append(zp[k] - z[k])
            if steps[-1] != 0:
                shifted.append(zp)
        values = iter(self.objective.at_all(shifted))
        return np.column_stack([np.zeros_like(f0) if dz == 0 else (next(values) - f0) / dz
                                for dz in steps])


def _central_jacobian(objective, z: np.ndarray, lower, upper,
                      step: float) -> np.ndarray:
    points = []
    for k in range(z.size):
        h = step  # z is ln p or p/|p0|: the same relative step for every parameter
        zp, zm = z.copy(), z.copy()
        zp[k] = min(z[k] + h, upper[k])
        zm[k] = max(z[k] - h, lower[k])
        points += [zp, zm]
    f = objective.at_all(points)
    return np.column_stack([(f[2 * k] - f[2 * k + 1]) / (points[2 * k][k] - points[2 * k + 1][k])
                            for k in range(z.size)])
