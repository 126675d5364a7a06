"""Homogenized energy model with the relay kernel: equations (7), (8), (12)-(14).

Each relay (i, j) of the discretized population has coercive field H_{c_i},
interaction field H_{e_j} and orientation Delta_ij = +-1.  It switches up when
the effective field H + H_{e_j} reaches H_{c_i} and down when it reaches
-H_{c_i} (8).  With eta' = eta - 2 Y^M zeta epsilon, the bulk magnetization (14) is

    M(H) = C sum_ij w_ij [ (H + H_{e_j}) / eta' + Delta_ij M_R eta / eta' ].

Because the relay state enters linearly, M is an affine function of H between
switching events, with slope C sum(w) / eta'.  That structure is what the fast
step and the exact inverse exploit.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from hystctl.models.base import HysteresisModel
from hystctl.models.densities import RelayGrid, relay_grid
from hystctl.models.parameters import HEMParameters, QuadratureSettings


@dataclass
class RelayState:
    """History of a relay population.

    Attributes
    ----------
    orientation : ndarray, shape (N_i * N_j,)
        Relay orientations Delta_ij = +-1, row-major over (coercive, interaction) [1].
    field : float
        Last applied field [A/m].
    """

    orientation: np.ndarray
    field: float

    def copy(self) -> RelayState:
        return RelayState(self.orientation.copy(), float(self.field))


class HomogenizedEnergyModel(HysteresisModel):
    """The quasi-static homogenized energy model (14) with the relay kernel (8).

    Parameters
    ----------
    params : HEMParameters
        Material parameters [SI].
    quadrature : QuadratureSettings
        Discretization of the densities.
    """

    name = "hem"

    def __init__(
        self,
        params: HEMParameters,
        quadrature: QuadratureSettings | None = None,
    ) -> None:
        self.params = params
        self.quadrature = quadrature or QuadratureSettings()
        self.grid: RelayGrid = relay_grid(params, self.quadrature)
        eta_eff = params.effective_reciprocal_slope
        w = self.grid.weights.ravel()
        self._weights = w
        self._up = self.grid.up_thresholds.ravel()
        self._down = self.grid.down_thresholds.ravel()
        # (14): M = slope * H + offset + jump_scale * sum(w * Delta)
        self.slope = params.density_scale * w.sum() / eta_eff
        he = np.broadcast_to(self.grid.interaction_fields[None, :], self.grid.weights.shape)
        self.offset = params.density_scale * float(np.sum(self.grid.weights * he)) / eta_eff
        self.jump_scale = params.density_scale * params.remanence * params.reciprocal_slope / eta_eff

    # -- state ---------------------------------------------------------------------
    def initial_state(self, field: float = 0.0) -> RelayState:
        """Relay states xi of (8), overridden by the initial field where it has switched them."""
        kind = self.params.initial_orientation
        n_c, n_e = self.grid.weights.shape
        if kind == "demagnetized":
            # AC-demagnetized Preisach state: a relay ends up along the sign of H_e.
            orient = np.broadcast_to(
                np.where(self.grid.interaction_fields >= 0.0, 1.0, -1.0)[None, :], (n_c, n_e)
            ).ravel().copy()
        elif kind == "positive":
            orient = np.ones(n_c * n_e)
        else:
            orient = -np.ones(n_c * n_e)
        orient[field >= self._up] = 1.0
        orient[field <= self._down] = -1.0
        return RelayState(orient, float(field))

    # -- reference step -------------------------------------------------------------
    def step_reference(self, state: RelayState, field: float) -> float:
        """Plain vectorized step over every relay (the reference implementation)."""
        state.orientation[field >= self._up] = 1.0
        state.orientation[field <= self._down] = -1.0
        state.field = float(field)
        return self.output(state)

    def step(self, state: RelayState, field: float, dt: float = 0.0) -> float:
        return self.step_reference(state, field)

    def output(self, state: RelayState) -> float:
        """M [A/m] of (14) for the current relay state and field."""
        irreversible = float(self._weights @ state.orientation)
        return self.slope * state.field + self.offset + self.jump_scale * irreversible

    # -- observables ----------------------------------------------------------------
    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """Magnetostriction lambda = zeta M^2 [1] (Section 2.1, 'Model Validation').

        The paper writes the stress contribution Y^M zeta M^2 of (13); at zero
        applied stress the strain it produces is zeta M^2.
        """
        return self.params.magnetoelastic_coupling * np.asarray(magnetization) ** 2

    @property
    def saturation_irreversible(self) -> float:
        """Irreversible magnetization with every relay up, C M_R sum(w) eta/eta' [A/m]."""
        return self.jump_scale * float(self._weights.sum())

    def parameters_dict(self) -> dict:
        return {"params": asdict(self.params), "quadrature": asdict(self.quadrature)}
