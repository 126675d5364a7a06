"""Densities of coercive and interaction fields and their quadrature.

The bulk model (12) integrates the relay kernel against an (unnormalized)
coercive-field density, normal (9) or lognormal (10), and a normal
interaction-field density (11).  Following Section 2.1, the domains are truncated
where the densities have decayed and each is integrated with a composite
Gauss-Legendre rule, giving the double sum (14).  The normalization constants
C_1, C_2 are absorbed into C, as in the paper.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from hystctl.models.parameters import HEMParameters, QuadratureSettings


@functools.lru_cache(maxsize=64)
def _gauss_legendre(points: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-1, 1], cached (read-only arrays)."""
    x, w = np.polynomial.legendre.leggauss(points)
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


def composite_gauss_legendre(
    lower: float, upper: float, points: int, points_per_panel: int
) -> tuple[np.ndarray, np.ndarray]:
    """Abscissas and weights of a composite Gauss-Legendre rule on [lower, upper].

    Parameters
    ----------
    lower, upper : float
        Interval end points [same unit as the integration variable].
    points : int
        Total number of abscissas; a multiple of ``points_per_panel`` [-].
    points_per_panel : int
        Gauss-Legendre order on each of the equal panels [-].

    Returns
    -------
    nodes, weights : ndarray
        Abscissas (increasing) and weights; ``weights.sum() == upper - lower``.
    """
    if upper <= lower:
        raise ValueError(f"empty quadrature interval [{lower}, {upper}]")
    panels = points // points_per_panel
    x, w = _gauss_legendre(points_per_panel)
    edges = np.linspace(lower, upper, panels + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    nodes = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    weights = (half[:, None] * w[None, :]).ravel()
    return nodes, weights


def normal_coercive_density(hc: np.ndarray, mean: float, spread: float) -> np.ndarray:
    """Normal coercive density (9), unnormalized: exp(-(Hc - mean)^2 / b) [1]."""
    return np.exp(-((hc - mean) ** 2) / spread)


def lognormal_coercive_density(hc: np.ndarray, mean: float, log_spread: float) -> np.ndarray:
    """Lognormal coercive density (10), unnormalized: exp(-[ln(Hc/mean)/(2b)]^2) [1]."""
    return np.exp(-((np.log(hc / mean) / (2.0 * log_spread)) ** 2))


def interaction_density(he: np.ndarray, spread: float) -> np.ndarray:
    """Normal interaction-field density (11), unnormalized: exp(-He^2 / b_bar) [1]."""
    return np.exp(-(he**2) / spread)


@dataclass(frozen=True)
class RelayGrid:
    """The discretized relay population of (14).

    Attributes
    ----------
    coercive_fields : ndarray, shape (N_i,)
        Coercive-field abscissas :math:`H_{c_i}` [A/m].
    interaction_fields : ndarray, shape (N_j,)
        Interaction-field abscissas :math:`H_{e_j}` [A/m].
    weights : ndarray, shape (N_i, N_j)
        Density times quadrature weight,
        :math:`f(H_{c_i}) \\tilde f(H_{e_j}) v_i w_j` [A^2/m^2].
    """

    coercive_fields: np.ndarray
    interaction_fields: np.ndarray
    weights: np.ndarray

    @property
    def up_thresholds(self) -> np.ndarray:
        """Applied field at which relay (i, j) switches up: H_c - H_e [A/m], shape (N_i, N_j)."""
        return self.coercive_fields[:, None] - self.interaction_fields[None, :]

    @property
    def down_thresholds(self) -> np.ndarray:
        """Applied field at which relay (i, j) switches down: -H_c - H_e [A/m]."""
        return -self.coercive_fields[:, None] - self.interaction_fields[None, :]


def relay_grid(params: HEMParameters, quadrature: QuadratureSettings) -> RelayGrid:
    """Build the truncated, discretized relay population of (14).

    The coercive domain is [max(0, mean - t*sigma), mean + t*sigma] for (9), with
    sigma = sqrt(b/2) and t = ``quadrature.truncation``; for (10) the rule is
    applied in ln(H_c / mean) over [-t*sigma_l, t*sigma_l] with
    sigma_l = sqrt(2)*b.  The interaction domain is [-t*sigma_e, t*sigma_e] with
    sigma_e = sqrt(b_bar/2).
    """
    t = quadrature.truncation
    n_c, n_e, n_p = (
        quadrature.coercive_points,
        quadrature.interaction_points,
        quadrature.points_per_panel,
    )
    if params.coercive_density == "normal":
        sigma = np.sqrt(params.coercive_spread / 2.0)
        lower = max(0.0, params.coercive_field_mean - t * sigma)
        upper = params.coercive_field_mean + t * sigma
        hc, vc = composite_gauss_legendre(lower, upper, n_c, n_p)
        fc = normal_coercive_density(hc, params.coercive_field_mean, params.coercive_spread)
    else:
        sigma_l = np.sqrt(2.0) * params.coercive_log_spread
        x, vx = composite_gauss_legendre(-t * sigma_l, t * sigma_l, n_c, n_p)
        hc = params.coercive_field_mean * np.exp(x)
        vc = vx * hc  # dHc = Hc dx
        fc = lognormal_coercive_density(hc, params.coercive_field_mean, params.coercive_log_spread)
    sigma_e = np.sqrt(params.interaction_spread / 2.0)
    he, ve = composite_gauss_legendre(-t * sigma_e, t * sigma_e, n_e, n_p)
    fe = interaction_density(he, params.interaction_spread)
    weights = (fc * vc)[:, None] * (fe * ve)[None, :]
    return RelayGrid(coercive_fields=hc, interaction_fields=he, weights=weights)
