"""Dynamic loss and thermal creep on a nonparametric relay density, its weights refitted
with them (:class:`DynamicDensityFitter`, :class:`ThermalDensityFitter`).

Why this exists (issue 10, items 2 and 4).  On loops that the parametric HEM (normal
densities) cannot fit, a Jiles-Atherton or a measured soft-magnetic loop, a refit of
the dynamic field on that HEM spends tau and g on the static misfit: on the
100-200 Hz blind sets it predicted about half of the held-out loop-area growth.  The
nonparametric density of :mod:`hystctl.diagnosis.density` fits such a static loop,
but its relays are coarse (16 x 33 cells), and the dynamic step of
:func:`hystctl.models.relay_kernels.dynamic_advance` switches all relays at one
threshold at once (its error is at most one relay's jump).  On a coarse grid one
jump is a large part of M, so the lag of those jumps, the dynamic loss itself, is
lost: with the density fitted at the generator's own tau the loop grew 12 % where
the data grew 27 %.  Here each cell's weight is spread evenly over ``sub x sub``
relays inside the cell (the density is constant on a cell, as the penalty assumes):
as many unknowns, jumps ``sub**2`` times smaller.

The fit.  For fixed (tau, g) the relays see
H_eff = H - tau dM/dt - g sgn(dM/dt) |dM/dt|^(1/2); with dM/dt taken from the
smoothed data (:func:`smoothed_rate`), M is linear in the weights, which are then a
non-negative least-squares fit with the second-difference penalty of
:func:`hystctl.diagnosis.density.fit_density`.  The penalty is chosen once, by
leave-one-loop-out cross-validation at the start values, and then held, so that the
profile below is a smooth function.  (tau, g) minimize the *forward* training
residual: the model run on the applied field with its own dM/dt, as every model of
the diagnosis is scored.  One member of the rate family at a time: ``classical``
(tau), ``excess`` (g) or ``both``; bounded minimization in log coordinates.

Thermal creep (:class:`ThermalDensityFitter`): the kernel (5)-(6) on the same
sub-relays (:class:`~hystctl.models.thermal.ThermalRelays`).  At fixed kT/V the
populations depend on the field history alone, so M is exactly linear in the weights
(:func:`~hystctl.models.thermal.population_design`); kT/V minimizes the forward
training cost, as (tau, g) above.

The sensor effects on the density (an offset, a delay) are in
:mod:`hystctl.diagnosis.sensor_density`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy import optimize, signal

from hystctl.diagnosis import density as dens
from hystctl.diagnosis.thermal import ATTEMPT_TIME
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel, time_steps
from hystctl.models.extensions import DynamicLossHEM, SensorOffset
from hystctl.models.nonparametric import (
    NonparametricRelayModel,
    RelayWeights,
    initial_orientation,
)
from hystctl.models.relay_kernels import cell_states
from hystctl.models.thermal import ThermalParameters, ThermalRelays, population_design

#: The dynamic parameters of each member of the rate family [-].
VARIANTS: dict[str, tuple[str, ...]] = {
    "classical": ("time_constant",),
    "excess": ("excess_coefficient",),
    "both": ("time_constant", "excess_coefficient"),
}
#: Relays per cell along each axis: 4 x 4 made the jumps small enough that the density
#: at the generator's tau and g reproduced the blind set's growth (26.4 % for 27.0 %)
#: where one relay per cell gave 12 % (module docstring) [-].
SUB_RELAYS = 4
#: Relative tolerance of the profile's optimum in each dynamic parameter: the
#: parameters' own intervals on such data are some 10 % wide [1].
PROFILE_RTOL = 0.02
#: Most forward evaluations per member of the rate family [-].
MAX_EVALUATIONS = 40


@dataclass(frozen=True)
class SmearedGrid:
    """The data grid of :func:`density.fit_density` with each cell spread over sub-relays.

    Attributes
    ----------
    cells : RelayWeights
        The cells' centres (the density's grid; zero weights) [A/m].
    coercive_fields, interaction_fields : ndarray, shape (F,)
        (H_c, H_e) of the sub-relays, stored cell by cell [A/m].
    cell : ndarray of int, shape (F,)
        The cell of each sub-relay [-].
    share : ndarray, shape (F,)
        The part of its cell's weight each sub-relay carries: 1 / (sub-relays kept in
        the cell) [1].
    """

    cells: RelayWeights
    coercive_fields: np.ndarray
    interaction_fields: np.ndarray
    cell: np.ndarray
    share: np.ndarray

    @property
    def n_cells(self) -> int:
        """Cells, i.e. unknown weights [-]."""
        return int(self.cells.coercive_fields.size)

    @property
    def expand(self) -> np.ndarray:
        """E (F x R) with sub-relay weights = E @ cell weights [1] (dense; for reference)."""
        out = np.zeros((self.cell.size, self.n_cells))
        out[np.arange(self.cell.size), self.cell] = self.share
        return out

    def columns(self, field: np.ndarray) -> np.ndarray:
        """Each cell's share-weighted sum of its relays' orientations along ``field``
        [A/m], shape (n, R), from the initial orientation at ``field[0]``: the product
        of the sub-relay states with :attr:`expand`, in one compiled pass [1]."""
        h = np.ascontiguousarray(field, dtype=float)
        fine = self.relays(np.zeros(self.n_cells), 0.0)
        out = np.zeros((h.size, self.n_cells))
        cell_states(np.ascontiguousarray(fine.up_thresholds, dtype=float),
                    np.ascontiguousarray(fine.down_thresholds, dtype=float), self.cell,
                    self.share, initial_orientation(fine, float(h[0])), h, out)
        return out

    def relays(self, cell_weights: np.ndarray, susceptibility: float) -> RelayWeights:
        """The sub-relay population of ``cell_weights`` [A/m] and chi [1]."""
        return RelayWeights(self.coercive_fields, self.interaction_fields,
                            self.share * np.asarray(cell_weights, dtype=float)[self.cell],
                            float(susceptibility), 0.0, self.cells.initial_orientation)


def smeared_grid(experiments: Sequence[Experiment], settings: dens.DensitySettings,
                 sub: int = SUB_RELAYS) -> SmearedGrid:
    """The cells of :func:`density.fit_density`'s grid for ``experiments``, ``sub`` x ``sub``
    sub-relays each, placed at the cell's sub-centres in the grid's asinh coordinates;
    sub-relays outside the switchable triangle H_c + |H_e| <= H_max are dropped."""
    if sub < 1:
        raise ValueError("sub must be >= 1")
    cells = dens.data_cells(experiments, settings)
    field_max, field_scale = dens.grid_range(experiments, settings)
    top = math.asinh(field_max / field_scale)
    du_c = top / settings.coercive_points
    du_e = 2.0 * top / (dens.interaction_nodes(settings) - 1)
    u_c = np.arcsinh(cells.coercive_fields / field_scale)
    u_e = np.arcsinh(cells.interaction_fields / field_scale)
    frac = (np.arange(sub) + 0.5) / sub - 0.5
    a, b = np.meshgrid(frac, frac, indexing="ij")
    hc = field_scale * np.sinh(u_c[:, None] + du_c * a.ravel()[None, :])
    he = field_scale * np.sinh(u_e[:, None] + du_e * b.ravel()[None, :])
    keep = (hc > 0) & (hc + np.abs(he) <= field_max * (1.0 + 1e-9))
    cell = np.broadcast_to(np.arange(u_c.size)[:, None], hc.shape)[keep]
    count = np.bincount(cell, minlength=u_c.size)
    return SmearedGrid(cells, hc[keep], he[keep], np.ascontiguousarray(cell),
                       np.ascontiguousarray(1.0 / count[cell]))


def smoothed_rate(e: Experiment) -> np.ndarray:
    """dM/dt of the data [A/(m s)]: a cubic Savitzky-Golay fit over about 1 % of the
    record (at least 7 samples), periodic where the record is a closed loop; the rate
    of the smoothed M, so the noise does not bias the dynamic field."""
    m = np.asarray(e.magnetization, dtype=float)
    t = np.asarray(e.time, dtype=float)
    window = max(7, (m.size // 100) | 1)
    if m.size <= window:
        return np.gradient(m, t)
    mode = "wrap" if dens.is_closed_loop(e) else "interp"
    return np.gradient(signal.savgol_filter(m, window, 3, mode=mode), t)


def effective_field(e: Experiment, rate: np.ndarray, tau: float, g: float) -> np.ndarray:
    """H_eff = H - tau dM/dt - g sgn(dM/dt) |dM/dt|^(1/2) along ``e`` [A/m]."""
    return (np.asarray(e.field, dtype=float) - tau * rate
            - g * np.sign(rate) * np.sqrt(np.abs(rate)))


def log_search(at: Callable, bounds: tuple[float, float], points: int, what: str):
    """The record of ``at(x)`` with the lowest ``cost`` for x in ``bounds`` (both > 0):
    the best of a log grid of ``points``, then bounded Brent in log(x) between that
    point's neighbours (for a profile that need not be unimodal over the bounds); each
    x fitted once."""
    lo, hi = (math.log(b) for b in bounds)
    if not lo < hi:
        raise ValueError(f"{what} bounds: need 0 < lower < upper")
    fits: dict[float, object] = {}

    def fit(u: float):
        u = float(u)
        if u not in fits:
            fits[u] = at(math.exp(u))
        return fits[u]

    grid = np.linspace(lo, hi, points)
    k = int(np.argmin([fit(u).cost for u in grid]))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, points - 1)]
    res = optimize.minimize_scalar(lambda u: fit(u).cost, bounds=(a, b), method="bounded",
                                   options={"xatol": math.log1p(PROFILE_RTOL),
                                            "maxiter": MAX_EVALUATIONS})
    return min([fit(res.x), *(fit(u) for u in grid)], key=lambda f: f.cost)


class OnRelays:
    """What a fitted density record derives from its ``relays``."""

    relays: RelayWeights

    @property
    def static(self) -> NonparametricRelayModel:
        """The rate-independent relay model [-]."""
        return NonparametricRelayModel(self.relays)


@dataclass(frozen=True)
class DynamicDensity(OnRelays):
    """A fitted density with its dynamic field.

    Attributes
    ----------
    relays : RelayWeights
        The sub-relay population [A/m].
    time_constant : float
        tau [s].
    excess_coefficient : float
        g [(A/m) (A/(m s))^(-1/2)].
    penalty : float
        Relative smoothness penalty (held through the profile) [1].
    effective_dof : float
        Effective degrees of freedom of the weights [-].
    cost : float
        Forward training cost: sum of squared residuals over the pooled M range [1].
    evaluations : int
        Forward evaluations spent [-].
    offset : float
        A constant offset of the M reading fitted with the weights (0: none) [A/m].
    """

    relays: RelayWeights
    time_constant: float
    excess_coefficient: float
    penalty: float
    effective_dof: float
    cost: float
    evaluations: int
    offset: float = 0.0

    def model(self) -> HysteresisModel:
        """The relays inside the dynamic field (tau = g = 0: the static model's loops),
        read through the sensor offset where one was fitted with them."""
        model = DynamicLossHEM(self.static, self.time_constant, self.excess_coefficient)
        return SensorOffset(model, self.offset) if self.offset else model


class WeightProfile:
    """Weights by NNLS at given (tau, g); the forward training cost of the result.

    ``fit_offset``: a constant M offset is fitted with the weights, as the pair of
    non-negative columns +1 and -1 of the NNLS (as :func:`~.density.fit_density` does):
    for fixed dynamics the model is linear in the weights, chi and the offset together.
    ``penalty``: the relative smoothness penalty to hold (None: chosen at the first fit).
    """

    def __init__(self, train: Sequence[Experiment], grid: SmearedGrid,
                 fit_offset: bool = False, penalty: float | None = None) -> None:
        self.train = list(train)
        self.grid = grid
        self.fit_offset = fit_offset
        self.rates = [smoothed_rate(e) for e in self.train]
        self.span = float(np.ptp(np.concatenate([e.magnetization for e in self.train])))
        self.lap = dens.smoothness_operator(grid.cells.coercive_fields,
                                            grid.cells.interaction_fields)
        self.ys = [np.asarray(e.magnetization, dtype=float) / self.span for e in self.train]
        self.penalty = penalty  # None: chosen at the first fit, then held
        self.evaluations = 0

    def _design(self, *p: float) -> list[np.ndarray]:
        tau, g = p
        out = []
        for e, r in zip(self.train, self.rates, strict=True):
            h = effective_field(e, r, tau, g)
            cols = [self.grid.columns(h), h[:, None]]
            if self.fit_offset:
                cols.append(np.column_stack([np.ones(h.size), -np.ones(h.size)]))
            out.append(np.hstack(cols) / self.span)
        return out

    def weights(self, *p: float) -> tuple[np.ndarray, float, float]:
        """(cell weights and chi, penalty, effective dof) at the dynamics ``p``."""
        design = self._design(*p)
        a = np.vstack(design)
        n_cells = self.grid.n_cells
        scale = float(np.sum(a[:, :n_cells] ** 2)) / max(float(np.sum(self.lap**2)), 1e-300)
        if self.penalty is None:
            pens = sorted(dens.PENALTY_GRID)
            cv = dens.cross_validate(design, self.ys, self.lap, pens, scale)
            self.penalty = pens[dens.best_penalty(cv)]
        lam = self.penalty * scale
        x = dens.solve(a, np.concatenate(self.ys), self.lap, lam)
        return x, self.penalty, dens.effective_dof(a, self.lap, lam, x)

    def _record(self, relays: RelayWeights, p: tuple[float, ...], penalty: float,
                effective_dof: float) -> DynamicDensity:
        tau, g = p
        return DynamicDensity(relays=relays, time_constant=tau, excess_coefficient=g,
                              penalty=penalty, effective_dof=effective_dof, cost=math.nan,
                              evaluations=0)

    def fit(self, *p: float):
        """The record of the weights refitted at the dynamics ``p``, with its forward
        training cost (the record's own model run on the applied field)."""
        x, pen, edf = self.weights(*p)
        n_cells = self.grid.n_cells
        rec = self._record(self.grid.relays(x[:n_cells], float(x[n_cells])), tuple(p), pen,
                           edf)
        if self.fit_offset:
            rec = replace(rec, offset=float(x[n_cells + 1] - x[n_cells + 2]))
        model = rec.model()
        cost = 0.0
        for e in self.train:
            r = (model.magnetization(e.field, e.time) - e.magnetization) / self.span
            cost += float(r @ r)
        self.evaluations += 1
        return replace(rec, cost=cost, evaluations=self.evaluations)


class DynamicDensityFitter:
    """The density and the members of the rate family, fitted to one set of training files.

    The smoothness penalty is chosen once, by leave-one-loop-out cross-validation of the
    weights at ``penalty_at`` (the dynamics' start values), and held for the static
    density and every member, so that they differ in the dynamics alone.

    Parameters
    ----------
    train : sequence of Experiment
        Timed training files.
    penalty_at : mapping
        (tau, g) where the penalty is chosen [SI]; a missing one is 0.
    settings : DensitySettings or None
        Grid and penalties; default: histories as recorded, residuals in the pooled M
        range, as every fit of the diagnosis.
    sub : int
        Sub-relays per cell along each axis [-].
    fit_offset : bool
        Fit a constant M offset with the weights (:class:`WeightProfile`) [-].
    penalty : float or None
        Hold this relative smoothness penalty instead of choosing one (a fit that must
        differ from another by its offset alone) [1].
    """

    def __init__(self, train: Sequence[Experiment], penalty_at: Mapping[str, float],
                 settings: dens.DensitySettings | None = None, sub: int = SUB_RELAYS,
                 fit_offset: bool = False, penalty: float | None = None) -> None:
        settings = settings or dens.DensitySettings(history="as_recorded", weighting="pooled")
        self.profile = WeightProfile(train, smeared_grid(train, settings, sub), fit_offset,
                                     penalty)
        self.profile.fit(float(penalty_at.get("time_constant", 0.0)),
                         float(penalty_at.get("excess_coefficient", 0.0)))

    @property
    def evaluations(self) -> int:
        """Forward evaluations so far [-]."""
        return self.profile.evaluations

    def at(self, time_constant: float, excess_coefficient: float) -> DynamicDensity:
        """The weights refitted at fixed tau [s] and g [(A/m) (A/(m s))^(-1/2)]."""
        return self.profile.fit(float(time_constant), float(excess_coefficient))

    def static(self) -> DynamicDensity:
        """The density at tau = g = 0 (the static base of the members) [-]."""
        return self.at(0.0, 0.0)

    def fit(self, variant: str, starts: Sequence[Mapping[str, float]],
            bounds: Mapping[str, tuple[float, float]]) -> DynamicDensity:
        """The member ``variant`` (:data:`VARIANTS`) at its lowest forward training cost.

        ``starts`` are start values [SI] (those missing one of the variant's parameters
        are skipped; none: the middle of the bounds in log); ``bounds`` the (lower,
        upper) of each parameter, both > 0 [SI].  One parameter: bounded Brent
        minimization of log(p); two: bounded Nelder-Mead from the best start.
        """
        if variant not in VARIANTS:
            raise ValueError(f"variant {variant!r}; use one of {', '.join(VARIANTS)}")
        names = VARIANTS[variant]
        lo = np.array([math.log(bounds[n][0]) for n in names])
        hi = np.array([math.log(bounds[n][1]) for n in names])
        if not np.all(lo < hi):
            raise ValueError(f"bounds of {variant}: need 0 < lower < upper")
        zs = [np.clip([math.log(st[n]) for n in names], lo, hi) for st in starts
              if all(st.get(n, 0.0) > 0 for n in names)] or [0.5 * (lo + hi)]
        fits: dict[bytes, DynamicDensity] = {}

        def at(z) -> DynamicDensity:
            z = np.clip(np.asarray(z, dtype=float), lo, hi)
            key = z.tobytes()
            if key not in fits:
                v = dict(zip(names, np.exp(z), strict=True))
                fits[key] = self.profile.fit(v.get("time_constant", 0.0),
                                             v.get("excess_coefficient", 0.0))
            return fits[key]

        tol = math.log1p(PROFILE_RTOL)
        if len(names) == 1:
            res = optimize.minimize_scalar(lambda u: at([u]).cost, bounds=(lo[0], hi[0]),
                                           method="bounded",
                                           options={"xatol": tol, "maxiter": MAX_EVALUATIONS})
            found = at([res.x])
        else:
            z0 = min(zs, key=lambda z: at(z).cost)
            res = optimize.minimize(lambda z: at(z).cost, z0, method="Nelder-Mead",
                                    bounds=list(zip(lo, hi, strict=True)),
                                    options={"xatol": tol, "fatol": 0.0,
                                             "maxfev": MAX_EVALUATIONS})
            found = at(res.x)
        best = min([found, *(at(z) for z in zs)], key=lambda f: f.cost)
        return replace(best, evaluations=self.profile.evaluations)


# --------------------------------------------------------------------------------------
# Thermal relaxation on the density: the same profile, kT/V for (tau, g)
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ThermalDensity(OnRelays):
    """A fitted density with the thermally activated kernel (5)-(6).

    Attributes
    ----------
    relays : RelayWeights
        The sub-relay population [A/m].
    thermal_energy_density : float
        eta kT/V with eta = 1 (:class:`~hystctl.models.thermal.ThermalRelays`) [A^2/m^2].
    penalty, effective_dof, cost, evaluations
        As :class:`DynamicDensity`.
    """

    relays: RelayWeights
    thermal_energy_density: float
    penalty: float
    effective_dof: float
    cost: float
    evaluations: int

    def model(self) -> HysteresisModel:
        """The relays with the thermal kernel (kT/V = 0: the static relays)."""
        if self.thermal_energy_density <= 0:
            return self.static
        return ThermalRelays(self.relays, ThermalParameters(self.thermal_energy_density,
                                                            ATTEMPT_TIME))


class _ThermalProfile(WeightProfile):
    """For fixed kT/V the populations x_r(t) depend on the field history alone, so M is
    linear in the weights *exactly* (no rate taken from the data): the columns are the
    cells' mean 2 x_r - 1 (:func:`~hystctl.models.thermal.population_design`)."""

    def __init__(self, train: Sequence[Experiment], grid: SmearedGrid) -> None:
        super().__init__(train, grid)
        self.fine = grid.relays(np.zeros(grid.n_cells), 0.0)
        self.dts = [np.ascontiguousarray(time_steps(len(e), e.time)) for e in self.train]

    def _design(self, *p: float) -> list[np.ndarray]:
        (kt,) = p
        out = []
        for e, dts in zip(self.train, self.dts, strict=True):
            h = np.ascontiguousarray(e.field, dtype=float)
            if kt <= 0:
                cols = self.grid.columns(h)
            else:
                x = 0.5 * (initial_orientation(self.fine, float(h[0])) + 1.0)
                cols = np.zeros((h.size, self.grid.n_cells))
                population_design(self.fine.coercive_fields, self.fine.interaction_fields,
                                  self.grid.cell, self.grid.share, x, h, dts, 1.0, kt,
                                  ATTEMPT_TIME, cols)
            out.append(np.hstack([cols, h[:, None]]) / self.span)
        return out

    def _record(self, relays: RelayWeights, p: tuple[float, ...], penalty: float,
                effective_dof: float) -> ThermalDensity:  # type: ignore[override]
        return ThermalDensity(relays=relays, thermal_energy_density=p[0], penalty=penalty,
                              effective_dof=effective_dof, cost=math.nan, evaluations=0)


class OneParameterFitter:
    """A density and one parameter of the model around it, fitted to one set of training
    files: the weights by NNLS at each value (the profile's), the value by
    :func:`log_search` over its bounds.

    The penalty is chosen once, by leave-one-loop-out cross-validation of the static
    density (the parameter 0), and held.  Subclasses name the profile (``profile_type``),
    what the parameter is (``what``) and the log grid's points (``points``).

    Parameters
    ----------
    train : sequence of Experiment
        Timed training files.
    settings : DensitySettings or None
        As :class:`DynamicDensityFitter`.
    sub : int
        Sub-relays per cell along each axis [-].
    """

    profile_type: type
    what: str
    points: int

    def __init__(self, train: Sequence[Experiment],
                 settings: dens.DensitySettings | None = None, sub: int = SUB_RELAYS) -> None:
        settings = settings or dens.DensitySettings(history="as_recorded", weighting="pooled")
        self.profile = self.profile_type(train, smeared_grid(train, settings, sub))
        self._static = self.profile.fit(0.0)

    @property
    def evaluations(self) -> int:
        """Forward evaluations so far [-]."""
        return self.profile.evaluations

    def static(self):
        """The density with the parameter 0 (the static base) [-]."""
        return self._static

    def at(self, value: float):
        """The weights refitted at a fixed value of the parameter [SI]."""
        return self.profile.fit(float(value))

    def fit(self, bounds: tuple[float, float], points: int | None = None):
        """The parameter in ``bounds`` (both > 0) [SI] at its lowest forward training cost
        (``points``: the log grid, default the class's)."""
        best = log_search(self.at, bounds, points or self.points, self.what)
        return replace(best, evaluations=self.profile.evaluations)


class ThermalDensityFitter(OneParameterFitter):
    """The density and kT/V of the thermal kernel (:class:`OneParameterFitter`).

    kT/V [A^2/m^2]: the best of a log grid of 11 points over the bounds (the default
    bounds' factor 1e8, a factor 6.3 apart; the creep is not monotonic in kT/V: too cold,
    nothing crosses a barrier; too hot, all is at equilibrium within a sample), then
    bounded Brent in log(kT/V) between that point's neighbours.  The training files
    need holds for the creep to be seen.
    """

    profile_type = _ThermalProfile
    what = "thermal"
    points = 11
