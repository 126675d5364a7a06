"""Fit the nonparametric static density of :mod:`hystctl.models.nonparametric` to loops.

For a fixed field history every relay's orientation is known, so the model

    M = chi H + M_0 + sum_r W_r Delta_r

is linear in (W >= 0, chi >= 0, M_0).  :func:`fit_density` solves

    min sum_loops || (A x - M) / range(M) ||^2 + lambda s || L W ||^2,   W, chi >= 0,

by non-negative least squares on the stacked system (scipy.optimize.nnls; the
free offset, where fitted, as the difference of two non-negative columns), with
L the second differences of W along H_c (each H_e row) and along H_e (each H_c
column) of the grid.  lambda is chosen by leave-one-loop-out cross-validation
on a log grid (decades, then the half-decades beside the best): each loop is
held out in turn, and the lambda with the smallest
mean held-out RMSE (as % of each loop's own M range) wins; on a tie the larger,
smoother lambda.  Every loop is a fold, the smallest and largest included:
with three or four loops a single interior fold picks lambda by chance, and
the extrapolating folds are what rule out a rough density.  The grid is scaled by
s = trace(A^T A) / trace(L^T L) (of the scaled relay columns) so the same relative
grid suits every data set.  range(M) is each loop's own range (``weighting="loop"``,
the default: every loop counts alike, as in the held-out error) or the pooled one.

History.  Measured concentric loops are recorded in their cyclic steady state
(the sample was cycled before recording).  With ``history="cyclic"`` each
loop is run once before its recorded pass, so the relay states at its first
sample are those of the steady state; ``"as_recorded"`` starts from the
initial orientation at the first sample (the synthetic drives); ``"auto"``
picks cyclic for a record that starts and ends at its field maximum or minimum.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from hystctl.measurements import Experiment
from hystctl.models.nonparametric import (
    NonparametricRelayModel,
    RelayWeights,
    data_grid,
    relay_states,
)

HISTORIES = ("auto", "cyclic", "as_recorded")
PENALTY_GRID = tuple(10.0**k for k in range(-4, 4))


@dataclass(frozen=True)
class DensitySettings:
    """How :func:`fit_density` discretizes and regularizes.

    Attributes
    ----------
    coercive_points, interaction_points : int
        Grid of :func:`~hystctl.models.nonparametric.data_grid` before the
        triangle cut [-].
    field_scale : float or None
        H_0 of the asinh spacing [A/m]; None: a quarter of the smallest loop's
        field amplitude.
    penalties : tuple of float
        Relative smoothness penalties tried by cross-validation [1].
    refine : bool
        Also try the geometric midpoints between the best penalty and its
        neighbours (half-decade steps on the default decade grid) [-].
    fit_offset : bool
        Fit a constant M_0 (else M_0 = 0) [-].
    history : str
        ``"auto"``, ``"cyclic"`` or ``"as_recorded"`` (module docstring) [-].
    initial_orientation : str
        Relay state before the first input [-].
    weighting : str
        ``"loop"``: each loop's residual in units of its own M range (every loop
        counts alike, as in the held-out error); ``"pooled"``: all in units of the
        pooled range (large loops dominate, as in :func:`hystctl.fitting.fit_model`) [-].
    max_samples : int
        Samples per loop in the least-squares rows (every k-th; the relay states
        are still run along the whole history, and the reported fit errors use
        every sample) [-].
    symmetric : bool
        Tie the weights of the relays at (H_c, H_e) and (H_c, -H_e): the Preisach
        symmetry mu(alpha, beta) = mu(-beta, -alpha) of a material without a bias
        field, which the normal interaction density (11) has too.  A free density can
        carry a constant M offset in relays that switch only at the largest fields; a
        symmetric one cannot.  The data grid then has an even number of H_e nodes
        (``interaction_points`` + 1 when odd): a relay on H_e = 0 is its own mirror and,
        unswitched, keeps the demagnetized +1, a constant [-].
    """

    coercive_points: int = 16
    interaction_points: int = 33
    field_scale: float | None = None
    penalties: tuple[float, ...] = PENALTY_GRID
    refine: bool = True
    fit_offset: bool = False
    history: str = "auto"
    initial_orientation: str = "demagnetized"
    weighting: str = "loop"
    max_samples: int = 500
    symmetric: bool = False

    def __post_init__(self) -> None:
        if self.weighting not in ("loop", "pooled"):
            raise ValueError(f"DensitySettings.weighting = {self.weighting!r}; use loop or pooled")
        if self.history not in HISTORIES:
            raise ValueError(f"DensitySettings.history = {self.history!r}; use one of "
                             f"{', '.join(HISTORIES)}")
        if not self.penalties or min(self.penalties) <= 0:
            raise ValueError("DensitySettings.penalties must be positive numbers [1]")
        if self.max_samples < 10:
            raise ValueError("DensitySettings.max_samples must be >= 10")
        if self.coercive_points < 3 or self.interaction_points < 3:
            raise ValueError("DensitySettings needs at least 3 points on each axis")


@dataclass(frozen=True)
class DensityFit:
    """Result of :func:`fit_density`.

    Attributes
    ----------
    weights : RelayWeights
        The fitted relay population [SI].
    penalty : float
        The chosen relative penalty lambda [1].
    penalties : tuple of float
        The penalties tried [1].
    cv_error : ndarray, shape (len(penalties), folds)
        Held-out RMSE of each fold at each penalty, % of that loop's M range [%].
    folds : tuple of str
        Names of the held-out loops [-].
    fit_error : dict
        Training RMSE per loop at the chosen penalty, % of the loop's M range [%].
    cyclic : tuple of bool
        Whether each loop was run in its cyclic steady state [-].
    effective_dof : float
        Effective degrees of freedom of the penalized fit (:func:`effective_dof`) [-].
    """

    weights: RelayWeights
    penalty: float
    penalties: tuple[float, ...]
    cv_error: np.ndarray
    folds: tuple[str, ...]
    fit_error: dict[str, float]
    cyclic: tuple[bool, ...]
    effective_dof: float = math.nan

    @property
    def heldout_error(self) -> dict[str, float]:
        """Held-out RMSE of each fold at the chosen penalty [% of the loop's M range]."""
        k = self.penalties.index(self.penalty)
        return dict(zip(self.folds, self.cv_error[k].tolist(), strict=True))

    def model(self) -> NonparametricRelayModel:
        return NonparametricRelayModel(self.weights)


def is_closed_loop(experiment: Experiment, tolerance: float = 0.01) -> bool:
    """True where the record starts and ends at its field maximum (or minimum)."""
    h = np.asarray(experiment.field, dtype=float)
    span = float(np.ptp(h))
    if span <= 0 or abs(h[-1] - h[0]) > tolerance * span:
        return False
    return bool(h[0] >= h.max() - tolerance * span or h[0] <= h.min() + tolerance * span)


def is_cyclic(experiment: Experiment, history: str) -> bool:
    """Whether ``experiment`` is simulated as a periodic steady state (``history``)."""
    return history == "cyclic" or (history == "auto" and is_closed_loop(experiment))


def loop_states(weights: RelayWeights, experiment: Experiment, cyclic: bool) -> np.ndarray:
    """Relay orientations along ``experiment`` (after one warm-up pass if ``cyclic``)."""
    h = np.asarray(experiment.field, dtype=float)
    if not cyclic:
        return relay_states(weights, h)
    return relay_states(weights, np.concatenate([h, h]))[h.size:]


def predict_loop(weights: RelayWeights, experiment: Experiment, cyclic: bool) -> np.ndarray:
    """M [A/m] of the relay population along ``experiment`` (compiled model)."""
    model = NonparametricRelayModel(weights)
    h = np.asarray(experiment.field, dtype=float)
    state = model.state_after(h) if cyclic else None
    return model.magnetization(h, None, state)


def smoothness_operator(coercive: np.ndarray, interaction: np.ndarray) -> np.ndarray:
    """Second differences of the weights along each grid axis, shape (rows, R) [1]."""
    hc = np.unique(coercive)
    he = np.unique(interaction)
    index = {(float(c), float(e)): r for r, (c, e) in enumerate(zip(coercive, interaction,
                                                                  strict=True))}
    rows = []
    for i in range(len(hc)):
        for j in range(len(he)):
            for di, dj in ((1, 0), (0, 1)):
                keys = [(i - di, j - dj), (i, j), (i + di, j + dj)]
                if all(0 <= a < len(hc) and 0 <= b < len(he) for a, b in keys):
                    rs = [index.get((float(hc[a]), float(he[b]))) for a, b in keys]
                    if None not in rs:
                        row = np.zeros(len(coercive))
                        row[rs] = (1.0, -2.0, 1.0)
                        rows.append(row)
    return np.array(rows).reshape(-1, len(coercive))


def _design(grid: RelayWeights, experiments, cyclic, fit_offset: bool) -> list[np.ndarray]:
    out = []
    for e, cyc in zip(experiments, cyclic, strict=True):
        cols = [loop_states(grid, e, cyc), np.asarray(e.field, float)[:, None]]
        if fit_offset:
            n = len(e)
            cols.append(np.column_stack([np.ones(n), -np.ones(n)]))
        out.append(np.hstack(cols))
    return out


def compress(a: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, Q'y) of the thin QR factorization A = QR, where A has more rows than columns.

    ||A x - y||^2 = ||R x - Q'y||^2 + ||y - Q Q'y||^2, the last term free of x, so every
    least-squares problem in A (penalized, non-negative) has the same minimizer in the
    square (R, Q'y): NNLS then works on as many rows as columns instead of every sample.
    """
    if a.shape[0] <= a.shape[1]:
        return a, y
    q, r = np.linalg.qr(a, mode="reduced")
    return r, q.T @ y


def solve(a: np.ndarray, y: np.ndarray, lap: np.ndarray, lam: float) -> np.ndarray:
    """NNLS of the stacked system [A; sqrt(lam) [L 0]] x = [y; 0] (A compressed first)."""
    a, y = compress(a, y)
    pen = np.zeros((lap.shape[0], a.shape[1]))
    pen[:, :lap.shape[1]] = math.sqrt(lam) * lap
    x, _ = optimize.nnls(np.vstack([a, pen]), np.concatenate([y, np.zeros(lap.shape[0])]),
                         maxiter=50 * a.shape[1])
    return x


def effective_dof(a: np.ndarray, lap: np.ndarray, lam: float, x: np.ndarray) -> float:
    """Effective degrees of freedom of the penalized NNLS solution ``x`` [-].

    On the active set (the columns NNLS left free, x > 0) the solution is the
    ridge-like least squares (A'A + lam P'P)^-1 A'y, so its degrees of freedom are
    trace((A'A + lam P'P)^-1 A'A) (Hastie & Tibshirani, Generalized Additive Models,
    1990, sec. 3.5): what an information criterion charges for the fit, far fewer
    than the active relays when the smoothness penalty binds.
    """
    act = np.flatnonzero(x > 0)
    if act.size == 0:
        return 0.0
    aa = a[:, act]
    pen = np.zeros((lap.shape[0], a.shape[1]))
    pen[:, :lap.shape[1]] = lap
    pp = pen[:, act]
    gram = aa.T @ aa
    return float(np.trace(np.linalg.solve(gram + lam * (pp.T @ pp)
                                          + 1e-12 * np.trace(gram) / act.size
                                          * np.eye(act.size), gram)))


def _weights(grid: RelayWeights, x: np.ndarray, fit_offset: bool) -> RelayWeights:
    r = grid.coercive_fields.size
    offset = x[r + 1] - x[r + 2] if fit_offset else 0.0
    return RelayWeights(grid.coercive_fields, grid.interaction_fields, x[:r].copy(),
                        float(x[r]), float(offset), grid.initial_orientation)


def rmse_percent(model_m: np.ndarray, data_m: np.ndarray) -> float:
    """RMS of model - data as a percentage of the data's range [%]."""
    span = float(np.ptp(data_m))
    return 100.0 * float(np.sqrt(np.mean((model_m - data_m) ** 2))) / span


def grid_range(experiments: Sequence[Experiment], settings: DensitySettings
               ) -> tuple[float, float]:
    """(H_max, H_0) of the data grid: the largest |H| and the asinh scale [A/m]."""
    amps = [0.5 * float(np.ptp(e.field)) + abs(float(np.mean([np.max(e.field),
                                                                np.min(e.field)])))
            for e in experiments]
    field_max = max(float(np.max(np.abs(e.field))) for e in experiments)
    return field_max, settings.field_scale or 0.25 * min(amps)


def interaction_nodes(settings: DensitySettings) -> int:
    """H_e nodes of the data grid before the triangle cut [-]."""
    n_e = settings.interaction_points
    if settings.symmetric and n_e % 2:
        # no relay on H_e = 0: it is its own mirror and, in the demagnetized state
        # (+1 for H_e >= 0) an unswitched one is a constant that can carry an M offset
        n_e += 1
    return n_e


def data_cells(experiments: Sequence[Experiment], settings: DensitySettings) -> RelayWeights:
    """The relays of :func:`fit_density`'s data grid for ``experiments`` (zero weights)."""
    field_max, scale = grid_range(experiments, settings)
    hc, he = data_grid(field_max, scale, settings.coercive_points, interaction_nodes(settings))
    return RelayWeights(hc, he, np.zeros(hc.size), 0.0, 0.0, settings.initial_orientation)


def mirror_expansion(coercive: np.ndarray, interaction: np.ndarray) -> np.ndarray:
    """E (R x G) with W = E w: relay pairs (H_c, H_e), (H_c, -H_e) share one weight [1].

    Each column has ones at a relay and its mirror image (one one for a relay on
    H_e = 0, or without a mirror on the grid; positions matched to 1e-7 of the
    grid's field scale).
    """
    hc, he = np.asarray(coercive, float), np.asarray(interaction, float)
    tol = 1e-7 * float(np.max(np.abs(he), initial=0.0) + np.max(hc, initial=0.0))
    groups, seen = [], set()
    for i in range(hc.size):
        if i in seen:
            continue
        d = np.abs(hc - hc[i]) + np.abs(he + he[i])
        j = int(np.argmin(d))
        g = [i] if d[j] > tol or j == i or j in seen else [i, j]
        seen.update(g)
        groups.append(g)
    expand = np.zeros((hc.size, len(groups)))
    for k, g in enumerate(groups):
        expand[g, k] = 1.0
    return expand


def _relays(exps, settings, grid) -> RelayWeights:
    if grid is None:
        return data_cells(exps, settings)
    hc, he = (np.asarray(g, dtype=float).ravel() for g in grid)
    return RelayWeights(hc, he, np.zeros(hc.size), 0.0, 0.0, settings.initial_orientation)


def cross_validate(design, ys, lap, penalties, scale) -> np.ndarray:
    """Held-out RMSE [% of the loop's range] of each loop (column) at each penalty (row)."""
    cv = np.empty((len(penalties), len(ys)))
    # each loop's rows compressed once (:func:`compress`): a fold stacks the others'
    folds = [compress(d, y) for d, y in zip(design, ys, strict=True)]
    for k in range(len(ys)):
        keep = [q for q in range(len(ys)) if q != k]
        a, y = compress(np.vstack([folds[q][0] for q in keep]),
                        np.concatenate([folds[q][1] for q in keep]))
        for i, rel in enumerate(penalties):
            x = solve(a, y, lap, rel * scale)
            cv[i, k] = rmse_percent(design[k] @ x, ys[k])
    return cv


def best_penalty(cv: np.ndarray) -> int:
    """Row of the smallest mean held-out error; ties (to 1e-9) go to the larger penalty."""
    mean = cv.mean(axis=1)
    return int(np.flatnonzero(mean <= mean.min() * (1.0 + 1e-9))[-1])


def _system(exps: Sequence[Experiment], settings: DensitySettings, grid):
    """The least-squares system of :func:`fit_density`: (relays, cyclic flags, each loop's
    scaled design rows and data, the smoothness operator, the mirror expansion or None,
    the penalty scale)."""
    relays = _relays(exps, settings, grid)
    cyclic = tuple(is_cyclic(e, settings.history) for e in exps)
    span = float(np.ptp(np.concatenate([e.magnetization for e in exps])))
    scales = [span if settings.weighting == "pooled" else float(np.ptp(e.magnetization))
              for e in exps]
    rows = [slice(None, None, max(1, -(-len(e) // settings.max_samples))) for e in exps]
    design = [d[rw] / sc for d, rw, sc in zip(_design(relays, exps, cyclic, settings.fit_offset),
                                              rows, scales, strict=True)]
    ys = [np.asarray(e.magnetization, float)[rw] / sc
          for e, rw, sc in zip(exps, rows, scales, strict=True)]
    lap = smoothness_operator(relays.coercive_fields, relays.interaction_fields)
    r_full = relays.coercive_fields.size
    expand = None
    if settings.symmetric:
        # solve for one weight per mirror pair: columns summed, the penalty on W = E w
        expand = mirror_expansion(relays.coercive_fields, relays.interaction_fields)
        design = [np.hstack([d[:, :r_full] @ expand, d[:, r_full:]]) for d in design]
        lap = lap @ expand
    r = r_full if expand is None else expand.shape[1]
    a_all = np.vstack(design)
    scale = float(np.sum(a_all[:, :r] ** 2)) / max(float(np.sum(lap**2)), 1e-300)
    return relays, cyclic, design, ys, lap, expand, scale


def leave_one_out(experiments: Sequence[Experiment], settings: DensitySettings,
                  penalty: float) -> list[np.ndarray]:
    """M [A/m] of each loop predicted by the density fitted on the others at ``penalty``.

    The system of :func:`fit_density` on every loop (the grid and the penalty scale of
    all loops), each loop's rows compressed once; each fold stacks the others' and is
    solved by the same non-negative least squares.
    """
    exps = list(experiments)
    if len(exps) < 2:
        raise ValueError("leave_one_out needs two or more loops")
    relays, cyclic, design, ys, lap, expand, scale = _system(exps, settings, None)
    folds = [compress(d, y) for d, y in zip(design, ys, strict=True)]
    out = []
    for k, e in enumerate(exps):
        keep = [q for q in range(len(exps)) if q != k]
        x = solve(np.vstack([folds[q][0] for q in keep]),
                  np.concatenate([folds[q][1] for q in keep]), lap, penalty * scale)
        if expand is not None:
            r = expand.shape[1]
            x = np.concatenate([expand @ x[:r], x[r:]])
        out.append(predict_loop(_weights(relays, x, settings.fit_offset), e, cyclic[k]))
    return out


def leave_one_out_chosen(experiments: Sequence[Experiment], settings: DensitySettings
                         ) -> tuple[list[np.ndarray], list[float]]:
    """M [A/m] of each loop predicted by the density fitted on the others, each fold's
    penalty chosen without the loop it predicts.

    Every fold ``k`` is solved at every penalty of ``settings.penalties`` (the system of
    :func:`leave_one_out`: the grid and the penalty scale of all loops).  Fold ``k``'s
    penalty is the one whose mean held-out error over the *other* folds is smallest
    (:func:`best_penalty` on those columns), so a loop's own held-out error never chooses
    the penalty it is scored at, and no choice of training files enters.  Returns the
    predictions and each fold's penalty [1].
    """
    exps = list(experiments)
    if len(exps) < 3:
        raise ValueError("leave_one_out_chosen needs three or more loops")
    relays, cyclic, design, ys, lap, expand, scale = _system(exps, settings, None)
    pens = sorted(settings.penalties)
    comp = [compress(d, y) for d, y in zip(design, ys, strict=True)]
    xs, cv = [], np.empty((len(pens), len(exps)))
    for k in range(len(exps)):
        keep = [q for q in range(len(exps)) if q != k]
        a, y = compress(np.vstack([comp[q][0] for q in keep]),
                        np.concatenate([comp[q][1] for q in keep]))
        xk = [solve(a, y, lap, rel * scale) for rel in pens]
        cv[:, k] = [rmse_percent(design[k] @ x, ys[k]) for x in xk]
        xs.append(xk)
    out, chosen = [], []
    for k, e in enumerate(exps):
        i = best_penalty(np.delete(cv, k, axis=1))
        x = xs[k][i]
        if expand is not None:
            r = expand.shape[1]
            x = np.concatenate([expand @ x[:r], x[r:]])
        out.append(predict_loop(_weights(relays, x, settings.fit_offset), e, cyclic[k]))
        chosen.append(pens[i])
    return out, chosen


def fit_density(experiments: Sequence[Experiment], settings: DensitySettings | None = None,
                grid: tuple[np.ndarray, np.ndarray] | None = None) -> DensityFit:
    """Fit relay weights, chi (and M_0) to ``experiments``, lambda by cross-validation.

    ``grid`` gives the relays' (H_c, H_e) [A/m] instead of :func:`data_grid`'s
    (e.g. the HEM's own quadrature nodes); the smoothness operator then works
    on its distinct H_c and H_e values as grid axes.
    """
    settings = settings or DensitySettings()
    exps = list(experiments)
    if len(exps) < 2:
        raise ValueError("fit_density needs two or more loops (one is held out at a time)")
    relays, cyclic, design, ys, lap, expand, scale = _system(exps, settings, grid)
    r_full = relays.coercive_fields.size
    a_all = np.vstack(design)
    r = r_full if expand is None else expand.shape[1]
    pens = sorted(settings.penalties)
    cv = cross_validate(design, ys, lap, pens, scale)
    if settings.refine and len(pens) > 1:
        k = best_penalty(cv)
        extra = [math.sqrt(pens[j] * pens[k]) for j in (k - 1, k + 1) if 0 <= j < len(pens)]
        cv = np.vstack([cv, cross_validate(design, ys, lap, extra, scale)])
        order = np.argsort(pens + extra, kind="stable")
        pens, cv = [(pens + extra)[i] for i in order], cv[order]
    lam = pens[best_penalty(cv)]
    x = solve(a_all, np.concatenate(ys), lap, lam * scale)
    edf = effective_dof(a_all, lap, lam * scale, x)
    if expand is not None:
        x = np.concatenate([expand @ x[:r], x[r:]])
    weights = _weights(relays, x, settings.fit_offset)
    fit_error = {e.name: rmse_percent(predict_loop(weights, e, c), e.magnetization)
                 for e, c in zip(exps, cyclic, strict=True)}
    return DensityFit(weights, lam, tuple(pens),
                      cv, tuple(e.name for e in exps), fit_error, cyclic, edf)


def heldout_error(train: Sequence[Experiment], test: Experiment,
                  settings: DensitySettings | None = None) -> tuple[DensityFit, float]:
    """Fit on ``train`` (lambda by their own cross-validation), predict ``test``.

    Returns the fit and the RMSE of the prediction, % of ``test``'s own M range [%].
    """
    settings = settings or DensitySettings()
    fit = fit_density(train, settings)
    m = predict_loop(fit.weights, test, is_cyclic(test, settings.history))
    return fit, rmse_percent(m, test.magnetization)
