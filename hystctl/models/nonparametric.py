"""A relay population with free (nonparametric) weights on a coercive/interaction grid.

The homogenized energy model (14) is, for a fixed density, the affine map

    M = chi H + M_0 + sum_ij W_ij Delta_ij(H history),

with relays (i, j) at coercive field H_{c_i} and interaction field H_{e_j}
switching up at H_c - H_e and down at -H_c - H_e (8), and W_ij = C M_R w_ij
(see :mod:`hystctl.models.hem`).  Here the weights W_ij >= 0 are free instead of
coming from the densities (9)-(11): the general static density, of which the
normal and lognormal densities are special cases.  For a fixed field history
M is linear in (W, chi, M_0), which is what :mod:`hystctl.diagnosis.density`
fits by non-negative least squares.

:func:`data_grid` places the relays from the data's field scale: uniform in
asinh(H / H_0), i.e. linear below H_0 and logarithmic above, so small loops
(whose relays sit near the origin of the Preisach plane) get nodes as well as
large ones; only relays inside the triangle H_c + |H_e| <= H_max, the ones the
data can switch, are kept.  :func:`relay_states` gives every relay's orientation
along a history at once (vectorized), the reference the compiled model step of
:class:`NonparametricRelayModel` is tested against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from hystctl.models import relay_kernels as kern
from hystctl.models.base import HysteresisModel
from hystctl.models.hem import RelayArrays, RelayState

ORIENTATIONS = ("demagnetized", "positive", "negative")


@dataclass(frozen=True)
class RelayWeights:
    """Parameters of :class:`NonparametricRelayModel`.

    Attributes
    ----------
    coercive_fields : ndarray, shape (R,)
        H_c of each relay [A/m] (> 0).
    interaction_fields : ndarray, shape (R,)
        H_e of each relay [A/m].
    weights : ndarray, shape (R,)
        W: a flip of the relay moves M by 2 W [A/m] (>= 0).
    susceptibility : float
        Reversible susceptibility chi, the slope between switching events [1].
    offset : float
        M_0 [A/m].
    initial_orientation : str
        Relay state before the first input, as in HEMParameters [-].
    magnetoelastic_coupling : float or None
        zeta of the strain zeta M^2 [m^2/A^2]; None: no strain model.
    """

    coercive_fields: np.ndarray
    interaction_fields: np.ndarray
    weights: np.ndarray
    susceptibility: float = 0.0
    offset: float = 0.0
    initial_orientation: str = "demagnetized"
    magnetoelastic_coupling: float | None = None

    def __post_init__(self) -> None:
        n = np.shape(self.coercive_fields)
        if np.shape(self.interaction_fields) != n or np.shape(self.weights) != n:
            raise ValueError("coercive_fields, interaction_fields and weights need one shape")
        if not np.all(np.asarray(self.coercive_fields) > 0):
            raise ValueError("every coercive field must be > 0 [A/m]")
        if not np.all(np.asarray(self.weights) >= 0):
            raise ValueError("relay weights must be >= 0 [A/m]")
        if self.initial_orientation not in ORIENTATIONS:
            raise ValueError(f"initial_orientation {self.initial_orientation!r}; use one of "
                             f"{', '.join(ORIENTATIONS)}")

    @property
    def up_thresholds(self) -> np.ndarray:
        """H_c - H_e [A/m]."""
        return np.asarray(self.coercive_fields) - np.asarray(self.interaction_fields)

    @property
    def down_thresholds(self) -> np.ndarray:
        """-H_c - H_e [A/m]."""
        return -np.asarray(self.coercive_fields) - np.asarray(self.interaction_fields)


def data_grid(field_max: float, field_scale: float, coercive_points: int = 16,
              interaction_points: int = 33) -> tuple[np.ndarray, np.ndarray]:
    """Relay positions (H_c, H_e) [A/m], uniform in asinh(H / field_scale).

    H_c at the cell centres of [0, asinh(field_max / field_scale)], H_e on the
    symmetric nodes of [-asinh(...), asinh(...)]; relays with
    H_c + |H_e| > field_max never switch within |H| <= field_max and are left out.
    """
    if not (field_max > 0 and field_scale > 0):
        raise ValueError("field_max and field_scale must be > 0 [A/m]")
    top = math.asinh(field_max / field_scale)
    hc = field_scale * np.sinh((np.arange(coercive_points) + 0.5) / coercive_points * top)
    he = field_scale * np.sinh(np.linspace(-top, top, interaction_points))
    cc, ee = np.meshgrid(hc, he, indexing="ij")
    keep = cc + np.abs(ee) <= field_max * (1.0 + 1e-9)
    return cc[keep], ee[keep]


def initial_orientation(weights: RelayWeights, field: float) -> np.ndarray:
    """Orientations before the first sample, switched by ``field`` [A/m] where it must (8)."""
    he = np.asarray(weights.interaction_fields)
    if weights.initial_orientation == "demagnetized":
        orient = np.where(he >= 0.0, 1.0, -1.0)
    elif weights.initial_orientation == "positive":
        orient = np.ones(he.size)
    else:
        orient = -np.ones(he.size)
    orient[field >= weights.up_thresholds] = 1.0
    orient[field <= weights.down_thresholds] = -1.0
    return orient


def relay_states(weights: RelayWeights, field: np.ndarray,
                 start: np.ndarray | None = None) -> np.ndarray:
    """Orientation of every relay at every sample, shape (n, R), values +-1 [1].

    Vectorized: a relay is up after the last sample with H >= its up threshold
    if that came after the last sample with H <= its down threshold, and vice
    versa; before either it keeps ``start`` (default :func:`initial_orientation`
    at ``field[0]``).
    """
    h = np.asarray(field, dtype=float)
    if start is None:
        start = initial_orientation(weights, float(h[0]))
    k = np.arange(h.size, dtype=np.int32)[:, None]
    last_up = np.maximum.accumulate(np.where(h[:, None] >= weights.up_thresholds[None, :], k, -1),
                                    axis=0)
    last_down = np.maximum.accumulate(
        np.where(h[:, None] <= weights.down_thresholds[None, :], k, -1), axis=0)
    states = np.where(last_up > last_down, 1.0, -1.0)
    return np.where((last_up < 0) & (last_down < 0), np.asarray(start)[None, :], states)


class NonparametricRelayModel(HysteresisModel):
    """M = chi H + M_0 + sum_r W_r Delta_r: relays (8) with free weights (rate independent).

    The step runs the same compiled relay kernels as the homogenized energy
    model (:mod:`hystctl.models.relay_kernels`), with slope chi, offset M_0 and
    jump scale 1.  It exposes the same relay arrays and affine map as
    :class:`~hystctl.models.hem.HomogenizedEnergyModel` (``relays``, ``slope``,
    ``offset``, ``jump_scale``, :meth:`output`), so the
    dynamic-loss extensions of :mod:`hystctl.models.extensions` wrap it as they
    wrap the HEM.  Strain zeta M^2 where ``magnetoelastic_coupling`` is given.

    Parameters
    ----------
    weights : RelayWeights
    """

    name = "nonparametric_density"

    def __init__(self, weights: RelayWeights) -> None:
        self.weights = weights
        self._w = np.ascontiguousarray(weights.weights, dtype=float)
        up = np.ascontiguousarray(weights.up_thresholds, dtype=float)
        down = np.ascontiguousarray(weights.down_thresholds, dtype=float)
        self.slope = float(weights.susceptibility)
        self.offset = float(weights.offset)
        self.jump_scale = 1.0
        up_perm = np.argsort(up, kind="stable")
        down_perm = np.argsort(down, kind="stable")
        self.relays = RelayArrays(
            up=up, down=down, weights=self._w,
            sorted_thresholds=np.ascontiguousarray(np.vstack([up[up_perm], down[down_perm]])),
            order=np.ascontiguousarray(np.vstack([up_perm, down_perm]).astype(np.int64)))

    def initial_state(self, field: float = 0.0) -> RelayState:
        orient = initial_orientation(self.weights, field)
        return RelayState(orient, float(field),
                          np.array([kern.irreversible_sum(self._w, orient), 0.0]))

    def output(self, state: RelayState) -> float:
        """M [A/m] for the current relay state and field (full sum, no cache)."""
        return self.slope * state.field + self.offset + float(self._w @ state.orientation)

    def with_coupling(self, zeta: float) -> NonparametricRelayModel:
        """The same relays with the strain law lambda = ``zeta`` M^2 (``zeta`` [m^2/A^2])."""
        return NonparametricRelayModel(replace(self.weights, magnetoelastic_coupling=zeta))

    def strain(self, magnetization: np.ndarray) -> np.ndarray:
        """zeta M^2 [1] where a coupling is given."""
        zeta = self.weights.magnetoelastic_coupling
        if zeta is None:
            raise NotImplementedError("this relay population has no strain model")
        return zeta * np.asarray(magnetization, dtype=float) ** 2

    def state_after(self, history: np.ndarray) -> RelayState:
        """State at the end of a field ``history`` [A/m] (e.g. one cycle run before a loop)."""
        st = self.initial_state(float(history[0]))
        self.magnetization(np.asarray(history, dtype=float), None, st, advance=True)
        return st

    def step(self, state: RelayState, field: float, dt: float = 0.0) -> float:
        s = kern.advance(*self.relays.kernel_args, state.orientation, state.cache,
                         state.field, field)
        state.field = float(field)
        return self.weights.susceptibility * field + self.weights.offset + s

    def magnetization(self, field: np.ndarray, time: np.ndarray | None = None,
                      state: RelayState | None = None, advance: bool = False) -> np.ndarray:
        """M [A/m] along ``field`` [A/m]; ``state`` is copied unless ``advance``."""
        field = np.ascontiguousarray(field, dtype=float)
        if state is None:
            st = self.initial_state(float(field[0]))
        else:
            st = state if advance else state.copy()
        out = np.empty_like(field)
        kern.trajectory(*self.relays.kernel_args, st.orientation, st.cache,
                        float(st.field), field, float(self.weights.susceptibility),
                        float(self.weights.offset), 1.0, out)
        st.field = float(field[-1])
        return out

    def parameters_dict(self) -> dict:
        w = self.weights
        return {"relays": int(np.size(w.weights)), "susceptibility": w.susceptibility,
                "offset": w.offset, "initial_orientation": w.initial_orientation,
                "irreversible_total": float(np.sum(w.weights))}
