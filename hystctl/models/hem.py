"""Homogenized energy model with the relay kernel: equations (7), (8), (12)-(14).

Each relay (i, j) of the discretized population has coercive field H_{c_i},
interaction field H_{e_j} and orientation Delta_ij = +-1.  It switches up when
the effective field H + H_{e_j} reaches H_{c_i} and down when it reaches
-H_{c_i} (8).  With eta' = eta - 2 Y^M zeta epsilon, the bulk magnetization (14) is

    M(H) = C sum_ij w_ij [ (H + H_{e_j}) / eta' + Delta_ij M_R eta / eta' ].

Because the relay state enters linearly, M is an affine function of H between
switching events, with slope C sum(w) / eta'.  That structure is what the fast
step and the exact inverse exploit.

Two implementations of a step share one state:

* :meth:`HomogenizedEnergyModel.step` (the default): compiled
  (:mod:`.relay_kernels`), visits only the relays whose thresholds the field
  crossed, found in the sorted threshold arrays, and keeps the irreversible sum
  sum(w Delta) incrementally;
* :meth:`HomogenizedEnergyModel.step_reference`: the plain vectorized rule over
  every relay, kept as the reference the tests compare against.
"""

from __future__ import annotations

import dataclasses
from dataclasses import asdict, dataclass

import numpy as np

from hystctl.models import relay_kernels as kern
from hystctl.models.base import HysteresisModel
from hystctl.models.densities import RelayGrid, relay_grid
from hystctl.models.parameters import HEMParameters, QuadratureSettings


