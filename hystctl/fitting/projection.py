"""Variable projection of the HEM fit: exact amplitudes for a density shape, global shape search."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize

from hystctl.errors import ConfigError, FitError
from hystctl.fitting.hem import loop_coercivity
from hystctl.fitting.least_squares import residual_scales
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

Build = Callable[[dict[str, float]], HysteresisModel]


# -----------------------------------------------------------------------------------
# Variable projection: exact amplitudes for a density shape, global shape search
# -----------------------------------------------------------------------------------

#: Shape coordinates of :data:`HEM_OBSERVABLE_NAMES`: they set the relay thresholds.
HEM_SHAPE_NAMES = ("Hc_bar", "b", "b_bar")

#: Amplitude coordinates: (14) is linear in chi and M_irr, the strain in zeta.
HEM_AMPLITUDE_NAMES = ("chi", "M_irr", "zeta")


@dataclass(frozen=True)
class ProjectedFit:
    """The best amplitudes for one density shape.

    Attributes
    ----------
    cost : float
        0.5 sum r^2 of the scaled residuals of :func:`fit_model` [1]; ``inf``
        where the best amplitudes are not all positive (outside the model).
    values : dict
        All of :data:`HEM_OBSERVABLE_NAMES` (shape given, amplitudes solved) [SI].
    """

    cost: float
    values: dict[str, float]


class HEMVariableProjection:
    """Variable projection of the observable parametrization of (14).

    For a fixed shape (Hc_bar, b, b_bar) the relay states and the normalized
    averages of :func:`hem_observable_parametrization` are fixed, so

        M = chi (H + <H_e>_w) + M_irr <Delta>_w,     lambda = zeta M^2:

    M is linear in (chi, M_irr) and the strain linear in zeta.  :meth:`project`
    runs the compiled whole-trajectory magnetization once per experiment to get
    the two basis columns, solves (chi, M_irr) by linear least squares on the
    scaled M residuals and zeta by linear least squares on M^2, then finishes
    the joint problem (the strain residual also depends on chi, M_irr through
    M^2) with Gauss-Newton steps; without strain data the first solve is
    already the exact optimum.  Residuals are scaled exactly as in
    :func:`fit_model` (by the pooled ranges, strain times ``strain_weight``), so
    ``project(shape).cost`` is the cost ``fit_model`` reports for the same values.

    :meth:`search` minimizes the projected cost over the free shape coordinates
    globally: a log-spaced grid (:func:`hem_shape_grid`), then Nelder-Mead in the
    logarithms from the best few grid-local minima.  Nelder-Mead compares costs
    only, so the piecewise-constant relay staircase (cost jumps when a threshold
    crosses a sampled field) does not stall it the way finite differences do.

    Parameters
    ----------
    base : HEMParameters
        eta, the density kind, the initial orientation; ``kernel_strain`` must be 0.
    quadrature : QuadratureSettings or None
    experiments : sequence of Experiment
    use_strain : bool
        Fit the strain where measured (zeta free unless in ``fixed``).
    strain_weight : float or None
        As in :func:`fit_model` (1 if None).
    fixed : mapping or None
        Amplitudes held at a value (e.g. ``{"zeta": ...}``) [SI].
    """

    def __init__(self, base: HEMParameters, quadrature: QuadratureSettings | None,
                 experiments: Sequence[Experiment], *, use_strain: bool = True,
                 strain_weight: float | None = None,
                 fixed: Mapping[str, float] | None = None) -> None:
        if base.kernel_strain != 0.0:
            raise ConfigError("HEMParameters.kernel_strain must be 0 for variable projection; "
                              "set kernel_strain: 0")
        self.base = base
        self.quadrature = quadrature or QuadratureSettings()
        self.experiments = list(experiments)
        self.fixed = {k: float(v) for k, v in (fixed or {}).items() if k in HEM_AMPLITUDE_NAMES}
        self.m_data = [np.asarray(e.magnetization, float) for e in self.experiments]
        self.m_range, self.use_strain, self.s_range, self.strain_weight = residual_scales(
            self.experiments, use_strain, strain_weight)
        self.nfev = 0
        self._spread_field = ("coercive_log_spread" if base.coercive_density == "lognormal"
                              else "coercive_spread")

    # -- one shape ---------------------------------------------------------------------
    def basis(self, shape: Mapping[str, float]) -> list[np.ndarray]:
        """Per experiment the columns (H + <H_e>_w, <Delta>_w), shape (n, 2) [A/m], [1]."""
        params = replace(self.base, coercive_field_mean=float(shape["Hc_bar"]),
                         interaction_spread=float(shape["b_bar"]),
                         **{self._spread_field: float(shape["b"])})
        model = HomogenizedEnergyModel(params, self.quadrature)
        total = float(model.relays.weights.sum())
        self.nfev += 1
        out = []
        for e in self.experiments:
            mm = model.magnetization(e.field, e.time)
            reversible = model.slope * e.field + model.offset
            out.append(np.column_stack([reversible / model.slope,
                                        (mm - reversible) / (model.jump_scale * total)]))
        return out

    def _residual(self, cols, amp: dict[str, float]):
        parts, ms = [], []
        for k, (a, md) in enumerate(zip(cols, self.m_data, strict=True)):
            m = amp["chi"] * a[:, 0] + amp["M_irr"] * a[:, 1]
            ms.append(m)
            parts.append((m - md) / self.m_range)
            e = self.experiments[k]
            if self.use_strain and e.strain is not None:
                parts.append(self.strain_weight * (amp["zeta"] * m**2 - e.strain) / self.s_range)
        return np.concatenate(parts), ms

    def _jacobian(self, cols, ms, amp, free):
        blocks = []
        for k, (a, m) in enumerate(zip(cols, ms, strict=True)):
            jm = np.zeros((m.size, len(free)))
            for j, name in enumerate(free):
                if name != "zeta":
                    jm[:, j] = a[:, 0 if name == "chi" else 1] / self.m_range
            blocks.append(jm)
            e = self.experiments[k]
            if self.use_strain and e.strain is not None:
                js = np.zeros((m.size, len(free)))
                g = self.strain_weight / self.s_range
                for j, name in enumerate(free):
                    js[:, j] = g * (m**2 if name == "zeta" else
                                    2.0 * amp["zeta"] * m * a[:, 0 if name == "chi" else 1])
                blocks.append(js)
        return np.vstack(blocks)

    def project(self, shape: Mapping[str, float], iterations: int = 4) -> ProjectedFit:
        """Exact amplitudes (chi, M_irr, zeta) for ``shape`` and the resulting cost."""
        cols = self.basis(shape)
        amp, free = self._linear_amplitudes(cols)
        if self.use_strain:
            if "zeta" not in self.fixed:
                amp["zeta"] = self._strain_coupling(cols, amp)
                free.append("zeta")
            amp, cost = self._gauss_newton(cols, amp, free, iterations)
        else:
            r, _ = self._residual(cols, amp)
            cost = 0.5 * float(r @ r)
        return self._projected(shape, amp, cost)

    def _linear_amplitudes(self, cols: list[np.ndarray]) -> tuple[dict[str, float], list[str]]:
        """Stage 1 of :meth:`project`: (chi, M_irr) by linear least squares on the M
        residuals, the fixed ones held; returns the amplitudes (zeta at its start or fixed
        value) and the free amplitude names so far."""
        amp = {"chi": 0.0, "M_irr": 0.0,
               "zeta": self.fixed.get("zeta", self.base.magnetoelastic_coupling)}
        amp.update(self.fixed)
        lin = [n for n in ("chi", "M_irr") if n not in self.fixed]
        a = np.vstack(cols)
        rhs = np.concatenate(self.m_data) - sum(
            (amp[n] * a[:, j] for j, n in enumerate(("chi", "M_irr")) if n in self.fixed),
            np.zeros(a.shape[0]))
        if lin:
            idx = [0 if n == "chi" else 1 for n in lin]
            coef, *_ = np.linalg.lstsq(a[:, idx], rhs, rcond=None)
            amp.update({n: float(c) for n, c in zip(lin, coef, strict=True)})
        return amp, list(lin)

    def _strain_coupling(self, cols: list[np.ndarray], amp: Mapping[str, float]) -> float:
        """Stage 2 of :meth:`project`: zeta by linear least squares of the strain on M^2
        (0 where M^2 vanishes)."""
        m2 = np.concatenate([(amp["chi"] * c[:, 0] + amp["M_irr"] * c[:, 1]) ** 2
                             for c, e in zip(cols, self.experiments, strict=True)
                             if e.strain is not None])
        lam = np.concatenate([e.strain for e in self.experiments if e.strain is not None])
        return float(m2 @ lam / (m2 @ m2)) if m2 @ m2 > 0 else 0.0

    def _gauss_newton(self, cols: list[np.ndarray], amp: dict[str, float], free: list[str],
                      iterations: int) -> tuple[dict[str, float], float]:
        """Stage 3 of :meth:`project`: the joint optimum of the M and strain residuals by
        Gauss-Newton with step halving (a nearly linear problem); returns the amplitudes
        and their cost."""
        r, ms = self._residual(cols, amp)
        cost = 0.5 * float(r @ r)
        for _ in range(iterations if free else 0):
            jac = self._jacobian(cols, ms, amp, free)
            scale = np.linalg.norm(jac, axis=0)
            scale[scale == 0] = 1.0
            step, *_ = np.linalg.lstsq(jac / scale, -r, rcond=None)
            found = self._halved_step(cols, amp, free, step / scale, cost)
            if found is None:
                break  # no decrease along the Gauss-Newton step: at the optimum
            trial, r_t, ms_t, c_t = found
            done = cost - c_t <= 1e-10 * cost
            amp, r, ms, cost = trial, r_t, ms_t, c_t
            if done:
                break
        return amp, cost

    def _halved_step(self, cols: list[np.ndarray], amp: dict[str, float], free: list[str],
                     step: np.ndarray, cost: float):
        """The first of eight halvings of the Gauss-Newton ``step`` that does not raise
        ``cost``: (amplitudes, residual, magnetizations, cost), or None if none does."""
        t = 1.0
        for _ in range(8):
            trial = {**amp, **{n: amp[n] + t * s for n, s in zip(free, step, strict=True)}}
            r_t, ms_t = self._residual(cols, trial)
            c_t = 0.5 * float(r_t @ r_t)
            if c_t <= cost:
                return trial, r_t, ms_t, c_t
            t *= 0.5
        return None

    def _projected(self, shape: Mapping[str, float], amp: Mapping[str, float],
                   cost: float) -> ProjectedFit:
        """Stage 4 of :meth:`project`: shape and amplitudes together, the cost ``inf``
        where an amplitude is not positive (outside the model)."""
        values = {**{n: float(shape[n]) for n in HEM_SHAPE_NAMES}, **amp}
        if not all(values[n] > 0 for n in ("chi", "M_irr")) or (
                self.use_strain and values["zeta"] <= 0):
            cost = math.inf
        return ProjectedFit(float(cost), values)

    # -- global search -------------------------------------------------------------------
    def search(self, grid: Mapping[str, Sequence[float]], fixed_shape: Mapping[str, float]
               | None = None, refine: int = 3, max_nfev: int = 150,
               xatol: float = 2e-3) -> list[ProjectedFit]:
        """Global minimum of the projected cost over the shape coordinates in ``grid``.

        Parameters
        ----------
        grid : mapping
            Free shape coordinate -> increasing positive grid values (log-spaced).
        fixed_shape : mapping or None
            The other shape coordinates -> value.
        refine : int
            Grid-local minima (lowest first) refined by Nelder-Mead in ln(shape).
        max_nfev : int
            Projected evaluations per refinement.
        xatol : float
            Nelder-Mead tolerance in ln(shape) (0.2 %) [1].

        Returns
        -------
        list of ProjectedFit
            The refined candidates, lowest cost first (at least one).
        """
        fixed_shape = dict(fixed_shape or {})
        names = [n for n in HEM_SHAPE_NAMES if n in grid]
        missing = [n for n in HEM_SHAPE_NAMES if n not in grid and n not in fixed_shape]
        if missing:
            raise FitError(f"shape coordinates {missing} are neither searched nor fixed")
        axes = [np.log(np.asarray(grid[n], float)) for n in names]
        shape_of = lambda u: {**fixed_shape, **{n: math.exp(x) for n, x in  # noqa: E731
                                                zip(names, u, strict=True)}}
        if not names:
            return [self.project(fixed_shape)]
        costs = self._grid_costs(axes, shape_of)
        minima = _grid_minima(costs)
        steps, bounds = _grid_steps(names, axes)
        out = []
        for _, idx in minima[:max(refine, 1)]:
            start = shape_of([a[i] for a, i in zip(axes, idx, strict=True)])
            out.append(self.refine(start, names, dict(zip(names, steps, strict=True)), bounds,
                                   max_nfev=max_nfev, xatol=xatol))
        out.sort(key=lambda p: p.cost)
        return out

    def _grid_costs(self, axes: list[np.ndarray],
                    shape_of: Callable[[list[float]], dict[str, float]]) -> np.ndarray:
        """Stage 1 of :meth:`search`: the projected cost at every point of the ln(shape)
        grid ``axes``; a :class:`FitError` if none is finite."""
        mesh = np.meshgrid(*axes, indexing="ij")
        costs = np.full(mesh[0].shape, math.inf)
        for idx in np.ndindex(costs.shape):
            costs[idx] = self.project(shape_of([m[idx] for m in mesh])).cost
        if not np.isfinite(costs).any():
            raise FitError("no density shape on the search grid gives positive amplitudes "
                           "(chi, M_irr, zeta); check the data's sign convention and units")
        return costs

    def refine(self, start: Mapping[str, float], names: Sequence[str],
               steps: Mapping[str, float] | None = None,
               bounds: Mapping[str, tuple[float, float]] | None = None,
               max_nfev: int = 150, xatol: float = 2e-3) -> ProjectedFit:
        """Nelder-Mead on the projected cost in ln(shape) of ``names`` from ``start``.

        ``steps`` (default 0.3 in ln) sets the initial simplex; half of each is
        used.  ``bounds`` are [low, high] per name [SI].
        """
        names = list(names)
        base_shape = {n: float(start[n]) for n in HEM_SHAPE_NAMES}
        if not names:
            return self.project(base_shape)
        shape_of = lambda u: {**base_shape, **{n: math.exp(x) for n, x in  # noqa: E731
                                               zip(names, u, strict=True)}}
        u0 = np.log([base_shape[n] for n in names])
        st = [float((steps or {}).get(n, 0.3)) for n in names]
        simplex = np.vstack([u0] + [u0 + 0.5 * s * np.eye(len(names))[k]
                                    for k, s in enumerate(st)])
        bnd, simplex = _log_bounds(names, bounds, simplex)
        sol = optimize.minimize(
            lambda u: min(self.project(shape_of(u)).cost, 1e300), u0, method="Nelder-Mead",
            bounds=bnd, options=dict(initial_simplex=simplex, xatol=xatol, fatol=0.0,
                                     maxfev=max_nfev))
        best = self.project(shape_of(sol.x))
        first = self.project(base_shape)
        return best if best.cost <= first.cost else first


def _grid_minima(costs: np.ndarray) -> list[tuple[float, tuple[int, ...]]]:
    """Stage 2 of :meth:`HEMVariableProjection.search`: the finite grid-local minima (no
    lower neighbour) of ``costs`` as (cost, index), lowest first."""
    minima = []
    for idx in np.ndindex(costs.shape):
        c = costs[idx]
        if not math.isfinite(c):
            continue
        neigh = [costs[tuple(np.clip(np.add(idx, d), 0, np.array(costs.shape) - 1))]
                 for d in _offsets(costs.ndim)]
        if all(c <= x for x in neigh):
            minima.append((c, idx))
    minima.sort(key=lambda t: t[0])
    return minima


def _grid_steps(names: Sequence[str], axes: list[np.ndarray]
                ) -> tuple[list[float], dict[str, tuple[float, float]]]:
    """Stage 3 of :meth:`HEMVariableProjection.search`: the mean grid step of each axis in
    ln(shape) (0.1 on a one-point axis) and the refinement bounds, the grid widened by one
    step each side [SI]."""
    steps = [float(np.mean(np.diff(a))) if a.size > 1 else 0.1 for a in axes]
    bounds = {n: (math.exp(a[0] - s), math.exp(a[-1] + s))
              for n, a, s in zip(names, axes, steps, strict=True)}
    return steps, bounds


def _log_bounds(names: Sequence[str], bounds: Mapping[str, tuple[float, float]] | None,
                simplex: np.ndarray) -> tuple[list | None, np.ndarray]:
    """The Nelder-Mead bounds of :meth:`HEMVariableProjection.refine` in ln(shape) (None
    where unbounded) and the initial ``simplex`` clipped into them."""
    if not bounds:
        return None, simplex
    bnd = [(math.log(bounds[n][0]), math.log(bounds[n][1])) if n in bounds
           else (None, None) for n in names]
    simplex = np.clip(simplex, [b[0] if b[0] is not None else -np.inf for b in bnd],
                      [b[1] if b[1] is not None else np.inf for b in bnd])
    return bnd, simplex


def _offsets(dim: int) -> list[tuple[int, ...]]:
    """Neighbour offsets of a grid point (all 3^dim - 1 of them)."""
    return [tuple(x - 1 for x in d) for d in np.ndindex(*(3,) * dim) if any(x != 1 for x in d)]


def hem_shape_grid(
    experiments: Sequence[Experiment], base: HEMParameters,
    points: tuple[int, int, int] = (8, 10, 12),
) -> dict[str, np.ndarray]:
    """Data-driven log-spaced search grid of (Hc_bar, b, b_bar) [A/m, A^2/m^2, A^2/m^2].

    Scaled by the loop's coercive field H_coer (:func:`loop_coercivity` of the
    largest-amplitude experiment): Hc_bar / H_coer from 0.002 to 2, the
    standard deviations sqrt(b/2) and sqrt(b_bar/2) of the densities (9), (11)
    over H_coer from 0.05 to 20 and from 0.05 to 30 (Terfenol-D, Section 2.1:
    0.10, 2.5 and 6.9).  For the lognormal density (10), b is its dimensionless
    spread, 0.05 to 3.  ``points`` are the grid sizes per axis.
    """
    exp = max(experiments, key=lambda e: float(np.max(np.abs(e.field))))
    hcoer = loop_coercivity(exp)
    n_m, n_c, n_e = points
    sc = hcoer * np.geomspace(0.05, 20.0, n_c)
    se = hcoer * np.geomspace(0.05, 30.0, n_e)
    b = np.geomspace(0.05, 3.0, n_c) if base.coercive_density == "lognormal" else 2.0 * sc**2
    return {"Hc_bar": hcoer * np.geomspace(0.002, 2.0, n_m), "b": b, "b_bar": 2.0 * se**2}
