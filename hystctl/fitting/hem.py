"""The homogenized energy model (14) as a fit: identifiable parametrizations, initial guess.

Two coordinate sets: the combinations (C/eta, C*M_R, ...) of :func:`hem_parametrization`
and the physical observables (chi, M_irr, ...) of :func:`hem_observable_parametrization`,
which decorrelate the amplitudes from the density widths.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace

import numpy as np
from scipy import optimize

from hystctl.errors import ConfigError, FitError
from hystctl.fitting.least_squares import default_diff_step
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.densities import relay_grid
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

Build = Callable[[dict[str, float]], HysteresisModel]


# -----------------------------------------------------------------------------------
# The homogenized energy model (14): identifiable parametrization and initial guess
# -----------------------------------------------------------------------------------

#: Fitted coordinates of the HEM, in the paper's symbols.
HEM_FIT_NAMES = ("C/eta", "C*M_R", "Hc_bar", "b", "b_bar", "zeta")

#: Paper symbol -> HEMParameters field.
HEM_SYMBOL_FIELDS = {
    "Hc_bar": "coercive_field_mean",
    "M_R": "remanence",
    "eta": "reciprocal_slope",
    "b": "coercive_spread",
    "b_bar": "interaction_spread",
    "C": "density_scale",
    "zeta": "magnetoelastic_coupling",
}


def hem_parametrization(
    base: HEMParameters, quadrature: QuadratureSettings | None = None
) -> Build:
    """Factory of HEM models from the identifiable combinations of (14).

    Derivation.  With the relay kernel (7)-(8) and eps = 0 (so eta' = eta), the
    discretized bulk magnetization (14) is

        M(H) = C sum_ij w_ij [(H + H_e_j)/eta + Delta_ij M_R]
             = (C/eta) sum_ij w_ij (H + H_e_j) + (C M_R) sum_ij w_ij Delta_ij,

    where w_ij = exp(-H_e_j^2/b_bar) exp(-(H_c_i - Hc_bar)^2/b) v_i w_j and the
    relay states Delta_ij depend only on the field history and the thresholds
    +-H_c_i - H_e_j, i.e. on (Hc_bar, b, b_bar), not on C, M_R or eta.  So M
    depends on C, M_R and eta only through the reversible slope factor C/eta
    and the jump amplitude C*M_R: scaling (C, eta, M_R) -> (k C, k eta, M_R/k)
    leaves every M unchanged, and the strain lambda = zeta M^2 does not break
    the tie.  One of the three is therefore not identifiable from M-H or
    strain-H data (the SVD of the full Jacobian finds exactly this null
    direction, C^1 * eta^1 * M_R^-1).  For eps != 0 the kernel (7) mixes in
    Y^M zeta eps and the argument does not apply, so this parametrization
    requires ``kernel_strain == 0``.

    The fit therefore uses (C/eta, C*M_R, Hc_bar, b, b_bar, zeta), see
    :data:`HEM_FIT_NAMES`, and holds eta at ``base.reciprocal_slope`` (the
    reference value, e.g. 14 from Section 2.1); C = (C/eta) eta and
    M_R = (C*M_R)/C follow from that choice.  For the lognormal density (10),
    ``b`` is its dimensionless spread ``coercive_log_spread``.

    Parameters
    ----------
    base : HEMParameters
        Supplies eta, the density kind, the initial orientation and every
        value not in ``values``.
    quadrature : QuadratureSettings or None
        Discretization of (14).

    Returns
    -------
    callable
        ``build(values) -> HomogenizedEnergyModel`` with ``values`` keyed by
        :data:`HEM_FIT_NAMES`.
    """
    if base.kernel_strain != 0.0:
        raise ConfigError(
            "HEMParameters.kernel_strain must be 0 to fit C/eta and C*M_R: with eps != 0 the "
            "kernel (7) does not factor; set kernel_strain: 0"
        )
    eta = base.reciprocal_slope
    spread_field = "coercive_log_spread" if base.coercive_density == "lognormal" else \
        "coercive_spread"

    def build(values: dict[str, float]) -> HomogenizedEnergyModel:
        c = values["C/eta"] * eta
        params = replace(
            base,
            density_scale=c,
            remanence=values["C*M_R"] / c,
            coercive_field_mean=values["Hc_bar"],
            interaction_spread=values["b_bar"],
            magnetoelastic_coupling=values["zeta"],
            **{spread_field: values["b"]},
        )
        return HomogenizedEnergyModel(params, quadrature)

    return build


def hem_combinations(params: HEMParameters) -> dict[str, float]:
    """The fitted coordinates of a parameter set (for starting values and checks)."""
    spread = params.coercive_log_spread if params.coercive_density == "lognormal" else \
        params.coercive_spread
    return {
        "C/eta": params.density_scale / params.reciprocal_slope,
        "C*M_R": params.density_scale * params.remanence,
        "Hc_bar": params.coercive_field_mean,
        "b": spread,
        "b_bar": params.interaction_spread,
        "zeta": params.magnetoelastic_coupling,
    }


def loop_coercivity(experiment: Experiment) -> float:
    """Mean |H| where M changes sign, by linear interpolation [A/m]."""
    h, m = experiment.field, experiment.magnetization
    k = np.flatnonzero(np.sign(m[:-1]) * np.sign(m[1:]) < 0)
    if k.size == 0:
        raise FitError(
            f"{experiment.source or experiment.name}: M never changes sign, so the loop has "
            "no coercive field to start the fit from; give a full loop or initial values"
        )
    frac = m[k] / (m[k] - m[k + 1])
    return float(np.mean(np.abs(h[k] + frac * (h[k + 1] - h[k]))))


_GRID_COERCIVE = tuple(0.1 * 2.0 ** (k / 2) for k in range(12))
_GRID_INTERACTION = tuple(0.1 * 2.0 ** (k / 2) for k in range(15))


def hem_initial_guess(
    experiments: Sequence[Experiment],
    base: HEMParameters,
    quadrature: QuadratureSettings | None = None,
    max_samples: int = 600,
    refine: int = 4,
    fixed_mean: float | None = None,
) -> dict[str, float]:
    """Data-driven starting values of :data:`HEM_FIT_NAMES`.

    The density parameters set the relay thresholds; given them, M is linear in
    the amplitudes C/eta and C*M_R (see :func:`hem_parametrization`).  So the
    starting point is a coarse search over (Hc_bar, sqrt(b/2), sqrt(b_bar/2)) on
    a grid scaled by the loop's coercive field H_coer (zero crossings of M):
    Hc_bar / H_coer in {0.05, 0.3, 1}, the spreads' standard deviations over
    H_coer from 0.1 to 6 and from 0.1 to 16 in steps of sqrt(2) (the cost
    valley in the spreads is narrow: a factor-3 grid misses it).  For the
    lognormal density the coercive axis is its dimensionless spread, 0.1 to 6.
    For each candidate the relay history is run once and the two amplitudes follow by linear least
    squares (variable projection).  The cost has several valleys, so the
    ``refine`` best grid points are refined by least squares in this projected
    three-parameter problem, and the lowest wins.  zeta comes from the strain by
    linear least squares on M^2, or from ``base`` without strain data.  Uses the
    experiment with the largest field amplitude, subsampled to at most
    ``max_samples`` samples.  With
    ``fixed_mean`` the mean coercive field Hc_bar is held at that value [A/m].
    """
    exp = max(experiments, key=lambda e: float(np.max(np.abs(e.field))))
    stride = max(1, int(math.ceil(len(exp) / max_samples)))
    h = exp.field[::stride]
    m = exp.magnetization[::stride]
    time = exp.time[::stride] if exp.time is not None else None
    hcoer = loop_coercivity(exp)
    lognormal = base.coercive_density == "lognormal"
    spread_field = "coercive_log_spread" if lognormal else "coercive_spread"

    def trial_params(theta: np.ndarray) -> HEMParameters:
        values = np.exp(theta)
        if mean_fixed is not None:
            values = np.concatenate(([mean_fixed], values))
        mean, spread, inter = values
        return replace(base, coercive_field_mean=float(mean), interaction_spread=float(inter),
                       kernel_strain=0.0, **{spread_field: float(spread)})

    def projection(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        trial = trial_params(theta)
        model = HomogenizedEnergyModel(trial, quadrature)
        mm = model.magnetization(h, time)
        reversible = model.slope * h + model.offset
        basis = np.column_stack([
            reversible / (trial.density_scale / trial.reciprocal_slope),
            (mm - reversible) / (trial.density_scale * trial.remanence),
        ])
        coef, *_ = np.linalg.lstsq(basis, m, rcond=None)
        return (basis @ coef - m) / span, coef

    span = float(np.ptp(m)) or 1.0
    candidates = []
    mean_fixed = None if fixed_mean is None else float(fixed_mean)
    means = (0.05, 0.3, 1.0) if mean_fixed is None else (None,)
    for r_mean in means:
        for r_c in _GRID_COERCIVE:
            for r_e in _GRID_INTERACTION:
                spread = r_c if lognormal else 2.0 * (r_c * hcoer) ** 2
                theta = np.log([spread, 2.0 * (r_e * hcoer) ** 2])
                if r_mean is not None:
                    theta = np.concatenate(([math.log(r_mean * hcoer)], theta))
                res, coef = projection(theta)
                if np.all(coef > 0):
                    candidates.append((float(res @ res), theta))
    if not candidates:
        raise FitError(
            f"{exp.source or exp.name}: no starting point with positive slope and jump "
            "amplitude fits this loop; check the data's sign convention"
        )
    # The cost has several valleys; refine the best few grid points in the
    # projected (3-parameter) problem and keep the lowest.
    candidates.sort(key=lambda c: c[0])
    best = None
    for _, theta in candidates[:refine]:
        sol = optimize.least_squares(lambda th: projection(th)[0], theta,
                                     diff_step=default_diff_step([exp]), max_nfev=100)
        res, coef = projection(sol.x)
        if np.all(coef > 0) and (best is None or res @ res < best[0]):
            best = (float(res @ res), sol.x, coef)
    if best is None:
        best = (candidates[0][0], candidates[0][1], projection(candidates[0][1])[1])
    _, theta, (a, c) = best
    trial = trial_params(theta)
    guess = hem_combinations(trial)
    guess["C/eta"], guess["C*M_R"] = float(a), float(c)
    strains = [(e.magnetization, e.strain) for e in experiments if e.strain is not None]
    if strains:
        m2 = np.concatenate([mm**2 for mm, _ in strains])
        lam = np.concatenate([s for _, s in strains])
        zeta = float(m2 @ lam / (m2 @ m2))
        if zeta > 0:
            guess["zeta"] = zeta
    return guess


# -----------------------------------------------------------------------------------
# The HEM in its physical observables: reversible susceptibility and irreversible
# saturation (decorrelates the amplitudes from the density widths)
# -----------------------------------------------------------------------------------

#: Fitted coordinates of the HEM in observables, in the paper's symbols.
HEM_OBSERVABLE_NAMES = ("chi", "M_irr", "Hc_bar", "b", "b_bar", "zeta")


def hem_density_sum(params: HEMParameters, quadrature: QuadratureSettings | None = None) -> float:
    """sum_ij w_ij of (14): the discretized density mass [A^2/m^2].

    Depends on the density shape (Hc_bar, b, b_bar, the density kind) and on the
    quadrature (truncation, points), not on C, M_R, eta or zeta.
    """
    return float(relay_grid(params, quadrature or QuadratureSettings()).weights.sum())


def hem_observables(
    params: HEMParameters, quadrature: QuadratureSettings | None = None
) -> dict[str, float]:
    """The observable coordinates :data:`HEM_OBSERVABLE_NAMES` of a parameter set [SI].

    ``chi = C sum(w) / eta'`` [1] and ``M_irr = C M_R sum(w) eta / eta'`` [A/m];
    with eps = 0 (eta' = eta) ``M_irr = C M_R sum(w)``.
    """
    s = hem_density_sum(params, quadrature)
    eta_eff = params.effective_reciprocal_slope
    spread = params.coercive_log_spread if params.coercive_density == "lognormal" else \
        params.coercive_spread
    return {
        "chi": params.density_scale * s / eta_eff,
        "M_irr": params.density_scale * params.remanence * s * params.reciprocal_slope / eta_eff,
        "Hc_bar": params.coercive_field_mean,
        "b": spread,
        "b_bar": params.interaction_spread,
        "zeta": params.magnetoelastic_coupling,
    }


def hem_observable_parameters(
    base: HEMParameters, values: Mapping[str, float],
    quadrature: QuadratureSettings | None = None,
) -> HEMParameters:
    """HEMParameters of observable values, eta from ``base`` (see the parametrization)."""
    spread_field = "coercive_log_spread" if base.coercive_density == "lognormal" else \
        "coercive_spread"
    shape = replace(
        base,
        coercive_field_mean=float(values["Hc_bar"]),
        interaction_spread=float(values["b_bar"]),
        magnetoelastic_coupling=float(values.get("zeta", base.magnetoelastic_coupling)),
        **{spread_field: float(values["b"])},
    )
    s = hem_density_sum(shape, quadrature)
    eta = base.reciprocal_slope
    c = float(values["chi"]) * eta / s
    return replace(shape, density_scale=c, remanence=float(values["M_irr"]) / (c * s))


def hem_observable_parametrization(
    base: HEMParameters, quadrature: QuadratureSettings | None = None
) -> Build:
    """Factory of HEM models from the observables (chi, M_irr, Hc_bar, b, b_bar, zeta).

    Derivation.  With the relay kernel (7)-(8) and eps = 0 (eta' = eta), (14) is

        M(H) = C sum_ij w_ij [(H + H_e_j)/eta + Delta_ij M_R]
             = chi [H + <H_e>_w] + M_irr <Delta>_w,

    with ``S = sum_ij w_ij`` (the discretized density mass), the normalized
    averages ``<x>_w = sum_ij w_ij x_ij / S``, the reversible susceptibility
    ``chi = C S / eta`` [1] (the slope dM/dH between switching events) and the
    irreversible saturation ``M_irr = C M_R S`` [A/m] (M at positive saturation
    minus the reversible part).  The normalized averages depend on the density
    *shape* (Hc_bar, b, b_bar) only; the amplitudes chi, M_irr are what the loop
    shows directly (its slope and its height).

    Why this decorrelates.  For the normal densities (9), (11) on domains
    truncated at t standard deviations, ``S ~ pi sqrt(b b_bar) erf(t)^2`` (less
    where Hc_bar - t sqrt(b/2) < 0 cuts the coercive domain).  In the
    (C/eta, C*M_R) coordinates a relative change d ln b therefore changes the
    reversible slope and the jump height by ~d ln b / 2 as well as moving the
    thresholds: the amplitude columns and the width columns of the Jacobian
    are nearly parallel (the SVD found C/eta^1 * b^0.1 * b_bar^-0.3 at
    relative singular value 0.01).  In (chi, M_irr) the width parameters only
    redistribute a fixed mass over the thresholds, so d M / d ln b is the pure
    shape change and the columns are nearly orthogonal.  The derived
    combinations C/eta = chi / S and C*M_R = M_irr / S follow with delta-method
    intervals (S is smooth in the shape parameters).  C, M_R and eta stay
    individually non-identifiable (the scaling (C, eta, M_R) -> (kC, k eta, M_R/k)
    leaves M unchanged), so eta is held at ``base.reciprocal_slope``:
    C = chi eta / S and M_R = M_irr / (chi eta).  Requires ``kernel_strain == 0``.
    ``values`` may omit ``zeta`` (then ``base``'s value is used).
    """
    if base.kernel_strain != 0.0:
        raise ConfigError(
            "HEMParameters.kernel_strain must be 0 to fit chi and M_irr: with eps != 0 the "
            "kernel (7) does not factor; set kernel_strain: 0"
        )

    def build(values: dict[str, float]) -> HomogenizedEnergyModel:
        return HomogenizedEnergyModel(hem_observable_parameters(base, values, quadrature),
                                      quadrature)

    return build
