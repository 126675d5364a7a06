"""The homogenized energy model (14) as a fit: its identifiable parametrizations.

Two coordinate sets: the combinations (C/eta, C*M_R, ...) of :func:`hem_parametrization`
and the physical observables (chi, M_irr, ...) of :func:`hem_observable_parametrization`,
which decorrelate the amplitudes from the density widths.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np

from hystctl.errors import ConfigError, FitError
from hystctl.measurements import Experiment
from hystctl.models.base import HysteresisModel
from hystctl.models.densities import relay_grid
from hystctl.models.hem import HomogenizedEnergyModel
from hystctl.models.parameters import HEMParameters, QuadratureSettings

Build = Callable[[dict[str, float]], HysteresisModel]


# -----------------------------------------------------------------------------------
# The homogenized energy model (14): identifiable parametrization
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