@dataclass(frozen=True)
class RelayArrays:
    """The relay population of (14) as flat arrays: the model's public numeric surface.

    Relays are numbered row-major over (coercive i, interaction j), N = N_i N_j.
    The compiled kernels take ``sorted_thresholds``, ``order`` and ``weights``
    (see :attr:`kernel_args`).  The arrays are shared, not copied: treat them
    as read-only.

    Attributes
    ----------
    up : ndarray, shape (N,)
        Applied field at which each relay switches up, H_c - H_e [A/m].
    down : ndarray, shape (N,)
        Applied field at which each relay switches down, -H_c - H_e [A/m].
    weights : ndarray, shape (N,)
        Relay weights w_ij of (14), density times quadrature weight [A^2/m^2].
    sorted_thresholds : ndarray, shape (2, N)
        Row 0: ``up`` sorted ascending; row 1: ``down`` sorted ascending [A/m].
    order : ndarray, shape (2, N), int64
        Relay index of each sorted threshold (stable sort, so relays sharing a
        threshold keep a deterministic order) [1].
    """

    up: np.ndarray
    down: np.ndarray
    weights: np.ndarray
    sorted_thresholds: np.ndarray
    order: np.ndarray

    @property
    def kernel_args(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sorted_thresholds, order, weights): the leading arguments of every relay kernel."""
        return self.sorted_thresholds, self.order, self.weights


def _relay_arrays(grid: RelayGrid) -> RelayArrays:
    """Flatten ``grid`` and sort its thresholds for the fast step."""
    weights = np.ascontiguousarray(grid.weights.ravel(), dtype=float)
    up = grid.up_thresholds.ravel()
    down = grid.down_thresholds.ravel()
    up_perm = np.argsort(up, kind="stable")
    down_perm = np.argsort(down, kind="stable")
    return RelayArrays(
        up=up, down=down, weights=weights,
        sorted_thresholds=np.ascontiguousarray(np.vstack([up[up_perm], down[down_perm]])),
        order=np.ascontiguousarray(np.vstack([up_perm, down_perm]).astype(np.int64)),
    )


def _unknown_cache() -> np.ndarray:
    return np.array([np.nan, 0.0])


@dataclass
class RelayState:
    """History of a relay population.

    Attributes
    ----------
    orientation : ndarray, shape (N_i * N_j,)
        Relay orientations Delta_ij = +-1, row-major over (coercive, interaction) [1].
    field : float
        Last applied field [A/m].
    cache : ndarray, shape (2,)
        Bookkeeping of the fast step: the irreversible sum sum(w Delta)
        [A^2/m^2] (NaN when unknown, e.g. after ``orientation`` was edited by
        hand; call :meth:`invalidate` then) and the flips since it was last
        computed exactly [1].
    """

    orientation: np.ndarray
    field: float
    cache: np.ndarray = dataclasses.field(default_factory=_unknown_cache)

    def copy(self) -> RelayState:
        return RelayState(self.orientation.copy(), float(self.field), self.cache.copy())

    def invalidate(self) -> None:
        """Forget the cached irreversible sum (after editing ``orientation`` directly)."""
        self.cache[0] = np.nan
        self.cache[1] = 0.0


class HomogenizedEnergyModel(HysteresisModel):
    """The quasi-static homogenized energy model (14) with the relay kernel (8).

    Parameters
    ----------
    params : HEMParameters
        Material parameters [SI].
    quadrature : QuadratureSettings
        Discretization of the densities.

    Attributes
    ----------
    slope : float
        dM/dH between switching events, C sum(w) / eta' [1].
    offset : float
        C sum(w H_e) / eta' [A/m].
    jump_scale : float
        C M_R eta / eta'; a flip of relay (i, j) moves M by 2 jump_scale w_ij [m^2/A].

    Examples
    --------
    A major loop from the demagnetized state: on the way down, the relays that
    switched keep M at H = 0 (the remanence), and the strain follows M^2.

    >>> import numpy as np
    >>> from hystctl import TERFENOL_D, HomogenizedEnergyModel, QuadratureSettings
    >>> model = HomogenizedEnergyModel(TERFENOL_D, QuadratureSettings(16, 16))
    >>> field = 8e4 * np.sin(np.linspace(0.0, 2.5 * np.pi, 201))  # [A/m], from H = 0
    >>> M = model.magnetization(field)  # [A/m]
    >>> print(f"peak {M[40] / 1e3:.0f} kA/m, remanence {M[80] / 1e3:.0f} kA/m")
    peak 494 kA/m, remanence 97 kA/m
    >>> print(f"strain at the peak {model.strain(M[40]):.2g}")
    strain at the peak 0.0011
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
        self._relays = _relay_arrays(self.grid)
        w = self._relays.weights
        # (14): M = slope * H + offset + jump_scale * sum(w * Delta)
        self.slope = params.density_scale * w.sum() / eta_eff
        he = np.broadcast_to(self.grid.interaction_fields[None, :], self.grid.weights.shape)
        self.offset = params.density_scale * float(np.sum(self.grid.weights * he)) / eta_eff
        self.jump_scale = (
            params.density_scale * params.remanence * params.reciprocal_slope / eta_eff
        )

    @property
    def relays(self) -> RelayArrays:
        """The relay population as flat, sorted arrays (read-only; see :class:`RelayArrays`)."""
        return self._relays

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
        r = self._relays
        orient[field >= r.up] = 1.0
        orient[field <= r.down] = -1.0
        cache = np.array([kern.irreversible_sum(r.weights, orient), 0.0])
        return RelayState(orient, float(field), cache)

    # -- steps ----------------------------------------------------------------------
    def step_reference(self, state: RelayState, field: float) -> float:
        """Plain vectorized step over every relay (the reference implementation)."""
        state.orientation[field >= self._relays.up] = 1.0
        state.orientation[field <= self._relays.down] = -1.0
        state.field = float(field)
        state.invalidate()
        return self.output(state)

    def step(self, state: RelayState, field: float, dt: float = 0.0) -> float:
        """Advance ``state`` to ``field`` [A/m] and return M [A/m] of (14); ``dt`` is ignored.

        Compiled; visits only the relays whose thresholds lie between the
        previous and the new field.  Same result as :meth:`step_reference` for
        every state made by :meth:`initial_state` and the steps.
        """
        s = kern.advance(
            *self._relays.kernel_args, state.orientation, state.cache, state.field, field,
        )
        state.field = field
        return self.slope * field + self.offset + self.jump_scale * s

    def magnetization(
        self,
        field: np.ndarray,
        time: np.ndarray | None = None,
        state: RelayState | None = None,
    ) -> np.ndarray:
        """M [A/m] of (14) along ``field`` [A/m], in one compiled loop.

        Same results as stepping :meth:`step` sample by sample.  Starts from a
        copy of ``state`` (left untouched) or from :meth:`initial_state` at
        ``field[0]``.  ``time`` [s] is accepted for the interface; the relay
        model is rate independent.
        """
        field = np.ascontiguousarray(field, dtype=float)
        if field.ndim != 1:
            raise ValueError(f"field must be one-dimensional, got shape {field.shape}")
        if time is not None and np.shape(time) != field.shape:
            raise ValueError(
                f"time has shape {np.shape(time)}; expected {field.shape} to match the field"
            )
        if field.size == 0:
            return np.empty(0)
        st = self.initial_state(float(field[0])) if state is None else state.copy()
        out = np.empty_like(field)
        kern.trajectory(
            *self._relays.kernel_args, st.orientation, st.cache, float(st.field), field,
            self.slope, self.offset, self.jump_scale, out,
        )
        return out

    def output(self, state: RelayState) -> float:
        """M [A/m] of (14) for the current relay state and field (full sum, no cache)."""
        irreversible = float(self._relays.weights @ state.orientation)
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
        return self.jump_scale * float(self._relays.weights.sum())

    @property
    def max_jump(self) -> float:
        """Largest jump of M at one relay switch, 2 jump_scale max(w_ij) [A/m]."""
        return 2.0 * abs(self.jump_scale) * float(self._relays.weights.max())

    def parameters_dict(self) -> dict:
        return {"params": asdict(self.params), "quadrature": asdict(self.quadrature)}
